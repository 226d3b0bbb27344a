"""Which measured rotor speeds (ESC_STATUS) go to the controller with a state, and how old.

In real time: the latest measurement younger than :data:`ROTOR_FRESH_PERIODS` control periods,
aged from its stamp as the state is (:class:`~offboard.daemon.stamp_age.StampAge`). In
lockstep: the newest one stamped before the state answered (it went out before that state, so
it is always in hand and the run stays deterministic), its age the stamp difference.
"""

from __future__ import annotations

import math

import numpy as np

from offboard.core.model import FloatArray
from offboard.core.state import CompleteState
from offboard.daemon.links import MeasuredRotors
from offboard.daemon.stamp_age import StampAge

ROTOR_FRESH_PERIODS = 2.0
"""Measured rotor speeds older than this many control periods are not used."""


class RotorTracker:
    """The latest rotor-speed measurements and the choice of one for a tick.

    Args:
        period_s: control period, s.
        lockstep: the daemon's clock is lockstep.
        stamp_age: ages from the vehicle's stamps (real time).
    """

    def __init__(self, period_s: float, lockstep: bool, stamp_age: StampAge) -> None:
        self._fresh_s = ROTOR_FRESH_PERIODS * period_s
        self._lockstep = lockstep
        self._stamp_age = stamp_age
        self._latest: MeasuredRotors | None = None
        self._latest_s = -math.inf
        """Monotonic arrival of ``_latest``, s."""
        self._before: MeasuredRotors | None = None
        """Lockstep: the measurement stamped before ``_latest``."""
        self.used = 0
        """Measurements handed to the controller."""

    def reset(self) -> None:
        """Forget the measurements (the vehicle restarted)."""
        self._latest = self._before = None

    def add(self, now_s: float, rotors: MeasuredRotors) -> None:
        """A measurement arrived at monotonic ``now_s`` (an older one than the latest is
        dropped: reordered)."""
        latest = self._latest
        if latest is not None and rotors.time_usec < latest.time_usec:
            return
        if latest is not None and rotors.time_usec > latest.time_usec:
            self._before = latest
        self._latest, self._latest_s = rotors, now_s

    def for_state(
        self, now_s: float, current: CompleteState, age_s: float
    ) -> tuple[FloatArray | None, float]:
        """The rotor speeds (rad/s) to hand the controller with ``current``, and their age
        (s); (None, 0) if none is fresh. ``age_s`` is the state's own age."""
        if not self._lockstep:
            rotors = self._latest
            if rotors is None:
                return None, 0.0
            age = self._stamp_age.age_s(rotors.time_usec * 1e-6, now_s, self._latest_s)
            if age >= self._fresh_s:
                return None, 0.0
            self.used += 1
            return np.array(rotors.rad_s), age
        state_us = current.time_boot_ms * 1000
        for rotors in (self._latest, self._before):
            if rotors is not None and rotors.time_usec < state_us:
                behind_s = (state_us - rotors.time_usec) * 1e-6
                if behind_s >= self._fresh_s:
                    break
                self.used += 1
                return np.array(rotors.rad_s), age_s + behind_s
        return None, 0.0


__all__ = ["ROTOR_FRESH_PERIODS", "RotorTracker"]
