"""What every controller shares: its result and its interface.

The MPC and the baselines (PID, backstepping) all satisfy :class:`Controller`; the daemon
and the in-process closed loop only see this interface.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from typing import NamedTuple, Protocol

from offboard.core.model import FloatArray
from offboard.errors import OffboardError

Clock = Callable[[], float]
"""Monotonic seconds, read by a controller only to time its own work (solve deadlines).

The pure core never reads a clock by itself: the shell that builds a controller hands it one
(``time.perf_counter`` on the vehicle, a scripted sequence in tests).
"""


class ControlStatus(str, enum.Enum):
    """How the command of a tick was obtained.

    ``optimal`` .. ``fallback`` are the rungs 1-4 of the fallback ladder (README, 'The controller');
    ``direct`` is a controller that solves no optimisation (PID, backstepping).
    """

    OPTIMAL = "optimal"
    RELAXED = "relaxed"
    SHIFTED = "shifted"
    FALLBACK = "fallback"
    DIRECT = "direct"


class ControlInputError(OffboardError):
    """The state or preview handed to a controller has the wrong shape or is not finite."""


class Prediction(Protocol):
    """What a predictive controller expects behind a command, worked out when first asked."""

    @property
    def outputs(self) -> FloatArray:
        """N x 6 predicted outputs y(k+1..k+N) = [x, y, z, phi, theta, psi] (m, rad)."""
        ...

    @property
    def inputs_rad_s(self) -> FloatArray | None:
        """M x 4 planned rotor speeds u(k..k+M-1), rad/s; None where no plan was solved."""
        ...


class ControlResult(NamedTuple):
    """The outcome of one controller tick (an immutable record; a named tuple rather than a
    frozen dataclass because one is made every tick and costs half as much to build).

    Attributes:
        u: rotor speeds to apply, rad/s (inside the motor limits).
        status: which rung of the ladder produced ``u``.
        solve_time_s: wall time spent in QP solves this tick, s (0 for direct laws).
        iterations: QP iterations this tick (nominal plus relaxed).
        slack: output-constraint slack of a relaxed solve (rad or m), else 0.
        reason: why the tick left the optimal rung (empty otherwise).
        prediction: the plan and predicted outputs behind ``u`` (None for direct laws).
    """

    u: FloatArray
    status: ControlStatus
    solve_time_s: float = 0.0
    iterations: int = 0
    slack: float = 0.0
    reason: str = ""
    prediction: Prediction | None = None

    @property
    def predicted_outputs(self) -> FloatArray | None:
        """N x 6 predicted y(k+1..k+N) behind ``u`` (None if not predicted)."""
        return None if self.prediction is None else self.prediction.outputs

    @property
    def planned_inputs(self) -> FloatArray | None:
        """M x 4 planned rotor speeds u(k..k+M-1), rad/s (None if no plan)."""
        return None if self.prediction is None else self.prediction.inputs_rad_s


class Controller(Protocol):
    """A controller flying the model-frame state along an N-step output preview.

    Attributes:
        horizon: rows of preview it wants (r(k+1..k+horizon)).
    """

    horizon: int

    def reset(self, state: FloatArray, u_prev: FloatArray) -> None:
        """Start from ``state`` with ``u_prev`` (rad/s) as the last applied command."""
        ...

    def step(self, state: FloatArray, preview: FloatArray) -> ControlResult:
        """The command for [t_k, t_k + Ts] from the state xi(k) and the preview (N x 6)."""
        ...
