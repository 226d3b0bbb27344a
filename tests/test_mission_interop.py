"""A real ground-station library from PyPI (MAVSDK-Python, its wheel carries the C++ core)
uploads to and downloads from the daemon, as it would from an autopilot.

How the daemon presents on its GCS link: it relays the vehicle's HEARTBEAT (compid 1,
autopilot != MAV_AUTOPILOT_INVALID), so MAVSDK/QGC take compid 1 as the autopilot and send
missions there; the daemon answers the mission protocol (and the mission commands) for
compid 1 as well as for its own 191. Skipped when ``mavsdk`` is not installed.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from offboard.core.mission import items as it
from offboard.mission.client import MissionClient
from offboard.mission.files import load_items
from tests.loop_harness import Proc, start_daemon, start_emulator, write_config

mavsdk = pytest.importorskip("mavsdk")
mission_raw = pytest.importorskip("mavsdk.plugins.mission_raw")

MISSION_STATE_ACTIVE = 3
MISSION_STATE_PAUSED = 4
MISSIONS = Path(__file__).resolve().parents[1] / "config" / "missions"


@pytest.fixture
def daemon_gcs_port(tmp_path: Path) -> Iterator[int]:
    emulator, vehicle_port = start_emulator(lockstep=False)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        gcs_port: int = probe.getsockname()[1]
    config = write_config(
        tmp_path / "offboard.yaml",
        {
            "link": {"gcs_url": f"udpin:127.0.0.1:{gcs_port}"},
            "reference": {"kind": "hold", "position_m": [0.0, 0.0, 10.0]},
            "mission": {"storage_path": str(tmp_path / "mission.json")},
        },
    )
    daemon: Proc = start_daemon(config, vehicle_port, tmp_path / "logs", extra=("--max-wall", "60"))
    try:
        yield gcs_port
    finally:
        daemon.stop(10.0)
        emulator.stop(10.0)


def to_mavsdk(raw: it.RawItem) -> Any:
    return mission_raw.mission_raw.MissionItem(
        raw.seq, raw.frame, raw.command, 1 if raw.seq == 0 else 0, raw.autocontinue,
        raw.param1, raw.param2, raw.param3, raw.param4, raw.x, raw.y, raw.z, 0,
    )  # fmt: skip


def test_mavsdk_uploads_and_downloads_through_the_daemon(daemon_gcs_port: int) -> None:
    sdk = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    )
    try:
        assert sdk.add_any_connection(f"udpout://127.0.0.1:{daemon_gcs_port}") == 0
        system = sdk.first_autopilot(15.0)
        assert system is not None, "MAVSDK found no autopilot on the daemon's GCS link"
        plugin = mission_raw.MissionRaw(system)
        square = load_items(MISSIONS / "square.yaml")
        plugin.upload_mission([to_mavsdk(r) for r in square])
        got = plugin.download_mission()
        assert [(g.seq, g.command, g.x, g.y) for g in got] == [
            (r.seq, r.command, r.x, r.y) for r in square
        ]
        outside = [*square[:3], it.raw_waypoint(3, 0.0, 900.0, -10.0)]
        with pytest.raises(mission_raw.mission_raw.MissionRawError):
            plugin.upload_mission([to_mavsdk(r) for r in outside])
        with MissionClient(f"udpout:127.0.0.1:{daemon_gcs_port}", timeout_s=0.5) as ours:
            kept = ours.download()
            assert len(kept) == 4
            assert all(a.same_content(b) for a, b in zip(square, kept, strict=True))
            # MAVSDK starts and pauses with DO_SET_MODE (PX4 AUTO.MISSION / AUTO.LOITER).
            deadline = time.monotonic() + 10.0
            while True:
                try:
                    plugin.start_mission()
                    break
                except mission_raw.mission_raw.MissionRawError:
                    if time.monotonic() > deadline:  # not commanding yet: try again
                        raise
                    ours.receive(("HEARTBEAT",), time.monotonic() + 0.2)
            assert ours.status().mission_state == MISSION_STATE_ACTIVE
            plugin.pause_mission()
            assert ours.status().mission_state == MISSION_STATE_PAUSED
    finally:
        sdk.destroy()
