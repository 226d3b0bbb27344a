"""An emulated autopilot's parameter table and its side of the parameter protocol.

* PARAM_REQUEST_READ by name (``index`` -1) or by index: one PARAM_VALUE; an unknown name or
  index gets no answer (as on the real firmwares);
* PARAM_REQUEST_LIST: every parameter, in table order;
* PARAM_SET: the new value's PARAM_VALUE; a refused value (out of range, not an integer for
  an integer type, an undecodable float) leaves the parameter as it was and echoes it.

Integers travel bytewise (PX4) or cast (ArduPilot), per :mod:`offboard.mavlink.params`.
Pure: no socket, no clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from offboard.errors import ConfigError, MessageError
from offboard.mavlink.messages import ParamSet, ParamValue, Peer
from offboard.mavlink.messages.param import MAV_PARAM_TYPE_REAL32
from offboard.mavlink.params import ParamEncoding, decode_param_value, encode_param_value

UNKNOWN_INDEX = 65535
"""PARAM_VALUE.param_index when not known (not used: every value here has an index)."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, type, default and accepted values.

    Attributes:
        name: the firmware-like name (at most 16 characters).
        param_type: MAV_PARAM_TYPE.
        default: the value at boot.
        lo, hi: accepted range (inclusive).
        choices: for an enumeration, the accepted values (``()``: any in range).
        doc: what it means here, with its unit.
    """

    name: str
    param_type: int
    default: float
    lo: float
    hi: float
    choices: tuple[float, ...] = ()
    doc: str = ""

    def accepts(self, value: float) -> bool:
        """Whether ``value`` is a legal value of this parameter."""
        if not math.isfinite(value) or not self.lo <= value <= self.hi:
            return False
        if self.param_type != MAV_PARAM_TYPE_REAL32 and not float(value).is_integer():
            return False
        return not self.choices or value in self.choices


def parse_assignments(texts: Iterable[str]) -> dict[str, float]:
    """``NAME=VALUE`` strings as a mapping (later ones win).

    Raises:
        ConfigError: a text without ``=`` or with a value that is not a number (naming it).
    """
    out: dict[str, float] = {}
    for text in texts:
        name, sep, value = text.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ConfigError(f"expected NAME=VALUE, got {text!r}", key="params")
        try:
            out[name] = float(value)
        except ValueError:
            raise ConfigError(f"{name}: {value.strip()!r} is not a number", key="params") from None
    return out


class ParamTable:
    """The parameters of one emulated autopilot.

    Args:
        specs: the parameters, in the order PARAM_REQUEST_LIST sends them.
        encoding: how integers sit in the wire's float32.
        initial: values to start with instead of the defaults (``--param NAME=VALUE``).
        on_change: called with (name, value) whenever a value changes (a PARAM_SET, and once
            per parameter at construction), so the autopilot can apply it.

    Raises:
        ConfigError: an initial value names an unknown parameter or is not a legal value.
    """

    def __init__(
        self,
        specs: Iterable[ParamSpec],
        encoding: ParamEncoding,
        initial: Mapping[str, float] | None = None,
        on_change: Callable[[str, float], None] | None = None,
    ):
        self.specs = tuple(specs)
        self.encoding = encoding
        self._index = {spec.name: i for i, spec in enumerate(self.specs)}
        self._values = {spec.name: float(spec.default) for spec in self.specs}
        self._on_change = on_change
        for name, value in (initial or {}).items():
            spec = self.spec(name)
            if spec is None:
                known = ", ".join(self._index) or "none"
                raise ConfigError(f"unknown parameter {name!r} (known: {known})", key="params")
            if not spec.accepts(value):
                raise ConfigError(f"{name}: {value:g} is not a legal value", key="params")
            self._values[name] = float(value)
        if on_change is not None:
            for name, value in self._values.items():
                on_change(name, value)

    def __len__(self) -> int:
        return len(self.specs)

    def spec(self, name: str) -> ParamSpec | None:
        """The parameter called ``name``, or ``None``."""
        index = self._index.get(name)
        return None if index is None else self.specs[index]

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def set(self, name: str, value: float) -> bool:
        """Set a parameter; False (and unchanged) when unknown or not a legal value."""
        spec = self.spec(name)
        if spec is None or not spec.accepts(value):
            return False
        if self._values[name] != value:
            self._values[name] = float(value)
            if self._on_change is not None:
                self._on_change(name, float(value))
        return True

    def value_message(self, source: Peer, name: str) -> ParamValue:
        """The PARAM_VALUE of a known parameter."""
        index = self._index[name]
        spec = self.specs[index]
        wire = encode_param_value(self._values[name], spec.param_type, self.encoding)
        return ParamValue(source, name, wire, spec.param_type, len(self.specs), index)

    def read(self, source: Peer, name: str, index: int) -> list[ParamValue]:
        """PARAM_REQUEST_READ: by name when ``index`` is -1, else by index; [] if unknown."""
        if index >= 0:
            if index >= len(self.specs):
                return []
            return [self.value_message(source, self.specs[index].name)]
        if name not in self._index:
            return []
        return [self.value_message(source, name)]

    def list_all(self, source: Peer) -> list[ParamValue]:
        """PARAM_REQUEST_LIST: every parameter."""
        return [self.value_message(source, spec.name) for spec in self.specs]

    def write(self, source: Peer, request: ParamSet) -> list[ParamValue]:
        """PARAM_SET: the parameter's PARAM_VALUE after the write (the old one if refused);
        [] for an unknown name."""
        spec = self.spec(request.param_id)
        if spec is None:
            return []
        try:
            value = decode_param_value(request.value, spec.param_type, self.encoding)
        except MessageError:
            value = math.nan
        self.set(spec.name, value)
        return [self.value_message(source, spec.name)]


__all__ = ["ParamSpec", "ParamTable", "parse_assignments"]
