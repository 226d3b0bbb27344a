"""Faults never stop control, with real processes (``offboard-sim`` and ``offboard run``).

* **Log disk full**: the daemon's log directory fills up while the vehicle flies a mission in
  lockstep: a real full filesystem (a 4 MiB tmpfs, mounted here when we may, filled by the
  test the moment the mission starts) or, where mounting is not allowed, a file-size limit
  set on the running daemon (``prlimit`` RLIMIT_FSIZE at the flight log's current size, with
  SIGXFSZ ignored: the writes fail with EFBIG). The vehicle flies the mission to the end,
  the GCS gets exactly one STATUSTEXT about the logs, the daemon exits 0 and its summary
  counts the faults.
* **Corrupt mission file**: a daemon started on garbage in ``mission.json`` keeps it as
  ``mission.json.corrupt-<UTC stamp>``, starts with an empty mission, and every GCS that
  connects, even after other STATUSTEXTs went out, gets the STATUSTEXT within 1 s.
"""

from __future__ import annotations

import contextlib
import errno
import os
import resource
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from offboard.mavlink.messages import Peer
from offboard.mission.client import MissionClient
from offboard.mission.files import load_items
from offboard.operator.link import GroundLink
from tests.loop_harness import (
    Proc,
    json_event,
    start_daemon,
    start_emulator,
    summary_of,
    write_config,
)
from tests.test_mission_e2e import (
    MISSIONS,
    fly_until_complete,
    free_udp_port,
    start_when_flying,
    wait_for_daemon,
)

TMPFS_BYTES = 4 * 1024 * 1024
MISSION_STATE_NO_MISSION = 1


@pytest.fixture
def procs() -> Iterator[list[Proc]]:
    started: list[Proc] = []
    yield started
    for proc in started:
        proc.stop(5.0)


@contextlib.contextmanager
def small_filesystem(path: Path, wanted: bool) -> Iterator[bool]:
    """A 4 MiB tmpfs mounted on ``path`` if ``wanted`` and we may mount here (True), else a
    plain directory (False)."""
    path.mkdir()
    mounted = False
    if wanted and os.geteuid() == 0:
        result = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={TMPFS_BYTES},mode=0755", "tmpfs", str(path)],
            capture_output=True,
            check=False,
            timeout=10,
        )
        mounted = result.returncode == 0
    try:
        yield mounted
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(path)], check=False, timeout=10)


def fill(path: Path) -> int:
    """Write zeros to ``path`` until the filesystem is full; the bytes written."""
    written = 0
    chunk = b"\0" * 65536
    with path.open("wb", buffering=0) as handle:
        while True:
            try:
                n = handle.write(chunk)
            except OSError as err:
                if err.errno != errno.ENOSPC:
                    raise
                chunk = chunk[: len(chunk) // 2]
                if not chunk:
                    return written
                continue
            written += n or 0


def log_texts(texts: list[str]) -> list[str]:
    return [t for t in texts if "log" in t.lower()]


@pytest.mark.parametrize("fault", ["full_filesystem", "file_size_limit"])
def test_log_disk_full_mid_mission_the_vehicle_flies_on(
    tmp_path: Path, procs: list[Proc], fault: str
) -> None:
    log_dir = tmp_path / "logs"
    with small_filesystem(log_dir, fault == "full_filesystem") as mounted:
        if fault == "full_filesystem" and not mounted:
            pytest.skip("cannot mount a tmpfs here (not root, or no CAP_SYS_ADMIN)")
        emulator, vehicle_port = start_emulator(lockstep=True)
        procs.append(emulator)
        gcs_port = free_udp_port()
        config = write_config(
            tmp_path / "offboard.yaml",
            {
                "daemon": {"clock": "lockstep", "tlog": True},
                "link": {"gcs_url": f"udpin:127.0.0.1:{gcs_port}"},
                "reference": {"kind": "hold", "position_m": [0.0, 0.0, 10.0]},
                "mission": {"storage_path": str(tmp_path / "mission.json")},
            },
        )
        # SIGXFSZ ignored in the daemon (inherited across exec), so RLIMIT_FSIZE gives EFBIG
        previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        try:
            daemon = start_daemon(config, vehicle_port, log_dir, extra=("--max-wall", "90"))
        finally:
            signal.signal(signal.SIGXFSZ, previous)
        procs.append(daemon)
        with MissionClient(f"udpout:127.0.0.1:{gcs_port}", timeout_s=0.5, retries=10) as gcs:
            wait_for_daemon(gcs, 30.0)
            gcs.upload(load_items(MISSIONS / "square.yaml"))
            start_when_flying(gcs, time.monotonic() + 30.0)
            (csv_path,) = log_dir.glob("flight-*.csv")
            rows_before = csv_path.read_text(encoding="utf-8").count("\n")
            if mounted:
                filled = fill(log_dir / "filler")
                how = f"tmpfs full ({filled} bytes of filler)"
            else:
                size = csv_path.stat().st_size
                resource.prlimit(daemon.popen.pid, resource.RLIMIT_FSIZE, (size, size))
                how = f"RLIMIT_FSIZE {size} bytes"
            fly_until_complete(gcs, 60.0)
            assert gcs.reached[:4] == [0, 1, 2, 3]
            gcs.link.listen(time.monotonic() + 0.5)
            texts = log_texts(gcs.statustexts)
        assert daemon.stop(10.0) == 0
        summary = summary_of(daemon, 5.0)
        rows_after = csv_path.read_text(encoding="utf-8").count("\n")
        tlog_size = next(log_dir.glob("flight-*.tlog")).stat().st_size
    counters = summary["counters"]
    print(
        f"\nlog disk full ({how}): rows {rows_before} at the start of the mission, {rows_after}"
        f" on disk, {counters.get('flight_log_rows_lost')} lost; tlog {tlog_size} bytes; GCS"
        f" texts about logs {texts}; counters"
        f" { {k: v for k, v in counters.items() if 'log' in k} }"
    )
    assert len(texts) == 1, texts
    assert "stopped" in texts[0]
    assert counters["flight_log_write_errors"] == 1
    assert counters["flight_log_rows_lost"] > 100  # the rest of the square was not logged
    assert counters["tlog_write_errors"] == 1
    assert summary["commanded_ticks"] > rows_after  # the ticks went on without the log
    faults = [e for e in map(json_event, rest_of(daemon)) if e and e["msg"] == "write fault"]
    assert sorted(e["counter"] for e in faults) == ["flight_log_write_errors", "tlog_write_errors"]


def rest_of(proc: Proc) -> list[str]:
    """Every stderr line of the (stopped) ``proc``."""
    lines = list(proc.stderr.seen)
    while (line := proc.stderr.lines.get(timeout=5.0)) is not None:
        lines.append(line)
    return lines


def test_a_corrupt_mission_file_is_kept_and_every_gcs_is_told(
    tmp_path: Path, procs: list[Proc]
) -> None:
    mission = tmp_path / "mission.json"
    garbage = b'{"version": 1, "items": [{"seq": 0, \x00\xff torn'
    mission.write_bytes(garbage)
    emulator, vehicle_port = start_emulator(lockstep=False)
    procs.append(emulator)
    gcs_port = free_udp_port()
    config = write_config(
        tmp_path / "offboard.yaml",
        {
            "link": {"gcs_url": f"udpin:127.0.0.1:{gcs_port}"},
            "mission": {"storage_path": str(mission)},
        },
    )
    daemon = start_daemon(config, vehicle_port, tmp_path / "logs", extra=("--no-arm",))
    procs.append(daemon)

    def said(text: str) -> bool:
        event = json_event(text) or {}
        return event.get("msg") == "statustext" and "vehicle:" in str(event.get("text"))

    daemon.stderr.wait_for(said, 30.0)  # a later STATUSTEXT went out (to nobody) meanwhile
    url = f"udpout:127.0.0.1:{gcs_port}"
    delays_s = []
    for _ in range(2):  # the first GCS, then a second one beside it
        with GroundLink(url, Peer(1, 191)) as link:
            start = time.monotonic()
            link.heartbeat()
            told = link.wait_for(
                lambda t: any("Mission file corrupt" in x.text for x in t.texts), start + 1.0
            )
            assert told, [x.text for x in link.telemetry.texts]
            text = next(x for x in link.telemetry.texts if "Mission file corrupt" in x.text)
            delays_s.append(text.at_s - start)
    with MissionClient(url, timeout_s=0.5, retries=10) as gcs:
        status = gcs.status()
        items = gcs.download()
    kept = sorted(tmp_path.glob("mission.json.corrupt-*"))
    print(f"\ncorrupt mission file: told in {[round(d * 1000) for d in delays_s]} ms; kept {kept}")
    assert items == []
    assert status.mission_state == MISSION_STATE_NO_MISSION
    assert len(kept) == 1
    assert kept[0].read_bytes() == garbage
    assert not mission.exists()
    assert daemon.stop(10.0) == 0
