"""Time-parameterised references for missions (model frame NWU, pure).

A leg is a straight line flown rest-to-rest with a smooth speed profile: the acceleration
rises and falls as a raised cosine (continuous, zero at both ends), so position, velocity and
acceleration are continuous. Peak speed and peak acceleration along the leg respect the
horizontal and vertical limits of :class:`MotionLimits` (the tighter one wins for a slanted
leg), and yaw turns along the leg within ``yaw_rate_rad_s``. The helix is analytic
(:class:`offboard.core.reference.Helix`). A :class:`Plan` strings timed segments together and
implements the :class:`offboard.core.reference.Reference` protocol: ``sample(times_s)`` gives
len x 6 rows [x, y, z, roll, pitch, yaw] (roll, pitch rows zero).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from offboard.core.frames import wrap_pi
from offboard.core.model import N_OUTPUTS, FloatArray
from offboard.core.reference import Helix


@dataclass(frozen=True)
class Pose:
    """A position (model frame NWU, m) and yaw psi (model frame, rad)."""

    position_m: tuple[float, float, float]
    yaw_rad: float


@dataclass(frozen=True)
class MotionLimits:
    """Speed and acceleration limits of legs.

    Attributes:
        horizontal_speed_m_s: cruise speed in the horizontal plane, m/s.
        climb_speed_m_s, descent_speed_m_s: vertical speed up / down, m/s.
        horizontal_accel_m_s2, vertical_accel_m_s2: peak accelerations, m/s^2.
        yaw_rate_rad_s: peak yaw rate, rad/s (yaw acceleration peaks at the same number
            per second).
    """

    horizontal_speed_m_s: float
    climb_speed_m_s: float
    descent_speed_m_s: float
    horizontal_accel_m_s2: float
    vertical_accel_m_s2: float
    yaw_rate_rad_s: float


@dataclass(frozen=True)
class Profile:
    """Rest-to-rest motion over ``distance`` with peak speed ``speed`` and accel time.

    Accelerating for ``accel_time_s`` with a(t) = a_peak sin(pi t / T_a) gives v(t) =
    v (1 - cos(pi t / T_a)) / 2, a_peak = v pi / (2 T_a) and distance v T_a / 2; then a
    cruise, then the mirror image.
    """

    distance: float
    speed: float
    accel_time_s: float

    @staticmethod
    def plan(distance: float, max_speed: float, max_accel: float) -> Profile:
        """The fastest profile over ``distance`` within ``max_speed`` and ``max_accel``."""
        if distance <= 0.0:
            return Profile(0.0, 0.0, 0.0)
        speed = min(max_speed, math.sqrt(2.0 * max_accel * distance / math.pi))
        return Profile(distance, speed, speed * math.pi / (2.0 * max_accel))

    @property
    def duration_s(self) -> float:
        """Total time, s."""
        if self.distance <= 0.0:
            return 0.0
        cruise = (self.distance - self.speed * self.accel_time_s) / self.speed
        return 2.0 * self.accel_time_s + max(cruise, 0.0)

    def fraction(self, tau_s: FloatArray) -> FloatArray:
        """Fraction 0..1 of the distance covered at times ``tau_s`` after the start."""
        if self.distance <= 0.0:
            return np.ones_like(tau_s, dtype=float)
        total = self.duration_s
        ta, v = self.accel_time_s, self.speed
        tau = np.clip(np.asarray(tau_s, dtype=float), 0.0, total)

        def ramp(t: FloatArray) -> FloatArray:
            return 0.5 * v * (t - ta / math.pi * np.sin(math.pi * t / ta))

        ramp_distance = 0.5 * v * ta
        s = np.where(
            tau < ta,
            ramp(tau),
            np.where(
                tau <= total - ta,
                ramp_distance + v * (tau - ta),
                self.distance - ramp(total - tau),
            ),
        )
        return np.asarray(np.clip(s / self.distance, 0.0, 1.0))


class Segment(Protocol):
    """A piece of reference over [start_s, end_s] (absolute time, s)."""

    @property
    def start_s(self) -> float:
        """Start time, s."""
        ...

    @property
    def end_s(self) -> float:
        """End time, s (may be inf)."""
        ...

    def sample(self, times_s: FloatArray) -> FloatArray:
        """Rows for times inside (or clamped to) the segment."""
        ...

    def end_pose(self) -> Pose:
        """The pose at the end."""
        ...


def _rows(positions: FloatArray, yaw: FloatArray) -> FloatArray:
    rows = np.zeros((positions.shape[0], N_OUTPUTS))
    rows[:, 0:3] = positions
    rows[:, 5] = yaw
    return rows


@dataclass(frozen=True)
class Leg:
    """A straight rest-to-rest leg from ``start`` to ``end`` beginning at ``start_s``."""

    start_s: float
    start: Pose
    end: Pose
    position_profile: Profile
    yaw_profile: Profile
    duration_s: float

    @staticmethod
    def between(start_s: float, start: Pose, end: Pose, limits: MotionLimits) -> Leg:
        """The fastest smooth leg within ``limits`` (yaw takes the short way round)."""
        delta = np.subtract(end.position_m, start.position_m)
        distance = float(np.linalg.norm(delta))
        speed, accel = math.inf, math.inf
        if distance > 0.0:
            horizontal = math.hypot(delta[0], delta[1]) / distance
            vertical = abs(delta[2]) / distance
            v_z = limits.climb_speed_m_s if delta[2] > 0 else limits.descent_speed_m_s
            if horizontal > 1e-9:
                speed = limits.horizontal_speed_m_s / horizontal
                accel = limits.horizontal_accel_m_s2 / horizontal
            if vertical > 1e-9:
                speed = min(speed, v_z / vertical)
                accel = min(accel, limits.vertical_accel_m_s2 / vertical)
        position_profile = Profile.plan(distance, speed, accel)
        turn = abs(wrap_pi(end.yaw_rad - start.yaw_rad))
        yaw_profile = Profile.plan(turn, limits.yaw_rate_rad_s, limits.yaw_rate_rad_s)
        end_yaw = start.yaw_rad + wrap_pi(end.yaw_rad - start.yaw_rad)
        duration = max(position_profile.duration_s, yaw_profile.duration_s)
        return Leg(
            start_s,
            start,
            Pose(end.position_m, end_yaw),
            position_profile,
            yaw_profile,
            duration,
        )

    @property
    def end_s(self) -> float:
        """End time, s."""
        return self.start_s + self.duration_s

    def _fraction(self, profile: Profile, tau: FloatArray) -> FloatArray:
        own = profile.duration_s
        if own <= 0.0 or self.duration_s <= 0.0:
            return np.ones_like(tau)
        return profile.fraction(tau * (own / self.duration_s))

    def sample(self, times_s: FloatArray) -> FloatArray:
        """Rows along the leg (held at its ends outside it)."""
        tau = np.asarray(times_s, dtype=float) - self.start_s
        s = self._fraction(self.position_profile, tau)
        p0, p1 = np.asarray(self.start.position_m), np.asarray(self.end.position_m)
        positions = p0 + s[:, None] * (p1 - p0)
        s_yaw = self._fraction(self.yaw_profile, tau)
        yaw = self.start.yaw_rad + s_yaw * (self.end.yaw_rad - self.start.yaw_rad)
        return _rows(positions, yaw)

    def end_pose(self) -> Pose:
        """The target pose."""
        return self.end


@dataclass(frozen=True)
class HoldSegment:
    """Hold ``pose`` from ``start_s`` for ``duration_s`` (inf: for ever)."""

    start_s: float
    pose: Pose
    duration_s: float = math.inf

    @property
    def end_s(self) -> float:
        """End time, s."""
        return self.start_s + self.duration_s

    def sample(self, times_s: FloatArray) -> FloatArray:
        """Constant rows."""
        n = len(times_s)
        return _rows(np.tile(self.pose.position_m, (n, 1)), np.full(n, self.pose.yaw_rad))

    def end_pose(self) -> Pose:
        """The held pose."""
        return self.pose


@dataclass(frozen=True)
class HelixSegment:
    """The analytic helix (model frame), from ``helix.start_s`` for ``helix.duration_s``."""

    helix: Helix

    @property
    def start_s(self) -> float:
        """Start time, s."""
        return self.helix.start_s

    @property
    def end_s(self) -> float:
        """End time, s."""
        return self.helix.start_s + self.helix.duration_s

    def sample(self, times_s: FloatArray) -> FloatArray:
        """Rows of the helix (held at its first / last point outside it)."""
        return self.helix.sample(np.asarray(times_s, dtype=float))

    def end_pose(self) -> Pose:
        """The helix's last point."""
        row = self.helix.sample(np.array([self.end_s]))[0]
        return Pose((float(row[0]), float(row[1]), float(row[2])), self.helix.yaw_rad)

    def start_pose(self) -> Pose:
        """The helix's first point."""
        row = self.helix.sample(np.array([self.start_s]))[0]
        return Pose((float(row[0]), float(row[1]), float(row[2])), self.helix.yaw_rad)


@dataclass(frozen=True)
class Plan:
    """Segments in time order; before the first / after the last, their end points hold."""

    segments: tuple[Segment, ...]

    def sample(self, times_s: FloatArray) -> FloatArray:
        """Rows (len x 6) at the given times, s."""
        times = np.asarray(times_s, dtype=float)
        rows = np.zeros((len(times), N_OUTPUTS))
        if not self.segments:
            return rows
        ends = np.array([segment.end_s for segment in self.segments])
        index = np.minimum(np.searchsorted(ends, times, side="left"), len(self.segments) - 1)
        for i in np.unique(index):
            mask = index == i
            rows[mask] = self.segments[int(i)].sample(times[mask])
        return rows

    def pose_at(self, t_s: float) -> Pose:
        """The reference pose at ``t_s``."""
        row = self.sample(np.array([t_s]))[0]
        return Pose((float(row[0]), float(row[1]), float(row[2])), float(row[5]))

    @property
    def end_s(self) -> float:
        """End of the last segment, s (inf if it holds for ever)."""
        return self.segments[-1].end_s if self.segments else 0.0


def chain(segments: Sequence[Segment]) -> Plan:
    """A plan from segments (zero-length ones dropped, except a lone one)."""
    kept = tuple(s for s in segments if s.end_s > s.start_s)
    return Plan(kept or tuple(segments[-1:]))
