"""What a ground station has heard from the daemon and its vehicle, and the status it makes.

:class:`Telemetry` records the typed values the ground link decodes (the latest of each kind,
with the monotonic time it arrived, s); :func:`status_report` turns it into a
:class:`StatusReport` at a given time: names instead of numbers, ages, and which fields are
stale. Nothing here reads a clock or a socket: every time is an argument (monotonic s).

Where each field comes from (the daemon's GCS link, README 'Operator commands'):

* the daemon (compid 191): HEARTBEAT (custom_mode = session state number, base_mode's
  SAFETY_ARMED = the vehicle is armed, system_status = MAV_STATE), DEBUG_VECT ``mpc``
  (x solve ms, y slack, z ladder rung), MISSION_CURRENT, NAMED_VALUE_FLOAT ``wp_dist`` (m)
  and ``wp_eta`` (s), STATUSTEXT, MISSION_ITEM_REACHED, COMMAND_ACK;
* the vehicle (same system, compid 1), relayed unchanged by the daemon: HEARTBEAT
  (custom_mode = :class:`~offboard.mavlink.generic_autopilot.GenericMode`), ATTITUDE,
  LOCAL_POSITION_NED, STATUSTEXT; and, from compid 1 too, the daemon's MISSION_CURRENT and
  MISSION_ITEM_REACHED (it sends its mission stream as the autopilot it presents as), which
  are taken as the daemon's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Generic, Literal, TypeVar

from offboard.core.autopilots import adapter_for
from offboard.core.autopilots.base import VehicleStatus
from offboard.core.control.base import ControlStatus
from offboard.core.frames import AttitudeFRD, LocalPositionNED
from offboard.core.mission.executor import MissionState
from offboard.core.session.modes import session_state_from_mode
from offboard.mavlink.generic_autopilot import generic_mode_name
from offboard.mavlink.messages import (
    CommandAck,
    DebugVect,
    Heartbeat,
    NamedValueFloat,
    Peer,
    StampedAttitude,
    StampedPosition,
    StatusText,
)
from offboard.mavlink.messages.enums import severity_name, system_status_name
from offboard.mavlink.messages.mission import CurrentOut, ReachedOut

T = TypeVar("T")

HEARTBEAT_STALE_S = 3.0
"""A HEARTBEAT (1 Hz) older than this is stale: the peer counts as lost (design notes)."""
STATE_STALE_S = 1.0
"""ATTITUDE / LOCAL_POSITION_NED (>= 50 Hz) older than this are stale."""
STREAM_STALE_S = 3.0
"""The daemon's 1 Hz streams (MISSION_CURRENT, ``wp_dist``, ``wp_eta``) and its DEBUG_VECT
older than this are stale; a stale distance or ETA is not shown (they stop when the mission
does not fly)."""
STREAM_WAIT_S = 1.2
"""How long to wait for the next of the daemon's 1 Hz streams, s (a period and a margin)."""
BURST_S = 0.05
"""How long the rest of a 1 Hz burst (MISSION_CURRENT, ``wp_dist``, ``wp_eta``, in any order)
may take to arrive after its first message, s."""
NO_MISSION_TOTAL = 65535
"""MISSION_CURRENT.total when the vehicle holds no mission (UINT16_MAX)."""
SOLVER_VECTOR = "mpc"
WP_DISTANCE = "wp_dist"
WP_ETA = "wp_eta"

Sender = Literal["daemon", "vehicle"]
RUNGS = tuple(ControlStatus)
"""DEBUG_VECT ``mpc`` z -> ladder rung: the index in ControlStatus order (as the daemon's
``STATUS_CODES`` numbers them)."""


@dataclass(frozen=True)
class Heard(Generic[T]):
    """A value and when it arrived (monotonic s)."""

    value: T
    at_s: float


@dataclass(frozen=True)
class Text:
    """A STATUSTEXT as heard: who sent it, MAV_SEVERITY (0..7), the text, arrival (s)."""

    sender: Sender
    severity: int
    text: str
    at_s: float

    def describe(self) -> str:
        """``daemon: [WARNING] text``."""
        level = severity_name(self.severity).removeprefix("MAV_SEVERITY_")
        return f"{self.sender}: [{level}] {self.text}"


def rung_name(code: float) -> str:
    """The ladder rung a DEBUG_VECT ``mpc`` z names (``rung <z>`` if none)."""
    if math.isfinite(code) and code == int(code) and 0 <= int(code) < len(RUNGS):
        return RUNGS[int(code)].value
    return f"rung {code:g}"


def mission_state_name(state: int) -> str:
    """MISSION_STATE as words (``active``, ``not started``; ``unknown`` for 0 or others)."""
    try:
        return MissionState(state).name.lower().replace("_", " ")
    except ValueError:
        return "unknown"


def session_name(custom_mode: int) -> str:
    """The session state a daemon HEARTBEAT's custom_mode names (``mode <n>`` if none)."""
    state = session_state_from_mode(custom_mode)
    return state.value if state is not None else f"mode {custom_mode}"


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


class Telemetry:
    """The latest of each kind of message heard from the daemon and its vehicle.

    A recorder (mutable): :meth:`record` is called with every decoded message and its
    arrival time; the attributes are ``None`` until a message of their kind arrives.

    Args:
        daemon: the daemon's ids.
        vehicle: the vehicle's ids (the daemon relays its messages unchanged).
    """

    def __init__(self, daemon: Peer, vehicle: Peer) -> None:
        self.daemon = daemon
        self.vehicle = vehicle
        self.daemon_heartbeat: Heard[Heartbeat] | None = None
        self.vehicle_heartbeat: Heard[Heartbeat] | None = None
        self.attitude: Heard[AttitudeFRD] | None = None
        self.position: Heard[LocalPositionNED] | None = None
        self.solver: Heard[DebugVect] | None = None
        """The last DEBUG_VECT ``mpc``."""
        self.mission: Heard[CurrentOut] | None = None
        self.wp_distance_m: Heard[float] | None = None
        self.wp_eta_s: Heard[float] | None = None
        self.texts: list[Text] = []
        """Every STATUSTEXT from the daemon or the vehicle, in arrival order."""
        self.acks: list[Heard[CommandAck]] = []
        """Every COMMAND_ACK from the daemon, in arrival order."""
        self.reached: list[int] = []
        """Every MISSION_ITEM_REACHED seq from the daemon, in arrival order."""
        self.first_s: float | None = None
        """When the first message of any kind came from the daemon or its vehicle (the daemon
        relays to us: it has heard us)."""
        self.daemon_first_s: float | None = None
        """When the first message of any kind came from the daemon."""
        self.daemon_last_s: float | None = None
        """When the last message of any kind came from the daemon."""

    def record(self, source: Peer, value: Any, at_s: float) -> None:
        """Take one decoded message from ``source`` that arrived at ``at_s`` (s).

        Values from other components, and kinds not listed in the module docstring, are
        ignored.
        """
        if source in (self.daemon, self.vehicle) and self.first_s is None:
            self.first_s = at_s
        if source == self.daemon:
            if self.daemon_first_s is None:
                self.daemon_first_s = at_s
            self.daemon_last_s = at_s
            self._from_daemon(value, at_s)
        elif source == self.vehicle:
            self._from_vehicle(value, at_s)

    def _from_daemon(self, value: Any, at_s: float) -> None:
        if isinstance(value, Heartbeat):
            self.daemon_heartbeat = Heard(value, at_s)
        elif isinstance(value, StatusText):
            self.texts.append(Text("daemon", value.severity, value.text, at_s))
        elif isinstance(value, DebugVect) and value.name == SOLVER_VECTOR:
            self.solver = Heard(value, at_s)
        elif isinstance(value, NamedValueFloat) and value.name == WP_DISTANCE:
            self.wp_distance_m = Heard(value.value, at_s)
        elif isinstance(value, NamedValueFloat) and value.name == WP_ETA:
            self.wp_eta_s = Heard(value.value, at_s)
        elif isinstance(value, CurrentOut):
            self.mission = Heard(value, at_s)
        elif isinstance(value, ReachedOut):
            self.reached.append(value.seq)
        elif isinstance(value, CommandAck):
            self.acks.append(Heard(value, at_s))

    def _from_vehicle(self, value: Any, at_s: float) -> None:
        if isinstance(value, CurrentOut | ReachedOut):
            # the daemon's mission stream, sent as the autopilot it presents as
            self._from_daemon(value, at_s)
        elif isinstance(value, Heartbeat):
            self.vehicle_heartbeat = Heard(value, at_s)
        elif isinstance(value, StampedAttitude):
            self.attitude = Heard(value.attitude, at_s)
        elif isinstance(value, StampedPosition):
            self.position = Heard(value.position, at_s)
        elif isinstance(value, StatusText):
            self.texts.append(Text("vehicle", value.severity, value.text, at_s))

    def mission_progress(self, now_s: float) -> MissionProgress | None:
        """The mission item, its state and, while the mission is active and they are fresh,
        the distance to the item and the ETA (the daemon streams them only then)."""
        if self.mission is None:
            return None
        current = self.mission.value
        active = current.mission_state == MissionState.ACTIVE
        return MissionProgress(
            seq=current.seq,
            total=current.total,
            state=mission_state_name(current.mission_state),
            distance_m=_fresh_number(self.wp_distance_m, now_s) if active else None,
            eta_s=_fresh_number(self.wp_eta_s, now_s) if active else None,
        )


def _fresh_number(heard: Heard[float] | None, now_s: float) -> float | None:
    """A streamed number if it came within :data:`STREAM_STALE_S` and is finite, else None."""
    if heard is None or now_s - heard.at_s > STREAM_STALE_S:
        return None
    return _finite_or_none(heard.value)


@dataclass(frozen=True)
class MissionProgress:
    """Where the mission is.

    Attributes:
        seq: the current item (MISSION_CURRENT.seq).
        total: items in the mission (65535: none).
        state: MISSION_STATE in words (``active``, ``paused`` ...).
        distance_m: distance to the current item, m (None: not known or stale).
        eta_s: time to reach it, s (None: not known or stale).
    """

    seq: int
    total: int
    state: str
    distance_m: float | None
    eta_s: float | None

    def describe(self) -> str:
        """``item 2/4, active, 12.3 m to go, ETA 4.1 s`` (the last two when known)."""
        total = "none" if self.total == NO_MISSION_TOTAL else str(self.total)
        parts = [f"item {self.seq}/{total}", self.state]
        if self.distance_m is not None:
            parts.append(f"{self.distance_m:.1f} m to go")
        if self.eta_s is not None:
            parts.append(f"ETA {self.eta_s:.1f} s")
        return ", ".join(parts)


@dataclass(frozen=True)
class StatusReport:
    """What ``offboard status`` shows, at one time. ``None``: not heard (yet).

    Attributes:
        url: the daemon's GCS link URL we listened on.
        session: the daemon's session state (``hold``, ``mission`` ...; ``mode <n>`` if the
            number is not one).
        system_status: the daemon's MAV_STATE name.
        armed: the daemon's HEARTBEAT says the vehicle is armed.
        vehicle_mode: the vehicle's custom mode name (``offboard``, ``failsafe_land`` ...).
        vehicle_armed: the vehicle's own HEARTBEAT says it is armed.
        rung: the ladder rung of the daemon's last tick (``optimal`` .. ``direct``).
        solve_ms: its QP solve time, ms.
        slack: its output-constraint slack (rad or m).
        position_ned_m: north, east, down, m.
        velocity_ned_m_s: north, east, down, m/s.
        tilt_deg: angle between the body's down axis and the vertical, deg.
        heading_deg: yaw, 0..360 deg clockwise from north.
        mission: the mission's progress.
        last_text: the last STATUSTEXT from the daemon or the vehicle.
        ages_s: how old each heard group is, s: ``daemon``, ``vehicle``, ``controller``,
            ``position``, ``attitude``, ``mission``, ``last_text``.
        stale: the groups older than their stream's bound (see the ``*_STALE_S`` constants).
    """

    url: str
    session: str | None
    system_status: str | None
    armed: bool | None
    vehicle_mode: str | None
    vehicle_armed: bool | None
    rung: str | None
    solve_ms: float | None
    slack: float | None
    position_ned_m: tuple[float, float, float] | None
    velocity_ned_m_s: tuple[float, float, float] | None
    tilt_deg: float | None
    heading_deg: float | None
    mission: MissionProgress | None
    last_text: Text | None
    ages_s: dict[str, float]
    stale: frozenset[str]

    @property
    def daemon_heard(self) -> bool:
        """A daemon HEARTBEAT was heard."""
        return self.session is not None

    @property
    def vehicle_heard(self) -> bool:
        """The vehicle's HEARTBEAT was relayed."""
        return self.vehicle_mode is not None

    def as_json(self) -> dict[str, Any]:
        """The report as one JSON-ready object (unknown values ``null``)."""

        def ned(v: tuple[float, float, float] | None) -> dict[str, float] | None:
            if v is None:
                return None
            north, east, down = (round(c, 3) + 0.0 for c in v)  # + 0.0: no negative zero
            return {"north": north, "east": east, "down": down}

        mission = self.mission
        text = self.last_text
        return {
            "url": self.url,
            "daemon_heard": self.daemon_heard,
            "vehicle_heard": self.vehicle_heard,
            "session": self.session,
            "system_status": self.system_status,
            "armed": self.armed,
            "vehicle_mode": self.vehicle_mode,
            "vehicle_armed": self.vehicle_armed,
            "rung": self.rung,
            "solve_ms": _rounded(self.solve_ms, 4),
            "slack": self.slack,
            "position_ned_m": ned(self.position_ned_m),
            "velocity_ned_m_s": ned(self.velocity_ned_m_s),
            "tilt_deg": _rounded(self.tilt_deg, 2),
            "heading_deg": _rounded(self.heading_deg, 2),
            "mission": None
            if mission is None
            else {
                "seq": mission.seq,
                "total": None if mission.total == NO_MISSION_TOTAL else mission.total,
                "state": mission.state,
                "distance_m": mission.distance_m,
                "eta_s": mission.eta_s,
            },
            "last_statustext": None
            if text is None
            else {
                "sender": text.sender,
                "severity": severity_name(text.severity),
                "text": text.text,
            },
            "age_s": {group: round(age, 3) for group, age in self.ages_s.items()},
            "stale": sorted(self.stale),
        }


def _rounded(value: float | None, digits: int) -> float | None:
    """``value`` to ``digits`` decimals, a negative zero made positive (None stays None)."""
    return None if value is None else round(value, digits) + 0.0


def tilt_deg(attitude: AttitudeFRD) -> float:
    """Angle between the body's down axis and the vertical, deg (from roll and pitch)."""
    cosine = math.cos(attitude.roll_rad) * math.cos(attitude.pitch_rad)
    return math.degrees(math.acos(max(-1.0, min(1.0, cosine))))


def vehicle_mode_name(beat: Heartbeat) -> str:
    """The vehicle's mode as its own autopilot names it (``offboard``, ``auto.land``,
    ``guided_nogps`` ...; the generic emulator's names for an autopilot not flown)."""
    adapter = adapter_for(beat.autopilot)
    if adapter is None:
        return generic_mode_name(beat.custom_mode)
    return adapter.mode_name(VehicleStatus(beat.armed, beat.custom_mode, beat.system_status))


def status_report(telemetry: Telemetry, now_s: float, url: str) -> StatusReport:
    """What ``telemetry`` says at ``now_s`` (s, the clock its arrival times are on)."""
    ages: dict[str, float] = {}
    stale: set[str] = set()

    def age(name: str, heard: Heard[Any] | None, bound_s: float) -> None:
        if heard is not None:
            ages[name] = max(0.0, now_s - heard.at_s)
            if ages[name] > bound_s:
                stale.add(name)

    t = telemetry
    age("daemon", t.daemon_heartbeat, HEARTBEAT_STALE_S)
    age("vehicle", t.vehicle_heartbeat, HEARTBEAT_STALE_S)
    age("controller", t.solver, STREAM_STALE_S)
    age("position", t.position, STATE_STALE_S)
    age("attitude", t.attitude, STATE_STALE_S)
    age("mission", t.mission, STREAM_STALE_S)
    last_text = t.texts[-1] if t.texts else None
    if last_text is not None:
        ages["last_text"] = max(0.0, now_s - last_text.at_s)
    daemon = t.daemon_heartbeat.value if t.daemon_heartbeat is not None else None
    vehicle = t.vehicle_heartbeat.value if t.vehicle_heartbeat is not None else None
    solver = t.solver.value if t.solver is not None else None
    position = t.position.value if t.position is not None else None
    attitude = t.attitude.value if t.attitude is not None else None
    return StatusReport(
        url=url,
        session=None if daemon is None else session_name(daemon.custom_mode),
        system_status=None if daemon is None else system_status_name(daemon.system_status),
        armed=None if daemon is None else daemon.armed,
        vehicle_mode=None if vehicle is None else vehicle_mode_name(vehicle),
        vehicle_armed=None if vehicle is None else vehicle.armed,
        rung=None if solver is None else rung_name(solver.z),
        solve_ms=None if solver is None else _finite_or_none(solver.x),
        slack=None if solver is None else _finite_or_none(solver.y),
        position_ned_m=None if position is None else (position.x_m, position.y_m, position.z_m),
        velocity_ned_m_s=None
        if position is None
        else (position.vx_m_s, position.vy_m_s, position.vz_m_s),
        tilt_deg=None if attitude is None else tilt_deg(attitude),
        heading_deg=None if attitude is None else math.degrees(attitude.yaw_rad) % 360.0,
        mission=t.mission_progress(now_s),
        last_text=last_text,
        ages_s=ages,
        stale=frozenset(stale),
    )


__all__ = [
    "BURST_S",
    "HEARTBEAT_STALE_S",
    "NO_MISSION_TOTAL",
    "STATE_STALE_S",
    "STREAM_STALE_S",
    "STREAM_WAIT_S",
    "Heard",
    "MissionProgress",
    "StatusReport",
    "Telemetry",
    "Text",
    "mission_state_name",
    "rung_name",
    "session_name",
    "status_report",
    "tilt_deg",
]
