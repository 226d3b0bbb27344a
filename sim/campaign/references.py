"""The references of a campaign: the step, the helix, and a mission file as a timed plan.

A mission file (our YAML or QGC WPL 110, MAVLink local NED) becomes a time-parameterised
:class:`offboard.core.mission.trajectory.Plan` flown open loop from a hover at
``altitude_m`` over the origin: one smooth leg to each waypoint within the config's mission
motion limits, then that waypoint's hold; after the last one the plan holds. Only waypoints
(absolute or relative) are supported in campaigns; any other item is refused by name.
"""

from __future__ import annotations

import math

from offboard.config import Config
from offboard.core.mission.items import PositionNED, SpeedLimits, Waypoint, decode_item
from offboard.core.mission.service import motion_limits
from offboard.core.mission.trajectory import HoldSegment, Leg, Pose, Segment, chain
from offboard.core.reference import Helix, Reference, Step, Steps
from offboard.errors import ConfigError, MissionError
from offboard.mission.files import MissionFileError, load_items
from sim.campaign.spec import STEP_AXES, ReferenceSpec

Position = tuple[float, float, float]


def mission_plan(path: str, start_m: Position, config: Config) -> Reference:
    """The plan of the waypoints of the mission file ``path`` from a hover at ``start_m``
    (model frame NWU, m).

    Raises:
        ConfigError: the file is invalid or holds an item other than a waypoint.
    """
    m = config.mission
    limits = motion_limits(config)
    speeds = SpeedLimits(m.max_speed_m_s, m.max_vertical_speed_m_s)
    try:
        items = [decode_item(raw, speeds) for raw in load_items(path)]
    except (MissionFileError, MissionError) as err:
        raise ConfigError(f"mission file: {err}", path=path) from err
    pose = Pose(start_m, 0.0)
    t = 0.0
    segments: list[Segment] = [HoldSegment(0.0, pose, 0.0)]
    for item in items:
        if not isinstance(item, Waypoint):
            raise ConfigError(
                f"item {item.seq} ({type(item).__name__}): campaigns fly waypoints only", path=path
            )
        target = _model_position(item.position, pose.position_m)
        yaw = pose.yaw_rad if item.yaw_deg is None else -math.radians(item.yaw_deg)
        leg = Leg.between(t, pose, Pose(target, yaw), limits)
        segments.append(leg)
        t = leg.end_s
        pose = leg.end_pose()
        segments.append(HoldSegment(t, pose, item.hold_s))
        t += item.hold_s
    segments.append(HoldSegment(t, pose))
    return chain(segments)


def _model_position(p: PositionNED, previous_m: Position) -> Position:
    """A NED waypoint (absolute, or relative to the previous one) in the model frame."""
    x, y, z = p.north_m, -p.east_m, -p.down_m
    if p.relative:
        return (previous_m[0] + x, previous_m[1] + y, previous_m[2] + z)
    return (x, y, z)


def build_reference(ref: ReferenceSpec, config: Config) -> tuple[Reference, Position]:
    """The reference object and the position it starts at (model frame NWU, m)."""
    if ref.kind == "step":
        start = (0.0, 0.0, ref.altitude_m)
        axis = STEP_AXES[ref.axis]
        step = Step(ref.at_s, axis, start[axis] + ref.size_m)
        return Steps(start, (step,)), start
    if ref.kind == "helix":
        helix = Helix(ref.radius_m, ref.omega_rad_s, ref.climb_rate_m_s)
        return helix, (ref.radius_m, 0.0, 0.0)
    start = (0.0, 0.0, ref.altitude_m)
    return mission_plan(ref.mission_file, start, config), start


__all__ = ["build_reference", "mission_plan"]
