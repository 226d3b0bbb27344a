"""End to end: ``offboard-sim`` (lockstep) and ``offboard run`` as processes; missions are
uploaded over the daemon's GCS link with our client, started, and flown.

A 4-waypoint square must produce MISSION_ITEM_REACHED for every waypoint (the executor only
sends it with the vehicle inside the acceptance radius), then the paper's helix as one
MAV_CMD_USER_1 item must be tracked, then a NAV_LAND item lands. Figures are printed (``-s``).
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest

from offboard.mission.client import CommandFailedError, MissionClient
from offboard.mission.files import items_from_yaml, load_items
from tests.loop_harness import Proc, read_flight_log, start_daemon, start_emulator, write_config

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "config" / "missions"
MISSION_STATE_COMPLETE = 5


@pytest.fixture
def procs() -> Iterator[list[Proc]]:
    started: list[Proc] = []
    yield started
    for proc in started:
        proc.stop(5.0)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
        return port


def wait_for_daemon(gcs: MissionClient, timeout_s: float) -> None:
    """Announce ourselves until the daemon's HEARTBEAT (compid 191) comes back."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        gcs.heartbeat()
        if gcs.receive(("HEARTBEAT",), time.monotonic() + 0.3) is not None:
            return
    raise TimeoutError("no HEARTBEAT from the daemon on its GCS link")


def start_when_flying(gcs: MissionClient, deadline_s: float) -> None:
    """MISSION_START, repeated while the daemon is not commanding yet (TEMPORARILY_REJECTED)."""
    while True:
        try:
            gcs.command(300, [0, 0])
            return
        except CommandFailedError as err:
            if err.result != 1 or time.monotonic() > deadline_s:
                raise
        gcs.receive(("HEARTBEAT",), time.monotonic() + 0.2)


def fly_until_complete(gcs: MissionClient, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        msg = gcs.receive(("MISSION_CURRENT",), deadline)
        if msg is None:
            raise TimeoutError(f"mission not complete; reached {gcs.reached}")
        if msg.mission_state == MISSION_STATE_COMPLETE:
            return


def test_square_and_helix_missions_are_flown(tmp_path: Path, procs: list[Proc]) -> None:
    emulator, vehicle_port = start_emulator(lockstep=True)
    procs.append(emulator)
    gcs_port = free_udp_port()
    config = write_config(
        tmp_path / "offboard.yaml",
        {
            "daemon": {"clock": "lockstep"},
            "link": {"gcs_url": f"udpin:127.0.0.1:{gcs_port}"},
            "reference": {"kind": "hold", "position_m": [0.0, 0.0, 10.0]},
            "mission": {"storage_path": str(tmp_path / "mission.json")},
        },
    )
    log_dir = tmp_path / "logs"
    daemon = start_daemon(config, vehicle_port, log_dir, extra=("--max-wall", "120"))
    procs.append(daemon)
    with MissionClient(f"udpout:127.0.0.1:{gcs_port}", timeout_s=0.5, retries=10) as gcs:
        wait_for_daemon(gcs, 30.0)
        square = load_items(MISSIONS / "square.yaml")
        up = gcs.upload(square)
        start_when_flying(gcs, time.monotonic() + 30.0)
        fly_until_complete(gcs, 60.0)
        assert gcs.reached[:4] == [0, 1, 2, 3]
        helix = load_items(MISSIONS / "helix.yaml")
        up_helix = gcs.upload(helix)
        gcs.reached.clear()
        gcs.command(300, [0, 0])
        fly_until_complete(gcs, 60.0)
        assert gcs.reached == [0, 1]
        gcs.upload(items_from_yaml("items:\n  - land: {}\n"))
        gcs.reached.clear()
        gcs.command(300, [0, 0])
        fly_until_complete(gcs, 60.0)
        assert gcs.reached == [0]
        assert "Landed" in gcs.statustexts
    daemon.stop(10.0)
    rows = [r for r in read_flight_log(log_dir) if r["verdict"] == "command"]

    def error_m(r: dict[str, str]) -> float:
        axes = ("north", "east", "down")
        return math.sqrt(sum((float(r[f"{a}_m"]) - float(r[f"ref_{a}_m"])) ** 2 for a in axes))

    corners = [(5.0, 0.0), (5.0, 5.0), (0.0, 5.0), (0.0, 0.0)]  # north, east (model y = -east)
    corner_errors = []
    for cn, ce in corners:
        hold = [
            r
            for r in rows
            if abs(float(r["ref_north_m"]) - cn) < 1e-6
            and abs(float(r["ref_east_m"]) - ce) < 1e-6
            and abs(float(r["ref_down_m"]) + 10.0) < 1e-6
        ]
        assert hold, f"the reference never held corner {(cn, ce)}"
        corner_errors.append(max(error_m(r) for r in hold[-5:]))
    climbing = [i for i, r in enumerate(rows) if -float(r["ref_down_m"]) > 10.001]
    top = next(i for i in climbing if -float(rows[i]["ref_down_m"]) >= 16.27)
    on_helix = rows[climbing[0] : top]  # the helix climbs 10 -> 16.28 m; the land comes after
    assert len(on_helix) > 600
    t0 = float(on_helix[0]["t_s"])
    settled = [r for r in on_helix if float(r["t_s"]) >= t0 + 10.0]
    rms_all = math.sqrt(sum(error_m(r) ** 2 for r in on_helix) / len(on_helix))
    rms_settled = math.sqrt(sum(error_m(r) ** 2 for r in settled) / len(settled))
    tilt = max(max(abs(float(r["roll_deg"])), abs(float(r["pitch_deg"]))) for r in rows)
    print(
        f"\nmission e2e: square upload {up.duration_s * 1000:.0f} ms, helix upload"
        f" {up_helix.duration_s * 1000:.0f} ms; error at the end of each corner hold"
        f" {', '.join(f'{e * 100:.1f}' for e in corner_errors)} cm; helix RMS"
        f" {rms_all * 100:.2f} cm (after 10 s {rms_settled * 100:.2f} cm); max tilt {tilt:.2f} deg"
    )
    landed_z_m = -float(rows[-1]["down_m"])
    print(f"landed at z = {landed_z_m * 100:.1f} cm")
    assert abs(landed_z_m) < 0.15
    assert max(corner_errors) < 0.3
    assert rms_settled < 0.03
    assert tilt < 5.5


def test_a_daemon_restart_restores_the_mission(tmp_path: Path, procs: list[Proc]) -> None:
    emulator, vehicle_port = start_emulator(lockstep=False)
    procs.append(emulator)
    gcs_port = free_udp_port()
    config = write_config(
        tmp_path / "offboard.yaml",
        {
            "link": {"gcs_url": f"udpin:127.0.0.1:{gcs_port}"},
            "daemon": {"arm_on_start": False},
            "mission": {"storage_path": str(tmp_path / "mission.json")},
        },
    )
    url = f"udpout:127.0.0.1:{gcs_port}"
    raw = [*load_items(MISSIONS / "square.yaml"), *load_items(MISSIONS / "helix.yaml")]
    raw = [replace(r, seq=i) for i, r in enumerate(raw)]
    first = start_daemon(config, vehicle_port, tmp_path / "logs1", extra=("--max-wall", "60"))
    procs.append(first)
    with MissionClient(url, timeout_s=0.5, retries=10) as gcs:
        gcs.upload(raw)
    assert first.stop(10.0) == 0
    second = start_daemon(config, vehicle_port, tmp_path / "logs2", extra=("--max-wall", "60"))
    procs.append(second)
    with MissionClient(url, timeout_s=0.5, retries=10) as gcs:
        got = gcs.download()
        status = gcs.status()
    assert len(got) == len(raw)
    assert all(a.same_content(b) for a, b in zip(raw, got, strict=True))
    assert status.total == len(raw)
    assert status.mission_state == 2  # MISSION_STATE_NOT_STARTED
