"""Every row of the session's transition table: the README's table is TRANSITIONS, and each
(from, to) is driven for real on the pure session (events in, the state and the transition
action out)."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from offboard.config.schema import SessionConfig
from offboard.core.mission.trajectory import Pose
from offboard.core.session.actions import Kind, Output, Request, Ticket, Transition
from offboard.core.session.autopilot import VehicleStatus
from offboard.core.session.machine import VehicleSession
from offboard.core.session.modes import SessionState as S
from offboard.core.session.transitions import COMMANDING, TRANSITIONS
from offboard.mavlink.generic_autopilot import GenericMode
from offboard.mavlink.messages.enums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
)

README = Path(__file__).resolve().parents[1] / "README.md"
PERIOD_S = 0.05
GROUND = 0.0
AIR = 10.0


def xi(z_m: float, roll_deg: float = 0.0) -> np.ndarray:
    state = np.zeros(12)
    state[4] = z_m
    state[6] = math.radians(roll_deg)
    return state


class Drive:
    """A session, its two clocks, and the transitions it made."""

    def __init__(self, **session: object) -> None:
        config = session.pop("config", SessionConfig())
        self.s = VehicleSession(config, 3.0, **session)  # type: ignore[arg-type]
        self.now = 0.0
        self.t = 0.0
        self.moves: list[tuple[S, S]] = []

    def _take(self, actions: list[object]) -> None:
        self.moves += [(a.previous, a.current) for a in actions if isinstance(a, Transition)]

    def beat(self, armed: bool, mode: int = GenericMode.OFFBOARD, status: int = 0) -> None:
        status = status or (MAV_STATE_ACTIVE if armed else MAV_STATE_STANDBY)
        self._take(self.s.on_heartbeat(self.now, VehicleStatus(armed, mode, status)))

    def tick(self, state: np.ndarray | None, thrust: float | None = None) -> Output:
        self.now += PERIOD_S
        self.t += PERIOD_S
        plan, actions = self.s.tick(self.now, self.t, state, thrust)
        self._take(actions)
        return plan.output

    def run(self, seconds: float, state: np.ndarray, armed: bool | None = None) -> None:
        for k in range(round(seconds / PERIOD_S)):
            if armed is not None and k % 20 == 0:
                self.beat(armed)
            self.tick(state)

    def ask(self, kind: Kind, state: np.ndarray | None, **kw: object) -> None:
        request = Request(kind, Ticket(0, "gcs"), **kw)  # type: ignore[arg-type]
        self._take(self.s.request(self.now, self.t, request, state))

    def ack(self, result: int = MAV_RESULT_ACCEPTED) -> None:
        self._take(self.s.on_ack(self.now, MAV_CMD_COMPONENT_ARM_DISARM, result))

    def later(self, seconds: float) -> None:
        """Let monotonic time pass without ticks (beyond the arm ACK's trust window)."""
        self.now += seconds


# ------------------------------------------------------------------ reaching each state
def standby(z_m: float = GROUND, **session: object) -> Drive:
    d = Drive(**session)
    d.beat(armed=False)
    d.run(1.0, xi(z_m))
    return d


def arming(z_m: float = GROUND, **session: object) -> Drive:
    d = standby(z_m, **session)
    d.ask(Kind.ARM, xi(z_m))
    return d


def landed() -> Drive:
    d = arming()
    d.ack()
    d.beat(armed=True)
    d.tick(xi(GROUND))
    return d


def hold() -> Drive:
    d = arming(AIR)
    d.ack()
    d.tick(xi(AIR))
    return d


def reference() -> Drive:
    d = standby(AIR, auto_arm=True, configured_start=Pose((0.0, 0.0, AIR), 0.0))
    d.ack()
    d.tick(xi(AIR))
    return d


REACH: dict[S, Callable[[], Drive]] = {
    S.DISCONNECTED: Drive,
    S.STANDBY: standby,
    S.ARMING: arming,
    S.LANDED: landed,
    S.HOLD: hold,
    S.REFERENCE: reference,
}


def reach(state: S) -> Drive:
    """A session in ``state`` (flying ones at 10 m, on the ground ones at 0 m)."""
    if state in REACH:
        d = REACH[state]()
    elif state is S.TAKEOFF:
        d = landed()
        d.ask(Kind.TAKEOFF, xi(GROUND), altitude_m=AIR)
    elif state is S.MISSION:
        d = hold()
        d._take(d.s.mission_started(d.now))
    elif state is S.LANDING:
        d = hold()
        d.ask(Kind.LAND, xi(AIR))
    elif state is S.HANDOVER:
        d = hold()
        d._take(d.s.handover(d.now, "stale_state"))
    elif state is S.VEHICLE_FAILSAFE:
        d = hold()
        d.beat(True, GenericMode.FAILSAFE_LAND, MAV_STATE_CRITICAL)
        d.tick(xi(AIR))
    else:  # CRASHED
        d = hold()
        d.tick(xi(0.5, roll_deg=70.0))
    assert d.s.state is state
    return d


def where(state: S) -> float:
    return GROUND if state in (S.DISCONNECTED, S.STANDBY, S.ARMING, S.LANDED) else AIR


# ------------------------------------------------------------------ triggers
def trigger(a: S, b: S) -> Drive:
    """Drive the session from ``a`` into ``b`` the way the product does."""
    if b is S.DISCONNECTED:
        d = reach(a)
        d.run(4.0, xi(where(a)))
        return d
    if b is S.CRASHED:
        d = reach(a)
        d.tick(xi(0.5, roll_deg=70.0))
        return d
    special: dict[tuple[S, S], Callable[[], Drive]] = {
        (S.DISCONNECTED, S.STANDBY): _link_up,
        (S.STANDBY, S.ARMING): lambda: arming(),
        (S.STANDBY, S.LANDED): _found_armed_on_the_ground,
        (S.STANDBY, S.HOLD): _restart_in_the_air,
        (S.STANDBY, S.VEHICLE_FAILSAFE): _restart_in_the_air_left_alone,
        (S.ARMING, S.STANDBY): _arm_refused,
        (S.ARMING, S.LANDED): lambda: landed(),
        (S.ARMING, S.HOLD): lambda: hold(),
        (S.ARMING, S.REFERENCE): lambda: reference(),
        (S.LANDED, S.TAKEOFF): lambda: reach(S.TAKEOFF),
        (S.LANDED, S.STANDBY): _disarm_on_the_ground,
        (S.TAKEOFF, S.HOLD): _takeoff_complete,
        (S.TAKEOFF, S.REFERENCE): _automatic_takeoff_complete,
        (S.LANDING, S.LANDED): _touchdown,
        (S.VEHICLE_FAILSAFE, S.HOLD): _taken_back,
        (S.CRASHED, S.STANDBY): _crash_cleared,
    }
    if (a, b) in special:
        return special[(a, b)]()
    if a is S.HANDOVER and b in COMMANDING:  # the watchdogs clear: back where it was
        d = reach(b)
        d._take(d.s.handover(d.now, "stale_state"))
        d._take(d.s.recovered(d.now))
        return d
    d = reach(a)
    if b is S.LANDING:
        d.ask(Kind.LAND, xi(AIR))
    elif b is S.HOLD:
        d.ask(Kind.HOLD, xi(AIR))
    elif b is S.MISSION:
        d._take(d.s.mission_started(d.now))
    elif b is S.HANDOVER:
        d._take(d.s.handover(d.now, "stale_state"))
    elif b is S.VEHICLE_FAILSAFE:
        d.beat(True, GenericMode.FAILSAFE_LAND, MAV_STATE_CRITICAL)
        d.tick(xi(AIR))
    elif b is S.STANDBY:  # the vehicle disarmed (a forced disarm, its own touchdown)
        d.later(2.0)
        d.beat(armed=False)
        d.tick(xi(AIR))
    return d


def _link_up() -> Drive:
    d = Drive()
    d.beat(armed=False)
    return d


def _found_armed_on_the_ground() -> Drive:
    d = standby()
    d.beat(armed=True)
    d.tick(xi(GROUND))
    return d


def _restart_in_the_air() -> Drive:
    d = Drive()
    d.beat(True, GenericMode.FAILSAFE_LAND, MAV_STATE_CRITICAL)
    d.tick(xi(AIR))
    return d


def _restart_in_the_air_left_alone() -> Drive:
    d = Drive(config=SessionConfig(restart_in_air="leave"))
    d.beat(armed=True)
    d.tick(xi(AIR))
    return d


def _arm_refused() -> Drive:
    d = arming()
    d.ack(MAV_RESULT_DENIED)
    return d


def _disarm_on_the_ground() -> Drive:
    d = landed()
    d.ask(Kind.DISARM, xi(GROUND))
    d.ack()
    return d


def _takeoff_complete() -> Drive:
    d = reach(S.TAKEOFF)
    d.run(15.0, xi(AIR), armed=True)
    return d


def _automatic_takeoff_complete() -> Drive:
    d = standby(GROUND, auto_arm=True, configured_start=Pose((0.0, 0.0, AIR), 0.0))
    d.ack()
    d.beat(armed=True)
    d.tick(xi(GROUND))
    assert d.s.state is S.TAKEOFF
    d.run(15.0, xi(AIR), armed=True)
    return d


def _touchdown() -> Drive:
    d = reach(S.LANDING)
    for _ in range(15):
        d.tick(xi(GROUND), thrust=0.5)
    return d


def _taken_back() -> Drive:
    d = reach(S.VEHICLE_FAILSAFE)
    d.ask(Kind.HOLD, xi(AIR))
    return d


def _crash_cleared() -> Drive:
    d = reach(S.CRASHED)
    d.later(2.0)
    d.beat(armed=False)
    d.tick(xi(GROUND))
    d.ask(Kind.CLEAR, xi(GROUND))
    return d


@pytest.mark.parametrize(
    ("a", "b"), sorted(TRANSITIONS, key=lambda p: (p[0].value, p[1].value)), ids=str
)
def test_every_transition_is_driven(a: S, b: S) -> None:
    d = trigger(a, b)
    assert d.s.state is b
    assert (a, b) in d.moves
    assert all(move in TRANSITIONS for move in d.moves)
    assert not d.s.refused_transitions


def _expand(cell: str) -> set[S]:
    cell = cell.strip()
    every = re.fullmatch(r"every state but (.+)", cell)
    if every:
        excluded = {S(name.strip()) for name in every.group(1).split(",")}
        return {state for state in S if state not in excluded}
    return {S(name.strip()) for name in cell.split(",")}


def test_the_readme_table_is_the_transition_table() -> None:
    text = README.read_text(encoding="utf-8")
    table = text.split("| from | to | when |", 1)[1].split("\n\n", 1)[0]
    rows: set[tuple[S, S]] = set()
    for line in table.splitlines()[2:]:
        cells = line.split("|")
        rows |= {(a, b) for a in _expand(cells[1]) for b in _expand(cells[2]) if a is not b}
    assert rows == set(TRANSITIONS)
