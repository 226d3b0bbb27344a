"""Delay compensation and the rotor-lag (16-state) prediction: each against an independent
reference (numerical integration of the same model, the nonlinear RK4 plant), then flown."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from offboard.config import Config, profile_config
from offboard.config.schema import MPCConfig, OutputConstraint
from offboard.core.control.base import ControlResult
from offboard.core.control.compensation import QUANTUM_S, DelayCompensator
from offboard.core.control.flight import make_flight_controller
from offboard.core.control.mpc import MPC, CondensedPrediction, MPCPrediction, prediction_model
from offboard.core.model import (
    N_STATES,
    PHI,
    THETA,
    THETAD,
    XD,
    ZD,
    ContinuousModel,
    FloatArray,
    VehicleParams,
    X,
    hover_model,
    hover_trim,
    linearise_hover,
)
from offboard.core.reference import Step, Steps, preview
from offboard.errors import ConfigError
from sim.experiments.backend import InProcessBackend
from sim.experiments.flights import FlightRecord, FlightSpec
from sim.plant import Plant, PlantOptions

BASE = Config()
PARAMS = VehicleParams.from_config(BASE.vehicle)
TS = 0.05
HOVER_RAD_S = PARAMS.hover_speed_rad_s
TAU_S = 0.04
TARGET_X_M = 0.1

History = list[tuple[float, FloatArray]]
"""(sent time s, command rad/s) of every command recorded after the reset."""


def mpc_config(
    *,
    actuator_delay_s: float = 0.0,
    motor_time_constant_s: float = 0.0,
    horizon: int = 70,
    input_weight: float = 0.01,
    rate_weights: tuple[float, float] = (0.0, 0.0),
) -> Config:
    """Every MPC field spelled out (the ``Config()`` MPC defaults are being retuned)."""
    mpc = MPCConfig(
        period_s=TS,
        prediction_horizon=horizon,
        control_horizon=5,
        output_weights=(1.0, 1.0, 1.0, 0.0, 0.0, 10.0),
        rate_weights=rate_weights,
        input_weights=(input_weight,) * 4,
        output_constraints=(
            OutputConstraint("roll", -5.0, 5.0),
            OutputConstraint("pitch", -5.0, 5.0),
        ),
        prediction_model="derived",
        hover_altitude_m=10.0,
        slack_weight=1.0e4,
        slack_linear_weight=1.0e3,
        max_shifted_ticks=4,
        move_steps=(),
        translation_increment_gain=1.0,
        actuator_delay_s=actuator_delay_s,
        motor_time_constant_s=motor_time_constant_s,
    )
    return BASE.replace(controller="mpc", mpc=mpc)


# ---------------------------------------------------------------- the independent reference


def command_in_force(u0: FloatArray, history: History, delay_s: float, t: float) -> FloatArray:
    """The last recorded command whose effect time (sent + delay) has come by ``t``; before
    them all, the command in force at the reset."""
    u = u0
    for sent_s, command in history:
        if sent_s + delay_s <= t:
            u = command
    return u


def integrate_linear(
    model: ContinuousModel,
    x0: FloatArray,
    u0: FloatArray,
    history: History,
    delay_s: float,
    start_s: float,
    end_s: float,
) -> FloatArray:
    """x(end) of x' = A_c (x - x_bar) + B_c (u(t) - u_bar), integrated numerically (RK45,
    rtol 1e-11) piece by piece between the commands' effect times."""
    cuts = sorted({s + delay_s for s, _ in history if start_s < s + delay_s < end_s})
    x = np.array(x0, dtype=float)
    t = start_s
    for stop in (*cuts, end_s):
        u = command_in_force(u0, history, delay_s, t)
        forcing = model.bc @ (u - model.u_bar)

        def rhs(_t: float, x_: FloatArray, forcing: FloatArray = forcing) -> FloatArray:
            out: FloatArray = model.ac @ (x_ - model.x_bar) + forcing
            return out

        if stop > t:
            x = solve_ivp(rhs, (t, stop), x, rtol=1e-11, atol=1e-12).y[:, -1]
        t = stop
    return x


def lag_response(
    w0: FloatArray, u0: FloatArray, history: History, delay_s: float, start_s: float, end_s: float
) -> FloatArray:
    """W(end) of W' = (u(t) - W) / tau from W(start) = ``w0``, integrated numerically."""
    cuts = sorted({s + delay_s for s, _ in history if start_s < s + delay_s < end_s})
    w = np.array(w0, dtype=float)
    t = start_s
    for stop in (*cuts, end_s):
        u = command_in_force(u0, history, delay_s, t)
        if stop > t:
            w = solve_ivp(
                lambda _t, w_, u=u: (u - w_) / TAU_S, (t, stop), w, rtol=1e-12, atol=1e-10
            ).y[:, -1]
        t = stop
    return w


def hover_state(rng: np.random.Generator, scale: float = 1.0) -> FloatArray:
    """A state near hover: metres, m/s, and up to a few degrees and deg/s."""
    xi, _ = hover_trim(PARAMS, 10.0)
    spread = np.array([1.0, 0.5, 1.0, 0.5, 1.0, 0.5, 0.05, 0.2, 0.05, 0.2, 0.1, 0.2])
    out: FloatArray = xi + scale * spread * rng.uniform(-1.0, 1.0, N_STATES)
    return out


def commands(rng: np.random.Generator, count: int) -> list[FloatArray]:
    return [HOVER_RAD_S + rng.uniform(-40.0, 40.0, 4) for _ in range(count)]


# ------------------------------------------------------------- carrying = rolling the model


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    rotor_states=st.booleans(),
    period_q=st.integers(20, 500),
    n_commands=st.integers(0, 6),
    now_offset_q=st.integers(0, 500),
    age_q=st.integers(0, 1000),
    delay_q=st.integers(0, 1000),
)
def test_carry_equals_integrating_the_model_under_the_command_history(
    seed: int,
    rotor_states: bool,
    period_q: int,
    n_commands: int,
    now_offset_q: int,
    age_q: int,
    delay_q: int,
) -> None:
    """Every time on the 0.1 ms grid: the cached ZOH segments are exact, so the carried state
    equals the numerically integrated one to the integrator's tolerance."""
    rng = np.random.default_rng(seed)
    model = hover_model(PARAMS, 10.0, TAU_S if rotor_states else 0.0)
    delay_s = delay_q * QUANTUM_S
    comp = DelayCompensator(model, delay_s, TS)
    u0 = commands(rng, 1)[0]
    comp.reset(u0, -1.0)  # the rotor estimate starts before any state time drawn
    history = [(k * period_q * QUANTUM_S, u) for k, u in enumerate(commands(rng, n_commands))]
    for sent_s, u in history:
        comp.record(u, sent_s)
    now_s = (max(n_commands - 1, 0) * period_q + now_offset_q) * QUANTUM_S
    state_time_s = now_s - age_q * QUANTUM_S
    effect_time_s = now_s + delay_s
    xi = hover_state(rng)
    x0 = xi
    if rotor_states:  # a measurement fixes the rotors at the state's time (tested below)
        w0 = HOVER_RAD_S + rng.uniform(-40.0, 40.0, 4)
        comp.measured_rotors(w0, state_time_s)
        x0 = np.concatenate([xi, w0])

    carried = comp.carry(xi, state_time_s, effect_time_s)

    expected = integrate_linear(model, x0, u0, history, delay_s, state_time_s, effect_time_s)
    assert carried.shape == (model.n_states,)
    np.testing.assert_allclose(carried, expected, rtol=1e-8, atol=1e-8)


def test_carry_off_the_quantum_grid_is_within_the_rounding_bound() -> None:
    """Off the grid each segment is rounded to 0.1 ms: a segment's end moves by at most
    Q/2 = 50 us, so the carried state is off by at most (segments) x Q/2 x max |x'| along the
    way, amplified by at most ||Phi(lead)|| (the rest of the carry); asserted with a factor 2.
    It must also be far from exact: the test would notice a cache that ignored rounding."""
    rng = np.random.default_rng(7)
    model = hover_model(PARAMS, 10.0, TAU_S)
    delay_s = 0.031_234_7
    comp = DelayCompensator(model, delay_s, TS)
    u0 = commands(rng, 1)[0]
    comp.reset(u0, 0.0)
    history = [(0.003_141_59 + k * 0.049_987_3, u) for k, u in enumerate(commands(rng, 4))]
    for sent_s, u in history:
        comp.record(u, sent_s)
    now_s = history[-1][0] + 0.012_345_6
    state_time_s = now_s - 0.067_891_2
    effect_time_s = now_s + delay_s
    xi = hover_state(rng)
    w0 = HOVER_RAD_S + rng.uniform(-40.0, 40.0, 4)
    comp.measured_rotors(w0, state_time_s)
    x0 = np.concatenate([xi, w0])

    carried = comp.carry(xi, state_time_s, effect_time_s)

    expected = integrate_linear(model, x0, u0, history, delay_s, state_time_s, effect_time_s)
    cuts = [s + delay_s for s, _ in history if state_time_s < s + delay_s < effect_time_s]
    samples = np.linspace(state_time_s, effect_time_s, 400)
    max_rate = max(
        float(
            np.max(
                np.abs(
                    model.ac
                    @ (
                        integrate_linear(model, x0, u0, history, delay_s, state_time_s, t)
                        - model.x_bar
                    )
                    + model.bc @ (command_in_force(u0, history, delay_s, t) - model.u_bar)
                )
            )
        )
        for t in samples
    )
    phi = scipy.linalg.expm(model.ac * (effect_time_s - state_time_s))
    bound = 2.0 * (len(cuts) + 1) * 0.5 * QUANTUM_S * max_rate * np.linalg.norm(phi, np.inf)
    error = float(np.max(np.abs(carried - expected)))
    print(f"off-grid carry: error {error:.2e}, bound {bound:.2e}")
    assert error <= bound


# --------------------------------------------------------------------------- rotor estimate


def rotor_compensator(delay_s: float = 0.02) -> tuple[DelayCompensator, FloatArray, History]:
    """A 16-state compensator reset at t = 0 with u0 in force, then five commands."""
    rng = np.random.default_rng(3)
    comp = DelayCompensator(hover_model(PARAMS, 10.0, TAU_S), delay_s, TS)
    u0 = commands(rng, 1)[0]
    comp.reset(u0, 0.0)
    history = [(k * TS + 0.01, u) for k, u in enumerate(commands(rng, 5))]
    for sent_s, u in history:
        comp.record(u, sent_s)
    return comp, u0, history


def rotors_at(comp: DelayCompensator, time_s: float) -> FloatArray:
    """The rotor estimate at ``time_s`` as the compensator appends it (zero lead)."""
    xi, _ = hover_trim(PARAMS, 10.0)
    return comp.carry(xi, time_s, time_s)[N_STATES:]


def test_open_loop_rotor_estimate_is_the_exact_lag_response() -> None:
    comp, u0, history = rotor_compensator()
    delay_s = comp.actuator_delay_s
    # Queried forward in uneven steps, on and off the command changes: each is exact.
    for t in (0.0, 0.013, 0.03, 0.0712, 0.11, 0.2031, 0.33):
        np.testing.assert_allclose(
            rotors_at(comp, t),
            lag_response(u0, u0, history, delay_s, 0.0, t),
            rtol=0,
            atol=1e-7,
        )
    # And the commands really moved it (u0 in force at reset, so W = u0 until 0.03 s).
    assert np.max(np.abs(rotors_at(comp, 0.4) - u0)) > 5.0


def test_measured_rotors_replace_the_estimate() -> None:
    comp, u0, history = rotor_compensator()
    rotors_at(comp, 0.05)
    measured = np.array([700.0, 720.0, 710.0, 690.0])
    comp.measured_rotors(measured, 0.08)
    np.testing.assert_allclose(rotors_at(comp, 0.08), measured, rtol=0, atol=0)
    later = lag_response(measured, u0, history, comp.actuator_delay_s, 0.08, 0.19)
    np.testing.assert_allclose(rotors_at(comp, 0.19), later, rtol=0, atol=1e-7)


def test_measured_rotors_older_than_the_estimate_are_ignored() -> None:
    comp, _, _ = rotor_compensator()
    estimate = rotors_at(comp, 0.12)
    comp.measured_rotors(np.full(4, 500.0), 0.1)
    np.testing.assert_array_equal(rotors_at(comp, 0.12), estimate)


def test_times_before_the_last_estimate_return_it_unchanged() -> None:
    comp, _, _ = rotor_compensator()
    estimate = rotors_at(comp, 0.15)
    np.testing.assert_array_equal(rotors_at(comp, 0.05), estimate)
    np.testing.assert_array_equal(rotors_at(comp, 0.15), estimate)


# ------------------------------------------------------------------- the augmented prediction


def zoh_by_integration(model: ContinuousModel, period_s: float) -> tuple[FloatArray, FloatArray]:
    """(A, B) of the ZOH from integrating Phi' = A_c Phi, Gamma' = A_c Gamma + B_c."""
    n, m = model.bc.shape

    def rhs(_t: float, z: FloatArray) -> FloatArray:
        phi = z[: n * n].reshape(n, n)
        gamma = z[n * n :].reshape(n, m)
        return np.concatenate([(model.ac @ phi).ravel(), (model.ac @ gamma + model.bc).ravel()])

    z0 = np.concatenate([np.eye(n).ravel(), np.zeros(n * m)])
    z = solve_ivp(rhs, (0.0, period_s), z0, rtol=1e-12, atol=1e-14).y[:, -1]
    return z[: n * n].reshape(n, n), z[n * n :].reshape(n, m)


def test_rotor_model_discretisation_is_the_zoh_of_the_continuous_model() -> None:
    continuous = hover_model(PARAMS, 10.0, TAU_S)
    discrete = linearise_hover(PARAMS, TS, 10.0, TAU_S)
    a, b = zoh_by_integration(continuous, TS)
    assert discrete.a.shape == (16, 16)
    assert discrete.b.shape == (16, 4)
    np.testing.assert_allclose(discrete.a, a, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(discrete.b, b, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(discrete.xi_bar[N_STATES:], np.full(4, HOVER_RAD_S))
    # The rotors' own block: W(k+1) = e^{-Ts/tau} W(k) + (1 - e^{-Ts/tau}) u(k).
    decay = math.exp(-TS / TAU_S)
    np.testing.assert_allclose(discrete.a[N_STATES:, N_STATES:], decay * np.eye(4), atol=1e-12)
    np.testing.assert_allclose(discrete.b[N_STATES:], (1 - decay) * np.eye(4), atol=1e-12)


def test_rotor_model_with_a_tiny_lag_approaches_the_rigid_body_model() -> None:
    tau_s = 1.0e-5
    rigid = linearise_hover(PARAMS, TS, 10.0, 0.0)
    lagged = linearise_hover(PARAMS, TS, 10.0, tau_s)
    scale = float(np.max(np.abs(rigid.b)))
    # The lag delays each input by about tau: O(tau/Ts) relative in B, O(tau) in A's coupling.
    np.testing.assert_allclose(lagged.a[:N_STATES, :N_STATES], rigid.a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lagged.b[:N_STATES], rigid.b, rtol=0, atol=5 * tau_s / TS * scale)
    assert np.max(np.abs(lagged.a[:N_STATES, N_STATES:])) < 5 * tau_s / TS * scale
    np.testing.assert_allclose(lagged.b[N_STATES:], np.eye(4), atol=1e-12)


@pytest.mark.parametrize("rate_outputs", [False, True], ids=["6-outputs", "8-outputs"])
@settings(max_examples=15, deadline=None)
@given(
    st.lists(st.floats(-5, 5), min_size=20, max_size=20),
    st.lists(st.floats(-0.2, 0.2), min_size=16, max_size=16),
)
def test_condensed_prediction_on_16_states_equals_rolling_the_incremental_model(
    rate_outputs: bool, moves: list[float], dx_list: list[float]
) -> None:
    rates = (1.0, 1.0) if rate_outputs else (0.0, 0.0)
    model = prediction_model(mpc_config(motor_time_constant_s=TAU_S, rate_weights=rates))
    assert model.n_states == 16
    assert model.c.shape == (8 if rate_outputs else 6, 16)
    pred = CondensedPrediction.build(model, 70, 5)
    du, dx = np.array(moves), np.array(dx_list)
    y = model.c @ (model.xi_bar + np.arange(16) * 0.01)
    rolled = []
    d_state, out = dx.copy(), y.copy()
    for i in range(70):
        d_u = du[4 * i : 4 * i + 4] if i < 5 else np.zeros(4)
        d_state = model.a @ d_state + model.b @ d_u
        out = out + model.c @ d_state
        rolled.append(out)
    np.testing.assert_allclose(pred.predict(du, dx, y), np.concatenate(rolled), atol=1e-9)
    # The lazily worked-out N x 6 outputs of a tick are the first six of each row.
    free = np.concatenate([dx, y])
    outputs = MPCPrediction(du, model.u_bar, free, True, pred).outputs
    np.testing.assert_allclose(outputs, np.asarray(rolled)[:, :6], atol=1e-9)


def test_the_16_state_mpc_tick_predicts_what_its_model_rolls_out() -> None:
    """The step of a 16-state MPC: the prediction it reports is the model rolled out from the
    state it was given (x(k-1) as reset reconstructs it), under the plan it chose."""
    config = mpc_config(motor_time_constant_s=TAU_S, rate_weights=(1.0, 1.0))
    mpc = MPC(config, clock=time.perf_counter)
    model = mpc.model
    x = model.xi_bar.copy()
    x[1], x[N_STATES:] = 0.3, HOVER_RAD_S + np.array([5.0, -3.0, 2.0, 0.0])
    mpc.reset(x, model.u_bar)
    x_prev = model.xi_bar + np.linalg.solve(model.a, x - model.xi_bar - model.b @ np.zeros(4))
    preview = np.zeros((70, 6))
    preview[:, 0], preview[:, 2] = 1.0, 10.0
    result = mpc.step(x, preview)
    assert result.planned_inputs is not None
    assert result.predicted_outputs is not None
    rolled, d_state, out = [], x - x_prev, model.c @ x
    u_before = model.u_bar
    for i in range(70):
        u_i = result.planned_inputs[min(i, 4)]
        d_u = u_i - u_before
        u_before = u_i
        d_state = model.a @ d_state + model.b @ d_u
        out = out + model.c @ d_state
        rolled.append(out[:6])
    np.testing.assert_allclose(result.predicted_outputs, np.asarray(rolled), atol=1e-6)


# ------------------------------------------------------------ against the real (RK4) plant


class Recording:
    """A controller that remembers the states it was given."""

    def __init__(self, inner: MPC):
        self.inner = inner
        self.horizon = inner.horizon
        self.states: list[FloatArray] = []

    def reset(self, state: FloatArray, u_prev: FloatArray) -> None:
        self.inner.reset(state, u_prev)

    def step(self, state: FloatArray, preview: FloatArray) -> ControlResult:
        self.states.append(np.array(state, dtype=float))
        return self.inner.step(state, preview)


def test_carried_state_is_the_plants_true_state_when_the_command_acts() -> None:
    """The MPC flies the RK4 plant (30 ms input delay, 40 ms motor lag) towards x = 0.1 m;
    at every tick the state it was given (measured at t_k, carried to t_k + 30 ms through the
    commands in flight and the rotor lag) is compared with the plant's true state and rotor
    speeds at t_k + 30 ms.

    Near hover the model is linear, so what remains is the plant's nonlinearity: for the
    x-axis states (x, xd, theta, thetad) under 1e-5 and a hundredth of the uncarried
    measurement's error; for the vertical speed the thrust lost to tilt, which the linear
    model leaves out, g (1 - cos tilt) over the 30 ms (x 1.5); rotors (a linear lag) 1e-6.
    """
    delay_s = 0.03
    config = mpc_config(actuator_delay_s=delay_s, motor_time_constant_s=TAU_S)
    recording = Recording(MPC(config, clock=time.perf_counter))
    controller = make_flight_controller(config, time.perf_counter, recording)
    start, hover = hover_trim(PARAMS, 10.0)
    plant = Plant(
        PARAMS,
        start,
        PlantOptions(motor_time_constant_s=TAU_S, input_delay_s=delay_s),
        omega_rad_s=hover,
        time_s=-TS,
    )
    # Hover in force before t = 0 (the plant applies its first command at once otherwise:
    # it has no earlier one to hold through the delay). At trim the state does not move.
    plant.advance(hover, TS)
    controller.reset(plant.measure(), hover, 0.0)
    preview = np.zeros((70, 6))
    preview[:, 0], preview[:, 2] = TARGET_X_M, 10.0
    carried_errors, raw_errors, tilts = [], [], []
    for k in range(60):
        t = k * TS
        measured = plant.measure()
        u = controller.step(measured, preview, 0.0, t).u
        plant.advance(u, delay_s)
        truth = np.concatenate([plant.state, plant.omega_rad_s])
        carried_errors.append(np.abs(recording.states[-1] - truth))
        raw_errors.append(np.abs(measured - plant.state))
        tilts.append(float(np.max(np.abs(truth[[PHI, THETA]]))))
        plant.advance(u, TS - delay_s)
    carried, raw = np.max(carried_errors, axis=0), np.max(raw_errors, axis=0)
    print(f"\ncarried vs true (max over 60 ticks): {np.array2string(carried, precision=2)}")
    print(f"uncarried vs true: {np.array2string(raw, precision=2)}")
    x_axis = [X, XD, THETA, THETAD]
    assert plant.state[X] > 0.5 * TARGET_X_M  # it flew
    assert np.min(raw[x_axis]) > 1e-4  # the carry has something to do
    np.testing.assert_array_less(carried[x_axis], 1e-5)  # m, m/s, rad, rad/s
    np.testing.assert_array_less(carried[x_axis], raw[x_axis] / 100)
    thrust_loss_m_s = PARAMS.gravity_m_s2 * (1.0 - math.cos(max(tilts))) * delay_s
    assert carried[ZD] < 1.5 * thrust_loss_m_s
    others = [i for i in range(N_STATES) if i not in (*x_axis, ZD)]
    np.testing.assert_array_less(carried[others], 1e-5)
    np.testing.assert_array_less(carried[N_STATES:], 1e-6)  # rad/s


# ----------------------------------------------------------------------- lead and edge cases


def test_lead_is_age_plus_delay_clipped_at_max_lead() -> None:
    comp = DelayCompensator(hover_model(PARAMS, 10.0), 0.1, TS, max_lead_s=0.3)
    assert comp.lead_s(0.05) == pytest.approx(0.15)
    assert comp.lead_s(-1.0) == pytest.approx(0.1)  # a negative age counts as 0
    assert comp.lead_s(5.0) == 0.3
    comp.reset(np.full(4, HOVER_RAD_S + 10.0), 0.0)
    xi = hover_state(np.random.default_rng(1))
    np.testing.assert_array_equal(comp.carry(xi, 0.0, 5.0), comp.carry(xi, 0.0, 0.3))
    assert not np.allclose(comp.carry(xi, 0.0, 0.3), comp.carry(xi, 0.0, 0.2))


def test_zero_lead_returns_the_state_unchanged_or_with_the_rotor_estimate() -> None:
    xi = hover_state(np.random.default_rng(2))
    rigid = DelayCompensator(hover_model(PARAMS, 10.0), 0.0, TS)
    rigid.reset(np.full(4, HOVER_RAD_S), 0.0)
    carried = rigid.carry(xi, 1.0, 1.0)
    np.testing.assert_array_equal(carried, xi)
    carried[0] += 1.0  # a copy: the caller's state is not aliased
    assert carried[0] != xi[0]

    lagged = DelayCompensator(hover_model(PARAMS, 10.0, TAU_S), 0.0, TS)
    rotors = np.array([600.0, 610.0, 620.0, 630.0])
    lagged.reset(rotors, 1.0)
    np.testing.assert_array_equal(lagged.carry(xi, 1.0, 1.0), np.concatenate([xi, rotors]))


@pytest.mark.parametrize("delay_s", [-0.01, 0.6, math.nan])
def test_bad_actuator_delay_raises_config_error_naming_the_key(delay_s: float) -> None:
    with pytest.raises(ConfigError, match=r"mpc\.actuator_delay_s") as caught:
        DelayCompensator(hover_model(PARAMS, 10.0), delay_s, TS)
    assert caught.value.key == "mpc.actuator_delay_s"


# ------------------------------------------------------------------- flown, a few cases


X_STEP = Steps((0.0, 0.0, 10.0), (Step(0.0, 0, 10.0),))


def fly_x_step(config: Config, options: PlantOptions, duration_s: float = 20.0) -> FlightRecord:
    spec = FlightSpec(
        key="compensation",
        label="compensation",
        config=config,
        initial_state=tuple(float(v) for v in hover_trim(PARAMS, 10.0)[0]),
        reference=X_STEP,
        duration_s=duration_s,
        plant_options=options,
    )
    return InProcessBackend().fly(spec)


def peak_tilt_deg(record: FlightRecord) -> float:
    return math.degrees(float(np.max(np.abs(record.outputs[:, 3:5]))))


def overshoot_pct(record: FlightRecord) -> float:
    return (float(np.max(record.outputs[:, 0])) - 10.0) / 10.0 * 100.0


@pytest.fixture(scope="module")
def delayed_lagged_flights() -> dict[str, FlightRecord]:
    """A 10 m x step on a plant with 30 ms input delay and 30 ms motor lag, flown with the
    estimates matching the plant and with no compensation at all (estimates 0)."""
    options = PlantOptions(motor_time_constant_s=0.03, input_delay_s=0.03)
    tuned = {"horizon": 90, "input_weight": 1000.0}
    return {
        "compensated": fly_x_step(
            mpc_config(actuator_delay_s=0.03, motor_time_constant_s=0.03, **tuned), options
        ),
        "uncompensated": fly_x_step(mpc_config(**tuned), options),
    }


def test_compensated_x_step_survives_the_delay_and_lag(
    delayed_lagged_flights: dict[str, FlightRecord],
) -> None:
    record = delayed_lagged_flights["compensated"]
    print(
        f"\ncompensated: overshoot {overshoot_pct(record):.1f} %, "
        f"peak tilt {peak_tilt_deg(record):.2f} deg, final x {record.outputs[-1, 0]:.3f} m"
    )
    assert record.lost_at_s is None
    assert peak_tilt_deg(record) < 10.0
    assert overshoot_pct(record) < 15.0
    assert abs(float(record.outputs[-1, 0]) - 10.0) < 0.1


def test_without_compensation_the_same_flight_is_lost_or_much_worse(
    delayed_lagged_flights: dict[str, FlightRecord],
) -> None:
    good = delayed_lagged_flights["compensated"]
    bad = delayed_lagged_flights["uncompensated"]
    print(
        f"\nuncompensated: lost at {bad.lost_at_s} s, peak tilt {peak_tilt_deg(bad):.1f} deg, "
        f"overshoot {overshoot_pct(bad):.1f} %"
    )
    assert bad.lost_at_s is not None or (
        peak_tilt_deg(bad) > 2.0 * peak_tilt_deg(good)
        and overshoot_pct(bad) > overshoot_pct(good) + 20.0
    )


def test_compensation_is_inert_on_a_plant_without_delay_or_lag() -> None:
    """With both estimates 0 the FlightController is the bare MPC: the same flight, tick for
    tick, as the MPC stepping the measured state itself."""
    config = mpc_config()
    record = fly_x_step(config, PlantOptions(), duration_s=3.0)
    mpc = MPC(config, clock=time.perf_counter)
    start, hover = hover_trim(PARAMS, 10.0)
    mpc.reset(start, hover)
    plant = Plant(PARAMS, start, PlantOptions(), omega_rad_s=hover)
    for k, command in enumerate(record.command_rad_s):
        u = mpc.step(plant.measure(), preview(X_STEP, k * TS, TS, 70)).u
        np.testing.assert_array_equal(u, command)
        plant.advance(u, TS)


def test_the_first_tick_after_a_reset_spans_one_period_whatever_the_states_age() -> None:
    """Reset and step carry the state over the same window, so the first state increment
    the MPC sees is one period of motion, not one period plus the lead."""
    base = profile_config("paper")
    config = base.replace(mpc=dataclasses.replace(base.mpc, actuator_delay_s=0.02))
    params = VehicleParams.from_config(config.vehicle)
    xi, u0 = hover_trim(params, 10.0)
    xi[1] = 2.0  # flying north at 2 m/s
    for age_s in (0.0, 0.03):
        controller = make_flight_controller(config, time.perf_counter)
        # The daemon resets on the state of the tick it then steps on.
        controller.reset(xi, u0, 0.0, age_s)
        preview = np.zeros((controller.horizon, 6))
        preview[:, 2] = 10.0
        result = controller.step(xi, preview, age_s, 0.0)
        assert result.prediction is not None
        dx_north = float(result.prediction.free[0])
        assert dx_north == pytest.approx(2.0 * 0.05, rel=1e-6), age_s


def test_the_baselines_fly_the_measured_state_even_in_real_time() -> None:
    for kind in ("pid", "backstepping"):
        controller = make_flight_controller(Config().replace(controller=kind), time.perf_counter)
        assert controller.lead_s(0.04) == 0.0
