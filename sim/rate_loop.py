"""The emulated autopilots' inner loop: body-rate PID, torques, thrust, mixer.

What PX4 (OFFBOARD) and ArduPilot Copter (GUIDED_NOGPS) do with a SET_ATTITUDE_TARGET of
body rates and collective thrust, reduced to its essentials and run once per physics step:

1. setpoint: FRD body rates (rad/s) as on the wire, converted to the model's FLU
   (p, -q, -r); normalised collective thrust 0..1, ``F = thrust * F_max`` with
   ``F_max = b sum W_max_i^2`` of the nominal airframe (the wire contract: the thrust curve is
   already linear after the autopilot's linearisation);
2. measured body rates from the state's Euler-angle rates
   (:func:`offboard.core.frames.body_rates_from_euler_rates`);
3. per axis PID on the rate error giving an angular acceleration demand (rad/s^2):
   ``alpha = P e + I int(e) - D d(omega)/dt`` (derivative on the measurement, so a step in
   the setpoint gives no kick; the integral is clamped and frozen while the mixer cuts that
   axis);
4. torques ``tau = J alpha + omega x J omega`` with the NOMINAL inertia J;
5. the mixer (:func:`sim.mixer.mix`: roll/pitch first, then thrust, yaw last) gives rotor
   speeds ``sqrt(W^2)``: the plant's command.

Gains in our own units (the personalities expose them as parameters named like the
firmware's): P in (rad/s^2)/(rad/s) = 1/s, I in (rad/s^2)/rad = 1/s^2, D in
(rad/s^2)/(rad/s^2) (dimensionless), the integrator limit in rad/s^2. With P alone the
nominal vehicle's rate follows its setpoint as a first-order lag of time constant
``(1 + D) / P`` (33 /s: 30 ms).

Pure: state, setpoint and time step in, rotor speeds out; the memory is the integrators and
the last measured rate.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from offboard.core.frames import body_rates_from_euler_rates
from offboard.core.model import PHI, PHID, PSID, THETA, THETAD, FloatArray, VehicleParams
from offboard.errors import ConfigError
from sim.mixer import MixResult, mix

FRD_TO_FLU = np.array([1.0, -1.0, -1.0])
"""Body rates FRD <-> FLU: (p, q, r) -> (p, -q, -r)."""


@dataclass(frozen=True)
class AxisGains:
    """PID gains of one body axis.

    Attributes:
        p_per_s: angular acceleration demand per rate error, (rad/s^2)/(rad/s).
        i_per_s2: per integrated rate error, (rad/s^2)/rad.
        d: per rate derivative (on the measurement), (rad/s^2)/(rad/s^2).
        i_limit_rad_s2: largest integral contribution, rad/s^2.
    """

    p_per_s: float
    i_per_s2: float
    d: float
    i_limit_rad_s2: float

    def __post_init__(self) -> None:
        values = (self.p_per_s, self.i_per_s2, self.d, self.i_limit_rad_s2)
        if not all(math.isfinite(v) and v >= 0.0 for v in values):
            raise ConfigError(f"rate gains must be finite and >= 0, got {values}")


@dataclass(frozen=True)
class RateGains:
    """The inner loop's gains, body axes roll (x), pitch (y), yaw (z).

    The defaults give the nominal vehicle (J = diag(0.033, 0.033, 0.066) kg m^2) a roll-rate
    step response with a time constant of about 30 ms and a few percent overshoot; yaw is
    softer (the rotors' drag torque gives it little authority).
    """

    roll: AxisGains = AxisGains(p_per_s=33.0, i_per_s2=40.0, d=0.0, i_limit_rad_s2=10.0)
    pitch: AxisGains = AxisGains(p_per_s=33.0, i_per_s2=40.0, d=0.0, i_limit_rad_s2=10.0)
    yaw: AxisGains = AxisGains(p_per_s=12.0, i_per_s2=10.0, d=0.0, i_limit_rad_s2=2.0)

    def axes(self) -> tuple[AxisGains, AxisGains, AxisGains]:
        """(roll, pitch, yaw)."""
        return self.roll, self.pitch, self.yaw

    def with_gain(self, axis: str, gain: str, value: float) -> RateGains:
        """A copy with one gain changed (``axis`` roll/pitch/yaw, ``gain`` one of
        :class:`AxisGains`' fields).

        Raises:
            ConfigError: a bad axis, gain name or value.
        """
        if axis not in ("roll", "pitch", "yaw"):
            raise ConfigError(f"unknown axis {axis!r}")
        old: AxisGains = getattr(self, axis)
        if gain not in {f.name for f in dataclasses.fields(AxisGains)}:
            raise ConfigError(f"unknown gain {gain!r}")
        return dataclasses.replace(self, **{axis: dataclasses.replace(old, **{gain: value})})


def max_thrust_n(params: VehicleParams) -> float:
    """F_max = b sum W_max_i^2: the collective thrust that ``thrust = 1`` means, N."""
    return params.thrust_coefficient_n_s2 * float(np.sum(np.square(params.u_max_rad_s)))


def hover_throttle(params: VehicleParams) -> float:
    """m g / F_max: the normalised thrust that carries the vehicle (MPC_THR_HOVER)."""
    return params.mass_kg * params.gravity_m_s2 / max_thrust_n(params)


def measured_body_rates_flu(xi: FloatArray) -> FloatArray:
    """FLU body rates (p, q, r) of a model-frame state, rad/s."""
    return body_rates_from_euler_rates(float(xi[PHI]), float(xi[THETA]), xi[[PHID, THETAD, PSID]])


class RateLoop:
    """Body-rate PID, torques with the nominal inertia, thrust and mixer.

    Args:
        params: the nominal airframe (inertia, rotor coefficients, motor limits).
        gains: the PID gains (defaults if ``None``); :attr:`gains` may be replaced between
            steps (a PARAM_SET).
    """

    def __init__(self, params: VehicleParams, gains: RateGains | None = None):
        self.params = params
        self.gains = gains or RateGains()
        self.f_max_n = max_thrust_n(params)
        self._inertia = (params.ixx_kg_m2, params.iyy_kg_m2, params.izz_kg_m2)
        self._integral = [0.0, 0.0, 0.0]
        self._last_rate: tuple[float, ...] | None = None
        self.last: MixResult | None = None
        """The latest mix (what was cut), ``None`` before the first step."""

    def reset(self) -> None:
        """Forget the integrators and the derivative's memory (take-over, landed)."""
        self._integral = [0.0, 0.0, 0.0]
        self._last_rate = None

    def step(
        self, xi: FloatArray, rates_frd_rad_s: FloatArray, thrust: float, dt_s: float
    ) -> FloatArray:
        """Rotor speeds (rad/s) for the next ``dt_s`` seconds.

        Args:
            xi: model-frame state (measured).
            rates_frd_rad_s: body-rate setpoint, FRD (as SET_ATTITUDE_TARGET carries it), rad/s.
            thrust: normalised collective thrust, 0..1 (clamped).
            dt_s: time step, s (> 0).
        """
        # On floats (the emulator runs this at 250-400 Hz: numpy's per-call cost on
        # 3-vectors was most of its time), the same operations in the same order.
        set_p, set_q, set_r = (float(v) for v in rates_frd_rad_s)
        setpoint = (set_p, -set_q, -set_r)  # FRD -> FLU
        omega = _body_rates_flu(xi)
        error = tuple(s - w for s, w in zip(setpoint, omega, strict=True))
        last = self._last_rate
        derivative = (
            (0.0, 0.0, 0.0)
            if last is None
            else tuple((w - w0) / dt_s for w, w0 in zip(omega, last, strict=True))
        )
        self._last_rate = omega
        terms = zip(self.gains.axes(), error, self._integral, derivative, strict=True)
        alpha = [g.p_per_s * e + g.i_per_s2 * i - g.d * dw for g, e, i, dw in terms]
        ix, iy, iz = self._inertia
        p, q, r = omega
        hx, hy, hz = ix * p, iy * q, iz * r  # J omega; then omega x J omega
        torque = (
            ix * alpha[0] + (q * hz - r * hy),
            iy * alpha[1] + (r * hx - p * hz),
            iz * alpha[2] + (p * hy - q * hx),
        )
        thrust_n = min(max(float(thrust), 0.0), 1.0) * self.f_max_n
        result = mix(thrust_n, torque, self.params)
        self.last = result
        self._integrate(error, dt_s, result)
        return result.omega_rad_s

    def _integrate(self, error: Sequence[float], dt_s: float, result: MixResult) -> None:
        """Advance the integrators, frozen on an axis the mixer cut, clamped to the limits."""
        kept = (result.roll_pitch_scale, result.roll_pitch_scale, result.yaw_scale)
        for axis, g in enumerate(self.gains.axes()):
            if kept[axis] < 1.0 or g.i_per_s2 <= 0.0:
                continue
            limit = g.i_limit_rad_s2 / g.i_per_s2
            value = self._integral[axis] + error[axis] * dt_s
            self._integral[axis] = min(max(value, -limit), limit)


def _body_rates_flu(xi: FloatArray) -> tuple[float, float, float]:
    """:func:`measured_body_rates_flu` on floats (the same operations in the same order)."""
    phi, theta = float(xi[PHI]), float(xi[THETA])
    phid, thetad, psid = float(xi[PHID]), float(xi[THETAD]), float(xi[PSID])
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    return (
        phid - sth * psid,
        cphi * thetad + sphi * cth * psid,
        -sphi * thetad + cphi * cth * psid,
    )


__all__ = [
    "FRD_TO_FLU",
    "AxisGains",
    "RateGains",
    "RateLoop",
    "hover_throttle",
    "max_thrust_n",
    "measured_body_rates_flu",
]
