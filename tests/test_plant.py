"""The true-vehicle plant: parameters, limits, lag, delay, wind, gusts, noise, ground."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offboard.config import VehicleConfig
from offboard.core.model import PHI, THETA, XD, ZD, VehicleParams, X, Z, dynamics, hover_trim
from sim.plant import (
    GustEvent,
    MotorFailure,
    NoiseOptions,
    ParamScales,
    Plant,
    PlantOptions,
    WindOptions,
    default_noise,
    perturbed_options,
    true_params,
)

TS = 0.05


@pytest.fixture
def nominal() -> VehicleParams:
    return VehicleParams.from_config(VehicleConfig())


def fly(plant: Plant, omega: np.ndarray, seconds: float) -> None:
    for _ in range(round(seconds / TS)):
        plant.advance(omega, TS)


def test_hover_trim_holds_with_default_options(nominal: VehicleParams) -> None:
    xi, u = hover_trim(nominal)
    plant = Plant(nominal, xi, PlantOptions())
    fly(plant, u, 5.0)
    np.testing.assert_allclose(plant.state, xi, atol=1e-9)
    assert plant.time_s == pytest.approx(5.0)
    assert not plant.landed


def test_true_params_scale_and_limit_motor_three(nominal: VehicleParams) -> None:
    p = true_params(
        nominal, ParamScales(mass=1.2, inertia=1.3, motor_max_rpm=(4500, 4500, 2700, 4500))
    )
    assert p.mass_kg == pytest.approx(4.8)
    assert p.ixx_kg_m2 == pytest.approx(0.033 * 1.3)
    assert p.izz_kg_m2 == pytest.approx(0.066 * 1.3)
    assert p.motor_max_rad_s[2] == pytest.approx(2700 * 2 * math.pi / 60)
    plant = Plant(p, hover_trim(p)[0])
    plant.advance(np.full(4, 471.0), TS)
    assert plant.omega_rad_s[2] == pytest.approx(p.motor_max_rad_s[2])
    assert plant.omega_rad_s[0] == pytest.approx(471.0)
    with pytest.raises(ValueError, match="scales"):
        true_params(nominal, ParamScales(mass=0.0))


def test_heavier_vehicle_sinks_at_nominal_trim(nominal: VehicleParams) -> None:
    xi, u = hover_trim(nominal)
    heavy = true_params(nominal, ParamScales(mass=1.2))
    plant = Plant(heavy, xi)
    fly(plant, u, 1.0)
    expected_accel = -9.81 + 4.0 * 9.81 / 4.8
    assert plant.state[Z] == pytest.approx(10.0 + 0.5 * expected_accel, abs=1e-6)


def test_motor_lag_is_first_order(nominal: VehicleParams) -> None:
    xi, u = hover_trim(nominal)
    plant = Plant(nominal, xi, PlantOptions(motor_time_constant_s=0.03))
    target = u + 50.0
    plant.advance(target, 0.03)
    rise = (plant.omega_rad_s - u) / 50.0
    np.testing.assert_allclose(rise, 1.0 - math.exp(-1.0), atol=1e-4)


def test_one_tick_input_delay(nominal: VehicleParams) -> None:
    xi, u = hover_trim(nominal)
    plant = Plant(nominal, xi, PlantOptions(input_delay_s=TS))
    plant.advance(u, TS)
    plant.advance(u + 100.0, TS)  # not yet in force: the trim command still acts
    assert plant.state[ZD] == pytest.approx(0.0, abs=1e-9)
    plant.advance(u + 100.0, TS)
    assert plant.state[ZD] > 0.1


def test_steady_wind_pushes_downwind(nominal: VehicleParams) -> None:
    xi, u = hover_trim(nominal)
    plant = Plant(nominal, xi, perturbed_options(wind_m_s=(3.0, 0.0, 0.0)))
    fly(plant, u, 2.0)
    assert plant.state[XD] > 0.1
    assert plant.state[XD] < 3.0
    assert plant.state[X] > 0.1


def test_gusts_are_deterministic_per_seed(nominal: VehicleParams) -> None:
    xi, u = hover_trim(nominal)

    def final(seed: int) -> np.ndarray:
        wind = WindOptions(steady_m_s=(3.0, 0.0, 0.0), gust_std_m_s=1.5, seed=seed)
        plant = Plant(nominal, xi, PlantOptions(wind=wind))
        fly(plant, u, 2.0)
        return plant.state

    np.testing.assert_array_equal(final(7), final(7))
    assert not np.allclose(final(7), final(8))


def test_scheduled_torque_pulse_rolls_past_five_degrees(nominal: VehicleParams) -> None:
    xi, u = hover_trim(nominal)
    pulse = GustEvent(at_s=1.0, duration_s=0.2, torque_n_m=(0.3, 0.0, 0.0))
    plant = Plant(nominal, xi, PlantOptions(gusts=(pulse,)))
    fly(plant, u, 1.0)
    assert plant.state[PHI] == pytest.approx(0.0, abs=1e-12)
    fly(plant, u, 0.2)
    assert math.degrees(plant.state[PHI]) > 5.0


def test_scheduled_force_pulse_moves_the_vehicle(nominal: VehicleParams) -> None:
    xi, u = hover_trim(nominal)
    pulse = GustEvent(at_s=0.0, duration_s=0.5, force_n=(4.0, 0.0, 0.0))
    plant = Plant(nominal, xi, PlantOptions(gusts=(pulse,)))
    fly(plant, u, 0.5)
    assert plant.state[XD] == pytest.approx(4.0 / 4.0 * 0.5, rel=1e-6)


def test_noise_only_on_the_measurement(nominal: VehicleParams) -> None:
    xi, u = hover_trim(nominal)
    clean = Plant(nominal, xi)
    noisy = Plant(nominal, xi, PlantOptions(noise=default_noise(seed=3)))
    samples = []
    for _ in range(400):
        clean.advance(u, TS)
        noisy.advance(u, TS)
        samples.append(noisy.measure() - noisy.state)
    np.testing.assert_array_equal(clean.state, noisy.state)
    spread = np.std(np.asarray(samples), axis=0)
    assert spread[X] == pytest.approx(0.02, rel=0.2)
    assert spread[THETA] == pytest.approx(math.radians(0.2), rel=0.2)
    again = Plant(nominal, xi, PlantOptions(noise=NoiseOptions(position_m=0.02, seed=3)))
    other = Plant(nominal, xi, PlantOptions(noise=NoiseOptions(position_m=0.02, seed=3)))
    np.testing.assert_array_equal(again.measure(), other.measure())


def test_ground_stops_a_fall_and_records_touchdown(nominal: VehicleParams) -> None:
    xi = np.zeros(12)
    xi[Z] = 1.0
    plant = Plant(nominal, xi)
    lowest = 1.0
    for _ in range(40):
        plant.advance(np.zeros(4), TS)
        lowest = min(lowest, float(plant.state[Z]))
    assert lowest >= 0.0
    assert plant.landed
    assert len(plant.touchdowns) == 1
    assert plant.touchdowns[0].descent_speed_m_s == pytest.approx(math.sqrt(2 * 9.81), rel=0.02)
    np.testing.assert_array_equal(plant.state[[Z, ZD, PHI, THETA]], 0.0)


def test_landed_vehicle_sits_below_hover_and_lifts_off_above(nominal: VehicleParams) -> None:
    plant = Plant(nominal, np.zeros(12))
    assert plant.landed
    _, u = hover_trim(nominal)
    fly(plant, 0.9 * u, 1.0)
    assert plant.landed
    assert plant.state[Z] == 0.0
    fly(plant, 1.2 * u, 1.0)
    assert not plant.landed
    assert plant.state[Z] > 0.5


@pytest.mark.parametrize("lag_s", [0.0, 0.03])
def test_a_failed_motor_stops_at_once_and_the_vehicle_falls(
    nominal: VehicleParams, lag_s: float
) -> None:
    xi, u = hover_trim(nominal)
    options = PlantOptions(motor_time_constant_s=lag_s, motor_failures=(MotorFailure(2, 1.0),))
    plant = Plant(nominal, xi, options)
    fly(plant, u, 1.0)
    np.testing.assert_allclose(plant.state, xi, atol=1e-9)  # before: a hover
    assert plant.failed_motors(0.99) == []
    assert plant.failed_motors(1.0) == [2]
    plant.advance(u, TS)
    assert plant.omega_rad_s[2] == 0.0  # its speed limit is 0, with a lag or without
    assert plant.omega_rad_s[0] == pytest.approx(u[0])
    fly(plant, u, 0.5)
    assert plant.state[ZD] < -1.0  # a quarter of the thrust gone: it falls
    assert abs(plant.state[THETA]) > math.radians(20)  # and the front motor pitches it over


def test_motor_failure_index_is_checked(nominal: VehicleParams) -> None:
    xi, _ = hover_trim(nominal)
    with pytest.raises(ValueError, match="motor_index"):
        Plant(nominal, xi, PlantOptions(motor_failures=(MotorFailure(4, 0.0),)))


def _numpy_substep(
    xi: np.ndarray,
    omega: np.ndarray,
    command: np.ndarray,
    tau_s: float,
    extra: np.ndarray,
    dt_s: float,
    p: VehicleParams,
) -> tuple[np.ndarray, np.ndarray]:
    """The reference: RK4 of ``dynamics`` (+ a disturbance) and the rotor lag, in numpy."""

    def derivative(x: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w_dot = (command - w) / tau_s if tau_s > 0.0 else np.zeros(4)
        return dynamics(x, w, p) + extra, w_dot

    w = command if tau_s <= 0.0 else omega
    k1x, k1w = derivative(xi, w)
    k2x, k2w = derivative(xi + 0.5 * dt_s * k1x, w + 0.5 * dt_s * k1w)
    k3x, k3w = derivative(xi + 0.5 * dt_s * k2x, w + 0.5 * dt_s * k2w)
    k4x, k4w = derivative(xi + dt_s * k3x, w + dt_s * k3w)
    x_next = xi + (dt_s / 6.0) * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
    w_next = w + (dt_s / 6.0) * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
    return x_next, w_next


@pytest.mark.parametrize("tau_s", [0.0, 0.03])
@pytest.mark.parametrize("disturbed", [False, True])
def test_the_compiled_substep_gives_the_bits_of_the_numpy_rk4(
    nominal: VehicleParams, tau_s: float, disturbed: bool
) -> None:
    rng = np.random.default_rng(7)
    inertia = np.array([nominal.ixx_kg_m2, nominal.iyy_kg_m2, nominal.izz_kg_m2])
    u_max = np.array(nominal.u_max_rad_s)
    for _ in range(200):
        xi = rng.normal(0.0, 0.5, 12)
        xi[Z] = 10.0
        omega = u_max * rng.uniform(0.3, 0.9, 4)
        command = u_max * rng.uniform(0.3, 0.9, 4)
        gusts: tuple[GustEvent, ...] = ()
        extra = np.zeros(12)
        if disturbed:  # a pulse of force and torque acting over the substep
            force, torque = rng.normal(0.0, 1.0, 3), rng.normal(0.0, 0.01, 3)
            gusts = (GustEvent(0.0, 1.0, tuple(force), tuple(torque)),)
            extra[[XD, 3, ZD]] = force / nominal.mass_kg
            extra[[7, 9, 11]] = torque / inertia
        options = PlantOptions(substeps=1, motor_time_constant_s=tau_s, gusts=gusts)
        one = Plant(nominal, xi.copy(), options, omega_rad_s=omega.copy())
        one.advance(command, 0.005)
        x_ref, w_ref = _numpy_substep(xi, omega, command, tau_s, extra, 0.005, nominal)
        assert np.array_equal(one.state, x_ref)
        assert np.array_equal(one.omega_rad_s, w_ref)
