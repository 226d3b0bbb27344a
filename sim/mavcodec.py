"""MAVLink 2 (common dialect) encoding and decoding for the emulator: the pymavlink boundary.

Each UDP datagram is parsed on its own (a MAVLink frame never spans datagrams), with a fresh
robust parser, so a truncated frame cannot corrupt the next datagram. Every frame becomes an
:data:`sim.messages.Inbound` value; nothing here raises on bad input.

ESC_STATUS (#291) is in upstream MAVLink's common.xml but not in the common dialect that the
installed pymavlink generates, so it is packed here by hand (CRC extra 10, computed from its
field list as MAVLink's generator does) and :func:`decode_esc_status` reads it back from the
``MAVLink_unknown`` frame pymavlink yields for it.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink2

from sim.messages import (
    MSG_ESC_STATUS,
    ActuatorTarget,
    BadFrame,
    CommandAck,
    CommandLong,
    EscStatus,
    Heartbeat,
    Inbound,
    OtherMessage,
    Outbound,
    PeerHeartbeat,
    Source,
    StampedAttitude,
    StampedPosition,
    StatusText,
    SysStatus,
)

ESC_STATUS_CRC_EXTRA = 10
_ESC_STATUS_PAYLOAD = struct.Struct("<Q4i4f4fB")
_V2_HEADER = struct.Struct("<BBBBBBBHB")
STATUSTEXT_MAX_CHARS = 50


def _parser() -> mavlink2.MAVLink:
    """A fresh MAVLink 2 parser that reports bad data instead of raising."""
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    return parser


def decode_datagram(data: bytes) -> list[Inbound]:
    """All messages in one datagram, as typed values (bad bytes become :class:`BadFrame`)."""
    parser = _parser()
    frames = parser.parse_buffer(data) or []
    out: list[Inbound] = [_typed(frame) for frame in frames]
    if parser.buf_len() > 0:
        out.append(BadFrame(f"truncated frame ({parser.buf_len()} bytes left)"))
    return out


def _typed(msg: mavlink2.MAVLink_message) -> Inbound:
    """One decoded pymavlink message as an ``Inbound`` value."""
    if isinstance(msg, mavlink2.MAVLink_bad_data):
        return BadFrame(str(msg.reason))
    if isinstance(msg, mavlink2.MAVLink_unknown):
        return BadFrame(f"unknown message id {msg.get_msgId()}")
    source = Source(int(msg.get_srcSystem()), int(msg.get_srcComponent()))
    if isinstance(msg, mavlink2.MAVLink_command_long_message):
        params = (
            float(msg.param1),
            float(msg.param2),
            float(msg.param3),
            float(msg.param4),
            float(msg.param5),
            float(msg.param6),
            float(msg.param7),
        )
        return CommandLong(
            source=source,
            target_system=int(msg.target_system),
            target_component=int(msg.target_component),
            command=int(msg.command),
            params=params,
        )
    if isinstance(msg, mavlink2.MAVLink_set_actuator_control_target_message):
        return ActuatorTarget(
            source=source,
            target_system=int(msg.target_system),
            target_component=int(msg.target_component),
            time_usec=int(msg.time_usec),
            group_mlx=int(msg.group_mlx),
            controls=tuple(float(v) for v in msg.controls),
        )
    if isinstance(msg, mavlink2.MAVLink_heartbeat_message):
        return PeerHeartbeat(source=source, mav_type=int(msg.type))
    return OtherMessage(source=source, message_id=int(msg.get_msgId()))


class Encoder:
    """Packs ``Outbound`` values into MAVLink 2 frames from one (system, component).

    Args:
        system_id, component_id: the sender's ids (set explicitly; pymavlink's 255/0 never).
    """

    def __init__(self, system_id: int, component_id: int):
        self._mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.system_id = system_id
        self.component_id = component_id

    def encode(self, message: Outbound) -> bytes:
        """One frame for ``message`` (the sequence number advances)."""
        if isinstance(message, EscStatus):
            frame = self._esc_status(message)
        else:
            frame = bytes(self._pymavlink(message).pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        return frame

    def _pymavlink(self, message: Outbound) -> mavlink2.MAVLink_message:
        mav = self._mav
        if isinstance(message, Heartbeat):
            return mav.heartbeat_encode(
                mavlink2.MAV_TYPE_QUADROTOR,
                mavlink2.MAV_AUTOPILOT_GENERIC,
                message.base_mode,
                message.custom_mode,
                message.system_status,
            )
        if isinstance(message, StampedAttitude):
            a = message.attitude
            return mav.attitude_encode(
                message.time_boot_ms,
                a.roll_rad,
                a.pitch_rad,
                a.yaw_rad,
                a.rollspeed_rad_s,
                a.pitchspeed_rad_s,
                a.yawspeed_rad_s,
            )
        if isinstance(message, StampedPosition):
            p = message.position
            return mav.local_position_ned_encode(
                message.time_boot_ms, p.x_m, p.y_m, p.z_m, p.vx_m_s, p.vy_m_s, p.vz_m_s
            )
        if isinstance(message, SysStatus):
            return mav.sys_status_encode(
                0,
                0,
                0,
                0,
                16000,
                -1,
                -1,
                0,
                min(message.errors_comm, 65535),
                min(message.errors_count1, 65535),
                min(message.errors_count2, 65535),
                min(message.errors_count3, 65535),
                min(message.errors_count4, 65535),
            )
        if isinstance(message, CommandAck):
            return mav.command_ack_encode(
                message.command,
                message.result,
                0,
                0,
                message.target_system,
                message.target_component,
            )
        if isinstance(message, StatusText):
            text = message.text.encode("ascii", errors="replace")[:STATUSTEXT_MAX_CHARS]
            return mav.statustext_encode(message.severity, text)
        raise TypeError(f"not a pymavlink-encoded message: {message!r}")

    def _esc_status(self, message: EscStatus) -> bytes:
        """ESC_STATUS packed by hand (MAVLink 2, trailing zero bytes truncated)."""
        payload = (
            _ESC_STATUS_PAYLOAD.pack(
                message.time_usec, *message.rpm, *([0.0] * 4), *([0.0] * 4), 0
            ).rstrip(b"\x00")
            or b"\x00"
        )
        header = _V2_HEADER.pack(
            mavlink2.PROTOCOL_MARKER_V2,
            len(payload),
            0,
            0,
            self._mav.seq,
            self.system_id,
            self.component_id,
            MSG_ESC_STATUS & 0xFFFF,
            MSG_ESC_STATUS >> 16,
        )
        crc = mavlink2.x25crc(header[1:] + payload)
        crc.accumulate(bytes([ESC_STATUS_CRC_EXTRA]))
        return header + payload + struct.pack("<H", crc.crc)


def decode_esc_status(frame: bytes) -> EscStatus | None:
    """ESC_STATUS from a whole MAVLink 2 frame (e.g. ``MAVLink_unknown.get_msgbuf()``).

    Returns ``None`` if the frame is not a valid, unsigned ESC_STATUS.
    """
    if len(frame) < _V2_HEADER.size + 2 or frame[0] != mavlink2.PROTOCOL_MARKER_V2:
        return None
    _, length, incompat, _, _, _, _, low, high = _V2_HEADER.unpack(frame[: _V2_HEADER.size])
    if (low | high << 16) != MSG_ESC_STATUS or incompat != 0:
        return None
    if len(frame) != _V2_HEADER.size + length + 2:
        return None
    payload = frame[_V2_HEADER.size : _V2_HEADER.size + length]
    crc = mavlink2.x25crc(frame[1 : _V2_HEADER.size] + payload)
    crc.accumulate(bytes([ESC_STATUS_CRC_EXTRA]))
    if struct.unpack("<H", frame[-2:])[0] != crc.crc:
        return None
    padded = payload[: _ESC_STATUS_PAYLOAD.size].ljust(_ESC_STATUS_PAYLOAD.size, b"\x00")
    fields = _ESC_STATUS_PAYLOAD.unpack(padded)
    return EscStatus(time_usec=int(fields[0]), rpm=(fields[1], fields[2], fields[3], fields[4]))


__all__ = ["Encoder", "decode_datagram", "decode_esc_status"]
