"""Which COMMAND_LONG / COMMAND_INT a ground station sends are session requests, pure.

========================================  =================================================
MAV_CMD (params)                          session request
========================================  =================================================
COMPONENT_ARM_DISARM (p1 1, p2 21196)     arm (forced)
COMPONENT_ARM_DISARM (p1 0, p2 21196)     disarm (forced: also in flight)
NAV_TAKEOFF (p7 height above ground, m)   take off (arms first when disarmed); NaN: default
NAV_LAND                                  land
NAV_LOITER_UNLIM                          hold where it is (pauses a mission)
MISSION_START (not flying yet)            arm, take off, then the mission (while arming: after it)
DO_SET_STANDARD_MODE (p1 MAV_STANDARD_MODE)  POSITION_HOLD: hold; LAND: land; TAKEOFF: take off;
                                          MISSION: mission start (on the ground: arm, take
                                          off first); any other standard mode is refused
                                          with MAV_RESULT_FAILED (the standard modes service)
DO_SET_MODE (p1 custom bit, p2 PX4 main,  what MAVSDK sends for a generic autopilot (PX4
p3 PX4 sub)                               numbers): AUTO.LOITER hold, AUTO.LAND land,
                                          AUTO.TAKEOFF take off, AUTO.MISSION mission start
                                          on the ground (in the air the mission service
                                          starts / resumes it); any other mode is refused
USER_2 (31011)                            clear the crash latch
========================================  =================================================

Anything else (the mission protocol's own commands included, and MISSION_START in the air)
is not a session request: :func:`session_request` returns None and the mission service
answers it. A refusal raises :class:`BadRequestError` with its reason and its MAV_RESULT
(DENIED; FAILED for an unsupported standard mode).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from offboard.core.session.actions import Kind, Request, Ticket
from offboard.core.session.modes import SessionState
from offboard.core.session.standard_modes import (
    PX4_AUTO_LAND,
    PX4_AUTO_LOITER,
    PX4_AUTO_MISSION,
    PX4_AUTO_TAKEOFF,
    PX4_MAIN_AUTO,
    STATE_OF_STANDARD_MODE,
)
from offboard.errors import OffboardError
from offboard.mavlink.messages.enums import (
    ARM_FORCE_MAGIC,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_DO_SET_STANDARD_MODE,
    MAV_CMD_MISSION_START,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_USER_2,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
)

MAX_TAKEOFF_ALTITUDE_M = 1000.0
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
_KIND_OF_STATE = {
    SessionState.HOLD: Kind.HOLD,
    SessionState.LANDING: Kind.LAND,
    SessionState.TAKEOFF: Kind.TAKEOFF,
    SessionState.MISSION: Kind.MISSION_START,
}
"""The request that enters each state a standard mode names."""
_PX4_AUTO_KINDS = {
    PX4_AUTO_LOITER: Kind.HOLD,
    PX4_AUTO_LAND: Kind.LAND,
    PX4_AUTO_TAKEOFF: Kind.TAKEOFF,
    PX4_AUTO_MISSION: Kind.MISSION_START,
}
"""PX4 AUTO sub mode -> request (DO_SET_MODE)."""


class BadRequestError(OffboardError):
    """A session command with invalid parameters (answered :attr:`result`, MAV_RESULT_DENIED)."""

    result = MAV_RESULT_DENIED


class UnsupportedModeError(BadRequestError):
    """A standard mode the session does not have: MAV_RESULT_FAILED, as the standard modes
    service asks of DO_SET_STANDARD_MODE."""

    result = MAV_RESULT_FAILED


def session_request(
    command: int, params: Sequence[float], ticket: Ticket, ground: bool
) -> Request | None:
    """The session request a GCS command asks for, or None if it is not one.

    Args:
        command: MAV_CMD id.
        params: params 1..7.
        ticket: who waits for the answer.
        ground: the session is not flying yet (standby, arming, landed): MISSION_START is
            then a session request.

    Raises:
        BadRequestError: the parameters are invalid (the message says which).
    """
    p = [float(v) for v in params] + [0.0] * (7 - len(params))
    if command == MAV_CMD_COMPONENT_ARM_DISARM:
        if p[0] not in (0.0, 1.0):
            raise BadRequestError(f"arm/disarm: param1 {p[0]:g} is not 0 or 1")
        kind = Kind.ARM if p[0] == 1.0 else Kind.DISARM
        return Request(kind, ticket, force=p[1] == ARM_FORCE_MAGIC)
    if command == MAV_CMD_NAV_TAKEOFF:
        altitude = p[6]
        if math.isnan(altitude) or altitude == 0.0:
            return Request(Kind.TAKEOFF, ticket)
        if not (math.isfinite(altitude) and 0.0 < altitude <= MAX_TAKEOFF_ALTITUDE_M):
            raise BadRequestError(f"takeoff: altitude {altitude:g} m outside (0, 1000]")
        return Request(Kind.TAKEOFF, ticket, altitude_m=altitude)
    if command == MAV_CMD_NAV_LAND:
        return Request(Kind.LAND, ticket)
    if command == MAV_CMD_NAV_LOITER_UNLIM:
        return Request(Kind.HOLD, ticket)
    if command == MAV_CMD_USER_2:
        return Request(Kind.CLEAR, ticket)
    if command == MAV_CMD_MISSION_START and ground:
        return Request(Kind.MISSION_START, ticket)
    if command == MAV_CMD_DO_SET_STANDARD_MODE:
        return _standard_mode_request(p[0], ticket)
    if command == MAV_CMD_DO_SET_MODE:
        kind = _px4_mode_kind(p)
        if kind is Kind.MISSION_START and not ground:
            return None  # in the air the mission service starts or resumes the mission
        return Request(kind, ticket)
    return None


def _standard_mode_request(mode: float, ticket: Ticket) -> Request:
    """The request DO_SET_STANDARD_MODE ``mode`` asks for.

    Raises:
        UnsupportedModeError: not a standard mode the session has.
    """
    state = STATE_OF_STANDARD_MODE.get(int(mode)) if math.isfinite(mode) else None
    if state is None or mode != int(mode):
        known = ", ".join(str(m) for m in sorted(STATE_OF_STANDARD_MODE))
        raise UnsupportedModeError(f"standard mode {mode:g} not supported (only {known})")
    return Request(_KIND_OF_STATE[state], ticket)


def _px4_mode_kind(p: Sequence[float]) -> Kind:
    """The request of a DO_SET_MODE with PX4's custom mode numbers (param2 main, param3 sub).

    Raises:
        BadRequestError: not a custom mode, or a PX4 mode the session does not have.
    """
    if not (math.isfinite(p[0]) and int(p[0]) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
        raise BadRequestError(f"set mode: base mode {p[0]:g} without the custom mode flag")
    auto = p[1] == PX4_MAIN_AUTO and math.isfinite(p[2]) and p[2] == int(p[2])
    kind = _PX4_AUTO_KINDS.get(int(p[2])) if auto else None
    if kind is None:
        raise BadRequestError(f"set mode: PX4 mode {p[1]:g}.{p[2]:g} not supported")
    return kind


__all__ = ["BadRequestError", "UnsupportedModeError", "session_request"]
