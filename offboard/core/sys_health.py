"""The daemon's SYS_STATUS: which of its parts are present, enabled and healthy.

MAV_SYS_STATUS_SENSOR bits and what they mean here (the daemon's own view; the vehicle's
SYS_STATUS is relayed from its component as it is), as present / enabled / healthy:

* 3D_GYRO, 3D_ACCEL (1, 2), the vehicle's state stream: present and enabled once a state
  (ATTITUDE + LOCAL_POSITION_NED) came; healthy while it is fresh.
* ANGULAR_RATE_CONTROL, ATTITUDE_STABILIZATION, YAW_POSITION, Z_ALTITUDE_CONTROL,
  XY_POSITION_CONTROL (1024 .. 16384), the controller: always present; enabled in a flying
  session state; healthy while it commands on the ladder's upper rungs (optimal, relaxed, or
  direct: PID / backstepping), not shifted or fallback.
* MOTOR_OUTPUTS (32768), the command stream to the vehicle: present once a vehicle was heard;
  enabled while it is armed; healthy while its HEARTBEAT is fresh
  (``link.heartbeat_timeout_s``).
* PREARM_CHECK (268435456): present and enabled; healthy unless disconnected, crashed,
  handed over or in the vehicle's failsafe.
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.core.control.base import ControlStatus
from offboard.core.session.modes import SessionState
from offboard.core.session.transitions import COMMANDING

SENSOR_3D_GYRO = 1
SENSOR_3D_ACCEL = 2
SENSOR_ANGULAR_RATE_CONTROL = 1024
SENSOR_ATTITUDE_STABILIZATION = 2048
SENSOR_YAW_POSITION = 4096
SENSOR_Z_ALTITUDE_CONTROL = 8192
SENSOR_XY_POSITION_CONTROL = 16384
SENSOR_MOTOR_OUTPUTS = 32768
SENSOR_PREARM_CHECK = 268435456

STATE_BITS = SENSOR_3D_GYRO | SENSOR_3D_ACCEL
CONTROL_BITS = (
    SENSOR_ANGULAR_RATE_CONTROL
    | SENSOR_ATTITUDE_STABILIZATION
    | SENSOR_YAW_POSITION
    | SENSOR_Z_ALTITUDE_CONTROL
    | SENSOR_XY_POSITION_CONTROL
)
HEALTHY_RUNGS = frozenset({ControlStatus.OPTIMAL, ControlStatus.RELAXED, ControlStatus.DIRECT})
"""Ladder rungs that count as a healthy controller."""
_NOT_READY = frozenset(
    {
        SessionState.DISCONNECTED,
        SessionState.CRASHED,
        SessionState.VEHICLE_FAILSAFE,
        SessionState.HANDOVER,
    }
)


@dataclass(frozen=True)
class HealthInputs:
    """What the health bits are made of.

    Attributes:
        session: the session state.
        armed: the vehicle is armed.
        state_seen: a complete state has come from the vehicle.
        state_fresh: the latest state is younger than the staleness bound.
        vehicle_seen: a vehicle HEARTBEAT has come.
        heartbeat_fresh: the vehicle's HEARTBEAT is younger than its timeout.
        commanding: the last tick sent the controller's command.
        rung: the ladder rung of the last commanded tick.
    """

    session: SessionState
    armed: bool
    state_seen: bool
    state_fresh: bool
    vehicle_seen: bool
    heartbeat_fresh: bool
    commanding: bool
    rung: ControlStatus


def health_bits(inputs: HealthInputs) -> tuple[int, int, int]:
    """(present, enabled, healthy) MAV_SYS_STATUS_SENSOR bit sets (the module docstring)."""
    present = CONTROL_BITS | SENSOR_PREARM_CHECK
    enabled = SENSOR_PREARM_CHECK
    healthy = 0
    if inputs.state_seen:
        present |= STATE_BITS
        enabled |= STATE_BITS
        if inputs.state_fresh:
            healthy |= STATE_BITS
    if inputs.session in COMMANDING:
        enabled |= CONTROL_BITS
        if inputs.commanding and inputs.rung in HEALTHY_RUNGS:
            healthy |= CONTROL_BITS
    if inputs.vehicle_seen:
        present |= SENSOR_MOTOR_OUTPUTS
        if inputs.armed:
            enabled |= SENSOR_MOTOR_OUTPUTS
        if inputs.heartbeat_fresh:
            healthy |= SENSOR_MOTOR_OUTPUTS
    if inputs.session not in _NOT_READY:
        healthy |= SENSOR_PREARM_CHECK
    return present, enabled, healthy


__all__ = ["CONTROL_BITS", "HEALTHY_RUNGS", "STATE_BITS", "HealthInputs", "health_bits"]
