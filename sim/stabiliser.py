"""The emulated autopilot's own stabiliser, flown during the command-loss failsafe.

A deliberately simple, robust law on the nominal (config) vehicle: PD on roll and pitch
towards small tilts that damp the horizontal velocity, yaw-rate damping, and a vertical
speed loop (PI, so a heavier true vehicle still descends at the set speed) descending
at a set speed; the demand is mixed into rotor speeds with the
paper's motor layout (1 front, 2 right, 3 rear, 4 left) and saturated to the nominal limits.
Pure: state, parameters and time step in, rotor speeds out (the only memory is the
vertical integrator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offboard.core.model import PHI, PHID, PSI, PSID, THETA, THETAD, XD, YD, ZD, FloatArray
from offboard.core.model import VehicleParams as _Params


@dataclass(frozen=True)
class StabiliserGains:
    """Gains of the failsafe stabiliser.

    Attributes:
        attitude_rad_s2_per_rad: roll/pitch stiffness (angular acceleration per rad of error).
        attitude_damping_per_s: roll/pitch rate damping, 1/s.
        yaw_damping_per_s: yaw rate damping, 1/s.
        velocity_per_s: horizontal velocity damping (acceleration per m/s), 1/s.
        vertical_per_s: vertical speed loop gain (acceleration per m/s), 1/s.
        vertical_integral_per_s2: its integral gain, 1/s^2.
        max_tilt_rad: largest commanded roll or pitch, rad.
    """

    attitude_rad_s2_per_rad: float = 40.0
    attitude_damping_per_s: float = 12.0
    yaw_damping_per_s: float = 4.0
    velocity_per_s: float = 0.8
    vertical_per_s: float = 2.0
    vertical_integral_per_s2: float = 1.5
    max_tilt_rad: float = math.radians(10.0)


class Stabiliser:
    """Levels the vehicle and descends at a set speed.

    Args:
        params: the nominal vehicle parameters (what the autopilot believes).
        gains: stabiliser gains (defaults if ``None``).
    """

    def __init__(self, params: _Params, gains: StabiliserGains | None = None):
        self.params = params
        self.gains = gains or StabiliserGains()
        self._integral_m_s = 0.0

    def reset(self) -> None:
        """Forget the vertical integrator (call when the failsafe engages)."""
        self._integral_m_s = 0.0

    def command(self, xi: FloatArray, descent_m_s: float, dt_s: float) -> FloatArray:
        """Rotor speeds (rad/s) to hold for the next ``dt_s`` seconds.

        Args:
            xi: model-frame state.
            descent_m_s: wanted descent speed, m/s (> 0 is down).
            dt_s: time until the next call, s (integrator step).
        """
        g, p = self.gains, self.params
        psi = float(xi[PSI])
        ax = -g.velocity_per_s * float(xi[XD])
        ay = -g.velocity_per_s * float(xi[YD])
        # Small-angle inverse of xdd, ydd: theta and phi that give (ax, ay) at yaw psi.
        theta_ref = (ax * math.cos(psi) + ay * math.sin(psi)) / p.gravity_m_s2
        phi_ref = (ax * math.sin(psi) - ay * math.cos(psi)) / p.gravity_m_s2
        theta_ref = min(max(theta_ref, -g.max_tilt_rad), g.max_tilt_rad)
        phi_ref = min(max(phi_ref, -g.max_tilt_rad), g.max_tilt_rad)
        kp, kd = g.attitude_rad_s2_per_rad, g.attitude_damping_per_s
        alpha_phi = kp * (phi_ref - float(xi[PHI])) - kd * float(xi[PHID])
        alpha_theta = kp * (theta_ref - float(xi[THETA])) - kd * float(xi[THETAD])
        alpha_psi = -g.yaw_damping_per_s * float(xi[PSID])
        tilt = max(math.cos(float(xi[PHI])) * math.cos(float(xi[THETA])), 0.5)
        error_m_s = -descent_m_s - float(xi[ZD])
        self._integral_m_s += error_m_s * dt_s
        az = g.vertical_per_s * error_m_s + g.vertical_integral_per_s2 * self._integral_m_s
        thrust_n = p.mass_kg * (p.gravity_m_s2 + az) / tilt
        return mix(
            thrust_n,
            alpha_phi * p.ixx_kg_m2,
            alpha_theta * p.iyy_kg_m2,
            alpha_psi * p.izz_kg_m2,
            p,
        )


def mix(
    thrust_n: float, roll_n_m: float, pitch_n_m: float, yaw_n_m: float, p: _Params
) -> FloatArray:
    """Rotor speeds (rad/s) giving total thrust and body torques (model frame FLU), saturated.

    Inverts T = b sum W^2, tau_phi = L b (W4^2 - W2^2), tau_theta = L b (W3^2 - W1^2),
    tau_psi = d (W1^2 - W2^2 + W3^2 - W4^2).
    """
    b, d, arm = p.thrust_coefficient_n_s2, p.drag_coefficient_n_m_s2, p.arm_length_m
    base = thrust_n / (4.0 * b)
    roll = roll_n_m / (2.0 * arm * b)
    pitch = pitch_n_m / (2.0 * arm * b)
    yaw = yaw_n_m / (4.0 * d)
    squares = np.array(
        [base - pitch + yaw, base - roll - yaw, base + pitch + yaw, base + roll - yaw]
    )
    lo2, hi2 = np.square(p.u_min_rad_s), np.square(p.u_max_rad_s)
    speeds: FloatArray = np.sqrt(np.clip(squares, lo2, hi2))
    return speeds
