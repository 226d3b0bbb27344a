"""A Monte Carlo campaign spec: YAML loaded into frozen, validated dataclasses (pure but for
reading the file and the config files it names).

A campaign flies ``samples`` perturbed vehicles; each sample is flown on every reference by
every controller, so it has ``samples x references x controllers`` flights, numbered
``index = (sample * n_references + reference) * n_controllers + controller``. A sample's
parameter values are drawn from ``numpy.random.default_rng([seed, sample])`` in the order of
:data:`PARAMETERS` (one draw per random parameter), then its gust and noise seeds; grid
parameters are not drawn: sample ``s`` takes grid cell ``s mod cells`` (the last grid
parameter varies fastest). Each flight is therefore a pure function of (spec, index), however
the campaign is split into chunks or spread over workers.

Errors are :class:`~offboard.errors.ConfigError` naming the file and the dotted key, like the
configuration's; unknown keys are refused. The YAML form::

    name: example
    seed: 1
    samples: 100
    duration_s: 40          # each flight, s
    rms_after_s: 10         # tracking RMS over t >= this, s
    survival_tilt_deg: 60   # lost past this roll or pitch
    references: [{step: {axis: x, size_m: 10}}, {helix: {}}, {mission: {file: m.yaml}}]
    controllers:
      - {name: flight, profile: flight}
      - {name: paper, profile: paper}
      - {name: pid, controller: pid}
      - {name: flight-truth, profile: flight, estimates: truth}
    parameters:
      input_delay_s: {uniform: [0, 0.06]}
      mass_scale: {normal: [1.0, 0.1]}
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from offboard.config import Config, load_config, profile_config
from offboard.errors import ConfigError
from sim.campaign.distributions import Distribution, parse_distribution


@dataclass(frozen=True)
class Parameter:
    """A plant perturbation a campaign can vary.

    Attributes:
        name: the key under ``parameters``.
        description: what it is, with its unit and frame.
        default: its value when the spec does not set it (NaN: the configured vehicle's).
        low, high: the range a spec may use.
        integer: a seed (constant integers only; drawn per sample when not set).
    """

    name: str
    description: str
    default: float
    low: float
    high: float
    integer: bool = False


def _p(name: str, description: str, default: float, low: float, high: float) -> Parameter:
    return Parameter(name, description, default, low, high)


PARAMETERS: tuple[Parameter, ...] = (
    _p("input_delay_s", "true actuator (input) delay, s", 0.0, 0.0, 0.5),
    _p("motor_time_constant_s", "true first-order motor time constant, s", 0.0, 0.0, 0.5),
    _p("mass_scale", "true mass / configured mass", 1.0, 0.2, 5.0),
    _p("inertia_scale", "true inertias / configured inertias", 1.0, 0.2, 5.0),
    _p("thrust_scale", "true thrust coefficient b / configured", 1.0, 0.2, 5.0),
    _p("drag_scale", "true rotor drag coefficient d / configured", 1.0, 0.2, 5.0),
    *(
        _p(f"motor{i}_max_rpm", f"true upper limit of motor {i}, RPM", math.nan, 300.0, 30000.0)
        for i in (1, 2, 3, 4)
    ),
    _p("wind_x_m_s", "steady wind along x (world NWU: north), m/s", 0.0, -40.0, 40.0),
    _p("wind_y_m_s", "steady wind along y (world NWU: west), m/s", 0.0, -40.0, 40.0),
    _p("wind_z_m_s", "steady wind along z (world NWU: up), m/s", 0.0, -20.0, 20.0),
    _p("gust_std_m_s", "gust standard deviation per axis, m/s", 0.0, 0.0, 20.0),
    _p("gust_time_constant_s", "gust correlation time, s", 2.0, 0.05, 60.0),
    _p("wind_drag_n_s_m", "linear drag coefficient of the wind force, N s/m", 0.3, 0.0, 10.0),
    _p(
        "noise_scale",
        "sensor noise as a factor on the emulator's default (0: none)",
        0.0,
        0.0,
        20.0,
    ),
    _p("roll_deg", "roll at t = 0, deg", 0.0, -80.0, 80.0),
    _p("pitch_deg", "pitch at t = 0, deg", 0.0, -80.0, 80.0),
    _p("yaw_deg", "yaw at t = 0, deg", 0.0, -180.0, 180.0),
    _p("x_offset_m", "start position offset along x (world NWU), m", 0.0, -50.0, 50.0),
    _p("y_offset_m", "start position offset along y (world NWU), m", 0.0, -50.0, 50.0),
    _p("z_offset_m", "start position offset along z (world NWU), m", 0.0, -50.0, 50.0),
    Parameter("gust_seed", "seed of the gust generator", math.nan, 0, 2**31 - 1, integer=True),
    Parameter("noise_seed", "seed of the sensor noise", math.nan, 0, 2**31 - 1, integer=True),
)
"""Every parameter a spec may set, in draw order."""
PARAMETER_NAMES = tuple(p.name for p in PARAMETERS)
_BY_NAME = {p.name: p for p in PARAMETERS}

CONTROLLER_KINDS = ("mpc", "pid", "backstepping")
ESTIMATES = ("config", "truth")
STEP_AXES = {"x": 0, "y": 1, "z": 2}
MAX_SAMPLES = 10_000_000
DEFAULT_CHUNK_FLIGHTS = 500
"""Flights per chunk by default: the batched plant and MPC cost per flight falls with the
batch up to about this (about 0.9 MB of controller per flight: 0.5 GB per worker)."""


@dataclass(frozen=True)
class ReferenceSpec:
    """A reference every sample is flown on.

    Attributes:
        name: label in the results (``step``, ``helix``, ``mission:square`` by default).
        kind: ``step``, ``helix`` or ``mission``.
        axis: step: the stepped output (``x``, ``y`` or ``z``).
        size_m: step: its size, m.
        at_s: step: when it happens, s.
        altitude_m: step and mission: the hover altitude the flight starts at, m.
        radius_m, omega_rad_s, climb_rate_m_s: helix: as ``offboard.core.reference.Helix``
            (centred on the origin, starting at (R, 0, 0)).
        mission_file: mission: the mission file (our YAML or QGC WPL 110, local NED).
    """

    name: str
    kind: str
    axis: str = "x"
    size_m: float = 10.0
    at_s: float = 0.0
    altitude_m: float = 10.0
    radius_m: float = 2.0
    omega_rad_s: float = 0.2
    climb_rate_m_s: float = 0.2
    mission_file: str = ""


@dataclass(frozen=True)
class ControllerSpec:
    """A controller the campaign compares.

    Attributes:
        name: label in the results.
        config: the configuration it flies (``config.controller`` selects the law).
        estimates: ``config``: the MPC keeps the delay and lag estimates of its config;
            ``truth``: they are set to ``estimate_factor`` x each flight's true input delay
            and motor time constant (what identification gives; one controller build per
            flight, so slower).
        estimate_factor: see ``estimates``.
    """

    name: str
    config: Config
    estimates: str = "config"
    estimate_factor: float = 1.0


@dataclass(frozen=True)
class CampaignSpec:
    """A whole campaign (see the module doc).

    Attributes:
        name: the campaign's name.
        seed: the seed every sample's draws derive from.
        samples: perturbed vehicles; each flies every reference with every controller.
        duration_s: length of each flight, s.
        rms_after_s: the tracking RMS is taken over t >= this, s.
        survival_tilt_deg: a flight is lost once roll or pitch exceed this, deg.
        lost_altitude_error_m: ... or once it is this far from the reference altitude, m.
        chunk_flights: flights flown together (one batched plant) per task.
        references: the references.
        controllers: the controllers.
        parameters: the distribution of each parameter the spec sets, in
            :data:`PARAMETERS` order.
        fingerprint: a hash of everything above (a results directory belongs to one spec).
    """

    name: str
    seed: int
    samples: int
    duration_s: float
    rms_after_s: float
    survival_tilt_deg: float
    lost_altitude_error_m: float
    chunk_flights: int
    references: tuple[ReferenceSpec, ...]
    controllers: tuple[ControllerSpec, ...]
    parameters: tuple[tuple[str, Distribution], ...]
    fingerprint: str = ""

    @property
    def flights(self) -> int:
        """Number of flights."""
        return self.samples * len(self.references) * len(self.controllers)

    @property
    def period_s(self) -> float:
        """The control period, s (the same for every controller)."""
        return self.controllers[0].config.mpc.period_s

    @property
    def ticks(self) -> int:
        """Control ticks per flight."""
        return round(self.duration_s / self.period_s)

    def distribution(self, name: str) -> Distribution | None:
        """The distribution of parameter ``name``, or None when the spec does not set it."""
        return dict(self.parameters).get(name)

    @property
    def grid(self) -> tuple[tuple[str, Distribution], ...]:
        """The grid parameters, in draw order."""
        return tuple((n, d) for n, d in self.parameters if d.is_grid)

    @property
    def varied(self) -> tuple[str, ...]:
        """The parameters that take more than one value."""
        return tuple(n for n, d in self.parameters if d.low != d.high)

    def locate(self, index: int) -> tuple[int, int, int]:
        """(sample, reference index, controller index) of flight ``index``."""
        n_ref, n_ctrl = len(self.references), len(self.controllers)
        return index // (n_ref * n_ctrl), (index // n_ctrl) % n_ref, index % n_ctrl

    def sample_values(self, sample: int) -> dict[str, float]:
        """Every parameter's value for ``sample`` (defaults where the spec sets none)."""
        rng = np.random.default_rng([self.seed, sample])
        values: dict[str, float] = {}
        cell = sample
        grid = self.grid
        digits: dict[str, float] = {}
        for name, axis in reversed(grid):
            count = len(axis.values)
            digits[name] = axis.values[cell % count]
            cell //= count
        for p in PARAMETERS:
            dist = self.distribution(p.name)
            if dist is None:
                values[p.name] = p.default
            elif dist.is_grid:
                values[p.name] = digits[p.name]
            else:
                values[p.name] = min(max(dist.draw(rng), p.low), p.high)
        for seed_name in ("gust_seed", "noise_seed"):
            drawn = float(rng.integers(2**31 - 1))
            if self.distribution(seed_name) is None:
                values[seed_name] = drawn
        return values


def _fail(message: str, source: str, key: str) -> ConfigError:
    return ConfigError(message, path=source, key=key)


def _mapping(value: Any, key: str, source: str, allowed: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(f"must be a mapping, got {type(value).__name__}", source, key)
    for k in value:
        if k not in allowed:
            raise _fail(
                f"unknown key (allowed: {', '.join(allowed)})",
                source,
                f"{key}.{k}" if key else str(k),
            )
    return value


def _num(
    m: Mapping[str, Any], k: str, key: str, source: str, default: float, lo: float, hi: float
) -> float:
    v = m.get(k, default)
    where = f"{key}.{k}" if key else k
    if isinstance(v, bool) or not isinstance(v, int | float) or not (lo <= v <= hi):
        raise _fail(f"must be a number in [{lo:g}, {hi:g}], got {v!r}", source, where)
    return float(v)


def _int(m: Mapping[str, Any], k: str, source: str, default: int | None, lo: int, hi: int) -> int:
    v = m.get(k, default)
    if isinstance(v, bool) or not isinstance(v, int) or not (lo <= v <= hi):
        raise _fail(f"must be an integer in [{lo}, {hi}], got {v!r}", source, k)
    return v


def _text(
    m: Mapping[str, Any], k: str, key: str, source: str, default: str, choices: tuple[str, ...] = ()
) -> str:
    v = m.get(k, default)
    where = f"{key}.{k}"
    if not isinstance(v, str) or not v or (choices and v not in choices):
        need = f"one of {', '.join(choices)}" if choices else "a non-empty string"
        raise _fail(f"must be {need}, got {v!r}", source, where)
    return v


_REF_KEYS = {
    "step": ("name", "axis", "size_m", "at_s", "altitude_m"),
    "helix": ("name", "radius_m", "omega_rad_s", "climb_rate_m_s"),
    "mission": ("name", "file", "altitude_m"),
}


def _reference(value: Any, key: str, source: str, base_dir: Path) -> ReferenceSpec:
    m = _mapping(value, key, source, tuple(_REF_KEYS))
    if len(m) != 1:
        raise _fail(f"must have exactly one of {', '.join(_REF_KEYS)}", source, key)
    kind, body = next(iter(m.items()))
    where = f"{key}.{kind}"
    b = _mapping(body if body is not None else {}, where, source, _REF_KEYS[kind])
    if kind == "step":
        axis = _text(b, "axis", where, source, "x", tuple(STEP_AXES))
        return ReferenceSpec(
            name=_text(b, "name", where, source, "step"),
            kind=kind,
            axis=axis,
            size_m=_num(b, "size_m", where, source, 10.0, -100.0, 100.0),
            at_s=_num(b, "at_s", where, source, 0.0, 0.0, 3600.0),
            altitude_m=_num(b, "altitude_m", where, source, 10.0, 0.5, 500.0),
        )
    if kind == "helix":
        return ReferenceSpec(
            name=_text(b, "name", where, source, "helix"),
            kind=kind,
            radius_m=_num(b, "radius_m", where, source, 2.0, 0.0, 100.0),
            omega_rad_s=_num(b, "omega_rad_s", where, source, 0.2, -5.0, 5.0),
            climb_rate_m_s=_num(b, "climb_rate_m_s", where, source, 0.2, -10.0, 10.0),
        )
    file = _text(b, "file", where, source, "")
    path = (base_dir / file).resolve()
    if not path.is_file():
        raise _fail(f"no mission file {path}", source, f"{where}.file")
    return ReferenceSpec(
        name=_text(b, "name", where, source, f"mission:{path.stem}"),
        kind=kind,
        altitude_m=_num(b, "altitude_m", where, source, 10.0, 0.5, 500.0),
        mission_file=str(path),
    )


_CONTROLLER_KEYS = ("name", "profile", "config", "controller", "estimates", "estimate_factor")


def _controller(value: Any, key: str, source: str, base_dir: Path) -> ControllerSpec:
    m = _mapping(value, key, source, _CONTROLLER_KEYS)
    name = _text(m, "name", key, source, "")
    if "config" in m and "profile" in m:
        raise _fail("set profile or config, not both", source, f"{key}.config")
    if "config" in m:
        path = (base_dir / _text(m, "config", key, source, "")).resolve()
        try:
            base = load_config(path)
        except FileNotFoundError as err:
            raise _fail(f"no config file {path}", source, f"{key}.config") from err
    else:
        base = profile_config(_text(m, "profile", key, source, "flight", ("flight", "paper")))
    kind = _text(m, "controller", key, source, "mpc", CONTROLLER_KINDS)
    estimates = _text(m, "estimates", key, source, "config", ESTIMATES)
    factor = _num(m, "estimate_factor", key, source, 1.0, 0.0, 5.0)
    if estimates == "truth" and kind != "mpc":
        raise _fail("estimates: truth needs controller: mpc", source, f"{key}.estimates")
    return ControllerSpec(name, base.replace(controller=kind), estimates, factor)


_TOP_KEYS = (
    "name", "seed", "samples", "duration_s", "rms_after_s", "survival_tilt_deg",
    "lost_altitude_error_m", "chunk_flights", "references", "controllers", "parameters",
)  # fmt: skip


def _list(m: Mapping[str, Any], k: str, source: str) -> list[Any]:
    v = m.get(k)
    if not isinstance(v, list) or not v:
        raise _fail("must be a non-empty list", source, k)
    return v


def _parameters(value: Any, source: str) -> tuple[tuple[str, Distribution], ...]:
    m = _mapping(value if value is not None else {}, "parameters", source, PARAMETER_NAMES)
    out = []
    for p in PARAMETERS:
        if p.name not in m:
            continue
        key = f"parameters.{p.name}"
        if p.integer:
            v = m[p.name]
            if isinstance(v, bool) or not isinstance(v, int) or not p.low <= v <= p.high:
                raise _fail(f"must be a constant integer in [0, {p.high:g}]", source, key)
            out.append((p.name, Distribution("constant", (float(v),))))
            continue
        dist = parse_distribution(m[p.name], key, source)
        if dist.kind != "normal" and (dist.low < p.low or dist.high > p.high):
            raise _fail(
                f"{p.description}: values must lie in [{p.low:g}, {p.high:g}], got "
                f"[{dist.low:g}, {dist.high:g}]",
                source, key,
            )  # fmt: skip
        out.append((p.name, dist))
    grids = [n for n, d in out if d.is_grid]
    cells = math.prod(len(d.values) for _, d in out if d.is_grid)
    if cells > MAX_SAMPLES:
        raise _fail(
            f"the grids {grids} make {cells} cells, over {MAX_SAMPLES}", source, "parameters"
        )
    return tuple(out)


def _fingerprint(raw: Mapping[str, Any], base_dir: Path) -> str:
    """sha256 of the spec's canonical JSON and of the files it names."""
    digest = hashlib.sha256(json.dumps(raw, sort_keys=True, default=str).encode())
    for text in json.dumps(raw, sort_keys=True, default=str).split('"'):
        candidate = base_dir / text
        if text.endswith((".yaml", ".yml", ".waypoints")) and candidate.is_file():
            digest.update(candidate.read_bytes())
    return digest.hexdigest()[:16]


def spec_from_mapping(
    raw: Any, source: str = "<spec>", base_dir: Path | None = None
) -> CampaignSpec:
    """Build and validate a spec from its parsed YAML (files relative to ``base_dir``).

    Raises:
        ConfigError: a key is unknown or a value invalid (the key is named).
    """
    base = base_dir if base_dir is not None else Path.cwd()
    m = _mapping(raw, "", source, _TOP_KEYS)
    references = tuple(
        _reference(r, f"references[{i}]", source, base)
        for i, r in enumerate(_list(m, "references", source))
    )
    controllers = tuple(
        _controller(c, f"controllers[{i}]", source, base)
        for i, c in enumerate(_list(m, "controllers", source))
    )
    for what, items in (("references", references), ("controllers", controllers)):
        names = [item.name for item in items]
        if len(set(names)) != len(names):
            raise _fail(f"names must be unique, got {names}", source, what)
    periods = {c.config.mpc.period_s for c in controllers}
    if len(periods) != 1:
        raise _fail(
            f"every controller must have one control period, got {sorted(periods)}",
            source,
            "controllers",
        )
    name = m.get("name", "campaign")
    if not isinstance(name, str) or not name:
        raise _fail(f"must be a non-empty string, got {name!r}", source, "name")
    spec = CampaignSpec(
        name=name,
        seed=_int(m, "seed", source, 0, 0, 2**63 - 1),
        samples=_int(m, "samples", source, None, 1, MAX_SAMPLES),
        duration_s=_num(m, "duration_s", "", source, 40.0, 0.05, 3600.0),
        rms_after_s=_num(m, "rms_after_s", "", source, 10.0, 0.0, 3600.0),
        survival_tilt_deg=_num(m, "survival_tilt_deg", "", source, 60.0, 1.0, 90.0),
        lost_altitude_error_m=_num(m, "lost_altitude_error_m", "", source, 50.0, 0.1, 1000.0),
        chunk_flights=_int(m, "chunk_flights", source, DEFAULT_CHUNK_FLIGHTS, 1, 5000),
        references=references,
        controllers=controllers,
        parameters=_parameters(m.get("parameters"), source),
    )
    return dataclasses.replace(spec, fingerprint=_fingerprint(m, base))


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign spec file.

    Raises:
        ConfigError: the file cannot be read or parsed, or a key is unknown or invalid.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"cannot read: {err.strerror}", path=str(path)) from err
    return spec_from_text(text, str(path), path.resolve().parent)


__all__ = [
    "PARAMETERS",
    "PARAMETER_NAMES",
    "CampaignSpec",
    "ControllerSpec",
    "Parameter",
    "ReferenceSpec",
    "load_spec",
    "spec_from_mapping",
    "spec_from_text",
]


def spec_from_text(text: str, source: str = "<spec>", base_dir: Path | None = None) -> CampaignSpec:
    """Parse and validate a spec's YAML text (what :func:`load_spec` reads from a file).

    Raises:
        ConfigError: the text is not YAML, or a key is unknown or invalid.
    """
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"not valid YAML: {err}", path=source) from err
    return spec_from_mapping(raw, source, base_dir)
