"""The PID and backstepping baselines: mixer, control laws, factory and config sections."""

from __future__ import annotations

import dataclasses
import itertools
import math
import time

import numpy as np
import pytest

from offboard.config import BacksteppingConfig, Config, PIDConfig, config_from_mapping
from offboard.core.control.backstepping import Backstepping, backstep
from offboard.core.control.base import ControlInputError, ControlStatus
from offboard.core.control.factory import make_controller
from offboard.core.control.mixer import mix, squared_speeds
from offboard.core.control.mpc import MPC
from offboard.core.control.pid import PIDStabiliser
from offboard.core.model import (
    PHI,
    PHID,
    PSI,
    PSID,
    THETA,
    THETAD,
    XD,
    YD,
    ZD,
    VehicleParams,
    dynamics,
    hover_trim,
)
from offboard.core.reference import Hold, preview
from offboard.errors import ConfigError

PARAMS = VehicleParams.from_config(Config().vehicle)


def _wrench_from_dynamics(omega: np.ndarray) -> tuple[float, float, float, float]:
    """(thrust, roll, pitch, yaw torques) recovered from the model's accelerations at rest."""
    xi, _ = hover_trim(PARAMS)
    d = dynamics(xi, omega, PARAMS)
    thrust = PARAMS.mass_kg * (d[ZD] + PARAMS.gravity_m_s2)
    return (
        thrust,
        d[PHID] * PARAMS.ixx_kg_m2,
        d[THETAD] * PARAMS.iyy_kg_m2,
        d[PSID] * PARAMS.izz_kg_m2,
    )


@pytest.mark.parametrize(
    "wrench",
    [(39.24, 0.0, 0.0, 0.0), (60.0, 1.5, -2.0, 0.05), (30.0, -3.0, 0.5, -0.02)],
)
def test_mixer_inverts_the_model_motor_layout(wrench: tuple[float, float, float, float]) -> None:
    omega = mix(*wrench, PARAMS)
    np.testing.assert_allclose(_wrench_from_dynamics(omega), wrench, rtol=1e-9, atol=1e-9)


def test_mixer_signs_follow_the_motor_layout() -> None:
    hover_w2 = PARAMS.hover_speed_rad_s**2
    w2 = squared_speeds(PARAMS.mass_kg * PARAMS.gravity_m_s2, 1.0, 0.0, 0.0, PARAMS)
    assert w2[3] > hover_w2 > w2[1]  # positive roll torque: left motor (4) up, right (2) down
    w2 = squared_speeds(PARAMS.mass_kg * PARAMS.gravity_m_s2, 0.0, 1.0, 0.0, PARAMS)
    assert w2[2] > hover_w2 > w2[0]  # positive pitch torque: rear motor (3) up, front down


def test_mixer_saturates_each_motor_to_its_own_limit() -> None:
    limited = dataclasses.replace(
        PARAMS, motor_max_rad_s=(471.0, 471.0, 2700 * 2 * math.pi / 60, 471.0)
    )
    omega = mix(250.0, 0.0, 10.0, 0.0, limited)
    np.testing.assert_array_less(omega, np.asarray(limited.motor_max_rad_s) + 1e-9)
    assert omega[2] == pytest.approx(limited.motor_max_rad_s[2])
    assert mix(-10.0, 0.0, 0.0, 0.0, PARAMS).tolist() == [0.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("kind", ["pid", "backstepping"])
def test_baseline_at_hover_commands_hover_speed(kind: str) -> None:
    config = Config().replace(controller=kind)
    controller = make_controller(config, time.perf_counter)
    xi, u = hover_trim(PARAMS)
    controller.reset(xi, u)
    r = preview(Hold((0.0, 0.0, 10.0)), 0.0, 0.05, controller.horizon)
    result = controller.step(xi, r)
    assert result.status is ControlStatus.DIRECT
    np.testing.assert_allclose(result.u, PARAMS.hover_speed_rad_s, rtol=1e-9)


def test_factory_builds_the_selected_controller() -> None:
    assert isinstance(make_controller(Config(controller="mpc"), time.perf_counter), MPC)
    assert isinstance(make_controller(Config(controller="pid"), time.perf_counter), PIDStabiliser)
    assert isinstance(
        make_controller(Config(controller="backstepping"), time.perf_counter), Backstepping
    )


@pytest.mark.parametrize("kind", ["pid", "backstepping"])
def test_baselines_reject_malformed_inputs(kind: str) -> None:
    controller = make_controller(Config().replace(controller=kind), time.perf_counter)
    xi, _ = hover_trim(PARAMS)
    good = np.zeros((controller.horizon, 6))
    with pytest.raises(ControlInputError):
        controller.step(np.full(12, np.nan), good)
    with pytest.raises(ControlInputError):
        controller.step(xi, np.zeros((controller.horizon, 5)))
    with pytest.raises(ControlInputError):
        controller.step(xi, np.full((controller.horizon, 6), np.inf))


def test_backstep_law_closes_a_double_integrator_with_decreasing_lyapunov() -> None:
    alphas = (2.0, 3.0)
    pos, vel, dt = 1.0, -0.5, 1e-3
    lyapunov = []
    for _ in range(5000):
        accel = backstep(pos, vel, 0.0, 0.0, 0.0, alphas)
        z1 = -pos
        z2 = vel - alphas[0] * z1
        lyapunov.append(0.5 * (z1 * z1 + z2 * z2))
        pos, vel = pos + dt * vel, vel + dt * accel
    assert abs(pos) < 1e-3
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(lyapunov))


def test_backstep_law_equals_the_documented_pd_form() -> None:
    a1, a2 = 1.3, 2.1
    e, rate = 0.7, -0.4
    # x1_d = 0: x1'' = (1 + a1 a2) (0 - x1) - (a1 + a2) x1'
    expected = (1 + a1 * a2) * (-e) - (a1 + a2) * rate
    assert backstep(e, rate, 0.0, 0.0, 0.0, (a1, a2)) == pytest.approx(expected)


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, -120.0])
def test_backstepping_virtual_attitude_points_thrust_along_the_demand(yaw_deg: float) -> None:
    controller = Backstepping(Config())
    xi, u = hover_trim(PARAMS)
    xi[PSI] = math.radians(yaw_deg)
    weight = PARAMS.mass_kg * PARAMS.gravity_m_s2
    accel = (1.2, -0.8)
    phi_d, theta_d = controller.virtual_attitude(xi, accel[0], accel[1], weight)
    tilted = xi.copy()
    tilted[PHI], tilted[THETA] = phi_d, theta_d
    d = dynamics(tilted, u, PARAMS)
    np.testing.assert_allclose([d[XD], d[YD]], accel, rtol=1e-9, atol=1e-12)


def test_backstepping_virtual_tilt_is_clipped() -> None:
    controller = Backstepping(Config())
    xi, _ = hover_trim(PARAMS)
    phi_d, theta_d = controller.virtual_attitude(xi, 100.0, 100.0, 40.0)
    limit = math.radians(Config().backstepping.max_tilt_deg)
    assert abs(phi_d) <= limit + 1e-12
    assert abs(theta_d) <= limit + 1e-12


def test_pid_integrators_only_accumulate_inside_their_zone() -> None:
    controller = PIDStabiliser(Config())
    xi, u = hover_trim(PARAMS)
    controller.reset(xi, u)
    far = preview(Hold((0.0, 0.0, 20.0)), 0.0, 0.05, 1)
    hover_far = controller.step(xi, far).u
    controller.step(xi, far)
    np.testing.assert_allclose(controller.step(xi, far).u, hover_far)  # no windup 10 m away
    near = preview(Hold((0.0, 0.0, 10.5)), 0.0, 0.05, 1)
    first = controller.step(xi, near).u
    assert controller.step(xi, near).u[0] > first[0]  # 0.5 m away: the integral grows


def test_baseline_gains_load_from_yaml_mapping_and_are_validated() -> None:
    config = config_from_mapping(
        {
            "controller": "backstepping",
            "pid": {"altitude_gains": [1.0, 0.0, 2.0]},
            "backstepping": {"max_tilt_deg": 20.0},
        }
    )
    assert config.pid == PIDConfig(altitude_gains=(1.0, 0.0, 2.0))
    assert config.backstepping == BacksteppingConfig(max_tilt_deg=20.0)
    with pytest.raises(ConfigError, match=r"backstepping\.x_alphas"):
        config_from_mapping({"backstepping": {"x_alphas": [1.0, -1.0]}})
    with pytest.raises(ConfigError, match=r"pid\.roll_pitch_gains"):
        config_from_mapping({"pid": {"roll_pitch_gains": [0.0, 1.0, 1.0]}})
