"""MAVProxy (PyPI) uploads a QGC WPL mission in a global frame to the mission service
presented as the autopilot (compid 1), with a configured home; skipped without MAVProxy.

MAVProxy always scales MISSION_ITEM_INT x/y by 1e7 (degrees), also for local frames where
common.xml says metres * 1e4; a local-frame file uploaded with it therefore arrives 1000x
too far out and is refused by the geofence (tested too: refused, old mission kept).
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from offboard.config import Config, MissionConfig
from offboard.core.mission import items as it
from offboard.core.mission.persistence import MemoryMissionStore
from offboard.core.mission.service import MissionService
from offboard.daemon.mission_endpoint import MissionServer
from offboard.mission.client import MissionClient
from tests.loop_harness import Proc

_BESIDE = Path(sys.executable).parent / "mavproxy.py"
MAVPROXY = str(_BESIDE) if _BESIDE.exists() else shutil.which("mavproxy.py")
pytestmark = pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed")
MISSIONS = Path(__file__).resolve().parents[1] / "config" / "missions"
HOME = (47.397742, 8.545594, 488.0)


@pytest.fixture
def autopilot() -> Iterator[tuple[MissionServer, MissionService]]:
    mission = replace(
        MissionConfig(),
        home_latitude_deg=HOME[0],
        home_longitude_deg=HOME[1],
        home_altitude_m=HOME[2],
    )
    service = MissionService(
        Config().replace(mission=mission), time.monotonic(), MemoryMissionStore()
    )
    state = np.zeros(12)
    state[4] = 10.0
    server = MissionServer(
        service,
        "udpin:127.0.0.1:0",
        1,
        1,
        heartbeat_autopilot=0,  # MAV_AUTOPILOT_GENERIC
    ).start()
    yield server, service
    server.stop()


def mavproxy_load(port: int, path: Path, state_dir: Path) -> str:
    """``wp load`` with MAVProxy; returns its MISSION_ACK line."""
    assert MAVPROXY is not None
    argv = [
        MAVPROXY, f"--master=udpout:127.0.0.1:{port}", "--source-system=255",
        "--source-component=190", "--target-system=1", "--target-component=1",
        "--non-interactive", "--default-modules=wp", f"--cmd=wp load {path}",
        f"--state-basedir={state_dir}",
    ]  # fmt: skip
    proc = Proc(argv, env={**os.environ, "MAVLINK20": "1"})
    try:
        return proc.stdout.wait_for(lambda line: "MISSION_ACK" in line, 30.0)
    finally:
        proc.stop(5.0)


def test_mavproxy_uploads_a_global_mission(
    autopilot: tuple[MissionServer, MissionService], tmp_path: Path
) -> None:
    server, service = autopilot
    ack = mavproxy_load(server.port, MISSIONS / "square_global.waypoints", tmp_path)
    assert "ACCEPTED" in ack
    with server.lock:
        mission = service.mission
    assert mission.count == 4
    corners = [
        (i.position.north_m, i.position.east_m, i.position.down_m)
        for i in mission.items
        if isinstance(i, it.Waypoint)
    ]
    expected = [(5, 0, -10), (5, 5, -10), (0, 5, -10), (0, 0, -10)]
    assert np.allclose(corners, expected, atol=0.02)
    bad = mavproxy_load(server.port, MISSIONS / "square.waypoints", tmp_path)
    assert "INVALID_PARAM5_X" in bad
    with server.lock:
        assert service.mission is mission
    with MissionClient(f"udpout:127.0.0.1:{server.port}", 1, 1, timeout_s=0.5) as ours:
        assert [r.frame for r in ours.download()] == [it.FRAME_GLOBAL_RELATIVE_ALT] * 4
