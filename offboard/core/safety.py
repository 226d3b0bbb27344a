"""Watchdogs and rung 5 of the fallback ladder (README, 'The controller'); pure: time is given.

Rungs 1-4 (optimal, relaxed, shifted, LQR fallback) live in the MPC; this module watches what
the MPC cannot see and decides, every tick, whether the daemon keeps commanding the vehicle
or stops and hands it to the vehicle's own failsafe (which levels and lands it):

* the state is stale (no complete ATTITUDE + LOCAL_POSITION_NED for ``stale_state_periods``
  control periods), non-finite, or outside the envelope (tilt, altitude, geofence);
* the vehicle's HEARTBEAT has not been seen for ``heartbeat_timeout_s``;
* the controller sat on its LQR fallback for ``max_fallback_ticks`` ticks in a row, the MPC's
  divergence watchdog (:mod:`offboard.core.control.divergence`) sent it to the LQR for the
  ``divergence_max_trips``-th time, or the control loop missed its period
  ``max_consecutive_overruns`` times in a row (all latch until
  :meth:`SafetyMonitor.clear_latched`).

Every change of verdict and of ladder rung is returned as a :class:`SafetyEvent` (for the
log and a STATUSTEXT) and counted in :attr:`SafetyMonitor.counters`.
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from offboard.config.schema import SafetyConfig
from offboard.core.control.base import ControlStatus
from offboard.core.control.divergence import DIVERGENCE_REASON
from offboard.core.model import PHI, THETA, FloatArray, X, Y, Z


class Verdict(str, enum.Enum):
    """What the daemon does this tick."""

    WAITING = "waiting"
    """No vehicle yet (neither a heartbeat nor a state seen): nothing to command."""
    COMMAND = "command"
    """Fly: run the controller and send its command."""
    HANDOVER = "handover"
    """Stop commanding; the vehicle's own command-loss failsafe takes over."""


class Fault(str, enum.Enum):
    """Why the daemon hands over."""

    STALE_STATE = "stale_state"
    NON_FINITE_STATE = "non_finite_state"
    TILT = "tilt"
    ALTITUDE = "altitude"
    GEOFENCE = "geofence"
    HEARTBEAT_LOST = "heartbeat_lost"
    CONTROLLER_FALLBACK = "controller_fallback"
    DIVERGENCE = "divergence"
    OVERRUNS = "overruns"
    CONTROLLER_ERROR = "controller_error"


LATCHED_FAULTS = frozenset(
    {Fault.CONTROLLER_FALLBACK, Fault.DIVERGENCE, Fault.OVERRUNS, Fault.CONTROLLER_ERROR}
)
"""Faults that stay until cleared on purpose (the others clear when the cause goes away)."""


class Severity(enum.IntEnum):
    """MAV_SEVERITY values (the STATUSTEXT severity), mirrored to keep this module pure."""

    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6


@dataclass(frozen=True)
class SafetyEvent:
    """A transition of the verdict or of the ladder rung.

    Attributes:
        time_s: the time the transition was seen (the caller's clock), s.
        kind: ``verdict`` or ``rung``.
        previous, current: the values before and after (``Verdict`` or ``ControlStatus``
            values).
        reason: human-readable cause.
        severity: how loud to be on the GCS.
    """

    time_s: float
    kind: str
    previous: str
    current: str
    reason: str
    severity: Severity

    @property
    def text(self) -> str:
        """A one-line description that fits a STATUSTEXT (50 characters)."""
        return f"{self.kind} {self.previous}>{self.current}: {self.reason}"[:50]


@dataclass(frozen=True)
class Assessment:
    """The verdict of one tick.

    Attributes:
        verdict: command, hand over or wait.
        faults: the active faults (empty when commanding).
        events: transitions seen by this assessment.
    """

    verdict: Verdict
    faults: tuple[Fault, ...]
    events: tuple[SafetyEvent, ...]


_RUNG_SEVERITY = {
    ControlStatus.OPTIMAL: Severity.INFO,
    ControlStatus.DIRECT: Severity.INFO,
    ControlStatus.RELAXED: Severity.WARNING,
    ControlStatus.SHIFTED: Severity.WARNING,
    ControlStatus.FALLBACK: Severity.ERROR,
}


class SafetyMonitor:
    """The watchdogs; feed it each tick, it returns the verdict and the transitions.

    Args:
        config: envelope and thresholds.
        period_s: control period Ts, s (staleness is counted in periods).
        heartbeat_timeout_s: the vehicle is lost after this long without a HEARTBEAT, s.
    """

    def __init__(self, config: SafetyConfig, period_s: float, heartbeat_timeout_s: float):
        self.config = config
        self.stale_after_s = config.stale_state_periods * period_s
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self._max_tilt_rad = math.radians(config.max_tilt_deg)
        self._fence_sq_m2 = config.geofence_radius_m**2
        self.verdict = Verdict.WAITING
        self.rung = ControlStatus.OPTIMAL
        self.counters: Counter[str] = Counter()
        self._latched: set[Fault] = set()
        self._fallback_streak = 0
        self._overrun_streak = 0
        self.divergence_trips = 0
        """Divergence trips (the first ``fallback`` tick of each divergence hold) since the last
        clear."""
        self._diverging = False
        self._period_s = period_s

    def reconfigure(self, config: SafetyConfig, heartbeat_timeout_s: float) -> None:
        """Use a changed envelope and heartbeat timeout from now on (a parameter set on the
        ground); counters and latched faults are kept."""
        self.config = config
        self.stale_after_s = config.stale_state_periods * self._period_s
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self._max_tilt_rad = math.radians(config.max_tilt_deg)
        self._fence_sq_m2 = config.geofence_radius_m**2

    @property
    def latched(self) -> frozenset[Fault]:
        """Latched faults in force."""
        return frozenset(self._latched)

    def clear_latched(self, now_s: float) -> tuple[SafetyEvent, ...]:
        """Forget latched faults (an operator re-arm or a vehicle restart), s."""
        if not self._latched:
            return ()
        names = ",".join(sorted(f.value for f in self._latched))
        self._latched.clear()
        self._fallback_streak = 0
        self._overrun_streak = 0
        self.divergence_trips = 0
        self.counters["latched_cleared"] += 1
        return (SafetyEvent(now_s, "latch", names, "cleared", "cleared", Severity.NOTICE),)

    def state_faults(self, state: FloatArray) -> tuple[Fault, ...]:
        """Faults of the state itself: non-finite or outside the envelope (model frame)."""
        if not all(map(math.isfinite, np.asarray(state).tolist())):  # (cheaper than np.isfinite)
            return (Fault.NON_FINITE_STATE,)
        faults: list[Fault] = []
        if max(abs(float(state[PHI])), abs(float(state[THETA]))) > self._max_tilt_rad:
            faults.append(Fault.TILT)
        z = float(state[Z])
        if not self.config.min_altitude_m <= z <= self.config.max_altitude_m:
            faults.append(Fault.ALTITUDE)
        if float(state[X]) ** 2 + float(state[Y]) ** 2 > self._fence_sq_m2:
            faults.append(Fault.GEOFENCE)
        return tuple(faults)

    def assess(
        self,
        now_s: float,
        state: FloatArray | None,
        state_time_s: float | None,
        heartbeat_time_s: float | None,
    ) -> Assessment:
        """The verdict for this tick.

        Args:
            now_s: current time on the caller's monotonic clock, s.
            state: the latest complete model-frame state, or None if none was ever received.
            state_time_s: when that state arrived (same clock), s.
            heartbeat_time_s: when the vehicle's last HEARTBEAT arrived (same clock), s.
        """
        faults: list[Fault] = []
        if heartbeat_time_s is not None and now_s - heartbeat_time_s > self.heartbeat_timeout_s:
            faults.append(Fault.HEARTBEAT_LOST)
        if state is None or state_time_s is None:
            if heartbeat_time_s is None or self.verdict is Verdict.WAITING:
                return self._conclude(now_s, Verdict.WAITING, tuple(faults))
            faults.append(Fault.STALE_STATE)
        else:
            if now_s - state_time_s > self.stale_after_s:
                faults.append(Fault.STALE_STATE)
            faults.extend(self.state_faults(state))
        faults.extend(sorted(self._latched, key=lambda f: f.value))
        verdict = Verdict.HANDOVER if faults else Verdict.COMMAND
        return self._conclude(now_s, verdict, tuple(faults))

    def standby(self, now_s: float, reason: str) -> Assessment:
        """Not flying on purpose (vehicle link not up, or disarmed): the verdict is WAITING.

        Args:
            now_s: current time, s.
            reason: why (for the transition event).
        """
        return self._conclude(now_s, Verdict.WAITING, (), reason)

    def _conclude(
        self, now_s: float, verdict: Verdict, faults: tuple[Fault, ...], why: str = ""
    ) -> Assessment:
        events: tuple[SafetyEvent, ...] = ()
        if verdict is not self.verdict:
            reason = why or (",".join(f.value for f in faults) if faults else "all clear")
            severity = Severity.CRITICAL if verdict is Verdict.HANDOVER else Severity.NOTICE
            events = (
                SafetyEvent(now_s, "verdict", self.verdict.value, verdict.value, reason, severity),
            )
            self.counters[f"verdict_{verdict.value}"] += 1
            for fault in faults:
                self.counters[f"fault_{fault.value}"] += 1
            self.verdict = verdict
        return Assessment(verdict, faults, events)

    def record_control(
        self, now_s: float, status: ControlStatus, overran: bool, reason: str = ""
    ) -> tuple[SafetyEvent, ...]:
        """Count the rung the controller used this tick and whether the tick overran.

        Args:
            now_s: current time, s.
            status: ``ControlResult.status`` of the tick.
            overran: the tick missed its control period.
            reason: ``ControlResult.reason`` (why it left the optimal rung; a change to
                ``fallback`` whose reason starts with ``divergence`` is a divergence trip).

        Returns:
            The rung transition and latch events of this tick, if any.
        """
        events: list[SafetyEvent] = []
        self.counters[f"ticks_{status.value}"] += 1
        if status is not self.rung:
            text = reason or status.value
            events.append(
                SafetyEvent(
                    now_s, "rung", self.rung.value, status.value, text, _RUNG_SEVERITY[status]
                )
            )
            self.counters[f"rung_{status.value}"] += 1
            self.rung = status
        # A trip is the first tick of a divergence hold, whatever the rung before it (the LQR
        # may already fly for a solver failure); the hold's later ticks are the same trip.
        diverging = status is ControlStatus.FALLBACK and reason.startswith(DIVERGENCE_REASON)
        if diverging and not self._diverging:
            self.divergence_trips += 1
            self.counters["divergence_trips"] += 1
            if self.divergence_trips >= self.config.divergence_max_trips:
                trips = f"{self.divergence_trips} divergence trips"
                events.extend(self._latch(now_s, Fault.DIVERGENCE, trips))
        self._diverging = diverging
        self._fallback_streak = self._fallback_streak + 1 if status is ControlStatus.FALLBACK else 0
        self._overrun_streak = self._overrun_streak + 1 if overran else 0
        if overran:
            self.counters["overruns"] += 1
        if self._fallback_streak >= self.config.max_fallback_ticks:
            events.extend(self._latch(now_s, Fault.CONTROLLER_FALLBACK))
        if self._overrun_streak >= self.config.max_consecutive_overruns:
            events.extend(self._latch(now_s, Fault.OVERRUNS))
        return tuple(events)

    def record_controller_error(self, now_s: float, message: str) -> tuple[SafetyEvent, ...]:
        """The controller refused its input (e.g. a malformed preview): latch a fault."""
        self.counters["controller_errors"] += 1
        return self._latch(now_s, Fault.CONTROLLER_ERROR, message)

    def _latch(self, now_s: float, fault: Fault, reason: str = "") -> tuple[SafetyEvent, ...]:
        if fault in self._latched:
            return ()
        self._latched.add(fault)
        self.counters[f"latched_{fault.value}"] += 1
        text = reason or fault.value
        return (SafetyEvent(now_s, "latch", "clear", fault.value, text, Severity.CRITICAL),)


__all__ = [
    "LATCHED_FAULTS",
    "Assessment",
    "Fault",
    "SafetyEvent",
    "SafetyMonitor",
    "Severity",
    "Verdict",
]
