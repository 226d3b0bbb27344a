"""The stabilising fallback of the ladder: a discrete LQR around hover, saturated.

It uses the same linear prediction model as the MPC. It regulates towards a hover point at
the reference position, with the position error clipped so that a far target cannot make
it aggressive: it is there to keep the vehicle upright while the QP recovers.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from offboard.core.frames import wrap_pi
from offboard.core.model import PSI, FloatArray, LinearModel, X, Y, Z

DEFAULT_STATE_WEIGHTS = (1.0, 1.0, 1.0, 1.0, 4.0, 2.0, 20.0, 1.0, 20.0, 1.0, 4.0, 1.0)
ROTOR_STATE_WEIGHT = 1.0e-6
"""Q weight on each rotor-speed state, 1/(rad/s)^2: rotor speeds are free, only the body counts."""


class HoverLQR:
    """u = u_bar - K (xi - xi_target), clipped to the motor limits.

    Args:
        model: the discrete linear model about hover (A, B, xi_bar, u_bar).
        u_min_rad_s, u_max_rad_s: per-motor limits, rad/s.
        state_weights: diagonal of Q, per rigid-body state (rotor states, when the model has
            them, get ``ROTOR_STATE_WEIGHT``).
        input_weight: diagonal value of R, per motor (1/(rad/s)^2).
        max_position_error_m: each position error component is clipped to this, m.
    """

    def __init__(
        self,
        model: LinearModel,
        u_min_rad_s: FloatArray,
        u_max_rad_s: FloatArray,
        state_weights: tuple[float, ...] = DEFAULT_STATE_WEIGHTS,
        input_weight: float = 1e-2,
        max_position_error_m: float = 1.0,
    ):
        rotor = (ROTOR_STATE_WEIGHT,) * (model.n_states - len(state_weights))
        q = np.diag((*state_weights, *rotor))
        r = input_weight * np.eye(model.b.shape[1])
        p = scipy.linalg.solve_discrete_are(model.a, model.b, q, r)
        self.gain = np.linalg.solve(r + model.b.T @ p @ model.b, model.b.T @ p @ model.a)
        self.u_bar = model.u_bar.copy()
        self.u_min = np.asarray(u_min_rad_s, dtype=float)
        self.u_max = np.asarray(u_max_rad_s, dtype=float)
        self.max_position_error_m = max_position_error_m

    def command(self, state: FloatArray, target_xyz_yaw: FloatArray) -> FloatArray:
        """Rotor speeds (rad/s) that hold hover towards ``[x, y, z, psi]`` (model frame).

        Velocities, roll, pitch and their rates are regulated to zero.
        """
        error = np.array(state, dtype=float)
        clip = self.max_position_error_m
        for axis, idx in enumerate((X, Y, Z)):
            error[idx] = np.clip(state[idx] - target_xyz_yaw[axis], -clip, clip)
        error[PSI] = wrap_pi(float(state[PSI] - target_xyz_yaw[3]))
        u: FloatArray = np.clip(self.u_bar - self.gain @ error, self.u_min, self.u_max)
        return u
