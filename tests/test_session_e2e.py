"""The vehicle session flown for real: emulator and daemon as processes, real time, over UDP.

The operator is :class:`offboard.operator.link.GroundLink` (the client of ``offboard arm``
and friends) on the daemon's GCS link; the emulator's own events are read from its stderr.
The same flights, many times over, are ``offboard-sim trials`` (its figures are the note's).
"""

from __future__ import annotations

import functools
import os
import signal
import threading
from pathlib import Path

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


def test_twelve_ground_starts_take_off_hold_land_and_disarm(tmp_path: Path) -> None:
    """12 times: arm, takeoff to 5 m, hold 5 s, land, disarm (6 at a time, real time; 20 at 10 m
    and 10 s: ``offboard-sim trials ground-starts --count 20``)."""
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


def test_twenty_arms_at_5_and_20_percent_loss_never_fail_safe(tmp_path: Path) -> None:
    """20 arm/disarm cycles at 5 % and at 20 % datagram loss on the vehicle link (both ways):
    no command-loss failsafe between an ARM and the first command."""
    results: dict[str, ArmingFigures] = {}

    def lossy(loss: float) -> None:
        results[f"loss {loss}"] = arming(tmp_path / f"arming-{loss}", loss, tries=20)

    threads = [threading.Thread(target=lossy, args=(loss,)) for loss in (0.05, 0.2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(300.0)
    assert len(results) == 2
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


def _failsafe_then_watch(workdir: Path, out: dict[str, object]) -> None:
    """Take off, freeze the daemon past the vehicle's command-loss timeout, let it go."""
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


def _crash_then_watch(workdir: Path, out: dict[str, object]) -> None:
    """Take off; a motor fails in the hover; the vehicle falls; nobody arms for 60 s; then an
    operator clears the latch and may arm again."""
    with on_the_ground(workdir, ("--motor-failure", "1@14")) as (sitl, link):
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


def test_no_automatic_arm_after_a_vehicle_failsafe_or_a_crash(tmp_path: Path) -> None:
    out: dict[str, object] = {}

    def crash_case() -> None:
        try:
            _crash_then_watch(tmp_path / "crash", out)
        except AssertionError as err:  # shown by the main thread
            out["crash_error"] = err

    crash = threading.Thread(target=crash_case)
    crash.start()
    _failsafe_then_watch(tmp_path / "failsafe", out)
    crash.join(200.0)
    print(f"\n{out}")
    assert "crash_error" not in out, out["crash_error"]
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
