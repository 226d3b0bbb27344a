"""The flight-profile robustness study (``offboard-sim experiment margins``): its flights.

Every case is a perturbation of the true vehicle (the controllers keep the nominal model),
flown for 40 s on the 10 m x step (from a hover at (0, 0, 10) m) and on the paper's helix.
Four controllers fly each case:

* the flight profile (``Config()`` or ``--config``), with its delay and rotor-lag estimates
  (``mpc.actuator_delay_s``, ``mpc.motor_time_constant_s``) at 0.7, 1.0 and 1.3 times the
  case's true input delay and motor time constant (only 1.0 x when the case has neither), and
  once with the profile's fixed estimates (what a user gets without identifying the vehicle);
* the paper profile (``profile: paper``: rho = 0.01, N = 70, no compensation);
* PID and backstepping (they fly the measured state: no compensation).

A flight survives when the true state stays finite, roll and pitch stay under 60 deg and the
altitude within 50 m of the reference, for the whole 40 s. The margins are the largest
input delay and motor time constant (each alone, on the step) up to which every grid point
survives. The rules the numbers are judged by are in :mod:`sim.experiments.margin_targets`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from offboard.config import Config, profile_config
from offboard.core.model import PHI, THETA, FloatArray, Z
from offboard.core.reference import Helix, Reference, Step, Steps
from sim.experiments.flights import LOST_ALTITUDE_ERROR_M, FlightSpec, StepAxis
from sim.experiments.scenarios import ASYMMETRIC_MOTOR_MAX_RPM, INITIAL_ATTITUDE_DEG, initial_state
from sim.plant import ParamScales, PlantOptions, default_noise, perturbed_options

DURATION_S = 40.0
"""Length of every flight of the study, s."""
RMS_AFTER_S = 10.0
"""Tracking RMS is taken over t >= this, s."""
SURVIVAL_TILT_DEG = 60.0
"""A flight is lost once roll or pitch exceed this, deg (the issue's criterion)."""
ESTIMATE_FACTORS = (0.7, 1.0, 1.3)
"""Delay and lag estimates flown, as factors of the truth (the issue's +-30 %)."""
REFERENCES = ("step", "helix")
BASELINES = ("paper", "pid", "backstepping")
"""The controllers compared with the flight profile (``paper`` is the paper's MPC)."""
MARGIN_GRID_MS = (*range(0, 100, 5), *range(100, 201, 10))
"""Input delays and motor time constants of the margin sweeps, ms (0 .. 200)."""
NOISE_SEED = 3
GUST_SEED = 7


@dataclass(frozen=True)
class Perturbation:
    """How the true vehicle differs from the configured one in one case.

    Attributes:
        name: short name (table row, flight keys).
        description: one line for the report.
        delay_s: true input delay, s.
        lag_s: true first-order motor time constant, s.
        scales: true mass, inertia and motor limits against the configured ones.
        wind_m_s: steady wind (world NWU), m/s.
        gust_std_m_s: gust standard deviation, m/s.
        noise: the emulator's default sensor noise on every measured state.
        attitude_deg: roll, pitch, yaw at t = 0, deg.
        combination: several perturbations at once.
    """

    name: str
    description: str
    delay_s: float = 0.0
    lag_s: float = 0.0
    scales: ParamScales = field(default_factory=ParamScales)
    wind_m_s: tuple[float, float, float] | None = None
    gust_std_m_s: float = 0.0
    noise: bool = False
    attitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    combination: bool = False

    @property
    def timed(self) -> bool:
        """Whether the case has an input delay or a motor lag (estimates then vary)."""
        return self.delay_s > 0.0 or self.lag_s > 0.0

    def plant_options(self) -> PlantOptions:
        """The plant options of this case (no ground: the helix starts at z = 0)."""
        return perturbed_options(
            motor_lag_s=self.lag_s,
            delay_s=self.delay_s,
            wind_m_s=self.wind_m_s,
            gust_std_m_s=self.gust_std_m_s,
            noise=default_noise(seed=NOISE_SEED) if self.noise else None,
            seed=GUST_SEED,
            ground=False,
        )


def _timing(delay_ms: float = 0.0, lag_ms: float = 0.0) -> Perturbation:
    parts = [f"delay {delay_ms:g} ms"] if delay_ms else []
    parts += [f"lag {lag_ms:g} ms"] if lag_ms else []
    what = " + ".join(parts)
    return Perturbation(
        what, f"true input delay {delay_ms:g} ms, motor time constant {lag_ms:g} ms",
        delay_s=delay_ms / 1e3, lag_s=lag_ms / 1e3,
    )  # fmt: skip


SINGLE_PERTURBATIONS: tuple[Perturbation, ...] = (
    Perturbation("nominal", "the configured vehicle, no disturbance"),
    *(_timing(delay_ms=d) for d in (10, 20, 30, 40, 50, 60)),
    *(_timing(lag_ms=t) for t in (10, 20, 30, 40, 50, 60)),
    *(
        Perturbation(f"mass x{k:g}", f"true mass {k:g} x the model's", scales=ParamScales(mass=k))
        for k in (0.7, 0.85, 1.2, 1.5)
    ),
    *(
        Perturbation(
            f"inertia x{k:g}", f"true inertias {k:g} x the model's", scales=ParamScales(inertia=k)
        )
        for k in (0.6, 0.8, 1.4, 1.8)
    ),
    Perturbation("noise", "sensor noise 2 cm, 2 cm/s, 0.2 deg, 0.5 deg/s", noise=True),
    *(
        Perturbation(f"wind {w:g} m/s", f"steady wind {w:g} m/s along x", wind_m_s=(w, 0.0, 0.0))
        for w in (4.0, 8.0)
    ),
    *(
        Perturbation(f"gusts {g:g} m/s", f"gusts std {g:g} m/s (tau 2 s)", gust_std_m_s=g)
        for g in (1.0, 2.0)
    ),
    Perturbation(
        "motor 3 2700 RPM",
        "true motor 3 limited to 2700 RPM (the controller believes 4500)",
        scales=ParamScales(motor_max_rpm=ASYMMETRIC_MOTOR_MAX_RPM),
    ),
    Perturbation(
        "start attitude",
        "roll -4, pitch -4, yaw 10 deg at t = 0",
        attitude_deg=INITIAL_ATTITUDE_DEG,
    ),
)
"""One perturbation at a time, over the issue's ranges."""

COMBINATION_EXAMPLE = "delay 20 + lag 30 + noise + mass x1.1"
"""The issue's combination example (helix RMS <= 5 cm, step settles <= 12 s, <= 15 %)."""

COMBINATIONS: tuple[Perturbation, ...] = (
    Perturbation(
        COMBINATION_EXAMPLE,
        "20 ms delay, 30 ms motor lag, sensor noise, true mass 1.1 x",
        delay_s=0.02,
        lag_s=0.03,
        scales=ParamScales(mass=1.1),
        noise=True,
        combination=True,
    ),
    Perturbation(
        "delay 60 + lag 60",
        "the largest delay and motor lag of the ranges together",
        delay_s=0.06,
        lag_s=0.06,
        combination=True,
    ),
    Perturbation(
        "delay 40 + lag 40 + noise + mass x1.3 + inertia x1.4",
        "40 ms delay, 40 ms lag, noise, true mass 1.3 x, inertias 1.4 x",
        delay_s=0.04,
        lag_s=0.04,
        scales=ParamScales(mass=1.3, inertia=1.4),
        noise=True,
        combination=True,
    ),
    Perturbation(
        "wind 8 + gusts 2 + noise + mass x1.5",
        "8 m/s wind, 2 m/s gusts, noise, true mass 1.5 x",
        wind_m_s=(8.0, 0.0, 0.0),
        gust_std_m_s=2.0,
        noise=True,
        scales=ParamScales(mass=1.5),
        combination=True,
    ),
)
"""Several perturbations at once."""

PERTURBATIONS = SINGLE_PERTURBATIONS + COMBINATIONS

ISSUE_PERTURBATIONS: dict[str, tuple[str, ...]] = {
    "input delay 0-60 ms": ("nominal", "delay 60 ms"),
    "motor time constant 0-60 ms": ("nominal", "lag 60 ms"),
    "true mass 0.7-1.5 x": ("mass x0.7", "mass x1.5"),
    "true inertia 0.6-1.8 x": ("inertia x0.6", "inertia x1.8"),
    "sensor noise": ("noise",),
    "steady wind up to 8 m/s": ("wind 8 m/s",),
    "gusts std up to 2 m/s": ("gusts 2 m/s",),
    "motor 3 limited to 2700 RPM": ("motor 3 2700 RPM",),
    "start attitude -4/-4/10 deg": ("start attitude",),
    "combination 20 ms + 30 ms + noise + mass 1.1 x": (COMBINATION_EXAMPLE,),
}
"""Each perturbation the issue names, with the cases that cover its range's ends."""


@dataclass(frozen=True)
class Variant:
    """Who flies a case: a controller and, for the flight profile, its estimates.

    Attributes:
        name: ``flight-0.7x`` .. ``flight-1.3x``, ``flight-defaults``, ``paper``, ``pid``,
            ``backstepping``.
        config: the configuration flown.
    """

    name: str
    config: Config


def with_estimates(flight: Config, delay_s: float, lag_s: float) -> Config:
    """``flight`` with the MPC's delay (s) and rotor-lag (s) estimates replaced."""
    mpc = dataclasses.replace(flight.mpc, actuator_delay_s=delay_s, motor_time_constant_s=lag_s)
    return flight.replace(controller="mpc", mpc=mpc)


def estimate_name(factor: float) -> str:
    """The variant name of the flight profile with estimates at ``factor`` x the truth."""
    return f"flight-{factor:.1f}x"


DEFAULTS = "flight-defaults"


def variants(flight: Config, case: Perturbation) -> list[Variant]:
    """The flight profile's variants for ``case`` (see module doc), then the baselines."""
    factors = ESTIMATE_FACTORS if case.timed else (1.0,)
    out = [
        Variant(estimate_name(k), with_estimates(flight, k * case.delay_s, k * case.lag_s))
        for k in factors
    ]
    out.append(Variant(DEFAULTS, flight.replace(controller="mpc")))
    out.append(Variant("paper", profile_config("paper").replace(controller="mpc")))
    out += [Variant(kind, flight.replace(controller=kind)) for kind in ("pid", "backstepping")]
    return out


X_STEP = Steps((0.0, 0.0, 10.0), (Step(0.0, 0, 10.0),))
"""The 10 m x step from a hover at (0, 0, 10) m at t = 0."""


def _reference(kind: str) -> tuple[Reference, tuple[float, float, float], tuple[StepAxis, ...]]:
    if kind == "step":
        return X_STEP, (0.0, 0.0, 10.0), (StepAxis(0, 0.0, 0.0, 10.0),)
    return Helix(), (2.0, 0.0, 0.0), ()


def flight_key(reference: str, variant: str, case: str) -> str:
    """The key of one flight of the study."""
    return f"{reference}|{variant}|{case}"


def case_spec(reference: str, variant: Variant, case: Perturbation) -> FlightSpec:
    """``variant`` flying ``reference`` (``step`` or ``helix``) under ``case``."""
    ref, start, axes = _reference(reference)
    return FlightSpec(
        key=flight_key(reference, variant.name, case.name),
        label=f"{variant.name} {case.name}",
        config=variant.config,
        initial_state=initial_state(start, case.attitude_deg),
        reference=ref,
        duration_s=DURATION_S,
        scales=case.scales,
        plant_options=case.plant_options(),
        step_axes=axes,
        rms_after_s=RMS_AFTER_S,
    )


def study_flights(
    flight: Config, cases: tuple[Perturbation, ...] = PERTURBATIONS
) -> list[FlightSpec]:
    """Every case flown by every variant on the step and on the helix."""
    return [
        case_spec(reference, variant, case)
        for case in cases
        for variant in variants(flight, case)
        for reference in REFERENCES
    ]


MARGIN_AXES = ("delay", "lag")


def margin_key(axis: str, variant: str, value_ms: float) -> str:
    """The key of one margin-sweep flight (``axis``: ``delay`` or ``lag``)."""
    return f"margin|{axis}|{variant}|{value_ms:g}"


def margin_flights(flight: Config, grid_ms: tuple[int, ...] = MARGIN_GRID_MS) -> list[FlightSpec]:
    """The step with each delay, then each lag, of ``grid_ms`` (ms) alone, every variant."""
    specs = []
    for axis in MARGIN_AXES:
        for value_ms in grid_ms:
            delay_ms = value_ms if axis == "delay" else 0.0
            lag_ms = value_ms if axis == "lag" else 0.0
            case = _timing(delay_ms, lag_ms) if value_ms else SINGLE_PERTURBATIONS[0]
            for variant in variants(flight, case):
                spec = case_spec("step", variant, case)
                specs.append(
                    dataclasses.replace(spec, key=margin_key(axis, variant.name, value_ms))
                )
    return specs


def variant_names(flight: Config) -> tuple[str, ...]:
    """Every variant name, flight profile first (for a timed case)."""
    return tuple(v.name for v in variants(flight, _timing(delay_ms=10.0)))


def is_lost_60(state: FloatArray, reference_row: FloatArray) -> bool:
    """Lost: non-finite, roll or pitch past 60 deg, or 50 m off the reference altitude."""
    if not np.all(np.isfinite(state)):
        return True
    tilt = math.degrees(max(abs(float(state[PHI])), abs(float(state[THETA]))))
    altitude_error = abs(float(state[Z] - reference_row[2]))
    return tilt > SURVIVAL_TILT_DEG or altitude_error > LOST_ALTITUDE_ERROR_M


__all__ = [
    "BASELINES",
    "COMBINATIONS",
    "COMBINATION_EXAMPLE",
    "DEFAULTS",
    "DURATION_S",
    "ESTIMATE_FACTORS",
    "ISSUE_PERTURBATIONS",
    "MARGIN_AXES",
    "MARGIN_GRID_MS",
    "PERTURBATIONS",
    "REFERENCES",
    "SINGLE_PERTURBATIONS",
    "SURVIVAL_TILT_DEG",
    "Perturbation",
    "Variant",
    "case_spec",
    "estimate_name",
    "flight_key",
    "is_lost_60",
    "margin_flights",
    "margin_key",
    "study_flights",
    "variant_names",
    "variants",
    "with_estimates",
]
