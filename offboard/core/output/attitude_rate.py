"""``attitude_rate``: body rates (FRD) and normalised thrust for PX4 and ArduPilot.

The autopilot owns the motors and follows body rates; the controller plans rotor speeds.
The rates sent are the prediction model's one period ahead: with the hover-trim linear ZOH
model (:func:`~offboard.core.model.linearise_hover`, 12 states, no rotor lag: the autopilot
shapes its motors itself)::

    x(k+1) = x_bar + A (x - x_bar) + B (u - u_bar)

on the state ``x`` the controller acted on (carried to its command's effect time), the Euler
rates and angles of x(k+1) become FLU body rates
(:func:`~offboard.core.frames.body_rates_from_euler_rates`), then FRD (p, -q, -r). The
thrust is the collective over the weight, scaled by the autopilot's hover throttle::

    thrust = clamp(hover_throttle * b * sum(W^2) / (m g), 0, 1)

with the model's (nominal) b and m, so hover speeds give the hover throttle. Idle is rates 0,
thrust 0; hover is rates 0, thrust = hover throttle.
"""

from __future__ import annotations

import math

import numpy as np

from offboard.core.autopilots.base import OutputMode
from offboard.core.model import (
    N_STATES,
    PHI,
    PHID,
    PSID,
    THETA,
    THETAD,
    FloatArray,
    VehicleParams,
    linearise_hover,
)
from offboard.core.output.base import RateSetpoint
from offboard.errors import ConfigError

_ROWS = (PHI, THETA, PHID, THETAD, PSID)
"""The rows of x(k+1) the rates need: angles (for the kinematics), then Euler rates."""
_ZERO_RATES = (0.0, 0.0, 0.0)


class AttitudeRateEncoder:
    """Rotor speeds as body rates one period ahead and a normalised thrust.

    Args:
        params: the (nominal) vehicle: b, m, g and the inertias of the model.
        period_s: Ts, the period the rates are predicted over, s.
        hover_altitude_m: the model's trim altitude, m (it does not change the rates).
        hover_throttle: the autopilot's thrust that hovers, in (0, 1); None: not known
            yet (hover and control give None, idle still works).

    Raises:
        ConfigError: a hover throttle outside (0, 1).
    """

    def __init__(
        self,
        params: VehicleParams,
        period_s: float,
        hover_altitude_m: float = 10.0,
        hover_throttle: float | None = None,
    ) -> None:
        if hover_throttle is not None and not 0.0 < hover_throttle < 1.0:
            raise ConfigError(
                f"must be in (0, 1), got {hover_throttle}", key="autopilot.hover_throttle"
            )
        model = linearise_hover(params, period_s, hover_altitude_m, 0.0)
        rows = list(_ROWS)
        self._a = np.ascontiguousarray(model.a[rows])
        self._b = np.ascontiguousarray(model.b[rows])
        self._x_bar = model.xi_bar.copy()
        self._rows_bar = model.xi_bar[rows].copy()
        self._u_bar = model.u_bar.copy()
        # The same rows as one product on [state, rotors] (what :meth:`control` runs on
        # every tick: fewer numpy calls on small vectors)
        self._ab = np.ascontiguousarray(np.hstack((self._a, self._b)))
        self._z_bar = np.concatenate((self._x_bar, self._u_bar))
        self.hover_throttle = hover_throttle
        weight_n = params.mass_kg * params.gravity_m_s2
        self._thrust_per_w2 = (
            None
            if hover_throttle is None
            else hover_throttle * params.thrust_coefficient_n_s2 / weight_n
        )
        self._idle = RateSetpoint(_ZERO_RATES, 0.0)
        self._hover = None if hover_throttle is None else RateSetpoint(_ZERO_RATES, hover_throttle)

    @property
    def mode(self) -> OutputMode:
        """``attitude_rate``."""
        return "attitude_rate"

    def idle(self) -> RateSetpoint:
        """Rates 0, thrust 0."""
        return self._idle

    def hover(self) -> RateSetpoint | None:
        """Rates 0, thrust = the hover throttle (None: not known)."""
        return self._hover

    def predicted(self, u_rad_s: FloatArray, state: FloatArray) -> FloatArray:
        """[phi, theta, phid, thetad, psid] of x(k+1) (rad, rad/s) from the 12 leading
        entries of ``state`` and the command ``u_rad_s``."""
        dx = state[:N_STATES] - self._x_bar
        out: FloatArray = self._rows_bar + self._a.dot(dx) + self._b.dot(u_rad_s - self._u_bar)
        return out

    def control(self, u_rad_s: FloatArray, state: FloatArray) -> RateSetpoint | None:
        """Body rates FRD of x(k+1) and the thrust of ``u_rad_s`` (None: the hover throttle
        is not known, or the command is not finite).

        The rows of :meth:`predicted` as one product (the latency path: numpy's cost is
        per call on vectors this small); equal to it to rounding.
        """
        per_w2 = self._thrust_per_w2
        if per_w2 is None:
            return None
        z = np.concatenate((state[:N_STATES], u_rad_s))
        phi, theta, phid, thetad, psid = (self._rows_bar + self._ab.dot(z - self._z_bar)).tolist()
        sphi, cphi = math.sin(phi), math.cos(phi)
        sth, cth = math.sin(theta), math.cos(theta)
        # body_rates_from_euler_rates on floats
        p = phid - sth * psid
        q = cphi * thetad + sphi * cth * psid
        r = -sphi * thetad + cphi * cth * psid
        w0, w1, w2, w3 = z[N_STATES:].tolist()
        thrust = per_w2 * (w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3)
        if not (math.isfinite(thrust) and math.isfinite(p + q + r)):
            return None
        return RateSetpoint((p, -q, -r), min(max(thrust, 0.0), 1.0))


__all__ = ["AttitudeRateEncoder"]
