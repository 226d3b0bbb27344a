"""Typed MAVLink messages of the emulator: what the vehicle core consumes and produces.

The socket shell decodes datagrams into the ``Inbound`` values once, at the boundary
(:mod:`sim.mavcodec`), and encodes the ``Outbound`` values on the way out; the vehicle core
(:mod:`sim.vehicle`) never calls pymavlink (it is imported, with
:mod:`offboard.mavlink.link`, for the shared value types below).

The telemetry the vehicle sends and the daemon decodes is one value on both ends:
:class:`~offboard.mavlink.link.StampedAttitude`, :class:`~offboard.mavlink.link.StampedPosition` and
:class:`~offboard.mavlink.link.StatusText` come from :mod:`offboard.mavlink.link` (``Attitude`` and
``LocalPosition`` are the emulator's older names for the first two). The emulator's
:class:`Heartbeat` and :class:`CommandAck` stay its own: they carry what the vehicle decides
(the sender's ids, type and autopilot are the encoder's; an ACK names its requester), while
the daemon's record what a decoded message said (sender, type, autopilot; no requester).
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.mavlink.link import StampedAttitude as StampedAttitude
from offboard.mavlink.link import StampedPosition as StampedPosition
from offboard.mavlink.link import StatusText as StatusText

# Message ids (common dialect) the emulator knows.
MSG_HEARTBEAT = 0
MSG_SYS_STATUS = 1
MSG_ATTITUDE = 30
MSG_LOCAL_POSITION_NED = 32
MSG_ESC_STATUS = 291


@dataclass(frozen=True)
class Source:
    """Sender of an inbound message (MAVLink header ids)."""

    system_id: int
    component_id: int


@dataclass(frozen=True)
class CommandLong:
    """COMMAND_LONG (#76): ``command`` with ``params`` 1..7 for a target."""

    source: Source
    target_system: int
    target_component: int
    command: int
    params: tuple[float, float, float, float, float, float, float]


@dataclass(frozen=True)
class ActuatorTarget:
    """SET_ACTUATOR_CONTROL_TARGET (#139) as received (not yet validated)."""

    source: Source
    target_system: int
    target_component: int
    time_usec: int
    group_mlx: int
    controls: tuple[float, ...]


@dataclass(frozen=True)
class PeerHeartbeat:
    """A HEARTBEAT from a peer."""

    source: Source
    mav_type: int


@dataclass(frozen=True)
class BadFrame:
    """Bytes that did not decode to a message (bad prefix, CRC, length, unknown id)."""

    reason: str


@dataclass(frozen=True)
class OtherMessage:
    """A valid message the emulator does not act on."""

    source: Source
    message_id: int


Inbound = CommandLong | ActuatorTarget | PeerHeartbeat | BadFrame | OtherMessage


@dataclass(frozen=True)
class Heartbeat:
    """HEARTBEAT (#0) content: MAV_MODE_FLAG bits, custom mode, MAV_STATE."""

    base_mode: int
    custom_mode: int
    system_status: int


@dataclass(frozen=True)
class EscStatus:
    """ESC_STATUS (#291): rotor speeds of motors 1..4 in RPM at ``time_usec`` (sim time)."""

    time_usec: int
    rpm: tuple[int, int, int, int]


@dataclass(frozen=True)
class SysStatus:
    """SYS_STATUS (#1): the emulator's counters ride in the error fields.

    Attributes:
        errors_comm: bad frames received.
        errors_count1: motor commands refused as invalid (non-finite, out of range, group).
        errors_count2: motor commands refused while disarmed or in failsafe.
        errors_count3: messages ignored as not addressed to the vehicle, or stale.
        errors_count4: lockstep steps advanced without a matching command.
    """

    errors_comm: int
    errors_count1: int
    errors_count2: int
    errors_count3: int
    errors_count4: int


@dataclass(frozen=True)
class CommandAck:
    """COMMAND_ACK (#77) for ``command`` with a MAV_RESULT, addressed to the requester."""

    command: int
    result: int
    target_system: int
    target_component: int


Attitude = StampedAttitude
"""ATTITUDE (#30) at ``time_boot_ms`` (sim time, ms): the daemon's type, the older name."""
LocalPosition = StampedPosition
"""LOCAL_POSITION_NED (#32) at ``time_boot_ms`` (sim time, ms): the daemon's type, older name."""

Outbound = (
    Heartbeat | StampedAttitude | StampedPosition | EscStatus | SysStatus | CommandAck | StatusText
)


# MAVLink enum values used by the emulator (fixed by the common dialect).
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
ARM_FORCE_MAGIC = 21196.0
"""param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces a disarm in flight."""

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3

MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_SAFETY_ARMED = 128

MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6
