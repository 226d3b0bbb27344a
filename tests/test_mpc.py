"""The condensed MPC: closed form, prediction, constraints and every rung of the ladder."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard.config import Config, profile_config
from offboard.core.control import _tick
from offboard.core.control.base import ControlInputError, ControlStatus
from offboard.core.control.mpc import MPC, TRANSLATION, CondensedPrediction, prediction_model
from offboard.core.control.qp import DaqpSolver, QPSolution
from offboard.core.model import PHI, THETA, FloatArray, VehicleParams, hover_trim
from offboard.errors import SolverError

CONFIG = profile_config("paper")
PARAMS = VehicleParams.from_config(CONFIG.vehicle)
FIVE_DEG = math.radians(5.0)


def hold_preview(x: float = 0.0, y: float = 0.0, z: float = 10.0, n: int = 70) -> FloatArray:
    r = np.zeros((n, 6))
    r[:, 0], r[:, 1], r[:, 2] = x, y, z
    return r


def unconstrained_config() -> Config:
    return CONFIG.replace(mpc=dataclasses.replace(CONFIG.mpc, output_constraints=()))


def test_unconstrained_step_equals_the_closed_form() -> None:
    config = unconstrained_config()
    mpc = MPC(config, clock=time.perf_counter)
    xi, u = hover_trim(PARAMS, 10.0)
    xi[1] = 0.2  # moving forward, so Delta x(k) is not zero
    mpc.reset(xi, u)
    preview = hold_preview(x=0.3, y=-0.2, z=10.1)
    result = mpc.step(xi, preview)

    # Closed form of the paper, built independently of the MPC's factorisation.
    model = prediction_model(config)
    pred = CondensedPrediction.build(model, 70, 5)
    dx = xi - np.linalg.solve(model.a, xi - model.xi_bar) - model.xi_bar  # as reset() reconstructs
    f_free = pred.s_dx @ dx + pred.gamma @ (model.c @ xi)
    wy = np.diag(np.tile(config.mpc.output_weights, 70).astype(float))
    wu = np.diag(np.tile(config.mpc.input_weights, 5))
    g = pred.g
    du_star = np.linalg.solve(g.T @ wy @ g + wu, g.T @ wy @ (preview.ravel() - f_free))

    assert result.status is ControlStatus.OPTIMAL
    np.testing.assert_allclose(result.u, u + du_star[:4], rtol=0, atol=1e-6)
    assert result.predicted_outputs is not None
    np.testing.assert_allclose(
        result.predicted_outputs.ravel(), g @ du_star + f_free, rtol=0, atol=1e-6
    )


@pytest.mark.parametrize("move_steps", [(), (0, 2, 4, 8, 16)])
@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.floats(-5, 5), min_size=20, max_size=20),
    st.lists(st.floats(-0.2, 0.2), min_size=12, max_size=12),
)
def test_condensed_prediction_equals_rolling_the_incremental_model(
    move_steps: tuple[int, ...], moves: list[float], dx_list: list[float]
) -> None:
    model = prediction_model(CONFIG)
    pred = CondensedPrediction.build(model, 70, 5, move_steps)
    du = np.array(moves)
    dx = np.array(dx_list)
    y = model.c @ (model.xi_bar + np.arange(12) * 0.01)
    starts = list(move_steps or range(5))
    rolled = []
    d_state, out = dx.copy(), y.copy()
    for i in range(70):
        j = starts.index(i) if i in starts else None  # the move made at step i, if any
        d_u = du[4 * j : 4 * j + 4] if j is not None else np.zeros(4)
        d_state = model.a @ d_state + model.b @ d_u
        out = out + model.c @ d_state
        rolled.append(out)
    np.testing.assert_allclose(pred.predict(du, dx, y), np.concatenate(rolled), atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(
    st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(0, 30)),
    st.tuples(st.floats(-4, 4), st.floats(-4, 4), st.floats(-30, 30)),
    st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-2, 2)),
)
def test_returned_plan_satisfies_every_constraint(
    target: tuple[float, float, float],
    attitude_deg: tuple[float, float, float],
    velocity: tuple[float, float, float],
) -> None:
    mpc = MPC(CONFIG, clock=time.perf_counter)
    xi, u = hover_trim(PARAMS, 10.0)
    xi[[PHI, THETA, 10]] = np.radians(attitude_deg)
    xi[[1, 3, 5]] = velocity
    mpc.reset(xi, u)
    result = mpc.step(xi, hold_preview(*target))
    assert result.status is ControlStatus.OPTIMAL
    assert result.planned_inputs is not None
    assert result.predicted_outputs is not None
    tol = 1e-5
    assert np.all(result.planned_inputs >= PARAMS.u_min_rad_s - tol)
    assert np.all(result.planned_inputs <= PARAMS.u_max_rad_s + tol)
    np.testing.assert_allclose(result.u, result.planned_inputs[0])
    angles = result.predicted_outputs[:, 3:5]
    assert np.all(np.abs(angles) <= FIVE_DEG + tol)


def test_roll_outside_the_band_returns_relaxed_with_a_finite_command() -> None:
    mpc = MPC(CONFIG, clock=time.perf_counter)
    xi, u = hover_trim(PARAMS, 10.0)
    # 30 deg and rolling away at 5 rad/s: even full differential thrust cannot bring the
    # predicted roll into the band at k+1, so the hard QP has no feasible point.
    xi[PHI] = math.radians(30.0)
    xi[7] = 5.0
    mpc.reset(xi, u)
    result = mpc.step(xi, hold_preview())
    assert result.status is ControlStatus.RELAXED
    assert result.slack > 0.0
    assert np.all(np.isfinite(result.u))
    assert np.all(result.u >= PARAMS.u_min_rad_s)
    assert np.all(result.u <= PARAMS.u_max_rad_s)
    assert result.u[3] < result.u[1]  # motor 4 (left) slower than 2 (right): roll back


class FailingSolver(DaqpSolver):
    """The real DAQP backend that starts raising after ``ok_solves`` solves."""

    def __init__(self, ok_solves: int):
        super().__init__()
        self.remaining = ok_solves

    def solve(self, f: FloatArray, lower: FloatArray, upper: FloatArray) -> QPSolution:
        if self.remaining <= 0:
            raise SolverError("failed", "injected solver failure")
        self.remaining -= 1
        return super().solve(f, lower, upper)


@pytest.mark.parametrize("profile", ["paper", "flight"])
def test_solver_failure_shifts_the_previous_plan_then_falls_back_to_lqr(profile: str) -> None:
    config = profile_config(profile).replace(controller="mpc")
    mpc_config = dataclasses.replace(config.mpc, max_shifted_ticks=6, motor_time_constant_s=0.0)
    config = config.replace(mpc=mpc_config)
    mpc = MPC(config, clock=time.perf_counter, solver=FailingSolver(ok_solves=1))
    xi, u = hover_trim(PARAMS, 10.0)
    mpc.reset(xi, u)
    preview = hold_preview(x=5.0, n=mpc.horizon)
    first = mpc.step(xi, preview)
    assert first.status is ControlStatus.OPTIMAL
    assert first.planned_inputs is not None
    # the plan's input on step k: its latest move at or before k (moves one step apart on
    # the paper profile; at steps 0, 2, 4, 8, 16 with the flight profile's move blocking)
    steps = mpc.move_steps
    statuses = []
    for k in range(1, 10):
        result = mpc.step(xi, preview)
        statuses.append(result.status)
        if result.status is ControlStatus.SHIFTED:
            held = max(j for j, step in enumerate(steps) if step <= k)
            np.testing.assert_allclose(result.u, first.planned_inputs[held])
        assert "injected" in result.reason
        assert np.all(result.u >= PARAMS.u_min_rad_s)
        assert np.all(result.u <= PARAMS.u_max_rad_s)
    assert statuses[:6] == [ControlStatus.SHIFTED] * 6
    assert statuses[6:] == [ControlStatus.FALLBACK] * 3


def test_failure_without_any_plan_goes_straight_to_fallback() -> None:
    mpc = MPC(CONFIG, clock=time.perf_counter, solver=FailingSolver(ok_solves=0))
    xi, u = hover_trim(PARAMS, 10.0)
    mpc.reset(xi, u)
    assert mpc.step(xi, hold_preview()).status is ControlStatus.FALLBACK


def test_a_deadline_overrun_counts_as_a_failure() -> None:
    ticks = iter(np.arange(0.0, 100.0, 0.5))  # every clock read is 0.5 s later
    mpc = MPC(CONFIG, clock=lambda: float(next(ticks)))
    xi, u = hover_trim(PARAMS, 10.0)
    mpc.reset(xi, u)
    result = mpc.step(xi, hold_preview(x=1.0))
    assert result.status is ControlStatus.FALLBACK
    assert "deadline" in result.reason


def test_recovery_after_failure_returns_to_optimal() -> None:
    solver = FailingSolver(ok_solves=1)
    mpc = MPC(CONFIG, clock=time.perf_counter, solver=solver)
    xi, u = hover_trim(PARAMS, 10.0)
    mpc.reset(xi, u)
    mpc.step(xi, hold_preview())
    assert mpc.step(xi, hold_preview()).status is ControlStatus.SHIFTED
    solver.remaining = 10
    assert mpc.step(xi, hold_preview()).status is ControlStatus.OPTIMAL


def test_bad_inputs_are_refused() -> None:
    mpc = MPC(CONFIG, clock=time.perf_counter)
    xi, u = hover_trim(PARAMS, 10.0)
    mpc.reset(xi, u)
    bad = xi.copy()
    bad[0] = math.nan
    with pytest.raises(ControlInputError):
        mpc.step(bad, hold_preview())
    with pytest.raises(ControlInputError):
        mpc.step(xi, hold_preview(n=69))


def test_yaw_reference_is_tracked_the_short_way_round() -> None:
    mpc = MPC(CONFIG, clock=time.perf_counter)
    xi, u = hover_trim(PARAMS, 10.0)
    xi[10] = math.radians(179.0)
    mpc.reset(xi, u)
    preview = hold_preview()
    preview[:, 5] = math.radians(-179.0)  # 2 degrees away, not 358
    result = mpc.step(xi, preview)
    # Yaw increases (psid row of B: +motors 1,3): 1 and 3 speed up a little, not a full turn.
    assert result.u[0] > result.u[1]
    assert abs(result.u[0] - result.u[1]) < 40.0


def test_a_heading_crossing_180_degrees_is_a_small_increment() -> None:
    mpc = MPC(CONFIG, clock=time.perf_counter)
    xi, u = hover_trim(PARAMS, 10.0)
    xi[10] = math.pi - 0.001
    xi[11] = 0.03  # turning slowly left
    preview = hold_preview()
    preview[:, 5] = math.pi - 0.001
    mpc.reset(xi, u)
    mpc.step(xi, preview)
    crossed = xi.copy()
    crossed[10] = -math.pi + 0.0005  # 1.5 mrad later, wrapped by MAVLink to -pi
    result = mpc.step(crossed, preview)
    assert result.status is ControlStatus.OPTIMAL
    # A small yaw correction, not full bang-bang on the yaw pairs.
    assert np.max(np.abs(result.u - u)) < 15.0


# ------------------------------------------------------------- the increment observer
def observer_mpc(gain: float) -> MPC:
    config = CONFIG.replace(mpc=dataclasses.replace(CONFIG.mpc, translation_increment_gain=gain))
    return MPC(config, clock=time.perf_counter)


def test_the_increment_observer_blends_the_measured_and_the_predicted_increment() -> None:
    mpc = observer_mpc(0.4)
    xi, u = hover_trim(PARAMS, 10.0)
    mpc.reset(xi, u)
    first = mpc.step(xi, hold_preview(x=1.0))
    moved = first.u - u  # the move the model carries into the next increment
    measured = xi.copy()
    measured[[0, 1, 2, 5]] += [0.03, -0.02, 0.01, 0.02]  # x, xd, y, zd jump (noise)
    measured[[PHI, THETA]] += 0.01  # attitude: passed as measured
    model = mpc.model
    predicted = model.a @ np.zeros(12) + model.b @ moved  # Delta x(k-1) = 0 from the hover
    expected = measured.copy()
    expected[:6] = xi[:6] + 0.4 * (measured[:6] - xi[:6]) + 0.6 * predicted[:6]
    np.testing.assert_allclose(mpc.observed_state(measured), expected, atol=1e-12)
    # the paper's gain 1 feeds on the measured state itself
    plain = observer_mpc(1.0)
    assert plain.increment_gain is None


def test_the_increment_observer_converges_to_a_constant_measured_state() -> None:
    # offset-free: a vehicle held still where the model says it should move (the model's
    # error) is seen where it is, not where the model would put it
    mpc = observer_mpc(0.5)
    xi, u = hover_trim(PARAMS, 10.0)
    mpc.reset(xi, u)
    held = xi.copy()
    held[[0, 2, 4]] += [0.5, -0.3, 0.2]
    for _ in range(200):
        seen = mpc.observed_state(held)
        mpc.step(held, hold_preview(0.5, -0.3, 10.2))
    np.testing.assert_allclose(seen[:6], held[:6], atol=1e-6)


def _numpy_observed(mpc: MPC, state: FloatArray) -> FloatArray:
    """MPC.observed_state's numpy formula (its docstring), as the batched path computes it."""
    g = mpc.increment_gain
    assert g is not None
    out = state.copy()
    out[TRANSLATION] *= g
    out[TRANSLATION] += mpc._observer_in @ mpc._observer_t
    out[TRANSLATION] += mpc._x_prev[TRANSLATION] * (1.0 - g)
    return out


def test_the_compiled_increment_observer_equals_the_numpy_formula() -> None:
    mpc = observer_mpc(0.4)
    rng = np.random.default_rng(7)
    n_x = mpc._x_prev.size
    for _ in range(200):
        state = rng.normal(size=n_x) * rng.choice([1e-3, 1.0, 1e3])
        mpc._x_prev[:] = rng.normal(size=n_x) * 10.0
        mpc._observer_in[:] = rng.normal(size=mpc._observer_in.size) * rng.choice([1e-3, 1.0])
        expected = _numpy_observed(mpc, state)
        kept = state.copy()
        seen = mpc.observed_state(state)
        np.testing.assert_array_equal(state, kept)  # the measured state is left alone
        assert seen is not state
        np.testing.assert_array_equal(seen[6:], state[6:])  # bitwise: passed as measured
        scale = np.abs(state[:6]) + np.abs(mpc._x_prev[:6]) + 1.0
        np.testing.assert_allclose(seen[:6] / scale, expected[:6] / scale, rtol=0, atol=1e-12)
        # in place over the state itself, and the same arithmetic as the fresh array
        inplace = state.copy()
        _tick.observe(inplace, inplace, mpc._x_prev, mpc._observer_in, mpc._observer_t, 0.4)
        np.testing.assert_array_equal(inplace, seen)
    # a non-finite state passes through (the tick refuses it)
    state = np.zeros(n_x)
    state[1] = np.nan
    assert np.isnan(mpc.observed_state(state)[1])
    with pytest.raises(ValueError, match="observe"):
        _tick.observe(
            np.zeros(3), np.zeros(n_x), mpc._x_prev, mpc._observer_in, mpc._observer_t, 0.4
        )


def test_a_tick_records_its_increment_and_move_for_the_observer() -> None:
    mpc = observer_mpc(0.4)
    xi, u = hover_trim(PARAMS, 10.0)
    mpc.reset(xi, u)
    mpc.step(xi, hold_preview(x=1.0))
    moved = xi.copy()
    moved[[0, 2]] += [0.01, -0.02]
    expected_xi = mpc.observed_state(moved)
    u_prev = mpc.u_prev
    result = mpc.step(moved, hold_preview(x=1.0))
    np.testing.assert_array_equal(mpc._x_prev, expected_xi)  # x(k-1): the observed state
    np.testing.assert_array_equal(mpc._dx_prev, result.prediction.free[:12])
    np.testing.assert_array_equal(mpc._move_prev, result.u - u_prev)
