"""``offboard demo`` over MAVLink leaves no ``offboard-sitl-*`` directory behind, unless
asked to keep it (``--keep-logs``: its path printed, the flight log in it)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import pytest

from offboard.cli import build_parser
from offboard_tools.sitl import WORKDIR_PREFIX, temporary_workdir


@pytest.fixture
def temp_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The system's temporary directory, for this test: ``tmp_path``."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    return tmp_path


def demo(*argv: str, capsys: pytest.CaptureFixture[str]) -> dict[str, object]:
    args = build_parser().parse_args(["demo", "--duration", "1", *argv])
    assert args.func(args) == 0
    result: dict[str, object] = json.loads(capsys.readouterr().out)
    return result


def test_the_demo_removes_its_directory(
    temp_root: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    result = demo(capsys=capsys)
    assert result["mode"] == "mavlink-lockstep"
    assert result["logs"] is None
    assert list(temp_root.glob(f"{WORKDIR_PREFIX}*")) == []


def test_keep_logs_keeps_it_and_says_where(
    temp_root: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    result = demo("--keep-logs", capsys=capsys)
    (kept,) = temp_root.glob(f"{WORKDIR_PREFIX}*")
    assert result["logs"] == str(kept)
    assert Path(str(result["flight_log"])).is_file()
    assert Path(str(result["flight_log"])).is_relative_to(kept)


def fail_in(work: list[Path]) -> None:
    with temporary_workdir() as path:
        work.append(path)
        (path / "daemon.err").write_text("why it failed\n")
        raise RuntimeError("the daemon exited 1")


def test_a_failed_flight_keeps_its_directory_for_its_logs(temp_root: Path) -> None:
    work: list[Path] = []
    with pytest.raises(RuntimeError):
        fail_in(work)
    assert (work[0] / "daemon.err").read_text() == "why it failed\n"
    assert work[0].parent == temp_root
