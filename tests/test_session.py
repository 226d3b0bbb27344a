"""The vehicle session, pure: events in, actions out (offboard.core.session)."""

from __future__ import annotations

import numpy as np
import pytest

from offboard.config.schema import SessionConfig
from offboard.core.session.actions import (
    Kind,
    MissionAction,
    MissionStep,
    Notice,
    Output,
    Reply,
    Request,
    Ticket,
    Transition,
)
from offboard.core.session.autopilot import VehicleCommand, VehicleStatus
from offboard.core.session.machine import VehicleSession
from offboard.core.session.modes import SessionState as S
from offboard.core.session.transitions import TRANSITIONS
from offboard.mavlink.generic_autopilot import GenericMode
from offboard.mavlink.messages.enums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
    MAV_STATE_STANDBY,
)

PERIOD_S = 0.05


def state(z_m: float = 0.0, zd_m_s: float = 0.0, roll_rad: float = 0.0) -> np.ndarray:
    xi = np.zeros(12)
    xi[4], xi[5], xi[6] = z_m, zd_m_s, roll_rad
    return xi


class Clock:
    """Drives a session: both clocks advance one period per tick."""

    def __init__(self, session: VehicleSession) -> None:
        self.s = session
        self.now = 0.0
        self.t = 0.0
        self.actions: list[object] = []

    def beat(self, armed: bool, mode: int = GenericMode.OFFBOARD, status: int = 0) -> None:
        status = status or (MAV_STATE_ACTIVE if armed else MAV_STATE_STANDBY)
        self.actions += self.s.on_heartbeat(self.now, VehicleStatus(armed, mode, status))

    def tick(self, xi: np.ndarray | None, thrust: float | None = None) -> Output:
        self.now += PERIOD_S
        self.t += PERIOD_S
        plan, actions = self.s.tick(self.now, self.t, xi, thrust)
        self.actions += actions
        return plan.output

    def run(self, seconds: float, xi: np.ndarray, armed: bool | None = None) -> None:
        for k in range(round(seconds / PERIOD_S)):
            if armed is not None and k % 20 == 0:
                self.beat(armed)
            self.tick(xi)

    def request(self, kind: Kind, xi: np.ndarray | None, **kw: object) -> list[object]:
        out = self.s.request(self.now, self.t, Request(kind, Ticket(1, "gcs"), **kw), xi)  # type: ignore[arg-type]
        self.actions += out
        return out

    def sent(self, command: int) -> list[VehicleCommand]:
        return [a for a in self.actions if isinstance(a, VehicleCommand) and a.command == command]

    def ack(self, command: int, result: int = MAV_RESULT_ACCEPTED) -> None:
        self.actions += self.s.on_ack(self.now, command, result)

    def states(self) -> list[S]:
        return [a.current for a in self.actions if isinstance(a, Transition)]


def replies(actions: list[object]) -> list[Reply]:
    return [a for a in actions if isinstance(a, Reply)]


@pytest.fixture
def c() -> Clock:
    return Clock(VehicleSession(SessionConfig(), heartbeat_timeout_s=3.0))


def test_every_transition_taken_is_in_the_table(c: Clock) -> None:
    ground_start_to_standby(c)
    pairs = list(zip([S.DISCONNECTED, *c.states()], c.states(), strict=False))
    assert all(pair in TRANSITIONS for pair in pairs)


def ground_start_to_standby(c: Clock) -> None:
    c.beat(armed=False)
    assert c.s.state is S.STANDBY
    assert c.tick(state()) is Output.IDLE  # the stream runs before any arm
    early = c.request(Kind.ARM, state())
    assert replies(early)[0].result == MAV_RESULT_TEMPORARILY_REJECTED
    c.run(1.0, state())
    c.request(Kind.ARM, state())
    assert c.s.state is S.ARMING
    assert c.sent(MAV_CMD_COMPONENT_ARM_DISARM)
    assert c.tick(state()) is Output.IDLE  # streams through arming
    c.ack(MAV_CMD_COMPONENT_ARM_DISARM)
    assert replies(c.actions)[-1].result == MAV_RESULT_ACCEPTED  # after the vehicle said so
    c.beat(armed=True)
    c.tick(state())
    assert c.s.state is S.LANDED
    c.request(Kind.TAKEOFF, state(), altitude_m=10.0)
    assert c.s.state is S.TAKEOFF
    # the takeoff reference is a ramp, never a step
    plan = c.s.plan(c.t, state())
    assert plan.output is Output.CONTROL
    assert plan.plan is not None
    z = plan.plan.sample(np.array([c.t, c.t + 1.0, c.t + 30.0]))[:, 2]
    assert z[0] == pytest.approx(0.0, abs=1e-6)
    assert 0.0 < z[1] < 1.5
    assert z[2] == pytest.approx(10.0)
    c.run(15.0, state(10.0), armed=True)
    assert c.s.state is S.HOLD
    c.request(Kind.LAND, state(10.0))
    assert c.s.state is S.LANDING
    c.run(3.0, state(5.0, -1.0), armed=True)
    for _ in range(15):  # on the ground, thrust low: touchdown
        c.tick(state(0.0), thrust=0.5)
    assert c.s.state is S.LANDED
    c.run(2.5, state(), armed=True)
    assert c.sent(MAV_CMD_COMPONENT_ARM_DISARM)[-1].params[0] == 0.0  # disarm after touchdown
    c.ack(MAV_CMD_COMPONENT_ARM_DISARM)
    assert c.s.state is S.STANDBY


def test_ground_start_arm_takeoff_hold_land_disarm(c: Clock) -> None:
    ground_start_to_standby(c)
    assert c.states() == [
        S.STANDBY,
        S.ARMING,
        S.LANDED,
        S.TAKEOFF,
        S.HOLD,
        S.LANDING,
        S.LANDED,
        S.STANDBY,
    ]


def test_arm_refusals_say_why(c: Clock) -> None:
    assert "no vehicle" in replies(c.request(Kind.ARM, state()))[0].reason
    c.beat(armed=False)
    c.run(1.0, state())
    tilted = replies(c.request(Kind.ARM, state(roll_rad=0.3)))[0]
    assert tilted.result == MAV_RESULT_DENIED
    assert "not level" in tilted.reason
    stale = replies(c.request(Kind.ARM, None))[0]
    assert "stale" in stale.reason


def test_a_refused_arm_returns_to_standby_with_the_vehicle_result(c: Clock) -> None:
    c.beat(armed=False)
    c.run(1.0, state())
    c.request(Kind.ARM, state())
    c.ack(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_DENIED)
    assert c.s.state is S.STANDBY
    assert replies(c.actions)[-1].result == MAV_RESULT_DENIED


def test_vehicle_failsafe_is_respected_and_never_rearmed() -> None:
    c = Clock(VehicleSession(SessionConfig(), 3.0, auto_arm=True))
    c.beat(armed=False)
    c.run(1.0, state(10.0))
    c.ack(MAV_CMD_COMPONENT_ARM_DISARM)
    c.beat(armed=True)
    c.run(2.0, state(10.0))
    assert c.s.state in (S.HOLD, S.REFERENCE)
    c.beat(armed=True, mode=GenericMode.FAILSAFE_LAND, status=MAV_STATE_CRITICAL)
    assert c.tick(state(10.0)) is Output.SILENT
    assert c.s.state is S.VEHICLE_FAILSAFE
    assert any(isinstance(a, Notice) and "failsafe" in a.text for a in c.actions)
    c.beat(armed=False)
    c.tick(state())
    assert c.s.state is S.STANDBY
    arms_before = len(c.sent(MAV_CMD_COMPONENT_ARM_DISARM))
    c.run(60.0, state(), armed=False)
    assert len(c.sent(MAV_CMD_COMPONENT_ARM_DISARM)) == arms_before  # zero automatic arms


def test_a_hard_touchdown_latches_a_crash_until_cleared(c: Clock) -> None:
    c.beat(armed=False)
    c.run(1.0, state(10.0))
    c.request(Kind.ARM, state(10.0))
    c.ack(MAV_CMD_COMPONENT_ARM_DISARM)
    c.tick(state(10.0))
    assert c.s.state is S.HOLD
    c.tick(state(0.5, -6.0))
    c.tick(state(0.0, 0.0))
    assert c.s.state is S.CRASHED
    c.run(3.0, state(), armed=False)  # (a disarmed beat just after the arm ACK is not believed)
    refused = replies(c.request(Kind.ARM, state()))[0]
    assert refused.result == MAV_RESULT_DENIED
    assert "crash" in refused.reason
    c.request(Kind.CLEAR, state())
    assert c.s.state is S.STANDBY


def test_a_crash_the_vehicle_goes_on_reporting_stays_cleared(c: Clock) -> None:
    c.beat(armed=False)
    c.run(1.0, state())
    c.beat(armed=False, mode=GenericMode.CRASHED, status=MAV_STATE_EMERGENCY)
    c.tick(state())
    assert c.s.state is S.CRASHED
    c.request(Kind.CLEAR, state())
    c.run(3.0, state())
    c.beat(armed=False, mode=GenericMode.CRASHED, status=MAV_STATE_EMERGENCY)
    c.tick(state())
    assert c.s.state is S.STANDBY  # the same report is not a new crash


def test_heartbeat_loss_disconnects(c: Clock) -> None:
    c.beat(armed=False)
    c.run(4.0, state())
    assert c.s.state is S.DISCONNECTED


def test_restart_in_air_takes_the_vehicle_back_holding() -> None:
    c = Clock(VehicleSession(SessionConfig(), 3.0))
    c.beat(armed=True, mode=GenericMode.FAILSAFE_LAND, status=MAV_STATE_CRITICAL)
    out = c.tick(state(8.0, -0.7))
    assert c.s.state is S.HOLD
    assert out is Output.CONTROL
    assert any(isinstance(a, MissionAction) for a in c.actions)
    plan = c.s.plan(c.t, state(8.0, -0.7))
    assert plan.plan is not None
    z_now, z_then, z_end = plan.plan.sample(np.array([c.t, c.t + 0.1, c.t + 30.0]))[:, 2]
    assert z_now == pytest.approx(8.0)  # no jump: it starts where the vehicle is ...
    assert (z_then - z_now) / 0.1 == pytest.approx(-0.7, abs=0.06)  # ... moving as it moves
    assert z_end == pytest.approx(8.0 - 0.7**2 / 2.0, abs=1e-6)  # and stops braking at 1 m/s^2
    # It asks the vehicle back to offboard once its commands have streamed arm_stream_s (the
    # vehicle refuses offboard control without a live stream).
    adopted_t = c.t
    while not c.sent(MAV_CMD_DO_SET_MODE):
        c.beat(armed=True, mode=GenericMode.FAILSAFE_LAND, status=MAV_STATE_CRITICAL)
        assert c.tick(state(7.9, -0.7)) is Output.CONTROL
        assert c.t - adopted_t < 1.0
    assert c.t - adopted_t >= SessionConfig().arm_stream_s - 1e-9
    assert c.s.state is S.HOLD
    c.ack(MAV_CMD_DO_SET_MODE)
    # Accepted; its last HEARTBEAT still says failsafe: not taken for a new failsafe.
    for _ in range(10):
        assert c.tick(state(7.9, -0.7)) is Output.CONTROL
    assert c.s.state is S.HOLD
    assert not any(isinstance(a, Notice) and "back under offboard" in a.text for a in c.actions)
    c.beat(armed=True)
    c.tick(state(7.9))
    assert any(isinstance(a, Notice) and "back under offboard" in a.text for a in c.actions)
    for _ in range(10):
        c.tick(state(7.9))
    assert c.s.state is S.HOLD
    assert len(c.sent(MAV_CMD_DO_SET_MODE)) == 1


def test_a_vehicle_that_does_not_return_to_offboard_is_left_to_itself() -> None:
    c = Clock(VehicleSession(SessionConfig(), 30.0))
    c.beat(armed=True, mode=GenericMode.FAILSAFE_LAND, status=MAV_STATE_CRITICAL)
    c.tick(state(8.0, -0.7))
    while not c.sent(MAV_CMD_DO_SET_MODE):
        c.tick(state(7.9, -0.7))
    c.ack(MAV_CMD_DO_SET_MODE, MAV_RESULT_DENIED)
    assert c.s.state is S.VEHICLE_FAILSAFE
    assert c.tick(state(7.8, -0.7)) is Output.SILENT


def test_a_mission_start_while_arming_on_start_waits_for_the_arm_then_flies_it() -> None:
    c = Clock(VehicleSession(SessionConfig(), 3.0, auto_arm=True))
    c.beat(armed=False)
    c.run(1.0, state(10.0))
    assert c.s.state is S.ARMING  # arm_on_start, in the air
    early = replies(c.request(Kind.MISSION_START, state(10.0)))[0]
    assert early.result == MAV_RESULT_TEMPORARILY_REJECTED  # the operator retries
    c.ack(MAV_CMD_COMPONENT_ARM_DISARM)
    assert replies(c.request(Kind.MISSION_START, state(10.0)))[-1].result == MAV_RESULT_ACCEPTED
    c.beat(armed=True)
    c.tick(state(10.0))
    assert c.s.state is S.HOLD  # not the configured reference: the mission starts from here
    assert [a.step for a in c.actions if isinstance(a, MissionAction)] == [MissionStep.START]


def test_stop_in_flight_asks_the_vehicle_to_land(c: Clock) -> None:
    c.beat(armed=False)
    c.run(1.0, state(10.0))
    c.request(Kind.ARM, state(10.0))
    c.ack(MAV_CMD_COMPONENT_ARM_DISARM)
    c.tick(state(10.0))
    c.actions += c.s.begin_stop(c.now)
    assert c.sent(MAV_CMD_NAV_LAND)
    assert not c.s.stopped
    c.ack(MAV_CMD_NAV_LAND)
    assert c.s.stopped


def test_the_landing_ramp_brakes_then_descends_within_its_speeds() -> None:
    from offboard.core.session.ramps import LAND_BELOW_GROUND_M, landing_plan

    config = SessionConfig()
    moving = state(10.0)
    moving[1] = 2.0  # 2 m/s north
    plan = landing_plan(config, 0.0, moving, 0.0, brake_m_s2=0.5)
    times = np.arange(0.0, 60.0, 0.01)
    rows = plan.sample(times)
    velocity = np.diff(rows[:, 0:3], axis=0) / 0.01
    assert rows[0, 0] == pytest.approx(0.0)  # starts where the vehicle is
    assert velocity[0, 0] == pytest.approx(2.0, abs=0.01)  # at its speed
    assert rows[-1, 0] == pytest.approx(2.0**2 / (2 * 0.5), abs=1e-3)  # stops braking at 0.5
    assert rows[-1, 2] == pytest.approx(-LAND_BELOW_GROUND_M)  # presses below the ground
    assert -velocity[:, 2].min() <= config.descent_speed_m_s + 1e-6
    low = rows[1:, 2] < config.land_slow_height_m - 1e-6
    assert -velocity[low, 2].min() <= config.land_speed_m_s + 1e-6


def test_a_disarm_while_arming_cancels_the_arm_and_returns_to_standby(c: Clock) -> None:
    c.beat(armed=False)
    c.run(1.0, state())
    c.request(Kind.ARM, state())
    arm_ticket = replies(c.actions)
    c.request(Kind.DISARM, state())
    assert [r.result for r in replies(c.actions)][len(arm_ticket) :] == [6]  # CANCELLED
    c.ack(MAV_CMD_COMPONENT_ARM_DISARM)
    assert c.s.state is S.STANDBY
    assert replies(c.actions)[-1].result == MAV_RESULT_ACCEPTED


def test_takeoff_is_refused_above_the_ceiling_and_while_disarming() -> None:
    c = Clock(VehicleSession(SessionConfig(), 3.0, max_altitude_m=120.0))
    c.beat(armed=False)
    c.run(1.0, state())
    high = replies(c.request(Kind.TAKEOFF, state(), altitude_m=200.0))[0]
    assert high.result == MAV_RESULT_DENIED
    assert "above" in high.reason
    assert c.s.state is S.STANDBY  # not even armed
    c.request(Kind.ARM, state())
    c.ack(MAV_CMD_COMPONENT_ARM_DISARM)
    c.beat(armed=True)
    c.tick(state())
    c.request(Kind.DISARM, state())  # sent, not answered yet
    late = replies(c.request(Kind.TAKEOFF, state()))[-1]
    assert late.result == MAV_RESULT_TEMPORARILY_REJECTED
    assert c.s.state is S.LANDED


def test_a_restart_leaves_a_vehicle_that_lands_or_holds_by_itself_alone() -> None:
    c = Clock(VehicleSession(SessionConfig(), 3.0))
    c.beat(armed=True, mode=GenericMode.LAND)
    c.tick(state(6.0, -0.7))
    assert c.s.state is S.VEHICLE_FAILSAFE
    assert not c.sent(MAV_CMD_DO_SET_MODE)


def test_a_crash_answers_the_request_it_interrupts(c: Clock) -> None:
    c.beat(armed=False)
    c.run(1.0, state(10.0))
    c.request(Kind.ARM, state(10.0))
    c.ack(MAV_CMD_COMPONENT_ARM_DISARM)
    c.tick(state(10.0))
    c.request(Kind.DISARM, state(10.0), force=True)
    waiting = len(replies(c.actions))
    c.tick(state(0.5, roll_rad=1.3))
    assert c.s.state is S.CRASHED
    assert len(replies(c.actions)) == waiting + 1  # the forced disarm got an answer
