"""The vehicle session flown for real: emulator and daemon as processes, real time, over UDP.

The operator is :class:`offboard.operator.link.GroundLink` (the client of ``offboard arm``
and friends) on the daemon's GCS link; the emulator's own events are read from its stderr.
The same flights, many times over, are ``offboard-sim trials`` (its figures are the note's).
"""

from __future__ import annotations

import functools
import os
import signal
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from offboard.config import Config
from offboard.core.session.modes import SessionState
from offboard.mavlink.messages.enums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_USER_2,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
)
from offboard.operator.link import GroundLink
from sim.trials import (
    ArmingFigures,
    EmulatorEvents,
    FlightWatch,
    arm_when_ready,
    arming,
    command,
    ground_start,
    on_the_ground,
    run_parallel,
    session_state,
    vehicle_armed,
    watch_until,
)

pytestmark = pytest.mark.slow

CONFIG = Config()


GROUND_STARTS = 12
PARALLEL = 6
ALTITUDE_M = 5.0
HOLD_S = 5.0
"""The tests' ground starts climb to 5 m and hold 5 s (the whole ramp, hold and landing, at
half the wall time of ``offboard-sim trials ground-starts``' 10 m and 10 s)."""
BESIDE_TIMEOUT_S = 300.0


@pytest.fixture(scope="module")
def beside(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Future[Any]]]:
    """The failsafe and crash watches (60 s each) and the lossy arming cycles, started at once
    in threads: they fly beside the ground starts, which ask for them first. Each is an
    emulator and a daemon mostly waiting; run one after the other they took 130 s of CI."""
    root = tmp_path_factory.mktemp("beside")
    with ThreadPoolExecutor(max_workers=4) as pool:
        yield {
            "failsafe": pool.submit(_failsafe_then_watch, root / "failsafe"),
            "crash": pool.submit(_crash_then_watch, root / "crash"),
            "loss 0.05": pool.submit(arming, root / "arming-0.05", 0.05, tries=20),
            "loss 0.2": pool.submit(arming, root / "arming-0.2", 0.2, tries=20),
        }


def test_twelve_ground_starts_take_off_hold_land_and_disarm(
    tmp_path: Path, beside: dict[str, Future[Any]]
) -> None:
    """12 times: arm, takeoff to 5 m, hold 5 s, land, disarm (6 at a time, real time; 20 at 10 m
    and 10 s: ``offboard-sim trials ground-starts --count 20``); the watches and the arming
    cycles of ``beside`` fly meanwhile."""
    flights = run_parallel(
        [
            functools.partial(ground_start, tmp_path / f"start-{i:02d}", ALTITUDE_M, HOLD_S)
            for i in range(GROUND_STARTS)
        ],
        PARALLEL,
    )
    for i, flight in enumerate(flights):
        print(f"\nground start {i}: {flight}")
    for flight in flights:
        assert flight.error == ""
        assert flight.armed
        assert flight.reached_hold
        assert flight.landed
        assert flight.disarmed
        assert flight.crashes == 0
        assert flight.failsafes == 0
        assert flight.peak_tilt_deg <= 10.0
        assert 0.9 * ALTITUDE_M <= flight.max_height_m <= ALTITUDE_M + 0.6
        assert flight.max_climb_m_s <= CONFIG.session.climb_speed_m_s
        assert flight.touchdown_m_s is not None
        assert flight.touchdown_m_s <= CONFIG.session.land_speed_m_s + 0.2


def test_twenty_arms_at_5_and_20_percent_loss_never_fail_safe(
    beside: dict[str, Future[Any]],
) -> None:
    """20 arm/disarm cycles at 5 % and at 20 % datagram loss on the vehicle link (both ways):
    no command-loss failsafe between an ARM and the first command."""
    results: dict[str, ArmingFigures] = {
        name: beside[name].result(BESIDE_TIMEOUT_S) for name in ("loss 0.05", "loss 0.2")
    }
    for name, figures in results.items():
        print(f"{name}: {figures}")
        assert figures.error == ""
        assert figures.arms_accepted == 20
        assert figures.disarms_accepted == 20
        assert figures.vehicle_arms == 20
        assert figures.failsafes == 0  # never between ARM and the first command


def _up(link: GroundLink, altitude_m: float) -> FlightWatch:
    """Arm, take off to ``altitude_m`` and wait for the hold."""
    watch = FlightWatch()
    assert link.settle(link.now() + 20.0)
    assert arm_when_ready(link) == MAV_RESULT_ACCEPTED
    takeoff = command(link, MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, altitude_m))
    assert takeoff == MAV_RESULT_ACCEPTED
    assert watch_until(link, watch, lambda t: session_state(t) is SessionState.HOLD, 30.0)
    return watch


def _failsafe_then_watch(workdir: Path) -> dict[str, object]:
    """Take off, freeze the daemon past the vehicle's command-loss timeout, let it go."""
    out: dict[str, object] = {}
    with on_the_ground(workdir, ()) as (sitl, link):
        watch = _up(link, 3.0)
        os.kill(sitl.daemon.pid, signal.SIGSTOP)  # the daemon hangs: no commands for 1.5 s
        link.listen(link.now() + 1.5)
        os.kill(sitl.daemon.pid, signal.SIGCONT)
        out["failsafe_state"] = watch_until(
            link, watch, lambda t: session_state(t) is SessionState.VEHICLE_FAILSAFE, 10.0
        )
        out["failsafe_landed"] = watch_until(link, watch, lambda t: vehicle_armed(t) is False, 30.0)
        watch_until(link, watch, lambda t: False, 60.0)  # 60 s in which nobody asks to arm
        out["failsafe_session"] = session_state(link.telemetry)
        out["failsafe_events"] = EmulatorEvents.read(sitl.emulator_err)
    return out


def _crash_then_watch(workdir: Path) -> dict[str, object]:
    """Take off; a motor fails in the hover; the vehicle falls; nobody arms for 60 s; then an
    operator clears the latch and may arm again. (The motor fails 30 s after the emulator
    starts: started beside the ground starts, a daemon took 12.5 s to come up.)"""
    out: dict[str, object] = {}
    with on_the_ground(workdir, ("--motor-failure", "1@30")) as (sitl, link):
        watch = _up(link, 4.0)
        out["crash_state"] = watch_until(
            link, watch, lambda t: session_state(t) is SessionState.CRASHED, 30.0
        )
        watch_until(link, watch, lambda t: False, 60.0)
        out["crash_session"] = session_state(link.telemetry)
        out["crash_events"] = EmulatorEvents.read(sitl.emulator_err)
        out["arm_while_latched"] = command(link, MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
        out["clear"] = command(link, MAV_CMD_USER_2)
        out["standby_after_clear"] = watch_until(
            link, watch, lambda t: session_state(t) is SessionState.STANDBY, 3.0
        )
    return out


def test_no_automatic_arm_after_a_vehicle_failsafe_or_a_crash(
    beside: dict[str, Future[Any]],
) -> None:
    out = {
        **beside["failsafe"].result(BESIDE_TIMEOUT_S),
        **beside["crash"].result(BESIDE_TIMEOUT_S),
    }
    print(f"\n{out}")
    assert out["failsafe_state"] is True  # the daemon saw the vehicle's failsafe
    assert out["failsafe_landed"] is True
    assert out["failsafe_session"] is SessionState.STANDBY
    failsafe = out["failsafe_events"]
    assert isinstance(failsafe, EmulatorEvents)
    assert failsafe.failsafes == 1
    assert failsafe.arms == 1  # the operator's; zero automatic arms after it
    assert out["crash_state"] is True
    assert out["crash_session"] is SessionState.CRASHED
    crashed = out["crash_events"]
    assert isinstance(crashed, EmulatorEvents)
    assert crashed.crashes >= 1
    assert crashed.arms == 1
    assert out["arm_while_latched"] == MAV_RESULT_DENIED
    assert out["clear"] == MAV_RESULT_ACCEPTED
    assert out["standby_after_clear"] is True
