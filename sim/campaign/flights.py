"""One flight of a campaign from (spec, index): true vehicle, plant options, start, controller.

Pure but for the mission files a spec's references name (read once per chunk by
:class:`References`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from offboard.config import RPM_TO_RAD_S, Config
from offboard.core.model import VehicleParams
from offboard.core.reference import Reference
from sim.campaign.references import Position, build_reference
from sim.campaign.spec import CampaignSpec
from sim.experiments.margins import with_estimates
from sim.experiments.scenarios import initial_state
from sim.plant import (
    NoiseOptions,
    ParamScales,
    PlantOptions,
    WindOptions,
    default_noise,
    true_params,
)


@dataclass(frozen=True)
class CampaignFlight:
    """Everything one flight needs.

    Attributes:
        index: the flight's number in the campaign.
        sample: its perturbed vehicle's number.
        reference_index, controller_index: positions in the spec's lists.
        values: every parameter's value (:data:`~sim.campaign.spec.PARAMETERS` order).
        config: what the controller flies (with the estimates the spec asks for).
        nominal: the configured vehicle (what the controller believes).
        true: the true vehicle.
        options: the plant's options (no ground: the helix starts at z = 0).
        initial_state: model-frame 12-state at t = 0.
    """

    index: int
    sample: int
    reference_index: int
    controller_index: int
    values: tuple[tuple[str, float], ...]
    config: Config
    nominal: VehicleParams
    true: VehicleParams
    options: PlantOptions
    initial_state: tuple[float, ...]


MIN_LAG_SUBSTEPS = 2.5
"""RK4 integrates the motor lag stably only while tau >= dt / 2.78 (dt the substep): a
smaller nonzero time constant makes the plant's rotor speeds diverge numerically (a fact of
``sim.plant``, measured: 0.6 ms at Ts/10 loses the vehicle in one tick). Campaigns fly such
a lag as none (rotors following at once, which is what so fast a motor does); the results
record the time constant flown."""


def effective_lag_s(tau_s: float, period_s: float, substeps: int) -> float:
    """``tau_s``, or 0 when it is below RK4's stability limit at this substep (s)."""
    return tau_s if tau_s * MIN_LAG_SUBSTEPS >= period_s / substeps else 0.0


class References:
    """The spec's reference objects and start positions, built once (mission files read)."""

    def __init__(self, spec: CampaignSpec):
        config = spec.controllers[0].config
        built = [build_reference(r, config) for r in spec.references]
        self.references: tuple[Reference, ...] = tuple(r for r, _ in built)
        self.starts: tuple[Position, ...] = tuple(s for _, s in built)


def _noise(scale: float, seed: int) -> NoiseOptions | None:
    if scale <= 0.0:
        return None
    base = default_noise(seed)
    return NoiseOptions(
        position_m=base.position_m * scale,
        velocity_m_s=base.velocity_m_s * scale,
        angle_rad=base.angle_rad * scale,
        rate_rad_s=base.rate_rad_s * scale,
        seed=seed,
    )


def plant_setup(
    values: dict[str, float], nominal: VehicleParams
) -> tuple[VehicleParams, PlantOptions]:
    """The true vehicle and the plant options of one sample's ``values``."""
    rpm = [values[f"motor{i}_max_rpm"] for i in (1, 2, 3, 4)]
    configured = [hi / RPM_TO_RAD_S for hi in nominal.motor_max_rad_s]
    limits = tuple(c if math.isnan(r) else r for r, c in zip(rpm, configured, strict=True))
    scales = ParamScales(
        mass=values["mass_scale"],
        inertia=values["inertia_scale"],
        thrust_coefficient=values["thrust_scale"],
        drag_coefficient=values["drag_scale"],
        motor_max_rpm=None
        if all(math.isnan(r) for r in rpm)
        else (limits[0], limits[1], limits[2], limits[3]),
    )
    steady = (values["wind_x_m_s"], values["wind_y_m_s"], values["wind_z_m_s"])
    gust_std = values["gust_std_m_s"]
    wind = None
    if any(v != 0.0 for v in steady) or gust_std > 0.0:
        wind = WindOptions(
            steady_m_s=steady,
            gust_std_m_s=gust_std,
            gust_time_constant_s=values["gust_time_constant_s"],
            drag_n_s_m=values["wind_drag_n_s_m"],
            seed=int(values["gust_seed"]),
        )
    options = PlantOptions(
        motor_time_constant_s=values["motor_time_constant_s"],
        input_delay_s=values["input_delay_s"],
        wind=wind,
        noise=_noise(values["noise_scale"], int(values["noise_seed"])),
        ground=False,
    )
    return true_params(nominal, scales), options


def campaign_flight(spec: CampaignSpec, index: int, references: References) -> CampaignFlight:
    """Flight ``index`` of ``spec`` (a pure function of both)."""
    sample, ref_index, ctrl_index = spec.locate(index)
    values = spec.sample_values(sample)
    values["motor_time_constant_s"] = effective_lag_s(
        values["motor_time_constant_s"], spec.period_s, PlantOptions().substeps
    )
    controller = spec.controllers[ctrl_index]
    config = controller.config
    if controller.estimates == "truth":
        k = controller.estimate_factor
        config = with_estimates(
            config, k * values["input_delay_s"], k * values["motor_time_constant_s"]
        )
    nominal = VehicleParams.from_config(config.vehicle)
    true, options = plant_setup(values, nominal)
    sx, sy, sz = references.starts[ref_index]
    start = (sx + values["x_offset_m"], sy + values["y_offset_m"], sz + values["z_offset_m"])
    attitude = (values["roll_deg"], values["pitch_deg"], values["yaw_deg"])
    return CampaignFlight(
        index=index,
        sample=sample,
        reference_index=ref_index,
        controller_index=ctrl_index,
        values=tuple(values.items()),
        config=config,
        nominal=nominal,
        true=true,
        options=options,
        initial_state=initial_state(start, attitude),
    )


__all__ = ["CampaignFlight", "References", "campaign_flight", "plant_setup"]
