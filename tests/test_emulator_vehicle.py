"""The emulator's pure vehicle core, driven directly with decoded messages and sim time."""

from __future__ import annotations

import math
import weakref

import pytest

from offboard.config import Config, VehicleConfig
from offboard.core.model import VehicleParams
from offboard.errors import ConfigError
from offboard.mavlink.generic_autopilot import GenericMode
from offboard.mavlink.messages import (
    ActuatorTarget,
    BadFrame,
    CommandAck,
    CommandLong,
    EscStatus,
    Heartbeat,
    Peer,
    StatusText,
)
from offboard.mavlink.messages import StampedAttitude as Attitude
from offboard.mavlink.messages import StampedPosition as LocalPosition
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_GENERIC,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
    MAV_STATE_STANDBY,
    MAV_TYPE_QUADROTOR,
)
from offboard.mavlink.motors import GROUP_ACTUATOR, GROUP_MOTOR_SPEED
from sim.config import EmulatorConfig, emulator_config_from_mapping
from sim.plant_setup import gust_from_row, plant_setup
from sim.vehicle import ARM_DENIED_TEXT, Vehicle, VehicleSettings

DAEMON = Peer(1, 191)
VEHICLE = Peer(1, 1)
HOVER = VehicleParams.from_config(VehicleConfig()).hover_speed_rad_s
MAX_RAD_S = VehicleParams.from_config(VehicleConfig()).motor_max_rad_s[0]
TS_US = 50_000


def make(lockstep: bool = True, **emulator: object) -> Vehicle:
    config, emu = Config(), EmulatorConfig(**emulator)  # type: ignore[arg-type]
    settings = VehicleSettings.from_config(config, emu, lockstep=lockstep)
    return Vehicle(settings, plant_setup(config, emu, emu.physics_step_s))


SAID: weakref.WeakKeyDictionary[Vehicle, list[str]] = weakref.WeakKeyDictionary()
"""STATUSTEXTs that :func:`command` drained with its ACK, for :func:`texts`."""


def command(vehicle: Vehicle, cmd: int, *params: float, target: tuple[int, int] = (1, 1)) -> int:
    p = (*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
    vehicle.handle(CommandLong(DAEMON, Peer(*target), cmd, p))  # type: ignore[arg-type]
    out = vehicle.drain()
    SAID.setdefault(vehicle, []).extend(m.text for m in out if isinstance(m, StatusText))
    acks = [m for m in out if isinstance(m, CommandAck)]
    assert len(acks) == 1
    assert acks[0].target == DAEMON
    assert acks[0].source == VEHICLE
    return acks[0].result


def motors(vehicle: Vehicle, omega: list[float], stamp_us: int | None = None) -> bool:
    stamp = vehicle.expected_stamp_us if stamp_us is None else stamp_us
    controls = (*omega, 0.0, 0.0, 0.0, 0.0)
    return vehicle.handle(ActuatorTarget(DAEMON, VEHICLE, stamp, GROUP_MOTOR_SPEED, controls))


def texts(vehicle: Vehicle) -> list[str]:
    """Every STATUSTEXT since the last call, oldest first."""
    said = SAID.pop(vehicle, [])
    return said + [m.text for m in vehicle.drain() if isinstance(m, StatusText)]


def stream(vehicle: Vehicle, steps: int = 11, omega: list[float] | None = None) -> None:
    """Answer ``steps`` lockstep states with a motor command (idle by default)."""
    for _ in range(steps):
        motors(vehicle, [0.0] * 4 if omega is None else omega)
        vehicle.step(TS_US)


def arm(vehicle: Vehicle) -> None:
    """Stream idle commands for the 0.5 s arming needs (0.55 s), then arm."""
    stream(vehicle)
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED


def test_publish_state_order_and_stamps() -> None:
    vehicle = make()
    vehicle.step(3 * TS_US)
    vehicle.drain()
    vehicle.publish_state()
    out = vehicle.drain()
    assert [type(m) for m in out] == [Attitude, LocalPosition, EscStatus]
    assert isinstance(out[0], Attitude)
    assert isinstance(out[1], LocalPosition)
    assert isinstance(out[2], EscStatus)
    assert out[0].time_boot_ms == out[1].time_boot_ms == 150
    assert out[2].time_usec == 150_000
    assert vehicle.expected_stamp_us == 150_000


def test_frozen_in_the_air_until_armed() -> None:
    vehicle = make()
    assert vehicle.frozen
    stream(vehicle, 20)
    assert vehicle.plant.state[4] == 10.0
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED
    assert not vehicle.frozen
    assert vehicle.plant.time_s == 0.0  # its physics (gust schedules) start at the arm


def test_arm_disarm_results_and_heartbeat() -> None:
    vehicle = make(initial="ground")
    assert vehicle.heartbeat() == Heartbeat(
        VEHICLE,
        MAV_TYPE_QUADROTOR,
        MAV_AUTOPILOT_GENERIC,
        9,
        GenericMode.OFFBOARD,
        MAV_STATE_STANDBY,
    )
    arm(vehicle)
    assert vehicle.heartbeat().base_mode & 128
    assert vehicle.heartbeat().system_status == MAV_STATE_ACTIVE
    assert command(vehicle, 400, 0.0) == MAV_RESULT_ACCEPTED  # on the ground: fine
    assert not vehicle.armed
    assert command(vehicle, 400, 2.0) == MAV_RESULT_DENIED
    assert command(vehicle, 999) == MAV_RESULT_UNSUPPORTED
    vehicle.drain()
    vehicle.handle(CommandLong(DAEMON, Peer(2, 1), 400, (1.0, 0, 0, 0, 0, 0, 0)))
    assert vehicle.drain() == []
    assert not vehicle.armed
    assert vehicle.counters.not_addressed == 1


def test_broadcast_command_long_is_accepted() -> None:
    vehicle = make(initial="ground")
    stream(vehicle)
    assert command(vehicle, 400, 1.0, target=(0, 0)) == MAV_RESULT_ACCEPTED


def test_lockstep_stamp_matching_and_stale_commands() -> None:
    vehicle = make()
    arm(vehicle)
    vehicle.step(TS_US)
    now = vehicle.expected_stamp_us
    assert not motors(vehicle, [HOVER] * 4, stamp_us=now - TS_US)  # the previous state's
    assert not motors(vehicle, [HOVER] * 4, stamp_us=now + TS_US)  # from the future
    assert vehicle.counters.stale == 2
    assert motors(vehicle, [HOVER] * 4)
    assert vehicle.counters.accepted == 1


def test_motor_command_must_be_addressed_exactly() -> None:
    vehicle = make()
    arm(vehicle)
    controls = (HOVER, HOVER, HOVER, HOVER, 0.0, 0.0, 0.0, 0.0)
    for target in ((0, 0), (1, 0), (2, 1), (1, 191)):
        message = ActuatorTarget(DAEMON, Peer(*target), 0, GROUP_MOTOR_SPEED, controls)
        assert not vehicle.handle(message)
    assert vehicle.counters.not_addressed == 4
    assert vehicle.counters.accepted == 0


def test_invalid_and_disarmed_commands_advance_lockstep_but_are_not_applied() -> None:
    vehicle = make(initial="ground")
    assert motors(vehicle, [400.0] * 4)  # disarmed: counts for the step, not applied
    assert vehicle.counters.refused_disarmed == 1
    assert any("disarmed" in t for t in texts(vehicle))
    arm(vehicle)
    assert motors(vehicle, [math.inf, 0.0, 0.0, 0.0])
    assert motors(vehicle, [600.0, 0.0, 0.0, 0.0])  # above 4500 RPM
    stamp = vehicle.expected_stamp_us
    assert vehicle.handle(ActuatorTarget(DAEMON, VEHICLE, stamp, 5, (0.1,) * 8))
    assert vehicle.handle(ActuatorTarget(DAEMON, VEHICLE, stamp, GROUP_ACTUATOR, (0.1,) * 3))
    assert vehicle.counters.refused_invalid == 4
    assert vehicle.counters.accepted == 0
    vehicle.step(TS_US)
    assert vehicle.plant.landed
    assert any("refused" in t for t in texts(vehicle))


def test_refusal_texts_are_rate_limited_but_counted() -> None:
    vehicle = make(initial="ground")
    stream(vehicle, 50, omega=[10.0] * 4)
    assert vehicle.counters.refused_disarmed == 50
    refusals = [t for t in texts(vehicle) if "disarmed" in t]
    assert 2 <= len(refusals) <= 4  # 2.5 s of sim time, at most one a second


def test_failsafe_engages_after_timeout_latches_and_lands() -> None:
    vehicle = make(command_timeout_s=0.5)
    arm(vehicle)  # at 0.55 s
    for _ in range(4):
        motors(vehicle, [HOVER] * 4)
        vehicle.step(TS_US)
    texts(vehicle)  # last command at 0.7 s, now 0.75 s
    vehicle.step(9 * TS_US)  # 0.5 s since the last command: not yet
    assert not vehicle.failsafe
    vehicle.step(TS_US)
    assert vehicle.failsafe
    assert vehicle.heartbeat() == Heartbeat(
        VEHICLE,
        MAV_TYPE_QUADROTOR,
        MAV_AUTOPILOT_GENERIC,
        137,
        GenericMode.FAILSAFE_LAND,
        MAV_STATE_CRITICAL,
    )
    assert texts(vehicle) == ["FAILSAFE: no command 0.51 s, landing"]
    assert vehicle.counters.failsafes == 1
    assert motors(vehicle, [HOVER] * 4)  # latched: refused
    assert vehicle.counters.refused_failsafe == 1
    assert texts(vehicle) == ["cmd ignored, failsafe_land (1)"]
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED  # already armed
    while vehicle.armed and vehicle.time_us < 30_000_000:
        vehicle.step(TS_US)
    assert not vehicle.armed
    assert not vehicle.failsafe
    vehicle.step(TS_US)  # motors stopped: it settles
    assert vehicle.plant.landed
    assert vehicle.plant.state[4] == 0.0
    touchdown = vehicle.failsafe_touchdown_m_s
    assert touchdown is not None
    assert 0.5 < touchdown < 0.9  # the 0.7 m/s descent
    assert vehicle.time_us < 20_000_000
    assert any("failsafe landed" in t for t in texts(vehicle))
    assert vehicle.heartbeat().custom_mode == GenericMode.OFFBOARD
    assert vehicle.heartbeat().system_status == MAV_STATE_STANDBY
    arm(vehicle)  # re-arm on the ground


def test_forced_disarm_ends_the_failsafe_and_rearming_restarts_the_timer() -> None:
    vehicle = make(command_timeout_s=0.1)
    arm(vehicle)
    vehicle.step(4 * TS_US)
    assert vehicle.failsafe
    assert command(vehicle, 400, 0.0) == MAV_RESULT_DENIED  # in flight
    assert command(vehicle, 400, 0.0, 21196.0) == MAV_RESULT_ACCEPTED
    assert not vehicle.failsafe
    assert command(vehicle, 400, 1.0) == MAV_RESULT_DENIED  # the stream ended
    arm(vehicle)  # falling, but not yet on the ground
    assert not vehicle.failsafe
    vehicle.step(4 * TS_US)
    assert vehicle.failsafe


def test_message_interval_results() -> None:
    vehicle = make(lockstep=False)
    assert command(vehicle, 511, 30.0, 100_000.0) == MAV_RESULT_ACCEPTED
    assert command(vehicle, 511, 30.0, 500.0) == MAV_RESULT_DENIED  # above 1 kHz
    assert command(vehicle, 511, 30.0, math.nan) == MAV_RESULT_DENIED
    assert command(vehicle, 511, 147.0, 100_000.0) == MAV_RESULT_UNSUPPORTED
    assert command(vehicle, 511, math.nan, 100_000.0) == MAV_RESULT_UNSUPPORTED  # no crash
    assert command(vehicle, 511, 32.0, -1.0) == MAV_RESULT_ACCEPTED  # off
    vehicle.drain()
    sent: list[type] = []
    for now_us in range(0, 1_000_001, 10_000):
        vehicle.periodic(now_us)
        sent += [type(m) for m in vehicle.drain()]
    assert sent.count(Attitude) == 11
    assert sent.count(LocalPosition) == 0
    assert sent.count(Heartbeat) == 2
    assert sent.count(EscStatus) == 11


def test_bad_frames_counted() -> None:
    vehicle = make()
    for _ in range(5):
        vehicle.handle(BadFrame("noise"))
    assert vehicle.counters.bad_frames == 5


def test_gust_rows_convert_ned_frd_to_model_frame() -> None:
    gust = gust_from_row((1.0, 0.2, 1.0, 2.0, 3.0, 0.1, 0.2, 0.3))
    assert gust.force_n == (1.0, -2.0, -3.0)
    assert gust.torque_n_m == (0.1, -0.2, -0.3)
    assert gust_from_row((0.0, 1.0)).force_n == (0.0, 0.0, 0.0)


def test_config_disturbances_reach_the_plant() -> None:
    emu = EmulatorConfig(
        motor_max_rpm=(4500, 4500, 2700, 4500),
        mass_scale=1.2,
        motor_lag_s=0.03,
        wind_ned_m_s=(0.0, 3.0, 0.0),
        gust_std_m_s=1.0,
        noise_angle_deg=0.2,
    )
    setup = plant_setup(Config(), emu, 0.01)
    assert setup.true.motor_max_rad_s[2] == pytest.approx(2700 * math.pi / 30)
    assert setup.true.mass_kg == pytest.approx(4.8)
    assert setup.nominal.mass_kg == 4.0
    assert setup.options.substeps == 2
    assert setup.options.motor_time_constant_s == 0.03
    assert setup.options.wind is not None
    assert setup.options.wind.steady_m_s == (0.0, -3.0, 0.0)  # east is -y in the model
    assert setup.options.noise is not None
    assert setup.options.noise.angle_rad == pytest.approx(math.radians(0.2))


# ---------------------------------------------------------------- the command stream and arming
def mode_command(vehicle: Vehicle, mode: float, base: float = 1.0) -> int:
    return command(vehicle, MAV_CMD_DO_SET_MODE, base, mode)


def status(vehicle: Vehicle) -> tuple[bool, int, int]:
    hb = vehicle.heartbeat()
    return bool(hb.base_mode & 128), hb.custom_mode, hb.system_status


def test_arming_without_a_command_stream_is_denied_and_said() -> None:
    vehicle = make(initial="ground")
    vehicle.step(20 * TS_US)
    texts(vehicle)
    vehicle.handle(CommandLong(DAEMON, VEHICLE, 400, (1.0, 0, 0, 0, 0, 0, 0)))
    out = vehicle.drain()
    assert [m.result for m in out if isinstance(m, CommandAck)] == [MAV_RESULT_DENIED]
    assert [m.text for m in out if isinstance(m, StatusText)] == [ARM_DENIED_TEXT]
    assert not vehicle.armed
    assert vehicle.counters.arms_refused == 1
    assert vehicle.counters.arms_accepted == 0
    assert status(vehicle) == (False, GenericMode.OFFBOARD, MAV_STATE_STANDBY)


def test_arming_needs_arm_stream_s_of_commands_without_a_longer_gap() -> None:
    vehicle = make(initial="ground", arm_stream_s=0.5, command_timeout_s=0.5)
    stream(vehicle, 10)  # commands at 0 .. 0.45 s, now 0.5 s: 0.5 s of stream
    assert vehicle.stream_live()
    short = make(initial="ground", arm_stream_s=0.5, command_timeout_s=0.5)
    stream(short, 9)  # now 0.45 s
    assert command(short, 400, 1.0) == MAV_RESULT_DENIED
    stream(short, 1)  # now 0.5 s
    assert command(short, 400, 1.0) == MAV_RESULT_ACCEPTED
    assert short.counters.arms_refused == 1
    assert short.counters.arms_accepted == 1


def test_a_gap_longer_than_the_timeout_restarts_the_stream() -> None:
    vehicle = make(initial="ground", arm_stream_s=0.5, command_timeout_s=0.2)
    stream(vehicle, 8)  # 0 .. 0.35 s
    vehicle.step(5 * TS_US)  # 0.4 .. 0.6 s silent: the last command 0.3 s old
    assert command(vehicle, 400, 1.0) == MAV_RESULT_DENIED  # the stream ended
    stream(vehicle, 9)  # a new run from 0.65 s, now 1.1 s: 0.45 s
    assert command(vehicle, 400, 1.0) == MAV_RESULT_DENIED
    stream(vehicle, 1)
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED
    # a gap up to the timeout keeps a run going
    other = make(initial="ground", arm_stream_s=0.5, command_timeout_s=0.2)
    for _ in range(4):
        motors(other, [0.0] * 4)
        other.step(4 * TS_US)  # a command every 0.2 s
    assert other.stream_live()  # 0 .. 0.6 s, now 0.8 s


def test_arm_zero_stream_needs_one_recent_command() -> None:
    vehicle = make(initial="ground", arm_stream_s=0.0)
    assert command(vehicle, 400, 1.0) == MAV_RESULT_DENIED
    motors(vehicle, [0.0] * 4)
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED


def test_only_valid_addressed_fresh_commands_feed_the_stream() -> None:
    vehicle = make(initial="ground")
    controls = (0.0,) * 8
    for _ in range(20):
        stamp = vehicle.expected_stamp_us
        vehicle.handle(ActuatorTarget(DAEMON, Peer(1, 0), stamp, GROUP_MOTOR_SPEED, controls))
        vehicle.handle(ActuatorTarget(DAEMON, VEHICLE, stamp + 1000, GROUP_MOTOR_SPEED, controls))
        vehicle.handle(ActuatorTarget(DAEMON, VEHICLE, stamp, 7, controls))  # unknown group
        motors(vehicle, [math.nan, 0.0, 0.0, 0.0])
        vehicle.step(TS_US)
    c = vehicle.counters
    assert (c.not_addressed, c.stale, c.refused_invalid) == (20, 20, 40)
    assert not vehicle.stream_live()
    assert command(vehicle, 400, 1.0) == MAV_RESULT_DENIED


def test_idle_commands_while_disarmed_are_counted_quietly_and_advance_the_lockstep() -> None:
    vehicle = make()
    texts(vehicle)
    for _ in range(40):
        assert motors(vehicle, [0.0] * 4)  # counts for the step
        vehicle.step(TS_US)
    assert vehicle.counters.idle_disarmed == 40
    assert vehicle.counters.refused_disarmed == 0
    assert texts(vehicle) == []
    assert motors(vehicle, [0.0, 0.0, 1.0, 0.0])  # not idle: refused and said
    assert vehicle.counters.refused_disarmed == 1
    assert texts(vehicle) == ["cmd ignored, disarmed (1)"]
    actuator = ActuatorTarget(
        DAEMON, VEHICLE, vehicle.expected_stamp_us, GROUP_ACTUATOR, (0.0,) * 8
    )
    assert vehicle.handle(actuator)  # idle in the actuator convention too
    assert vehicle.counters.idle_disarmed == 41


def test_arm_while_armed_stays_accepted_without_a_stream() -> None:
    vehicle = make()
    arm(vehicle)
    stream(vehicle, 3, omega=[HOVER] * 4)
    vehicle.step(40 * TS_US)  # silence: the failsafe has it
    assert vehicle.failsafe
    assert not vehicle.stream_live()
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED
    assert vehicle.counters.arms_accepted == 1
    assert vehicle.failsafe


# ---------------------------------------------------------------- the failsafe
def failsafe_vehicle() -> Vehicle:
    """Armed at 10 m, hover commands for 0.2 s, then silence until the failsafe engages."""
    vehicle = make()
    arm(vehicle)
    stream(vehicle, 4, omega=[HOVER] * 4)
    vehicle.step(11 * TS_US)
    assert vehicle.failsafe
    texts(vehicle)
    return vehicle


def test_failsafe_is_reported_as_autopilots_do_and_ignores_commands_but_not_the_stream() -> None:
    vehicle = failsafe_vehicle()
    assert status(vehicle) == (True, GenericMode.FAILSAFE_LAND, MAV_STATE_CRITICAL)
    stream(vehicle, 30, omega=[HOVER] * 4)  # 1.5 s of ignored commands
    assert vehicle.counters.refused_failsafe == 30
    assert texts(vehicle) == ["cmd ignored, failsafe_land (1)", "cmd ignored, failsafe_land (21)"]
    assert vehicle.plant.state[5] < -0.5  # descending all the same
    assert vehicle.stream_live()


def test_failsafe_is_latched_against_land_and_hold() -> None:
    vehicle = failsafe_vehicle()
    stream(vehicle, 11)
    texts(vehicle)
    assert command(vehicle, MAV_CMD_NAV_LAND) == MAV_RESULT_DENIED
    assert command(vehicle, MAV_CMD_NAV_LOITER_UNLIM) == MAV_RESULT_DENIED
    assert mode_command(vehicle, GenericMode.HOLD) == MAV_RESULT_DENIED
    assert texts(vehicle) == [
        "land denied: failsafe latched",
        "mode hold denied: failsafe latched",
        "mode hold denied: failsafe latched",
    ]
    assert vehicle.failsafe


def test_do_set_mode_offboard_takes_the_vehicle_back_from_the_failsafe_on_a_live_stream() -> None:
    vehicle = failsafe_vehicle()
    assert mode_command(vehicle, GenericMode.OFFBOARD) == MAV_RESULT_DENIED
    assert texts(vehicle) == ["mode offboard denied: no command stream"]
    stream(vehicle, 11, omega=[HOVER] * 4)
    texts(vehicle)
    changes = vehicle.counters.mode_changes
    assert mode_command(vehicle, GenericMode.OFFBOARD) == MAV_RESULT_ACCEPTED
    assert texts(vehicle) == ["mode offboard"]
    assert vehicle.counters.mode_changes == changes + 1
    assert status(vehicle) == (True, GenericMode.OFFBOARD, MAV_STATE_ACTIVE)
    accepted, vz = vehicle.counters.accepted, vehicle.plant.state[5]
    stream(vehicle, 10, omega=[HOVER + 5.0] * 4)  # followed again: its descent slows
    assert vehicle.counters.accepted == accepted + 10
    assert vehicle.plant.state[5] > vz + 0.2
    assert mode_command(vehicle, GenericMode.OFFBOARD) == MAV_RESULT_ACCEPTED  # already
    assert texts(vehicle) == []
    vehicle.step(11 * TS_US)  # and the failsafe watches the stream again
    assert vehicle.failsafe
    assert vehicle.counters.failsafes == 2


# ---------------------------------------------------------------- modes on request
def test_land_descends_at_land_descent_holding_x_y_and_disarms_at_touchdown() -> None:
    vehicle = make(initial_altitude_m=3.0, land_descent_m_s=0.4)
    arm(vehicle)
    stream(vehicle, 2, omega=[HOVER] * 4)
    vehicle.plant.state[1] = 1.0  # moving north at 1 m/s when the landing is asked for
    x0, y0 = vehicle.plant.state[0], vehicle.plant.state[2]
    texts(vehicle)
    assert command(vehicle, MAV_CMD_NAV_LAND) == MAV_RESULT_ACCEPTED
    assert texts(vehicle) == ["mode land"]
    assert status(vehicle) == (True, GenericMode.LAND, MAV_STATE_ACTIVE)
    assert command(vehicle, MAV_CMD_NAV_LAND) == MAV_RESULT_ACCEPTED  # already landing
    speeds = []
    while vehicle.armed and vehicle.time_us < 30_000_000:
        stream(vehicle, 1, omega=[MAX_RAD_S] * 4)  # ignored, but keeps the stream
        if 0.1 < vehicle.plant.state[4] < 1.5:
            speeds.append(-vehicle.plant.state[5])
    assert not vehicle.armed
    assert min(speeds) == pytest.approx(0.4, abs=0.05)
    assert max(speeds) == pytest.approx(0.4, abs=0.05)
    assert math.hypot(vehicle.plant.state[0] - x0, vehicle.plant.state[2] - y0) < 0.5
    out = texts(vehicle)
    assert out[-2:] == [f"touchdown {vehicle.touchdown_speeds_m_s[-1]:.2f} m/s", "landed, disarmed"]
    assert next(t for t in out if t.startswith("cmd ignored")) == "cmd ignored, land (1)"
    assert vehicle.counters.refused_mode > 0
    assert status(vehicle) == (False, GenericMode.OFFBOARD, MAV_STATE_STANDBY)


def test_land_on_the_ground_disarms_at_once_and_disarmed_is_denied() -> None:
    vehicle = make(initial="ground")
    stream(vehicle)
    texts(vehicle)
    assert command(vehicle, MAV_CMD_NAV_LAND) == MAV_RESULT_DENIED
    assert texts(vehicle) == ["land denied: disarmed"]
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED
    texts(vehicle)
    assert command(vehicle, MAV_CMD_NAV_LAND) == MAV_RESULT_ACCEPTED
    assert not vehicle.armed
    assert texts(vehicle) == ["on the ground, disarmed"]
    assert vehicle.counters.mode_changes == 0  # it never left OFFBOARD


def position(vehicle: Vehicle) -> tuple[float, float, float]:
    s = vehicle.plant.state
    return float(s[0]), float(s[2]), float(s[4])


@pytest.mark.parametrize("how", ["loiter", "set_mode"])
def test_hold_keeps_the_point_where_it_was_entered(how: str) -> None:
    vehicle = make(mass_scale=1.1)  # heavier than the autopilot believes
    arm(vehicle)
    stream(vehicle, 2, omega=[HOVER] * 4)
    vehicle.plant.state[[1, 3, 5]] = (0.8, -0.6, 0.3)  # moving when HOLD is asked for
    vehicle.plant.state[11] = 0.3  # and turning
    entry = position(vehicle)
    texts(vehicle)
    if how == "loiter":
        assert command(vehicle, MAV_CMD_NAV_LOITER_UNLIM) == MAV_RESULT_ACCEPTED
    else:
        assert mode_command(vehicle, GenericMode.HOLD) == MAV_RESULT_ACCEPTED
    assert texts(vehicle) == ["mode hold"]
    assert status(vehicle) == (True, GenericMode.HOLD, MAV_STATE_ACTIVE)
    vehicle.step(300 * TS_US)  # 15 s, no commands: HOLD has no command-loss failsafe
    assert math.dist(position(vehicle), entry) < 0.05
    assert not vehicle.failsafe
    assert texts(vehicle) == []
    assert mode_command(vehicle, GenericMode.HOLD) == MAV_RESULT_ACCEPTED  # already: no text
    assert texts(vehicle) == []


def test_hold_denials() -> None:
    vehicle = make(initial="ground")
    assert command(vehicle, MAV_CMD_NAV_LOITER_UNLIM) == MAV_RESULT_DENIED
    arm(vehicle)
    texts(vehicle)
    assert command(vehicle, MAV_CMD_NAV_LOITER_UNLIM) == MAV_RESULT_DENIED
    assert mode_command(vehicle, GenericMode.HOLD) == MAV_RESULT_DENIED
    assert texts(vehicle) == ["mode hold denied: on the ground"] * 2
    assert vehicle.mode == GenericMode.OFFBOARD


@pytest.mark.parametrize(
    ("base", "mode"),
    [
        (0.0, GenericMode.HOLD),  # no custom-mode bit
        (math.nan, GenericMode.HOLD),
        (1.0, GenericMode.LAND),
        (1.0, GenericMode.FAILSAFE_LAND),
        (1.0, GenericMode.CRASHED),
        (1.0, 99.0),
        (1.0, math.nan),
    ],
)
def test_other_set_mode_requests_are_denied(base: float, mode: float) -> None:
    vehicle = make()
    arm(vehicle)
    stream(vehicle, 2, omega=[HOVER] * 4)
    texts(vehicle)
    assert mode_command(vehicle, mode, base) == MAV_RESULT_DENIED
    assert len(texts(vehicle)) == 1
    assert vehicle.mode == GenericMode.OFFBOARD


def test_offboard_from_hold_and_land_needs_armed_and_a_live_stream() -> None:
    vehicle = make()
    assert mode_command(vehicle, GenericMode.OFFBOARD) == MAV_RESULT_DENIED
    assert texts(vehicle)[-1] == "mode offboard denied: disarmed"
    arm(vehicle)
    stream(vehicle, 2, omega=[HOVER] * 4)
    assert command(vehicle, MAV_CMD_NAV_LOITER_UNLIM) == MAV_RESULT_ACCEPTED
    stream(vehicle, 5, omega=[MAX_RAD_S] * 4)  # ignored in HOLD, counted
    assert vehicle.counters.refused_mode == 5
    assert abs(vehicle.plant.state[5]) < 0.1
    texts(vehicle)
    assert mode_command(vehicle, GenericMode.OFFBOARD) == MAV_RESULT_ACCEPTED  # stream live
    assert command(vehicle, MAV_CMD_NAV_LAND) == MAV_RESULT_ACCEPTED
    assert mode_command(vehicle, GenericMode.OFFBOARD) == MAV_RESULT_ACCEPTED
    assert texts(vehicle) == ["mode offboard", "mode land", "mode offboard"]
    assert command(vehicle, MAV_CMD_NAV_LOITER_UNLIM) == MAV_RESULT_ACCEPTED
    vehicle.step(11 * TS_US)  # the stream dies in HOLD
    assert vehicle.mode == GenericMode.HOLD
    texts(vehicle)
    assert mode_command(vehicle, GenericMode.OFFBOARD) == MAV_RESULT_DENIED
    assert texts(vehicle) == ["mode offboard denied: no command stream"]
    assert vehicle.mode == GenericMode.HOLD


def test_every_mode_change_is_counted_and_said_once() -> None:
    vehicle = make(initial_altitude_m=2.0)
    arm(vehicle)
    texts(vehicle)
    steps: list[tuple[int, tuple[float, ...], list[str]]] = [
        (MAV_CMD_NAV_LOITER_UNLIM, (), ["mode hold"]),
        (MAV_CMD_NAV_LAND, (), ["mode land"]),
        (MAV_CMD_NAV_LOITER_UNLIM, (), ["mode hold"]),
        (MAV_CMD_DO_SET_MODE, (1.0, float(GenericMode.OFFBOARD)), ["mode offboard"]),
    ]
    for n, (cmd, params, said) in enumerate(steps, start=1):
        modes_before = vehicle.custom_mode
        assert command(vehicle, cmd, *params) == MAV_RESULT_ACCEPTED
        assert vehicle.custom_mode != modes_before
        assert texts(vehicle) == said
        assert vehicle.counters.mode_changes == n
        stream(vehicle, 1, omega=[HOVER] * 4)
        texts(vehicle)


# ---------------------------------------------------------------- crashes and motor failures
def test_crash_disarms_and_shows_crashed_until_the_next_accepted_arm() -> None:
    vehicle = make(initial_altitude_m=5.0)
    arm(vehicle)
    stream(vehicle, 2, omega=[HOVER] * 4)
    assert command(vehicle, 400, 0.0, 21196.0) == MAV_RESULT_ACCEPTED  # motors off at 5 m
    texts(vehicle)
    stream(vehicle, 40)  # it falls; the idle stream goes on
    assert vehicle.plant.landed
    out = texts(vehicle)
    crash = [t for t in out if t.startswith("CRASH")]
    assert len(crash) == 1
    assert out[out.index(crash[0]) + 1] == "crashed"
    assert vehicle.counters.crashes == 1
    assert status(vehicle) == (False, GenericMode.CRASHED, MAV_STATE_EMERGENCY)
    assert command(vehicle, MAV_CMD_NAV_LAND) == MAV_RESULT_DENIED
    assert mode_command(vehicle, GenericMode.OFFBOARD) == MAV_RESULT_DENIED
    vehicle.step(20 * TS_US)
    assert command(vehicle, 400, 1.0) == MAV_RESULT_DENIED  # no stream: still crashed
    assert vehicle.mode == GenericMode.CRASHED
    stream(vehicle)
    texts(vehicle)
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED
    assert texts(vehicle) == ["armed"]
    assert status(vehicle) == (True, GenericMode.OFFBOARD, MAV_STATE_ACTIVE)


def test_motor_failure_at_hover_falls_and_crashes_armed() -> None:
    vehicle = make(motor_failures=((3, 1.0),))
    arm(vehicle)  # at 0.55 s
    stream(vehicle, 8, omega=[HOVER] * 4)  # 0.95 s: hovering
    assert vehicle.plant.state[4] == pytest.approx(10.0, abs=1e-6)
    texts(vehicle)
    while not vehicle.plant.landed and vehicle.time_us < 10_000_000:
        stream(vehicle, 1, omega=[HOVER] * 4)
    assert vehicle.plant.landed
    assert vehicle.plant.omega_rad_s[2] == 0.0
    out = texts(vehicle)
    assert any(t.startswith("CRASH: touchdown") for t in out)
    assert "crashed, disarmed" in out
    assert vehicle.touchdown_speeds_m_s[-1] > 5.0
    assert vehicle.counters.crashes == 1
    assert status(vehicle) == (False, GenericMode.CRASHED, MAV_STATE_EMERGENCY)


def test_motor_failures_are_validated() -> None:
    for bad in (((0, 1.0),), ((5, 1.0),), ((2.5, 1.0),), ((1, -1.0),), ((1, 1e6),)):
        with pytest.raises(ConfigError, match="motor_failures"):
            EmulatorConfig(motor_failures=bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="motor_failures"):
        emulator_config_from_mapping({"motor_failures": [[1.0, 2.0]]})  # not an integer
    emu = emulator_config_from_mapping({"motor_failures": [[3, 2], [1, 0.5]]})
    assert emu.motor_failures == ((3, 2.0), (1, 0.5))
    setup = plant_setup(Config(), emu, 0.01)
    assert [(f.motor_index, f.at_s) for f in setup.options.motor_failures] == [(2, 2.0), (0, 0.5)]


@pytest.mark.parametrize(
    ("key", "value"),
    [("arm_stream_s", -0.1), ("arm_stream_s", 10.5), ("land_descent_m_s", 0.0)],
)
def test_new_keys_are_range_checked(key: str, value: float) -> None:
    with pytest.raises(ConfigError, match=key):
        emulator_config_from_mapping({key: value}, "emu.yaml")


def test_counters_of_a_session() -> None:
    vehicle = make(initial_altitude_m=1.0)
    command(vehicle, 400, 1.0)  # refused
    arm(vehicle)
    stream(vehicle, 2, omega=[HOVER] * 4)
    vehicle.step(11 * TS_US)  # failsafe ...
    while vehicle.armed and vehicle.time_us < 20_000_000:
        vehicle.step(TS_US)  # ... landed
    c = vehicle.counters
    assert (c.arms_accepted, c.arms_refused, c.failsafes, c.crashes) == (1, 1, 1, 0)
    assert c.mode_changes == 2  # FAILSAFE_LAND, OFFBOARD (disarmed at touchdown)
    assert c.idle_disarmed == 11
    assert len(vehicle.touchdown_speeds_m_s) == 1
