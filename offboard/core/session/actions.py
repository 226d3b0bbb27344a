"""What the vehicle session takes and gives: requests, tick plans and actions (plain data)."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from offboard.core.mission.trajectory import Plan
from offboard.core.session.autopilot import VehicleCommand
from offboard.core.session.modes import SessionState


class Output(str, enum.Enum):
    """What a tick sends to the vehicle."""

    SILENT = "silent"
    """Nothing: the vehicle is not ours to command (or there is none)."""
    IDLE = "idle"
    """Zero rotor speeds (disarmed, arming on the ground, landed)."""
    HOVER = "hover"
    """Hover-trim rotor speeds (arming a vehicle that is in the air)."""
    CONTROL = "control"
    """The controller's command on :attr:`TickPlan.source`."""


class Source(str, enum.Enum):
    """Where a commanding tick's reference comes from."""

    SESSION = "session"
    """The session's own plan (takeoff, hold, landing): :attr:`TickPlan.plan`."""
    MISSION = "mission"
    """The mission executor."""
    CONFIGURED = "configured"
    """The ``reference:`` section, started at :attr:`TickPlan.configured_start_s`."""


@dataclass(frozen=True)
class TickPlan:
    """What one tick does.

    Attributes:
        output: silent, idle, hover or control.
        source: the reference's source when controlling.
        plan: the session's plan (``source`` SESSION).
        configured_start_s: session-clock time the configured reference's t = 0 maps to, s.
        assess: run the safety watchdogs (commanding, or waiting to command again).
    """

    output: Output
    source: Source = Source.SESSION
    plan: Plan | None = None
    configured_start_s: float = 0.0
    assess: bool = False


@dataclass(frozen=True)
class Ticket:
    """Who waits for the answer to a request (opaque to the session).

    Attributes:
        command: the MAV_CMD the requester sent.
        token: whatever the shell needs to answer (requester ids, component).
    """

    command: int
    token: object = None


class Kind(str, enum.Enum):
    """What an operator asks of the session."""

    ARM = "arm"
    DISARM = "disarm"
    TAKEOFF = "takeoff"
    LAND = "land"
    HOLD = "hold"
    CLEAR = "clear"
    MISSION_START = "mission_start"


@dataclass(frozen=True)
class Request:
    """An operator request.

    Attributes:
        kind: what.
        ticket: who waits for the answer.
        force: arm / disarm regardless of the checks (disarm in flight).
        altitude_m: takeoff height above the ground, m (None: ``takeoff_altitude_m``).
    """

    kind: Kind
    ticket: Ticket
    force: bool = False
    altitude_m: float | None = None


@dataclass(frozen=True)
class Reply:
    """Answer ``ticket`` with ``result`` (MAV_RESULT); ``reason`` says why, for the GCS."""

    ticket: Ticket
    result: int
    reason: str = ""


@dataclass(frozen=True)
class Notice:
    """A STATUSTEXT for the GCS (and a log line). ``severity`` is MAV_SEVERITY."""

    severity: int
    text: str


class MissionStep(str, enum.Enum):
    """What the session asks of the mission service."""

    START = "start"
    """Start the loaded mission from the current pose (after a takeoff)."""
    PAUSE = "pause"
    """Pause it (the session holds by itself)."""
    RESUME_AFTER_RESTART = "resume_after_restart"
    """The daemon took a vehicle back in the air: resume per ``mission.resume_on_restart``."""


@dataclass(frozen=True)
class MissionAction:
    """A step for the mission service."""

    step: MissionStep


@dataclass(frozen=True)
class ClearFaults:
    """Forget the safety monitor's latched faults (an operator took responsibility)."""


@dataclass(frozen=True)
class Transition:
    """A change of session state (logged, counted, told to the GCS).

    Attributes:
        time_s: monotonic time, s.
        previous, current: the states.
        reason: why.
    """

    time_s: float
    previous: SessionState
    current: SessionState
    reason: str


Action = VehicleCommand | Reply | Notice | MissionAction | ClearFaults | Transition
"""What the session asks the shell to do."""


__all__ = [
    "Action",
    "ClearFaults",
    "Kind",
    "MissionAction",
    "MissionStep",
    "Notice",
    "Output",
    "Reply",
    "Request",
    "Source",
    "TickPlan",
    "Ticket",
    "Transition",
]
