"""Who we are on a ground-station link: AUTOPILOT_VERSION (#148), PROTOCOL_VERSION (#300),
MESSAGE_INTERVAL (#244), and the numbers a GCS asks them with.

Values only; :mod:`offboard.daemon.identity` decides what they hold and
:mod:`offboard.mavlink.codec` packs them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from offboard.mavlink.messages.peer import BROADCAST, Peer

MSG_ID_MESSAGE_INTERVAL = 244
MSG_ID_AUTOPILOT_VERSION = 148
MSG_ID_PROTOCOL_VERSION = 300

MAV_CMD_GET_MESSAGE_INTERVAL = 510
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_PROTOCOL_VERSION = 519
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520

# MAV_PROTOCOL_CAPABILITY bits (common.xml)
CAP_MISSION_FLOAT = 1
CAP_PARAM_FLOAT = 2
CAP_MISSION_INT = 4
CAP_COMMAND_INT = 8
CAP_PARAM_ENCODE_BYTEWISE = 16
CAP_FTP = 32
CAP_SET_ATTITUDE_TARGET = 64
CAP_MAVLINK2 = 8192
CAP_MISSION_FENCE = 16384
CAP_MISSION_RALLY = 32768
CAP_PARAM_ENCODE_C_CAST = 131072

FIRMWARE_VERSION_TYPE_DEV = 0
FIRMWARE_VERSION_TYPE_ALPHA = 64
FIRMWARE_VERSION_TYPE_BETA = 128
FIRMWARE_VERSION_TYPE_RC = 192
FIRMWARE_VERSION_TYPE_OFFICIAL = 255

MAVLINK_VERSION_1 = 100
"""PROTOCOL_VERSION's ``version`` numbers: MAVLink 1 is 100, MAVLink 2 is 200."""
MAVLINK_VERSION_2 = 200


@dataclass(frozen=True)
class AutopilotVersion:
    """AUTOPILOT_VERSION: capabilities, versions and the hardware uid.

    Attributes:
        capabilities: MAV_PROTOCOL_CAPABILITY bits.
        flight_sw_version: ``major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE``.
        uid: a 64-bit id of the installation, stable across runs (0: none).
        vendor_id, product_id: USB-style ids (0: none).
        target: who asked (the reply goes only there; 0/0: everybody).
    """

    capabilities: int
    flight_sw_version: int
    uid: int
    vendor_id: int = 0
    product_id: int = 0
    target: Peer = BROADCAST


@dataclass(frozen=True)
class ProtocolVersion:
    """PROTOCOL_VERSION: the MAVLink versions spoken (100 = 1.0, 200 = 2.0).

    Attributes:
        version: the version in use (200).
        min_version, max_version: the range accepted.
        target: who asked (the reply goes only there; 0/0: everybody).
    """

    version: int
    min_version: int
    max_version: int
    target: Peer = BROADCAST


@dataclass(frozen=True)
class MessageInterval:
    """MESSAGE_INTERVAL: the interval of a stream, us (-1: off, 0: not available).

    Attributes:
        message_id: the stream's message id.
        interval_us: its interval, us.
        target: who asked (the reply goes only there; 0/0: everybody).
    """

    message_id: int
    interval_us: int
    target: Peer = BROADCAST


def software_version(version: str, kind: int = FIRMWARE_VERSION_TYPE_DEV) -> int:
    """``"1.2.3"`` as AUTOPILOT_VERSION.flight_sw_version: each part's leading digits, at
    most 255 (``"0.1.0rc1"`` is 0.1.0; missing or non-numeric parts are 0)."""
    parts = [0, 0, 0]
    for i, text in enumerate(version.split(".")[:3]):
        digits = re.match(r"\d*", text)
        parts[i] = min(255, int(digits.group())) if digits and digits.group() else 0
    major, minor, patch = parts
    return major << 24 | minor << 16 | patch << 8 | (kind & 0xFF)


__all__ = [
    "AutopilotVersion",
    "MessageInterval",
    "ProtocolVersion",
    "software_version",
]
