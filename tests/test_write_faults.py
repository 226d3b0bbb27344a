"""Write faults degrade, never raise: the flight log, the tlog, the log directory's bound, the
mission file and its progress sidecar (``/dev/full`` gives a real ENOSPC)."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from offboard.config import Config
from offboard.core.mission.items import RawItem, raw_waypoint
from offboard.core.mission.persistence import Progress
from offboard.core.mission.validate import Mission, mission_id
from offboard.daemon.logs import RunLogs
from offboard.errors import MissionError
from offboard.io.flightlog import FlightLog, read_flight_log
from offboard.io.logdir import LogDirectory
from offboard.io.mission_store import MissionStore
from offboard.io.tlog import open_tlog
from offboard.io.write_faults import WriteFaults

DEV_FULL = Path("/dev/full")
needs_dev_full = pytest.mark.skipif(not DEV_FULL.exists(), reason="no /dev/full here")


def write_row(log: FlightLog) -> None:
    log.write(0.0, 0, 0.0, "command", "optimal", np.zeros(12), np.zeros(6), None, 0.0, 0.0, 0)


@needs_dev_full
def test_a_flight_log_on_a_full_disk_stops_once_and_counts_what_it_lost(tmp_path: Path) -> None:
    faults = WriteFaults()
    log = FlightLog(tmp_path / "flight-a.csv", faults)
    write_row(log)
    log._file = DEV_FULL.open("w", encoding="utf-8", buffering=1)  # the disk fills up now
    for _ in range(5):
        write_row(log)  # never raises
    log.close()
    assert log.stopped
    assert log.rows == 1
    assert faults.counters["flight_log_write_errors"] == 1
    assert faults.counters["flight_log_rows_lost"] == 5
    (notice,) = faults.drain()
    assert notice.text == "Flight log stopped: disk full"
    assert faults.drain() == []
    assert faults.sticky == (notice,)
    assert len(read_flight_log(tmp_path / "flight-a.csv")) == 1  # what was written stays


@needs_dev_full
def test_a_flight_log_that_cannot_be_created_is_reported_not_raised(tmp_path: Path) -> None:
    faults = WriteFaults()
    log = FlightLog(DEV_FULL, faults)  # the header already fails
    write_row(log)
    assert log.stopped
    assert faults.counters == {"flight_log_write_errors": 1, "flight_log_rows_lost": 1}
    with pytest.raises(OSError, match="No space left"):
        FlightLog(DEV_FULL)  # without faults: raises as before


@needs_dev_full
def test_the_tlog_and_the_flight_log_give_one_notice_together(tmp_path: Path) -> None:
    faults = WriteFaults()
    tlog = open_tlog(DEV_FULL, faults)
    assert tlog is not None
    for _ in range(100):
        tlog.write(b"x" * 1000)  # the buffer's flushes fail: never raises
    tlog.close()
    log = FlightLog(DEV_FULL, faults)
    assert log.stopped
    assert faults.counters["tlog_write_errors"] == 1
    assert faults.counters["tlog_bytes_lost"] >= 90_000
    assert [n.text for n in faults.drain()] == ["tlog stopped: disk full"]  # one, topic "log"


def make_run(directory: Path, stem: str, size: int) -> None:
    (directory / f"{stem}.csv").write_bytes(b"x" * size)
    (directory / f"{stem}.tlog").write_bytes(b"y" * size)


def test_the_log_directory_loses_its_oldest_runs_first_never_the_current(tmp_path: Path) -> None:
    for day in range(1, 6):
        make_run(tmp_path, f"flight-2026120{day}T000000Z", 1000)
    (tmp_path / "notes.txt").write_text("not a log")
    faults = WriteFaults()
    directory = LogDirectory(tmp_path, max_bytes=10_000, keep_runs=3, faults=faults)
    result = directory.prune("flight-20261201T000000Z")  # (a current run with an old name)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == [
        "flight-20261201T000000Z.csv",
        "flight-20261201T000000Z.tlog",
        "flight-20261204T000000Z.csv",
        "flight-20261204T000000Z.tlog",
        "flight-20261205T000000Z.csv",
        "flight-20261205T000000Z.tlog",
        "notes.txt",
    ]
    assert result.deleted == 4
    assert faults.counters["log_files_deleted"] == 4
    by_size = LogDirectory(tmp_path, max_bytes=4500, keep_runs=100).prune("flight-20261201T000000Z")
    assert by_size.total_bytes == 4000  # the current run and the newest one
    assert by_size.current_bytes == 2000
    assert directory.unique_stem("flight-20261205T000000Z") == "flight-20261205T000000Z-1"


def test_a_run_that_alone_outgrows_the_bound_stops_logging(tmp_path: Path) -> None:
    daemon = replace(Config().daemon, log_dir=str(tmp_path), log_max_mb=1.0, log_keep=2)
    config = Config().replace(daemon=daemon)
    for day in range(1, 4):
        make_run(tmp_path, f"flight-2026120{day}T000000Z", 10)
    logs = RunLogs.open(config)
    assert len(logs.directory.runs()) == 2  # room made for this run: log_keep counts it
    assert logs.poll(0.0) == []
    logs.flight_log._file.write("z" * (1024 * 1024))  # type: ignore[union-attr]
    notices = logs.poll(10.0)
    assert [n.text for n in notices] == ["Flight log stopped: log_max_mb reached"]
    write_row(logs.flight_log)
    logs.close()
    assert (tmp_path / f"{logs.stem}.csv").exists()  # the current run is never deleted
    assert logs.counters()["flight_log_rows_lost"] == 1


def square(count: int = 2) -> Mission:
    """A mission of ``count`` waypoints (not validated: the store keeps raw items)."""
    raw = [raw_waypoint(i, 5.0 * i, 0.0, -10.0, hold_s=1.0) for i in range(count)]
    return rebuild(raw)


def rebuild(raw: Sequence[RawItem]) -> Mission:
    """What the store's builder returns (no validation needed here)."""
    return Mission(raw=tuple(raw), items=(), opaque_id=mission_id(raw))


@needs_dev_full
def test_a_failed_mission_write_leaves_no_temporary_file_and_the_old_mission(
    tmp_path: Path,
) -> None:
    store = MissionStore(tmp_path / "mission.json", WriteFaults())
    store.save(square(2))
    before = (tmp_path / "mission.json").read_bytes()
    tmp = tmp_path / ".mission.json.tmp"
    tmp.symlink_to(DEV_FULL)  # the temporary file's writes get ENOSPC
    with pytest.raises(MissionError):
        store.save(square(3))
    assert not tmp.exists()
    assert not tmp.is_symlink()
    assert (tmp_path / "mission.json").read_bytes() == before
    progress_tmp = tmp_path / ".mission.json.progress.tmp"
    progress_tmp.symlink_to(DEV_FULL)
    faults = WriteFaults()
    store = MissionStore(tmp_path / "mission.json", faults)
    store.save_progress(Progress(1, 1, True))  # never raises
    store.save_progress(Progress(1, 2, True))
    assert not progress_tmp.is_symlink()
    assert faults.counters["mission_progress_write_errors"] == 1  # the second write worked
    assert [n.text for n in faults.drain()] == ["Mission progress not saved: disk full"]
    assert store.load_progress() == Progress(1, 2, True)


@pytest.mark.parametrize(
    ("content", "kind"),
    [
        (b"\x00\xff{ torn", "corrupt"),
        (json.dumps({"version": 1, "opaque_id": 1, "items": [{"seq": 0}]}).encode(), "corrupt"),
    ],
)
def test_an_unusable_mission_file_is_kept_aside_and_reported(
    tmp_path: Path, content: bytes, kind: str
) -> None:
    path = tmp_path / "mission.json"
    path.write_bytes(content)
    faults = WriteFaults()
    restored = MissionStore(path, faults).load(rebuild)
    assert restored.mission.count == 0
    assert restored.problem is not None
    assert "kept as" in restored.problem
    (aside,) = tmp_path.glob(f"mission.json.{kind}-*")
    assert aside.read_bytes() == content
    assert not path.exists()
    (notice,) = faults.drain()
    assert notice.text == f"Mission file {kind}: kept aside; mission empty"
    assert notice.severity == 3
    assert faults.counters[f"mission_file_{kind}"] == 1


def test_a_stored_mission_no_longer_valid_is_kept_aside_too(tmp_path: Path) -> None:
    path = tmp_path / "mission.json"
    MissionStore(path).save(square(3))

    def refuse(raw: Sequence[RawItem]) -> Mission:
        raise MissionError("too many items", result=1)

    restored = MissionStore(path, WriteFaults()).load(refuse)
    assert restored.mission.count == 0
    assert len(list(tmp_path.glob("mission.json.invalid-*"))) == 1
    assert "mission.json" not in os.listdir(tmp_path)
