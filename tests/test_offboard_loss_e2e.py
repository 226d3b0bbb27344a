"""The daemon killed in flight: each autopilot's own offboard-loss behaviour takes over at the
time its parameter says.

Real processes in real time over UDP on 127.0.0.1: ``offboard-sim serve --autopilot ...``
with a non-default loss time, ``offboard run --arm`` flying the configured hover, then
``kill -9`` of the daemon (no goodbye on the link). PX4 (COM_OF_LOSS_T 0.8 s,
COM_OBL_RC_ACT 4) must enter its failsafe, AUTO.LAND, 0.8 s after the last setpoint;
ArduPilot (GUID_TIMEOUT 2 s) must level with zero climb rate 2 s after it, staying in
GUIDED_NOGPS. The emulator says each in a STATUSTEXT with the time since the last setpoint
(sim time, within a physics step of 2.5 ms), printed on its stderr.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import re
import signal
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from offboard.config import Config
from offboard.mavlink.ardupilot_modes import CopterMode
from offboard.mavlink.px4_modes import LAND_MODE
from offboard_tools.sitl import sitl_processes, write_config

PHYSICS_STEP_S = 0.0025
CASES = {
    "px4": (
        ("--autopilot", "px4", "--param", "COM_OF_LOSS_T=0.8", "--param", "COM_OBL_RC_ACT=4"),
        0.8,
        re.compile(r"Failsafe: offboard signal lost for ([0-9.]+) s, auto\.land"),
    ),
    "ardupilot": (
        (
            "--autopilot", "ardupilot", "--param", "GUID_OPTIONS=8",
            "--param", "ATC_ANGLE_BOOST=0", "--param", "GUID_TIMEOUT=2",
        ),
        2.0,
        re.compile(r"guided timeout: levelling \(([0-9.]+) s\)"),
    ),
}  # fmt: skip


def _wait_for(what: str, check: Callable[[], bool], timeout_s: float) -> None:
    """Poll ``check`` every 20 ms until it holds (the processes write files: no event to
    wait on); fail naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not check():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.02)


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8") if path.exists() else ""


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", sorted(CASES))
def test_daemon_killed_the_autopilots_own_loss_behaviour_fires_on_time(
    autopilot: str, tmp_path: Path
) -> None:
    args, loss_s, pattern = CASES[autopilot]
    base = Config()
    config = base.replace(
        daemon=dataclasses.replace(base.daemon, clock="realtime", log_dir=str(tmp_path / "logs")),
        link=dataclasses.replace(base.link, gcs_url="none"),
        mission=dataclasses.replace(base.mission, storage_path=str(tmp_path / "mission.json")),
    )
    config_path = write_config(config, tmp_path / "offboard.yaml")
    emulator_log = tmp_path / "emulator.csv"
    with sitl_processes(
        config_path,
        tmp_path,
        duration_s=120.0,
        max_wall_s=120.0,
        lockstep=False,
        emulator_args=(*args, "--log", str(emulator_log)),
        capture_daemon_stdout=False,
    ) as sitl:
        emulator_err = sitl.emulator_err
        _wait_for("the vehicle to be armed", lambda: ": armed" in _text(emulator_err), 30.0)
        time.sleep(2.0)  # two seconds of offboard flight
        assert pattern.search(_text(emulator_err)) is None, _text(emulator_err)
        sitl.daemon.send_signal(signal.SIGKILL)
        killed_s = time.monotonic()
        _wait_for(
            "the loss behaviour", lambda: pattern.search(_text(emulator_err)) is not None, 10.0
        )
        seen_s = time.monotonic() - killed_s
        match = pattern.search(_text(emulator_err))
        if match is None:
            pytest.fail("no loss text")
        since_s = float(match.group(1))
        print(f"\n{autopilot}: loss after {since_s:.3f} s of sim time (configured {loss_s} s), "
              f"seen {seen_s:.2f} s after the kill")  # fmt: skip
        assert abs(since_s - loss_s) <= 2 * PHYSICS_STEP_S + 0.005
        assert seen_s <= loss_s + 0.5
        time.sleep(2.0)  # then: PX4 descending in AUTO.LAND; ArduPilot level, zero climb
    rows = list(csv.DictReader(emulator_log.open(encoding="utf-8")))
    last = rows[-1]
    if autopilot == "px4":
        assert int(last["mode"]) == LAND_MODE, last  # AUTO.LAND, flown by the vehicle
        assert float(last["zd_m_s"]) < -0.2, last  # descending
    else:
        assert int(last["mode"]) == CopterMode.GUIDED_NOGPS, last
        assert abs(math.degrees(float(last["phi_rad"]))) < 1.0, last
        assert abs(math.degrees(float(last["theta_rad"]))) < 1.0, last
        assert abs(float(last["zd_m_s"])) < 0.2, last  # zero climb rate
