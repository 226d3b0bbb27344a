"""The paper's section 5 flights (and our robustness cases) as :class:`FlightSpec` values.

Conventions (model frame, SI): positions in m, angles given here in degrees and stored in
rad. The plant has no ground (the paper's simulation has none): several flights start at
z = 0, as the paper's figures do.

* horizons (5.2): hover at (0, 0, 10), a 10 m step in x at t = 0; N in {20, 30, 50, 70, 90}
  at M = 5, then M in {3, 5, 10} at N = 70; 30 s.
* constraints (5.3): hover at (0, 0, 10); x -> 10 at 5 s, y -> 10 at 15 s, z -> 20 at 25 s,
  all three back to (0, 0, 10) at once at 40 s; with and without the +-5 deg bands; 60 s.
* helix (5.1): x = 2 cos(0.2 t), y = 2 sin(0.2 t), z = 0.2 t, yaw 0, from (2, 0, 0); 60 s.
* pid (5.4): a 10 m z step from (0, 0, 0) with roll = pitch = -4 deg, yaw = 10 deg; x, y,
  yaw references 0; MPC and PID; 30 s.
* backstepping / motors (5.5, Figs. 7-8): 10 m steps in x, y and z at once from the same
  initial attitude; MPC and backstepping; 30 s.
* asymmetric (Fig. 9): the backstepping flight with motor 3 limited to 2700 RPM, in both the
  vehicle the controller is configured with and the true vehicle.
* robustness (beyond the paper): the helix for 40 s under one perturbation at a time.
"""

from __future__ import annotations

import dataclasses
import math

from offboard.config import Config
from offboard.core.model import N_STATES, PHI, PSI, THETA, X, Y, Z
from offboard.core.reference import Helix, Step, Steps
from sim.experiments.flights import FlightSpec, StepAxis
from sim.plant import ParamScales, PlantOptions, default_noise, perturbed_options

NO_GROUND = PlantOptions(ground=False)
ASYMMETRIC_MOTOR_MAX_RPM = (4500.0, 4500.0, 2700.0, 4500.0)
INITIAL_ATTITUDE_DEG = (-4.0, -4.0, 10.0)
"""Roll, pitch, yaw at t = 0 of the PID and backstepping comparisons (section 5.1)."""
HORIZONS_N = (20, 30, 50, 70, 90)
HORIZONS_M = (3, 5, 10)
CONTROLLER_LABELS = {"mpc": "MPC", "pid": "PID", "backstepping": "Backstepping"}


def initial_state(
    position_m: tuple[float, float, float],
    attitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> tuple[float, ...]:
    """A model-frame state at rest: position (m) and roll, pitch, yaw (deg)."""
    xi = [0.0] * N_STATES
    xi[X], xi[Y], xi[Z] = position_m
    xi[PHI], xi[THETA], xi[PSI] = (math.radians(a) for a in attitude_deg)
    return tuple(xi)


def mpc_config(
    base: Config, horizon: int | None = None, control_horizon: int | None = None
) -> Config:
    """``base`` flying the MPC, optionally with other horizons N and M."""
    mpc = base.mpc
    mpc = dataclasses.replace(
        mpc,
        prediction_horizon=horizon or mpc.prediction_horizon,
        control_horizon=control_horizon or mpc.control_horizon,
    )
    return base.replace(controller="mpc", mpc=mpc)


def with_controller(base: Config, kind: str) -> Config:
    """``base`` flying ``kind`` (``mpc``, ``pid`` or ``backstepping``)."""
    return base.replace(controller=kind)


def horizon_flights(base: Config) -> list[FlightSpec]:
    """Section 5.2: the 10 m x step for the N sweep (M = 5) and the M sweep (N = 70)."""
    pairs = [(n, 5) for n in HORIZONS_N] + [(70, m) for m in HORIZONS_M if m != 5]
    ref = Steps((0.0, 0.0, 10.0), (Step(0.0, 0, 10.0),))
    return [
        FlightSpec(
            key=f"mpc-x-step-N{n}-M{m}",
            label=f"N={n}, M={m}",
            config=mpc_config(base, n, m),
            initial_state=initial_state((0.0, 0.0, 10.0)),
            reference=ref,
            duration_s=30.0,
            step_axes=(StepAxis(0, 0.0, 0.0, 10.0),),
        )
        for n, m in pairs
    ]


SECTION_5_3_STEPS = Steps(
    (0.0, 0.0, 10.0),
    (
        Step(5.0, 0, 10.0),
        Step(15.0, 1, 10.0),
        Step(25.0, 2, 20.0),
        Step(40.0, 0, 0.0),
        Step(40.0, 1, 0.0),
        Step(40.0, 2, 10.0),
    ),
)
"""Section 5.3's schedule from a hover at (0, 0, 10) m: x -> 10 m at 5 s, y -> 10 m at 15 s,
z -> 20 m at 25 s, all three back at once at 40 s."""


def constraint_flights(base: Config) -> list[FlightSpec]:
    """Section 5.3: the staggered x, y, z steps, then all back at once at 40 s."""
    ref = SECTION_5_3_STEPS
    # The preview shows the 40 s change N Ts = 3.5 s early: evaluate the first steps up to 36 s.
    axes = (
        StepAxis(0, 5.0, 0.0, 10.0, 36.0),
        StepAxis(1, 15.0, 0.0, 10.0, 36.0),
        StepAxis(2, 25.0, 10.0, 20.0, 36.0),
        StepAxis(0, 40.0, 10.0, 0.0),
        StepAxis(1, 40.0, 10.0, 0.0),
        StepAxis(2, 40.0, 20.0, 10.0),
    )
    constrained = mpc_config(base)
    unconstrained = constrained.replace(
        mpc=dataclasses.replace(constrained.mpc, output_constraints=())
    )
    return [
        FlightSpec(
            key=f"mpc-5.3-{name}",
            label=f"MPC {name}",
            config=config,
            initial_state=initial_state((0.0, 0.0, 10.0)),
            reference=ref,
            duration_s=60.0,
            step_axes=axes,
        )
        for name, config in (("constrained", constrained), ("unconstrained", unconstrained))
    ]


def helix_flight(
    base: Config, kind: str = "mpc", duration_s: float = 60.0, key: str = ""
) -> FlightSpec:
    """Section 5.1's helix flown by ``kind`` from its first point (2, 0, 0)."""
    return FlightSpec(
        key=key or f"{kind}-helix",
        label=CONTROLLER_LABELS[kind],
        config=mpc_config(base) if kind == "mpc" else with_controller(base, kind),
        initial_state=initial_state((2.0, 0.0, 0.0)),
        reference=Helix(),
        duration_s=duration_s,
        rms_after_s=10.0,
    )


def _attitude_axes() -> tuple[StepAxis, ...]:
    roll, pitch, yaw = (math.radians(a) for a in INITIAL_ATTITUDE_DEG)
    return (StepAxis(3, 0.0, roll, 0.0), StepAxis(4, 0.0, pitch, 0.0), StepAxis(5, 0.0, yaw, 0.0))


def _tilted_start_flights(
    base: Config, baseline: str, key: str, ref: Steps, axes: tuple[StepAxis, ...]
) -> list[FlightSpec]:
    """The MPC and ``baseline`` flying ``ref`` for 30 s from the tilted, yawed start."""
    return [
        FlightSpec(
            key=f"{kind}-{key}",
            label=CONTROLLER_LABELS[kind],
            config=mpc_config(base) if kind == "mpc" else with_controller(base, kind),
            initial_state=initial_state((0.0, 0.0, 0.0), INITIAL_ATTITUDE_DEG),
            reference=ref,
            duration_s=30.0,
            step_axes=axes,
        )
        for kind in ("mpc", baseline)
    ]


def pid_flights(base: Config) -> list[FlightSpec]:
    """Section 5.4: the 10 m z step from a tilted, yawed start, MPC and PID."""
    ref = Steps((0.0, 0.0, 0.0), (Step(0.0, 2, 10.0),))
    axes = (StepAxis(2, 0.0, 0.0, 10.0), *_attitude_axes())
    return _tilted_start_flights(base, "pid", "z-step", ref, axes)


def xyz_step_flights(base: Config, suffix: str = "") -> list[FlightSpec]:
    """Section 5.5: 10 m steps in x, y and z at once from the tilted start, MPC and BC."""
    ref = Steps((0.0, 0.0, 0.0), (Step(0.0, 0, 10.0), Step(0.0, 1, 10.0), Step(0.0, 2, 10.0)))
    axes = (
        StepAxis(0, 0.0, 0.0, 10.0),
        StepAxis(1, 0.0, 0.0, 10.0),
        StepAxis(2, 0.0, 0.0, 10.0),
        *_attitude_axes(),
    )
    tag = f"-{suffix}" if suffix else ""
    return _tilted_start_flights(base, "backstepping", f"xyz-step{tag}", ref, axes)


def asymmetric_flights(base: Config) -> list[FlightSpec]:
    """Fig. 9: the x, y, z step with motor 3 limited to 2700 RPM (controller and vehicle)."""
    vehicle = dataclasses.replace(base.vehicle, motor_max_rpm=ASYMMETRIC_MOTOR_MAX_RPM)
    return xyz_step_flights(base.replace(vehicle=vehicle), suffix="m3-2700rpm")


ROBUSTNESS_CASES: tuple[tuple[str, str], ...] = (
    ("nominal", "nominal"),
    ("mass+20%", "true mass x 1.2"),
    ("inertia+30%", "true inertias x 1.3"),
    ("wind 3 m/s + gusts", "3 m/s steady wind along x, 1 m/s gusts (tau 2 s), drag 0.3 N s/m"),
    ("sensor noise", "2 cm, 2 cm/s, 0.2 deg, 0.5 deg/s white noise on every state"),
    ("1-tick delay", "every command takes effect one period (50 ms) late"),
    ("motor lag 30 ms", "first-order rotor lag, time constant 30 ms"),
)
"""(name, description) of each robustness case."""


def _robustness_plant(case: str) -> tuple[ParamScales, PlantOptions]:
    scales = ParamScales()
    options = NO_GROUND
    if case == "mass+20%":
        scales = ParamScales(mass=1.2)
    elif case == "inertia+30%":
        scales = ParamScales(inertia=1.3)
    elif case == "wind 3 m/s + gusts":
        options = perturbed_options(wind_m_s=(3.0, 0.0, 0.0), gust_std_m_s=1.0, seed=7)
    elif case == "sensor noise":
        options = perturbed_options(noise=default_noise(seed=3))
    elif case == "1-tick delay":
        options = perturbed_options(delay_s=0.05)
    elif case == "motor lag 30 ms":
        options = perturbed_options(motor_lag_s=0.03)
    return scales, dataclasses.replace(options, ground=False)


def robustness_flights(base: Config) -> list[FlightSpec]:
    """The helix (40 s) for MPC, PID and backstepping under each robustness case."""
    flights = []
    for case, _ in ROBUSTNESS_CASES:
        scales, options = _robustness_plant(case)
        for kind in ("mpc", "pid", "backstepping"):
            spec = helix_flight(base, kind, duration_s=40.0, key=f"robust-{kind}-{case}")
            flights.append(dataclasses.replace(spec, scales=scales, plant_options=options))
    return flights


__all__ = [
    "ASYMMETRIC_MOTOR_MAX_RPM",
    "HORIZONS_M",
    "HORIZONS_N",
    "ROBUSTNESS_CASES",
    "SECTION_5_3_STEPS",
    "asymmetric_flights",
    "constraint_flights",
    "helix_flight",
    "horizon_flights",
    "initial_state",
    "pid_flights",
    "robustness_flights",
    "xyz_step_flights",
]
