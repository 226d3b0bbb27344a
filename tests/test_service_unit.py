"""The systemd unit: the shipped one is the template rendered for the documented install,
``systemd-analyze verify`` accepts it and the generated one, ``systemd-analyze security``
scores both at most 2.5, ``offboard service install`` writes what the unit points at, and
the daemon flies under the kernel's MemoryDenyWriteExecute (PR_SET_MDWE)."""

from __future__ import annotations

import contextlib
import ctypes
import io
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from offboard import cli
from offboard.errors import ServiceError
from offboard.service.unit import UnitSettings, render_unit
from tests.loop_harness import Proc, start_emulator, summary_of, write_config

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "config" / "offboard.service"
ANALYZE = shutil.which("systemd-analyze")
SYSTEM_UNITS = Path("/usr/lib/systemd/system")
MAX_EXPOSURE = 2.5
PR_SET_MDWE = 65
PR_MDWE_REFUSE_EXEC_GAIN = 1

needs_analyze = pytest.mark.skipif(ANALYZE is None, reason="no systemd-analyze here")


def offboard_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``offboard ARGS`` run in this process (its exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(list(args))
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


def exec_start(unit: str) -> str:
    match = re.search(r"^ExecStart=(\S+)", unit, re.MULTILINE)
    assert match is not None
    return match.group(1)


def exposure(unit_path: Path) -> float:
    """``systemd-analyze security --offline=yes``'s overall exposure of the unit file."""
    assert ANALYZE is not None
    out = subprocess.run(
        [ANALYZE, "security", "--offline=yes", "--no-pager", str(unit_path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    match = re.search(r"Overall exposure level for \S+: ([0-9.]+)", out.stdout + out.stderr)
    assert match is not None, out.stdout + out.stderr
    return float(match.group(1))


def verify(unit: str, root: Path) -> subprocess.CompletedProcess[str]:
    """``systemd-analyze verify`` of ``unit`` installed under the alternate root ``root``
    (which gets a copy of the system's units and a stub at the unit's ExecStart if it has
    none: this container has no /opt/offboard)."""
    assert ANALYZE is not None
    units = root / "etc" / "systemd" / "system"
    units.mkdir(parents=True, exist_ok=True)
    (units / "offboard.service").write_text(unit, encoding="utf-8")
    system = root / SYSTEM_UNITS.relative_to("/")
    if not system.exists():
        shutil.copytree(SYSTEM_UNITS, system, symlinks=True)
    program = root / exec_start(unit).lstrip("/")
    if not program.exists():
        program.parent.mkdir(parents=True, exist_ok=True)
        program.write_text("#!/bin/sh\n", encoding="utf-8")
        program.chmod(0o755)
    return subprocess.run(
        [ANALYZE, "verify", f"--root={root}", "/etc/systemd/system/offboard.service"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def test_the_shipped_unit_is_the_template_for_the_documented_install() -> None:
    shipped = SHIPPED.read_text(encoding="utf-8")
    assert shipped == render_unit(UnitSettings())
    assert exec_start(shipped) == "/opt/offboard/bin/offboard"
    assert "/usr/bin/env" not in shipped
    assert "ProtectHome=yes" in shipped
    home = render_unit(UnitSettings(exec_path="/home/pi/venv/bin/offboard"))
    assert "ProtectHome=read-only" in home  # a venv under /home stays readable


@pytest.mark.parametrize(
    "bad",
    [
        UnitSettings(exec_path="venv/bin/offboard"),
        UnitSettings(exec_path="/opt/my venv/bin/offboard"),
        UnitSettings(user="root"),
        UnitSettings(user="Bad User"),
        UnitSettings(ip_allow=("192.168.1.0/33",)),
        UnitSettings(ip_allow=()),
        UnitSettings(config="/etc/offboard/$HOME.yaml"),
    ],
)
def test_a_unit_that_would_not_work_is_refused(bad: UnitSettings) -> None:
    with pytest.raises(ServiceError):
        render_unit(bad)


@needs_analyze
def test_systemd_accepts_the_units_and_scores_them_at_most_2_5(tmp_path: Path) -> None:
    generated = offboard_cli("service", "unit")
    assert generated.returncode == 0, generated.stderr
    assert Path(exec_start(generated.stdout)).is_relative_to(Path(sys.prefix))
    widened = offboard_cli(
        "service", "unit", "--ip-allow", "localhost", "--ip-allow", "10.1.0.0/16"
    )
    assert "IPAddressAllow=localhost 10.1.0.0/16\n" in widened.stdout
    units = {
        "shipped": SHIPPED.read_text(encoding="utf-8"),
        "generated": generated.stdout,
        "home": render_unit(UnitSettings(exec_path="/home/pi/venv/bin/offboard")),
        "widened": widened.stdout,
    }
    scores = {}
    for name, text in units.items():
        result = verify(text, tmp_path / name)
        assert result.returncode == 0, f"{name}: {result.stdout}{result.stderr}"
        assert result.stdout + result.stderr == "", name  # not even a warning
        path = tmp_path / f"{name}.service"
        path.write_text(text, encoding="utf-8")
        scores[name] = exposure(path)
    print(f"\nsystemd-analyze security --offline=yes exposure: {scores}")
    assert all(score <= MAX_EXPOSURE for score in scores.values()), scores
    broken = units["shipped"].replace("ProtectSystem=strict", "ProtectSystem=sometimes")
    assert "Failed to parse" in verify(broken, tmp_path / "broken").stderr  # it does look


def test_install_writes_what_the_unit_points_at(tmp_path: Path) -> None:
    dry = offboard_cli("service", "install", "--root", str(tmp_path), "--dry-run")
    assert dry.returncode == 0, dry.stderr
    assert "would write" in dry.stdout
    assert list(tmp_path.iterdir()) == []
    done = offboard_cli("service", "install", "--root", str(tmp_path), "--user", "pilot")
    assert done.returncode == 0, done.stderr
    unit = (tmp_path / "etc/systemd/system/offboard.service").read_text(encoding="utf-8")
    assert "User=pilot\n" in unit
    assert Path(exec_start(unit)).exists()
    doc = re.search(r"^Documentation=file://(\S+)", unit, re.MULTILINE)
    assert doc is not None
    assert "offboard" in (tmp_path / doc.group(1).lstrip("/")).read_text(encoding="utf-8")
    config = tmp_path / "etc/offboard/offboard.yaml"
    assert config.stat().st_mode & 0o777 == 0o640
    config.write_text("daemon: {tlog: true}\n", encoding="utf-8")
    again = offboard_cli("service", "install", "--root", str(tmp_path))
    assert "kept" in again.stdout
    assert config.read_text(encoding="utf-8") == "daemon: {tlog: true}\n"  # never overwritten
    assert "systemctl enable --now offboard" in again.stdout
    refused = offboard_cli("service", "install", "--root", str(tmp_path), "--config", "rel.yaml")
    assert refused.returncode == 1
    assert "absolute path" in refused.stderr


def mdwe_supported() -> bool:
    """Whether this kernel has PR_SET_MDWE (Linux 6.3+), tried in a child."""
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "import ctypes, sys; sys.exit(ctypes.CDLL(None).prctl("
            f"{PR_SET_MDWE}, {PR_MDWE_REFUSE_EXEC_GAIN}, 0, 0, 0))",
        ],
        timeout=30,
        check=False,
    )
    return probe.returncode == 0


def test_the_daemon_flies_under_memory_deny_write_execute(tmp_path: Path) -> None:
    """MemoryDenyWriteExecute=yes: no writable and executable memory, as the kernel's
    PR_SET_MDWE (inherited across exec) refuses it: numpy, scipy and DAQP still solve."""
    if not mdwe_supported():
        pytest.skip("no PR_SET_MDWE on this kernel")
    assert ctypes.sizeof(ctypes.c_int) == 4
    emulator, port = start_emulator(lockstep=True)
    config = write_config(tmp_path / "offboard.yaml", {"daemon": {"clock": "lockstep"}})
    wrapper = (
        "import ctypes, os, sys\n"
        f"if ctypes.CDLL(None).prctl({PR_SET_MDWE}, {PR_MDWE_REFUSE_EXEC_GAIN}, 0, 0, 0):\n"
        "    sys.exit('PR_SET_MDWE failed')\n"
        "import mmap\n"
        "try:\n"
        "    mmap.mmap(-1, 4096, prot=7)\n"
        "    sys.exit('writable executable memory was mapped')\n"
        "except OSError:\n"
        "    pass\n"
        "os.execv(sys.executable, [sys.executable, '-m', 'offboard.daemon.run', *sys.argv[1:]])\n"
    )
    daemon = Proc(
        [
            sys.executable,
            "-c",
            wrapper,
            "--config",
            str(config),
            "--vehicle-url",
            f"udpout:127.0.0.1:{port}",
            "--log-dir",
            str(tmp_path / "logs"),
            "--gcs-url",
            "none",
            "--arm",
            "--duration",
            "3",
            "--max-wall",
            "40",
        ]
    )
    try:
        summary = summary_of(daemon, 45.0)
        assert daemon.wait(10.0) == 0
    finally:
        daemon.stop(5.0)
        emulator.stop(5.0)
    print(f"\nunder PR_SET_MDWE: {summary['commanded_ticks']} commanded ticks")
    assert summary["exit_reason"] == "limit"
    assert summary["counters"].get("ticks_optimal", 0) >= 50  # the QP solved, 3 s at 20 Hz
