"""The compiled per-tick arithmetic (offboard.core.control._tick) against numpy formulas.

Random matrices with all-zero columns exercise the column dropping; the yaw handling is
checked against offboard.core.frames.wrap_pi bit for bit; every refused input leaves every
buffer as it was.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard.config import profile_config
from offboard.core.control import _tick
from offboard.core.control.base import ControlInputError, ControlStatus
from offboard.core.control.mpc import MPC
from offboard.core.frames import wrap_pi
from offboard.core.model import OUTPUT_STATE_INDEX, PSI, FloatArray, VehicleParams, hover_trim

N_STATES, N_IN, N_OUT, YAW_OUT = 12, 4, 6, 5

angles = st.floats(-50.0, 50.0, allow_nan=False)


@given(st.one_of(angles, st.sampled_from([0.0, math.pi, -math.pi, 3 * math.pi, -1e-300])))
def test_wrap_pi_is_the_python_one_bit_for_bit(angle: float) -> None:
    assert _tick.wrap_pi(angle) == wrap_pi(angle)


class Kernel:
    """A Tick over random matrices (with zero columns), plus the numpy reference."""

    def __init__(self, seed: int, horizon: int = 7, moves: int = 3, n_out_rows: int = 5):
        rng = np.random.default_rng(seed)
        self.horizon = horizon
        nu = moves * N_IN
        nb = nu + n_out_rows
        self.k = rng.normal(size=(nu, N_STATES + N_OUT + horizon * N_OUT))
        self.k[:, rng.choice(self.k.shape[1], 5, replace=False)] = 0.0
        self.bound_map = rng.normal(size=(nb, N_IN + N_STATES + N_OUT))
        self.bound_map[:, [1, 7, 20]] = 0.0
        self.lower0 = rng.normal(size=nb) - 5.0
        self.upper0 = rng.normal(size=nb) + 5.0
        self.u_min = np.full(N_IN, 100.0)
        self.u_max = np.full(N_IN, 400.0)
        self.v = np.zeros(N_IN + self.k.shape[1])
        self.v[:N_IN] = rng.uniform(100.0, 400.0, N_IN)
        self.x_prev = rng.normal(size=N_STATES)
        self.f = np.zeros(nu)
        self.lower = np.zeros(nb)
        self.upper = np.zeros(nb)
        self.args: dict[str, object] = {
            "k": self.k,
            "bound_map": self.bound_map,
            "lower0": self.lower0,
            "upper0": self.upper0,
            "output_state": OUTPUT_STATE_INDEX,
            "yaw_state": PSI,
            "yaw_output": YAW_OUT,
            "u_min": self.u_min,
            "u_max": self.u_max,
            "v": self.v,
            "x_prev": self.x_prev,
            "f": self.f,
            "lower": self.lower,
            "upper": self.upper,
        }
        self.tick = _tick.Tick(**self.args)  # type: ignore[arg-type]

    def expected(
        self, state: FloatArray, preview: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(v, f, lower, upper) by the formulas of _tick.c's header, in numpy."""
        dx = state - self.x_prev
        dx[PSI] = wrap_pi(float(dx[PSI]))
        y = state[list(OUTPUT_STATE_INDEX)]
        r = preview.copy()
        offset = float(state[PSI] - preview[0, YAW_OUT])
        r[:, YAW_OUT] += offset - wrap_pi(offset)
        v = np.concatenate([self.v[:N_IN], dx, y, r.ravel()])
        f = self.k @ v[N_IN:]
        shift = self.bound_map @ v[: N_IN + N_STATES + N_OUT]
        return v, f, self.lower0 - shift, self.upper0 - shift

    def buffers(self) -> list[FloatArray]:
        return [b.copy() for b in (self.v, self.x_prev, self.f, self.lower, self.upper)]


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    psi=angles,
    psi_prev=angles,
    turns=st.integers(-3, 3),
    yaw_ref=st.floats(-math.pi, math.pi),
)
def test_prepare_equals_the_numpy_formulas(
    seed: int, psi: float, psi_prev: float, turns: int, yaw_ref: float
) -> None:
    kernel = Kernel(seed)
    rng = np.random.default_rng(seed + 1)
    state = rng.normal(size=N_STATES)
    state[PSI] = psi
    kernel.x_prev[PSI] = psi_prev
    preview = rng.normal(size=(kernel.horizon, N_OUT))
    preview[:, YAW_OUT] = yaw_ref + 2 * math.pi * turns + 0.01 * np.arange(kernel.horizon)
    v, f, lower, upper = kernel.expected(state, preview)

    assert kernel.tick.prepare(state, preview) == _tick.PREPARE_OK

    np.testing.assert_allclose(kernel.v, v, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kernel.f, f, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(kernel.lower, lower, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(kernel.upper, upper, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(kernel.x_prev, state)  # committed as the next x(k-1)


def test_the_yaw_increment_and_the_reference_take_the_short_way_round() -> None:
    kernel = Kernel(3)
    state = np.zeros(N_STATES)
    state[PSI] = -math.pi + 0.001
    kernel.x_prev[:] = 0.0
    kernel.x_prev[PSI] = math.pi - 0.002
    preview = np.zeros((kernel.horizon, N_OUT))
    preview[:, YAW_OUT] = math.pi - 0.01  # 0.011 rad behind, across the cut
    assert kernel.tick.prepare(state, preview) == _tick.PREPARE_OK
    dx_psi = kernel.v[N_IN + PSI]
    assert dx_psi == pytest.approx(0.003, abs=1e-12)
    ref_yaw = kernel.v[N_IN + N_STATES + N_OUT :].reshape(-1, N_OUT)[:, YAW_OUT]
    np.testing.assert_allclose(ref_yaw, -math.pi - 0.01, atol=1e-12)


def _bad_inputs(horizon: int) -> list[tuple[object, object, int]]:
    good_state, good_preview = np.zeros(N_STATES), np.zeros((horizon, N_OUT))
    nan_state = good_state.copy()
    nan_state[3] = math.nan
    inf_preview = good_preview.copy()
    inf_preview[-1, -1] = math.inf
    return [
        (np.zeros(N_STATES - 1), good_preview, _tick.BAD_STATE),
        (np.zeros(N_STATES, dtype=np.int64), good_preview, _tick.BAD_STATE),
        (np.zeros(2 * N_STATES)[::2], good_preview, _tick.BAD_STATE),  # not contiguous
        ([0.0] * N_STATES, good_preview, _tick.BAD_STATE),  # no buffer
        (good_state, np.zeros((horizon - 1, N_OUT)), _tick.BAD_PREVIEW),
        (good_state, np.zeros((horizon, N_OUT + 1)), _tick.BAD_PREVIEW),
        (good_state, np.zeros(horizon * N_OUT), _tick.BAD_PREVIEW),
        (good_state, np.zeros((N_OUT, horizon)).T, _tick.BAD_PREVIEW),  # Fortran order
        (nan_state, good_preview, _tick.NOT_FINITE_STATE),
        (good_state, inf_preview, _tick.NOT_FINITE_PREVIEW),
    ]


@pytest.mark.parametrize("case", range(10))
def test_refused_inputs_return_their_code_and_change_nothing(case: int) -> None:
    kernel = Kernel(5)
    state, preview, code = _bad_inputs(kernel.horizon)[case]
    before = kernel.buffers()
    assert kernel.tick.prepare(state, preview) == code  # type: ignore[arg-type]
    for was, now in zip(before, kernel.buffers(), strict=True):
        np.testing.assert_array_equal(was, now)


def test_output_state_takes_any_integers_and_only_integers() -> None:
    kernel = Kernel(11)
    as_numpy = np.asarray(OUTPUT_STATE_INDEX, dtype=np.int32)
    tick = _tick.Tick(**{**kernel.args, "output_state": as_numpy})  # type: ignore[arg-type]
    assert tick.horizon == kernel.horizon
    with pytest.raises(TypeError):
        _tick.Tick(**{**kernel.args, "output_state": (0, 2, 4.5, 6, 8, 10)})  # type: ignore[arg-type]


def test_commit_adds_the_first_move_and_clips_to_the_motor_limits() -> None:
    kernel = Kernel(7)
    kernel.v[:N_IN] = [150.0, 390.0, 110.0, 250.0]
    du = np.zeros(kernel.f.size)
    du[:N_IN] = [10.0, 20.0, -30.0, 0.5]
    du[N_IN:] = 1e6  # later moves do not touch u(k)
    kernel.tick.commit(du)
    np.testing.assert_array_equal(kernel.v[:N_IN], [160.0, 400.0, 100.0, 250.5])
    with pytest.raises(ValueError, match="du"):
        kernel.tick.commit(np.zeros(kernel.f.size + 1))


def test_inconsistent_construction_is_refused() -> None:
    kernel = Kernel(9)
    args = kernel.args
    read_only = kernel.v.copy()
    read_only.flags.writeable = False
    for key, value, message in [
        ("lower0", kernel.lower0[:-1], "lower0"),
        ("v", kernel.v[:-1], "v: expected"),
        ("v", read_only, "read-only"),
        ("f", np.zeros(kernel.f.size, dtype=np.float32), "f: expected"),
        ("output_state", (0, 2, 4, 6, 8, 12), "output_state"),
        ("yaw_output", N_OUT, "yaw"),
        ("u_min", np.zeros(N_IN + 1), "u_min"),
        ("k", kernel.k[:, : N_STATES + N_OUT].copy(), "inconsistent"),  # horizon 0
        ("k", kernel.k[: N_IN - 1].copy(), "at least p rows"),
    ]:
        with pytest.raises(ValueError, match=message):
            _tick.Tick(**{**args, key: value})  # type: ignore[arg-type]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), open_rows=st.integers(0, 4))
def test_residual_equals_the_numpy_formula(seed: int, open_rows: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(9, 6))
    a[:, 2] = 0.0
    x = rng.normal(size=6)
    ax = a @ x
    lower = ax + rng.normal(scale=0.1, size=9)
    upper = lower + np.abs(rng.normal(size=9))
    lower[:open_rows] = -math.inf
    upper[9 - open_rows :] = math.inf
    expected = max(0.0, float(np.max(np.maximum(lower - ax, ax - upper))))
    residual = _tick.Residual(a)
    assert (residual.rows, residual.columns) == (9, 6)
    assert residual.max_violation(x, lower, upper) == pytest.approx(expected, abs=1e-12)


def test_residual_flags_non_finite_solutions_and_nan_bounds() -> None:
    residual = _tick.Residual(np.eye(3))
    bounds = np.zeros(3), np.ones(3)
    assert residual.max_violation(np.array([0.5, math.nan, 0.5]), *bounds) == math.inf
    assert residual.max_violation(np.array([0.5, 0.5, -math.inf]), *bounds) == math.inf
    assert math.isnan(
        residual.max_violation(np.full(3, 0.5), np.array([0, math.nan, 0]), bounds[1])
    )
    with pytest.raises(ValueError, match="x"):
        residual.max_violation(np.zeros(4), *bounds)


def two_mpcs_at_hover() -> tuple[MPC, MPC, FloatArray, FloatArray]:
    """Two identical MPCs reset at hover at 10 m, the state, and a 1 m x step preview."""
    config = profile_config("paper")
    xi, u = hover_trim(VehicleParams.from_config(config.vehicle), 10.0)
    preview = np.zeros((70, 6))
    preview[:, 2] = 10.0
    preview[:, 0] = 1.0
    pair = MPC(config, clock=time.perf_counter), MPC(config, clock=time.perf_counter)
    for mpc in pair:
        mpc.reset(xi, u)
    return pair[0], pair[1], xi, preview


def test_a_refused_step_leaves_the_mpc_as_it_was() -> None:
    flown, fresh, xi, preview = two_mpcs_at_hover()
    bad = preview.copy()
    bad[30, 1] = math.nan
    with pytest.raises(ControlInputError, match="70 x 6"):
        flown.step(xi, bad)
    with pytest.raises(ControlInputError, match="12-vector"):
        flown.step(np.full(12, math.inf), preview)
    a, b = flown.step(xi, preview), fresh.step(xi, preview)
    assert a.status is b.status is ControlStatus.OPTIMAL
    np.testing.assert_array_equal(a.u, b.u)


def test_a_list_state_and_preview_are_accepted() -> None:
    as_arrays, as_lists, xi, preview = two_mpcs_at_hover()
    a = as_arrays.step(xi, preview)
    b = as_lists.step(xi.tolist(), preview.tolist())  # type: ignore[arg-type]
    np.testing.assert_array_equal(a.u, b.u)
