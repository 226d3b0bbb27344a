"""MPC flights of one configuration stepped together: the common tick batched over the flights.

Lockstep flights (campaigns) tick at the same times. When they fly one configuration and one
reference, their MPCs share every matrix (the condensed QP, the structure of its bounds) and
their compensators the timing of the commands in flight (the delay estimate is the config's),
so what a tick computes is matrix products of those with per-flight vectors: the state
carried over the delay with the rotor estimate, the linear term f = K [Delta x, y, R] and
the bounds.

The QP is strictly convex: where its unconstrained minimiser dU* = -H^-1 f satisfies every
row exactly, it is the optimum (which DAQP returns to solver precision; another backend
returns it to its own tolerance, so its flights agree to that). A tick is *common*
for a flight when its state is finite, the divergence watchdog (if enabled) neither holds
nor trips, and either dU* is feasible or the flight's own hard-QP solver (the per-flight
path's) solves the tick: the MPC's answer is then ``optimal`` with that plan. Any other tick
(the QP infeasible or the solver failing, the watchdog, a state that is not finite) is flown
by the flight's own :class:`~offboard.core.control.flight.FlightController`, so the relaxed
QP, the shifted plan, the LQR, the statuses and the command clip are the per-flight code's;
the outcome of the hard solve already made is replayed to it, not solved again.

The per-flight objects are the truth. :class:`BatchMPC` reads their state at construction;
before a flight's per-flight tick it writes into its objects the state the per-flight path
would have left there (to rounding: batched products sum in another order, about 1e-15
relative): the previous state and command, the last plan and the ticks since it, the
compensator's command history and rotor estimate, the watchdog's filter and verdict, and the
solver's working set (emptied, as DAQP leaves it after an unconstrained optimum); after the
tick it reads the state back. Between per-flight ticks the objects are not kept current
(``FlightController.carried_state`` included).

Lockstep only: states have age 0, no rotor speeds are measured, and solve times are not
measured (the MPC's clock must read 0, as campaigns give it: no wall-clock deadline).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from offboard.config.schema import Config
from offboard.core.control.base import ControlInputError, ControlStatus
from offboard.core.control.compensation import QUANTUM_S, DelayCompensator
from offboard.core.control.divergence import DivergenceVerdict
from offboard.core.control.flight import FlightController
from offboard.core.control.mpc import MPC, TRANSLATION, YAW_OUTPUT, MPCPrediction
from offboard.core.control.qp import QPSolution, QPSolver
from offboard.core.model import N_OUTPUTS, PSI, FloatArray
from offboard.errors import OffboardError, SolverError

_GOOD = (ControlStatus.OPTIMAL, ControlStatus.DIRECT)
_TWO_PI = 2.0 * math.pi
_DEG_PER_RAD = 180.0 / math.pi


class BatchError(OffboardError):
    """Flights that cannot be stepped together (not MPC, not one configuration, not in step)."""


def batchable(config: Config) -> bool:
    """Whether flights of ``config`` can be stepped by :class:`BatchMPC`: the MPC with a
    fixed input matrix (``mpc.schedule_input_matrix`` re-builds H per flight and tick)."""
    return config.controller == "mpc" and not config.mpc.schedule_input_matrix


def _wrap(angle: FloatArray) -> FloatArray:
    """Angles wrapped to [-pi, pi), element by element as ``(a + pi) % (2 pi) - pi``."""
    out: FloatArray = np.remainder(angle + math.pi, _TWO_PI) - math.pi
    return out


def _rows(x: FloatArray, m: FloatArray) -> FloatArray:
    """``x @ m`` row by row, each row's sums in the same order whatever the batch: BLAS's
    matrix product rounds a row differently with the batch's size and the row's place in
    it, which would make a flight's result depend on the chunk that flies it. A stack of
    one-row products is one vector-matrix product per row, the same call whatever the
    batch (2-3.5x quicker than ``einsum``'s loop at 500 flights)."""
    out: FloatArray = np.matmul(x[:, None, :], m)[:, 0, :]
    return out


class BatchTick(NamedTuple):
    """One tick of every flight of a batch, in the batch's order.

    Attributes:
        u: the commands, ``(B, 4)`` rad/s (a failed flight's is its previous one).
        status: each flight's rung (None: its controller refused its input).
        degraded: the status is neither ``optimal`` nor ``direct``.
        failed: the flight's controller refused its input (:class:`ControlInputError`).
    """

    u: FloatArray
    status: list[ControlStatus | None]
    degraded: NDArray[np.bool_]
    failed: NDArray[np.bool_]


class _KnownOutcome(QPSolver):
    """A flight's hard-QP solver for one per-flight tick whose solve was already made: it
    raises that solve's error again (infeasible, or failed) instead of solving."""

    name = "known"

    def __init__(self, error: SolverError):
        super().__init__()
        self._error = error

    def solve(self, f: FloatArray, lower: FloatArray, upper: FloatArray) -> QPSolution:
        raise self._error

    def _solve(
        self, f: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[FloatArray | None, int, float, bool]:
        raise self._error


class BatchMPC:
    """B MPC flights of one configuration, stepped together (see the module doc).

    Args:
        flights: the flights, each reset (:meth:`FlightController.reset`) at the same time
            and as many ticks ago as the others; their controllers are :class:`MPC` of one
            configuration with a fixed input matrix (:func:`batchable`).

    Raises:
        BatchError: the flights are not of one batchable configuration or not in step.
    """

    def __init__(self, flights: Sequence[FlightController]):
        if not flights:
            raise BatchError("a batch needs at least one flight")
        mpcs = [f.controller for f in flights]
        first = mpcs[0]
        if not isinstance(first, MPC) or not batchable(first.config):
            raise BatchError("only MPC flights with a fixed input matrix can be batched")
        for m in mpcs:
            if not isinstance(m, MPC) or m.config != first.config:
                raise BatchError("the flights of a batch must fly MPCs of one configuration")
        self.flights = list(flights)
        self._mpcs: list[MPC] = [m for m in mpcs if isinstance(m, MPC)]
        comp = flights[0].compensator
        self._comp0 = comp
        self._delay_s = comp.actuator_delay_s
        self._lead_s = comp.lead_s(0.0)
        self._max_lead_s = comp.max_lead_s
        self._rotor_states = comp.rotor_states
        self._tau_s = comp.model.motor_time_constant_s
        self._x_bar = comp.model.x_bar
        self._u_bar = comp.model.u_bar

        m = first
        n_in, n_y = m.n_inputs, m.n_outputs
        n_x = m.model.a.shape[0]
        self._n_in, self._n_x, self._n_y = n_in, n_x, n_y
        n_free = n_x + n_y
        self._n_free = n_free
        # dU* = -H^-1 K z, z = [Delta x, y, R]: the free part per flight, the reference part
        # once per tick (one reference), plus whole turns of the yaw reference per flight.
        k_all = m._k_all
        solved = -np.linalg.solve(m.hessian, k_all)
        yaw_cols = np.arange(m.horizon) * n_y + YAW_OUTPUT
        self._p_free_t = np.ascontiguousarray(solved[:, :n_free].T)
        self._p_ref = np.ascontiguousarray(solved[:, n_free:])
        self._p_yaw = solved[:, n_free:][:, yaw_cols].sum(axis=1)
        self._k_free_t = np.ascontiguousarray(k_all[:, :n_free].T)
        self._k_ref = np.ascontiguousarray(k_all[:, n_free:])
        self._k_yaw = k_all[:, n_free:][:, yaw_cols].sum(axis=1)
        self._bound_map_t = np.ascontiguousarray(m._bound_map.T)
        self._lower0, self._upper0 = m._lower0, m._upper0
        self._constraints_t = np.ascontiguousarray(m.constraint_matrix.T)
        self._output_state = np.array(
            [int(np.flatnonzero(row)[0]) for row in m.model.c], dtype=np.intp
        )
        self._u_min, self._u_max = m.u_min, m.u_max
        self._increment_gain = m.increment_gain
        self._observer_t = m._observer_t
        self._ref = np.zeros((m.horizon, n_y))
        self._watch = m.watchdog is not None
        self._dx_outputs = m._dx_outputs
        self._one_step_dx_t = np.ascontiguousarray(m._one_step_dx.T)
        self._one_step_squared_t = np.ascontiguousarray(m._one_step_squared.T)
        if m.watchdog is not None:
            wd = m.watchdog
            self._alpha = wd._alpha
            self._bound_position_m, self._bound_attitude_deg = (
                wd.bound_position_m,
                wd.bound_attitude_deg,
            )

        b, nu = len(flights), m.control_horizon * n_in
        self._x_prev = np.zeros((b, n_x))
        self._dx_prev = np.zeros((b, n_x))
        self._move_prev = np.zeros((b, n_in))
        self._u_prev = np.zeros((b, n_in))
        self._plan_du = np.zeros((b, nu))
        self._plan_u_prev = np.zeros((b, n_in))
        self._plan_free = np.zeros((b, n_free))
        self._has_plan = np.zeros(b, dtype=bool)
        self._since_plan = np.zeros(b, dtype=np.int64)
        self._warm = np.zeros(b, dtype=bool)  # the hard solver's working set is not empty
        self._rotor = np.zeros((b, n_in))
        self._error_position_m = np.zeros(b)
        self._error_attitude_deg = np.zeros(b)
        self._diverged = np.zeros(b, dtype=bool)
        self._held = np.zeros(b, dtype=np.int64)
        self._trips = np.zeros(b, dtype=np.int64)
        self._predicted_dy = np.zeros((b, N_OUTPUTS))
        self._has_prediction = np.zeros(b, dtype=bool)
        self._verdict_batched = np.zeros(b, dtype=bool)

        # The compensators' command histories, one entry per command: (effect time s,
        # commands (B, 4) rad/s, commands - u_bar); every flight's must have the same times.
        histories = [list(f.compensator._history) for f in flights]
        times = [e for e, _, _ in histories[0]]
        rotor_times = {f.compensator._rotor_time_s for f in flights}
        if any([e for e, _, _ in h] != times for h in histories) or len(rotor_times) != 1:
            raise BatchError("the flights of a batch must be reset at one time, in step")
        self._rotor_time_s = rotor_times.pop()
        self._history: deque[tuple[float, FloatArray, FloatArray]] = deque(
            (
                (
                    e,
                    np.array([h[j][1] for h in histories]),
                    np.array([h[j][2] for h in histories]),
                )
                for j, e in enumerate(times)
            ),
            maxlen=comp._history.maxlen,
        )
        for i in range(b):
            self._load(i)

    def __len__(self) -> int:
        return len(self.flights)

    def keep(self, kept: NDArray[np.bool_]) -> None:
        """Keep only the flights where ``kept`` is True (the others stop: lost, or done)."""
        kept = np.asarray(kept, dtype=bool)
        self.flights = [f for f, k in zip(self.flights, kept, strict=True) if k]
        self._mpcs = [m for m, k in zip(self._mpcs, kept, strict=True) if k]
        for name in (
            "_x_prev", "_dx_prev", "_move_prev", "_u_prev", "_plan_du", "_plan_u_prev",
            "_plan_free", "_has_plan",
            "_since_plan", "_warm", "_rotor", "_error_position_m",
            "_error_attitude_deg", "_diverged", "_held", "_trips", "_predicted_dy",
            "_has_prediction", "_verdict_batched",
        ):  # fmt: skip
            setattr(self, name, getattr(self, name)[kept])
        self._history = deque(
            ((e, u[kept], du[kept]) for e, u, du in self._history), maxlen=self._history.maxlen
        )

    def step(self, states: FloatArray, preview: FloatArray, now_s: float) -> BatchTick:
        """One tick of every flight: measured 12-states ``(B, 12)`` (age 0) at ``now_s``,
        the N x 6 ``preview`` from ``now_s + lead`` that all of them fly."""
        b = len(self.flights)
        states = np.asarray(states, dtype=float)
        preview = np.asarray(preview, dtype=float)
        n_in, n_x = self._n_in, self._n_x
        with np.errstate(all="ignore"):  # a flight whose state is not finite goes per flight
            rotor = self._rotors_at(now_s)
            x = self._carry(states, rotor, now_s, now_s + self._lead_s)
            if self._increment_gain is not None:
                x = self._observed(x)
            dx = x - self._x_prev
            dx[:, PSI] = _wrap(dx[:, PSI])
            free = np.empty((b, self._n_free))
            free[:, :n_x] = dx
            free[:, n_x:] = x[:, self._output_state]
            ref = self._ref
            ref[:, :N_OUTPUTS] = preview
            offset = x[:, PSI] - ref[0, YAW_OUTPUT]
            turns = offset - _wrap(offset)
            du = _rows(free, self._p_free_t) + self._p_ref @ ref.ravel()
            turned = turns != 0.0
            if np.any(turned):
                du[turned] += turns[turned, None] * self._p_yaw
            w = np.concatenate((self._u_prev, free), axis=1)
            shift = _rows(w, self._bound_map_t)
            lower, upper = self._lower0 - shift, self._upper0 - shift
            rows = _rows(du, self._constraints_t)
            feasible = np.all((rows >= lower) & (rows <= upper), axis=1)
            # The MPC refuses a carried state or a preview that is not finite (per flight).
            finite = np.all(np.isfinite(x), axis=1) & np.isfinite(preview).all()
            feasible &= np.all(np.isfinite(du), axis=1)
        per_flight = ~finite
        # The watchdog's state before this tick: a flight that goes per flight for its solver
        # (after the watchdog's batched update) must update it there once, from this state.
        watched_before = (
            self._error_position_m.copy(),
            self._error_attitude_deg.copy(),
            self._verdict_batched.copy(),
        )
        if self._watch:
            per_flight |= self._watch_tick(free, finite)
        # The flights' own solvers solve where dU* is not feasible, and where a solver starts
        # from a working set that is not empty (as the per-flight path would have it solve).
        errors: dict[int, SolverError] = {}
        solving = np.flatnonzero(~(feasible & ~self._warm) & ~per_flight)
        if len(solving):
            # Their linear terms f = K z, each row the same vector-matrix product (and the
            # same bits) as the flight's own ``free @ K`` would be, in one call.
            fs = _rows(free[solving], self._k_free_t) + self._k_ref @ ref.ravel()
            for j in np.flatnonzero(turned[solving]).tolist():
                fs[j] = fs[j] + turns[solving[j]] * self._k_yaw
            mpcs, warm = self._mpcs, self._warm
            for j, member in enumerate(solving.tolist()):
                solver = mpcs[member]._solver
                try:
                    du[member] = solver.solve(fs[j], lower[member], upper[member]).x
                except SolverError as err:
                    errors[member] = err
                    per_flight[member] = True
                warm[member] = solver.active_rows > 0
        common = ~per_flight

        u = np.clip(self._u_prev + du[:, :n_in], self._u_min, self._u_max)
        status: list[ControlStatus | None] = [ControlStatus.OPTIMAL] * b
        degraded = np.zeros(b, dtype=bool)
        failed = np.zeros(b, dtype=bool)
        outsiders = np.flatnonzero(per_flight)
        for i in outsiders:
            self._error_position_m[i] = watched_before[0][i]
            self._error_attitude_deg[i] = watched_before[1][i]
            self._verdict_batched[i] = watched_before[2][i]
            self._store(int(i))
            flight = self.flights[i]
            mpc = self._mpcs[i]
            known = errors.get(int(i))
            hard = mpc._solver
            if known is not None:
                mpc._solver = _KnownOutcome(known)
            try:
                result = flight.step(states[i], preview, 0.0, now_s)
            except ControlInputError:
                failed[i] = True
                status[i] = None
                u[i] = self._u_prev[i]
                continue
            finally:
                mpc._solver = hard
            u[i] = result.u
            status[i] = result.status
            degraded[i] = result.status not in _GOOD

        if self._watch:
            moved = u * u - self._u_prev * self._u_prev
            self._predicted_dy = _rows(free[:, : self._n_x], self._one_step_dx_t) + _rows(
                moved, self._one_step_squared_t
            )
            self._has_prediction[:] = True
        self._plan_du = np.where(common[:, None], du, self._plan_du)
        self._plan_u_prev = np.where(common[:, None], self._u_prev, self._plan_u_prev)
        self._plan_free = np.where(common[:, None], free, self._plan_free)
        self._has_plan |= common
        self._since_plan[common] = 0
        self._x_prev = np.where(common[:, None], x, self._x_prev)
        self._dx_prev = np.where(common[:, None], dx, self._dx_prev)
        self._move_prev = np.where(common[:, None], u - self._u_prev, self._move_prev)
        self._u_prev = u
        self._rotor = rotor
        self._rotor_time_s = now_s
        self._history.append((now_s + self._delay_s, u.copy(), u - self._u_bar))
        for i in outsiders:
            if not failed[i]:
                self._load(int(i))
        return BatchTick(u.copy(), status, degraded, failed)

    def _watch_tick(self, free: FloatArray, finite: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """The watchdog's update for the flights whose tick stays common; True where the
        watchdog holds or trips (those ticks go per flight, from the state before)."""
        has = self._has_prediction & finite
        e = free[:, self._dx_outputs] - self._predicted_dy
        ex, ey, ez, ephi, etheta, epsi = e.T
        epsi = _wrap(epsi)
        alpha = self._alpha
        position_m = self._error_position_m
        position_m = position_m + alpha * (np.sqrt(ex * ex + ey * ey + ez * ez) - position_m)
        attitude_deg = self._error_attitude_deg
        attitude = np.sqrt(ephi * ephi + etheta * etheta + epsi * epsi) * _DEG_PER_RAD
        attitude_deg = attitude_deg + alpha * (attitude - attitude_deg)
        trips = (position_m > self._bound_position_m) | (attitude_deg > self._bound_attitude_deg)
        out: NDArray[np.bool_] = has & (self._diverged | trips)
        update = has & ~out
        self._error_position_m = np.where(update, position_m, self._error_position_m)
        self._error_attitude_deg = np.where(update, attitude_deg, self._error_attitude_deg)
        self._verdict_batched |= update
        return out

    def _observed(self, x: FloatArray) -> FloatArray:
        """:meth:`MPC.observed_state` over the batch."""
        g = self._increment_gain
        if g is None:
            return x
        t = TRANSLATION
        out = x.copy()
        out[:, t] *= g
        out[:, t] += _rows(np.hstack((self._dx_prev, self._move_prev)), self._observer_t)
        out[:, t] += self._x_prev[:, t] * (1.0 - g)
        return out

    def _rotors_at(self, time_s: float) -> FloatArray:
        """:meth:`DelayCompensator._rotors_at` over the batch (the estimates are not moved)."""
        w = self._rotor
        start = self._rotor_time_s
        if not self._rotor_states or time_s <= start:
            return w
        if math.isinf(start):
            start = time_s
        history = self._history
        u = history[0][1]
        tau_s = self._tau_s
        for effect_s, command, _ in history:
            if effect_s <= start:
                u = command
                continue
            if effect_s >= time_s:
                break
            w = u + (w - u) * math.exp(-(effect_s - start) / tau_s)
            start = effect_s
            u = command
        out: FloatArray = u + (w - u) * math.exp(-(time_s - start) / tau_s)
        return out

    def _carry(
        self, states: FloatArray, rotor: FloatArray, state_time_s: float, effect_time_s: float
    ) -> FloatArray:
        """:meth:`DelayCompensator.carry` over the batch."""
        x = np.concatenate((states, rotor), axis=1) if self._rotor_states else states.copy()
        start = state_time_s
        end = min(effect_time_s, state_time_s + self._max_lead_s)
        if end - start < 0.5 * QUANTUM_S:
            return x
        history = self._history
        du = history[0][2]
        dx = x - self._x_bar
        for effect_s, _, command_du in history:
            if effect_s <= start:
                du = command_du
                continue
            if effect_s >= end:
                break
            dx = self._advance(dx, du, effect_s - start)
            start = effect_s
            du = command_du
        out: FloatArray = self._x_bar + self._advance(dx, du, end - start)
        return out

    def _advance(self, dx: FloatArray, du: FloatArray, duration_s: float) -> FloatArray:
        transition = self._comp0.transition(duration_s)
        if transition is None:
            return dx
        a, b = transition
        out: FloatArray = _rows(dx, a.T) + _rows(du, b.T)
        return out

    def _store(self, i: int) -> None:
        """Write flight ``i``'s state (as of before this tick) into its own objects."""
        flight, mpc = self.flights[i], self._mpcs[i]
        comp: DelayCompensator = flight.compensator
        comp._history.clear()
        comp._history.extend((e, u[i].copy(), du[i].copy()) for e, u, du in self._history)
        comp._rotor_time_s = self._rotor_time_s
        comp._rotor_rad_s = self._rotor[i].copy()
        mpc._x_prev[:] = self._x_prev[i]
        mpc._dx_prev[:] = self._dx_prev[i]
        mpc._move_prev[:] = self._move_prev[i]
        mpc._u_prev[:] = self._u_prev[i]
        mpc._last_plan = (
            MPCPrediction(
                self._plan_du[i].copy(),
                self._plan_u_prev[i].copy(),
                self._plan_free[i].copy(),
                True,
                mpc.prediction,
            )
            if self._has_plan[i]
            else None
        )
        mpc._ticks_since_plan = int(self._since_plan[i])
        wd = mpc.watchdog
        if wd is not None:
            wd.error_position_m = float(self._error_position_m[i])
            wd.error_attitude_deg = float(self._error_attitude_deg[i])
            wd._diverged = bool(self._diverged[i])
            wd._held = int(self._held[i])
            wd.trips = int(self._trips[i])
            mpc._predicted_dy = self._predicted_dy[i].copy() if self._has_prediction[i] else None
            if self._verdict_batched[i]:
                mpc.divergence = DivergenceVerdict(
                    False, False, wd.error_position_m, wd.error_attitude_deg
                )

    def _load(self, i: int) -> None:
        """Read flight ``i``'s state from its own objects (after a per-flight tick)."""
        flight, mpc = self.flights[i], self._mpcs[i]
        comp = flight.compensator
        self._rotor[i] = comp._rotor_rad_s
        self._x_prev[i] = mpc._x_prev
        self._dx_prev[i] = mpc._dx_prev
        self._move_prev[i] = mpc._move_prev
        self._u_prev[i] = mpc._u_prev
        plan = mpc._last_plan
        self._has_plan[i] = plan is not None
        if plan is not None:
            self._plan_du[i] = plan.increments_rad_s
            self._plan_u_prev[i] = plan.u_prev_rad_s
            self._plan_free[i] = plan.free
        self._since_plan[i] = mpc._ticks_since_plan
        self._warm[i] = mpc._solver.active_rows > 0
        wd = mpc.watchdog
        if wd is not None:
            self._error_position_m[i] = wd.error_position_m
            self._error_attitude_deg[i] = wd.error_attitude_deg
            self._diverged[i] = wd.diverged
            self._held[i] = wd._held
            self._trips[i] = wd.trips
            predicted = mpc._predicted_dy
            self._has_prediction[i] = predicted is not None
            if predicted is not None:
                self._predicted_dy[i] = predicted
            self._verdict_batched[i] = False


__all__ = ["BatchError", "BatchMPC", "BatchTick", "batchable"]
