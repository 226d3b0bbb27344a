"""MissionService: the mission microservice, storage, executor and mission commands, pure.

Time is an argument everywhere, the vehicle state (model frame 12-vector) is handed in,
persistence is injected (:class:`~offboard.core.mission.persistence.MissionPersistence`), and
every method returns the :mod:`.messages` to send; the shells
(``offboard.daemon.mission_endpoint``, ``offboard.daemon.gcs``) do the I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from offboard.config.schema import Config
from offboard.core.mission.executor import (
    CurrentChanged,
    Event,
    ItemReached,
    Landed,
    MissionExecutor,
    MissionFinished,
    MissionState,
)
from offboard.core.mission.items import Home, RawItem, SpeedLimits, decode_item
from offboard.core.mission.persistence import MissionPersistence, Progress
from offboard.core.mission.protocol import MissionProtocol, TransferSettings
from offboard.core.mission.trajectory import MotionLimits
from offboard.core.mission.validate import Geofence, Mission, build_mission, check_geofence
from offboard.core.model import FloatArray
from offboard.errors import MissionError
from offboard.mavlink.messages.enums import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
)
from offboard.mavlink.messages.mission import (
    SEVERITY_ERROR,
    SEVERITY_INFO,
    SEVERITY_NOTICE,
    CurrentOut,
    Incoming,
    Outgoing,
    Peer,
    ReachedOut,
    SetCurrentIn,
    StatusTextOut,
)

# MAV_CMD handled here
CMD_NAV_LAND = 21
CMD_DO_SET_MODE = 176
CMD_DO_PAUSE_CONTINUE = 193
CMD_DO_SET_MISSION_CURRENT = 224
CMD_MISSION_START = 300
CMD_COMPONENT_ARM_DISARM = 400
MISSION_COMMANDS = (
    CMD_NAV_LAND,
    CMD_DO_SET_MODE,
    CMD_DO_PAUSE_CONTINUE,
    CMD_DO_SET_MISSION_CURRENT,
    CMD_MISSION_START,
    CMD_COMPONENT_ARM_DISARM,
)


FORCE_ARM_MAGIC = 21196.0
# PX4 custom modes (DO_SET_MODE param2 main / param3 sub), as MAVSDK's Mission plugin sends
PX4_MAIN_AUTO = 4
PX4_AUTO_LOITER = 3
PX4_AUTO_MISSION = 4
PX4_AUTO_LAND = 6
NO_MISSION_TOTAL = 65535


@dataclass(frozen=True)
class ArmRequest:
    """COMPONENT_ARM_DISARM for the daemon to forward to the vehicle and answer.

    Attributes:
        arm: True to arm, False to disarm.
        force: param2 was 21196 (arm/disarm regardless of checks).
        requester: who asked (the COMMAND_ACK goes back to it).
    """

    arm: bool
    force: bool
    requester: Peer


@dataclass(frozen=True)
class CommandOutcome:
    """What a COMMAND_LONG led to.

    Attributes:
        result: the MAV_RESULT to answer with, or None when ``action`` must be carried out
            first (the daemon answers ARM/DISARM once the vehicle has).
        action: a request for the daemon, or None.
        outgoing: messages to send (MISSION_CURRENT, STATUSTEXT...).
    """

    result: int | None
    action: ArmRequest | None = None
    outgoing: tuple[Outgoing, ...] = ()


def motion_limits(config: Config) -> MotionLimits:
    """The mission's default motion limits from config."""
    m = config.mission
    return MotionLimits(
        horizontal_speed_m_s=m.cruise_speed_m_s,
        climb_speed_m_s=m.climb_speed_m_s,
        descent_speed_m_s=m.descent_speed_m_s,
        horizontal_accel_m_s2=m.horizontal_accel_m_s2,
        vertical_accel_m_s2=m.vertical_accel_m_s2,
        yaw_rate_rad_s=math.radians(m.yaw_rate_deg_s),
    )


def geofence(config: Config) -> Geofence:
    """The geofence of ``config.safety``."""
    s = config.safety
    return Geofence(s.geofence_radius_m, s.min_altitude_m, s.max_altitude_m)


class MissionService:
    """The daemon's mission side.

    Two clocks: ``now_s`` (monotonic, s) times the transfers (timeouts, retries, the
    MISSION_CURRENT stream); ``t_s`` (flight time, s, the reference's clock) times the
    executor (``update``, ``command``, ``preview``).

    Args:
        config: the whole config (``mission`` and ``safety`` sections are read).
        now_s: the current monotonic time, s.
        store: where the accepted mission is kept; the one it holds is restored now
            (``offboard.io.mission_store.MissionStore.for_config(config)`` in the daemon).
    """

    def __init__(self, config: Config, now_s: float, store: MissionPersistence):
        m = config.mission
        self._fence = geofence(config)
        self._speed_limits = SpeedLimits(m.max_speed_m_s, m.max_vertical_speed_m_s)
        self._max_items = m.max_items
        self._home = (
            Home(m.home_latitude_deg, m.home_longitude_deg, m.home_altitude_m)
            if m.home_latitude_deg is not None and m.home_longitude_deg is not None
            else None
        )
        self._current_interval_s = m.current_interval_s
        self._store = store
        self.executor = MissionExecutor(
            motion_limits(config), m.acceptance_radius_m, m.land_descent_speed_m_s, self._fence
        )
        restored = self._store.load(self.build)
        self.restore_problem = restored.problem
        """Why the stored mission could not be restored (None if it was, or there was none)."""
        self._pending: list[Outgoing] = []
        if restored.problem:
            self._pending.append(StatusTextOut(SEVERITY_ERROR, "Stored mission unusable"))
        elif restored.mission.count:
            self._pending.append(
                StatusTextOut(SEVERITY_INFO, f"Mission restored: {restored.mission.count} items")
            )
        self._t_s = 0.0
        self.executor.load(restored.mission, self._t_s)
        self.protocol = MissionProtocol(
            TransferSettings(m.max_items, m.item_timeout_s, m.max_retries),
            self.build,
            self._commit,
            restored.mission,
            self.check_item,
        )
        self._next_current_s = now_s
        progress = self._store.load_progress()
        self.restored_progress = (
            progress
            if progress is not None
            and progress.opaque_id == restored.mission.opaque_id
            and 0 <= progress.seq < restored.mission.count
            else None
        )
        """Where the restored mission was before the restart (None: unknown or not it)."""
        self._kept_progress = self.restored_progress
        self.landed_pending = False
        """A land has touched down since the daemon last looked (it clears it)."""

    # ------------------------------------------------------------------ seam
    @property
    def mission(self) -> Mission:
        """The mission in force."""
        return self.protocol.mission

    @property
    def flying(self) -> bool:
        """Whether the mission gives the reference (else the daemon flies its own)."""
        return self.executor.flying

    def build(self, raw: Sequence[RawItem]) -> Mission:
        """Validate raw items into a Mission (raises MissionError)."""
        return build_mission(raw, self._fence, self._speed_limits, self._max_items, self._home)

    def check_item(self, raw: RawItem) -> None:
        """Decode one item and, if its position is absolute, check it against the geofence
        (raises MissionError naming it)."""
        item = decode_item(raw, self._speed_limits, self._home)
        check_geofence((item,), self._fence, (0.0, 0.0, 0.0), absolute_only=True)

    def handle(self, message: Incoming, now_s: float) -> list[Outgoing]:
        """A decoded mission-protocol message from a GCS (``now_s`` monotonic, s)."""
        if isinstance(message, SetCurrentIn):
            return self._set_current(message.seq, self._t_s)[1]
        return self.protocol.handle(message, now_s)

    def poll(self, now_s: float) -> list[Outgoing]:
        """Transfer timeouts/retries and the 1 Hz MISSION_CURRENT stream (monotonic s)."""
        out = self._pending + self.protocol.poll(now_s)
        self._pending = []
        if now_s >= self._next_current_s:
            self._next_current_s = now_s + self._current_interval_s
            out.append(self.current_message())
        return out

    def update(self, t_s: float, state: FloatArray) -> list[Outgoing]:
        """Each control tick at flight time ``t_s`` (s) with the vehicle state (model frame):
        advance the executor; returns MISSION_ITEM_REACHED, MISSION_CURRENT... to send."""
        self._t_s = t_s
        out = self._events(self.executor.update(t_s, state))
        self.keep_progress()
        return out

    def keep_progress(self) -> None:
        """Persist the current item and whether the mission flies, when they change."""
        if not self.mission.count:
            return  # (no mission: nothing to keep, no Progress built every tick)
        ex = self.executor
        progress = Progress(self.mission.opaque_id, ex.current_seq, ex.state == MissionState.ACTIVE)
        if progress != self._kept_progress:
            self._kept_progress = progress
            self._store.save_progress(progress)

    def resume_after_restart(self, t_s: float, state: FloatArray) -> bool:
        """Start the restored mission at the item it flew before the restart, from ``state``;
        False (nothing changes) if it was not flying then or cannot start."""
        progress = self.restored_progress
        self.restored_progress = None
        if progress is None or not progress.active:
            return False
        try:
            self.executor.start(t_s, state, progress.seq)
        except MissionError:
            return False
        self._t_s = t_s
        self._pending.append(
            StatusTextOut(SEVERITY_INFO, f"Mission resumed at item {progress.seq}")
        )
        return True

    def progress(self, t_s: float, state: FloatArray) -> tuple[float, float] | None:
        """Distance (m) and time (s) to the current item's target while the mission flies."""
        return self.executor.progress(t_s, state)

    def preview(self, t_s: float, horizon: int, period_s: float) -> FloatArray | None:
        """N x 6 reference rows (model frame) while :attr:`flying`, else None."""
        if not self.executor.flying:
            return None
        return self.executor.preview(t_s, horizon, period_s)

    def current_message(self) -> CurrentOut:
        """MISSION_CURRENT now."""
        mission = self.mission
        ex = self.executor
        return CurrentOut(
            seq=ex.current_seq,
            total=mission.count if mission.count else NO_MISSION_TOTAL,
            mission_state=int(ex.state),
            mission_mode=1 if ex.in_mission_mode else 2,
            mission_id=mission.opaque_id,
        )

    def command(
        self,
        command_id: int,
        params: Sequence[float],
        t_s: float | None,
        state: FloatArray | None,
        requester: Peer,
    ) -> CommandOutcome | None:
        """COMMAND_LONG ``command_id`` with params 1..7; None if not a mission command.

        Args:
            t_s: flight time, s, or None if the daemon is not commanding yet (then start and
                land are temporarily rejected).
            state: the latest vehicle state (model frame), or None if there is none yet.
        """
        if t_s is None:
            state = None
            if command_id in (
                CMD_MISSION_START,
                CMD_NAV_LAND,
                CMD_DO_PAUSE_CONTINUE,
                CMD_DO_SET_MODE,
            ):
                text = "Mission: not flying (not armed / no state)"
                return CommandOutcome(
                    MAV_RESULT_TEMPORARILY_REJECTED, outgoing=(StatusTextOut(SEVERITY_ERROR, text),)
                )
        now_s = self._t_s if t_s is None else t_s
        self._t_s = now_s
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        if command_id == CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                return CommandOutcome(MAV_RESULT_DENIED)
            return CommandOutcome(None, ArmRequest(p[0] == 1.0, p[1] == FORCE_ARM_MAGIC, requester))
        if command_id == CMD_DO_SET_MODE:
            return self._set_mode(p, now_s, state)
        if command_id == CMD_MISSION_START:
            return self._start(p, now_s, state)
        if command_id == CMD_DO_PAUSE_CONTINUE:
            return self._pause_continue(p[0], now_s)
        if command_id == CMD_NAV_LAND:
            if state is None and not self.executor.flying:
                return CommandOutcome(MAV_RESULT_TEMPORARILY_REJECTED)
            self.executor.land(now_s, state if state is not None else _NO_STATE)
            return CommandOutcome(
                MAV_RESULT_ACCEPTED,
                outgoing=(StatusTextOut(SEVERITY_NOTICE, "Landing"), self.current_message()),
            )
        if command_id == CMD_DO_SET_MISSION_CURRENT:
            if not math.isfinite(p[0]) or p[0] != int(p[0]):
                return CommandOutcome(MAV_RESULT_DENIED)
            ok, out = self._set_current(int(p[0]), now_s)
            return CommandOutcome(
                MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED, outgoing=tuple(out)
            )
        return None

    # ------------------------------------------------------------------ internals
    def _commit(self, mission: Mission) -> None:
        self._store.save(mission)
        self.executor.load(mission, self._t_s)
        self._pending.append(self.current_message_for(mission))

    def current_message_for(self, mission: Mission) -> CurrentOut:
        """MISSION_CURRENT for a freshly loaded ``mission`` (before the protocol adopts it)."""
        return CurrentOut(
            seq=0,
            total=mission.count if mission.count else NO_MISSION_TOTAL,
            mission_state=int(self.executor.state),
            mission_mode=2,
            mission_id=mission.opaque_id,
        )

    def _events(self, events: Sequence[Event]) -> list[Outgoing]:
        out: list[Outgoing] = []
        for event in events:
            if isinstance(event, ItemReached):
                out.append(ReachedOut(event.seq))
            elif isinstance(event, CurrentChanged):
                out.append(self.current_message())
            elif isinstance(event, MissionFinished):
                out.append(StatusTextOut(SEVERITY_INFO, "Mission complete"))
                out.append(self.current_message())
            elif isinstance(event, Landed):
                self.landed_pending = True
                out.append(StatusTextOut(SEVERITY_INFO, "Landed"))
        return out

    def _start(self, p: Sequence[float], now_s: float, state: FloatArray | None) -> CommandOutcome:
        if state is None and not self.executor.flying:
            return CommandOutcome(
                MAV_RESULT_TEMPORARILY_REJECTED,
                outgoing=(StatusTextOut(SEVERITY_ERROR, "Mission start: no vehicle state"),),
            )
        first = int(p[0]) if math.isfinite(p[0]) and p[0] >= 0 else None
        try:
            events = self.executor.start(now_s, state if state is not None else _NO_STATE, first)
        except MissionError as err:
            text = f"Mission start denied: {err}"[:50]
            return CommandOutcome(
                MAV_RESULT_DENIED, outgoing=(StatusTextOut(SEVERITY_ERROR, text),)
            )
        started = StatusTextOut(SEVERITY_INFO, "Mission started")
        return CommandOutcome(MAV_RESULT_ACCEPTED, outgoing=(started, *self._events(events)))

    def _set_mode(
        self, p: Sequence[float], now_s: float, state: FloatArray | None
    ) -> CommandOutcome | None:
        """DO_SET_MODE with PX4's AUTO sub-modes (what MAVSDK's Mission plugin sends):
        MISSION starts (or resumes) the mission, LOITER pauses it, LAND lands; anything else
        is not ours."""
        custom = math.isfinite(p[0]) and int(p[0]) & 1
        if not custom or p[1] != PX4_MAIN_AUTO:
            return None
        if p[2] == PX4_AUTO_MISSION:
            if self.executor.state == MissionState.PAUSED:
                return self._pause_continue(1.0, now_s)
            return self._start([math.nan], now_s, state)
        if p[2] == PX4_AUTO_LOITER:
            return self._pause_continue(0.0, now_s)
        if p[2] == PX4_AUTO_LAND:
            return self.command(CMD_NAV_LAND, (), now_s, state, Peer(0, 0))
        return None

    def _pause_continue(self, p1: float, now_s: float) -> CommandOutcome:
        if p1 == 0.0:
            if not self.executor.pause(now_s):
                return CommandOutcome(MAV_RESULT_DENIED)
            paused = StatusTextOut(SEVERITY_INFO, "Mission paused")
            return CommandOutcome(MAV_RESULT_ACCEPTED, outgoing=(paused, self.current_message()))
        if p1 == 1.0:
            try:
                events = self.executor.resume(now_s)
            except MissionError:
                return CommandOutcome(MAV_RESULT_DENIED)
            resumed = StatusTextOut(SEVERITY_INFO, "Mission resumed")
            return CommandOutcome(
                MAV_RESULT_ACCEPTED,
                outgoing=(resumed, self.current_message(), *self._events(events)),
            )
        return CommandOutcome(MAV_RESULT_DENIED)

    def _set_current(self, seq: int, now_s: float) -> tuple[bool, list[Outgoing]]:
        try:
            events = self.executor.set_current(seq, now_s)
        except MissionError as err:
            return False, [StatusTextOut(SEVERITY_ERROR, f"Set current: {err}"[:50])]
        return True, [*self._events(events), self.current_message()]


_NO_STATE: FloatArray = np.zeros(12)
"""Placeholder state when the executor already flies (its reference pose is used)."""
