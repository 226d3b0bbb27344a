"""Mission execution, pure: time and vehicle state are arguments, events are return values.

The executor flies one item at a time. Each item becomes segments of a :class:`Plan`
(``trajectory``) starting from the previous item's target pose, so the reference is
continuous. An item is complete once the reference has arrived at its target, the vehicle is
within the acceptance radius (3-D distance) and the hold time (WAYPOINT p1, LOITER_TIME p1)
has run since it first arrived; then MISSION_ITEM_REACHED is emitted and, if the item's
``autocontinue`` is set, the next item starts (else the mission pauses). DO_CHANGE_SPEED
applies at once and emits no REACHED. After the last item the mission is complete and the
reference holds the last target.

The preview samples the current item's segments and, after the time the current item is
expected to complete, the nominal plan of the following items, so the MPC sees the path
coming; if the vehicle is late the following items are pushed back accordingly.

Frames: items are MAVLink local NED, the reference is the model frame (NWU); positions go
through :mod:`offboard.core.frames`, yaw psi = -yaw_ned (README, 'Conventions').
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import IntEnum

import numpy as np

from offboard.core.frames import model_from_ned_position
from offboard.core.mission.items import (
    ChangeSpeed,
    HelixItem,
    Item,
    Land,
    PositionNED,
    Takeoff,
    Waypoint,
)
from offboard.core.mission.trajectory import (
    HelixSegment,
    HoldSegment,
    Leg,
    MotionLimits,
    Plan,
    Pose,
    Segment,
    chain,
)
from offboard.core.mission.validate import EMPTY_MISSION, Geofence, Mission, check_geofence
from offboard.core.model import PSI, FloatArray, X, Y, Z
from offboard.core.reference import Helix
from offboard.errors import MissionError

MISSION_ERROR = 1
PREVIEW_LOOKAHEAD_S = 30.0
"""Following items are planned for the preview this far ahead of the current one, s (well
beyond any MPC horizon: N Ts = 3.5 s for the paper's tuning)."""
LANDED_TOLERANCE_M = 0.15
"""A land is complete within this distance of its ground point (tighter than acceptance)."""


class MissionState(IntEnum):
    """MAVLink MISSION_STATE."""

    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


@dataclass(frozen=True)
class ItemReached:
    """The item ``seq`` is complete (MISSION_ITEM_REACHED)."""

    seq: int


@dataclass(frozen=True)
class CurrentChanged:
    """The current item is now ``seq`` (MISSION_CURRENT)."""

    seq: int


@dataclass(frozen=True)
class MissionFinished:
    """The last item is complete."""


@dataclass(frozen=True)
class Landed:
    """A NAV_LAND item or command has touched down (reference at the ground, vehicle within
    :data:`LANDED_TOLERANCE_M` of it); the daemon may disarm."""


Event = ItemReached | CurrentChanged | MissionFinished | Landed


def pose_from_state(xi: FloatArray) -> Pose:
    """Position and yaw of a model-frame 12-vector state."""
    return Pose((float(xi[X]), float(xi[Y]), float(xi[Z])), float(xi[PSI]))


def _model_position(north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
    p = model_from_ned_position(np.array([north_m, east_m, down_m]))
    return (float(p[0]), float(p[1]), float(p[2]))


def _ned_position(pose: Pose) -> tuple[float, float, float]:
    return _model_position(*pose.position_m)  # the map is its own inverse


def _model_yaw(yaw_deg_ned: float | None, previous_rad: float) -> float:
    return previous_rad if yaw_deg_ned is None else -math.radians(yaw_deg_ned)


@dataclass(frozen=True)
class _ItemPlan:
    """Segments of one item, the time its motion ends, its target, and its completion rule."""

    segments: tuple[Segment, ...]
    motion_end_s: float
    target: Pose
    hold_s: float
    acceptance_m: float


@dataclass(frozen=True)
class _Current:
    index: int
    plan: _ItemPlan
    arrived_at_s: float | None
    limits: MotionLimits
    rest: Plan | None = None
    """Nominal plan of the following items (relative time), built on first use."""


class MissionExecutor:
    """Which item is current, when it is reached, and the reference to fly.

    Args:
        limits: default motion limits (DO_CHANGE_SPEED changes them for the mission).
        acceptance_radius_m: radius of items that give 0, m.
        land_descent_speed_m_s: descent speed of a land, m/s.
        fence: geofence for LOCAL_OFFSET_NED items, re-checked at start.
    """

    def __init__(
        self,
        limits: MotionLimits,
        acceptance_radius_m: float,
        land_descent_speed_m_s: float,
        fence: Geofence,
    ) -> None:
        self._default_limits = limits
        self._acceptance_m = acceptance_radius_m
        self._land_speed_m_s = land_descent_speed_m_s
        self._fence = fence
        self._mission = EMPTY_MISSION
        self._state = MissionState.NO_MISSION
        self._current_seq = 0
        self._active: _Current | None = None
        self._hold: Plan | None = None
        self._landing: tuple[Plan, float, Pose] | None = None
        self._paused_at: tuple[float, Pose] | None = None

    # ------------------------------------------------------------------ status
    @property
    def state(self) -> MissionState:
        """MISSION_STATE of the mission."""
        return self._state

    @property
    def current_seq(self) -> int:
        """The current item (MISSION_CURRENT.seq)."""
        return self._current_seq

    @property
    def mission(self) -> Mission:
        """The mission loaded."""
        return self._mission

    @property
    def flying(self) -> bool:
        """Whether the executor gives the reference (mission active, paused, complete,
        holding after a replaced mission, or landing)."""
        return self._active is not None or self._hold is not None or self._landing is not None

    @property
    def in_mission_mode(self) -> bool:
        """Whether the mission is being executed (MISSION_CURRENT.mission_mode 1)."""
        return self._active is not None and self._landing is None

    def progress(self, t_s: float, state: FloatArray) -> tuple[float, float] | None:
        """Distance from ``state`` to the current item's target (m) and the time its motion
        still takes (s), while an item is being flown; else None."""
        current = self._active
        if current is None or self._state != MissionState.ACTIVE:
            return None
        target = np.asarray(current.plan.target.position_m)
        here = np.array([float(state[X]), float(state[Y]), float(state[Z])])
        return float(np.linalg.norm(target - here)), max(0.0, current.plan.motion_end_s - t_s)

    # ------------------------------------------------------------------ commands
    def load(self, mission: Mission, now_s: float) -> None:
        """Make ``mission`` the loaded one; a running mission stops and its reference holds."""
        if self.flying:
            self._hold = Plan((HoldSegment(now_s, self._reference_pose(now_s)),))
        self._active = None
        self._landing = None
        self._paused_at = None
        self._mission = mission
        self._current_seq = 0
        self._state = MissionState.NOT_STARTED if mission.count else MissionState.NO_MISSION

    def start(self, now_s: float, state: FloatArray, first_seq: int | None = None) -> list[Event]:
        """MAV_CMD_MISSION_START: fly from ``first_seq`` (default: the current item).

        Raises:
            MissionError: no mission, a bad first item, or LOCAL_OFFSET_NED targets that
                leave the geofence from where the vehicle is.
        """
        if not self._mission.count:
            raise MissionError("no mission to start", result=MISSION_ERROR)
        seq = self._current_seq if first_seq is None else first_seq
        if self._state == MissionState.COMPLETE and first_seq is None:
            seq = 0
        if not 0 <= seq < self._mission.count:
            raise MissionError(f"no item {seq}", result=MISSION_ERROR)
        pose = self._reference_pose(now_s) if self.flying else pose_from_state(state)
        check_geofence(self._mission.items[seq:], self._fence, _ned_position(pose))
        self._landing = None
        self._hold = None
        self._paused_at = None
        self._state = MissionState.ACTIVE
        return self._begin(seq, now_s, pose, self._default_limits)

    def pause(self, now_s: float) -> bool:
        """DO_PAUSE_CONTINUE 0: hold where the reference is. False if nothing to pause."""
        if self._active is None or self._state != MissionState.ACTIVE or self._landing:
            return False
        pose = self._reference_pose(now_s)
        self._paused_at = (now_s, pose)
        self._state = MissionState.PAUSED
        return True

    def resume(self, now_s: float) -> list[Event]:
        """DO_PAUSE_CONTINUE 1: continue the current item from where the pause held.

        Raises:
            MissionError: the mission is not paused.
        """
        current = self._active
        if current is None or self._state != MissionState.PAUSED:
            raise MissionError("mission is not paused", result=MISSION_ERROR)
        paused = self._paused_at
        self._paused_at = None
        self._state = MissionState.ACTIVE
        if paused is None:  # paused by autocontinue = 0 after an item: go on to the next
            return self._advance(now_s, current)
        paused_s, pose = paused
        item = self._mission.items[current.index]
        helix_offset = None
        if isinstance(item, HelixItem):
            helix = [s for s in current.plan.segments if isinstance(s, HelixSegment)]
            if helix and paused_s >= helix[0].start_s:
                helix_offset = paused_s - helix[0].start_s
        return self._begin(current.index, now_s, pose, current.limits, helix_offset)

    def set_current(self, seq: int, now_s: float) -> list[Event]:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: go to item ``seq``.

        Raises:
            MissionError: no such item.
        """
        if not 0 <= seq < self._mission.count:
            raise MissionError(f"no item {seq}", result=MISSION_ERROR)
        if self._active is not None and self._state == MissionState.ACTIVE:
            return self._begin(seq, now_s, self._reference_pose(now_s), self._active.limits)
        self._current_seq = seq
        if self._active is not None:
            self._active = replace(self._active, index=seq)
            self._paused_at = (now_s, self._reference_pose(now_s))
        if self._state == MissionState.COMPLETE:
            self._state = MissionState.PAUSED
        return [CurrentChanged(seq)]

    def land(self, now_s: float, state: FloatArray) -> None:
        """NAV_LAND command: descend where the reference (or the vehicle) is, at once."""
        pose = self._reference_pose(now_s) if self.flying else pose_from_state(state)
        ground = Pose((pose.position_m[0], pose.position_m[1], 0.0), pose.yaw_rad)
        limits = replace(self._default_limits, descent_speed_m_s=self._land_speed_m_s)
        plan = chain((Leg.between(now_s, pose, ground, limits),))
        self._landing = (plan, plan.end_s, ground)
        if self._state == MissionState.ACTIVE:
            self._state = MissionState.PAUSED

    # ------------------------------------------------------------------ per tick
    def update(self, now_s: float, state: FloatArray) -> list[Event]:
        """Advance with the vehicle state (model frame 12-vector) at ``now_s``."""
        position = np.array([state[X], state[Y], state[Z]], dtype=float)
        if self._landing is not None:
            _plan, end_s, ground = self._landing
            tolerance = min(self._acceptance_m, LANDED_TOLERANCE_M)
            close = np.linalg.norm(position - ground.position_m) <= tolerance
            if now_s >= end_s and close:
                self._landing = None
                self._hold = Plan((HoldSegment(now_s, ground),))
                return [Landed()]
            return []
        current = self._active
        if current is None or self._state != MissionState.ACTIVE or self._paused_at:
            return []
        item_plan = current.plan
        distance = float(np.linalg.norm(position - item_plan.target.position_m))
        arrived = current.arrived_at_s
        if arrived is None:
            if now_s < item_plan.motion_end_s or distance > item_plan.acceptance_m:
                return []
            arrived = now_s
            current = replace(current, arrived_at_s=arrived)
            self._active = current
        if now_s < arrived + item_plan.hold_s or distance > item_plan.acceptance_m:
            return []
        return self._complete(now_s, current)

    def preview(self, t_s: float, horizon: int, period_s: float) -> FloatArray:
        """r(t + i Ts), i = 1..N, as N x 6 rows (model frame) — only while :attr:`flying`."""
        times = t_s + period_s * np.arange(1, horizon + 1, dtype=float)
        return self.sample(times, t_s)

    def sample(self, times_s: FloatArray, now_s: float) -> FloatArray:
        """Reference rows at ``times_s`` as seen at ``now_s``."""
        if self._landing is not None:
            return self._landing[0].sample(times_s)
        if self._hold is not None:
            return self._hold.sample(times_s)
        current = self._active
        if current is None:
            return np.zeros((len(times_s), 6))
        if self._paused_at is not None:
            return HoldSegment(now_s, self._paused_at[1]).sample(times_s)
        plan = current.plan
        rows = Plan(plan.segments).sample(times_s)
        if self._state != MissionState.ACTIVE:
            return rows
        done_s = self._expected_completion_s(now_s, current)
        later = times_s >= done_s
        if np.any(later) and current.index + 1 < self._mission.count:
            rest = current.rest
            if rest is None:
                rest = self._nominal_rest(current)
                self._active = replace(current, rest=rest)
            rows[later] = rest.sample(times_s[later] - done_s)
        return rows

    # ------------------------------------------------------------------ internals
    def _reference_pose(self, now_s: float) -> Pose:
        row = self.sample(np.array([now_s]), now_s)[0]
        return Pose((float(row[0]), float(row[1]), float(row[2])), float(row[5]))

    def _expected_completion_s(self, now_s: float, current: _Current) -> float:
        plan = current.plan
        if current.arrived_at_s is not None:
            return max(current.arrived_at_s + plan.hold_s, now_s)
        return max(plan.motion_end_s, now_s) + plan.hold_s

    def _nominal_rest(self, current: _Current) -> Plan:
        """The items after the current one, planned from its target at relative time 0."""
        pose, limits, t = current.plan.target, current.limits, 0.0
        segments: list[Segment] = []
        for item in self._mission.items[current.index + 1 :]:
            if t > PREVIEW_LOOKAHEAD_S:
                break
            if isinstance(item, ChangeSpeed):
                limits = self._changed(limits, item)
                continue
            item_plan = self._plan_item(item, t, pose, limits, None)
            segments.extend(item_plan.segments)
            t = item_plan.motion_end_s + item_plan.hold_s
            pose = item_plan.target
            if not item.autocontinue:
                break
        return chain(segments) if segments else Plan((HoldSegment(0.0, pose),))

    def _begin(
        self,
        seq: int,
        now_s: float,
        pose: Pose,
        limits: MotionLimits,
        helix_offset_s: float | None = None,
    ) -> list[Event]:
        events: list[Event] = []
        while seq < self._mission.count:
            item = self._mission.items[seq]
            if seq != self._current_seq or not events:
                events.append(CurrentChanged(seq))
            self._current_seq = seq
            if isinstance(item, ChangeSpeed):
                limits = self._changed(limits, item)
                seq += 1
                continue
            plan = self._plan_item(item, now_s, pose, limits, helix_offset_s)
            self._active = _Current(seq, plan, None, limits)
            return events
        return [*events, *self._finish(now_s, pose, limits)]

    def _finish(self, now_s: float, pose: Pose, limits: MotionLimits) -> list[Event]:
        self._state = MissionState.COMPLETE
        hold = _ItemPlan((HoldSegment(now_s, pose),), now_s, pose, 0.0, self._acceptance_m)
        self._active = _Current(self._mission.count - 1, hold, now_s, limits)
        return [MissionFinished()]

    def _complete(self, now_s: float, current: _Current) -> list[Event]:
        item = self._mission.items[current.index]
        events: list[Event] = [ItemReached(item.seq)]
        if isinstance(item, Land):
            events.append(Landed())
        if not item.autocontinue:
            hold = _ItemPlan(
                (HoldSegment(now_s, current.plan.target),),
                now_s,
                current.plan.target,
                0.0,
                current.plan.acceptance_m,
            )
            self._active = replace(current, plan=hold)
            self._state = MissionState.PAUSED
            return events
        return events + self._advance(now_s, current)

    def _advance(self, now_s: float, current: _Current) -> list[Event]:
        nxt = current.index + 1
        if nxt >= self._mission.count:
            return self._finish(now_s, current.plan.target, current.limits)
        return self._begin(nxt, now_s, current.plan.target, current.limits)

    def _changed(self, limits: MotionLimits, item: ChangeSpeed) -> MotionLimits:
        d = self._default_limits
        if item.kind == "horizontal":
            return replace(limits, horizontal_speed_m_s=item.speed_m_s or d.horizontal_speed_m_s)
        if item.kind == "climb":
            return replace(limits, climb_speed_m_s=item.speed_m_s or d.climb_speed_m_s)
        return replace(limits, descent_speed_m_s=item.speed_m_s or d.descent_speed_m_s)

    def _target(self, position: PositionNED, pose: Pose) -> tuple[float, float, float]:
        if position.relative:
            n, e, d = _ned_position(pose)
            return _model_position(n + position.north_m, e + position.east_m, d + position.down_m)
        return _model_position(position.north_m, position.east_m, position.down_m)

    def _plan_item(
        self,
        item: Item,
        start_s: float,
        pose: Pose,
        limits: MotionLimits,
        helix_offset_s: float | None,
    ) -> _ItemPlan:
        acceptance = self._acceptance_m
        if isinstance(item, Waypoint):
            target = Pose(self._target(item.position, pose), _model_yaw(item.yaw_deg, pose.yaw_rad))
            leg = Leg.between(start_s, pose, target, limits)
            radius = item.acceptance_radius_m or acceptance
            return _ItemPlan((leg,), leg.end_s, leg.end, item.hold_s, radius)
        if isinstance(item, Takeoff):
            x, y, z = pose.position_m
            altitude = z + item.altitude_m if item.relative else item.altitude_m
            target = Pose((x, y, altitude), _model_yaw(item.yaw_deg, pose.yaw_rad))
            leg = Leg.between(start_s, pose, target, limits)
            return _ItemPlan((leg,), leg.end_s, leg.end, 0.0, acceptance)
        if isinstance(item, Land):
            return self._plan_land(item, start_s, pose, limits)
        if isinstance(item, HelixItem):
            return self._plan_helix(item, start_s, pose, limits, helix_offset_s)
        hold = HoldSegment(start_s, pose, 0.0)
        return _ItemPlan((hold,), start_s, pose, 0.0, acceptance)

    def _plan_land(self, item: Land, start_s: float, pose: Pose, limits: MotionLimits) -> _ItemPlan:
        n, e, d = _ned_position(pose)
        if item.north_m is not None and item.east_m is not None:
            n, e = (
                (n + item.north_m, e + item.east_m)
                if item.relative
                else (item.north_m, item.east_m)
            )
        yaw = _model_yaw(item.yaw_deg, pose.yaw_rad)
        above = Pose(_model_position(n, e, d), yaw)
        ground = Pose(_model_position(n, e, item.ground_down_m), yaw)
        over = Leg.between(start_s, pose, above, limits)
        down_limits = replace(limits, descent_speed_m_s=self._land_speed_m_s)
        down = Leg.between(over.end_s, over.end, ground, down_limits)
        tolerance = min(self._acceptance_m, LANDED_TOLERANCE_M)
        return _ItemPlan((over, down), down.end_s, down.end, 0.0, tolerance)

    def _plan_helix(
        self,
        item: HelixItem,
        start_s: float,
        pose: Pose,
        limits: MotionLimits,
        offset_s: float | None,
    ) -> _ItemPlan:
        centre = self._target(item.centre, pose)
        helix = Helix(
            radius_m=item.radius_m,
            omega_rad_s=item.omega_rad_s,
            climb_rate_m_s=item.climb_rate_m_s,
            centre_m=centre,
            start_s=start_s,
            duration_s=item.duration_s,
            yaw_rad=pose.yaw_rad,
        )
        if offset_s is not None:  # resuming mid-helix: no transfer, continue the turn
            segment = HelixSegment(replace(helix, start_s=start_s - offset_s))
            return _ItemPlan((segment,), segment.end_s, segment.end_pose(), 0.0, self._acceptance_m)
        first = HelixSegment(helix).start_pose()
        transfer = Leg.between(start_s, pose, first, limits)
        segment = HelixSegment(replace(helix, start_s=transfer.end_s))
        return _ItemPlan(
            (transfer, segment), segment.end_s, segment.end_pose(), 0.0, self._acceptance_m
        )
