"""The parameter table: MAVLink names (at most 16 characters) for config keys.

Each :class:`ParamSpec` maps one name to one config key (``section.field``; for a tuple field,
the elements it sets together). Its range is the schema's own ``bounds(...)`` metadata on that
field (:func:`offboard.config.declare.field_bounds`), never restated here; the section's
cross-field rules (M <= N, cruise <= max speed, min < max altitude) are checked by building
the section again.

On the wire every parameter is MAV_PARAM_TYPE_REAL32 (integers are whole float32 values,
exact up to 2**24): the daemon answers for the vehicle's component too, and a client picks
bytewise (PX4) or C-cast (ArduPilot) integer decoding from that vehicle's autopilot, so an
INT32 would be misread behind one of them; a float is read the same by every client.

How a change takes effect (:class:`Apply`):

* ``live``: in force at once (the session and safety monitor read it on their next use);
* ``controller``: new MPC matrices, built off the tick path and swapped in between ticks
  while the daemon is not commanding (:mod:`offboard.daemon.rebuild`);
* ``restart``: kept and in force from the next start (the mission service and its geofence
  are built once, at start).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from functools import cache
from typing import Any, get_type_hints

from offboard.config.declare import Bounds, field_bounds
from offboard.config.schema import Config

PARAM_NAME_CHARS = 16
"""Longest MAVLink parameter name (param_id is char[16], not NUL-terminated when full)."""


class Apply(str, enum.Enum):
    """When a change is in force."""

    LIVE = "live"
    CONTROLLER = "controller"
    RESTART = "restart"


@dataclass(frozen=True)
class ParamSpec:
    """One parameter.

    Attributes:
        name: the MAVLink name (at most 16 characters).
        key: the config key, ``section.field``.
        integer: the value must be a whole number (an ``int`` field).
        in_flight: may be changed while the vehicle is armed or commanded.
        apply: when a change is in force.
        description: one line for the README and ground stations.
        elements: for a tuple field, the elements set (all to the value; read from the first).
    """

    name: str
    key: str
    integer: bool
    in_flight: bool
    apply: Apply
    description: str
    elements: tuple[int, ...] = ()

    @property
    def section(self) -> str:
        """The config section (``mpc``)."""
        return self.key.split(".", 1)[0]

    @property
    def field(self) -> str:
        """The field within the section (``prediction_horizon``)."""
        return self.key.split(".", 1)[1]

    @property
    def bounds(self) -> Bounds:
        """The schema's range of the field (raises KeyError if it declares none)."""
        return _bounds(self.section, self.field)

    @property
    def unit(self) -> str:
        """The field's unit as the schema declares it (``""``: a pure number)."""
        return self.bounds.unit


@cache
def _bounds(section: str, name: str) -> Bounds:
    cls: Any = get_type_hints(Config)[section]
    found = field_bounds(cls, name)
    if found is None:
        raise KeyError(f"{section}.{name} declares no bounds")
    return found


_L, _C, _R = Apply.LIVE, Apply.CONTROLLER, Apply.RESTART

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("MPC_N", "mpc.prediction_horizon", True, False, _C, "MPC prediction horizon N"),
    ParamSpec("MPC_M", "mpc.control_horizon", True, False, _C, "MPC control horizon M (<= N)"),
    ParamSpec(
        "MPC_RHO", "mpc.input_weights", False, False, _C, "MPC input weight rho (all four)",
        (0, 1, 2, 3),
    ),
    ParamSpec("MPC_MU_XY", "mpc.output_weights", False, False, _C, "MPC weight on x, y", (0, 1)),
    ParamSpec("MPC_MU_Z", "mpc.output_weights", False, False, _C, "MPC weight on z", (2,)),
    ParamSpec("MPC_MU_YAW", "mpc.output_weights", False, False, _C, "MPC weight on yaw", (5,)),
    ParamSpec("MPC_DELAY_S", "mpc.actuator_delay_s", False, False, _C, "Actuator delay estimate"),
    ParamSpec("SES_TKOFF_ALT", "session.takeoff_altitude_m", False, True, _L, "Takeoff height"),
    ParamSpec("SES_CLIMB_MS", "session.climb_speed_m_s", False, True, _L, "Takeoff climb speed"),
    ParamSpec("SES_DESC_MS", "session.descent_speed_m_s", False, True, _L, "Landing descent speed"),
    ParamSpec("SES_LAND_MS", "session.land_speed_m_s", False, True, _L, "Final landing speed"),
    ParamSpec(
        "SES_DISARM_LND", "session.disarm_landed_s", False, True, _L, "Disarm after touchdown"
    ),
    ParamSpec("SES_ARM_TILT", "session.arm_max_tilt_deg", False, True, _L, "Largest tilt to arm"),
    ParamSpec("SAF_MAX_TILT", "safety.max_tilt_deg", False, False, _L, "Tilt envelope"),
    ParamSpec("SAF_MAX_ALT", "safety.max_altitude_m", False, False, _R, "Altitude ceiling"),
    ParamSpec("SAF_MIN_ALT", "safety.min_altitude_m", False, False, _R, "Altitude floor"),
    ParamSpec("SAF_FENCE_R", "safety.geofence_radius_m", False, False, _R, "Geofence radius"),
    ParamSpec(
        "LNK_HB_TIMEOUT", "link.heartbeat_timeout_s", False, False, _L, "Vehicle heartbeat timeout"
    ),
    ParamSpec("MIS_CRUISE_MS", "mission.cruise_speed_m_s", False, False, _R, "Mission speed"),
    ParamSpec(
        "MIS_ACCEL_H", "mission.horizontal_accel_m_s2", False, False, _R, "Mission horizontal accel"
    ),
)  # fmt: skip
"""The daemon's parameters, in index order (PARAM_VALUE ``param_index``)."""

BY_NAME: dict[str, ParamSpec] = {spec.name: spec for spec in PARAMS}


def index_of(name: str) -> int:
    """The index of parameter ``name`` (raises KeyError for an unknown one)."""
    return PARAMS.index(BY_NAME[name])


__all__ = ["BY_NAME", "PARAMS", "PARAM_NAME_CHARS", "Apply", "ParamSpec", "index_of"]
