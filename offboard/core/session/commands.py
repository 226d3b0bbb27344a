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
DO_SET_MODE (PX4 AUTO LAND)               land (what MAVSDK's Action plugin sends)
USER_2 (31011)                            clear the crash latch
========================================  =================================================

Anything else (the mission protocol's own commands included, and MISSION_START in the air)
is not a session request: :func:`session_request` returns None and the mission service
answers it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from offboard.core.session.actions import Kind, Request, Ticket
from offboard.errors import OffboardError
from offboard.mavlink.messages.enums import (
    ARM_FORCE_MAGIC,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_MISSION_START,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_USER_2,
)

PX4_MAIN_AUTO = 4
PX4_AUTO_LAND = 6
MAX_TAKEOFF_ALTITUDE_M = 1000.0


class BadRequestError(OffboardError):
    """A session command with invalid parameters (answered MAV_RESULT_DENIED)."""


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
    custom = command == MAV_CMD_DO_SET_MODE and math.isfinite(p[0]) and int(p[0]) & 1
    if custom and p[1] == PX4_MAIN_AUTO and p[2] == PX4_AUTO_LAND:
        return Request(Kind.LAND, ticket)
    return None


__all__ = ["BadRequestError", "session_request"]
