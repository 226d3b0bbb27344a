"""The "true" vehicle: RK4 integration of :func:`offboard.core.model.dynamics` at Ts/10.

The plant is pure: it holds a state and its own simulated time and advances them by a given
duration with a given command; it never reads a clock. Everything that makes the true vehicle
differ from the controller's model is a :class:`PlantOptions` field:

* true parameters (:func:`true_params`: mass, inertia, b, d, per-motor limits, e.g. motor 3 at
  2700 RPM as in the paper's Fig. 9); per-motor speed limits saturate the command, as an ESC
  does;
* a first-order motor lag ``omega_dot = (omega_cmd - omega) / tau`` (integrated with the
  rigid body in the same RK4 step);
* an input delay (a command takes effect ``input_delay_s`` after it was given);
* wind (:class:`WindOptions`): a steady wind plus seeded random gusts, acting as a linear
  drag force ``F = c (v_wind - v)``, and scheduled :class:`GustEvent` force/torque pulses;
* sensor noise (:class:`NoiseOptions`), applied only to :meth:`Plant.measure`, never to the
  true state;
* injected motor failures (:class:`MotorFailure`): from a plant time on, a motor's speed
  limit is 0 (it produces no thrust and no drag torque; its rotor stops at once);
* ground contact at z = 0: nothing falls through, a touchdown records its vertical speed and
  a landed vehicle sits level until its thrust exceeds its weight.

All vectors here are in the model frame (world NWU, body FLU); :mod:`offboard.core.frames` converts
from NED/FRD at the boundaries (CLI, config).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from offboard.config import RPM_TO_RAD_S
from offboard.core.model import (
    N_INPUTS,
    N_STATES,
    PHI,
    PHID,
    PSID,
    THETA,
    THETAD,
    XD,
    YD,
    ZD,
    FloatArray,
    VehicleParams,
    Z,
    dynamics,
)
from sim import _rk4

Vector3 = tuple[float, float, float]

_LAGGED = np.ones(1)
"""``_rk4.substep``'s lag flag of a plant with a motor lag."""


def _packed_params(p: VehicleParams) -> FloatArray:
    """The parameters as ``_rk4.substep`` takes them, ``(10, 1)`` (see ``sim/_rk4.c``)."""
    b = p.thrust_coefficient_n_s2
    values = (
        b,
        p.mass_kg,
        p.gravity_m_s2,
        p.ixx_kg_m2,
        p.iyy_kg_m2,
        p.izz_kg_m2,
        p.arm_length_m * b,
        p.drag_coefficient_n_m_s2,
        p.iyy_kg_m2 - p.izz_kg_m2,
        p.izz_kg_m2 - p.ixx_kg_m2,
    )
    return np.array(values, dtype=float).reshape(10, 1)


@dataclass(frozen=True)
class ParamScales:
    """How the true vehicle differs from the nominal (config) one; 1.0 means "as config".

    Attributes:
        mass: factor on m (1.2 is "+20 %").
        inertia: factor on Ixx, Iyy, Izz (1.3 is "+30 %").
        thrust_coefficient: factor on b.
        drag_coefficient: factor on d.
        motor_max_rpm: true per-motor upper limits (motors 1..4), RPM; ``None`` keeps config.
    """

    mass: float = 1.0
    inertia: float = 1.0
    thrust_coefficient: float = 1.0
    drag_coefficient: float = 1.0
    motor_max_rpm: tuple[float, float, float, float] | None = None


def true_params(nominal: VehicleParams, scales: ParamScales) -> VehicleParams:
    """The true vehicle parameters: ``nominal`` with ``scales`` applied.

    Raises:
        ValueError: a scale is not finite and positive or a motor limit is below its minimum.
    """
    factors = (scales.mass, scales.inertia, scales.thrust_coefficient, scales.drag_coefficient)
    if not all(math.isfinite(f) and f > 0 for f in factors):
        raise ValueError(f"parameter scales must be finite and > 0, got {factors}")
    motor_max = nominal.motor_max_rad_s
    if scales.motor_max_rpm is not None:
        rpm = scales.motor_max_rpm
        motor_max = (
            rpm[0] * RPM_TO_RAD_S,
            rpm[1] * RPM_TO_RAD_S,
            rpm[2] * RPM_TO_RAD_S,
            rpm[3] * RPM_TO_RAD_S,
        )
        if any(hi <= lo for hi, lo in zip(motor_max, nominal.motor_min_rad_s, strict=True)):
            raise ValueError(f"motor_max_rpm {rpm} not above the motor minimum")
    return dataclasses.replace(
        nominal,
        mass_kg=nominal.mass_kg * scales.mass,
        ixx_kg_m2=nominal.ixx_kg_m2 * scales.inertia,
        iyy_kg_m2=nominal.iyy_kg_m2 * scales.inertia,
        izz_kg_m2=nominal.izz_kg_m2 * scales.inertia,
        thrust_coefficient_n_s2=nominal.thrust_coefficient_n_s2 * scales.thrust_coefficient,
        drag_coefficient_n_m_s2=nominal.drag_coefficient_n_m_s2 * scales.drag_coefficient,
        motor_max_rad_s=motor_max,
    )


@dataclass(frozen=True)
class GustEvent:
    """A scheduled disturbance pulse, constant over ``[at_s, at_s + duration_s)`` plant time.

    Attributes:
        at_s: start, plant time, s.
        duration_s: length, s.
        force_n: force on the body, world model frame (NWU), N.
        torque_n_m: torque about the body axes, model body frame (FLU: roll, pitch, yaw), N m.
            The torque is added to the Euler-angle accelerations as ``torque / I`` (the same
            small-rate approximation the model's torque terms use).
    """

    at_s: float
    duration_s: float
    force_n: Vector3 = (0.0, 0.0, 0.0)
    torque_n_m: Vector3 = (0.0, 0.0, 0.0)

    def active(self, time_s: float) -> bool:
        """Whether the pulse acts at plant time ``time_s``."""
        return self.at_s <= time_s < self.at_s + self.duration_s


@dataclass(frozen=True)
class WindOptions:
    """Steady wind plus random gusts, acting through a linear drag force.

    The force on the body is ``drag_n_s_m * (v_wind - v)`` with ``v_wind = steady + gust``;
    each gust component is a first-order Gauss-Markov process with standard deviation
    ``gust_std_m_s`` and correlation time ``gust_time_constant_s``, drawn from a generator
    seeded with ``seed`` (deterministic for a given sequence of :meth:`Plant.advance` calls).

    Attributes:
        steady_m_s: steady wind velocity, world model frame (NWU), m/s.
        gust_std_m_s: gust standard deviation per axis, m/s (0 disables random gusts).
        gust_time_constant_s: gust correlation time, s.
        drag_n_s_m: linear drag coefficient c, N s/m.
        seed: seed of the gust generator.
    """

    steady_m_s: Vector3 = (0.0, 0.0, 0.0)
    gust_std_m_s: float = 0.0
    gust_time_constant_s: float = 2.0
    drag_n_s_m: float = 0.3
    seed: int = 0


@dataclass(frozen=True)
class NoiseOptions:
    """White Gaussian noise on the reported state (:meth:`Plant.measure`), seeded.

    Attributes:
        position_m: std of x, y, z, m.
        velocity_m_s: std of xd, yd, zd, m/s.
        angle_rad: std of phi, theta, psi, rad.
        rate_rad_s: std of the Euler-angle rates, rad/s.
        seed: seed of the noise generator.
    """

    position_m: float = 0.0
    velocity_m_s: float = 0.0
    angle_rad: float = 0.0
    rate_rad_s: float = 0.0
    seed: int = 1

    def std(self) -> FloatArray:
        """Per-state standard deviations, in state order."""
        pair = (self.position_m, self.velocity_m_s)
        angles = (self.angle_rad, self.rate_rad_s)
        return np.array(pair * 3 + angles * 3, dtype=float)


@dataclass(frozen=True)
class MotorFailure:
    """An injected fault: from plant time ``at_s`` on, one motor produces no thrust.

    Attributes:
        motor_index: the failed motor, 0..3 (motors 1 front, 2 right, 3 rear, 4 left).
        at_s: when it fails, plant time, s.
    """

    motor_index: int
    at_s: float

    def active(self, time_s: float) -> bool:
        """Whether the motor has failed at plant time ``time_s``."""
        return time_s >= self.at_s


@dataclass(frozen=True)
class PlantOptions:
    """How the true vehicle differs from the ideal model, and how it is integrated.

    Attributes:
        substeps: RK4 steps per :meth:`Plant.advance` call (the paper's Ts/10 is 10 per Ts).
        motor_time_constant_s: first-order motor lag tau, s (0: rotors follow instantly).
        input_delay_s: a command takes effect this long after it is given, s (0.05 is one
            tick of the paper's loop).
        wind: wind model, or ``None`` for still air (and no drag at all).
        gusts: scheduled force/torque pulses.
        noise: sensor noise on :meth:`Plant.measure`, or ``None``.
        ground: whether the ground at z = 0 holds the vehicle.
        motor_failures: injected motor failures.
    """

    substeps: int = 10
    motor_time_constant_s: float = 0.0
    input_delay_s: float = 0.0
    wind: WindOptions | None = None
    gusts: tuple[GustEvent, ...] = ()
    noise: NoiseOptions | None = None
    ground: bool = True
    motor_failures: tuple[MotorFailure, ...] = ()


@dataclass(frozen=True)
class Touchdown:
    """One ground contact: plant time (s) and vertical speed just before it (m/s, > 0 down)."""

    time_s: float
    descent_speed_m_s: float


@dataclass
class _Disturbance:
    """Force (world, N) and torque (body, N m) acting over one substep."""

    force_n: FloatArray = field(default_factory=lambda: np.zeros(3))
    torque_n_m: FloatArray = field(default_factory=lambda: np.zeros(3))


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
        params: the "true" vehicle parameters (may differ from the controller's; see
            :func:`true_params`).
        state: initial 12-vector state in the model frame.
        options: disturbances, lag and integration options.
        omega_rad_s: initial rotor speeds, rad/s; default: hover speed when the initial
            state is airborne (z > 0), zero on the ground. Matters only with a motor lag.
        time_s: initial plant time, s (gust schedules refer to it).
    """

    def __init__(
        self,
        params: VehicleParams,
        state: FloatArray,
        options: PlantOptions | None = None,
        *,
        omega_rad_s: FloatArray | None = None,
        time_s: float = 0.0,
    ):
        self.params = params
        self.options = options or PlantOptions()
        if self.options.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.options.substeps}")
        if self.options.motor_time_constant_s < 0 or self.options.input_delay_s < 0:
            raise ValueError("motor_time_constant_s and input_delay_s must be >= 0")
        if any(not 0 <= f.motor_index < N_INPUTS for f in self.options.motor_failures):
            raise ValueError("a motor failure's motor_index must be 0..3")
        self.state: FloatArray = np.array(state, dtype=float).reshape(N_STATES)
        self.time_s = float(time_s)
        if omega_rad_s is None:
            airborne = self.state[Z] > 0.0
            speed = params.hover_speed_rad_s if airborne else 0.0
            omega_rad_s = np.full(N_INPUTS, speed)
        self.omega_rad_s = self.saturate(np.asarray(omega_rad_s, dtype=float))
        """Actual rotor speeds (after saturation, delay and lag), rad/s."""
        self.touchdowns: list[Touchdown] = []
        """Every ground contact so far, oldest first."""
        # Until the first command takes effect (after the input delay) the rotors are driven
        # at the speed they start at: the command in force before this plant's time began.
        self._history: list[tuple[float, FloatArray]] = [(-math.inf, self.omega_rad_s.copy())]
        self._gust_m_s = np.zeros(3)
        wind = self.options.wind
        self._wind_rng = np.random.default_rng(wind.seed if wind else 0)
        noise = self.options.noise
        self._noise_rng = np.random.default_rng(noise.seed if noise else 0)
        self._on_ground = self.options.ground and self.state[Z] <= 0.0
        self._packed = _packed_params(params)
        self._packed_for = params

    @property
    def landed(self) -> bool:
        """Whether the vehicle rests on the ground (z = 0, not climbing)."""
        return self._on_ground

    def saturate(self, omega_rad_s: FloatArray) -> FloatArray:
        """Clip a rotor-speed command to the true per-motor limits, rad/s."""
        return np.clip(omega_rad_s, self.params.u_min_rad_s, self.params.u_max_rad_s)

    def failed_motors(self, time_s: float) -> list[int]:
        """Indices (0..3) of the motors that have failed at plant time ``time_s``."""
        return sorted({f.motor_index for f in self.options.motor_failures if f.active(time_s)})

    def measure(self) -> FloatArray:
        """The state as a sensor reports it: the true state plus the configured noise."""
        noise = self.options.noise
        if noise is None:
            return self.state.copy()
        return self.state + self._noise_rng.normal(0.0, 1.0, N_STATES) * noise.std()

    def advance(self, omega_rad_s: FloatArray, duration_s: float) -> FloatArray:
        """Command ``omega_rad_s`` (saturated) for ``duration_s`` seconds; return the new state.

        The command is held over the whole duration (zero-order hold), subject to the input
        delay and the motor lag.
        """
        command = self.saturate(np.asarray(omega_rad_s, dtype=float))
        self._remember(command)
        steps = self.options.substeps
        dt = duration_s / steps
        for _ in range(steps):
            target = self._delayed_command(self.time_s + 0.5 * dt)
            failed = self.failed_motors(self.time_s + 0.5 * dt)
            if failed:
                # A failed motor's speed limit is 0: no command reaches it, its rotor stops.
                target = target.copy()
                target[failed] = 0.0
                self.omega_rad_s = self.omega_rad_s.copy()
                self.omega_rad_s[failed] = 0.0
            disturbance = self._disturbance(self.time_s + 0.5 * dt, dt)
            self._substep(target, disturbance, dt)
            self.time_s += dt
        return self.state.copy()

    def _remember(self, command: FloatArray) -> None:
        """Record a command for the input delay; forget what can no longer take effect."""
        delay = self.options.input_delay_s
        if delay <= 0.0:
            self._history = [(self.time_s, command)]
            return
        self._history.append((self.time_s, command))
        horizon = self.time_s - delay - 1e-9
        while len(self._history) > 1 and self._history[1][0] <= horizon:
            self._history.pop(0)

    def _delayed_command(self, time_s: float) -> FloatArray:
        """The command in force at ``time_s`` after the input delay (the oldest one before)."""
        effective = time_s - self.options.input_delay_s
        chosen = self._history[0][1]
        for start_s, command in self._history:
            if start_s <= effective:
                chosen = command
        return chosen

    def _disturbance(self, time_s: float, dt_s: float) -> _Disturbance:
        """Wind force and scheduled pulses acting over the substep around ``time_s``."""
        out = _Disturbance()
        wind = self.options.wind
        if wind is not None:
            if wind.gust_std_m_s > 0.0:
                decay = math.exp(-dt_s / wind.gust_time_constant_s)
                spread = wind.gust_std_m_s * math.sqrt(1.0 - decay * decay)
                self._gust_m_s = decay * self._gust_m_s + spread * self._wind_rng.normal(0, 1, 3)
            air = np.asarray(wind.steady_m_s, dtype=float) + self._gust_m_s
            velocity = self.state[[XD, YD, ZD]]
            out.force_n = out.force_n + wind.drag_n_s_m * (air - velocity)
        for gust in self.options.gusts:
            if gust.active(time_s):
                out.force_n = out.force_n + np.asarray(gust.force_n, dtype=float)
                out.torque_n_m = out.torque_n_m + np.asarray(gust.torque_n_m, dtype=float)
        return out

    def _substep(self, command: FloatArray, disturbance: _Disturbance, dt_s: float) -> None:
        """One RK4 substep of rigid body (+ rotors with a lag), then ground contact.

        Compiled (:mod:`sim._rk4`, a batch of one): the RK4 of :func:`dynamics` term by term,
        the same bits as through numpy (``tests/test_plant.py``), about 40x faster.
        """
        p = self.params
        tau = self.options.motor_time_constant_s
        if self._on_ground and not self._lifts_off(command if tau <= 0.0 else self.omega_rad_s):
            self._rest_on_ground(command, dt_s)
            return
        if self._packed_for is not p:
            self._packed = _packed_params(p)
            self._packed_for = p
        command = np.ascontiguousarray(command, dtype=float)
        w0 = command if tau <= 0.0 else np.ascontiguousarray(self.omega_rad_s, dtype=float)
        x_out: FloatArray = np.empty(N_STATES)
        w_out: FloatArray = np.empty(N_INPUTS)
        disturbed = disturbance.force_n.any() or disturbance.torque_n_m.any()
        accel = alpha = None
        if disturbed:
            inertia = np.array([p.ixx_kg_m2, p.iyy_kg_m2, p.izz_kg_m2])
            accel = (np.asarray(disturbance.force_n, dtype=float) / p.mass_kg).reshape(3, 1)
            alpha = (np.asarray(disturbance.torque_n_m, dtype=float) / inertia).reshape(3, 1)
        _rk4.substep(
            np.ascontiguousarray(self.state, dtype=float).reshape(N_STATES, 1),
            w0.reshape(N_INPUTS, 1),
            command.reshape(N_INPUTS, 1),
            _LAGGED if tau > 0.0 else None,
            np.array([tau if tau > 0.0 else 1.0]),
            self._packed,
            dt_s,
            accel,
            alpha,
            x_out.reshape(N_STATES, 1),
            w_out.reshape(N_INPUTS, 1),
        )
        self.state = x_out
        self.omega_rad_s = w_out
        self._on_ground = False
        if self.options.ground and self.state[Z] <= 0.0:
            self._touch_down()

    def _lifts_off(self, omega_rad_s: FloatArray) -> bool:
        """Whether rotor thrust (level vehicle) exceeds the weight."""
        p = self.params
        thrust_n = p.thrust_coefficient_n_s2 * float(np.sum(np.square(omega_rad_s)))
        return thrust_n > p.mass_kg * p.gravity_m_s2

    def _rest_on_ground(self, command: FloatArray, dt_s: float) -> None:
        """A landed vehicle: level, still, only its rotors (and yaw angle) evolve."""
        tau = self.options.motor_time_constant_s
        if tau > 0.0:
            self.omega_rad_s = command + (self.omega_rad_s - command) * math.exp(-dt_s / tau)
        else:
            self.omega_rad_s = command.copy()
        self._settle()

    def _touch_down(self) -> None:
        """Record the contact and put the vehicle on the ground."""
        self.touchdowns.append(Touchdown(self.time_s, max(0.0, -float(self.state[ZD]))))
        self._on_ground = True
        self._settle()

    def _settle(self) -> None:
        """Zero height, velocities, roll, pitch and every angular rate (friction, skids)."""
        for index in (Z, XD, YD, ZD, PHI, PHID, THETA, THETAD, PSID):
            self.state[index] = 0.0


def perturbed_options(
    *,
    motor_lag_s: float = 0.0,
    delay_s: float = 0.0,
    wind_m_s: Sequence[float] | None = None,
    gust_std_m_s: float = 0.0,
    noise: NoiseOptions | None = None,
    gusts: Sequence[GustEvent] = (),
    seed: int = 0,
    ground: bool = True,
) -> PlantOptions:
    """Shorthand for the robustness cases: ``perturbed_options(wind_m_s=(3, 0, 0), ...)``.

    ``wind_m_s`` is in the world model frame (NWU), m/s; ``seed`` seeds the gusts.
    """
    wind = None
    if wind_m_s is not None or gust_std_m_s > 0.0:
        w = tuple(float(v) for v in (wind_m_s if wind_m_s is not None else (0.0, 0.0, 0.0)))
        wind = WindOptions(steady_m_s=(w[0], w[1], w[2]), gust_std_m_s=gust_std_m_s, seed=seed)
    return PlantOptions(
        motor_time_constant_s=motor_lag_s,
        input_delay_s=delay_s,
        wind=wind,
        gusts=tuple(gusts),
        noise=noise,
        ground=ground,
    )


def default_noise(seed: int = 1) -> NoiseOptions:
    """A modest sensor: 2 cm, 2 cm/s, 0.2 deg, 0.5 deg/s standard deviations."""
    return NoiseOptions(
        position_m=0.02,
        velocity_m_s=0.02,
        angle_rad=math.radians(0.2),
        rate_rad_s=math.radians(0.5),
        seed=seed,
    )


__all__ = [
    "GustEvent",
    "MotorFailure",
    "NoiseOptions",
    "ParamScales",
    "Plant",
    "PlantOptions",
    "Touchdown",
    "WindOptions",
    "default_noise",
    "perturbed_options",
    "rk4_step",
    "true_params",
]
