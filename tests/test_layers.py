"""The layering contracts (``[tool.importlinter]`` in pyproject.toml) hold and can fail.

``lint-imports`` runs on a copy of the three packages in a temporary folder, so a violating
import can be planted without touching the tree: the copy as it is passes, and one planted
import per contract makes it fail with that contract named.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("offboard", "offboard_tools", "sim")
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def _copy_tree(dest: Path) -> Path:
    for package in PACKAGES:
        shutil.copytree(
            ROOT / package, dest / package, ignore=shutil.ignore_patterns("*.so", "__pycache__")
        )
    shutil.copy(ROOT / "pyproject.toml", dest / "pyproject.toml")
    return dest


def _lint(tree: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache", "--no-logo", str(tree / "pyproject.toml")],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def _plant(tree: Path, module: str, line: str) -> None:
    path = tree / Path(*module.split(".")).with_suffix(".py")
    text = path.read_text()
    head, sep, rest = text.partition("from __future__ import annotations\n")
    path.write_text(head + sep + line + "\n" + rest if sep else line + "\n" + text)


@pytest.fixture(scope="module")
def lint_imports() -> Path:
    if not LINT_IMPORTS.exists():
        pytest.fail(f"{LINT_IMPORTS} is missing: install the test extra (import-linter)")
    return LINT_IMPORTS


def test_the_tree_keeps_its_layers(lint_imports: Path, tmp_path: Path) -> None:
    result = _lint(_copy_tree(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    contracts = (ROOT / "pyproject.toml").read_text().count("[[tool.importlinter.contracts]]")
    assert contracts >= 4
    assert f"Contracts: {contracts} kept, 0 broken." in result.stdout, result.stdout


@pytest.mark.parametrize(
    ("module", "line", "complaint"),
    [
        ("offboard.core.frames", "import socket", "offboard.core is not allowed to import socket"),
        ("offboard.core.model", "import time", "offboard.core is not allowed to import time"),
        (
            "offboard.core.reference",
            "from offboard.io import notify",
            "offboard.core is not allowed to import offboard.io",
        ),
        ("offboard.daemon.loop", "import sim.plant", "offboard is not allowed to import sim"),
        (
            "offboard.daemon.loop",
            "from pymavlink import mavutil",
            "offboard is not allowed to import pymavlink",
        ),
        (
            "offboard.mavlink.messages.mission",
            "import select",
            "offboard.mavlink.messages is not allowed to import select",
        ),
        (
            "offboard.cli",
            "import offboard_tools.demo",
            "offboard is not allowed to import offboard_tools",
        ),
    ],
)
def test_a_planted_import_breaks_its_contract(
    lint_imports: Path, tmp_path: Path, module: str, line: str, complaint: str
) -> None:
    tree = _copy_tree(tmp_path)
    _plant(tree, module, line)
    result = _lint(tree)
    assert result.returncode != 0
    assert complaint in result.stdout, result.stdout
