"""The mixer of the model's motor layout: body thrust and torques to rotor speeds.

Motors are 1 front, 2 right, 3 rear, 4 left; 1 and 3 spin clockwise seen from above
(README, 'Conventions'). From :func:`offboard.core.model.dynamics`::

    T       = b (W1^2 + W2^2 + W3^2 + W4^2)      total thrust, N
    tau_phi = L b (W4^2 - W2^2)                  roll torque, N m
    tau_the = L b (W3^2 - W1^2)                  pitch torque, N m
    tau_psi = d (W1^2 - W2^2 + W3^2 - W4^2)      yaw torque, N m

which inverts to the squared speeds below. Each squared speed is clipped to the motor's
[min^2, max^2] before the square root: a demand the motors cannot give is simply not
given (no priority between axes), as a plain ESC saturation would do.
"""

from __future__ import annotations

import numpy as np

from offboard.core.model import FloatArray, VehicleParams


def squared_speeds(
    thrust_n: float,
    torque_roll_n_m: float,
    torque_pitch_n_m: float,
    torque_yaw_n_m: float,
    params: VehicleParams,
) -> FloatArray:
    """Unsaturated squared rotor speeds (rad/s)^2 giving the wrench exactly (may be < 0)."""
    b = params.thrust_coefficient_n_s2
    lb = params.arm_length_m * b
    d = params.drag_coefficient_n_m_s2
    t4 = thrust_n / (4.0 * b)
    roll = torque_roll_n_m / (2.0 * lb)
    pitch = torque_pitch_n_m / (2.0 * lb)
    yaw = torque_yaw_n_m / (4.0 * d)
    return np.array([t4 - pitch + yaw, t4 - roll - yaw, t4 + pitch + yaw, t4 + roll - yaw])


def mix(
    thrust_n: float,
    torque_roll_n_m: float,
    torque_pitch_n_m: float,
    torque_yaw_n_m: float,
    params: VehicleParams,
) -> FloatArray:
    """Rotor speeds (rad/s) for a wrench, each saturated to its motor's limits."""
    w2 = squared_speeds(thrust_n, torque_roll_n_m, torque_pitch_n_m, torque_yaw_n_m, params)
    lo = params.u_min_rad_s
    hi = params.u_max_rad_s
    return np.sqrt(np.clip(w2, lo * lo, hi * hi))


__all__ = ["mix", "squared_speeds"]
