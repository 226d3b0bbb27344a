"""The batched plant against the scalar plant, flight by flight (1e-9).

Each flight of one batch has its own parameters and options (delay, lag, wind and seeded
gusts, pulses, seeded noise, per-motor limits, a motor failure, ground contact); the same
command sequence drives the batch and, one flight at a time, ``sim.plant.Plant``. States,
rotor speeds, measurements (noise seeds) and touchdowns must agree; the same flights batched
in another order must give the same numbers exactly.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from offboard.config import Config
from offboard.core.model import N_STATES, VehicleParams, Z
from sim.campaign.batch_plant import BatchPlant, BatchPlantError
from sim.plant import (
    GustEvent,
    MotorFailure,
    ParamScales,
    Plant,
    PlantOptions,
    WindOptions,
    default_noise,
    true_params,
)

NOMINAL = VehicleParams.from_config(Config().vehicle)
PERIOD_S = 0.05
TICKS = 60


def _cases() -> list[tuple[ParamScales, PlantOptions, tuple[float, ...]]]:
    hover = [0.0] * N_STATES
    hover[4] = 10.0
    tilted = list(hover)
    tilted[6], tilted[8], tilted[10] = math.radians(-4), math.radians(-4), math.radians(10)
    ground = [0.0] * N_STATES
    air_state = tuple(hover)
    return [
        (ParamScales(), PlantOptions(ground=False), air_state),
        (ParamScales(mass=1.3, inertia=0.8), PlantOptions(input_delay_s=0.0125), air_state),
        (ParamScales(), PlantOptions(motor_time_constant_s=0.03, input_delay_s=0.06), air_state),
        (
            ParamScales(motor_max_rpm=(4500.0, 4500.0, 2700.0, 4500.0)),
            PlantOptions(wind=WindOptions(steady_m_s=(4.0, -1.0, 0.5), gust_std_m_s=2.0, seed=11)),
            tuple(tilted),
        ),
        (
            ParamScales(thrust_coefficient=1.1, drag_coefficient=0.9),
            PlantOptions(
                noise=default_noise(seed=5),
                gusts=(
                    GustEvent(0.5, 0.4, force_n=(3.0, 0.0, 0.0)),
                    GustEvent(1.0, 0.2, torque_n_m=(0.0, 0.05, 0.01)),
                ),
            ),
            air_state,
        ),
        (
            ParamScales(),
            PlantOptions(motor_failures=(MotorFailure(2, 1.2),), noise=default_noise(seed=9)),
            air_state,
        ),
        (ParamScales(mass=0.9), PlantOptions(motor_time_constant_s=0.02), tuple(ground)),
        (ParamScales(), PlantOptions(ground=True, input_delay_s=0.02), tuple(hover)),
    ]


def _command(k: int, i: int, hover_rad_s: float) -> np.ndarray:
    """A varied but deterministic command: flight 6 takes off, flight 7 drops and lands."""
    phase = np.arange(4) + i
    u = hover_rad_s * (1.0 + 0.03 * np.sin(0.3 * k + phase))
    if i == 6:
        u = u * (1.15 if k > 10 else 0.5)
    if i == 7:
        u = u * (0.3 if k < 30 else 1.0)
    return u


def test_batch_follows_the_scalar_plant_flight_by_flight() -> None:
    cases = _cases()
    params = [true_params(NOMINAL, scales) for scales, _, _ in cases]
    options = [o for _, o, _ in cases]
    states = np.array([s for _, _, s in cases])
    batch = BatchPlant(params, states, options)
    # The same flights in the other order, with one of them twice: each flight's numbers must
    # not depend on the batch it is in, nor on its place in it (bit for bit).
    order = [*reversed(range(len(cases))), 3]
    shuffled = BatchPlant([params[i] for i in order], states[order], [options[i] for i in order])
    # Flights without wind, pulses, failures or ground advance all their substeps in one
    # compiled call: the same numbers as the substep-by-substep path of the whole batch.
    plain = [0, 1, 2, 4]
    undisturbed = [
        dataclasses.replace(options[i], ground=False, wind=None, gusts=()) for i in plain
    ]
    quiet = BatchPlant([params[i] for i in plain], states[plain], undisturbed)
    mixed = [*plain, 3, 5, 6, 7]  # with flights that need the substep-by-substep path
    loud = BatchPlant(
        [params[i] for i in mixed],
        states[mixed],
        [*undisturbed, *(options[i] for i in mixed[len(plain) :])],
    )
    scalars = [Plant(p, np.array(s), o) for p, (_, o, s) in zip(params, cases, strict=True)]
    hover = NOMINAL.hover_speed_rad_s
    highest_takeoff_m = 0.0
    for k in range(TICKS):
        measured = batch.measure()
        commands = np.array([_command(k, i, hover) for i in range(len(cases))])
        for i, plant in enumerate(scalars):
            np.testing.assert_allclose(measured[i], plant.measure(), rtol=0, atol=1e-9)
            plant.advance(commands[i], PERIOD_S)
        batch.advance(commands, PERIOD_S)
        shuffled.advance(commands[order], PERIOD_S)
        quiet.advance(commands[plain], PERIOD_S)
        loud.advance(commands[mixed], PERIOD_S)
        assert np.array_equal(quiet.state, loud.state[: len(plain)])
        assert np.array_equal(quiet.omega_rad_s, loud.omega_rad_s[: len(plain)])
        assert np.array_equal(shuffled.state, batch.state[order], equal_nan=True)
        assert np.array_equal(shuffled.omega_rad_s, batch.omega_rad_s[order])
        for i, plant in enumerate(scalars):
            np.testing.assert_allclose(batch.state[i], plant.state, rtol=0, atol=1e-9)
            np.testing.assert_allclose(batch.omega_rad_s[i], plant.omega_rad_s, atol=1e-9)
            assert bool(batch.landed[i]) == plant.landed
        highest_takeoff_m = max(highest_takeoff_m, float(batch.state[6, Z]))
    # The cases did what they are for: a take-off, a touchdown, a stopped motor.
    assert highest_takeoff_m > 0.05
    assert scalars[6].touchdowns == batch.touchdowns[6]
    assert len(batch.touchdowns[7]) == len(scalars[7].touchdowns) >= 1
    assert batch.touchdowns[7][0].time_s == pytest.approx(scalars[7].touchdowns[0].time_s)
    assert batch.omega_rad_s[5, 2] == 0.0
    assert batch.omega_rad_s[3, 2] <= 2700.0 * 2.0 * math.pi / 60.0 + 1e-9


def test_a_batch_of_mismatched_sizes_is_refused() -> None:
    with pytest.raises(BatchPlantError):
        BatchPlant([NOMINAL], np.zeros((2, N_STATES)), [PlantOptions()])
    with pytest.raises(BatchPlantError, match="substeps"):
        BatchPlant(
            [NOMINAL, NOMINAL], np.zeros((2, N_STATES)), [PlantOptions(), PlantOptions(substeps=5)]
        )
