"""Delay compensation: the measured state carried to the time the next command takes effect.

A command computed now does not act now: the state it is computed from is already some time
old (its age: the tick runs after the state arrived, and the link took time), and the command
takes a configured actuator delay to reach the rotors (link, autopilot, ESC). Between the
state's time and the command's effect, the commands already sent keep acting. The
compensator replays them through the hover model with the zero-order hold, one segment per
command in force (fractions of a period included), so the controller plans from the state at
the instant its command starts to act::

    t_state = t_now - age,   t_effect = t_now + actuator_delay
    x(t_effect) = x_bar + Phi(h) (x(t_state) - x_bar) + Gamma(h) (u - u_bar), segment by segment

With rotor speeds as states (``motor_time_constant_s`` > 0) the model is the 16-state one of
:func:`~offboard.core.model.hover_model`, and the rotor speeds at the state's time are
estimated open loop from the commands sent (each rotor follows its command through the
first-order lag, solved exactly per segment), or taken from the vehicle's measured rotor
speeds when it reports them (ESC_STATUS).

Time is an argument (seconds on any monotonic base the caller keeps: the daemon's monotonic
clock in real time, flight time in lockstep); nothing here reads a clock.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from offboard.core.model import N_STATES, ContinuousModel, FloatArray
from offboard.errors import ConfigError

QUANTUM_S = 1.0e-4
"""Segment lengths are rounded to this for the transition-matrix cache, s (0.1 ms)."""
MAX_LEAD_S = 0.5
"""Longest time a state is carried forward, s; a longer lead is clipped (a state that old
is already stale for the safety monitor, which hands over after 3 periods)."""


class DelayCompensator:
    """Carries a measured 12-state to the time the next command takes effect.

    Args:
        model: the continuous hover model (12 states, or 16 with rotor states).
        actuator_delay_s: time from sending a command to its effect on the rotors, s.
        period_s: the control period Ts, s (sizes the command history).
        max_lead_s: the longest carry, s.
    """

    def __init__(
        self,
        model: ContinuousModel,
        actuator_delay_s: float,
        period_s: float,
        max_lead_s: float = MAX_LEAD_S,
    ):
        if not 0.0 <= actuator_delay_s <= max_lead_s:
            raise ConfigError(
                f"must be in [0, {max_lead_s}] s, got {actuator_delay_s}",
                key="mpc.actuator_delay_s",
            )
        if period_s <= 0.0:
            raise ConfigError(f"must be > 0 s, got {period_s}", key="mpc.period_s")
        self.model = model
        self.actuator_delay_s = actuator_delay_s
        self.max_lead_s = max_lead_s
        self.rotor_states = model.n_states > N_STATES
        self._tau_s = model.motor_time_constant_s
        self._x_bar = model.x_bar
        self._u_bar = model.u_bar
        keep = math.ceil((max_lead_s + actuator_delay_s) / period_s) + 4
        # (effect time s, command rad/s, command - u_bar rad/s), in effect-time order. This
        # history and the rotor estimate are mirrored by offboard/core/control/batch.py.
        self._history: deque[tuple[float, FloatArray, FloatArray]] = deque(maxlen=keep)
        self._cache: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._rotor_time_s = -math.inf
        self._rotor_rad_s = model.u_bar.copy()
        self._zero_deviation = np.zeros_like(model.u_bar)

    @property
    def n_states(self) -> int:
        """States of the carried vector: 12, or 16 with rotor speeds."""
        return self.model.n_states

    def lead_s(self, state_age_s: float) -> float:
        """How far a state ``state_age_s`` old is carried: its age plus the actuator delay, s."""
        return min(max(state_age_s, 0.0) + self.actuator_delay_s, self.max_lead_s)

    def reset(self, u_prev_rad_s: FloatArray, now_s: float) -> None:
        """Forget the commands sent; ``u_prev_rad_s`` has been in force (and the rotors at it)."""
        u = np.array(u_prev_rad_s, dtype=float)
        self._history.clear()
        self._history.append((-math.inf, u, u - self._u_bar))
        self._rotor_time_s = now_s
        self._rotor_rad_s = u.copy()

    def record(self, u_rad_s: FloatArray, sent_s: float) -> None:
        """A command sent at ``sent_s``: it takes effect ``actuator_delay_s`` later."""
        u = np.array(u_rad_s, dtype=float)
        self._history.append((sent_s + self.actuator_delay_s, u, u - self._u_bar))

    def measured_rotors(self, rotor_rad_s: FloatArray, time_s: float) -> None:
        """Rotor speeds the vehicle measured at ``time_s`` replace the open-loop estimate."""
        if self.rotor_states and time_s >= self._rotor_time_s:
            self._rotor_rad_s = np.array(rotor_rad_s, dtype=float)
            self._rotor_time_s = time_s

    def command_at(self, time_s: float) -> FloatArray:
        """The command in force at ``time_s``: the last one whose effect time has come."""
        history = self._history
        u = history[0][1] if history else self._u_bar
        for effect_s, command, _ in history:
            if effect_s > time_s:
                break
            u = command
        return u

    def carry(self, state: FloatArray, state_time_s: float, effect_time_s: float) -> FloatArray:
        """The state at ``effect_time_s`` from the 12-state ``state`` measured at
        ``state_time_s`` and the commands in force in between.

        One pass over the commands in effect-time order: each one whose effect time falls
        inside (``state_time_s``, end) closes a ZOH segment of the command before it.

        Returns:
            The 12-state, or ``[xi, W]`` with rotor states, at ``effect_time_s``.
        """
        xi = np.asarray(state, dtype=float)
        x = np.concatenate((xi, self._rotors_at(state_time_s))) if self.rotor_states else xi
        start = state_time_s
        end = min(effect_time_s, state_time_s + self.max_lead_s)
        if end - start < 0.5 * QUANTUM_S:
            return x.copy() if x is xi else x
        history = self._history
        du = history[0][2] if history else self._zero_deviation
        dx = x - self._x_bar  # deviation from the operating point, carried segment by segment
        for effect_s, _, command_du in history:
            if effect_s <= start:
                du = command_du
                continue
            if effect_s >= end:
                break
            dx = self._advance(dx, du, effect_s - start)
            start = effect_s
            du = command_du
        out: FloatArray = self._x_bar + self._advance(dx, du, end - start)
        return out

    def transition(self, duration_s: float) -> tuple[FloatArray, FloatArray] | None:
        """The ZOH ``(A, B)`` of the model over ``duration_s`` rounded to :data:`QUANTUM_S`
        (cached), or None when that rounds to nothing."""
        steps = round(duration_s / QUANTUM_S)
        if steps <= 0:
            return None
        cached = self._cache.get(steps)
        if cached is None:
            cached = self.model.discretise(steps * QUANTUM_S)
            self._cache[steps] = cached
        return cached

    def _advance(self, dx: FloatArray, du: FloatArray, duration_s: float) -> FloatArray:
        """Deviation ``dx`` after ``duration_s`` of the command deviation ``du`` (ZOH)."""
        transition = self.transition(duration_s)
        if transition is None:
            return dx
        a, b = transition
        out: FloatArray = a.dot(dx) + b.dot(du)  # .dot: half the call overhead of @
        return out

    def _rotors_at(self, time_s: float) -> FloatArray:
        """Open-loop rotor speeds at ``time_s``, advanced through the lag from the last estimate.

        Times before the last estimate get that estimate (the estimate only moves forward).
        The array returned is the estimate itself: callers copy it (``carry`` concatenates).
        """
        start = self._rotor_time_s
        if time_s <= start:
            return self._rotor_rad_s
        w = self._rotor_rad_s
        if math.isinf(start):
            start = time_s
        history = self._history
        u = history[0][1] if history else self._u_bar
        tau_s = self._tau_s
        for effect_s, command, _ in history:
            if effect_s <= start:
                u = command
                continue
            if effect_s >= time_s:
                break
            w = u + (w - u) * math.exp(-(effect_s - start) / tau_s)
            start = effect_s
            u = command
        w = u + (w - u) * math.exp(-(time_s - start) / tau_s)
        self._rotor_rad_s = w
        self._rotor_time_s = time_s
        return w


__all__ = ["MAX_LEAD_S", "QUANTUM_S", "DelayCompensator"]
