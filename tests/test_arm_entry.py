"""The session's entry sequence on the pure session: an autopilot's mode first, then the arm."""

from __future__ import annotations

import numpy as np

from offboard.config.schema import SessionConfig
from offboard.core.autopilots import (
    ArduPilotAutopilot,
    AutopilotAdapter,
    ParamReadings,
    Px4Autopilot,
    VehicleCommand,
)
from offboard.core.session.actions import Kind, Notice, Output, Transition
from offboard.core.session.machine import VehicleSession
from offboard.core.session.modes import SessionState as S
from offboard.mavlink.ardupilot_modes import CopterMode
from offboard.mavlink.messages.enums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_CANCELLED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_STATE_ACTIVE,
)
from offboard.mavlink.px4_modes import OFFBOARD_MODE, POSCTL_MODE
from tests.test_session import PERIOD_S, Clock, replies, state

ARM, MODE = MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE
PX4_PARAMS = ParamReadings(values={"MPC_THR_HOVER": 0.4, "COM_OF_LOSS_T": 1.0})
ARDU_PARAMS = ParamReadings(
    values={"MOT_THST_HOVER": 0.35, "GUID_OPTIONS": 8.0, "ATC_ANGLE_BOOST": 0.0}
)


def session(adapter: AutopilotAdapter, readings: ParamReadings, **kw: object) -> Clock:
    s = VehicleSession(SessionConfig(), 3.0, autopilot=adapter, **kw)  # type: ignore[arg-type]
    s.on_vehicle_params(readings)
    return Clock(s)


def commands(c: Clock) -> list[VehicleCommand]:
    return [a for a in c.actions if isinstance(a, VehicleCommand)]


def test_px4_streams_1_2_s_then_offboard_then_arm() -> None:
    c = session(Px4Autopilot(), PX4_PARAMS)
    c.beat(armed=False, mode=POSCTL_MODE)
    c.run(0.8, state())  # past session.arm_stream_s 0.6, not PX4's 1.2
    early = replies(c.request(Kind.ARM, state()))[0]
    assert (early.result, early.reason) == (
        MAV_RESULT_TEMPORARILY_REJECTED,
        "arm refused: no command stream yet",
    )
    c.run(0.5, state())
    assert not replies(c.request(Kind.ARM, state()))  # answered once the vehicle has
    assert c.s.state is S.ARMING
    sent = commands(c)
    assert [(x.command, x.params[:3], x.purpose) for x in sent] == [
        (MODE, (1.0, 6.0, 0.0), "arm_mode")
    ]
    assert c.tick(state()) is Output.IDLE  # the stream goes on while the mode is asked
    c.ack(MODE)
    assert [x.purpose for x in commands(c)] == ["arm_mode", "arm"]
    assert replies(c.actions) == [early]  # the arm is still on its way
    # the last HEARTBEAT (POSCTL, before the switch) is not believed over the ACK
    c.beat(armed=False, mode=POSCTL_MODE)
    assert c.s.vehicle is not None
    assert c.s.vehicle.custom_mode == OFFBOARD_MODE
    c.ack(ARM)
    assert [r.result for r in replies(c.actions)] == [early.result, MAV_RESULT_ACCEPTED]
    c.beat(armed=True, mode=OFFBOARD_MODE)
    c.tick(state())
    assert c.s.state is S.LANDED
    c.request(Kind.TAKEOFF, state(), altitude_m=5.0)
    c.run(1.0, state(0.5))
    assert c.s.state is S.TAKEOFF  # following offboard: no failsafe


def test_a_takeoff_request_runs_the_whole_entry_and_takes_off() -> None:
    c = session(ArduPilotAutopilot(), ARDU_PARAMS)
    c.beat(armed=False, mode=CopterMode.STABILIZE)
    c.run(1.0, state())
    c.request(Kind.TAKEOFF, state(), altitude_m=5.0)
    mode = commands(c)[-1]
    assert (mode.command, mode.params[:2]) == (MODE, (1.0, 20.0))
    c.ack(MODE)
    c.ack(ARM)
    c.beat(armed=True, mode=CopterMode.GUIDED_NOGPS)
    c.tick(state())
    assert c.s.state is S.TAKEOFF
    assert [r.result for r in replies(c.actions)] == [MAV_RESULT_ACCEPTED]


def test_a_denied_mode_refuses_the_arm_with_the_vehicle_result() -> None:
    c = session(Px4Autopilot(), PX4_PARAMS)
    c.beat(armed=False, mode=POSCTL_MODE)
    c.run(1.5, state())
    c.request(Kind.ARM, state())
    c.ack(MODE, MAV_RESULT_DENIED)
    assert c.s.state is S.STANDBY
    [reply] = replies(c.actions)
    assert (reply.result, reply.reason) == (MAV_RESULT_DENIED, "arm refused: mode offboard DENIED")
    assert Notice(4, "arm refused: mode offboard DENIED") in c.actions
    assert [x.purpose for x in commands(c)] == ["arm_mode"]  # never armed


def test_an_unanswered_mode_is_resent_then_fails() -> None:
    c = session(ArduPilotAutopilot(), ARDU_PARAMS)
    c.beat(armed=False, mode=CopterMode.STABILIZE)
    c.run(1.0, state())
    c.request(Kind.ARM, state())
    for _ in range(round(1.2 / PERIOD_S)):
        c.tick(state())
    sends = [x for x in commands(c) if x.purpose == "arm_mode"]
    assert len(sends) >= 3  # first + re-sends every 0.5 s
    assert all(x == sends[0] for x in sends)
    for k in range(round(2.5 / PERIOD_S)):
        if k % 20 == 0:
            c.beat(armed=False, mode=CopterMode.STABILIZE)
        c.tick(state())
    assert c.s.state is S.STANDBY
    assert replies(c.actions)[-1].reason == "vehicle did not answer arm_mode"
    assert not [x for x in commands(c) if x.purpose == "arm"]


def test_a_disarm_cancels_the_mode_step() -> None:
    c = session(Px4Autopilot(), PX4_PARAMS)
    c.beat(armed=False, mode=POSCTL_MODE)
    c.run(1.5, state())
    c.request(Kind.ARM, state())
    c.request(Kind.DISARM, state())
    assert [r.result for r in replies(c.actions)] == [MAV_RESULT_CANCELLED]
    c.ack(MODE)  # the mode's late answer arms nothing
    c.ack(ARM)
    assert c.s.state is S.STANDBY
    assert [x.purpose for x in commands(c)] == ["arm_mode", "disarm"]


def test_ardupilot_defaults_refuse_the_arm_naming_the_parameter() -> None:
    defaults = ParamReadings(
        values={"MOT_THST_HOVER": 0.35, "GUID_OPTIONS": 0.0, "ATC_ANGLE_BOOST": 1.0}
    )
    c = session(ArduPilotAutopilot(), defaults)
    c.beat(armed=False, mode=CopterMode.STABILIZE)
    c.run(1.0, state())
    [reply] = replies(c.request(Kind.ARM, state()))
    assert (reply.result, reply.reason) == (
        MAV_RESULT_DENIED,
        "arm refused: ATC_ANGLE_BOOST is 1, set 0",
    )
    assert Notice(4, reply.reason) in c.actions
    c.s.on_vehicle_params(
        ParamReadings(values={**defaults.values, "ATC_ANGLE_BOOST": 0.0})  # set one of two
    )
    [reply] = replies(c.request(Kind.ARM, state()))
    assert reply.reason == "arm refused: GUID_OPTIONS is 0, set 8"
    assert c.s.state is S.STANDBY
    assert not commands(c)


def test_parameters_not_read_yet_reject_the_arm_for_now() -> None:
    c = session(ArduPilotAutopilot(), ParamReadings())
    c.beat(armed=False, mode=CopterMode.STABILIZE)
    c.run(1.0, state())
    [reply] = replies(c.request(Kind.ARM, state()))
    assert reply.result == MAV_RESULT_TEMPORARILY_REJECTED
    assert reply.reason == "arm refused: reading GUID_OPTIONS"


def test_a_configured_hover_throttle_stands_in_for_an_unanswered_one() -> None:
    gone = ParamReadings(values={}, unavailable=frozenset({"MPC_THR_HOVER", "COM_OF_LOSS_T"}))
    bare = session(Px4Autopilot(), gone)
    bare.beat(armed=False, mode=POSCTL_MODE)
    bare.run(1.5, state())
    [reply] = replies(bare.request(Kind.ARM, state()))
    assert reply.reason == "no MPC_THR_HOVER: set autopilot.hover_throttle"
    configured = session(Px4Autopilot(), gone, hover_throttle=0.45)
    configured.beat(armed=False, mode=POSCTL_MODE)
    configured.run(1.5, state())
    configured.request(Kind.ARM, state())
    assert configured.s.state is S.ARMING


def test_arm_on_start_tells_the_operator_once_what_to_set() -> None:
    defaults = ParamReadings(
        values={"MOT_THST_HOVER": 0.35, "GUID_OPTIONS": 8.0, "ATC_ANGLE_BOOST": 1.0}
    )
    c = session(ArduPilotAutopilot(), defaults, auto_arm=True)
    c.beat(armed=False, mode=CopterMode.STABILIZE)
    c.run(2.0, state())
    told = [a for a in c.actions if isinstance(a, Notice) and "ATC_ANGLE_BOOST" in a.text]
    assert told == [Notice(4, "arm refused: ATC_ANGLE_BOOST is 1, set 0")]
    assert not commands(c)
    c.s.on_vehicle_params(ARDU_PARAMS)
    c.run(0.2, state())
    assert [x.purpose for x in commands(c)] == ["arm_mode"]


def test_taking_a_px4_back_waits_for_its_stream() -> None:
    c = session(Px4Autopilot(), PX4_PARAMS)
    air = state(10.0)
    # the daemon restarted; PX4 lost its setpoints: CRITICAL in COM_OBL_RC_ACT's POSCTL
    c.beat(armed=True, mode=POSCTL_MODE, status=5)
    c.tick(air)
    assert c.s.state is S.HOLD
    for _ in range(round(1.1 / PERIOD_S)):
        c.tick(air)
    assert not [x for x in commands(c) if x.purpose == "offboard"]  # PX4 needs 1.2 s first
    for _ in range(round(0.2 / PERIOD_S)):
        c.tick(air)
    [back] = [x for x in commands(c) if x.purpose == "offboard"]
    assert back.params[:3] == (1.0, 6.0, 0.0)
    c.ack(MODE)
    c.beat(armed=True, mode=OFFBOARD_MODE, status=MAV_STATE_ACTIVE)
    c.tick(air)
    assert c.s.state is S.HOLD


def test_the_generic_vehicle_arms_without_a_mode_step() -> None:
    c = Clock(VehicleSession(SessionConfig(), 3.0))
    c.beat(armed=False)
    c.run(1.0, state())
    c.request(Kind.ARM, state())
    assert [x.purpose for x in commands(c)] == ["arm"]
    assert np.isfinite(c.s.entry_stream_s)
    assert c.s.entry_stream_s == 0.6


def test_an_armed_vehicle_is_adopted_only_once_its_parameters_allow_it() -> None:
    c = session(ArduPilotAutopilot(), ParamReadings())
    air = state(10.0)
    c.beat(armed=True, mode=CopterMode.GUIDED_NOGPS, status=MAV_STATE_ACTIVE)
    for _ in range(5):
        assert c.tick(air) is Output.SILENT  # reading its parameters: not commanded yet
    assert c.s.state is S.STANDBY
    c.s.on_vehicle_params(ARDU_PARAMS)
    c.tick(air)
    assert c.s.state is S.HOLD


def test_an_armed_vehicle_with_wrong_parameters_is_left_to_itself() -> None:
    wrong = ParamReadings(values={**ARDU_PARAMS.values, "GUID_OPTIONS": 0.0})
    c = session(ArduPilotAutopilot(), wrong)
    c.beat(armed=True, mode=CopterMode.GUIDED_NOGPS, status=MAV_STATE_ACTIVE)
    assert c.tick(state(10.0)) is Output.SILENT
    assert c.s.state is S.VEHICLE_FAILSAFE
    [why] = [a.reason for a in c.actions if isinstance(a, Transition) and a.current is c.s.state]
    assert why == "armed, left to itself: GUID_OPTIONS is 0, set 8"
