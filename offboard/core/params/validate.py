"""Reading, checking and applying parameter values on a :class:`~offboard.config.Config`.

A PARAM_SET is refused (:class:`Refused`, with a reason short enough for a STATUSTEXT) when
the name is unknown, the type is not REAL32, the value is NaN or infinite, an integer
parameter is given a fraction, the value is outside the field's schema bounds, the section's
own rules refuse it, or the vehicle is in flight and the parameter may not change then.
Otherwise it is :class:`Accepted` with the new config, validated like a loaded file.

Stored values (:func:`overlay`) go through the same checks (as on the ground), one by one: a
bad one is reported and skipped, never fatal.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from offboard.config.declare import message_of
from offboard.config.schema import Config
from offboard.core.params.table import BY_NAME, ParamSpec
from offboard.errors import ConfigError
from offboard.mavlink.messages.param import MAV_PARAM_TYPE_REAL32

WIRE_TYPE = MAV_PARAM_TYPE_REAL32
"""The type of every parameter on the wire (see :mod:`offboard.core.params.table`)."""

_FLOAT32 = struct.Struct("<f")


@dataclass(frozen=True)
class Accepted:
    """A valid change.

    Attributes:
        spec: the parameter.
        value: the value now in the config.
        config: the config with it.
    """

    spec: ParamSpec
    value: float
    config: Config


@dataclass(frozen=True)
class Refused:
    """A refused change.

    Attributes:
        spec: the parameter (None: the name is unknown).
        reason: why, at most 50 characters (a STATUSTEXT).
    """

    spec: ParamSpec | None
    reason: str


def float32(value: float) -> float:
    """``value`` rounded to the float32 the wire carries."""
    return float(_FLOAT32.unpack(_FLOAT32.pack(value))[0])


def value_of(config: Config, spec: ParamSpec) -> float:
    """The parameter's value in ``config`` (a tuple field: its first element named)."""
    raw: Any = getattr(getattr(config, spec.section), spec.field)
    if spec.elements:
        raw = raw[spec.elements[0]]
    return float(raw)


def _number(value: float) -> str:
    return f"{value:.6g}"


def with_value(config: Config, spec: ParamSpec, value: float) -> Config:
    """``config`` with the parameter set to ``value`` (the section rebuilt and validated).

    Raises:
        ConfigError: the section refuses it (bounds or its cross-field rules).
    """
    section = getattr(config, spec.section)
    new: Any = int(value) if spec.integer else float(value)
    if spec.elements:
        items = list(getattr(section, spec.field))
        for i in spec.elements:
            items[i] = new
        new = tuple(items)
    rebuilt = dataclasses.replace(section, **{spec.field: new})
    return dataclasses.replace(config, **{spec.section: rebuilt})


def _snapped_to_bound(value: float, lo: float, hi: float, lo_open: bool, hi_open: bool) -> float:
    """A wire value that is a closed bound rounded to float32 (0.01 arrives as 0.00999999977)
    taken as that bound, so that every closed bound can be set; any other value as it is."""
    if not lo_open and value == float32(lo):
        return lo
    if not hi_open and value == float32(hi):
        return hi
    return value


def check_set(
    config: Config, name: str, value: float, param_type: int, in_flight: bool
) -> Accepted | Refused:
    """Check a PARAM_SET of ``name`` to the wire value ``value`` of ``param_type``.

    Args:
        config: the config in force.
        name: the parameter name as received.
        value: the float32 from the wire.
        param_type: MAV_PARAM_TYPE from the wire.
        in_flight: the vehicle is armed or commanded.
    """
    spec = BY_NAME.get(name)
    if spec is None:
        return Refused(None, f"{name[:16]}: no such parameter")
    if param_type != WIRE_TYPE:
        return Refused(spec, f"{name}: type {param_type}, expected REAL32 (9)")
    if not math.isfinite(value):
        return Refused(spec, f"{name}: {value} refused")
    if spec.integer and not float(value).is_integer():
        return Refused(spec, f"{name}: {_number(value)} is not whole")
    bounds = spec.bounds
    value = _snapped_to_bound(value, bounds.lo, bounds.hi, bounds.lo_open, bounds.hi_open)
    if not bounds.contains(value):
        return Refused(spec, f"{name}: {_number(value)} not in {bounds.describe()}"[:50])
    if in_flight and not spec.in_flight:
        return Refused(spec, f"{name}: not while flying")
    try:
        new = with_value(config, spec, value)
    except ConfigError as err:
        return Refused(spec, f"{name}: {message_of(err)}"[:50])
    return Accepted(spec, value_of(new, spec), new)


@dataclass(frozen=True)
class Overlaid:
    """Stored values laid over a config.

    Attributes:
        config: the config with every usable stored value.
        applied: the values used, by name.
        problems: why the others were skipped.
    """

    config: Config
    applied: Mapping[str, float]
    problems: tuple[str, ...]


def overlay(config: Config, stored: Mapping[str, Any]) -> Overlaid:
    """``config`` with the stored parameter values over it (each checked as a ground set).

    Values that a section's cross-field rule refuses only in the order stored (M before a
    larger N) are tried again after the others, until a pass applies nothing more.
    """
    applied: dict[str, float] = {}
    problems: list[str] = []
    pending: dict[str, float] = {}
    for name, raw in stored.items():
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            problems.append(f"{name}: stored value {raw!r} is not a number")
        else:
            pending[name] = float(raw)
    refused: dict[str, str] = {}
    while pending:
        refused = {}
        for name, value in pending.items():
            outcome = check_set(config, name, value, WIRE_TYPE, in_flight=False)
            if isinstance(outcome, Refused):
                refused[name] = outcome.reason
                continue
            config = outcome.config
            applied[name] = outcome.value
        if len(refused) == len(pending):
            break
        pending = {name: pending[name] for name in refused}
    problems.extend(refused.values())
    return Overlaid(config, applied, tuple(problems))


__all__ = [
    "WIRE_TYPE",
    "Accepted",
    "Overlaid",
    "Refused",
    "check_set",
    "float32",
    "overlay",
    "value_of",
    "with_value",
]
