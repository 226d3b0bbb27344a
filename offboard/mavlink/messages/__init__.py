"""The one typed MAVLink vocabulary of the project: frozen dataclasses, pure values.

Shared by the daemon, the mission service and the emulator. Nothing here imports pymavlink
or touches a socket; :mod:`offboard.mavlink.codec` is the one boundary that turns pymavlink
messages into these values (validating them) and these values into MAVLink 2 frames.

One module per idea:

* :mod:`.peer`: :class:`Peer`, the (system, component) of a sender or a target;
* :mod:`.enums`: the common-dialect numbers the project uses (message ids, MAV_CMD, ...);
* :mod:`.heartbeat`: HEARTBEAT;
* :mod:`.command`: COMMAND_LONG, COMMAND_INT, COMMAND_ACK;
* :mod:`.telemetry`: ATTITUDE, LOCAL_POSITION_NED, ESC_STATUS, SYS_STATUS, STATUSTEXT,
  DEBUG_VECT, NAMED_VALUE_FLOAT;
* :mod:`.actuator`: SET_ACTUATOR_CONTROL_TARGET;
* :mod:`.setpoint`: SET_ATTITUDE_TARGET (what PX4 and ArduPilot take);
* :mod:`.param`: the parameter microservice;
* :mod:`.identity`: AUTOPILOT_VERSION, PROTOCOL_VERSION, MESSAGE_INTERVAL (what a GCS asks);
* :mod:`.mission`: the mission microservice, named from the daemon's side (``...In`` a GCS
  sends to it, ``...Out`` it sends to a GCS);
* :mod:`.frame`: what a datagram holds besides typed messages (bad bytes, messages nobody
  types, a received frame kept for relaying).

Rule for senders: a value that names its ``source`` is sent with that (system, component)
in the frame header; values without one go out with the encoder's own ids.
"""

from __future__ import annotations

from offboard.mavlink.messages.actuator import ActuatorTarget
from offboard.mavlink.messages.command import CommandAck, CommandInt, CommandLong
from offboard.mavlink.messages.frame import BadFrame, OtherMessage, RawFrame
from offboard.mavlink.messages.heartbeat import Heartbeat
from offboard.mavlink.messages.identity import AutopilotVersion, MessageInterval, ProtocolVersion
from offboard.mavlink.messages.param import ParamRequestList, ParamRequestRead, ParamSet, ParamValue
from offboard.mavlink.messages.peer import BROADCAST, Peer
from offboard.mavlink.messages.setpoint import AttitudeTarget
from offboard.mavlink.messages.telemetry import (
    DebugVect,
    EscStatus,
    NamedValueFloat,
    StampedAttitude,
    StampedPosition,
    StatusText,
    SysStatus,
)

Message = (
    Heartbeat
    | CommandLong
    | CommandInt
    | CommandAck
    | ActuatorTarget
    | AttitudeTarget
    | ParamRequestRead
    | ParamRequestList
    | ParamSet
    | ParamValue
    | StampedAttitude
    | StampedPosition
    | EscStatus
    | SysStatus
    | StatusText
    | DebugVect
    | NamedValueFloat
    | AutopilotVersion
    | ProtocolVersion
    | MessageInterval
)
"""Every non-mission message of the vocabulary."""

__all__ = [
    "BROADCAST",
    "ActuatorTarget",
    "AttitudeTarget",
    "AutopilotVersion",
    "BadFrame",
    "CommandAck",
    "CommandInt",
    "CommandLong",
    "DebugVect",
    "EscStatus",
    "Heartbeat",
    "Message",
    "MessageInterval",
    "NamedValueFloat",
    "OtherMessage",
    "ParamRequestList",
    "ParamRequestRead",
    "ParamSet",
    "ParamValue",
    "Peer",
    "ProtocolVersion",
    "RawFrame",
    "StampedAttitude",
    "StampedPosition",
    "StatusText",
    "SysStatus",
]
