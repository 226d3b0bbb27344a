"""The RK4 plant of :mod:`sim.plant`, vectorised over a batch of flights.

Same physics, same operation order, one flight per column: the RK4 substep of every flight
in one compiled call (:mod:`sim._rk4`, flight by flight in registers, half the time
of a campaign when it was numpy), the delays, disturbances, noise, failures and ground
contact in numpy around it. :class:`BatchPlant` holds B flights, each with its own true
parameters (:class:`~offboard.core.model.VehicleParams`) and
:class:`~sim.plant.PlantOptions` (motor lag, input delay, wind and seeded gusts, scheduled
pulses, seeded sensor noise, motor failures, ground contact); every flight of the batch
advances by the same duration at the same plant times (the campaign's lockstep ticks).
Column ``i`` of a batch follows ``sim.plant.Plant(params[i], states[i], options[i])`` to
rounding (the tests hold it to 1e-9 flight by flight): the random gusts and the sensor noise
come from each flight's own generator, seeded as the scalar plant seeds it, drawn in blocks
(numpy's generators give the same numbers drawn in blocks as one by one).

Internally states are stored state-major, ``(12, B)``, so each state component is one
contiguous vector over the batch; the public arrays are flight-major, ``(B, 12)`` and
``(B, 4)``. All vectors are in the model frame (world NWU, body FLU), SI units.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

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
)
from offboard.errors import OffboardError
from sim import _rk4
from sim.plant import PlantOptions, Touchdown

_SETTLED = np.array((Z, XD, YD, ZD, PHI, PHID, THETA, THETAD, PSID), dtype=np.intp)
"""State rows a landed vehicle holds at zero (friction, skids)."""
_NORMAL_BLOCK = 256
"""Normal draws fetched from a flight's generator at a time."""


class BatchPlantError(OffboardError):
    """A batch cannot be built: sizes disagree, or an option is out of its range."""


class _NormalStream:
    """Standard normal rows of ``width`` from several seeded generators, in blocks.

    Row ``k`` of flight ``j`` is the ``k``-th ``rng.normal(0, 1, width)`` of
    ``default_rng(seeds[j])``.
    """

    def __init__(self, seeds: Sequence[int], width: int):
        self._rngs = [np.random.default_rng(s) for s in seeds]
        self._width = width
        self._block = np.zeros((len(seeds), 0, width))
        self._next = 0

    def draw(self) -> FloatArray:
        """The next row of every flight, ``(n, width)``."""
        if self._next >= self._block.shape[1]:
            self._block = np.stack(
                [r.standard_normal((_NORMAL_BLOCK, self._width)) for r in self._rngs]
            )
            self._next = 0
        row: FloatArray = self._block[:, self._next, :]
        self._next += 1
        return row


class _Params:
    """Per-flight vehicle parameters as (B,) arrays (``(4, B)`` for the motor limits)."""

    def __init__(self, params: Sequence[VehicleParams]):
        def column(name: str) -> FloatArray:
            return np.array([getattr(p, name) for p in params], dtype=float)

        self.mass_kg = column("mass_kg")
        self.gravity_m_s2 = column("gravity_m_s2")
        self.ixx_kg_m2 = column("ixx_kg_m2")
        self.iyy_kg_m2 = column("iyy_kg_m2")
        self.izz_kg_m2 = column("izz_kg_m2")
        self.b = column("thrust_coefficient_n_s2")
        self.d = column("drag_coefficient_n_m_s2")
        self.lb = column("arm_length_m") * self.b
        self.weight_n = self.mass_kg * self.gravity_m_s2
        self.iyy_minus_izz = self.iyy_kg_m2 - self.izz_kg_m2
        self.izz_minus_ixx = self.izz_kg_m2 - self.ixx_kg_m2
        self.u_min = np.array([p.motor_min_rad_s for p in params], dtype=float).T.copy()
        self.u_max = np.array([p.motor_max_rad_s for p in params], dtype=float).T.copy()
        self.packed = np.ascontiguousarray(
            np.stack(
                [
                    self.b,
                    self.mass_kg,
                    self.gravity_m_s2,
                    self.ixx_kg_m2,
                    self.iyy_kg_m2,
                    self.izz_kg_m2,
                    self.lb,
                    self.d,
                    self.iyy_minus_izz,
                    self.izz_minus_ixx,
                ]
            )
        )
        """The parameters as ``_rk4.substep`` takes them, ``(10, B)`` (see ``_rk4.c``)."""


class BatchPlant:
    """B simulated quadrotors advanced together (see the module doc).

    Args:
        params: true vehicle parameters per flight.
        states: initial states, ``(B, 12)``, model frame.
        options: plant options per flight; ``substeps`` must be the same for all.
        omega_rad_s: initial rotor speeds ``(B, 4)``, rad/s; default as the scalar plant
            (hover speed when airborne, zero on the ground), then saturated.

    Raises:
        BatchPlantError: the sizes disagree or an option is out of range.
    """

    def __init__(
        self,
        params: Sequence[VehicleParams],
        states: FloatArray,
        options: Sequence[PlantOptions],
        omega_rad_s: FloatArray | None = None,
    ):
        n = len(params)
        states = np.asarray(states, dtype=float)
        if states.shape != (n, N_STATES) or len(options) != n or n == 0:
            raise BatchPlantError(
                f"{n} params, {len(options)} options and states {states.shape}: need B >= 1"
                f" of each and states (B, {N_STATES})"
            )
        substeps = {o.substeps for o in options}
        if len(substeps) != 1 or min(substeps) < 1:
            raise BatchPlantError(f"substeps must be one value >= 1, got {sorted(substeps)}")
        self.size = n
        self.substeps = substeps.pop()
        self.time_s = 0.0
        self._p = _Params(params)
        self._x = states.T.copy()
        self._set_options(options)
        if omega_rad_s is None:
            hover = np.array([p.hover_speed_rad_s for p in params])
            omega = np.where(self._x[Z] > 0.0, hover, 0.0) * np.ones((N_INPUTS, 1))
        else:
            omega = np.asarray(omega_rad_s, dtype=float).T
        self._w = self._saturate(omega)
        self._hist_t: list[float] = [-math.inf]
        self._hist_u: list[FloatArray] = [self._w.copy()]
        self._on_ground = self._ground & (self._x[Z] <= 0.0)
        self.touchdowns: list[list[Touchdown]] = [[] for _ in range(n)]
        """Every ground contact of each flight, oldest first."""
        self._gust = np.zeros((3, n))

    def _set_options(self, options: Sequence[PlantOptions]) -> None:
        """Per-flight option arrays; exponentials as the scalar plant computes them."""
        n = self.size
        tau = np.array([o.motor_time_constant_s for o in options], dtype=float)
        delay = np.array([o.input_delay_s for o in options], dtype=float)
        if np.any(tau < 0) or np.any(delay < 0):
            raise BatchPlantError("motor_time_constant_s and input_delay_s must be >= 0")
        self._tau = tau
        self._lag = tau > 0.0
        self._lag_flag = self._lag.astype(float)
        self._tau_safe = np.where(self._lag, tau, 1.0)
        self._some_lag = bool(np.any(self._lag))
        self._no_rotor_rate = np.zeros((N_INPUTS, n))
        self._no_force = np.zeros((3, n))
        self._delay_s = delay
        self._max_delay_s = float(np.max(delay))
        self._ground = np.array([o.ground for o in options], dtype=bool)
        # Wind: steady + Gauss-Markov gusts through a linear drag (None: no drag at all).
        self._windy = np.array([o.wind is not None for o in options], dtype=bool)
        self._steady = np.zeros((3, n))
        self._drag = np.zeros(n)
        self._gust_std = np.zeros(n)
        self._gust_tc = np.ones(n)
        gust_seeds: list[int] = []
        self._gusty_index: list[int] = []
        for i, o in enumerate(options):
            if o.wind is None:
                continue
            self._steady[:, i] = o.wind.steady_m_s
            self._drag[i] = o.wind.drag_n_s_m
            if o.wind.gust_std_m_s > 0.0:
                self._gust_std[i] = o.wind.gust_std_m_s
                self._gust_tc[i] = o.wind.gust_time_constant_s
                self._gusty_index.append(i)
                gust_seeds.append(o.wind.seed)
        self._gusts = _NormalStream(gust_seeds, 3) if gust_seeds else None
        self._gusty = np.array(self._gusty_index, dtype=np.intp)
        # Scheduled pulses, padded to the longest schedule (unused slots never active).
        slots = max((len(o.gusts) for o in options), default=0)
        self._pulse_at = np.full((slots, n), math.inf)
        self._pulse_end = np.full((slots, n), math.inf)
        self._pulse_force = np.zeros((slots, 3, n))
        self._pulse_torque = np.zeros((slots, 3, n))
        for i, o in enumerate(options):
            for j, g in enumerate(o.gusts):
                self._pulse_at[j, i] = g.at_s
                self._pulse_end[j, i] = g.at_s + g.duration_s
                self._pulse_force[j, :, i] = g.force_n
                self._pulse_torque[j, :, i] = g.torque_n_m
        # Motor failures: the earliest failure time of each motor (inf: never).
        self._fail_at = np.full((N_INPUTS, n), math.inf)
        for i, o in enumerate(options):
            for f in o.motor_failures:
                if not 0 <= f.motor_index < N_INPUTS:
                    raise BatchPlantError("a motor failure's motor_index must be 0..3")
                self._fail_at[f.motor_index, i] = min(self._fail_at[f.motor_index, i], f.at_s)
        self._any_failure = bool(np.any(np.isfinite(self._fail_at)))
        self._disturbed = bool(np.any(self._windy)) or slots > 0
        self._plain = not (self._any_failure or self._disturbed or np.any(self._ground))
        """No disturbance, motor failure or ground contact: :meth:`_advance_plain` flies."""
        first = self._p
        self._inertia = np.stack([first.ixx_kg_m2, first.iyy_kg_m2, first.izz_kg_m2])
        # Sensor noise.
        self._noisy_index = [i for i, o in enumerate(options) if o.noise is not None]
        self._noisy = np.array(self._noisy_index, dtype=np.intp)
        stds = [o.noise.std() for o in options if o.noise is not None]
        self._noise_std = np.array(stds) if stds else np.zeros((0, N_STATES))
        seeds = [o.noise.seed for o in options if o.noise is not None]
        self._noise = _NormalStream(seeds, N_STATES) if seeds else None
        self._dt_cache: dict[float, tuple[FloatArray, FloatArray, FloatArray]] = {}

    def _exponentials(self, dt_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(gust decay, gust spread, rotor decay on the ground) per flight for ``dt_s``,
        with ``math.exp`` / ``math.sqrt`` exactly as the scalar plant."""
        cached = self._dt_cache.get(dt_s)
        if cached is None:
            decay = np.array([math.exp(-dt_s / tc) for tc in self._gust_tc])
            spread = np.array(
                [s * math.sqrt(1.0 - k * k) for s, k in zip(self._gust_std, decay, strict=True)]
            )
            rest = np.array([math.exp(-dt_s / t) if t > 0 else 0.0 for t in self._tau])
            cached = (decay, spread, rest)
            self._dt_cache[dt_s] = cached
        return cached

    @property
    def state(self) -> FloatArray:
        """True states, ``(B, 12)`` (a copy)."""
        return self._x.T.copy()

    @property
    def omega_rad_s(self) -> FloatArray:
        """Actual rotor speeds (after saturation, delay and lag), ``(B, 4)``, rad/s."""
        return self._w.T.copy()

    @property
    def landed(self) -> NDArray[np.bool_]:
        """Whether each vehicle rests on the ground, ``(B,)`` bool."""
        out: NDArray[np.bool_] = self._on_ground.copy()
        return out

    def _saturate(self, omega: FloatArray) -> FloatArray:
        return np.clip(omega, self._p.u_min, self._p.u_max)

    def measure(self) -> FloatArray:
        """The states as the sensors report them, ``(B, 12)``: true state plus each flight's
        noise (one draw per call of each noisy flight, as :meth:`sim.plant.Plant.measure`)."""
        out = self._x.T.copy()
        if self._noise is not None:
            out[self._noisy] = out[self._noisy] + self._noise.draw() * self._noise_std
        return out

    def advance(self, omega_rad_s: FloatArray, duration_s: float) -> None:
        """Command ``omega_rad_s`` (``(B, 4)``, rad/s, saturated) for ``duration_s`` seconds
        to every flight (zero-order hold, subject to each one's delay and lag)."""
        command = self._saturate(np.asarray(omega_rad_s, dtype=float).T)
        self._remember(command)
        steps = self.substeps
        dt = duration_s / steps
        decay, spread, rest = self._exponentials(dt)
        if self._plain:
            self._advance_plain(steps, dt)
            return
        with np.errstate(all="ignore"):  # a lost flight may overflow; the runner drops it
            for _ in range(steps):
                mid = self.time_s + 0.5 * dt
                target = self._delayed_command(mid)
                if self._any_failure:
                    failed = mid >= self._fail_at
                    target = np.where(failed, 0.0, target)
                    self._w = np.where(failed, 0.0, self._w)
                if self._disturbed:
                    force, torque = self._disturbance(mid, decay, spread)
                else:
                    force = torque = self._no_force
                self._substep(target, force, torque, dt, rest)
                self.time_s += dt

    def _advance_plain(self, steps: int, dt: float) -> None:
        """:meth:`advance`'s substeps in one compiled call, for batches without disturbances,
        motor failures or ground contact (the same arithmetic as substep by substep)."""
        targets = []
        for _ in range(steps):
            targets.append(self._delayed_command(self.time_s + 0.5 * dt))
            self.time_s += dt
        x = np.empty((N_STATES, self.size))
        w = np.empty((N_INPUTS, self.size))
        _rk4.substeps(
            self._x,
            np.ascontiguousarray(self._w),
            np.ascontiguousarray(np.stack(targets)),
            self._lag_flag if self._some_lag else None,
            self._tau_safe,
            self._p.packed,
            dt,
            x,
            w,
        )
        self._x, self._w = x, w

    def _remember(self, command: FloatArray) -> None:
        """Keep the commands that may still take effect (at least the newest)."""
        self._hist_t.append(self.time_s)
        self._hist_u.append(command)
        horizon = self.time_s - self._max_delay_s - 1e-9
        while len(self._hist_t) > 1 and self._hist_t[1] <= horizon:
            self._hist_t.pop(0)
            self._hist_u.pop(0)

    def _delayed_command(self, time_s: float) -> FloatArray:
        """Each flight's command in force at ``time_s`` after its own delay, ``(4, B)``."""
        if len(self._hist_t) == 1 or self._max_delay_s <= 0.0:
            return self._hist_u[-1]
        effective = time_s - self._delay_s
        # The last command whose start is at or before each flight's effective time (the
        # oldest one kept always is: it started before any delay's horizon).
        out = self._hist_u[0]
        for start_s, command in zip(self._hist_t[1:], self._hist_u[1:], strict=True):
            out = np.where(start_s <= effective, command, out)
        return out

    def _disturbance(
        self, time_s: float, decay: FloatArray, spread: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Wind force (world, N) and pulse torque (body, N m), ``(3, B)`` each."""
        force = np.zeros((3, self.size))
        if self._gusts is not None:
            g = self._gusty
            z = self._gusts.draw().T
            self._gust[:, g] = decay[g] * self._gust[:, g] + spread[g] * z
        if np.any(self._windy):
            air = self._steady + self._gust
            velocity = self._x[[XD, YD, ZD]]
            force = np.where(self._windy, force + self._drag * (air - velocity), force)
        torque = np.zeros((3, self.size))
        for j in range(self._pulse_at.shape[0]):
            active = (self._pulse_at[j] <= time_s) & (time_s < self._pulse_end[j])
            if np.any(active):
                force = np.where(active, force + self._pulse_force[j], force)
                torque = np.where(active, torque + self._pulse_torque[j], torque)
        return force, torque

    def _substep(
        self,
        command: FloatArray,
        force: FloatArray,
        torque: FloatArray,
        dt: float,
        rest: FloatArray,
    ) -> None:
        """One RK4 substep of rigid body (+ rotors with a lag), then ground contact."""
        p = self._p
        force_m_s2 = np.ascontiguousarray(force / p.mass_kg) if self._disturbed else None
        torque_rad_s2 = np.ascontiguousarray(torque / self._inertia) if self._disturbed else None
        lag, tau = self._lag, self._tau_safe
        w0 = np.where(lag, self._w, command) if self._some_lag else command
        resting = self._on_ground.copy()
        if np.any(resting):
            resting &= ~(p.b * np.sum(np.square(w0), axis=0) > p.weight_n)
        x0 = self._x
        x = np.empty((N_STATES, self.size))
        w = np.empty((N_INPUTS, self.size))
        _rk4.substep(
            x0,
            np.ascontiguousarray(w0),
            np.ascontiguousarray(command),
            self._lag_flag if self._some_lag else None,
            tau,
            p.packed,
            dt,
            force_m_s2,
            torque_rad_s2,
            x,
            w,
        )
        if np.any(resting):
            x = np.where(resting, x0, x)
            rotor_rest = np.where(lag, command + (self._w - command) * rest, command)
            w = np.where(resting, rotor_rest, w)
            x[np.ix_(_SETTLED, np.flatnonzero(resting))] = 0.0
        touching = ~resting & self._ground & (x[Z] <= 0.0)
        if np.any(touching):
            for i in np.flatnonzero(touching):
                self.touchdowns[i].append(Touchdown(self.time_s, max(0.0, -float(x[ZD, i]))))
            x[np.ix_(_SETTLED, np.flatnonzero(touching))] = 0.0
        self._on_ground = resting | touching
        self._x = x
        self._w = w


__all__ = ["BatchPlant", "BatchPlantError"]
