"""The built wheel works on its own: installed outside the tree, it finds its default config
(package data) and flies ``offboard demo --in-process``.

Then ``offboard service install`` from that venv writes a unit whose ExecStart is the venv's
``offboard``, which runs.

The source is copied to a temporary directory first (the build then leaves nothing in the
tree and compiles the extension afresh); the wheel goes into a fresh venv with no system
site packages, its dependencies come from pip's configured index (the local cache here), and
everything runs from a working directory outside the tree.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
IGNORED = shutil.ignore_patterns(
    ".git",
    ".venv",
    "build",
    "dist",
    "out",
    "*.egg-info",
    "*.so",
    "__pycache__",
    ".mypy_cache",
    ".ruff_cache",
    ".pytest_cache",
    ".hypothesis",
)


def _run(argv: list[str], cwd: Path, env: dict[str, str], timeout_s: float) -> str:
    proc = subprocess.run(
        argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout_s, check=False
    )
    assert proc.returncode == 0, f"{argv} exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    return proc.stdout


@pytest.mark.slow
def test_the_wheel_installs_and_flies_outside_the_tree(tmp_path: Path) -> None:
    started = time.monotonic()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    source, dist, venv, elsewhere = (tmp_path / n for n in ("src", "dist", "venv", "cwd"))
    shutil.copytree(ROOT, source, ignore=IGNORED)
    elsewhere.mkdir()
    _run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(dist), str(source)],
        tmp_path,
        env,
        300.0,
    )
    (wheel,) = dist.glob("offboard-*.whl")
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path, env, 120.0)
    python = venv / "bin" / "python"
    _run([str(python), "-m", "pip", "install", "-q", str(wheel)], elsewhere, env, 300.0)

    probe = _run(
        [
            str(python),
            "-c",
            "import offboard, sim.config, offboard.config as c; "
            "print(offboard.__file__); "
            "print(c.load_config(c.default_config_path()) == c.Config()); "
            "print(sim.config.load_emulator_config(sim.config.default_emulator_config_path())"
            " == sim.config.EmulatorConfig())",
        ],
        elsewhere,
        env,
        60.0,
    ).split()
    assert Path(probe[0]).is_relative_to(venv)  # the installed copy, not the source tree
    assert probe[1:] == ["True", "True"]

    # the documented service install from this venv: the unit's ExecStart exists and runs
    stage = tmp_path / "root"
    _run(
        [str(venv / "bin" / "offboard"), "service", "install", "--root", str(stage)],
        elsewhere,
        env,
        60.0,
    )
    unit = (stage / "etc/systemd/system/offboard.service").read_text(encoding="utf-8")
    (exec_start,) = (
        line.split("=", 1)[1].split()[0]
        for line in unit.splitlines()
        if line.startswith("ExecStart=")
    )
    assert Path(exec_start) == venv.absolute() / "bin" / "offboard"
    assert "usage: offboard run" in _run([exec_start, "run", "--help"], elsewhere, env, 60.0)
    assert (stage / "usr/share/doc/offboard/README.md").stat().st_size > 10_000  # Documentation=

    out = _run(
        [str(venv / "bin" / "offboard"), "demo", "--in-process", "--duration", "2"],
        elsewhere,
        env,
        120.0,
    )
    metrics = json.loads(out)
    assert metrics["mode"] == "in-process"
    assert metrics["duration_s"] == 2.0
    assert sum(metrics["statuses"].values()) == 40  # 2 s at Ts = 0.05 s
    assert metrics["max_tilt_deg"] < 10.0
    print(f"wheel build + install + demo: {time.monotonic() - started:.1f} s")
