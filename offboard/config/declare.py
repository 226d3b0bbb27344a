"""Declared configuration: range metadata on dataclass fields, one validator, one parser.

Pure (no file, clock or OS access), shared by the flight schema (:mod:`offboard.config.schema`)
and the emulator's (:mod:`sim.config`).

* A field declares its physical range with ``field(default=..., metadata=bounds(lo, hi,
  unit))``; the bounds apply to a number, to every element of a tuple (nested tuples too)
  and are skipped for ``None``. A section derives from :class:`Section`, whose
  ``__post_init__`` runs :func:`check_fields` and then the section's own small cross-field
  rules (:meth:`Section.check`), so a config built in code is validated like a loaded file.
* :func:`parse` turns a plain mapping (parsed YAML) into the dataclass: it walks the type
  hints, refuses unknown keys, YAML booleans for numbers, non-finite floats and wrong
  types, and checks a union against every member type. Errors are :class:`ConfigError`
  naming the source and the dotted key; nothing is built unless everything is valid.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

from offboard.errors import ConfigError

T = TypeVar("T")

BOUNDS_KEY = "bounds"
"""Key of the :class:`Bounds` in a dataclass field's metadata."""


@dataclass(frozen=True)
class Bounds:
    """The allowed range of a numeric field (or of each element of a tuple field).

    Attributes:
        lo, hi: the limits, in ``unit``.
        unit: the physical unit of the value (``""`` for a pure number).
        lo_open, hi_open: the limit itself is excluded.
    """

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False

    def contains(self, value: float) -> bool:
        """Whether ``value`` is finite and within the range."""
        if not math.isfinite(value):
            return False
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return above and below

    def describe(self) -> str:
        """The range as text, e.g. ``(0, 1000] kg``."""
        lo, hi = _number(self.lo), _number(self.hi)
        text = f"{'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"
        return f"{text} {self.unit}" if self.unit else text


def _number(value: float) -> str:
    """``value`` for a message: integers in full, others in %g (1e-06, 0.025)."""
    if float(value).is_integer() and abs(value) < 1e15:
        return str(int(value))
    return f"{value:g}"


def bounds(
    lo: float, hi: float, unit: str = "", *, lo_open: bool = False, hi_open: bool = False
) -> dict[str, Bounds]:
    """Field metadata declaring the range ``lo..hi`` (in ``unit``) of a numeric field."""
    return {BOUNDS_KEY: Bounds(lo, hi, unit, lo_open, hi_open)}


def positive(hi: float, unit: str = "") -> dict[str, Bounds]:
    """Field metadata declaring the range ``(0, hi]``."""
    return bounds(0.0, hi, unit, lo_open=True)


def field_bounds(cls: type[Any], name: str) -> Bounds | None:
    """The :class:`Bounds` declared on field ``name`` of dataclass ``cls`` (None: none)."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            found = f.metadata.get(BOUNDS_KEY)
            return found if isinstance(found, Bounds) else None
    return None


_DECLARED: dict[type[Any], tuple[tuple[str, Bounds], ...]] = {}
_HINTS: dict[type[Any], dict[str, Any]] = {}


def _declared(cls: type[Any]) -> tuple[tuple[str, Bounds], ...]:
    """The fields of dataclass ``cls`` that declare :class:`Bounds`, with them (cached)."""
    found = _DECLARED.get(cls)
    if found is None:
        found = _DECLARED[cls] = tuple(
            (f.name, f.metadata[BOUNDS_KEY])
            for f in dataclasses.fields(cls)
            if isinstance(f.metadata.get(BOUNDS_KEY), Bounds)
        )
    return found


def _hints(cls: type[Any]) -> dict[str, Any]:
    """The resolved type hints of dataclass ``cls`` (cached: resolving them is slow)."""
    found = _HINTS.get(cls)
    if found is None:
        found = _HINTS[cls] = get_type_hints(cls)
    return found


def _leaves(value: Any, where: str = "") -> list[tuple[str, Any]]:
    """The numbers of ``value`` with their positions (``[1][3]``), tuples flattened."""
    if isinstance(value, tuple | list):
        out: list[tuple[str, Any]] = []
        for i, item in enumerate(value):
            out.extend(_leaves(item, f"{where}[{i}]"))
        return out
    return [(where, value)]


def check_fields(section: Any) -> None:
    """Check every field of the dataclass instance ``section`` against its declared bounds.

    Raises:
        ConfigError: on the field's name, giving the allowed range, its unit and the value.
    """
    for name, declared in _declared(type(section)):
        for where, value in _leaves(getattr(section, name)):
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{where} expected a number, got {value!r}".strip(), key=name)
            if not declared.contains(value):
                element = f"element {where}: " if where else ""
                if declared.lo == 0.0 and declared.lo_open:
                    rule = f"must be positive, in {declared.describe()}"
                else:
                    rule = f"must be in {declared.describe()}"
                raise ConfigError(f"{element}{rule}, got {value!r}", key=name)


class Section:
    """Base of a declared config section (a frozen dataclass).

    ``__post_init__`` checks the declared field bounds, then :meth:`check`.
    """

    def __post_init__(self) -> None:
        check_fields(self)
        self.check()

    def check(self) -> None:
        """The section's cross-field rules; raise :class:`ConfigError` on a field name."""


def require(condition: bool, key: str, message: str) -> None:
    """Raise a :class:`ConfigError` on ``key`` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(message, key=key)


def message_of(err: ConfigError) -> str:
    """The message of ``err`` without its ``path, key '...'`` prefix."""
    where = ", ".join(p for p in (err.path, f"key '{err.key}'" if err.key else None) if p)
    text = str(err)
    return text[len(where) + 2 :] if where and text.startswith(where + ": ") else text


def _join(prefix: str, name: str) -> str:
    if not prefix:
        return name
    return f"{prefix}{name}" if name.startswith("[") else f"{prefix}.{name}"


def _type_name(tp: Any) -> str:
    if get_origin(tp) is tuple:
        return "list"
    if dataclasses.is_dataclass(tp):
        return "mapping"
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, key: str) -> Any:
    """Convert a parsed YAML value to the annotated type ``tp`` or raise on ``key``."""
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _build(tp, value, key)
    if origin is Literal:
        if value not in get_args(tp) or isinstance(value, bool) != any(
            isinstance(a, bool) for a in get_args(tp)
        ):
            allowed = ", ".join(repr(a) for a in get_args(tp))
            raise ConfigError(f"{value!r} is not one of {allowed}", key=key)
        return value
    if origin in (Union, types.UnionType):
        return _convert_union(get_args(tp), value, key)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"expected a list, got {type(value).__name__}", key=key)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"expected {len(args)} values, got {len(value)}", key=key)
        return tuple(
            _convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"expected true or false, got {value!r}", key=key)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"expected an integer, got {value!r}", key=key)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"expected a number, got {value!r}", key=key)
        if not math.isfinite(value):
            raise ConfigError(f"expected a finite number, got {value!r}", key=key)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"expected a string, got {value!r}", key=key)
        return value
    raise ConfigError(f"unsupported type {_type_name(tp)}", key=key)


def _convert_union(args: tuple[Any, ...], value: Any, key: str) -> Any:
    """``value`` as the first member of the union ``args`` that accepts it."""
    if value is None and type(None) in args:
        return None
    members = [a for a in args if a is not type(None)]
    errors: list[ConfigError] = []
    for member in members:
        try:
            return _convert(member, value, key)
        except ConfigError as err:
            errors.append(err)
    if len(errors) == 1:
        raise errors[0]
    names = [_type_name(m) for m in members] + (["null"] if type(None) in args else [])
    details = "; ".join(message_of(e) for e in errors)
    raise ConfigError(f"expected one of {', '.join(names)} ({details})", key=key)


def _build(cls: type[T], data: Any, prefix: str) -> T:
    """Build the dataclass ``cls`` from a mapping, refusing unknown keys."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"expected a mapping, got {type(data).__name__}", key=prefix or None)
    hints = _hints(cls)
    names = hints.keys() & {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    bad = [k for k in data if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"keys must be strings, got {bad[0]!r}", key=prefix or None)
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(
            f"unknown key (known: {', '.join(sorted(names))})", key=_join(prefix, unknown[0])
        )
    kwargs = {
        name: _convert(hints[name], value, _join(prefix, name)) for name, value in data.items()
    }
    try:
        return cls(**kwargs)
    except ConfigError as err:
        key = _join(prefix, err.key) if err.key else (prefix or None)
        raise ConfigError(message_of(err), key=key) from None
    except TypeError as err:
        raise ConfigError(str(err), key=prefix or None) from err


def parse(cls: type[T], data: Any, source: str | None = None) -> T:
    """Validate a parsed mapping (e.g. ``yaml.safe_load`` output) into the dataclass ``cls``.

    Args:
        cls: a dataclass whose fields are numbers, strings, booleans, Literals, tuples,
            unions (``X | None``) and nested dataclasses.
        data: the mapping; missing keys take the field defaults.
        source: the file the mapping came from, named in errors.

    Raises:
        ConfigError: naming ``source`` and the dotted key of the first bad value.
    """
    try:
        return _build(cls, data, "")
    except ConfigError as err:
        raise ConfigError(message_of(err), path=source, key=err.key) from None


__all__ = [
    "BOUNDS_KEY",
    "Bounds",
    "Section",
    "bounds",
    "check_fields",
    "field_bounds",
    "message_of",
    "parse",
    "positive",
    "require",
]
