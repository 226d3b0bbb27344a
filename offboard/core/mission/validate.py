"""Whole-mission validation: every item decodes, and every target lies inside the geofence.

The geofence is ``SafetyConfig``'s: a horizontal circle of ``geofence_radius_m`` about the
local origin and the altitude band ``min_altitude_m .. max_altitude_m`` (up). Straight legs
between two points inside a circle stay inside it, so checking the targets (and the helix's
extent) checks the whole path. LOCAL_OFFSET_NED targets are resolved from a start position:
the origin at upload, the vehicle's position again at MISSION_START.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

from offboard.core.mission.items import (
    MISSION_INVALID_PARAM5_X,
    MISSION_INVALID_PARAM6_Y,
    MISSION_INVALID_PARAM7,
    MISSION_INVALID_SEQUENCE,
    MISSION_NO_SPACE,
    ChangeSpeed,
    HelixItem,
    Home,
    Item,
    Land,
    RawItem,
    SpeedLimits,
    Takeoff,
    Waypoint,
    decode_item,
)
from offboard.errors import MissionError


@dataclass(frozen=True)
class Geofence:
    """Horizontal radius about the local origin (m) and altitude band (up, m)."""

    radius_m: float
    min_altitude_m: float
    max_altitude_m: float


@dataclass(frozen=True)
class Mission:
    """An accepted mission: the raw items as received, their decoding, and its id.

    Attributes:
        raw: the items exactly as uploaded (what a download returns).
        items: the decoded items, same order.
        opaque_id: CRC-32 of the raw items (never 0 for a non-empty mission; 0 when empty),
            the spec's ``opaque_id`` / MISSION_CURRENT ``mission_id``.
    """

    raw: tuple[RawItem, ...]
    items: tuple[Item, ...]
    opaque_id: int

    @property
    def count(self) -> int:
        """Number of items."""
        return len(self.raw)


EMPTY_MISSION = Mission(raw=(), items=(), opaque_id=0)


def mission_id(raw: Sequence[RawItem]) -> int:
    """CRC-32 over the packed fields of ``raw`` (1 if the CRC happens to be 0; 0 if empty)."""
    if not raw:
        return 0
    crc = 0
    for item in raw:
        packed = struct.pack(
            "<HBHBffffiifB",
            item.seq,
            item.frame,
            item.command,
            item.autocontinue,
            item.param1,
            item.param2,
            item.param3,
            item.param4,
            item.x,
            item.y,
            item.z,
            item.mission_type,
        )
        crc = zlib.crc32(packed, crc)
    return crc or 1


@dataclass(frozen=True)
class _Cursor:
    north_m: float
    east_m: float
    down_m: float


def length_text(metres: float) -> str:
    """A distance for a refusal, short enough for a STATUSTEXT: ``502 m``, ``200.3 m``,
    ``20015 km`` (0.1 m below 10 km, whole km above)."""
    if abs(metres) < 10_000.0:
        return f"{round(metres, 1):g} m"
    return f"{metres / 1000.0:.0f} km"


def _check_point(seq: int, north_m: float, east_m: float, down_m: float, fence: Geofence) -> None:
    horizontal = math.hypot(north_m, east_m)
    if horizontal > fence.radius_m:
        code = MISSION_INVALID_PARAM5_X if abs(north_m) >= abs(east_m) else MISSION_INVALID_PARAM6_Y
        raise MissionError(
            f"{length_text(horizontal)} from origin > fence {length_text(fence.radius_m)}",
            result=code,
            seq=seq,
        )
    altitude = -down_m
    if altitude > fence.max_altitude_m:
        raise MissionError(
            f"altitude {length_text(altitude)} > fence {length_text(fence.max_altitude_m)}",
            result=MISSION_INVALID_PARAM7,
            seq=seq,
        )
    if not altitude >= fence.min_altitude_m:
        raise MissionError(
            f"altitude {length_text(altitude)} < fence {length_text(fence.min_altitude_m)}",
            result=MISSION_INVALID_PARAM7,
            seq=seq,
        )


def _relative(item: Item) -> bool:
    if isinstance(item, Waypoint):
        return item.position.relative
    if isinstance(item, HelixItem):
        return item.centre.relative
    if isinstance(item, Takeoff | Land):
        return item.relative
    return False


def check_geofence(
    items: Sequence[Item],
    fence: Geofence,
    start_ned_m: tuple[float, float, float],
    absolute_only: bool = False,
) -> None:
    """Raise MissionError (naming the item) if any target leaves the fence.

    Args:
        items: decoded items in order.
        fence: the geofence.
        start_ned_m: where the path starts (north, east, down), m.
        absolute_only: skip items whose position is relative (one item checked alone).
    """
    cursor = _Cursor(*start_ned_m)
    for item in items:
        if absolute_only and _relative(item):
            continue
        if isinstance(item, Waypoint):
            p = item.position
            if p.relative:
                cursor = _Cursor(
                    cursor.north_m + p.north_m, cursor.east_m + p.east_m, cursor.down_m + p.down_m
                )
            else:
                cursor = _Cursor(p.north_m, p.east_m, p.down_m)
        elif isinstance(item, Takeoff):
            down = cursor.down_m - item.altitude_m if item.relative else -item.altitude_m
            cursor = _Cursor(cursor.north_m, cursor.east_m, down)
        elif isinstance(item, Land):
            north = cursor.north_m if item.north_m is None else item.north_m
            east = cursor.east_m if item.east_m is None else item.east_m
            if item.relative and item.north_m is not None and item.east_m is not None:
                north, east = cursor.north_m + item.north_m, cursor.east_m + item.east_m
            cursor = _Cursor(north, east, item.ground_down_m)
        elif isinstance(item, HelixItem):
            c = item.centre
            if c.relative:
                c_n, c_e, c_d = (
                    cursor.north_m + c.north_m,
                    cursor.east_m + c.east_m,
                    (cursor.down_m + c.down_m),
                )
            else:
                c_n, c_e, c_d = c.north_m, c.east_m, c.down_m
            reach = math.hypot(c_n, c_e) + item.radius_m
            if reach > fence.radius_m:
                raise MissionError(
                    f"helix {length_text(reach)} out > fence {length_text(fence.radius_m)}",
                    result=MISSION_INVALID_PARAM5_X,
                    seq=item.seq,
                )
            end_d = c_d - item.climb_rate_m_s * item.duration_s
            _check_point(item.seq, c_n, c_e, c_d, fence)
            _check_point(item.seq, c_n, c_e, end_d, fence)
            angle = item.omega_rad_s * item.duration_s
            cursor = _Cursor(
                c_n + item.radius_m * math.cos(angle), c_e - item.radius_m * math.sin(angle), end_d
            )
            continue
        else:
            continue
        _check_point(item.seq, cursor.north_m, cursor.east_m, cursor.down_m, fence)


def check_count(count: int, max_items: int) -> None:
    """Raise MAV_MISSION_NO_SPACE if ``count`` exceeds ``max_items``."""
    if count > max_items:
        raise MissionError(
            f"{count} items exceed the limit of {max_items}", result=MISSION_NO_SPACE
        )


def build_mission(
    raw: Sequence[RawItem],
    fence: Geofence,
    speed_limits: SpeedLimits,
    max_items: int,
    home: Home | None = None,
) -> Mission:
    """Validate a complete list of raw items into a :class:`Mission` (global frames only
    with a ``home``).

    Raises:
        MissionError: the first problem found, with its MAV_MISSION_RESULT and item.
    """
    check_count(len(raw), max_items)
    for index, item in enumerate(raw):
        if item.seq != index:
            raise MissionError(
                f"item at position {index} has seq {item.seq}",
                result=MISSION_INVALID_SEQUENCE,
                seq=item.seq,
            )
    items = tuple(decode_item(r, speed_limits, home) for r in raw)
    check_geofence(items, fence, (0.0, 0.0, 0.0))
    return Mission(raw=tuple(raw), items=items, opaque_id=mission_id(raw))


__all__ = [
    "EMPTY_MISSION",
    "ChangeSpeed",
    "Geofence",
    "Mission",
    "build_mission",
    "check_count",
    "check_geofence",
    "mission_id",
]
