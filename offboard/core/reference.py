"""References for y = [x, y, z, phi, theta, psi] (model frame) and their N-step preview.

A reference is a pure function of time. ``preview(ref, t_s, period_s, n)`` samples
r(t + Ts), ..., r(t + N Ts), the rows the MPC's R stacks (eq. 7). Roll and pitch rows are
zero (their weight is zero in the paper's tuning; they are held by constraints).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from offboard.core.model import N_OUTPUTS, FloatArray


class Reference(Protocol):
    """Anything that gives the output reference at a time."""

    def sample(self, times_s: FloatArray) -> FloatArray:
        """Reference rows (len(times_s) x 6) at the given times, s."""
        ...


def preview(reference: Reference, t_s: float, period_s: float, horizon: int) -> FloatArray:
    """r(t + i Ts) for i = 1..N as an N x 6 array."""
    times: FloatArray = t_s + period_s * np.arange(1, horizon + 1, dtype=np.float64)
    return reference.sample(times)


def _pose_rows(times_s: FloatArray, xyz_m: Sequence[float], yaw_rad: float) -> FloatArray:
    rows = np.zeros((len(times_s), N_OUTPUTS))
    rows[:, 0:3] = xyz_m
    rows[:, 5] = yaw_rad
    return rows


@dataclass(frozen=True)
class Hold:
    """Hold a position (m) and yaw (rad)."""

    position_m: tuple[float, float, float]
    yaw_rad: float = 0.0

    def sample(self, times_s: FloatArray) -> FloatArray:
        """Constant rows."""
        return _pose_rows(times_s, self.position_m, self.yaw_rad)


@dataclass(frozen=True)
class Step:
    """From ``at_s`` on, output ``output`` (index into y) takes ``value``."""

    at_s: float
    output: int
    value: float


@dataclass(frozen=True)
class Steps:
    """A start pose and a list of timed steps (later steps on the same output win)."""

    start_m: tuple[float, float, float]
    steps: tuple[Step, ...]
    start_yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        # Sorted once here: sample() runs every control tick.
        object.__setattr__(self, "steps", tuple(sorted(self.steps, key=lambda s: s.at_s)))

    def sample(self, times_s: FloatArray) -> FloatArray:
        """Piecewise-constant rows."""
        rows = _pose_rows(times_s, self.start_m, self.start_yaw_rad)
        for step in self.steps:
            rows[times_s >= step.at_s, step.output] = step.value
        return rows


@dataclass(frozen=True)
class Helix:
    """The helix of section 5.1: x = c_x + R cos(w t), y = c_y + R sin(w t), z = c_z + v t.

    Attributes:
        radius_m: R.
        omega_rad_s: w, angular rate about the vertical axis.
        climb_rate_m_s: v.
        centre_m: (c_x, c_y, c_z); the paper's helix starts at z = 0 with centre (0, 0, 0).
        start_s: time origin; before it the reference holds the helix's first point.
        duration_s: after start + duration the reference holds the last point (inf: never).
        yaw_rad: the yaw reference (the paper's 0).
    """

    radius_m: float = 2.0
    omega_rad_s: float = 0.2
    climb_rate_m_s: float = 0.2
    centre_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_s: float = 0.0
    duration_s: float = math.inf
    yaw_rad: float = 0.0

    def sample(self, times_s: FloatArray) -> FloatArray:
        """Analytic rows."""
        tau = np.clip(np.asarray(times_s, dtype=float) - self.start_s, 0.0, self.duration_s)
        rows = np.zeros((len(tau), N_OUTPUTS))
        rows[:, 0] = self.centre_m[0] + self.radius_m * np.cos(self.omega_rad_s * tau)
        rows[:, 1] = self.centre_m[1] + self.radius_m * np.sin(self.omega_rad_s * tau)
        rows[:, 2] = self.centre_m[2] + self.climb_rate_m_s * tau
        rows[:, 5] = self.yaw_rad
        return rows
