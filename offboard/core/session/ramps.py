"""The references the session flies by itself: takeoff, hold and landing, pure (model frame).

Each is a :class:`~offboard.core.mission.trajectory.Plan` of smooth rest-to-rest legs
(raised-cosine acceleration: continuous position, velocity and acceleration) that starts at
the pose it is given, so no reference change the session makes is a step:

* takeoff: straight up from the ground pose to the takeoff height within the climb limits;
* hold: braking from the vehicle's position and velocity at the horizontal acceleration
  limit to a stop (continuous in position and velocity: a hold at speed does not yank it
  back), then holding there;
* landing: braking the same way, then down to ``land_slow_height_m`` at the descent speed,
  then at the landing speed on to ``LAND_BELOW_GROUND_M`` under the ground, so that the
  controller keeps pressing down (its thrust falls, which is how touchdown is recognised)
  until it is detected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offboard.config.schema import SessionConfig
from offboard.core.mission.trajectory import (
    HoldSegment,
    Leg,
    MotionLimits,
    Plan,
    Pose,
    Segment,
    chain,
)
from offboard.core.model import N_OUTPUTS, PSI, XD, YD, ZD, FloatArray, X, Y, Z

LAND_BELOW_GROUND_M = 0.5
"""The landing reference ends this far below the ground, m."""
RAMP_SPEED_FRACTION = 0.8
"""The takeoff ramp climbs at this fraction of ``climb_speed_m_s``: the vehicle lags the ramp
and then catches up a little faster than it (about 8 % at the flight tuning; with 3 m/s of
wind, 1 m/s gusts and sensor noise the measured climb rate peaked 18 % above the ramp's), and
the limit is on the vehicle's climb rate, not the reference's."""


def pose_of(state: FloatArray) -> Pose:
    """Position and yaw of a model-frame state."""
    return Pose((float(state[X]), float(state[Y]), float(state[Z])), float(state[PSI]))


def _vertical_limits(speed_m_s: float, accel_m_s2: float, yaw_rate_rad_s: float) -> MotionLimits:
    return MotionLimits(
        horizontal_speed_m_s=speed_m_s,
        climb_speed_m_s=speed_m_s,
        descent_speed_m_s=speed_m_s,
        horizontal_accel_m_s2=accel_m_s2,
        vertical_accel_m_s2=accel_m_s2,
        yaw_rate_rad_s=yaw_rate_rad_s,
    )


def takeoff_plan(config: SessionConfig, t_s: float, start: Pose, target_z_m: float) -> Plan:
    """Straight up from ``start`` to model-frame height ``target_z_m`` (m), then hold there.

    Args:
        config: climb speed and acceleration limits.
        t_s: start time of the climb (session clock), s.
        start: the pose on the ground.
        target_z_m: model-frame z to climb to, m.
    """
    x, y, _ = start.position_m
    end = Pose((x, y, target_z_m), start.yaw_rad)
    speed = config.climb_speed_m_s * RAMP_SPEED_FRACTION
    limits = _vertical_limits(speed, config.climb_accel_m_s2, math.radians(30))
    leg = Leg.between(t_s, start, end, limits)
    return chain((leg, HoldSegment(leg.end_s, end)))


@dataclass(frozen=True)
class BrakeSegment:
    """From ``start`` at ``velocity_m_s`` (model frame), decelerate at ``accel_m_s2`` along
    the velocity to a stop, then hold: continuous in position and velocity."""

    start_s: float
    start: Pose
    velocity_m_s: tuple[float, float, float]
    accel_m_s2: float

    @property
    def speed_m_s(self) -> float:
        """Initial speed, m/s."""
        return float(np.linalg.norm(self.velocity_m_s))

    @property
    def end_s(self) -> float:
        """When it stops, s."""
        speed = self.speed_m_s
        return self.start_s + (speed / self.accel_m_s2 if speed > 0.0 else 0.0)

    def sample(self, times_s: FloatArray) -> FloatArray:
        """Rows (len x 6) at ``times_s``: braking, then at rest."""
        tau = np.clip(
            np.asarray(times_s, dtype=float) - self.start_s, 0.0, self.end_s - self.start_s
        )
        v0 = np.asarray(self.velocity_m_s, dtype=float)
        speed = self.speed_m_s
        unit = v0 / speed if speed > 0.0 else np.zeros(3)
        travelled = speed * tau - 0.5 * self.accel_m_s2 * tau**2
        rows = np.zeros((len(tau), N_OUTPUTS))
        rows[:, 0:3] = np.asarray(self.start.position_m) + travelled[:, None] * unit
        rows[:, 5] = self.start.yaw_rad
        return rows

    def end_pose(self) -> Pose:
        """Where it stops."""
        row = self.sample(np.array([self.end_s]))[0]
        return Pose((float(row[0]), float(row[1]), float(row[2])), self.start.yaw_rad)


def brake(t_s: float, state: FloatArray, accel_m_s2: float) -> BrakeSegment:
    """The braking segment of ``state`` (its position, yaw and velocity) from ``t_s``."""
    velocity = (float(state[XD]), float(state[YD]), float(state[ZD]))
    return BrakeSegment(t_s, pose_of(state), velocity, accel_m_s2)


def hold_plan(t_s: float, state: FloatArray, brake_accel_m_s2: float) -> Plan:
    """Brake from the vehicle's velocity at ``brake_accel_m_s2`` and hold where it stops.

    Args:
        t_s: start time, s.
        state: model-frame state now.
        brake_accel_m_s2: deceleration, m/s^2.
    """
    braking = brake(t_s, state, brake_accel_m_s2)
    return chain((braking, HoldSegment(braking.end_s, braking.end_pose())))


def landing_plan(
    config: SessionConfig, t_s: float, state: FloatArray, ground_z_m: float, brake_m_s2: float
) -> Plan:
    """Brake to a stop, then down to below the ground at ``ground_z_m`` (model-frame z, m).

    Args:
        config: descent and landing speeds, the slow-down height, the acceleration limit.
        t_s: start time, s.
        state: the vehicle's model-frame state now.
        ground_z_m: model-frame z of the ground, m.
        brake_m_s2: deceleration of the braking, m/s^2.
    """
    braking = brake(t_s, state, brake_m_s2)
    start = braking.end_pose()
    x, y, z = start.position_m
    yaw = start.yaw_rad
    slow_z = ground_z_m + config.land_slow_height_m
    bottom = Pose((x, y, ground_z_m - LAND_BELOW_GROUND_M), yaw)
    yaw_rate = math.radians(30)
    segments: list[Segment] = [braking]
    begin_s, here = braking.end_s, start
    if z > slow_z:
        fast = _vertical_limits(config.descent_speed_m_s, config.descent_accel_m_s2, yaw_rate)
        leg = Leg.between(begin_s, here, Pose((x, y, slow_z), yaw), fast)
        segments.append(leg)
        begin_s, here = leg.end_s, leg.end
    slow = _vertical_limits(config.land_speed_m_s, config.descent_accel_m_s2, yaw_rate)
    last = Leg.between(begin_s, here, bottom, slow)
    segments.append(last)
    return chain((*segments, HoldSegment(last.end_s, bottom)))


__all__ = [
    "LAND_BELOW_GROUND_M",
    "RAMP_SPEED_FRACTION",
    "BrakeSegment",
    "brake",
    "hold_plan",
    "landing_plan",
    "pose_of",
    "takeoff_plan",
]
