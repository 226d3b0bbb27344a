"""The emulator's PX4 and ArduPilot personalities, in process on the pure Vehicle, and one
real ``offboard-sim serve --autopilot px4`` process."""

from __future__ import annotations

import math
import socket
import time
from pathlib import Path

import pytest

from offboard.config import Config, VehicleConfig
from offboard.core.model import PHI, THETA, VehicleParams, Z
from offboard.errors import ConfigError
from offboard.mavlink.ardupilot_modes import CopterMode
from offboard.mavlink.codec import Encoder, decode_datagram
from offboard.mavlink.messages import (
    ActuatorTarget,
    AttitudeTarget,
    CommandAck,
    CommandLong,
    Heartbeat,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    Peer,
    StatusText,
)
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_GENERIC,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    MAV_TYPE_ONBOARD_CONTROLLER,
)
from offboard.mavlink.messages.param import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
from offboard.mavlink.motors import GROUP_MOTOR_SPEED
from offboard.mavlink.params import decode_param_value, encode_param_value
from offboard.mavlink.px4_modes import LAND_MODE, LOITER_MODE, OFFBOARD_MODE, POSCTL_MODE
from sim.autopilots.ardupilot import ArduPilotCopter, boosted_throttle
from sim.config import EmulatorConfig
from sim.rate_loop import hover_throttle
from sim.vehicle import Vehicle, VehicleSettings, build_vehicle
from tests.test_emulator_cli import offboard_sim

DAEMON = Peer(1, 191)
VEHICLE = Peer(1, 1)
STEP_US = 2500
HOVER_THR = hover_throttle(VehicleParams.from_config(VehicleConfig()))


def make(autopilot: str, lockstep: bool = False, **emulator: object) -> Vehicle:
    config = Config()
    emu = EmulatorConfig(autopilot=autopilot, **emulator)  # type: ignore[arg-type]
    return build_vehicle(config, emu, VehicleSettings.from_config(config, emu, lockstep=lockstep))


def command(vehicle: Vehicle, cmd: int, *params: float) -> tuple[int, list[str]]:
    p = tuple(float(v) for v in (*params, 0, 0, 0, 0, 0, 0, 0)[:7])
    vehicle.handle(CommandLong(DAEMON, VEHICLE, cmd, p))  # type: ignore[arg-type]
    out = vehicle.drain()
    (ack,) = [m for m in out if isinstance(m, CommandAck)]
    return ack.result, [m.text for m in out if isinstance(m, StatusText)]


def setpoint(
    vehicle: Vehicle,
    rates: tuple[float, float, float] = (0.0, 0.0, 0.0),
    thrust: float = HOVER_THR,
    mask: int = 128,
) -> bool:
    return vehicle.handle(
        AttitudeTarget(
            DAEMON, VEHICLE, vehicle.time_boot_ms, mask, (1.0, 0.0, 0.0, 0.0), rates, thrust
        )
    )


def stream(vehicle: Vehicle, seconds: float, hz: float = 5.0, **kwargs: object) -> None:
    """Setpoints at ``hz`` for ``seconds`` of sim time (the vehicle steps in between)."""
    period_us = round(1e6 / hz)
    for _ in range(round(seconds * hz)):
        setpoint(vehicle, **kwargs)  # type: ignore[arg-type]
        vehicle.step(period_us)


def texts(vehicle: Vehicle) -> list[str]:
    return [m.text for m in vehicle.drain() if isinstance(m, StatusText)]


# ---------------------------------------------------------------------- identity
@pytest.mark.parametrize(
    ("autopilot", "kind", "mode"),
    [
        ("generic", MAV_AUTOPILOT_GENERIC, 1),
        ("px4", MAV_AUTOPILOT_PX4, POSCTL_MODE),
        ("ardupilot", MAV_AUTOPILOT_ARDUPILOTMEGA, CopterMode.STABILIZE),
    ],
)
def test_heartbeat_fields_per_personality(autopilot: str, kind: int, mode: int) -> None:
    vehicle = make(autopilot)
    beat = vehicle.heartbeat()
    assert beat.autopilot == kind
    assert beat.custom_mode == mode
    assert beat.base_mode & 1
    assert not beat.base_mode & 128
    assert beat.system_status == MAV_STATE_STANDBY
    expected_step_us = 10_000 if autopilot == "generic" else STEP_US
    assert vehicle.settings.physics_step_us == expected_step_us


# ---------------------------------------------------------------------- PX4
def test_px4_offboard_refused_without_a_stream_accepted_after_1_s_of_5_hz() -> None:
    vehicle = make("px4")
    result, said = command(vehicle, MAV_CMD_DO_SET_MODE, 1, 6)
    assert result == MAV_RESULT_DENIED
    assert any("Offboard denied" in t for t in said)
    stream(vehicle, 0.6)
    assert command(vehicle, MAV_CMD_DO_SET_MODE, 1, 6)[0] == MAV_RESULT_DENIED  # 0.6 s: too short
    stream(vehicle, 0.6)
    result, _ = command(vehicle, MAV_CMD_DO_SET_MODE, 1, 6)
    assert result == MAV_RESULT_ACCEPTED
    assert vehicle.heartbeat().custom_mode == OFFBOARD_MODE


def test_px4_arms_only_in_offboard_with_the_stream_live() -> None:
    vehicle = make("px4")
    stream(vehicle, 1.2)
    result, said = command(vehicle, MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert result == MAV_RESULT_DENIED
    assert any("OFFBOARD only" in t for t in said)
    assert command(vehicle, MAV_CMD_DO_SET_MODE, 1, 6)[0] == MAV_RESULT_ACCEPTED
    vehicle.step(600_000)  # the stream has a gap > 0.5 s: no longer live
    result, said = command(vehicle, MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert result == MAV_RESULT_DENIED
    assert any("stream" in t for t in said)
    stream(vehicle, 1.2)
    assert command(vehicle, MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == MAV_RESULT_ACCEPTED
    assert vehicle.heartbeat().system_status == MAV_STATE_ACTIVE


def _px4_armed_in_offboard(**emulator: object) -> Vehicle:
    vehicle = make("px4", **emulator)
    stream(vehicle, 1.2)
    assert command(vehicle, MAV_CMD_DO_SET_MODE, 1, 6)[0] == MAV_RESULT_ACCEPTED
    setpoint(vehicle)
    assert command(vehicle, MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == MAV_RESULT_ACCEPTED
    return vehicle


@pytest.mark.parametrize(("action", "mode"), [(4, LAND_MODE), (5, LOITER_MODE), (0, POSCTL_MODE)])
def test_px4_offboard_loss_failsafe_fires_at_com_of_loss_t(action: int, mode: int) -> None:
    vehicle = _px4_armed_in_offboard(params=(f"COM_OBL_RC_ACT={action}", "COM_OF_LOSS_T=0.8"))
    texts(vehicle)
    last_us = vehicle.time_us
    fired_us = None
    for _ in range(800):
        vehicle.step(STEP_US)
        if vehicle.failsafe:
            fired_us = vehicle.time_us
            break
    assert fired_us is not None
    engaged_us = fired_us - STEP_US  # decided at the start of the step that ends there
    assert abs((engaged_us - last_us) - 800_000) <= STEP_US
    beat = vehicle.heartbeat()
    assert beat.custom_mode == mode
    assert beat.system_status == MAV_STATE_CRITICAL
    said = texts(vehicle)
    assert any(t.startswith("Failsafe: offboard signal lost for 0.80 s") for t in said)
    assert vehicle.counters.failsafes == 1


def test_px4_land_failsafe_lands_and_disarms_at_touchdown() -> None:
    vehicle = _px4_armed_in_offboard(params=("COM_OBL_RC_ACT=4",), initial_altitude_m=2.0)
    vehicle.step(20_000_000)
    assert not vehicle.armed
    assert vehicle.failsafe_touchdown_m_s is not None
    assert vehicle.failsafe_touchdown_m_s < 1.0
    assert vehicle.heartbeat().system_status == MAV_STATE_STANDBY


def test_px4_refuses_attitude_masks_and_per_motor_commands() -> None:
    vehicle = _px4_armed_in_offboard()
    texts(vehicle)
    assert setpoint(vehicle, mask=0)  # answered for lockstep, but refused
    assert vehicle.counters.refused_invalid == 1
    assert any("attitude control not emulated" in t for t in texts(vehicle))
    setpoint(vehicle, mask=0)
    assert texts(vehicle) == []  # rate-limited
    controls = (300.0, 300.0, 300.0, 300.0, 0.0, 0.0, 0.0, 0.0)
    for _ in range(3):
        vehicle.handle(ActuatorTarget(DAEMON, VEHICLE, 0, GROUP_MOTOR_SPEED, controls))
    assert vehicle.counters.refused_unsupported == 3
    assert sum("unsupported" in t for t in texts(vehicle)) == 1
    assert vehicle.counters.accepted == 0  # the one valid setpoint came before arming


def test_px4_hovers_level_for_5_s_on_constant_setpoints() -> None:
    vehicle = _px4_armed_in_offboard()
    z0 = float(vehicle.plant.state[Z])
    stream(vehicle, 5.0, hz=20.0, thrust=HOVER_THR)
    state = vehicle.plant.state
    assert vehicle.mode == OFFBOARD_MODE
    assert abs(float(state[Z]) - z0) < 0.02
    assert abs(float(state[PHI])) < 1e-4
    assert abs(float(state[THETA])) < 1e-4
    assert vehicle.counters.failsafes == 0


def test_px4_lockstep_matches_time_boot_ms() -> None:
    vehicle = make("px4", lockstep=True)
    assert setpoint(vehicle)
    stale = AttitudeTarget(
        DAEMON, VEHICLE, vehicle.time_boot_ms + 7, 128, (1, 0, 0, 0), (0, 0, 0), 0.2
    )
    assert not vehicle.handle(stale)
    assert vehicle.counters.stale == 1


# ---------------------------------------------------------------------- ArduPilot
def _ardupilot_armed(mode: int = CopterMode.GUIDED_NOGPS, **emulator: object) -> Vehicle:
    vehicle = make("ardupilot", **emulator)
    result, said = command(vehicle, MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert result == MAV_RESULT_DENIED
    assert any("RC not found" in t for t in said)
    assert command(vehicle, MAV_CMD_DO_SET_MODE, 1, mode)[0] == MAV_RESULT_ACCEPTED
    assert command(vehicle, MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == MAV_RESULT_ACCEPTED
    return vehicle


def test_ardupilot_refuses_setpoints_outside_guided_and_with_a_rate_missing() -> None:
    vehicle = make("ardupilot")
    setpoint(vehicle)
    assert vehicle.counters.refused_mode == 1
    assert any("GUIDED or GUIDED_NOGPS only" in t for t in texts(vehicle))
    vehicle = _ardupilot_armed()
    texts(vehicle)
    setpoint(vehicle, mask=128 | 4)
    assert vehicle.counters.refused_invalid == 1
    assert any("body rate is missing" in t for t in texts(vehicle))
    setpoint(vehicle, mask=0)  # attitude: not emulated
    assert vehicle.counters.refused_invalid == 2
    setpoint(vehicle, mask=128)
    assert vehicle.counters.accepted == 1


def test_ardupilot_guid_timeout_levels_at_3_s_and_stays_in_the_mode() -> None:
    vehicle = _ardupilot_armed()
    stream(vehicle, 0.4, hz=20.0, rates=(0.3, 0.0, 0.0), thrust=0.5)
    assert float(vehicle.plant.state[PHI]) > 0.05  # rolled right
    texts(vehicle)
    last_us = vehicle.time_us - 50_000
    said: list[str] = []
    while not any(t.startswith("guided timeout: levelling (") for t in said):
        vehicle.step(STEP_US)
        said += texts(vehicle)
        assert vehicle.time_us - last_us < 3_100_000
    assert abs((vehicle.time_us - last_us) - 3_000_000) <= 2 * STEP_US
    vehicle.step(1_500_000)
    assert abs(float(vehicle.plant.state[PHI])) < math.radians(1.0)
    assert vehicle.mode == CopterMode.GUIDED_NOGPS
    assert vehicle.armed


def test_ardupilot_thrust_is_a_climb_rate_unless_guid_options_bit_3() -> None:
    climb = _ardupilot_armed()
    z0 = float(climb.plant.state[Z])
    stream(climb, 2.0, hz=20.0, thrust=0.5)  # 0.5: hold altitude
    assert abs(float(climb.plant.state[Z]) - z0) < 0.05
    stream(climb, 4.0, hz=20.0, thrust=1.0)  # full: +PILOT_SPEED_UP 2.5 m/s
    assert float(climb.plant.state[1 + Z]) == pytest.approx(2.5, abs=0.2)
    throttle = _ardupilot_armed(params=("GUID_OPTIONS=8",))
    z0 = float(throttle.plant.state[Z])
    stream(throttle, 2.0, hz=20.0, thrust=0.5)  # 0.5 as a throttle: ~3x hover, climbs hard
    assert float(throttle.plant.state[Z]) - z0 > 5.0
    hover = _ardupilot_armed(params=("GUID_OPTIONS=8",))
    stream(hover, 2.0, hz=20.0, thrust=HOVER_THR)
    assert abs(float(hover.plant.state[Z]) - z0) < 0.05


def test_ardupilot_angle_boost_changes_the_thrust_when_on() -> None:
    assert boosted_throttle(0.3, 0.0, 0.0) == pytest.approx(0.3)
    assert boosted_throttle(0.3, math.radians(30), 0.0) == pytest.approx(
        0.3 / math.cos(math.radians(30))
    )
    assert boosted_throttle(0.3, math.radians(70), 0.0) == pytest.approx(0.6)  # capped at 2x
    thrusts = {}
    for boost in (0, 1):
        vehicle = _ardupilot_armed(
            params=("GUID_OPTIONS=8", f"ATC_ANGLE_BOOST={boost}"), initial_attitude_deg=(20, 0, 0)
        )
        stream(vehicle, 0.05, hz=20.0, thrust=0.2)
        autopilot = vehicle.autopilot
        assert isinstance(autopilot, ArduPilotCopter)
        thrusts[boost] = autopilot.last_throttle
    assert thrusts[0] == pytest.approx(0.2)
    assert thrusts[1] == pytest.approx(0.2 / math.cos(math.radians(20)), rel=0.02)


def test_ardupilot_land_is_flown_and_disarms_at_touchdown() -> None:
    vehicle = _ardupilot_armed(initial_altitude_m=2.0)
    assert command(vehicle, MAV_CMD_DO_SET_MODE, 1, CopterMode.LAND)[0] == MAV_RESULT_ACCEPTED
    vehicle.step(15_000_000)
    assert not vehicle.armed
    assert vehicle.mode == CopterMode.LAND
    assert vehicle.touchdown_speeds_m_s[-1] < 1.0


# ---------------------------------------------------------------------- parameters
def _params(vehicle: Vehicle, request: object) -> list[ParamValue]:
    vehicle.handle(request)  # type: ignore[arg-type]
    return [m for m in vehicle.drain() if isinstance(m, ParamValue)]


def test_px4_params_read_list_set_bytewise() -> None:
    vehicle = make("px4")
    (hover,) = _params(vehicle, ParamRequestRead(DAEMON, VEHICLE, "MPC_THR_HOVER"))
    assert hover.param_type == MAV_PARAM_TYPE_REAL32
    assert hover.value == pytest.approx(HOVER_THR, rel=1e-6)
    (action,) = _params(vehicle, ParamRequestRead(DAEMON, VEHICLE, "COM_OBL_RC_ACT"))
    assert action.param_type == MAV_PARAM_TYPE_INT32
    assert decode_param_value(action.value, MAV_PARAM_TYPE_INT32, "bytewise") == 0
    everything = _params(vehicle, ParamRequestList(DAEMON, VEHICLE))
    names = [p.param_id for p in everything]
    assert {"MPC_THR_HOVER", "COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MC_ROLLRATE_P"} <= set(names)
    assert all(p.count == len(names) for p in everything)
    assert [p.index for p in everything] == list(range(len(names)))
    wire = encode_param_value(4, MAV_PARAM_TYPE_INT32, "bytewise")
    (echo,) = _params(
        vehicle, ParamSet(DAEMON, VEHICLE, "COM_OBL_RC_ACT", wire, MAV_PARAM_TYPE_INT32)
    )
    assert decode_param_value(echo.value, MAV_PARAM_TYPE_INT32, "bytewise") == 4
    bad = encode_param_value(2, MAV_PARAM_TYPE_INT32, "bytewise")  # not an emulated action
    (echo,) = _params(
        vehicle, ParamSet(DAEMON, VEHICLE, "COM_OBL_RC_ACT", bad, MAV_PARAM_TYPE_INT32)
    )
    assert decode_param_value(echo.value, MAV_PARAM_TYPE_INT32, "bytewise") == 4  # old value
    assert _params(vehicle, ParamRequestRead(DAEMON, VEHICLE, "NO_SUCH_PARAM")) == []
    assert _params(vehicle, ParamSet(DAEMON, VEHICLE, "NO_SUCH_PARAM", 1.0, 9)) == []
    (gain,) = _params(vehicle, ParamSet(DAEMON, VEHICLE, "MC_ROLLRATE_P", 40.0, 9))
    assert gain.value == 40.0
    assert vehicle.autopilot.rate_loop.gains.roll.p_per_s == 40.0  # type: ignore[attr-defined]


def test_ardupilot_params_cast() -> None:
    vehicle = make("ardupilot")
    (boost,) = _params(vehicle, ParamRequestRead(DAEMON, VEHICLE, "ATC_ANGLE_BOOST"))
    assert boost.value == 1.0
    (options,) = _params(vehicle, ParamSet(DAEMON, VEHICLE, "GUID_OPTIONS", 8.0, 6))
    assert options.value == 8.0
    (timeout,) = _params(vehicle, ParamRequestRead(DAEMON, VEHICLE, "GUID_TIMEOUT"))
    assert timeout.value == pytest.approx(3.0)
    (hover,) = _params(vehicle, ParamRequestRead(DAEMON, VEHICLE, "MOT_THST_HOVER"))
    assert hover.value == pytest.approx(HOVER_THR, rel=1e-6)
    assert _params(vehicle, ParamRequestRead(DAEMON, VEHICLE, "MPC_THR_HOVER")) == []


@pytest.mark.parametrize(
    ("autopilot", "params", "needle"),
    [
        ("px4", ("NOPE=1",), "NOPE"),
        ("px4", ("COM_OBL_RC_ACT=2",), "COM_OBL_RC_ACT"),
        ("ardupilot", ("ATC_ANGLE_BOOST=0.5",), "ATC_ANGLE_BOOST"),
        ("generic", ("COM_OF_LOSS_T=1",), "COM_OF_LOSS_T"),
        ("px4", ("COM_OF_LOSS_T=abc",), "COM_OF_LOSS_T"),
    ],
)
def test_bad_initial_params_are_errors_naming_them(
    autopilot: str, params: tuple[str, ...], needle: str
) -> None:
    with pytest.raises(ConfigError, match=needle):
        make(autopilot, params=params)


# ---------------------------------------------------------------------- a real process
def test_offboard_sim_serve_px4_heartbeat_and_hover_param(tmp_path: Path) -> None:
    args = ("--autopilot", "px4", "--param", "COM_OF_LOSS_T=0.7")
    with offboard_sim(tmp_path, *args) as (proc, port, summary):
        assert "autopilot px4" in summary
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(0.3)
        encoder = Encoder(1, 191)
        beat = Heartbeat(DAEMON, MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 0)
        got: dict[str, object] = {}
        deadline = time.monotonic() + 10.0
        try:
            while len(got) < 3 and time.monotonic() < deadline:
                sock.sendto(encoder.pack(beat), ("127.0.0.1", port))
                for name in ("MPC_THR_HOVER", "COM_OF_LOSS_T"):
                    read = ParamRequestRead(DAEMON, VEHICLE, name)
                    sock.sendto(encoder.pack(read), ("127.0.0.1", port))
                try:
                    data = sock.recv(4096)
                except TimeoutError:
                    continue
                for message in decode_datagram(data):
                    if isinstance(message, Heartbeat):
                        got["heartbeat"] = message
                    elif isinstance(message, ParamValue):
                        got[message.param_id] = message
        finally:
            sock.close()
        heartbeat = got["heartbeat"]
        assert isinstance(heartbeat, Heartbeat)
        assert heartbeat.autopilot == MAV_AUTOPILOT_PX4
        assert heartbeat.custom_mode == POSCTL_MODE
        hover = got["MPC_THR_HOVER"]
        assert isinstance(hover, ParamValue)
        assert hover.value == pytest.approx(HOVER_THR, rel=1e-6)
        loss = got["COM_OF_LOSS_T"]
        assert isinstance(loss, ParamValue)
        assert loss.value == pytest.approx(0.7)
        assert proc.poll() is None
