"""The PID attitude and altitude stabiliser the paper compares with (Castillo et al. 2004).

It holds altitude, roll, pitch and yaw and leaves x and y free, as in the paper's section
5.4. The law, with errors ``e = reference - measurement`` and integrators ``I = sum e Ts``
(accumulated only while ``|e|`` is inside the integral zone, clipped to
``+- integral_limit``)::

    a_z       = clip(kp_z e_z + ki_z I_z - kd_z zd, +- max_vertical_accel)       m/s^2
    T         = m (g + a_z) / (cos phi cos theta)                               N
    tau_phi   = Ixx (kp_a e_phi + ki_a I_phi - kd_a phid)                       N m
    tau_theta = Iyy (kp_a e_theta + ki_a I_theta - kd_a thetad)                 N m
    tau_psi   = Izz (kp_y e_psi + ki_y I_psi - kd_y psid)                       N m

mapped to rotor speeds by :mod:`offboard.core.control.mixer`. Castillo's altitude law is the
``(r1 + m g) / (cos theta cos phi)`` tilt-compensated thrust with ``r1`` a PD; we add the
integral terms a PID has. The derivative acts on the measured rate (no derivative kick).

Default gains (``PIDConfig``, all per unit mass or inertia):

* roll and pitch: kp 100 1/s^2, ki 20 1/s^3, kd 14 1/s: the PD part is a 10 rad/s,
  damping 0.7 loop, about the fastest that stays well damped at Ts = 50 ms with a ZOH;
* yaw: kp 4, ki 0.5, kd 4 (2 rad/s, damping 1: yaw torque is weak, d << L b, and a
  faster yaw loop drives two motors to zero on a 10 degree yaw error);
* altitude: kp 2.25, ki 0.3, kd 3.0 (1.5 rad/s, damping 1), demand clipped to
  +- 9 m/s^2: a 10 m step then uses about 60 % of the thrust margin and does not saturate
  a motor, so the step is fast but not bang-bang.

The preview's first row r(k+1) gives the setpoints (z, roll, pitch, yaw); the MPC's
references have roll = pitch = 0, so the stabiliser levels the vehicle.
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
    ZD,
    FloatArray,
    VehicleParams,
    Z,
)

MIN_TILT_COSINE = 0.2
"""cos(phi) cos(theta) is floored at this in the thrust compensation (about 78 deg)."""


class PIDStabiliser:
    """Altitude + attitude PID of Castillo et al. (2004), behind the Controller interface.

    Args:
        config: the whole configuration (``vehicle``, ``pid`` and ``mpc.period_s`` are used:
            the controller runs at the MPC's period Ts).
    """

    horizon: int = 1

    def __init__(self, config: Config):
        self.params = VehicleParams.from_config(config.vehicle)
        self.gains = config.pid
        self.period_s = config.mpc.period_s
        self._integral = np.zeros(4)  # z, phi, theta, psi (m s, rad s)

    def reset(self, state: FloatArray, u_prev: FloatArray) -> None:
        """Clear the integrators (``state`` and ``u_prev`` are not needed by this law)."""
        checked_state(state)
        self._integral = np.zeros(4)

    def step(self, state: FloatArray, preview: FloatArray) -> ControlResult:
        """Rotor speeds (rad/s) for [t_k, t_k + Ts] from xi(k) and the preview row r(k+1).

        Raises:
            ControlInputError: ``state`` or ``preview`` is malformed or not finite.
        """
        xi = checked_state(state)
        r = checked_preview(preview, self.horizon)[0]
        g = self.gains
        p = self.params
        errors = np.array(
            [
                r[2] - xi[Z],
                wrap_pi(r[3] - xi[PHI]),
                wrap_pi(r[4] - xi[THETA]),
                wrap_pi(r[5] - xi[PSI]),
            ]
        )
        zone = np.array([g.integral_zone_m, *([math.radians(g.integral_zone_deg)] * 3)])
        inside = np.abs(errors) <= zone
        limit = g.integral_limit
        self._integral = np.clip(
            self._integral + np.where(inside, errors, 0.0) * self.period_s, -limit, limit
        )
        i_z, i_phi, i_theta, i_psi = self._integral

        kp, ki, kd = g.altitude_gains
        accel_z = kp * errors[0] + ki * i_z - kd * xi[ZD]
        accel_z = float(np.clip(accel_z, -g.max_vertical_accel_m_s2, g.max_vertical_accel_m_s2))
        tilt = max(float(np.cos(xi[PHI]) * np.cos(xi[THETA])), MIN_TILT_COSINE)
        thrust_n = max(p.mass_kg * (p.gravity_m_s2 + accel_z) / tilt, 0.0)

        kp_a, ki_a, kd_a = g.roll_pitch_gains
        kp_y, ki_y, kd_y = g.yaw_gains
        tau_phi = p.ixx_kg_m2 * (kp_a * errors[1] + ki_a * i_phi - kd_a * xi[PHID])
        tau_theta = p.iyy_kg_m2 * (kp_a * errors[2] + ki_a * i_theta - kd_a * xi[THETAD])
        tau_psi = p.izz_kg_m2 * (kp_y * errors[3] + ki_y * i_psi - kd_y * xi[PSID])
        u = mix(thrust_n, tau_phi, tau_theta, tau_psi, p)
        return ControlResult(u=u, status=ControlStatus.DIRECT)


__all__ = ["PIDStabiliser"]
