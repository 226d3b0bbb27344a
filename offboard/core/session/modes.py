"""The vehicle session's states, their numbers on the wire and what they mean for a tick.

The daemon's HEARTBEAT carries the session state in ``custom_mode`` (its number below in bits
0..15, with ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED``; bits 16..31 hold the PX4 mode it is closest
to, :mod:`offboard.core.session.standard_modes`) and the matching MAV_STATE in
``system_status``, so ``offboard status`` and a ground station read one source for "what is
it doing".
"""

from __future__ import annotations

import enum


class SessionState(str, enum.Enum):
    """Where the vehicle session is (README, 'The vehicle session')."""

    DISCONNECTED = "disconnected"
    """No vehicle HEARTBEAT (yet, or for ``link.heartbeat_timeout_s``)."""
    STANDBY = "standby"
    """The vehicle is disarmed; idle commands stream so that it may be armed."""
    ARMING = "arming"
    """An arm request went to the vehicle; idle commands stream through it."""
    LANDED = "landed"
    """Armed on the ground: idle commands; disarms after ``session.disarm_landed_s``."""
    TAKEOFF = "takeoff"
    """Climbing on a ramped reference from the ground to the takeoff altitude."""
    HOLD = "hold"
    """Flying: holding a point."""
    MISSION = "mission"
    """Flying: the mission gives the reference."""
    REFERENCE = "reference"
    """Flying: the configured reference (``reference:``, the paper's experiments)."""
    LANDING = "landing"
    """Flying: descending on a ramp until touchdown is detected."""
    HANDOVER = "handover"
    """The daemon stopped commanding (a watchdog fault): the vehicle's failsafe has it."""
    VEHICLE_FAILSAFE = "vehicle_failsafe"
    """The vehicle flies itself (its failsafe, or a land / hold asked of it); never re-armed
    or taken back without an operator."""
    CRASHED = "crashed"
    """A crash was seen; latched until an operator clears it."""


SESSION_MODE_NUMBERS: dict[SessionState, int] = {
    SessionState.DISCONNECTED: 0,
    SessionState.STANDBY: 1,
    SessionState.ARMING: 2,
    SessionState.LANDED: 3,
    SessionState.TAKEOFF: 4,
    SessionState.HOLD: 5,
    SessionState.MISSION: 6,
    SessionState.REFERENCE: 7,
    SessionState.LANDING: 8,
    SessionState.HANDOVER: 9,
    SessionState.VEHICLE_FAILSAFE: 10,
    SessionState.CRASHED: 11,
}
"""The session state's number: bits 0..15 of the daemon's HEARTBEAT.custom_mode."""
SESSION_STATE_BY_NUMBER = {number: state for state, number in SESSION_MODE_NUMBERS.items()}


def session_state_from_mode(custom_mode: int) -> SessionState | None:
    """The session state a daemon HEARTBEAT's custom_mode names (its bits 0..15), or None."""
    return SESSION_STATE_BY_NUMBER.get(custom_mode & 0xFFFF)


__all__ = [
    "SESSION_MODE_NUMBERS",
    "SESSION_STATE_BY_NUMBER",
    "SessionState",
    "session_state_from_mode",
]
