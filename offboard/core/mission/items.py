"""Mission items: the raw MISSION_ITEM_INT fields, and the typed items they decode into.

A :class:`RawItem` is exactly what travels on the wire (and what is stored and downloaded
back, so a round trip is bit-identical). :func:`decode_item` validates one and turns it into
a typed item in the MAVLink local NED frame; it raises :class:`~offboard.errors.MissionError`
carrying the MAV_MISSION_RESULT code that names the offending field.

Supported frames: MAV_FRAME_LOCAL_NED (1) and MAV_FRAME_LOCAL_OFFSET_NED (7); DO_CHANGE_SPEED
may also use MAV_FRAME_MISSION (2). In local frames MISSION_ITEM_INT carries x and y as
metres * 1e4 (int32) and z as metres (float, NED: positive down), per common.xml.

With a configured :class:`Home` the global frames are accepted too: GLOBAL (0, z AMSL),
GLOBAL_RELATIVE_ALT (3, z above home) and their ``_INT`` twins (5, 6), x/y latitude and
longitude in degE7. They are mapped to local NED about home on a flat earth (an equirectangular
projection, good to centimetres within the few hundred metres a geofence allows).

LOCAL_OFFSET_NED positions are offsets from the previous item's target position (for the
first item: from where the vehicle is when the mission starts).

Supported commands (params as in common.xml unless stated):

* NAV_WAYPOINT (16): p1 hold time s, p2 acceptance radius m (0: default), p4 yaw deg (NaN:
  keep), x/y/z position.
* NAV_LOITER_TIME (19): p1 loiter time s, x/y/z position (p2..p4 ignored, must be finite or
  NaN where the spec allows).
* NAV_LAND (21): p4 yaw deg (NaN: keep), x/y landing position (both INT32_MAX: where the
  vehicle is), z ground altitude (NED, normally 0).
* NAV_TAKEOFF (22): p4 yaw deg (NaN: keep), z altitude (NED, negative up); the climb is
  vertical from the vehicle's position (x/y ignored).
* DO_CHANGE_SPEED (178): p1 speed type (0 air / 1 ground: horizontal, 2 climb, 3 descent),
  p2 speed m/s (-1: no change, -2: back to default).
* HELIX, MAV_CMD_USER_1 (31010): the paper's helix (section 5.1) as one item:

  ====  ==========================================================================
  p1    radius R, m (> 0)
  p2    angular rate w, rad/s (non-zero; > 0 turns counter-clockwise seen from
        above, i.e. north towards west, as the paper's x = R cos wt, y = R sin wt)
  p3    climb rate v, m/s (> 0 up, NED z decreases)
  p4    duration, s (> 0)
  x, y  centre, NED north / east (local: m * 1e4)
  z     altitude of the first turn, NED down, m
  ====  ==========================================================================

  The vehicle flies to the helix's first point, centre + (R north, 0 east), then the
  analytic helix for the duration (``offboard.core.reference.Helix``).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from offboard.errors import MissionError

# MAV_FRAME
FRAME_GLOBAL = 0
FRAME_LOCAL_NED = 1
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_LOCAL_OFFSET_NED = 7
LOCAL_FRAMES = (FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED)
GLOBAL_FRAMES = (
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
)
POSITION_FRAMES = LOCAL_FRAMES

# MAV_CMD
CMD_NAV_WAYPOINT = 16
CMD_NAV_LOITER_TIME = 19
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_CHANGE_SPEED = 178
CMD_HELIX = 31010  # MAV_CMD_USER_1
NAV_COMMANDS = (CMD_NAV_WAYPOINT, CMD_NAV_LOITER_TIME, CMD_NAV_LAND, CMD_NAV_TAKEOFF, CMD_HELIX)
SUPPORTED_COMMANDS = (*NAV_COMMANDS, CMD_DO_CHANGE_SPEED)

# MAV_MISSION_TYPE
MISSION_TYPE_MISSION = 0
MISSION_TYPE_FENCE = 1
MISSION_TYPE_RALLY = 2
MISSION_TYPE_ALL = 255

# MAV_MISSION_RESULT
MISSION_ACCEPTED = 0
MISSION_ERROR = 1
MISSION_UNSUPPORTED_FRAME = 2
MISSION_UNSUPPORTED = 3
MISSION_NO_SPACE = 4
MISSION_INVALID = 5
MISSION_INVALID_PARAM1 = 6
MISSION_INVALID_PARAM2 = 7
MISSION_INVALID_PARAM3 = 8
MISSION_INVALID_PARAM4 = 9
MISSION_INVALID_PARAM5_X = 10
MISSION_INVALID_PARAM6_Y = 11
MISSION_INVALID_PARAM7 = 12
MISSION_INVALID_SEQUENCE = 13
MISSION_DENIED = 14
MISSION_OPERATION_CANCELLED = 15

MISSION_RESULT_NAMES = {
    MISSION_ACCEPTED: "MAV_MISSION_ACCEPTED",
    MISSION_ERROR: "MAV_MISSION_ERROR",
    MISSION_UNSUPPORTED_FRAME: "MAV_MISSION_UNSUPPORTED_FRAME",
    MISSION_UNSUPPORTED: "MAV_MISSION_UNSUPPORTED",
    MISSION_NO_SPACE: "MAV_MISSION_NO_SPACE",
    MISSION_INVALID: "MAV_MISSION_INVALID",
    MISSION_INVALID_PARAM1: "MAV_MISSION_INVALID_PARAM1",
    MISSION_INVALID_PARAM2: "MAV_MISSION_INVALID_PARAM2",
    MISSION_INVALID_PARAM3: "MAV_MISSION_INVALID_PARAM3",
    MISSION_INVALID_PARAM4: "MAV_MISSION_INVALID_PARAM4",
    MISSION_INVALID_PARAM5_X: "MAV_MISSION_INVALID_PARAM5_X",
    MISSION_INVALID_PARAM6_Y: "MAV_MISSION_INVALID_PARAM6_Y",
    MISSION_INVALID_PARAM7: "MAV_MISSION_INVALID_PARAM7",
    MISSION_INVALID_SEQUENCE: "MAV_MISSION_INVALID_SEQUENCE",
    MISSION_DENIED: "MAV_MISSION_DENIED",
    MISSION_OPERATION_CANCELLED: "MAV_MISSION_OPERATION_CANCELLED",
}

LOCAL_XY_SCALE = 1.0e4
"""MISSION_ITEM_INT x/y in local frames: metres * 1e4."""
INT32_MAX = 2**31 - 1
INT32_MIN = -(2**31)
_PARAM_RESULTS = (
    MISSION_INVALID_PARAM1,
    MISSION_INVALID_PARAM2,
    MISSION_INVALID_PARAM3,
    MISSION_INVALID_PARAM4,
)


def _float32(value: float) -> float:
    """``value`` rounded to float32, as MAVLink carries it."""
    packed: float = struct.unpack("<f", struct.pack("<f", value))[0]
    return packed


def mission_result_name(result: int) -> str:
    """The MAV_MISSION_RESULT name of a code (``MAV_MISSION_RESULT_<n>`` if unknown)."""
    return MISSION_RESULT_NAMES.get(result, f"MAV_MISSION_RESULT_{result}")


@dataclass(frozen=True)
class RawItem:
    """The fields of one MISSION_ITEM_INT (seq, frame, command, params, x/y int32, z)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION_TYPE_MISSION

    @property
    def params(self) -> tuple[float, float, float, float]:
        """(param1, param2, param3, param4)."""
        return (self.param1, self.param2, self.param3, self.param4)

    def same_content(self, other: RawItem) -> bool:
        """Field-by-field equality as the wire carries it: params and z compared as float32
        (MISSION_ITEM_INT's type), NaN equal to NaN; ``current`` ignored."""

        def same(a: float, b: float) -> bool:
            fa, fb = _float32(a), _float32(b)
            return fa == fb or (math.isnan(fa) and math.isnan(fb))

        return (
            (self.seq, self.frame, self.command, self.autocontinue, self.x, self.y)
            == (other.seq, other.frame, other.command, other.autocontinue, other.x, other.y)
            and all(same(a, b) for a, b in zip(self.params, other.params, strict=True))
            and same(self.z, other.z)
        )


@dataclass(frozen=True)
class PositionNED:
    """A position target in MAVLink local NED, m; ``relative``: offset from the previous."""

    north_m: float
    east_m: float
    down_m: float
    relative: bool = False


@dataclass(frozen=True)
class Waypoint:
    """Fly to ``position`` and stay ``hold_s`` (NAV_WAYPOINT or NAV_LOITER_TIME)."""

    seq: int
    position: PositionNED
    hold_s: float
    acceptance_radius_m: float | None
    yaw_deg: float | None
    autocontinue: bool = True


@dataclass(frozen=True)
class Takeoff:
    """Climb vertically to ``altitude_m`` (up, from NED z = -altitude)."""

    seq: int
    altitude_m: float
    yaw_deg: float | None
    relative: bool = False
    autocontinue: bool = True


@dataclass(frozen=True)
class Land:
    """Descend to ``ground_down_m`` at ``north_m``/``east_m`` (None: where the vehicle is)."""

    seq: int
    north_m: float | None
    east_m: float | None
    ground_down_m: float
    yaw_deg: float | None
    relative: bool = False
    autocontinue: bool = True


@dataclass(frozen=True)
class ChangeSpeed:
    """DO_CHANGE_SPEED: ``kind`` horizontal / climb / descent; speed None: back to default."""

    seq: int
    kind: str
    speed_m_s: float | None
    autocontinue: bool = True


@dataclass(frozen=True)
class HelixItem:
    """The helix item (MAV_CMD_USER_1); see the module docstring for its parameters."""

    seq: int
    centre: PositionNED
    radius_m: float
    omega_rad_s: float
    climb_rate_m_s: float
    duration_s: float
    autocontinue: bool = True


Item = Waypoint | Takeoff | Land | ChangeSpeed | HelixItem


EARTH_RADIUS_M = 6_378_137.0
"""WGS-84 equatorial radius, m."""


@dataclass(frozen=True)
class Home:
    """The local origin on the globe: latitude, longitude (deg) and altitude AMSL (m)."""

    latitude_deg: float
    longitude_deg: float
    altitude_m: float = 0.0

    def ned_from_global(self, latitude_deg: float, longitude_deg: float) -> tuple[float, float]:
        """(north, east) m of a point, flat earth about home."""
        north = math.radians(latitude_deg - self.latitude_deg) * EARTH_RADIUS_M
        dlon = (longitude_deg - self.longitude_deg + 180.0) % 360.0 - 180.0
        east = math.radians(dlon) * EARTH_RADIUS_M * math.cos(math.radians(self.latitude_deg))
        return north, east


@dataclass(frozen=True)
class SpeedLimits:
    """Bounds DO_CHANGE_SPEED may set, m/s."""

    max_horizontal_m_s: float
    max_vertical_m_s: float


def _fail(seq: int, result: int, message: str) -> MissionError:
    return MissionError(message, result=result, seq=seq)


def _finite_params(raw: RawItem, nan_ok: tuple[int, ...]) -> None:
    """Every param finite, or NaN where ``nan_ok`` (1-based) allows; z must be finite."""
    for index, value in enumerate(raw.params, start=1):
        if math.isnan(value) and index in nan_ok:
            continue
        if not math.isfinite(value):
            raise _fail(raw.seq, _PARAM_RESULTS[index - 1], f"param{index} is {value}")
    if not math.isfinite(raw.z):
        raise _fail(raw.seq, MISSION_INVALID_PARAM7, f"z is {raw.z}")


def _down_m(raw: RawItem, home: Home | None) -> float:
    """NED down of z in the item's frame."""
    if raw.frame in (FRAME_GLOBAL, FRAME_GLOBAL_INT) and home is not None:
        return -(float(raw.z) - home.altitude_m)
    if raw.frame in GLOBAL_FRAMES:
        return -float(raw.z)
    return float(raw.z)


def _north_east(raw: RawItem, home: Home | None) -> tuple[float, float]:
    if raw.frame in GLOBAL_FRAMES and home is not None:
        latitude, longitude = raw.x / 1.0e7, raw.y / 1.0e7
        if not -90.0 <= latitude <= 90.0:
            raise _fail(raw.seq, MISSION_INVALID_PARAM5_X, f"latitude {latitude} deg")
        if not -180.0 <= longitude <= 180.0:
            raise _fail(raw.seq, MISSION_INVALID_PARAM6_Y, f"longitude {longitude} deg")
        return home.ned_from_global(latitude, longitude)
    return raw.x / LOCAL_XY_SCALE, raw.y / LOCAL_XY_SCALE


def _position(raw: RawItem, home: Home | None) -> PositionNED:
    north, east = _north_east(raw, home)
    return PositionNED(
        north_m=north,
        east_m=east,
        down_m=_down_m(raw, home),
        relative=raw.frame == FRAME_LOCAL_OFFSET_NED,
    )


def _yaw(value: float) -> float | None:
    return None if math.isnan(value) else float(value)


def _nonnegative(raw: RawItem, index: int, what: str) -> float:
    value = raw.params[index - 1]
    if value < 0:
        raise _fail(raw.seq, _PARAM_RESULTS[index - 1], f"{what} {value} < 0")
    return float(value)


def decode_item(raw: RawItem, speed_limits: SpeedLimits, home: Home | None = None) -> Item:
    """Validate one raw item and decode it (geofence checks are :mod:`.validate`'s).

    Global frames are accepted only with a ``home``.

    Raises:
        MissionError: unsupported command (MAV_MISSION_UNSUPPORTED) or frame
            (MAV_MISSION_UNSUPPORTED_FRAME), a non-finite or out-of-range field
            (MAV_MISSION_INVALID_PARAMn), each naming the item.
    """
    if raw.command not in SUPPORTED_COMMANDS:
        raise _fail(raw.seq, MISSION_UNSUPPORTED, f"command {raw.command} is not supported")
    frames = LOCAL_FRAMES + (GLOBAL_FRAMES if home is not None else ())
    frames += (FRAME_MISSION,) if raw.command == CMD_DO_CHANGE_SPEED else ()
    if raw.frame not in frames:
        hint = (
            " (global frames need mission.home_latitude_deg and home_longitude_deg)"
            if raw.frame in GLOBAL_FRAMES and home is None
            else ""
        )
        raise _fail(raw.seq, MISSION_UNSUPPORTED_FRAME, f"frame {raw.frame} is not supported{hint}")
    autocontinue = raw.autocontinue != 0
    if raw.command in (CMD_NAV_WAYPOINT, CMD_NAV_LOITER_TIME):
        _finite_params(raw, nan_ok=(2, 3, 4))
        hold = _nonnegative(raw, 1, "hold time")
        acceptance: float | None = None
        if raw.command == CMD_NAV_WAYPOINT and not math.isnan(raw.param2):
            acceptance = _nonnegative(raw, 2, "acceptance radius") or None
        return Waypoint(
            raw.seq,
            _position(raw, home),
            hold,
            acceptance,
            _yaw(raw.param4) if raw.command == CMD_NAV_WAYPOINT else None,
            autocontinue,
        )
    if raw.command == CMD_NAV_TAKEOFF:
        _finite_params(raw, nan_ok=(1, 2, 3, 4))
        down = _down_m(raw, home)
        if raw.frame != FRAME_LOCAL_OFFSET_NED and down > 0:
            raise _fail(raw.seq, MISSION_INVALID_PARAM7, f"takeoff z {raw.z} is below ground")
        return Takeoff(
            raw.seq, -down, _yaw(raw.param4), raw.frame == FRAME_LOCAL_OFFSET_NED, autocontinue
        )
    if raw.command == CMD_NAV_LAND:
        _finite_params(raw, nan_ok=(1, 2, 3, 4))
        here = (raw.x == INT32_MAX and raw.y == INT32_MAX) or (
            raw.frame in GLOBAL_FRAMES and raw.x == 0 and raw.y == 0
        )
        north, east = (0.0, 0.0) if here else _north_east(raw, home)
        return Land(
            raw.seq,
            None if here else north,
            None if here else east,
            _down_m(raw, home),
            _yaw(raw.param4),
            raw.frame == FRAME_LOCAL_OFFSET_NED,
            autocontinue,
        )
    if raw.command == CMD_DO_CHANGE_SPEED:
        return _decode_change_speed(raw, speed_limits, autocontinue)
    return _decode_helix(raw, autocontinue, home)


def _decode_change_speed(raw: RawItem, limits: SpeedLimits, autocontinue: bool) -> ChangeSpeed:
    _finite_params(raw, nan_ok=(3, 4))
    kinds = {0: "horizontal", 1: "horizontal", 2: "climb", 3: "descent"}
    if raw.param1 not in kinds:
        raise _fail(raw.seq, MISSION_INVALID_PARAM1, f"speed type {raw.param1} is not 0..3")
    kind = kinds[int(raw.param1)]
    top = limits.max_horizontal_m_s if kind == "horizontal" else limits.max_vertical_m_s
    speed = float(raw.param2)
    if speed in (-1.0, -2.0):
        return ChangeSpeed(raw.seq, kind, None, autocontinue)
    if not 0.0 < speed <= top:
        raise _fail(raw.seq, MISSION_INVALID_PARAM2, f"speed {speed} m/s not in (0, {top}]")
    return ChangeSpeed(raw.seq, kind, speed, autocontinue)


def _decode_helix(raw: RawItem, autocontinue: bool, home: Home | None) -> HelixItem:
    _finite_params(raw, nan_ok=())
    if raw.param1 <= 0:
        raise _fail(raw.seq, MISSION_INVALID_PARAM1, f"helix radius {raw.param1} m <= 0")
    if raw.param2 == 0:
        raise _fail(raw.seq, MISSION_INVALID_PARAM2, "helix angular rate is 0")
    if raw.param4 <= 0:
        raise _fail(raw.seq, MISSION_INVALID_PARAM4, f"helix duration {raw.param4} s <= 0")
    return HelixItem(
        raw.seq,
        _position(raw, home),
        float(raw.param1),
        float(raw.param2),
        float(raw.param3),
        float(raw.param4),
        autocontinue,
    )


def raw_waypoint(
    seq: int,
    north_m: float,
    east_m: float,
    down_m: float,
    *,
    hold_s: float = 0.0,
    acceptance_radius_m: float = 0.0,
    yaw_deg: float = math.nan,
    frame: int = FRAME_LOCAL_NED,
) -> RawItem:
    """A NAV_WAYPOINT raw item in a local frame (positions in m)."""
    return RawItem(
        seq,
        frame,
        CMD_NAV_WAYPOINT,
        0,
        1,
        hold_s,
        acceptance_radius_m,
        0.0,
        yaw_deg,
        local_xy(north_m),
        local_xy(east_m),
        down_m,
    )


def raw_helix(
    seq: int,
    centre_ned_m: tuple[float, float, float],
    radius_m: float,
    omega_rad_s: float,
    climb_rate_m_s: float,
    duration_s: float,
) -> RawItem:
    """A helix (MAV_CMD_USER_1) raw item; ``centre_ned_m`` = (north, east, down) m."""
    return RawItem(
        seq,
        FRAME_LOCAL_NED,
        CMD_HELIX,
        0,
        1,
        radius_m,
        omega_rad_s,
        climb_rate_m_s,
        duration_s,
        local_xy(centre_ned_m[0]),
        local_xy(centre_ned_m[1]),
        centre_ned_m[2],
    )


def local_xy(metres: float) -> int:
    """Metres as a local-frame MISSION_ITEM_INT x/y (m * 1e4, rounded, int32-clamped).

    Raises:
        MissionError: the value is non-finite or does not fit int32 (MAV_MISSION_INVALID).
    """
    if not math.isfinite(metres):
        raise MissionError(f"position {metres} m is not finite", result=MISSION_INVALID)
    value = round(metres * LOCAL_XY_SCALE)
    if not INT32_MIN <= value < INT32_MAX:
        raise MissionError(f"position {metres} m does not fit int32 * 1e-4", result=MISSION_INVALID)
    return int(value)
