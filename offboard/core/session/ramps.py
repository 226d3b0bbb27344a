"""The references the session flies by itself: takeoff, hold and landing, pure (model frame).

Each is a :class:`~offboard.core.mission.trajectory.Plan` of smooth rest-to-rest legs
(raised-cosine acceleration: continuous position, velocity and acceleration) that starts at
the pose it is given, so no reference change the session makes is a step:

* takeoff: straight up from the ground pose to the takeoff height within the climb limits;
* hold: at the point where the vehicle stops if it brakes at the horizontal acceleration
  limit from its current velocity (so a hold at speed does not yank it back);
* landing: down to ``land_slow_height_m`` at the descent speed, then at the landing speed
  on to ``LAND_BELOW_GROUND_M`` under the ground, so that the controller keeps pressing
  down (its thrust falls, which is how touchdown is recognised) until it is detected.
"""

from __future__ import annotations

import math

import numpy as np

from offboard.config.schema import SessionConfig
from offboard.core.mission.trajectory import HoldSegment, Leg, MotionLimits, Plan, Pose, chain
from offboard.core.model import PSI, XD, YD, ZD, FloatArray, X, Y, Z

LAND_BELOW_GROUND_M = 0.5
"""The landing reference ends this far below the ground, m."""
RAMP_SPEED_FRACTION = 0.85
"""The takeoff ramp climbs at this fraction of ``climb_speed_m_s``: the vehicle lags the ramp
and then catches up a little faster than it (about 8 % at the flight tuning), and the limit is
on the vehicle's climb rate, not the reference's."""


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


def hold_plan(t_s: float, state: FloatArray, brake_accel_m_s2: float) -> Plan:
    """Hold where the vehicle stops braking at ``brake_accel_m_s2`` from its velocity.

    Args:
        t_s: start time, s.
        state: model-frame state now.
        brake_accel_m_s2: horizontal (and vertical) deceleration assumed, m/s^2.
    """
    pose = pose_of(state)
    velocity = np.array([float(state[XD]), float(state[YD]), float(state[ZD])])
    speed = float(np.linalg.norm(velocity))
    stop = np.asarray(pose.position_m, dtype=float)
    if speed > 0.0 and brake_accel_m_s2 > 0.0:
        stop = stop + velocity * (speed / (2.0 * brake_accel_m_s2))
    point = Pose((float(stop[0]), float(stop[1]), float(stop[2])), pose.yaw_rad)
    return Plan((HoldSegment(t_s, point),))


def landing_plan(config: SessionConfig, t_s: float, start: Pose, ground_z_m: float) -> Plan:
    """Down from ``start`` to below the ground at ``ground_z_m`` (model-frame z, m).

    Args:
        config: descent and landing speeds, the slow-down height, the acceleration limit.
        t_s: start time, s.
        start: the pose to descend from (the reference or the vehicle now).
        ground_z_m: model-frame z of the ground, m.
    """
    x, y, z = start.position_m
    yaw = start.yaw_rad
    slow_z = ground_z_m + config.land_slow_height_m
    bottom = Pose((x, y, ground_z_m - LAND_BELOW_GROUND_M), yaw)
    yaw_rate = math.radians(30)
    segments = []
    begin_s, here = t_s, start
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
    "hold_plan",
    "landing_plan",
    "pose_of",
    "takeoff_plan",
]
