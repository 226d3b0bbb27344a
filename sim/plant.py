"""The "true" vehicle: RK4 integration of :func:`offboard.model.dynamics` at Ts/10.

The plant is pure: it holds a state and advances it by a given time with a given command;
it never reads a clock. Per-motor speed limits are applied to the command (a real ESC
saturates), so a controller that asks for more than motor 3 can give gets what it gets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from offboard.model import N_INPUTS, N_STATES, FloatArray, VehicleParams, dynamics


@dataclass(frozen=True)
class PlantOptions:
    """How the plant integrates.

    Attributes:
        substeps: RK4 steps per control period (the paper's Ts/10 is 10).
    """

    substeps: int = 10


def rk4_step(xi: FloatArray, omega_rad_s: FloatArray, dt_s: float, p: VehicleParams) -> FloatArray:
    """One classical Runge-Kutta 4 step of the dynamics with the rotor speeds held."""
    k1 = dynamics(xi, omega_rad_s, p)
    k2 = dynamics(xi + 0.5 * dt_s * k1, omega_rad_s, p)
    k3 = dynamics(xi + 0.5 * dt_s * k2, omega_rad_s, p)
    k4 = dynamics(xi + dt_s * k3, omega_rad_s, p)
    return xi + (dt_s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class Plant:
    """The simulated quadrotor.

    Args:
        params: the "true" vehicle parameters (may differ from the controller's).
        state: initial 12-vector state in the model frame.
        options: integration options.
    """

    def __init__(
        self, params: VehicleParams, state: FloatArray, options: PlantOptions | None = None
    ):
        self.params = params
        self.options = options or PlantOptions()
        self.state = np.array(state, dtype=float).reshape(N_STATES)
        self.omega_rad_s = np.zeros(N_INPUTS)

    def saturate(self, omega_rad_s: FloatArray) -> FloatArray:
        """Clip a rotor-speed command to the true per-motor limits, rad/s."""
        return np.clip(omega_rad_s, self.params.u_min_rad_s, self.params.u_max_rad_s)

    def advance(self, omega_rad_s: FloatArray, duration_s: float) -> FloatArray:
        """Hold ``omega_rad_s`` (saturated) for ``duration_s`` seconds and return the new state."""
        self.omega_rad_s = self.saturate(np.asarray(omega_rad_s, dtype=float))
        steps = self.options.substeps
        dt = duration_s / steps
        xi = self.state
        for _ in range(steps):
            xi = rk4_step(xi, self.omega_rad_s, dt, self.params)
        self.state = xi
        return xi.copy()
