"""From configuration to a plant: true parameters, options and the initial state.

The emulator config (:mod:`sim.config`) speaks the wire's frames (NED world, FRD body); the plant
speaks the model's (NWU, FLU). The conversion goes through :mod:`offboard.core.frames`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offboard.config import Config
from offboard.core.frames import (
    AttitudeFRD,
    LocalPositionNED,
    model_from_ned_position,
    state_from_mavlink,
)
from offboard.core.model import FloatArray, VehicleParams
from sim.config import EmulatorConfig
from sim.plant import (
    GustEvent,
    MotorFailure,
    NoiseOptions,
    ParamScales,
    PlantOptions,
    WindOptions,
    true_params,
)


@dataclass(frozen=True)
class PlantSetup:
    """What the emulator needs to build its plant.

    Attributes:
        nominal: the config's vehicle (what the controller and the failsafe believe).
        true: the simulated vehicle.
        options: plant options (substeps per physics step, lag, wind, noise ...).
        initial_state: model-frame 12-vector.
    """

    nominal: VehicleParams
    true: VehicleParams
    options: PlantOptions
    initial_state: FloatArray


def _model_vector(ned_or_frd: tuple[float, ...]) -> tuple[float, float, float]:
    """A NED (or FRD: the same map D = diag(1, -1, -1)) vector in the model frame."""
    v = model_from_ned_position(np.asarray(ned_or_frd, dtype=float))
    return float(v[0]), float(v[1]), float(v[2])


def gust_from_row(row: tuple[float, ...]) -> GustEvent:
    """A :class:`GustEvent` from ``[at_s, duration_s, fN, fE, fD, t_roll, t_pitch, t_yaw]``.

    Force NED (N), torque FRD (N m); missing trailing values are 0.
    """
    values = tuple(row) + (0.0,) * (8 - len(row))
    return GustEvent(
        at_s=values[0],
        duration_s=values[1],
        force_n=_model_vector(values[2:5]),
        torque_n_m=_model_vector(values[5:8]),
    )


def substeps_for(physics_step_s: float, period_s: float) -> int:
    """RK4 substeps per physics step keeping the paper's Ts/10 integration step (>= 1)."""
    return max(1, round(10.0 * physics_step_s / period_s))


def plant_options(emu: EmulatorConfig, substeps: int) -> PlantOptions:
    """Plant options from the ``emulator`` config section."""
    wind = None
    if any(v != 0.0 for v in emu.wind_ned_m_s) or emu.gust_std_m_s > 0.0:
        wind = WindOptions(
            steady_m_s=_model_vector(emu.wind_ned_m_s),
            gust_std_m_s=emu.gust_std_m_s,
            drag_n_s_m=emu.wind_drag_n_s_m,
            seed=emu.seed,
        )
    noise = None
    stds = (emu.noise_position_m, emu.noise_velocity_m_s, emu.noise_angle_deg)
    if any(v > 0.0 for v in (*stds, emu.noise_rate_deg_s)):
        noise = NoiseOptions(
            position_m=emu.noise_position_m,
            velocity_m_s=emu.noise_velocity_m_s,
            angle_rad=math.radians(emu.noise_angle_deg),
            rate_rad_s=math.radians(emu.noise_rate_deg_s),
            seed=emu.seed + 1,
        )
    return PlantOptions(
        substeps=substeps,
        motor_time_constant_s=emu.motor_lag_s,
        input_delay_s=emu.input_delay_s,
        wind=wind,
        gusts=tuple(gust_from_row(row) for row in emu.gusts),
        noise=noise,
        motor_failures=tuple(
            MotorFailure(motor_index=int(motor) - 1, at_s=float(at_s))
            for motor, at_s in emu.motor_failures
        ),
    )


def plant_setup(config: Config, emu: EmulatorConfig, physics_step_s: float) -> PlantSetup:
    """The nominal and true vehicles, options and initial state for ``config`` and ``emu``.

    Args:
        config: the flight config (the nominal vehicle, ``mpc.period_s``).
        emu: the emulator config (true vehicle scales, disturbances, start).
        physics_step_s: duration of one :meth:`sim.plant.Plant.advance` call, s.
    """
    nominal = VehicleParams.from_config(config.vehicle)
    scales = ParamScales(
        mass=emu.mass_scale,
        inertia=emu.inertia_scale,
        thrust_coefficient=emu.thrust_scale,
        drag_coefficient=emu.drag_scale,
        motor_max_rpm=emu.motor_max_rpm,
    )
    roll, pitch, yaw = (math.radians(a) for a in emu.initial_attitude_deg)
    altitude_m = emu.initial_altitude_m if emu.initial == "hover" else 0.0
    state = state_from_mavlink(
        AttitudeFRD(roll, pitch, yaw, 0.0, 0.0, 0.0),
        LocalPositionNED(0.0, 0.0, -altitude_m, 0.0, 0.0, 0.0),
    )
    return PlantSetup(
        nominal=nominal,
        true=true_params(nominal, scales),
        options=plant_options(emu, substeps_for(physics_step_s, config.mpc.period_s)),
        initial_state=state,
    )
