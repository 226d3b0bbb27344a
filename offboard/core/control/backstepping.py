"""The backstepping controller of Bouabdallah and Siegwart (2005), with full position control.

Bouabdallah and Siegwart write the quadrotor as six double integrators with drift,
``x1'' = f(xi) + b U``, and close each in two backstepping steps. With the tracking error
``z1 = x1_d - x1`` and ``z2 = x1' - x1_d' - a1 z1`` the Lyapunov function
``V = (z1^2 + z2^2) / 2`` has ``V' = -a1 z1^2 - a2 z2^2`` when::

    b U = z1 + x1_d'' - f(xi) - a1 (z2 + a1 z1) - a2 z2

so every error obeys ``e'' + (a1 + a2) e' + (1 + a1 a2) e = 0``. Applied to the model of
:func:`offboard.core.model.dynamics` (whose rotational drifts are exactly theirs without the
rotor gyroscopic term, which the model does not have)::

    tau_phi   = Ixx v_phi   - thetad psid (Iyy - Izz)
    tau_theta = Iyy v_theta - phid psid (Izz - Ixx)
    tau_psi   = Izz v_psi
    T         = m (g + v_z) / (cos phi cos theta),  v_z clipped to +- max_vertical_accel

The position subsystems give the horizontal accelerations (v_x, v_y); with
``u_x = m v_x / T`` and ``u_y = m v_y / T`` (their u_x, u_y: the horizontal components of
the thrust direction) the virtual attitude commands are::

    phi_d   = asin(u_x sin psi - u_y cos psi)
    theta_d = asin((u_x cos psi + u_y sin psi) / cos phi_d)

clipped to ``+- max_tilt_deg``. The attitude loops treat phi_d and theta_d as constant over a
tick (their derivatives are not fed forward; the attitude loop is about ten times faster
than the position loop). Position and altitude references are r(k+1) of the preview, their
first and second derivatives forward differences over r(k+1..k+3), clipped.

Default gains (``BacksteppingConfig``), (alpha_1, alpha_2) in 1/s, giving (kd, kp) =
(a1 + a2, 1 + a1 a2):

* roll, pitch (10, 10): kd 20, kp 101, a critically damped 10 rad/s loop;
* yaw (2, 2): kd 4, kp 5 (yaw torque is weak, d << L b: faster yaw starves motors);
* z (1.5, 1.5): kd 3, kp 3.25, demand clipped at +- 12 m/s^2 (a 10 m climb then stays
  inside the motor limits; the published law has no clip);
* x, y (0.7, 3): kd 3.7, kp 3.1, with the virtual tilt clipped at 35 deg (more damping
  than stiffness: the tilt clip saturates the position loop on a 10 m step, and stiffer
  pairs overshoot 20-40 %).

The torques and thrust go through the mixer of the motor layout and are saturated to each
motor's limits (:mod:`offboard.core.control.mixer`).
"""

from __future__ import annotations

import math

import numpy as np

from offboard.config.schema import Config
from offboard.core.control.base import ControlResult, ControlStatus
from offboard.core.control.checks import checked_preview, checked_state
from offboard.core.control.mixer import mix
from offboard.core.frames import wrap_pi
from offboard.core.model import (
    PHI,
    PHID,
    PSI,
    PSID,
    THETA,
    THETAD,
    XD,
    YD,
    ZD,
    FloatArray,
    VehicleParams,
    X,
    Y,
    Z,
)

MIN_TILT_COSINE = 0.2
"""cos(phi) cos(theta) is floored at this in the thrust compensation (about 78 deg)."""
MIN_THRUST_FRACTION = 0.1
"""The thrust used to turn accelerations into a thrust direction is at least this x weight."""


def backstep(
    position: float,
    rate: float,
    target: float,
    target_rate: float,
    target_accel: float,
    alphas: tuple[float, float],
) -> float:
    """The acceleration x1'' that the two backstepping steps ask of one double integrator.

    Args:
        position, rate: x1 and x1' (m and m/s, or rad and rad/s).
        target, target_rate, target_accel: x1_d and its first two derivatives.
        alphas: (alpha_1, alpha_2), 1/s.

    Returns:
        ``z1 + x1_d'' - a1 (z2 + a1 z1) - a2 z2`` (m/s^2 or rad/s^2); the drift f is not
        included.
    """
    a1, a2 = alphas
    z1 = target - position
    z2 = rate - target_rate - a1 * z1
    return z1 + target_accel - a1 * (z2 + a1 * z1) - a2 * z2


class Backstepping:
    """Backstepping position and attitude controller behind the Controller interface.

    Args:
        config: the whole configuration (``vehicle``, ``backstepping`` and ``mpc.period_s``).
    """

    horizon: int = 3

    def __init__(self, config: Config):
        self.params = VehicleParams.from_config(config.vehicle)
        self.gains = config.backstepping
        self.period_s = config.mpc.period_s
        self.max_tilt_rad = math.radians(self.gains.max_tilt_deg)

    def reset(self, state: FloatArray, u_prev: FloatArray) -> None:
        """Nothing to reset: the law is static (the state is checked)."""
        checked_state(state)

    def _reference(self, preview: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(position, velocity, acceleration) of x, y, z from the preview, clipped."""
        r = checked_preview(preview, self.horizon)
        ts = self.period_s
        pos = r[0, 0:3]
        vel = (r[1, 0:3] - r[0, 0:3]) / ts
        acc = (r[2, 0:3] - 2.0 * r[1, 0:3] + r[0, 0:3]) / ts**2
        g = self.gains
        vel = np.clip(vel, -g.max_feedforward_speed_m_s, g.max_feedforward_speed_m_s)
        acc = np.clip(acc, -g.max_feedforward_accel_m_s2, g.max_feedforward_accel_m_s2)
        return pos, vel, acc

    def virtual_attitude(
        self, xi: FloatArray, accel_x_m_s2: float, accel_y_m_s2: float, thrust_n: float
    ) -> tuple[float, float]:
        """(phi_d, theta_d) in rad that tilt ``thrust_n`` to give the horizontal accelerations."""
        p = self.params
        thrust = max(thrust_n, MIN_THRUST_FRACTION * p.mass_kg * p.gravity_m_s2)
        ux = p.mass_kg * accel_x_m_s2 / thrust
        uy = p.mass_kg * accel_y_m_s2 / thrust
        spsi, cpsi = math.sin(xi[PSI]), math.cos(xi[PSI])
        s_max = math.sin(self.max_tilt_rad)
        phi_d = math.asin(float(np.clip(ux * spsi - uy * cpsi, -s_max, s_max)))
        sin_theta = (ux * cpsi + uy * spsi) / math.cos(phi_d)
        theta_d = math.asin(float(np.clip(sin_theta, -s_max, s_max)))
        return phi_d, theta_d

    def step(self, state: FloatArray, preview: FloatArray) -> ControlResult:
        """Rotor speeds (rad/s) for [t_k, t_k + Ts] from xi(k) and the preview r(k+1..k+3).

        Raises:
            ControlInputError: ``state`` or ``preview`` is malformed or not finite.
        """
        xi = checked_state(state)
        pos_d, vel_d, acc_d = self._reference(preview)
        yaw_d = float(checked_preview(preview, self.horizon)[0, 5])
        g = self.gains
        p = self.params

        v_z = backstep(xi[Z], xi[ZD], pos_d[2], vel_d[2], acc_d[2], g.z_alphas)
        v_z = float(np.clip(v_z, -g.max_vertical_accel_m_s2, g.max_vertical_accel_m_s2))
        tilt = max(math.cos(xi[PHI]) * math.cos(xi[THETA]), MIN_TILT_COSINE)
        thrust_n = max(p.mass_kg * (p.gravity_m_s2 + v_z) / tilt, 0.0)

        v_x = backstep(xi[X], xi[XD], pos_d[0], vel_d[0], acc_d[0], g.x_alphas)
        v_y = backstep(xi[Y], xi[YD], pos_d[1], vel_d[1], acc_d[1], g.y_alphas)
        phi_d, theta_d = self.virtual_attitude(xi, v_x, v_y, thrust_n)

        v_phi = backstep(xi[PHI], xi[PHID], phi_d, 0.0, 0.0, g.roll_alphas)
        v_theta = backstep(xi[THETA], xi[THETAD], theta_d, 0.0, 0.0, g.pitch_alphas)
        # Yaw: track the short way round by shifting the target by whole turns.
        yaw_target = xi[PSI] + wrap_pi(yaw_d - xi[PSI])
        v_psi = backstep(xi[PSI], xi[PSID], yaw_target, 0.0, 0.0, g.yaw_alphas)

        ixx, iyy, izz = p.ixx_kg_m2, p.iyy_kg_m2, p.izz_kg_m2
        tau_phi = ixx * v_phi - xi[THETAD] * xi[PSID] * (iyy - izz)
        tau_theta = iyy * v_theta - xi[PHID] * xi[PSID] * (izz - ixx)
        tau_psi = izz * v_psi
        u = mix(thrust_n, tau_phi, tau_theta, tau_psi, p)
        return ControlResult(u=u, status=ControlStatus.DIRECT)


__all__ = ["Backstepping", "backstep"]
