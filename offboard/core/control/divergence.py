"""The divergence watchdog: is the vehicle still doing what the MPC's plan said it would?

Each tick the outputs y(k) = [x, y, z, phi, theta, psi] of the state the MPC is given are
compared with the one-step prediction y(k|k-1) of the previous tick (the prediction model
driven by the command that was actually applied). The innovation e(k) = y(k) - y(k|k-1) is
split into a position group (x, y, z: its Euclidean norm, m) and an attitude group (phi,
theta, psi, yaw wrapped to [-pi, pi): its norm, deg); each group's norm goes through an
exponential moving average with a time constant of ``divergence_filter_ticks`` ticks. White
sensor noise gives a small, steady filtered value; a closed loop that the prediction model no
longer describes (an unmodelled delay, a broken motor, a wrong model) gives a growing one.

When either filtered value passes its bound (``safety.divergence_position_m``,
``safety.divergence_attitude_deg``) the watchdog trips: the MPC flies its LQR rung
(``fallback``) for at least ``safety.divergence_hold_ticks`` ticks and until both filtered
values are back below half their bounds. If that does not happen, the SafetyMonitor's
"LQR for too long" rule (``safety.max_fallback_ticks``) hands over; it also hands over at the
``safety.divergence_max_trips``-th trip.

Pure and cheap: a handful of float operations per tick, no allocation beyond the verdict.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from offboard.config.schema import SafetyConfig
from offboard.core.model import FloatArray

DIVERGENCE_REASON = "divergence"
"""How every ``ControlResult.reason`` of a divergence trip starts (the SafetyMonitor counts
trips by it)."""
SETTLED_FRACTION = 0.5
"""After a trip, the filtered errors must fall below this fraction of their bounds to release."""

_TWO_PI = 2.0 * math.pi
_DEG_PER_RAD = 180.0 / math.pi


class DivergenceVerdict(NamedTuple):
    """The watchdog's answer for one tick (a named tuple: one is made every tick).

    Attributes:
        diverged: the MPC must fly its LQR rung this tick (a trip, or still held after one).
        tripped: this tick is the trip itself (the filtered error just passed a bound).
        error_position_m: filtered position innovation, m.
        error_attitude_deg: filtered attitude innovation, deg.
        reason: why the LQR flies (empty when not ``diverged``); short enough for a
            STATUSTEXT behind the rung prefix.
    """

    diverged: bool
    tripped: bool
    error_position_m: float
    error_attitude_deg: float
    reason: str = ""


def divergence_reason(error_position_m: float, error_attitude_deg: float) -> str:
    """The reason text of a trip: ``divergence 0.42m 7.9deg`` (filtered errors off the plan)."""
    return f"{DIVERGENCE_REASON} {error_position_m:.2f}m {error_attitude_deg:.1f}deg"


class DivergenceWatchdog:
    """Filters the one-step innovation and trips past the configured bounds.

    Args:
        config: the ``safety`` section (``divergence_*`` fields).
    """

    def __init__(self, config: SafetyConfig):
        self.bound_position_m = config.divergence_position_m
        self.bound_attitude_deg = config.divergence_attitude_deg
        self.hold_ticks = config.divergence_hold_ticks
        self._alpha = 1.0 / config.divergence_filter_ticks
        self._settled_position_m = SETTLED_FRACTION * self.bound_position_m
        self._settled_attitude_deg = SETTLED_FRACTION * self.bound_attitude_deg
        self.error_position_m = 0.0
        self.error_attitude_deg = 0.0
        self.trips = 0
        self._held = 0
        self._diverged = False  # the filter and these: mirrored by control/batch.py

    @property
    def diverged(self) -> bool:
        """Whether the last verdict asked for the LQR rung."""
        return self._diverged

    def reset(self) -> None:
        """Forget the filtered errors and any trip in force (a new start)."""
        self.error_position_m = 0.0
        self.error_attitude_deg = 0.0
        self._held = 0
        self._diverged = False

    def update(self, predicted: FloatArray, measured: FloatArray) -> DivergenceVerdict:
        """One tick: filter ``measured - predicted`` and decide.

        Args:
            predicted: y(k|k-1) = [x, y, z, phi, theta, psi], m and rad (or its increment
                from some base: only the difference is used).
            measured: y(k), same units (or its increment from the same base).
        """
        ex, ey, ez, ephi, etheta, epsi = (measured - predicted).tolist()
        epsi = (epsi + math.pi) % _TWO_PI - math.pi
        alpha = self._alpha
        position_m = self.error_position_m
        position_m += alpha * (math.sqrt(ex * ex + ey * ey + ez * ez) - position_m)
        attitude_deg = self.error_attitude_deg
        attitude = math.sqrt(ephi * ephi + etheta * etheta + epsi * epsi) * _DEG_PER_RAD
        attitude_deg += alpha * (attitude - attitude_deg)
        self.error_position_m = position_m
        self.error_attitude_deg = attitude_deg
        if self._diverged:
            self._held += 1
            if (
                self._held >= self.hold_ticks
                and position_m < self._settled_position_m
                and attitude_deg < self._settled_attitude_deg
            ):
                self._diverged = False
                return DivergenceVerdict(False, False, position_m, attitude_deg)
            return DivergenceVerdict(
                True, False, position_m, attitude_deg, divergence_reason(position_m, attitude_deg)
            )
        if position_m > self.bound_position_m or attitude_deg > self.bound_attitude_deg:
            self._diverged = True
            self._held = 0
            self.trips += 1
            return DivergenceVerdict(
                True, True, position_m, attitude_deg, divergence_reason(position_m, attitude_deg)
            )
        return DivergenceVerdict(False, False, position_m, attitude_deg)


__all__ = [
    "DIVERGENCE_REASON",
    "SETTLED_FRACTION",
    "DivergenceVerdict",
    "DivergenceWatchdog",
    "divergence_reason",
]
