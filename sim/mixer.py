"""The emulated autopilots' mixer: collective thrust and body torques to rotor speeds.

Inverts the model's allocation (:func:`offboard.core.model.dynamics`; motors 1 front,
2 right, 3 rear, 4 left)::

    T     = b (W1^2 + W2^2 + W3^2 + W4^2)
    tau_x = L b (W4^2 - W2^2)            (roll, body FLU)
    tau_y = L b (W3^2 - W1^2)            (pitch)
    tau_z = d (W1^2 - W2^2 + W3^2 - W4^2) (yaw)

in the squared speeds ``s_i = W_i^2``, each limited to ``[0, W_max_i^2]`` (per motor, so an
asymmetric airframe keeps its own limits). When the demand does not fit, the priorities are:

1. **roll and pitch first**: their differential is kept whole if some collective fits it
   (it is scaled down, both axes by one factor so the torque keeps its direction, only when
   even the full range of the motors cannot hold it);
2. **then thrust**: the collective is moved (down at the top, up at the bottom) by the least
   that makes the roll/pitch differential fit: the vehicle stays level-able at the cost of
   thrust, as PX4's mixer without airmode does roughly at the top; at the bottom this is
   airmode-like for roll and pitch (a tilted vehicle commanded to zero thrust still rights
   itself), a deliberate choice for an emulator whose job is to stay level-able;
3. **yaw last**: scaled down (by one factor) until every motor is within its range.

Pure: numbers in, numbers out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from offboard.core.model import FloatArray, VehicleParams

ROLL_PITCH_SIGNS = np.array([[0.0, -1.0], [-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
"""d s_i / d(roll, pitch) in units of tau / (2 L b): motor 4 (left) rolls right-down (+x)."""
YAW_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])
"""d s_i / d(yaw) in units of tau_z / (4 d): motors 1 and 3 (clockwise) push +z."""
_YAW_SIGNS = tuple(float(v) for v in YAW_SIGNS)


@dataclass(frozen=True)
class MixResult:
    """What the mixer gave and what it had to give up.

    Attributes:
        omega_rad_s: rotor speed commands, motors 1..4, rad/s.
        roll_pitch_scale: fraction of the roll/pitch torque kept (1: all).
        yaw_scale: fraction of the yaw torque kept (1: all).
        thrust_n: collective thrust actually mixed (after the shift that kept roll/pitch), N.
    """

    omega_rad_s: FloatArray
    roll_pitch_scale: float
    yaw_scale: float
    thrust_n: float

    @property
    def saturated(self) -> bool:
        """Whether any demand was cut (roll/pitch, yaw or thrust is not what was asked)."""
        return self.roll_pitch_scale < 1.0 or self.yaw_scale < 1.0


def _largest_fitting_scale(delta: Sequence[float], range_sq: Sequence[float]) -> float:
    """Largest k in [0, 1] such that some collective c keeps c + k delta_i in [0, range_i]."""
    k = 1.0
    for di in delta:
        for dj, range_j in zip(delta, range_sq, strict=True):
            spread = dj - di
            if spread > 0.0:
                k = min(k, range_j / spread)
    return max(0.0, k)


def mix(thrust_n: float, torque_flu_n_m: Sequence[float], params: VehicleParams) -> MixResult:
    """Rotor speeds for a collective thrust and body torques, saturated per motor.

    Args:
        thrust_n: wanted collective thrust, N (>= 0).
        torque_flu_n_m: wanted (tau_x, tau_y, tau_z), body FLU, N m.
        params: the airframe the autopilot believes in (b, d, L, motor limits).

    Returns:
        The :class:`MixResult` (priorities in the module's docstring).

    The arithmetic is the allocation's on four floats (the emulator runs it at 250-400 Hz:
    numpy's per-call cost on 4-vectors was most of the emulator's time).
    """
    b, d, arm = params.thrust_coefficient_n_s2, params.drag_coefficient_n_m_s2, params.arm_length_m
    hi_sq = [float(w) * float(w) for w in params.u_max_rad_s]
    lo_sq = [float(w) * float(w) for w in params.u_min_rad_s]
    range_sq = [hi - lo for hi, lo in zip(hi_sq, lo_sq, strict=True)]
    tau_x, tau_y, tau_z = (float(v) for v in torque_flu_n_m)
    scale = 2.0 * arm * b
    roll, pitch = tau_x / scale, tau_y / scale
    # ROLL_PITCH_SIGNS: motor 1 -pitch, 2 -roll, 3 +pitch, 4 +roll
    roll_pitch = [-pitch, -roll, pitch, roll]
    k_rp = _largest_fitting_scale(roll_pitch, range_sq)
    roll_pitch = [k_rp * v for v in roll_pitch]
    # Collectives (offset above each motor's minimum) that keep every motor in range.
    c_lo = max(-v for v in roll_pitch)
    c_hi = min(r - v for r, v in zip(range_sq, roll_pitch, strict=True))
    base = max(thrust_n, 0.0) / (4.0 * b) - (lo_sq[0] + lo_sq[1] + lo_sq[2] + lo_sq[3]) / 4.0
    collective = min(max(base, c_lo), max(c_lo, c_hi))
    squares = [lo + collective + v for lo, v in zip(lo_sq, roll_pitch, strict=True)]
    yaw_each = tau_z / (4.0 * d)
    yaw = [sign * yaw_each for sign in _YAW_SIGNS]
    k_yaw = 1.0
    for y, square, hi, lo in zip(yaw, squares, hi_sq, lo_sq, strict=True):
        if y > 0.0:
            k_yaw = min(k_yaw, (hi - square) / y)
        elif y < 0.0:
            k_yaw = min(k_yaw, (square - lo) / -y)
    k_yaw = max(0.0, k_yaw)
    squares = [
        min(max(square + k_yaw * y, lo), hi)
        for square, y, lo, hi in zip(squares, yaw, lo_sq, hi_sq, strict=True)
    ]
    omega: FloatArray = np.sqrt(np.array(squares))
    return MixResult(
        omega_rad_s=omega,
        roll_pitch_scale=k_rp,
        yaw_scale=k_yaw,
        thrust_n=b * (squares[0] + squares[1] + squares[2] + squares[3]),
    )


__all__ = ["MixResult", "mix"]
