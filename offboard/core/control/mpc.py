"""The paper's single-layer MPC: condensed incremental formulation of eqs. 5-12.

Prediction (eqs. 8-10), with Delta x(k) = x(k) - x(k-1) and the inputs held after M moves::

    Y_hat = G dU + F,   F = S_dx Delta x(k) + Gamma y(k)

where block (i, j) of G is the step response sum_{t=0}^{i-j} C A^t B and block i of S_dx is
sum_{t=1}^{i+1} C A^t. The cost (eq. 11) is 1/2 dU' H dU + f' dU with H = 2 (G' Wy G + Wu)
and f = 2 G' Wy (F - R). Constraints (eq. 12) are kept two-sided::

    u_min - u(k-1) <= T_M dU <= u_max - u(k-1)          (M steps, every motor)
    y_min - F_c    <= G_c dU <= y_max - F_c              (N steps, constrained outputs)

G, S_dx, H and the constraint matrix are built once per configuration; a tick computes only
the linear term and the bounds (a few small matrix-vector products) and solves.

The MPC also owns rungs 2-4 of the fallback ladder (README, 'The controller'): an infeasible QP is
re-solved with one slack on the output constraints (``relaxed``); a solver failure, a
rejected solution or a deadline overrun replays the next move of the last plan
(``shifted``) for a bounded number of ticks; after that a saturated hover LQR
(``fallback``) flies until a solve succeeds again. The divergence watchdog
(:mod:`~offboard.core.control.divergence`, ``safety.divergence_*``) also sends it to the LQR
when the measured outputs leave the one-step prediction of the previous tick.
"""

from __future__ import annotations

import bisect
import dataclasses
from dataclasses import dataclass

import numpy as np

from offboard.config.schema import Config
from offboard.core.control import _tick
from offboard.core.control.base import Clock, ControlInputError, ControlResult, ControlStatus
from offboard.core.control.checks import checked_state
from offboard.core.control.divergence import DivergenceVerdict, DivergenceWatchdog
from offboard.core.control.lqr import HoverLQR
from offboard.core.control.qp import QPSolver, make_solver
from offboard.core.model import (
    N_OUTPUTS,
    PSI,
    ZD,
    FloatArray,
    LinearModel,
    VehicleParams,
    linearise_hover,
    output_matrix,
    paper_model,
)
from offboard.errors import ConfigError, InfeasibleError, SolverError

YAW_OUTPUT = 5
TRANSLATION = slice(0, ZD + 1)
"""The translational states x, xd, y, yd, z, zd (``mpc.translation_increment_gain``)."""

_INPUT_ERRORS = {
    _tick.BAD_STATE: "state must be a finite 12-vector",
    _tick.NOT_FINITE_STATE: "state must be a finite 12-vector",
    _tick.BAD_PREVIEW: "preview must be a finite {horizon} x 6 array",
    _tick.NOT_FINITE_PREVIEW: "preview must be a finite {horizon} x 6 array",
}


MPCStatus = ControlStatus
"""Alias: the MPC reports the rungs of :class:`ControlStatus`."""
MPCResult = ControlResult
"""Alias: the MPC returns :class:`ControlResult`."""


def prediction_model(config: Config) -> LinearModel:
    """The linear model the config selects (``mpc.prediction_model``)."""
    params = VehicleParams.from_config(config.vehicle)
    mpc = config.mpc
    if mpc.prediction_model == "paper":
        model = paper_model(params, mpc.hover_altitude_m)
    else:
        model = linearise_hover(
            params, mpc.period_s, mpc.hover_altitude_m, mpc.motor_time_constant_s
        )
    if any(mpc.rate_weights):
        model = dataclasses.replace(model, c=output_matrix(model.n_states, rate_outputs=True))
    return model


@dataclass(frozen=True)
class CondensedPrediction:
    """The condensed prediction Y_hat = G dU + S_dx Delta x + Gamma y of eqs. 9-10.

    Attributes:
        g: (N q) x (M p) dynamic matrix.
        s_dx: (N q) x n free response to the state increment.
        gamma: (N q) x q stack of identities (free response to the current output).
    """

    g: FloatArray
    s_dx: FloatArray
    gamma: FloatArray

    @classmethod
    def build(
        cls,
        model: LinearModel,
        horizon: int,
        control_horizon: int,
        move_steps: tuple[int, ...] = (),
    ) -> CondensedPrediction:
        """Build G, S_dx and Gamma for prediction horizon N and control horizon M.

        ``move_steps``: the prediction step (0 .. N - 1) at which each of the M moves is made,
        the input held in between; default ``()``: one move a step, 0 .. M - 1 (eq. 9).
        Block (i, j) of G is then the step response S_{i - t_j} from the move's step t_j.
        """
        a, b, c = model.a, model.b, model.c
        q, n = c.shape
        p = b.shape[1]
        steps = move_steps or tuple(range(control_horizon))
        ca_powers = np.empty((horizon + 1, q, n))  # C A^t, t = 0..N
        ca_powers[0] = c
        for t in range(1, horizon + 1):
            ca_powers[t] = ca_powers[t - 1] @ a
        step_response = np.cumsum(ca_powers[:horizon] @ b, axis=0)  # S_k = sum_{t<=k} C A^t B
        free = np.cumsum(ca_powers[1:], axis=0)  # sum_{t=1}^{i+1} C A^t
        g = np.zeros((horizon * q, control_horizon * p))
        for j, start in enumerate(steps):
            for i in range(start, horizon):
                g[i * q : (i + 1) * q, j * p : (j + 1) * p] = step_response[i - start]
        return cls(
            g=g,
            s_dx=free.reshape(horizon * q, n),
            gamma=np.tile(np.eye(q), (horizon, 1)),
        )

    def predict(self, du: FloatArray, dx: FloatArray, y: FloatArray) -> FloatArray:
        """Y_hat for stacked increments ``du`` (M p), state increment ``dx`` and output ``y``."""
        return self.g @ du + self.s_dx @ dx + self.gamma @ y


class MPCPrediction:
    """The moves behind one tick's command and what they predict, worked out when asked.

    A tick keeps only its increments and its free response; the M x 4 plan and the N x 6
    predicted outputs cost more than the rest of the tick and are rarely read, so they are
    computed on first access and then kept. Treat instances as immutable (slots, no
    setters; the arrays are never written after construction).

    Args:
        increments_rad_s: stacked input increments dU (M x 4 flattened), rad/s.
        u_prev_rad_s: the command applied before this tick, u(k-1), rad/s.
        free: [Delta x(k), y(k)] of this tick, the free-response input of the prediction.
        solved: whether ``increments_rad_s`` is a solved plan (optimal, relaxed) or only the
            applied command followed by no moves (shifted, fallback).
        condensed: the prediction matrices.
        input_gain: per stacked increment, the factor the scheduled input matrix applied
            (B scaled by W / W_hover), or None for the fixed model.
    """

    __slots__ = (
        "_inputs",
        "_outputs",
        "condensed",
        "free",
        "increments_rad_s",
        "input_gain",
        "solved",
        "u_prev_rad_s",
    )

    def __init__(
        self,
        increments_rad_s: FloatArray,
        u_prev_rad_s: FloatArray,
        free: FloatArray,
        solved: bool,
        condensed: CondensedPrediction,
        input_gain: FloatArray | None = None,
    ):
        self.increments_rad_s = increments_rad_s
        self.input_gain = input_gain
        self.u_prev_rad_s = u_prev_rad_s
        self.free = free
        self.solved = solved
        self.condensed = condensed
        self._outputs: FloatArray | None = None
        self._inputs: FloatArray | None = None

    @property
    def outputs(self) -> FloatArray:
        """N x 6 predicted outputs y(k+1..k+N) (m, rad)."""
        if self._outputs is None:
            n = self.condensed.s_dx.shape[1]
            du = self.increments_rad_s
            if self.input_gain is not None:
                du = du * self.input_gain
            y_hat = self.condensed.predict(du, self.free[:n], self.free[n:])
            n_y = self.condensed.gamma.shape[1]
            self._outputs = y_hat.reshape(-1, n_y)[:, :N_OUTPUTS]
        return self._outputs

    @property
    def inputs_rad_s(self) -> FloatArray | None:
        """M x 4 planned rotor speeds from each move on (``mpc.move_steps``; u(k..k+M-1)
        without move blocking), rad/s; None when not ``solved``."""
        if self.solved and self._inputs is None:
            moves = self.increments_rad_s.reshape(-1, self.u_prev_rad_s.size)
            self._inputs = self.u_prev_rad_s + np.cumsum(moves, axis=0)
        return self._inputs


@dataclass(frozen=True)
class MPCParts:
    """What an MPC builds that depends on its configuration alone and is never written after
    construction: the prediction model, the condensed prediction and the hover LQR (together
    about 70 % of a build, the LQR's Riccati solve most of it). MPCs of one configuration
    may share them (campaigns build hundreds); their arrays are made read-only, so a write
    through any of them raises instead of reaching the others.

    Attributes:
        config: the configuration they were built for.
        model, prediction, lqr: the shared objects.
    """

    config: Config
    model: LinearModel
    prediction: CondensedPrediction
    lqr: HoverLQR


def _read_only(*arrays: FloatArray) -> None:
    for a in arrays:
        a.flags.writeable = False


class MPC:
    """The paper's MPC, matrices built once.

    Args:
        config: the whole configuration (vehicle, mpc, solver sections are used).
        model: prediction model; default is the one ``config.mpc.prediction_model`` selects.
        solver, relaxed_solver: QP backends for the hard and the relaxed problem; default
            from ``config.solver.backend``.
        clock: monotonic seconds, used only to time solves against ``solver.deadline_s``
            (the shell passes ``time.perf_counter``; the core reads no clock itself).
        parts: the shared parts of another MPC of ``config`` (:meth:`shared_parts`), used
            instead of building them again (``model`` must then be None); the MPC is the
            same, bit for bit, as one built without them.

    Raises:
        ConfigError: ``parts`` were built for another configuration, or with ``model``.
    """

    def __init__(
        self,
        config: Config,
        model: LinearModel | None = None,
        solver: QPSolver | None = None,
        relaxed_solver: QPSolver | None = None,
        *,
        clock: Clock,
        parts: MPCParts | None = None,
    ):
        mpc = config.mpc
        if parts is not None and (parts.config != config or model is not None):
            raise ConfigError("shared MPC parts must come from an MPC of the same config only")
        self.config = config
        if parts is not None:
            self.model = parts.model
        else:
            self.model = model if model is not None else prediction_model(config)
        self.horizon = mpc.prediction_horizon
        self.control_horizon = mpc.control_horizon
        self.period_s = mpc.period_s
        self._clock = clock
        self._deadline_s = config.solver.deadline_s
        self._max_shifted = mpc.max_shifted_ticks
        params = VehicleParams.from_config(config.vehicle)
        self.u_min = params.u_min_rad_s
        self.u_max = params.u_max_rad_s
        n_in = self.model.b.shape[1]
        self.n_inputs = n_in
        nu = self.control_horizon * n_in

        self.move_steps = mpc.move_schedule
        """The prediction step of each of the M moves (0 .. M - 1 without move blocking)."""
        self.prediction = (
            parts.prediction
            if parts is not None
            else CondensedPrediction.build(
                self.model, self.horizon, self.control_horizon, self.move_steps
            )
        )
        g = self.prediction.g
        weights = (*mpc.output_weights, *mpc.rate_weights)[: self.model.c.shape[0]]
        wy = np.tile(np.asarray(weights, dtype=float), self.horizon)
        wu = np.tile(np.asarray(mpc.input_weights, dtype=float), self.control_horizon)
        gt_wy = g.T * wy  # G' Wy with Wy diagonal
        self._hessian_outputs = 2.0 * (gt_wy @ g)  # H without the input weights
        self._hessian_inputs = 2.0 * np.diag(wu)
        self.hessian = self._hessian_outputs + self._hessian_inputs
        k_ref = 2.0 * gt_wy
        # Per tick, z = [Delta x (n), y (q), R (N q)] and f = 2 G' Wy (F - R) = K z.
        self._k_all = np.hstack(
            [k_ref @ self.prediction.s_dx, k_ref @ self.prediction.gamma, -k_ref]
        )
        n_x, n_y = self.model.a.shape[0], self.model.c.shape[0]
        # y = C x selects states: [x, y, z, phi, theta, psi] and, past those, extra outputs
        # (roll and pitch rates) whose reference is zero.
        output_state = tuple(int(np.flatnonzero(row)[0]) for row in self.model.c)
        self.n_outputs = n_y
        self._n_free = n_x + n_y
        # v = [u(k-1), Delta x, y, R]: every per-tick quantity is a product with a slice of v.
        # The compiled tick (_tick.Tick) holds v, x(k-1), f and the bounds: they are only
        # ever written in place.
        self._v = np.zeros(n_in + n_x + n_y + self.horizon * n_y)
        self._u_prev = self._v[:n_in]
        self._free = self._v[n_in : n_in + self._n_free]  # [Delta x, y]
        self._ref = self._v[n_in + self._n_free :].reshape(self.horizon, n_y)
        self._x_prev = np.zeros(n_x)
        self._f = np.zeros(nu)

        # Constrained output rows of G and of the free response.
        rows = [i * n_y + c.index for i in range(self.horizon) for c in mpc.output_constraints]
        self._g_c = g[rows]
        self._free_c = np.hstack([self.prediction.s_dx[rows], self.prediction.gamma[rows]])
        bands = [c.bounds_si for c in mpc.output_constraints]
        self._y_min_c = np.tile([lo for lo, _ in bands], self.horizon)
        self._y_max_c = np.tile([hi for _, hi in bands], self.horizon)
        self._t_m = np.kron(
            np.tril(np.ones((self.control_horizon, self.control_horizon))), np.eye(n_in)
        )
        self.constraint_matrix = np.vstack([self._t_m, self._g_c])
        n_out_rows = len(rows)
        self._nu = nu
        # Bounds are affine in w = [u(k-1), Delta x, y]: lower = lo0 - L w, upper = hi0 - L w.
        n_w = n_in + self._n_free
        self._bound_map = np.zeros((nu + n_out_rows, n_w))
        self._bound_map[:nu, :n_in] = np.tile(np.eye(n_in), (self.control_horizon, 1))
        self._bound_map[nu:, n_in:] = self._free_c
        self._lower0 = np.concatenate([np.tile(self.u_min, self.control_horizon), self._y_min_c])
        self._upper0 = np.concatenate([np.tile(self.u_max, self.control_horizon), self._y_max_c])
        self._lower = np.zeros(nu + n_out_rows)
        self._upper = np.zeros(nu + n_out_rows)
        self._tick = _tick.Tick(
            k=self._k_all,
            bound_map=self._bound_map,
            lower0=self._lower0,
            upper0=self._upper0,
            output_state=output_state,
            yaw_state=PSI,
            yaw_output=YAW_OUTPUT,
            u_min=self.u_min,
            u_max=self.u_max,
            v=self._v,
            x_prev=self._x_prev,
            f=self._f,
            lower=self._lower,
            upper=self._upper,
        )

        tol, iters = config.solver.primal_tolerance, config.solver.iteration_limit
        self._solver = solver or make_solver(config.solver.backend, clock, tol, iters)
        self._solver.setup(self.hessian, self.constraint_matrix)
        self._relaxed: QPSolver | None = None
        if n_out_rows:
            self._relaxed = relaxed_solver or make_solver(config.solver.backend, clock, tol, iters)
            h_rel = np.zeros((nu + 1, nu + 1))
            h_rel[:nu, :nu] = self.hessian
            h_rel[nu, nu] = 2.0 * mpc.slack_weight
            ones = np.ones((n_out_rows, 1))
            a_rel = np.block(
                [
                    [self._t_m, np.zeros((nu, 1))],
                    [self._g_c, ones],
                    [self._g_c, -ones],
                    [np.zeros((1, nu)), np.ones((1, 1))],
                ]
            )
            self._relaxed.setup(h_rel, a_rel)
            self._h_rel, self._a_rel = h_rel, a_rel
            self._slack_linear = mpc.slack_linear_weight
            self._inf_rows = np.full(n_out_rows, np.inf)
        self._preview_buffer = np.zeros((self.horizon, n_y))
        self._schedule = mpc.schedule_input_matrix
        self._input_gain = np.ones(nu)
        self.lqr = parts.lqr if parts is not None else HoverLQR(self.model, self.u_min, self.u_max)
        self.n_states = self.model.n_states
        # The state a tick carries to the next (x(k-1), u(k-1), the last plan and the ticks
        # since it, the watchdog's prediction): offboard/core/control/batch.py reads and
        # writes it for campaigns' batched ticks; keep the two in step.
        self._x_prev[:] = self.model.xi_bar
        self._u_prev[:] = self.model.u_bar
        # The increment observer (mpc.translation_increment_gain < 1): the increment fed to
        # the last tick, Delta x(k-1), and the move applied then, u(k-1) - u(k-2).
        gain = mpc.translation_increment_gain
        self.increment_gain: float | None = gain if gain < 1.0 else None
        # [Delta x(k-1), Delta u(k-1)] and (1 - g) times the translational rows of [A B],
        # transposed.
        self._observer_in = np.zeros(n_x + n_in)
        self._dx_prev = self._observer_in[:n_x]
        self._move_prev = self._observer_in[n_x:]
        self._observer_t = np.ascontiguousarray(
            (1.0 - gain) * np.hstack([self.model.a, self.model.b])[TRANSLATION].T
        )
        self._observed = np.zeros(n_x)  # step's observed state; read only within the tick
        self._last_plan: MPCPrediction | None = None
        self._ticks_since_plan = 0
        # The divergence watchdog compares y(k) - y(k-1) (the output rows of Delta x(k), yaw
        # wrapped) with the one-step increment C A Delta x(k-1) + C B du(k-1) of the applied
        # command, its input term on squared speeds, du ~ (u^2 - u_prev^2) / (2 u_bar): thrust
        # and torques are linear in W^2, so large moves away from hover do not read as a
        # divergence (to first order it is predicted_outputs[0]).
        self.watchdog = (
            DivergenceWatchdog(config.safety) if config.safety.divergence_enabled else None
        )
        self.divergence: DivergenceVerdict | None = None
        """The watchdog's verdict of the last tick (None: disabled, or no prediction yet)."""
        self._dx_outputs = np.asarray(output_state[:N_OUTPUTS], dtype=np.intp)
        self._one_step_dx = np.ascontiguousarray(self.prediction.s_dx[:N_OUTPUTS])
        self._one_step_squared = np.ascontiguousarray(
            g[:N_OUTPUTS, :n_in] / (2.0 * self.model.u_bar)
        )
        self._predicted_dy: FloatArray | None = None

    def shared_parts(self) -> MPCParts:
        """This MPC's configuration-only parts, for other MPCs of its config to share (their
        arrays become read-only, this MPC's included: none of them is written after
        construction)."""
        m, pred, lqr = self.model, self.prediction, self.lqr
        _read_only(m.a, m.b, m.c, m.xi_bar, m.u_bar, pred.g, pred.s_dx, pred.gamma)
        _read_only(lqr.gain, lqr.u_bar, lqr.u_min, lqr.u_max)
        return MPCParts(self.config, m, pred, lqr)

    @property
    def u_prev(self) -> FloatArray:
        """The command applied at the previous tick, rad/s."""
        return self._u_prev.copy()

    def reset(self, state: FloatArray, u_prev: FloatArray) -> None:
        """Start from ``state`` with ``u_prev`` (rad/s) as the last applied command.

        The previous state is reconstructed from the model, x(k-1) = A^-1 (x(k) - B du), so
        the first Delta x is consistent with a vehicle already in motion.
        """
        state = checked_state(state, self.model.n_states)
        u_prev = np.clip(np.asarray(u_prev, dtype=float), self.u_min, self.u_max)
        m = self.model
        deviation = state - m.xi_bar - m.b @ (u_prev - m.u_bar)
        self._x_prev[:] = m.xi_bar + np.linalg.solve(m.a, deviation)
        self._u_prev[:] = u_prev
        self._dx_prev[:] = state - self._x_prev
        self._dx_prev[PSI] = _tick.wrap_pi(float(self._dx_prev[PSI]))
        self._move_prev[:] = 0.0
        self._last_plan = None
        self._ticks_since_plan = 0
        self._predicted_dy = None
        self.divergence = None
        if self.watchdog is not None:
            self.watchdog.reset()
        # A reset controller flies as a new one: no warm start from the previous flight.
        self._solver.forget()
        if self._relaxed is not None:
            self._relaxed.forget()

    def step(self, state: FloatArray, preview: FloatArray) -> MPCResult:
        """One receding-horizon tick.

        Args:
            state: state xi(k) in the model frame: 12, or 16 with rotor states (``[xi, W]``,
                as :class:`~offboard.core.control.compensation.DelayCompensator` carries it).
            preview: N x 6 reference r(k+1..k+N) for y = [x, y, z, phi, theta, psi].

        Returns:
            The command for [t_k, t_k + Ts] and how it was obtained.

        Raises:
            ControlInputError: ``state`` or ``preview`` is malformed or not finite.
        """
        xi = np.ascontiguousarray(state, dtype=float)
        g = self.increment_gain
        if g is not None and xi.shape == self._x_prev.shape:
            # into the preallocated buffer: prepare copies it into x(k-1) and the fallback
            # LQR copies it, nothing keeps it past this tick
            xi = _tick.observe(
                self._observed, xi, self._x_prev, self._observer_in, self._observer_t, g
            )
        if self.n_outputs > N_OUTPUTS:
            padded = self._preview_buffer
            if np.shape(preview) != (self.horizon, N_OUTPUTS):
                raise ControlInputError(
                    _INPUT_ERRORS[_tick.BAD_PREVIEW].format(horizon=self.horizon)
                )
            padded[:, :N_OUTPUTS] = preview
            preview = padded
        code = self._tick.prepare(xi, np.ascontiguousarray(preview, dtype=float))
        if code != _tick.PREPARE_OK:
            raise ControlInputError(_INPUT_ERRORS[code].format(horizon=self.horizon))
        f, lower, upper = self._f, self._lower, self._upper
        u_prev = self._u_prev.copy()
        free = self._free.copy()
        divergence = ""
        if self.watchdog is not None and self._predicted_dy is not None:
            verdict = self.watchdog.update(self._predicted_dy, free[self._dx_outputs])
            self.divergence = verdict
            divergence = verdict.reason  # non-empty exactly when the LQR must fly
        gain: FloatArray | None = None
        if self._schedule:
            gain = self._scheduled(u_prev)
            f = f * gain

        status = MPCStatus.OPTIMAL
        reason = ""
        slack = 0.0
        iterations = 0
        du: FloatArray | None = None
        start = self._clock()
        if not divergence:  # a diverging plan is not worth solving: the LQR flies
            try:
                sol = self._solver.solve(f, lower, upper)
                du, iterations = sol.x, sol.iterations
            except InfeasibleError as err:
                reason = str(err)
                if self._relaxed is not None:
                    du, slack, iterations, reason = self._solve_relaxed(f, lower, upper)
                    status = MPCStatus.RELAXED
            except SolverError as err:
                reason = str(err)
        solve_time_s = self._clock() - start
        if du is not None and solve_time_s > self._deadline_s:
            reason = f"deadline overrun: solve took {solve_time_s * 1e3:.2f} ms"
            du = None

        plan = self._last_plan
        if divergence:
            plan, reason = None, divergence
        if du is not None:
            prediction = MPCPrediction(du, u_prev, free, True, self.prediction, gain)
            self._last_plan = prediction
            self._ticks_since_plan = 0
            self._tick.commit(du)  # u(k) = clip(u(k-1) + du[:4]) over v[:4]
            u = self._u_prev.copy()
        else:
            if plan is not None and self._ticks_since_plan < self._max_shifted:
                self._ticks_since_plan += 1
                status = MPCStatus.SHIFTED
                u = np.clip(self._shifted_move(plan), self.u_min, self.u_max)
            else:
                self._last_plan = None
                status = MPCStatus.FALLBACK
                u = self.lqr.command(xi, self._ref[0, [0, 1, 2, YAW_OUTPUT]])
            applied = np.zeros(self.control_horizon * self.n_inputs)
            applied[: self.n_inputs] = u - u_prev
            prediction = MPCPrediction(applied, u_prev, free, False, self.prediction, gain)
            self._u_prev[:] = u
        # Delta x(k) and u(k) - u(k-1) for the next tick's observer: [_dx_prev, _move_prev]
        _tick.record(self._observer_in, free, u, u_prev)
        if self.watchdog is not None:
            squared_move = u * u - u_prev * u_prev
            self._predicted_dy = (
                self._one_step_dx @ free[: self.n_states] + self._one_step_squared @ squared_move
            )
        return MPCResult(
            u=u,
            status=status,
            solve_time_s=solve_time_s,
            iterations=iterations,
            slack=slack,
            reason=reason,
            prediction=prediction,
        )

    def observed_state(self, state: FloatArray) -> FloatArray:
        """``state`` with its translational part replaced by the increment observer's.

        With g = ``mpc.translation_increment_gain``, the translational part of the increment
        becomes g (x(k) - x(k-1)) + (1 - g) (A Delta x(k-1) + B Delta u(k-1)): the measured
        increment blended with the one the model predicts from the last tick's increment
        and move (x(k-1) is the state the last tick fed on). The attitude, the yaw and any
        rotor states are passed as measured (a state that is not finite stays so: the tick
        refuses it).

        Compiled (``_tick.observe``, into a new array here, into a preallocated one in
        :meth:`step`); in numpy, term by term in the same order (the batched path computes
        this, batch.py), with ``_observer_in`` = [Delta x(k-1), u(k-1) - u(k-2)] and
        ``_observer_t`` = (1 - g) [A B][TRANSLATION]' ((n + 4) x 6)::

            out = state.copy()
            out[TRANSLATION] *= g
            out[TRANSLATION] += self._observer_in @ self._observer_t
            out[TRANSLATION] += self._x_prev[TRANSLATION] * (1.0 - g)

        The compiled product sums in index order; numpy's BLAS may order it otherwise, so
        the two agree to an ulp or so of the translation (tests/test_mpc.py checks 1e-12).

        Args:
            state: the measured state xi(k) in the model frame (m, m/s, rad, rad/s; rotor
                speeds rad/s past the 12), at least the 6 translational states long.

        Returns:
            A new array: ``state`` with x, xd, y, yd, z, zd observed (m, m/s).
        """
        g = self.increment_gain
        if g is None:
            return state
        xi = np.ascontiguousarray(state, dtype=float)
        out: FloatArray = _tick.observe(
            np.empty_like(xi), xi, self._x_prev, self._observer_in, self._observer_t, g
        )
        return out

    def _scheduled(self, u_prev: FloatArray) -> FloatArray:
        """Re-linearise B at the rotor speeds last applied: the QP's matrices for this tick.

        Thrust and torque go as W^2, so their derivatives go as W: B(W) is the hover B with
        column i scaled by W_i / W_hover, and the condensed G by the same factor per stacked
        increment (d). The Hessian becomes d H_y d + H_u and the output rows of A G_c d; the
        linear term is scaled by d by the caller. The motor rows and the bounds are unchanged.

        Returns:
            d, one factor per stacked increment (M x 4), clipped to [0.2, 5].
        """
        per_input = np.clip(u_prev / self.model.u_bar, 0.2, 5.0)
        gain: FloatArray = np.tile(per_input, self.control_horizon)
        h = gain[:, None] * self._hessian_outputs * gain[None, :] + self._hessian_inputs
        nu = self._nu
        a = self.constraint_matrix.copy()
        a[nu:] *= gain[None, :]
        self._solver.update_matrices(h, a)
        relaxed = self._relaxed
        if relaxed is not None:
            h_rel = self._h_rel.copy()
            h_rel[:nu, :nu] = h
            a_rel = self._a_rel.copy()
            a_rel[nu:-1, :nu] *= gain[None, :]
            relaxed.update_matrices(h_rel, a_rel)
        return gain

    def _shifted_move(self, plan: MPCPrediction) -> FloatArray:
        """The input the last solved ``plan`` holds on this tick (its latest move so far,
        held after the last)."""
        inputs = plan.inputs_rad_s
        if inputs is None:  # never: only solved plans are kept
            raise SolverError("no_plan", "the kept plan was not a solved one")
        index = bisect.bisect_right(self.move_steps, self._ticks_since_plan) - 1
        move: FloatArray = inputs[index]
        return move

    def _solve_relaxed(
        self, f: FloatArray, hard_lower: FloatArray, hard_upper: FloatArray
    ) -> tuple[FloatArray | None, float, int, str]:
        """Re-solve with one slack s >= 0 widening every output band by s (exact penalty).

        Rows: motor rows as in the hard QP; ``G_c dU + s >= y_min - F_c``;
        ``G_c dU - s <= y_max - F_c``; ``s >= 0``.
        """
        relaxed = self._relaxed
        if relaxed is None:
            return None, 0.0, 0, "no output constraints to relax"
        nu, inf = self._nu, self._inf_rows
        lower = np.concatenate([hard_lower, -inf, [0.0]])
        upper = np.concatenate([hard_upper[:nu], inf, hard_upper[nu:], [np.inf]])
        try:
            sol = relaxed.solve(np.append(f, self._slack_linear), lower, upper)
        except SolverError as err:
            return None, 0.0, 0, f"relaxed QP failed: {err}"
        return sol.x[:-1], float(sol.x[-1]), sol.iterations, "hard QP infeasible"
