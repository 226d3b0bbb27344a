"""The model: Jacobians against finite differences, ZOH, and the paper's printed matrices."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard.config import Config, profile_config
from offboard.core.control.mpc import MPC, prediction_model
from offboard.core.model import (
    OUTPUT_STATE_INDEX,
    PAPER_A_PRINTED,
    PAPER_A_ROWS,
    PAPER_B,
    VehicleParams,
    discretise_zoh,
    dynamics,
    hover_trim,
    jacobians,
    linearise_hover,
    output_matrix,
)
from sim.plant import rk4_step

PARAMS = VehicleParams.from_config(Config().vehicle)


def test_hover_speed_and_trim_is_an_equilibrium() -> None:
    assert PARAMS.hover_speed_rad_s == pytest.approx(192.77, abs=0.01)
    xi, u = hover_trim(PARAMS, 10.0)
    np.testing.assert_allclose(dynamics(xi, u, PARAMS), 0.0, atol=1e-12)


def finite_difference(xi: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    eps = 1e-6
    a = np.column_stack(
        [
            (dynamics(xi + eps * e, u, PARAMS) - dynamics(xi - eps * e, u, PARAMS)) / (2 * eps)
            for e in np.eye(12)
        ]
    )
    b = np.column_stack(
        [
            (dynamics(xi, u + eps * e, PARAMS) - dynamics(xi, u - eps * e, PARAMS)) / (2 * eps)
            for e in np.eye(4)
        ]
    )
    return a, b


angles = st.floats(-1.0, 1.0)
rates = st.floats(-3.0, 3.0)
speeds = st.floats(50.0, 450.0)


@settings(max_examples=60, deadline=None)
@given(
    st.tuples(angles, angles, st.floats(-3.0, 3.0)),
    st.tuples(rates, rates, rates),
    st.tuples(speeds, speeds, speeds, speeds),
)
def test_jacobians_match_finite_differences(
    euler: tuple[float, float, float],
    euler_rates: tuple[float, float, float],
    omega: tuple[float, float, float, float],
) -> None:
    xi = np.zeros(12)
    xi[[6, 8, 10]] = euler
    xi[[7, 9, 11]] = euler_rates
    xi[[0, 1, 2, 3, 4, 5]] = [1.0, -0.5, 2.0, 0.3, 10.0, -0.2]
    u = np.array(omega)
    a, b = jacobians(xi, u, PARAMS)
    a_fd, b_fd = finite_difference(xi, u)
    np.testing.assert_allclose(a, a_fd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b, b_fd, rtol=1e-6, atol=1e-8)


def test_zoh_matches_integrating_the_linear_system() -> None:
    xi, u = hover_trim(PARAMS, 10.0)
    ac, bc = jacobians(xi, u, PARAMS)
    a, b = discretise_zoh(ac, bc, 0.05)
    x0 = np.random.default_rng(1).normal(size=12) * 0.1
    du = np.array([3.0, -2.0, 1.0, 0.5])
    # Integrate dx/dt = Ac x + Bc du with a fine RK4 over one period.
    x = x0.copy()
    h = 0.05 / 500
    for _ in range(500):
        k1 = ac @ x + bc @ du
        k2 = ac @ (x + h / 2 * k1) + bc @ du
        k3 = ac @ (x + h / 2 * k2) + bc @ du
        k4 = ac @ (x + h * k3) + bc @ du
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(a @ x0 + b @ du, x, rtol=1e-9, atol=1e-12)


def test_derived_a_equals_the_papers_printed_a_in_every_printed_entry() -> None:
    model = linearise_hover(PARAMS, 0.05, 10.0)
    printed = model.a[list(PAPER_A_ROWS)]
    np.testing.assert_array_equal(np.round(printed, 4), PAPER_A_PRINTED)


def test_derived_b_has_the_papers_sign_pattern() -> None:
    b = linearise_hover(PARAMS, 0.05, 10.0).b
    nonzero = PAPER_B != 0
    np.testing.assert_array_equal(np.sign(b[nonzero]), np.sign(PAPER_B[nonzero]))
    # Where the paper prints 0.0000 the derived entry rounds to zero at that precision too.
    assert np.all(np.abs(b[~nonzero]) < 5e-5)


def test_derived_b_magnitudes_differ_from_the_printed_ones_as_documented() -> None:
    b = linearise_hover(PARAMS, 0.05, 10.0).b
    assert b[5, 0] == pytest.approx(0.0013, abs=5e-5)  # paper prints 0.0021
    assert b[9, 2] == pytest.approx(0.0771, abs=5e-5)  # paper prints 0.0472


def test_the_papers_matrices_are_a_selectable_prediction_model() -> None:
    base = profile_config("paper")
    config = base.replace(mpc=dataclasses.replace(base.mpc, prediction_model="paper"))
    model = prediction_model(config)
    np.testing.assert_array_equal(model.b, PAPER_B)
    np.testing.assert_array_equal(model.a[list(PAPER_A_ROWS)], PAPER_A_PRINTED)
    assert model.a[7, 7] == 1.0
    mpc = MPC(config, clock=time.perf_counter)
    xi, u = hover_trim(PARAMS, 10.0)
    mpc.reset(xi, u)
    preview = np.zeros((70, 6))
    preview[:, 2] = 10.0
    preview[:, 0] = 1.0
    result = mpc.step(xi, preview)
    assert result.status.value == "optimal"
    assert result.u[2] > result.u[0]  # pitch nose-down to go forward: rear faster than front


def test_rk4_plant_agrees_with_the_linear_model_near_hover() -> None:
    model = linearise_hover(PARAMS, 0.05, 10.0)
    xi, u = hover_trim(PARAMS, 10.0)
    du = np.array([1.0, 0.0, -1.0, 0.0])
    x = xi.copy()
    for _ in range(10):
        x = rk4_step(x, u + du, 0.005, PARAMS)
    # Agreement to first order: the residual is the second-order b du^2 thrust term.
    np.testing.assert_allclose(x - xi, model.b @ du, atol=1e-5)


def test_outputs_are_every_other_state() -> None:
    # The MPC's hot path reads y = C xi as xi[0::2]; that relies on this layout.
    assert tuple(range(12))[0::2] == OUTPUT_STATE_INDEX
    xi = np.arange(12.0)
    np.testing.assert_array_equal(output_matrix() @ xi, xi[0::2])
