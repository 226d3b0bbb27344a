"""Mission files: our YAML format and QGC WPL 110 (read with pymavlink's ``mavwp``).

YAML (positions in MAVLink local NED metres, altitudes up; every key named with its unit)::

    frame: local_ned            # or local_offset_ned (offsets from the previous target)
    items:
      - takeoff: {altitude_m: 10}
      - waypoint: {north_m: 5, east_m: 0, altitude_m: 10, hold_s: 1,
                   acceptance_radius_m: 0.3, yaw_deg: 0}
      - loiter: {north_m: 5, east_m: 5, altitude_m: 10, time_s: 5}
      - change_speed: {horizontal_m_s: 1.0}      # or climb_m_s / descent_m_s
      - helix: {centre_north_m: 0, centre_east_m: 0, altitude_m: 10, radius_m: 2,
                omega_rad_s: 0.2, climb_rate_m_s: 0.2, duration_s: 30}
      - land: {north_m: 0, east_m: 0}          # omit both: land where the vehicle is

Any item may add ``autocontinue: false``. QGC WPL 110 files carry raw MISSION_ITEM rows
(local frames: x/y in metres); they are converted to MISSION_ITEM_INT values unchanged
otherwise, so the daemon judges them (global frames are refused there with
MAV_MISSION_UNSUPPORTED_FRAME).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping, Sequence
from decimal import Decimal
from pathlib import Path
from typing import Any

import yaml
from pymavlink import mavwp

from offboard.core.mission.items import (
    CMD_DO_CHANGE_SPEED,
    CMD_HELIX,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_LOCAL_NED,
    FRAME_LOCAL_OFFSET_NED,
    FRAME_MISSION,
    INT32_MAX,
    LOCAL_XY_SCALE,
    RawItem,
    local_xy,
)
from offboard.errors import MissionError, OffboardError
from offboard.mavlink.codec import raw_from_float_item


class MissionFileError(OffboardError):
    """A mission file cannot be read; the message names the file, the item and the key."""


_FRAMES = {"local_ned": FRAME_LOCAL_NED, "local_offset_ned": FRAME_LOCAL_OFFSET_NED}


class _Fields:
    """Typed access to one YAML item's mapping, refusing unknown keys."""

    def __init__(self, where: str, data: Any, allowed: Sequence[str]) -> None:
        if not isinstance(data, Mapping):
            raise MissionFileError(f"{where}: expected a mapping of parameters")
        unknown = sorted(set(data) - {*allowed, "autocontinue"})
        if unknown:
            raise MissionFileError(
                f"{where}: unknown key '{unknown[0]}' (known: {', '.join(allowed)})"
            )
        self.where = where
        self.data = data

    def number(self, key: str, default: float | None = None) -> float:
        if key not in self.data:
            if default is None:
                raise MissionFileError(f"{self.where}: missing key '{key}'")
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise MissionFileError(f"{self.where}.{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise MissionFileError(f"{self.where}.{key}: not finite")
        return float(value)

    def has(self, key: str) -> bool:
        return key in self.data

    @property
    def autocontinue(self) -> int:
        value = self.data.get("autocontinue", True)
        if not isinstance(value, bool):
            raise MissionFileError(f"{self.where}.autocontinue: expected true or false")
        return int(value)


def _xy(f: _Fields, key: str, default: float | None = None) -> int:
    try:
        return local_xy(f.number(key, default))
    except MissionError as err:
        raise MissionFileError(f"{f.where}.{key}: {err}") from None


def _item(seq: int, frame: int, command: int, f: _Fields, **v: Any) -> RawItem:
    return RawItem(
        seq=seq,
        frame=frame,
        command=command,
        current=0,
        autocontinue=f.autocontinue,
        param1=v.get("p1", 0.0),
        param2=v.get("p2", 0.0),
        param3=v.get("p3", 0.0),
        param4=v.get("p4", math.nan if command in (CMD_NAV_WAYPOINT,) else 0.0),
        x=v.get("x", 0),
        y=v.get("y", 0),
        z=v.get("z", 0.0),
    )


def _yaml_item(seq: int, frame: int, kind: str, f: _Fields) -> RawItem:
    if kind == "waypoint":
        return _item(
            seq, frame, CMD_NAV_WAYPOINT, f,
            p1=f.number("hold_s", 0.0), p2=f.number("acceptance_radius_m", 0.0),
            p4=f.number("yaw_deg", math.nan) if f.has("yaw_deg") else math.nan,
            x=_xy(f, "north_m"), y=_xy(f, "east_m"), z=-f.number("altitude_m"),
        )  # fmt: skip
    if kind == "loiter":
        return _item(
            seq, frame, CMD_NAV_LOITER_TIME, f,
            p1=f.number("time_s"), x=_xy(f, "north_m"), y=_xy(f, "east_m"),
            z=-f.number("altitude_m"),
        )  # fmt: skip
    if kind == "takeoff":
        yaw = f.number("yaw_deg") if f.has("yaw_deg") else math.nan
        return _item(seq, frame, CMD_NAV_TAKEOFF, f, p4=yaw, z=-f.number("altitude_m"))
    if kind == "land":
        here = not f.has("north_m") and not f.has("east_m")
        yaw = f.number("yaw_deg") if f.has("yaw_deg") else math.nan
        return _item(
            seq, frame, CMD_NAV_LAND, f, p4=yaw,
            x=INT32_MAX if here else _xy(f, "north_m"), y=INT32_MAX if here else _xy(f, "east_m"),
            z=-f.number("ground_altitude_m", 0.0),
        )  # fmt: skip
    if kind == "change_speed":
        keys = [k for k in ("horizontal_m_s", "climb_m_s", "descent_m_s") if f.has(k)]
        if len(keys) != 1:
            raise MissionFileError(
                f"{f.where}: give exactly one of horizontal_m_s, climb_m_s, descent_m_s"
            )
        speed_type = {"horizontal_m_s": 1.0, "climb_m_s": 2.0, "descent_m_s": 3.0}[keys[0]]
        return _item(
            seq, FRAME_MISSION, CMD_DO_CHANGE_SPEED, f, p1=speed_type, p2=f.number(keys[0]),
            p3=-1.0,
        )  # fmt: skip
    if kind == "helix":
        return _item(
            seq, frame, CMD_HELIX, f,
            p1=f.number("radius_m"), p2=f.number("omega_rad_s"),
            p3=f.number("climb_rate_m_s"), p4=f.number("duration_s"),
            x=_xy(f, "centre_north_m"), y=_xy(f, "centre_east_m"), z=-f.number("altitude_m"),
        )  # fmt: skip
    raise MissionFileError(f"{f.where}: unknown item kind '{kind}'")


_ALLOWED = {
    "waypoint": ("north_m", "east_m", "altitude_m", "hold_s", "acceptance_radius_m", "yaw_deg"),
    "loiter": ("north_m", "east_m", "altitude_m", "time_s"),
    "takeoff": ("altitude_m", "yaw_deg"),
    "land": ("north_m", "east_m", "ground_altitude_m", "yaw_deg"),
    "change_speed": ("horizontal_m_s", "climb_m_s", "descent_m_s"),
    "helix": (
        "centre_north_m",
        "centre_east_m",
        "altitude_m",
        "radius_m",
        "omega_rad_s",
        "climb_rate_m_s",
        "duration_s",
    ),
}


def items_from_yaml(text: str, source: str = "<yaml>") -> list[RawItem]:
    """Raw items from our YAML format.

    Raises:
        MissionFileError: naming ``source``, the item index and the key.
    """
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise MissionFileError(
            f"{source}{where}: not a mission file: neither QGC WPL 110 (its first line"
            f" 'QGC WPL 110') nor valid YAML ({getattr(err, 'problem', None) or err})"
        ) from None
    if not isinstance(document, Mapping):
        first = text.strip().splitlines()[0][:40] if text.strip() else ""
        raise MissionFileError(
            f"{source}: not a mission file: neither QGC WPL 110 (its first line"
            f" 'QGC WPL 110') nor a YAML mapping with an 'items' list (first line: {first!r})"
        )
    if "items" not in document:
        raise MissionFileError(f"{source}: a YAML mission needs an 'items' list")
    unknown = sorted(set(document) - {"items", "frame"})
    if unknown:
        raise MissionFileError(f"{source}: unknown key '{unknown[0]}' (known: frame, items)")
    frame_name = document.get("frame", "local_ned")
    if frame_name not in _FRAMES:
        raise MissionFileError(f"{source}: frame must be one of {', '.join(_FRAMES)}")
    entries = document["items"]
    if not isinstance(entries, list) or not entries:
        raise MissionFileError(f"{source}: 'items' must be a non-empty list")
    out: list[RawItem] = []
    for seq, entry in enumerate(entries):
        where = f"{source}: item {seq}"
        if not isinstance(entry, Mapping) or len(entry) != 1:
            raise MissionFileError(f"{where}: expected one 'kind: {{parameters}}' entry")
        ((kind, params),) = entry.items()
        if kind not in _ALLOWED:
            raise MissionFileError(
                f"{where}: unknown item kind '{kind}' (known: {', '.join(_ALLOWED)})"
            )
        fields = _Fields(f"{where} ({kind})", params or {}, _ALLOWED[kind])
        out.append(_yaml_item(seq, _FRAMES[frame_name], kind, fields))
    return out


WPL_COLUMNS = (
    "seq", "current", "frame", "command", "param1", "param2", "param3", "param4",
    "x", "y", "z", "autocontinue",
)  # fmt: skip
"""The columns of a QGC WPL 110 item line, in order."""
_WPL_INTEGERS = frozenset(("seq", "current", "frame", "command", "autocontinue"))


def check_wpl_lines(text: str, source: str) -> None:
    """Refuse a QGC WPL 110 text whose item lines are malformed, naming the line.

    Lines are counted from 1 (the ``QGC WPL 110`` header); blank lines and ``#`` comments are
    skipped, as pymavlink's reader skips them.

    Raises:
        MissionFileError: ``SOURCE line N: ...`` with the values found and expected.
    """
    for number, line in enumerate(text.splitlines()[1:], start=2):
        if line.startswith("#") or not line.strip():
            continue
        values = line.split()
        where = f"{source} line {number}"
        if len(values) != len(WPL_COLUMNS):
            raise MissionFileError(
                f"{where}: {len(values)} values, expected {len(WPL_COLUMNS)}"
                f" ({' '.join(WPL_COLUMNS)})"
            )
        for column, value in zip(WPL_COLUMNS, values, strict=True):
            try:
                int(value) if column in _WPL_INTEGERS else float(value)
            except ValueError:
                kind = "an integer" if column in _WPL_INTEGERS else "a number"
                raise MissionFileError(f"{where}: {column} {value!r} is not {kind}") from None


def items_from_wpl(path: str | Path) -> list[RawItem]:
    """Raw items from a QGC WPL 110 file, read with pymavlink's ``mavwp``.

    Raises:
        MissionFileError: the file is not QGC WPL or has a malformed line (named).
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise MissionFileError(f"{path}: cannot read: {err}") from None
    if text.startswith("QGC WPL 110"):
        check_wpl_lines(text, str(path))
    loader = mavwp.MAVWPLoader()
    try:
        count = loader.load(str(path))
    except (mavwp.MAVWPError, ValueError, OSError) as err:
        raise MissionFileError(f"{path}: {err}") from None
    items = [raw_from_float_item(loader.wp(i)) for i in range(count)]
    return [
        RawItem(**{**_fields_of(item), "seq": index, "current": 0})
        for index, item in enumerate(items)
    ]


def _fields_of(item: RawItem) -> dict[str, Any]:
    return {name: getattr(item, name) for name in item.__dataclass_fields__}


def load_items(path: str | Path) -> list[RawItem]:
    """Raw items from a file: QGC WPL if it starts with ``QGC WPL``, else our YAML.

    Raises:
        MissionFileError: unreadable or invalid file.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise MissionFileError(
            f"{path}: not a mission file (not text; expected {_KINDS_OF_FILE})"
        ) from None
    except OSError as err:
        raise MissionFileError(f"{path}: cannot read: {err}") from None
    if text.startswith("QGC WPL"):
        return items_from_wpl(path)
    return items_from_yaml(text, str(path))


_KINDS_OF_FILE = "a YAML mission with an 'items' list, or QGC WPL 110 text"


def float32_text(value: float) -> str:
    """The shortest decimal that reads back as the same float32 as ``value``.

    MISSION_ITEM_INT carries params and z as float32: the 0.2 sent arrives as
    0.20000000298023224, printed here as ``0.2`` (and ``5`` for 5.0, ``nan`` for NaN).
    """
    if not math.isfinite(value):
        return repr(float(value))
    wire = _float32(value)
    digits = next(  # 9 significant digits always round-trip a float32
        d for d in range(1, 10) if _float32(float(f"{wire:.{d}g}")) == wire
    )
    text = f"{wire:.{digits}g}"
    if "e" in text and 1e-5 <= abs(wire) < 1e16:  # 1e+01 reads 10, 1e-05 reads 0.00001
        return format(Decimal(text), "f")
    return text


def _float32(value: float) -> float:
    result: float = struct.unpack("<f", struct.pack("<f", value))[0]
    return result


def fixed_point_text(value: int, decimals: int) -> str:
    """``value`` * 10^-``decimals`` exactly, without trailing zeros: MISSION_ITEM_INT's
    int32 x/y (local m * 1e4: ``fixed_point_text(52500, 4)`` is ``5.25``; degE7)."""
    whole, fraction = divmod(abs(value), 10**decimals)
    digits = f"{fraction:0{decimals}d}".rstrip("0")
    sign = "-" if value < 0 else ""
    return f"{sign}{whole}.{digits}" if digits else f"{sign}{whole}"


_LOCAL_XY_DECIMALS = round(math.log10(LOCAL_XY_SCALE))
_GLOBAL_XY_DECIMALS = 7  # degE7


def wpl_text(items: Sequence[RawItem]) -> str:
    """QGC WPL 110 text for raw items, at the precision the wire carries: x/y exactly (local
    metres to 0.1 mm, global degrees to 1e-7), params and z as the shortest decimal of
    their float32."""
    lines = ["QGC WPL 110"]
    for r in items:
        local = r.frame in (FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED)
        decimals = _LOCAL_XY_DECIMALS if local else _GLOBAL_XY_DECIMALS
        cells = [
            str(r.seq), str(r.current), str(r.frame), str(r.command),
            *(float32_text(p) for p in r.params),
            fixed_point_text(r.x, decimals), fixed_point_text(r.y, decimals),
            float32_text(r.z), str(r.autocontinue),
        ]  # fmt: skip
        lines.append("\t".join(cells))
    return "\n".join(lines) + "\n"
