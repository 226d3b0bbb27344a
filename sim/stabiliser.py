"""The emulated autopilot's own stabiliser: the command-loss failsafe, LAND and HOLD.

A deliberately simple, robust cascade on the nominal (config) vehicle:

* a velocity demand (world NWU, m/s): zero horizontally and a set descent for the failsafe
  (:meth:`Stabiliser.command`); for HOLD (:meth:`Stabiliser.hold`) and LAND
  (:meth:`Stabiliser.land`) the position error through :func:`hold_velocity`, a
  proportional law bounded in horizontal speed and climb rate;
* horizontal velocity loop: small tilts (bounded) that give the acceleration
  ``velocity_per_s * (v_demand - v)``; PD on roll and pitch towards them; yaw-rate damping;
* vertical speed loop (PI, so a heavier true vehicle still tracks the demanded speed);

mixed into rotor speeds with the paper's motor layout (1 front, 2 right, 3 rear, 4 left) and
saturated to the nominal limits. Pure: state, parameters and time step in, rotor speeds out
(the only memory is the vertical integrator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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
    X,
    Y,
    Z,
)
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
        position_per_s: hold: horizontal velocity demand per m of position error, 1/s.
        max_speed_m_s: hold: largest horizontal velocity demand (norm), m/s.
        altitude_per_s: hold: climb-rate demand per m of altitude error, 1/s.
        max_climb_m_s: hold: largest climb or descent rate demand, m/s.
    """

    attitude_rad_s2_per_rad: float = 40.0
    attitude_damping_per_s: float = 12.0
    yaw_damping_per_s: float = 4.0
    velocity_per_s: float = 0.8
    vertical_per_s: float = 2.0
    vertical_integral_per_s2: float = 1.5
    max_tilt_rad: float = math.radians(10.0)
    position_per_s: float = 0.6
    max_speed_m_s: float = 1.5
    altitude_per_s: float = 1.0
    max_climb_m_s: float = 1.0


def hold_velocity(
    xi: FloatArray, target_m: tuple[float, float, float], gains: StabiliserGains
) -> tuple[float, float, float]:
    """The bounded velocity demand that brings the vehicle to a point (world NWU).

    Args:
        xi: model-frame state.
        target_m: the point to hold, (x, y, z) world NWU, m.
        gains: ``position_per_s`` / ``max_speed_m_s`` (horizontal: the demand keeps the
            error's direction, its norm is bounded) and ``altitude_per_s`` /
            ``max_climb_m_s`` (vertical).

    Returns:
        (vx, vy, vz) demand, m/s.
    """
    ex = target_m[0] - float(xi[X])
    ey = target_m[1] - float(xi[Y])
    ez = target_m[2] - float(xi[Z])
    vx, vy = gains.position_per_s * ex, gains.position_per_s * ey
    speed = math.hypot(vx, vy)
    if speed > gains.max_speed_m_s:
        vx, vy = vx * gains.max_speed_m_s / speed, vy * gains.max_speed_m_s / speed
    vz = min(max(gains.altitude_per_s * ez, -gains.max_climb_m_s), gains.max_climb_m_s)
    return vx, vy, vz


class Stabiliser:
    """Levels the vehicle and descends at a set speed, lands on a spot, or holds a point.

    Args:
        params: the nominal vehicle parameters (what the autopilot believes).
        gains: stabiliser gains (defaults if ``None``).
    """

    def __init__(self, params: _Params, gains: StabiliserGains | None = None):
        self.params = params
        self.gains = gains or StabiliserGains()
        self._integral_m_s = 0.0

    def reset(self) -> None:
        """Forget the vertical integrator (call when the stabiliser takes over)."""
        self._integral_m_s = 0.0

    def command(self, xi: FloatArray, descent_m_s: float, dt_s: float) -> FloatArray:
        """Level and descend (the failsafe): rotor speeds (rad/s) for the next ``dt_s``.

        Args:
            xi: model-frame state.
            descent_m_s: wanted descent speed, m/s (> 0 is down).
            dt_s: time until the next call, s (integrator step).
        """
        return self.fly(xi, (0.0, 0.0, -descent_m_s), dt_s)

    def hold(self, xi: FloatArray, target_m: tuple[float, float, float], dt_s: float) -> FloatArray:
        """Hold a point: rotor speeds (rad/s) for the next ``dt_s`` seconds.

        Args:
            xi: model-frame state.
            target_m: the point to hold, (x, y, z) world NWU, m.
            dt_s: time until the next call, s (integrator step).
        """
        return self.fly(xi, hold_velocity(xi, target_m, self.gains), dt_s)

    def land(
        self, xi: FloatArray, target_xy_m: tuple[float, float], descent_m_s: float, dt_s: float
    ) -> FloatArray:
        """Descend at a set speed over a spot: rotor speeds (rad/s) for the next ``dt_s``.

        Args:
            xi: model-frame state.
            target_xy_m: the spot to land on, (x, y) world NWU, m.
            descent_m_s: wanted descent speed, m/s (> 0 is down).
            dt_s: time until the next call, s (integrator step).
        """
        target = (target_xy_m[0], target_xy_m[1], float(xi[Z]))
        vx, vy, _ = hold_velocity(xi, target, self.gains)
        return self.fly(xi, (vx, vy, -descent_m_s), dt_s)

    def fly(
        self, xi: FloatArray, velocity_m_s: tuple[float, float, float], dt_s: float
    ) -> FloatArray:
        """Follow a velocity demand: rotor speeds (rad/s) for the next ``dt_s`` seconds.

        Args:
            xi: model-frame state.
            velocity_m_s: demanded (vx, vy, vz), world NWU, m/s (vz > 0 climbs).
            dt_s: time until the next call, s (integrator step).
        """
        g, p = self.gains, self.params
        psi = float(xi[PSI])
        ax = g.velocity_per_s * (velocity_m_s[0] - float(xi[XD]))
        ay = g.velocity_per_s * (velocity_m_s[1] - float(xi[YD]))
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
        error_m_s = velocity_m_s[2] - float(xi[ZD])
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
