"""Type stub of the compiled per-tick arithmetic (``_tick.c``; its header comment is the spec)."""

from collections.abc import Sequence

from offboard.core.model import FloatArray

PREPARE_OK: int
BAD_STATE: int
BAD_PREVIEW: int
NOT_FINITE_STATE: int
NOT_FINITE_PREVIEW: int

def wrap_pi(angle: float, /) -> float:
    """The angle wrapped to [-pi, pi), exactly as ``offboard.core.frames.wrap_pi``."""

def observe(
    out: FloatArray,
    state: FloatArray,
    x_prev: FloatArray,
    observer_in: FloatArray,
    observer_t: FloatArray,
    gain: float,
    /,
) -> FloatArray:
    """``out`` = ``state`` with ``out[:t]`` = g state[:t] + observer_in @ observer_t
    + (1 - g) x_prev[:t] (observer_t m x t), numpy's order; returns ``out``."""

def record(observer_in: FloatArray, dx: FloatArray, u: FloatArray, u_prev: FloatArray, /) -> None:
    """``observer_in`` = [dx[:n], u - u_prev] with n = len(observer_in) - len(u)."""

class Tick:
    """The MPC's per-tick linear term and bounds; holds the caller's work arrays."""

    horizon: int

    def __init__(
        self,
        k: FloatArray,
        bound_map: FloatArray,
        lower0: FloatArray,
        upper0: FloatArray,
        output_state: Sequence[int],
        yaw_state: int,
        yaw_output: int,
        u_min: FloatArray,
        u_max: FloatArray,
        v: FloatArray,
        x_prev: FloatArray,
        f: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
    ) -> None: ...
    def prepare(self, state: FloatArray, preview: FloatArray, /) -> int:
        """Fill v, f, lower, upper from x(k) and the preview; commit x(k) as x(k-1)."""

    def commit(self, du: FloatArray, /) -> None:
        """u(k) = clip(u(k-1) + du[:p], u_min, u_max), written over v[:p] (rad/s)."""

class Residual:
    """The primal residual of solutions of one constraint matrix A (m x n)."""

    rows: int
    columns: int

    def __init__(self, a: FloatArray) -> None: ...
    def max_violation(self, x: FloatArray, lower: FloatArray, upper: FloatArray, /) -> float:
        """Largest amount by which A x leaves [lower, upper]; 0 inside, inf if x not finite."""
