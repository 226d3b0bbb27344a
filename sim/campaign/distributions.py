"""The distributions a campaign spec draws its parameters from (pure).

A parameter is a constant, or one of (YAML):

* ``{uniform: [lo, hi]}``: uniform on [lo, hi);
* ``{normal: [mean, std]}``: Gaussian (``std >= 0``);
* ``{log_uniform: [lo, hi]}``: ``exp`` of a uniform on [ln lo, ln hi) (0 < lo <= hi);
* ``{choice: [v1, v2, ...]}``: one of the values, equally likely;
* ``{grid: [v1, v2, ...]}`` or ``{grid: {from: a, to: b, count: n}}``: not drawn: the
  campaign flies every combination of the grid parameters' values in turn (a survival map
  over two of them is a two-parameter grid).

Every draw takes exactly one value from the generator, whatever the kind (a grid or a
constant takes none), so adding a flight never changes another flight's draws.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from offboard.errors import ConfigError

KINDS = ("constant", "uniform", "normal", "log_uniform", "choice", "grid")
MAX_GRID_VALUES = 10_000


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution.

    Attributes:
        kind: one of :data:`KINDS`.
        values: ``(value,)`` for a constant, ``(lo, hi)`` for uniform and log-uniform,
            ``(mean, std)`` for normal, the values for choice and grid.
    """

    kind: str
    values: tuple[float, ...]

    @property
    def is_grid(self) -> bool:
        """Whether the values are flown in turn rather than drawn."""
        return self.kind == "grid"

    @property
    def low(self) -> float:
        """The smallest value this distribution can give (-inf for a normal)."""
        if self.kind == "normal":
            return -math.inf if self.values[1] > 0 else self.values[0]
        return min(self.values)

    @property
    def high(self) -> float:
        """The largest value this distribution can give (inf for a normal)."""
        if self.kind == "normal":
            return math.inf if self.values[1] > 0 else self.values[0]
        return max(self.values)

    def draw(self, rng: np.random.Generator) -> float:
        """One value (a grid or a constant draws nothing and returns its first value)."""
        kind, v = self.kind, self.values
        if kind == "uniform":
            return float(rng.uniform(v[0], v[1]))
        if kind == "normal":
            return float(rng.normal(v[0], v[1]))
        if kind == "log_uniform":
            return float(math.exp(rng.uniform(math.log(v[0]), math.log(v[1]))))
        if kind == "choice":
            return float(v[int(rng.integers(len(v)))])
        return float(v[0])


def _number(value: Any, key: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"must be a finite number, got {value!r}", path=source, key=key)
    return float(value)


def _numbers(value: Any, key: str, source: str, count: int | None = None) -> tuple[float, ...]:
    if not isinstance(value, list) or not value:
        raise ConfigError(
            f"must be a non-empty list of numbers, got {value!r}", path=source, key=key
        )
    if count is not None and len(value) != count:
        raise ConfigError(f"must have {count} numbers, got {len(value)}", path=source, key=key)
    return tuple(_number(v, f"{key}[{i}]", source) for i, v in enumerate(value))


def _grid(value: Any, key: str, source: str) -> tuple[float, ...]:
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - {"from", "to", "count"})
        if unknown:
            raise ConfigError("unknown key", path=source, key=f"{key}.{unknown[0]}")
        if set(value) != {"from", "to", "count"}:
            raise ConfigError("needs from, to and count", path=source, key=key)
        count = value["count"]
        if (
            isinstance(count, bool)
            or not isinstance(count, int)
            or not 1 <= count <= MAX_GRID_VALUES
        ):
            raise ConfigError(
                f"must be an integer in [1, {MAX_GRID_VALUES}], got {count!r}",
                path=source, key=f"{key}.count",
            )  # fmt: skip
        lo = _number(value["from"], f"{key}.from", source)
        hi = _number(value["to"], f"{key}.to", source)
        return tuple(float(v) for v in np.linspace(lo, hi, count))
    values = _numbers(value, key, source)
    if len(values) > MAX_GRID_VALUES:
        raise ConfigError(f"at most {MAX_GRID_VALUES} values", path=source, key=key)
    return values


def parse_distribution(value: Any, key: str, source: str) -> Distribution:
    """A distribution from its YAML form (see the module doc).

    Raises:
        ConfigError: naming ``key`` (the dotted key of the parameter) and ``source``.
    """
    if not isinstance(value, Mapping):
        return Distribution("constant", (_number(value, key, source),))
    if len(value) != 1:
        raise ConfigError(
            f"must be a number or one of {{{', '.join(KINDS[1:])}: ...}}, got {dict(value)!r}",
            path=source, key=key,
        )  # fmt: skip
    kind, arg = next(iter(value.items()))
    where = f"{key}.{kind}"
    if kind in ("uniform", "log_uniform"):
        lo, hi = _numbers(arg, where, source, 2)
        if hi < lo or (kind == "log_uniform" and lo <= 0.0):
            need = "0 < lo <= hi" if kind == "log_uniform" else "lo <= hi"
            raise ConfigError(f"needs [lo, hi] with {need}, got {arg!r}", path=source, key=where)
        return Distribution(kind, (lo, hi))
    if kind == "normal":
        mean, std = _numbers(arg, where, source, 2)
        if std < 0.0:
            raise ConfigError(f"std must be >= 0, got {std}", path=source, key=where)
        return Distribution(kind, (mean, std))
    if kind == "choice":
        return Distribution(kind, _numbers(arg, where, source))
    if kind == "grid":
        return Distribution(kind, _grid(arg, where, source))
    raise ConfigError(
        f"unknown distribution (one of {', '.join(KINDS[1:])})", path=source, key=where
    )


__all__ = ["KINDS", "Distribution", "parse_distribution"]
