"""The emulator's pure vehicle core, driven directly with decoded messages and sim time."""

from __future__ import annotations

import math

import pytest

from offboard.config import Config, VehicleConfig
from offboard.core.model import VehicleParams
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
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    MAV_TYPE_QUADROTOR,
)
from offboard.mavlink.motors import GROUP_ACTUATOR, GROUP_MOTOR_SPEED
from sim.config import EmulatorConfig
from sim.plant_setup import gust_from_row, plant_setup
from sim.vehicle import CUSTOM_MODE_FAILSAFE_LAND, CUSTOM_MODE_OFFBOARD, Vehicle, VehicleSettings

DAEMON = Peer(1, 191)
VEHICLE = Peer(1, 1)
HOVER = VehicleParams.from_config(VehicleConfig()).hover_speed_rad_s
TS_US = 50_000


def make(lockstep: bool = True, **emulator: object) -> Vehicle:
    config, emu = Config(), EmulatorConfig(**emulator)  # type: ignore[arg-type]
    settings = VehicleSettings.from_config(config, emu, lockstep=lockstep)
    return Vehicle(settings, plant_setup(config, emu, emu.physics_step_s))


def command(vehicle: Vehicle, cmd: int, *params: float, target: tuple[int, int] = (1, 1)) -> int:
    p = (*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
    vehicle.handle(CommandLong(DAEMON, Peer(*target), cmd, p))  # type: ignore[arg-type]
    acks = [m for m in vehicle.drain() if isinstance(m, CommandAck)]
    assert len(acks) == 1
    assert acks[0].target == DAEMON
    assert acks[0].source == VEHICLE
    return acks[0].result


def motors(vehicle: Vehicle, omega: list[float], stamp_us: int | None = None) -> bool:
    stamp = vehicle.expected_stamp_us if stamp_us is None else stamp_us
    controls = (*omega, 0.0, 0.0, 0.0, 0.0)
    return vehicle.handle(ActuatorTarget(DAEMON, VEHICLE, stamp, GROUP_MOTOR_SPEED, controls))


def texts(vehicle: Vehicle) -> list[str]:
    return [m.text for m in vehicle.drain() if isinstance(m, StatusText)]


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
    motors(vehicle, [0.0] * 4)
    vehicle.step(20 * TS_US)
    assert vehicle.plant.state[4] == 10.0
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED
    assert not vehicle.frozen
    assert vehicle.plant.time_s == pytest.approx(1.0)


def test_arm_disarm_results_and_heartbeat() -> None:
    vehicle = make(initial="ground")
    assert vehicle.heartbeat() == Heartbeat(
        VEHICLE,
        MAV_TYPE_QUADROTOR,
        MAV_AUTOPILOT_GENERIC,
        9,
        CUSTOM_MODE_OFFBOARD,
        MAV_STATE_STANDBY,
    )
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED
    assert vehicle.heartbeat().base_mode & 128
    assert vehicle.heartbeat().system_status == MAV_STATE_ACTIVE
    assert command(vehicle, 400, 0.0) == MAV_RESULT_ACCEPTED  # on the ground: fine
    assert not vehicle.armed
    assert command(vehicle, 400, 2.0) == MAV_RESULT_DENIED
    assert command(vehicle, 999) == MAV_RESULT_UNSUPPORTED
    vehicle.handle(CommandLong(DAEMON, Peer(2, 1), 400, (1.0, 0, 0, 0, 0, 0, 0)))
    assert vehicle.drain() == []
    assert not vehicle.armed
    assert vehicle.counters.not_addressed == 1


def test_broadcast_command_long_is_accepted() -> None:
    vehicle = make(initial="ground")
    assert command(vehicle, 400, 1.0, target=(0, 0)) == MAV_RESULT_ACCEPTED


def test_lockstep_stamp_matching_and_stale_commands() -> None:
    vehicle = make()
    command(vehicle, 400, 1.0)
    vehicle.step(TS_US)
    assert not motors(vehicle, [HOVER] * 4, stamp_us=0)  # the previous state's stamp
    assert not motors(vehicle, [HOVER] * 4, stamp_us=100_000)  # from the future
    assert vehicle.counters.stale == 2
    assert motors(vehicle, [HOVER] * 4)
    assert vehicle.counters.accepted == 1


def test_motor_command_must_be_addressed_exactly() -> None:
    vehicle = make()
    command(vehicle, 400, 1.0)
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
    command(vehicle, 400, 1.0)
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
    for _ in range(50):
        motors(vehicle, [0.0] * 4)
        vehicle.step(TS_US)
    assert vehicle.counters.refused_disarmed == 50
    refusals = [t for t in texts(vehicle) if "disarmed" in t]
    assert 2 <= len(refusals) <= 4  # 2.5 s of sim time, at most one a second


def test_failsafe_engages_after_timeout_latches_and_lands() -> None:
    vehicle = make(command_timeout_s=0.5)
    command(vehicle, 400, 1.0)
    for _ in range(4):
        motors(vehicle, [HOVER] * 4)
        vehicle.step(TS_US)
    vehicle.drain()  # last command at 0.15 s, now 0.2 s
    vehicle.step(9 * TS_US)  # 0.5 s since the last command: not yet
    assert not vehicle.failsafe
    vehicle.step(TS_US)
    assert vehicle.failsafe
    assert vehicle.heartbeat() == Heartbeat(
        VEHICLE,
        MAV_TYPE_QUADROTOR,
        MAV_AUTOPILOT_GENERIC,
        137,
        CUSTOM_MODE_FAILSAFE_LAND,
        MAV_STATE_CRITICAL,
    )
    assert any("FAILSAFE" in t for t in texts(vehicle))
    assert motors(vehicle, [HOVER] * 4)  # latched: refused
    assert vehicle.counters.refused_failsafe == 1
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
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED  # re-arm on the ground


def test_forced_disarm_ends_the_failsafe_and_rearming_restarts_the_timer() -> None:
    vehicle = make(command_timeout_s=0.1)
    command(vehicle, 400, 1.0)
    vehicle.step(4 * TS_US)
    assert vehicle.failsafe
    assert command(vehicle, 400, 0.0) == MAV_RESULT_DENIED  # in flight
    assert command(vehicle, 400, 0.0, 21196.0) == MAV_RESULT_ACCEPTED
    assert not vehicle.failsafe
    assert command(vehicle, 400, 1.0) == MAV_RESULT_ACCEPTED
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
