"""Dense QP layer: a persistent DAQP fast path and any other backend through qpsolvers.

Problems have the form::

    minimise  1/2 x' H x + f' x   subject to   lower <= A x <= upper

where H and A are fixed once per configuration (:meth:`QPSolver.setup`) and only ``f``,
``lower`` and ``upper`` change per solve. Rows may be one-sided (``+-inf``). Every solution
is checked (finite, primal residual) before it is returned: a solution that fails the
check raises :class:`SolverError`, an infeasible problem :class:`InfeasibleError`.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from offboard.core.control._tick import Residual
from offboard.core.control.base import Clock
from offboard.core.model import FloatArray
from offboard.errors import ConfigError, InfeasibleError, SolverError

DAQP_INFEASIBLE = -1


class QPSolution(NamedTuple):
    """A checked solution (an immutable record; a tuple because it is made every tick).

    Attributes:
        x: the primal solution.
        iterations: solver iterations (0 where the backend does not report them).
        solve_time_s: time the backend reports for the solve (or measured around it), s.
        max_violation: largest constraint violation of ``x``, in the rows' units.
    """

    x: FloatArray
    iterations: int
    solve_time_s: float
    max_violation: float


@dataclass(frozen=True)
class QPData:
    """The data of one QP instance, kept on errors for post-mortem analysis."""

    h: FloatArray
    f: FloatArray
    a: FloatArray
    lower: FloatArray
    upper: FloatArray


def check_solution(
    x: FloatArray,
    residual: Residual,
    lower: FloatArray,
    upper: FloatArray,
    tolerance: float,
) -> float:
    """Check a backend's answer; return its primal residual or raise :class:`SolverError`.

    Checks that ``x`` is a finite float64 vector of the right size and that its primal
    residual (the largest amount by which ``A x`` leaves [lower, upper], computed by
    ``residual`` for the problem's A) is at most ``tolerance``, in the rows' own units
    (rad/s for motor rows, rad or m for output rows).
    """
    try:
        violation = residual.max_violation(x, lower, upper)
    except (ValueError, BufferError) as err:
        raise SolverError(
            "not_finite", f"solution is not a float vector of the right size: {err}"
        ) from err
    if violation == math.inf:
        raise SolverError("not_finite", "solution is not finite")
    if not violation <= tolerance:
        raise SolverError("residual", f"primal residual {violation:.3g} exceeds tolerance")
    return violation


class QPSolver(abc.ABC):
    """A dense QP backend with fixed H and A.

    Args:
        tolerance: primal tolerance given to the backend and used to check solutions.
        iteration_limit: iteration cap given to the backend.
    """

    name: str = "abstract"

    def __init__(self, tolerance: float = 1e-6, iteration_limit: int = 1000):
        self.tolerance = tolerance
        self.iteration_limit = iteration_limit
        self._h = np.zeros((0, 0))
        self._a = np.zeros((0, 0))
        self._residual = Residual(self._a)
        self.active_rows = 0
        """Constraints in the working set the next solve starts from (a warm start; 0 for a
        backend that starts every solve cold)."""

    def setup(self, h: FloatArray, a: FloatArray) -> None:
        """Fix the Hessian (n x n, positive definite) and the constraint matrix (m x n)."""
        self._h = np.ascontiguousarray(h, dtype=float)
        self._a = np.ascontiguousarray(a, dtype=float)
        self._residual = Residual(self._a)
        self._setup()

    def _setup(self) -> None:  # noqa: B027 - optional hook
        """Backend-specific one-time setup."""

    def update_matrices(self, h: FloatArray, a: FloatArray) -> None:
        """Replace H and A (same shapes) between solves, keeping the workspace."""
        if h.shape != self._h.shape or a.shape != self._a.shape:
            raise SolverError("setup", "update_matrices needs the shapes given to setup")
        self._h = np.ascontiguousarray(h, dtype=float)
        self._a = np.ascontiguousarray(a, dtype=float)
        self._residual = Residual(self._a)
        self._update_matrices()

    def _update_matrices(self) -> None:  # noqa: B027 - optional hook
        """Backend-specific update after H and A changed (default: nothing persistent)."""

    def forget(self) -> None:  # noqa: B027 - optional hook
        """Forget any warm start: the next solve starts as the first one after setup."""

    def solve(self, f: FloatArray, lower: FloatArray, upper: FloatArray) -> QPSolution:
        """Solve with a new linear term and bounds; the result is checked.

        Raises:
            InfeasibleError: the constraints admit no point.
            SolverError: the backend failed or its answer did not pass the checks.
        """
        x, iterations, solve_time_s, infeasible = self._solve(f, lower, upper)
        try:
            if infeasible:
                raise InfeasibleError(f"{self.name}: constraints are infeasible")
            if x is None:
                raise SolverError("failed", f"{self.name}: no solution")
            violation = check_solution(x, self._residual, lower, upper, self.tolerance * 10.0)
        except SolverError as err:
            err.problem = QPData(self._h, f.copy(), self._a, lower.copy(), upper.copy())
            raise
        return QPSolution(x, iterations, solve_time_s, violation)

    @abc.abstractmethod
    def _solve(
        self, f: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[FloatArray | None, int, float, bool]:
        """Return (x or None, iterations, solve time in s, infeasible flag)."""


class DaqpSolver(QPSolver):
    """DAQP with one persistent workspace: set up once, warm-started from the last active set."""

    name = "daqp"

    def _setup(self) -> None:
        import daqp

        self._model = daqp.Model()
        m = self._a.shape[0]
        self._model.settings = {"primal_tol": self.tolerance, "iter_limit": self.iteration_limit}
        flag, _ = self._model.setup(
            self._h, np.zeros(self._h.shape[0]), self._a, np.full(m, np.inf), np.full(m, -np.inf)
        )
        if flag < 0:
            raise SolverError("setup", f"daqp setup failed with exit flag {flag}")

    def _update_matrices(self) -> None:
        self._model.update(H=self._h, A=self._a)

    def forget(self) -> None:
        """Empty the working set (what the first solve after setup starts from)."""
        self._model.update(sense=np.zeros(self._a.shape[0], dtype=np.int32))
        self.active_rows = 0

    def _solve(
        self, f: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[FloatArray | None, int, float, bool]:
        self._model.update(f=f, bupper=upper, blower=lower)
        x, _fval, flag, info = self._model.solve()
        iterations = int(info["iterations"])
        solve_time_s = float(info["solve_time"])
        if flag == DAQP_INFEASIBLE:
            # Reset the working set so the next solve does not start from a bad one.
            self.forget()
            return None, iterations, solve_time_s, True
        if flag < 0:
            self.forget()
            return None, iterations, solve_time_s, False
        self.active_rows = int(np.count_nonzero(info["lam"]))
        return np.ascontiguousarray(x, dtype=float), iterations, solve_time_s, False


class QpsolversSolver(QPSolver):
    """Any solver that qpsolvers knows, re-solved from scratch through its unified API.

    One-sided rows are passed as ``G x <= h`` with only the finite sides, so solvers that
    dislike infinite bounds still work. qpsolvers reports only *whether* a solution was
    found, not why not; an unsolved hard QP is therefore treated as infeasible, so the MPC
    tries the relaxed QP (always feasible) before it replays its plan.
    """

    def __init__(
        self,
        solver: str,
        clock: Clock,
        tolerance: float = 1e-6,
        iteration_limit: int = 1000,
    ):
        import qpsolvers  # imported only when a qpsolvers backend is chosen

        self._qpsolvers = qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise ConfigError(
                f"QP backend '{solver}' is not installed "
                f"(available: {', '.join(sorted(qpsolvers.available_solvers))})",
                key="solver.backend",
            )
        super().__init__(tolerance, iteration_limit)
        self.name = f"qpsolvers:{solver}"
        self._solver = solver
        self._clock = clock

    def _solver_options(self) -> dict[str, Any]:
        if self._solver == "osqp":
            return {
                "eps_abs": self.tolerance,
                "eps_rel": self.tolerance,
                "max_iter": 100000,
                "polish": True,
                "verbose": False,
            }
        if self._solver == "daqp":
            return {"primal_tol": self.tolerance, "iter_limit": self.iteration_limit}
        return {}

    def _solve(
        self, f: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[FloatArray | None, int, float, bool]:
        qpsolvers = self._qpsolvers
        up = np.isfinite(upper)
        lo = np.isfinite(lower)
        g = np.vstack([self._a[up], -self._a[lo]])
        h = np.concatenate([upper[up], -lower[lo]])
        problem = qpsolvers.Problem(self._h, f, g, h)
        start = self._clock()
        try:
            solution = qpsolvers.solve_problem(
                problem, solver=self._solver, **self._solver_options()
            )
        except (qpsolvers.SolverError, ValueError) as err:
            raise SolverError("failed", f"{self.name}: {err}") from err
        elapsed = self._clock() - start
        if not solution.found or solution.x is None:
            return None, 0, elapsed, True
        return np.ascontiguousarray(solution.x, dtype=float), 0, elapsed, False


def make_solver(
    backend: str, clock: Clock, tolerance: float = 1e-6, iteration_limit: int = 1000
) -> QPSolver:
    """The backend named in config: ``daqp`` (persistent fast path) or a qpsolvers name.

    A ``qpsolvers:`` prefix forces the qpsolvers route (e.g. ``qpsolvers:daqp``). ``clock``
    (monotonic seconds) times the qpsolvers backends' solves; DAQP reports its own time.

    Raises:
        ConfigError: on ``solver.backend`` when the solver is not installed.
    """
    if backend == "daqp":
        return DaqpSolver(tolerance, iteration_limit)
    return QpsolversSolver(backend.removeprefix("qpsolvers:"), clock, tolerance, iteration_limit)
