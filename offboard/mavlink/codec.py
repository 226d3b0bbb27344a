"""The one pymavlink boundary: pymavlink messages <-> :mod:`offboard.mavlink.messages` values.

Decoding validates once, here: a message of a typed kind with a non-finite or out-of-range
field raises :class:`~offboard.errors.MessageError` and is never handed on. Encoding builds
MAVLink 2 frames of the common dialect; the header's sender is the value's ``source`` (or the
one the caller names), else the encoder's own ids, set explicitly (pymavlink's 255/0 never).

A UDP datagram carries whole frames, so no parser state may outlive a datagram: a truncated
frame is reported, never completed by the next datagram. :class:`DatagramParser` keeps one
robust parser while datagrams parse cleanly and replaces it with a fresh one after any
datagram that left bytes behind or held bad data (public pymavlink only: no parser internals
are reset). :func:`parse_datagram` uses a fresh parser every time (about 2 us more per
datagram: fine for the emulator, not on the daemon's latency path).

A byte stream (TCP, a serial line) is the opposite: frames are cut anywhere, so
:class:`StreamParser` keeps the bytes of an incomplete frame until the rest arrives, and finds
its way back to the next frame after garbage or a truncated frame.

Three kinds of frame are built by hand, with pymavlink's public CRC (:func:`_frame_v2`):

* ESC_STATUS (#291) is in upstream common.xml but not in pymavlink 2.4.50's generated common
  dialect (CRC extra 10, computed from its field list as MAVLink's generator does);
  :func:`decode_esc_status` reads it back from the ``MAVLink_unknown`` pymavlink yields.
* AVAILABLE_MODES (#435) and CURRENT_MODE (#436), the standard modes service, are in the
  development dialect only (CRC extras 134 and 193, its field lists);
* PROTOCOL_VERSION (#300) likewise (CRC extra 217).
* the mission plan ids (``opaque_id`` of MISSION_COUNT / MISSION_ACK, ``mission_id`` ... of
  MISSION_CURRENT) are MAVLink 2 extensions newer than that dialect. Extensions follow the
  base fields on the wire and do not enter the CRC extra, so :func:`with_extensions` appends
  them; :func:`read_extensions` reads them back (0 when absent or truncated).

Hand-built frames cannot be signed: :func:`_frame_v2` refuses when signing is on.

A peer that speaks MAVLink 1 is answered in MAVLink 1 frames: :func:`frame_as_v1` re-packs a
MAVLink 2 frame (the endpoint remembers each peer's version, :mod:`offboard.io.peer_book`).
"""

from __future__ import annotations

import binascii
import math
import struct
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from offboard.core.frames import AttitudeFRD, LocalPositionNED
from offboard.core.mission.items import (
    FRAME_LOCAL_NED,
    FRAME_LOCAL_OFFSET_NED,
    INT32_MAX,
    LOCAL_XY_SCALE,
    MISSION_TYPE_MISSION,
    RawItem,
)
from offboard.errors import LinkError, MessageError
from offboard.mavlink.messages import (
    ActuatorTarget,
    AutopilotVersion,
    BadFrame,
    CommandAck,
    CommandInt,
    CommandLong,
    DebugVect,
    EscStatus,
    Heartbeat,
    Message,
    MessageInterval,
    NamedValueFloat,
    OtherMessage,
    Peer,
    ProtocolVersion,
    RawFrame,
    StampedAttitude,
    StampedPosition,
    StatusText,
    SysStatus,
)
from offboard.mavlink.messages.enums import MSG_ID_ESC_STATUS, STATUSTEXT_MAX_CHARS
from offboard.mavlink.messages.identity import MSG_ID_PROTOCOL_VERSION
from offboard.mavlink.messages.map import (
    MODE_NAME_CHARS,
    MSG_ID_AVAILABLE_MODES,
    MSG_ID_CURRENT_MODE,
    AvailableMode,
    CurrentMode,
    ExtendedSysState,
    GlobalOrigin,
    GlobalPosition,
    HomePosition,
    MapMessage,
    SystemHealth,
    VfrHud,
)
from offboard.mavlink.messages.mission import (
    AckIn,
    AckOut,
    ClearAllIn,
    CountIn,
    CountOut,
    CurrentOut,
    Incoming,
    ItemIn,
    ItemOut,
    Outgoing,
    ReachedOut,
    RequestIn,
    RequestListIn,
    RequestOut,
    SetCurrentIn,
    StatusTextOut,
)
from offboard.mavlink.messages.param import (
    PARAM_ID_CHARS,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
)
from offboard.mavlink.messages.setpoint import AttitudeTarget
from offboard.mavlink.messages.signing import SetupSigning

MavlinkMessage = Any
"""A pymavlink message object (pymavlink ships no type information)."""
Mavlink = Any
"""A pymavlink ``MAVLink`` object (sequence numbers, sender ids, signing)."""

MAX_POSITION_M = 1.0e6
MAX_VELOCITY_M_S = 1.0e3
MAX_BODY_RATE_RAD_S = 100.0
ANGLE_SLACK_RAD = 1.0e-3
ESC_STATUS_CRC_EXTRA = 10
_ESC_STATUS_PAYLOAD = struct.Struct("<Q4i4f4fB")
PROTOCOL_VERSION_CRC_EXTRA = 217
"""PROTOCOL_VERSION (#300, common.xml; not in pymavlink 2.4.50's dialects), computed from its
field list as MAVLink's generator does."""
_PROTOCOL_VERSION_PAYLOAD = struct.Struct("<HHH8B8B")
_V2_HEADER = struct.Struct("<BBBBBBBHB")
_NAME_CHARS = 10

Decoded = Message | Incoming
"""What :func:`decode_message` yields."""
Inbound = Decoded | BadFrame | OtherMessage
"""What :func:`decode_datagram` yields."""
Encodable = Message | Outgoing | Incoming | MapMessage
"""What :class:`Encoder` packs."""

AVAILABLE_MODES_CRC_EXTRA = 134
_AVAILABLE_MODES_PAYLOAD = struct.Struct("<IIBBB35s")
CURRENT_MODE_CRC_EXTRA = 193
_CURRENT_MODE_PAYLOAD = struct.Struct("<IIB")
UINT16_MAX = 65535
INT16_MAX = 32767

EXTENSIONS: dict[str, tuple[tuple[str, str], ...]] = {
    "MISSION_COUNT": (("opaque_id", "I"),),
    "MISSION_ACK": (("opaque_id", "I"),),
    "MISSION_CURRENT": (("mission_id", "I"), ("fence_id", "I"), ("rally_points_id", "I")),
}
"""Per message: the extension fields past the dialect's, in wire order (struct codes)."""


def new_mavlink(system_id: int = 0, component_id: int = 0) -> Mavlink:
    """A pymavlink ``MAVLink`` object (MAVLink 2, common dialect) with explicit sender ids."""
    return mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)


# ---------------------------------------------------------------------------- datagrams
@dataclass(frozen=True)
class ParsedDatagram:
    """The frames of one datagram.

    Attributes:
        messages: the valid pymavlink messages (``MAVLink_unknown`` included), in order.
        bad: why each bad stretch of bytes was dropped (bad prefix, CRC, truncation ...).
    """

    messages: tuple[MavlinkMessage, ...]
    bad: tuple[str, ...]


def _robust_parser() -> Mavlink:
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    return parser


def _parse_with(parser: Mavlink, data: bytes) -> ParsedDatagram:
    try:
        frames = parser.parse_buffer(data) or []
    except mavlink2.MAVError as err:
        return ParsedDatagram((), (f"unparsable datagram: {err}",))
    good: list[MavlinkMessage] = []
    bad: list[str] = []
    for frame in frames:
        if isinstance(frame, mavlink2.MAVLink_bad_data):
            bad.append(str(frame.reason))
        else:
            good.append(frame)
    left = parser.buf_len()
    if left > 0:
        bad.append(f"truncated frame ({left} bytes left)")
    return ParsedDatagram(tuple(good), tuple(bad))


def parse_datagram(data: bytes) -> ParsedDatagram:
    """Every frame of one datagram, parsed with a fresh robust parser (no state carried)."""
    return _parse_with(_robust_parser(), data)


_REVERSED_BITS = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
"""Each byte with its bits in reverse order."""


def x25_crc(data: bytes) -> int:
    """MAVLink's checksum (X.25, CRC-16/MCRF4XX) of ``data``, as pymavlink's ``x25crc``.

    The reflected CRC is the standard library's unreflected CRC-CCITT (``binascii.crc_hqx``)
    of the bit-reversed bytes, bit-reversed: one C call, no checksum object.
    """
    crc = binascii.crc_hqx(data.translate(_REVERSED_BITS), 0xFFFF)
    return _REVERSED_BITS[crc & 0xFF] << 8 | _REVERSED_BITS[crc >> 8]


@dataclass(frozen=True)
class _LeanType:
    """What the lean parser needs of one pymavlink message type without array fields.

    Attributes:
        cls: the pymavlink message class.
        crc_extra: its CRC extra byte.
        unpacker: its payload struct.
        orders: wire field -> constructor argument order.
        names: the constructor's field names, in order.
        template: the attributes a message of the class gets from its constructor (the
            fields' values and header replaced per message).
    """

    cls: Any
    crc_extra: bytes
    unpacker: struct.Struct
    orders: tuple[int, ...]
    names: tuple[str, ...]
    template: dict[str, Any]


def _lean_type(cls: Any) -> _LeanType:
    names = tuple(cls.fieldnames)
    template = dict(vars(cls(*([0] * len(names)))))
    return _LeanType(cls, bytes([cls.crc_extra]), cls.unpacker, tuple(cls.orders), names, template)


_LEAN_TYPES: dict[int, _LeanType] = {
    t.cls.id: t
    for t in (
        _lean_type(mavlink2.MAVLink_attitude_message),
        _lean_type(mavlink2.MAVLink_local_position_ned_message),
    )
    if sum(t.cls.lengths) == len(t.cls.lengths)  # (no array fields: none to regroup)
}
"""The state messages the lean parser builds: ATTITUDE and LOCAL_POSITION_NED."""
_LEAN_UNKNOWN_IDS = frozenset({MSG_ID_ESC_STATUS})
"""Ids pymavlink's common dialect does not know that the lean parser hands on as
``MAVLink_unknown`` (as pymavlink does: their CRC is checked where they are decoded)."""


def parse_lean(data: bytes) -> MavlinkMessage | None:
    """The one message of a datagram that is exactly one unsigned MAVLink 2 frame of a state
    message (ATTITUDE, LOCAL_POSITION_NED, ESC_STATUS), built as pymavlink's parser builds it
    (same type, fields, header, frame bytes) without its byte-by-byte parse; None for any
    other datagram (another id, MAVLink 1, signed, several frames, a length or CRC that does
    not check, an empty or over-long payload): parse that with :class:`DatagramParser`.

    Whatever it returns, pymavlink's parser returns for the same bytes (one message, no bad
    data); whatever pymavlink would refuse it leaves to pymavlink, so refusals are counted
    as before.
    """
    size = len(data)
    if size <= _V2_OVERHEAD or data[0] != _STX_V2 or data[2] != 0:
        return None  # (incompat flags 0: unsigned, nothing unknown)
    length = data[1]
    if size != length + _V2_OVERHEAD:
        return None
    msg_id = data[7] | data[8] << 8 | data[9] << 16
    lean = _LEAN_TYPES.get(msg_id)
    if lean is None:
        if msg_id in _LEAN_UNKNOWN_IDS:
            return mavlink2.MAVLink_unknown(msg_id, bytearray(data))
        return None
    unpacker = lean.unpacker
    if length > unpacker.size:
        return None  # (extensions this dialect does not know: pymavlink's parser cuts them)
    received_crc = data[size - 2] | data[size - 1] << 8
    if x25_crc(data[1 : size - 2] + lean.crc_extra) != received_crc:
        return None
    payload = data[_V2_HEADER.size : size - 2]
    if length < unpacker.size:  # MAVLink 2 trims trailing zeros: put them back
        payload = payload + bytes(unpacker.size - length)
    fields = unpacker.unpack(payload)
    # What the class's constructor sets, without running it (the test compares every
    # attribute with pymavlink's own message)
    attributes = dict(lean.template)
    attributes.update(zip(lean.names, [fields[i] for i in lean.orders], strict=True))
    buf = bytearray(data)
    attributes["_msgbuf"] = buf
    attributes["_payload"] = buf[6:-2]  # (pymavlink's slice, kept as it is)
    attributes["_crc"] = received_crc
    attributes["_header"] = mavlink2.MAVLink_header(
        msg_id, 0, data[3], length, data[4], data[5], data[6]
    )
    msg = lean.cls.__new__(lean.cls)
    msg.__dict__.update(attributes)
    return msg


class DatagramParser:
    """Parses datagram after datagram with no state carried from one to the next.

    One robust parser is reused while datagrams parse cleanly (the common case costs no
    parser construction); after a datagram that left bytes behind or held bad data the
    parser is replaced by a fresh one. A datagram that is one state message (the daemon's
    latency path) is built by :func:`parse_lean` without pymavlink's parse.
    """

    def __init__(self) -> None:
        self._parser: Mavlink = _robust_parser()

    def parse(self, data: bytes) -> ParsedDatagram:
        """Every frame of one datagram."""
        lean = parse_lean(data)
        if lean is not None:
            return ParsedDatagram((lean,), ())
        parsed = _parse_with(self._parser, data)
        if parsed.bad:
            self._parser = _robust_parser()
        return parsed


_STX_V1 = 0xFE
_STX_V2 = 0xFD
_STX_V1_BYTE = bytes([_STX_V1])
_V1_OVERHEAD = 8
"""MAVLink 1: STX, len, seq, sysid, compid, msgid, then the payload and a 2-byte CRC."""
_V2_OVERHEAD = 12
"""MAVLink 2: STX, len, incompat, compat, seq, sysid, compid, 3-byte msgid, payload, CRC."""
_V2_SIGNATURE = 13
_IFLAG_SIGNED = 0x01
STREAM_BUFFER_LIMIT = 65536
"""A stream parser never holds more than this many unparsed bytes (a frame is at most 280)."""


class StreamParser:
    """Parses a byte stream (TCP, a serial line): frames split across reads and several per read.

    Unlike a datagram, a stream carries its bytes in order but cut anywhere, so the bytes of an
    incomplete frame wait here for the next read. The framing is done here (pymavlink's
    ``parse_buffer`` only sees one candidate frame at a time): find a start byte, wait until
    the length the header declares has arrived, decode that candidate with a robust pymavlink
    parser. A candidate that does not decode (bad CRC, bad flags: garbage that happened to
    hold a start byte, or a frame truncated by a lost byte whose declared length swallowed the
    next frame's start) costs one byte: the search resumes just after its start byte, so the
    good frame that follows a truncated one is found. A MAVLink 2 candidate whose incompat
    flags are not 0 or 1 (signed) is refused at once, without waiting for its length; a false
    start that passes that check (or a MAVLink 1 start byte) holds the frames after it until
    its declared length (at most 280 bytes) has arrived. Never raises.

    Every contiguous stretch of discarded bytes between two good frames counts once in
    ``bad`` of the result (with the first reason seen), so garbage is counted, not its bytes.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._parser: Mavlink = _robust_parser()
        self._in_garbage = False
        self.bad_bytes = 0
        """Bytes discarded so far."""

    @property
    def pending(self) -> int:
        """Bytes waiting for the rest of their frame."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget the pending bytes (the stream was re-established: they belong to no frame)."""
        self._buf.clear()
        self._in_garbage = False

    def parse(self, data: bytes) -> ParsedDatagram:
        """Every complete frame the stream holds after ``data``, in order."""
        buf = self._buf
        buf += data
        good: list[MavlinkMessage] = []
        bad: list[str] = []
        start = 0
        end = len(buf)
        while start < end:
            stx = _next_start(buf, start)
            if stx < 0:
                self._discard(end - start, "bad prefix", bad)
                start = end
                break
            if stx > start:
                self._discard(stx - start, "bad prefix", bad)
                start = stx
            if end - start < 3:
                break
            if buf[start] == _STX_V2:
                if buf[start + 2] & ~_IFLAG_SIGNED:  # no such frame: do not wait for it
                    self._discard(1, "invalid incompat_flags", bad)
                    start += 1
                    continue
                length = buf[start + 1] + _V2_OVERHEAD
                if buf[start + 2] & _IFLAG_SIGNED:
                    length += _V2_SIGNATURE
            else:
                length = buf[start + 1] + _V1_OVERHEAD
            if end - start < length:
                break
            message, reason = self._decode(bytes(buf[start : start + length]))
            if message is None:
                self._discard(1, reason, bad)
                start += 1
                continue
            good.append(message)
            self._in_garbage = False
            start += length
        del buf[:start]
        if len(buf) > STREAM_BUFFER_LIMIT:  # cannot happen with frames of <= 280 bytes
            self._discard(len(buf), "stream buffer overflow", bad)
            buf.clear()
        return ParsedDatagram(tuple(good), tuple(bad))

    def _discard(self, count: int, reason: str, bad: list[str]) -> None:
        self.bad_bytes += count
        if not self._in_garbage:
            self._in_garbage = True
            bad.append(reason)

    def _decode(self, frame: bytes) -> tuple[MavlinkMessage | None, str]:
        """One candidate frame (exactly its declared length) -> (message, '') or (None, why)."""
        parser = self._parser
        try:
            out = parser.parse_buffer(frame) or []
        except mavlink2.MAVError as err:
            out = [mavlink2.MAVLink_bad_data(frame, str(err))]
        if parser.buf_len() > 0 or len(out) != 1:
            self._parser = _robust_parser()  # out of step with our framing: start afresh
            return None, "unparsable frame"
        message = out[0]
        if isinstance(message, mavlink2.MAVLink_bad_data):
            return None, str(message.reason)
        return message, ""


def _next_start(buf: bytearray, start: int) -> int:
    """Index of the first MAVLink start byte at or after ``start`` (-1: none)."""
    v2 = buf.find(_STX_V2, start)
    v1 = buf.find(_STX_V1, start, v2 if v2 >= 0 else len(buf))
    return v1 if v1 >= 0 else v2


def source_of(msg: MavlinkMessage) -> Peer:
    """The header's sender of a pymavlink message."""
    return Peer(int(msg.get_srcSystem()), int(msg.get_srcComponent()))


def raw_frame(msg: MavlinkMessage) -> RawFrame:
    """A received message kept as its frame bytes, for relaying unchanged."""
    return RawFrame(msg.get_msgId(), bytes(msg.get_msgbuf()))


# ---------------------------------------------------------------------------- decoding
def _finite(name: str, value: float, limit: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise MessageError(f"{name} is not finite ({v})")
    if abs(v) > limit:
        raise MessageError(f"{name} = {v:.6g} outside +-{limit:.6g}")
    return v


def _target(msg: MavlinkMessage) -> Peer:
    return Peer(int(getattr(msg, "target_system", 0)), int(getattr(msg, "target_component", 0)))


def _text(raw: str | bytes) -> str:
    text = raw if isinstance(raw, str) else bytes(raw).decode("utf-8", "replace")
    return "".join(c for c in text.rstrip("\0") if c.isprintable())


def decode_attitude(msg: MavlinkMessage) -> StampedAttitude:
    """ATTITUDE (#30) -> :class:`StampedAttitude`.

    Raises:
        MessageError: a non-finite field, an angle outside its range (roll and yaw +-pi,
            pitch +-pi/2) or a body rate beyond 100 rad/s.
    """
    pi = math.pi + ANGLE_SLACK_RAD
    half_pi = math.pi / 2 + ANGLE_SLACK_RAD
    rate = MAX_BODY_RATE_RAD_S
    roll, pitch, yaw = float(msg.roll), float(msg.pitch), float(msg.yaw)
    p, q, r = float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)
    # One chained check on the common path (NaN and inf fail it); else field by field below,
    # which names the first bad one.
    if (
        -pi <= roll <= pi
        and -half_pi <= pitch <= half_pi
        and -pi <= yaw <= pi
        and -rate <= p <= rate
        and -rate <= q <= rate
        and -rate <= r <= rate
    ):
        return StampedAttitude(int(msg.time_boot_ms), AttitudeFRD(roll, pitch, yaw, p, q, r))
    return StampedAttitude(
        time_boot_ms=int(msg.time_boot_ms),
        attitude=AttitudeFRD(
            roll_rad=_finite("ATTITUDE.roll", msg.roll, pi),
            pitch_rad=_finite("ATTITUDE.pitch", msg.pitch, math.pi / 2 + ANGLE_SLACK_RAD),
            yaw_rad=_finite("ATTITUDE.yaw", msg.yaw, pi),
            rollspeed_rad_s=_finite("ATTITUDE.rollspeed", msg.rollspeed, MAX_BODY_RATE_RAD_S),
            pitchspeed_rad_s=_finite("ATTITUDE.pitchspeed", msg.pitchspeed, MAX_BODY_RATE_RAD_S),
            yawspeed_rad_s=_finite("ATTITUDE.yawspeed", msg.yawspeed, MAX_BODY_RATE_RAD_S),
        ),
    )


def decode_local_position(msg: MavlinkMessage) -> StampedPosition:
    """LOCAL_POSITION_NED (#32) -> :class:`StampedPosition`.

    Raises:
        MessageError: a non-finite field, a position beyond 1000 km or a speed beyond 1 km/s.
    """
    p, v = MAX_POSITION_M, MAX_VELOCITY_M_S
    x, y, z = float(msg.x), float(msg.y), float(msg.z)
    vx, vy, vz = float(msg.vx), float(msg.vy), float(msg.vz)
    if (  # the common path in one check (as decode_attitude)
        -p <= x <= p
        and -p <= y <= p
        and -p <= z <= p
        and -v <= vx <= v
        and -v <= vy <= v
        and -v <= vz <= v
    ):
        return StampedPosition(int(msg.time_boot_ms), LocalPositionNED(x, y, z, vx, vy, vz))
    return StampedPosition(
        time_boot_ms=int(msg.time_boot_ms),
        position=LocalPositionNED(
            x_m=_finite("LOCAL_POSITION_NED.x", msg.x, p),
            y_m=_finite("LOCAL_POSITION_NED.y", msg.y, p),
            z_m=_finite("LOCAL_POSITION_NED.z", msg.z, p),
            vx_m_s=_finite("LOCAL_POSITION_NED.vx", msg.vx, v),
            vy_m_s=_finite("LOCAL_POSITION_NED.vy", msg.vy, v),
            vz_m_s=_finite("LOCAL_POSITION_NED.vz", msg.vz, v),
        ),
    )


def decode_heartbeat(msg: MavlinkMessage) -> Heartbeat:
    """HEARTBEAT (#0) -> :class:`Heartbeat`.

    Raises:
        MessageError: system_status is not a MAV_STATE value.
    """
    status = int(msg.system_status)
    if status not in mavlink2.enums["MAV_STATE"]:
        raise MessageError(f"HEARTBEAT.system_status {status} is not a MAV_STATE")
    return Heartbeat(
        source=source_of(msg),
        mav_type=int(msg.type),
        autopilot=int(msg.autopilot),
        base_mode=int(msg.base_mode),
        custom_mode=int(msg.custom_mode),
        system_status=status,
    )


def decode_command_ack(msg: MavlinkMessage) -> CommandAck:
    """COMMAND_ACK (#77) -> :class:`CommandAck`.

    Raises:
        MessageError: the result is not a MAV_RESULT value.
    """
    result = int(msg.result)
    if result not in mavlink2.enums["MAV_RESULT"]:
        raise MessageError(f"COMMAND_ACK.result {result} is not a MAV_RESULT")
    return CommandAck(source_of(msg), _target(msg), int(msg.command), result)


def decode_statustext(msg: MavlinkMessage) -> StatusText:
    """STATUSTEXT (#253) -> :class:`StatusText` (text stripped of NULs and non-printables,
    severity clamped to 0..7)."""
    return StatusText(severity=max(0, min(7, int(msg.severity))), text=_text(msg.text))


def decode_setup_signing(msg: MavlinkMessage) -> SetupSigning:
    """SETUP_SIGNING (#256) -> :class:`SetupSigning`, with whether the frame was verified
    signed (:func:`is_signed`)."""
    key = bytes(int(b) & 0xFF for b in msg.secret_key)
    return SetupSigning(
        source_of(msg), _target(msg), key, int(msg.initial_timestamp), is_signed(msg)
    )


def decode_command_long(msg: MavlinkMessage) -> CommandLong:
    """COMMAND_LONG (#76) -> :class:`CommandLong` (params as sent, NaN included)."""
    params = (
        float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
        float(msg.param5), float(msg.param6), float(msg.param7),
    )  # fmt: skip
    return CommandLong(
        source_of(msg), _target(msg), int(msg.command), params, int(msg.confirmation)
    )


def decode_command_int(msg: MavlinkMessage) -> CommandInt:
    """COMMAND_INT (#75) -> :class:`CommandInt`."""
    params4 = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
    return CommandInt(
        source_of(msg), _target(msg), int(msg.command), int(msg.frame), params4,
        int(msg.x), int(msg.y), float(msg.z),
    )  # fmt: skip


def decode_actuator_target(msg: MavlinkMessage) -> ActuatorTarget:
    """SET_ACTUATOR_CONTROL_TARGET (#139) -> :class:`ActuatorTarget` (controls as sent: the
    motor convention validates them)."""
    return ActuatorTarget(
        source=source_of(msg),
        target=_target(msg),
        time_usec=int(msg.time_usec),
        group_mlx=int(msg.group_mlx),
        controls=tuple(float(v) for v in msg.controls),
    )


def decode_attitude_target(msg: MavlinkMessage) -> AttitudeTarget:
    """SET_ATTITUDE_TARGET (#82) -> :class:`AttitudeTarget` (every field finite; thrust
    within 0..1, rates within +-100 rad/s; the mask is the autopilot's to judge)."""
    q = tuple(_finite("q", float(v), 1.0 + ANGLE_SLACK_RAD) for v in msg.q)
    rates = (
        _finite("body_roll_rate", float(msg.body_roll_rate), MAX_BODY_RATE_RAD_S),
        _finite("body_pitch_rate", float(msg.body_pitch_rate), MAX_BODY_RATE_RAD_S),
        _finite("body_yaw_rate", float(msg.body_yaw_rate), MAX_BODY_RATE_RAD_S),
    )
    thrust = float(msg.thrust)
    if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
        raise MessageError(f"SET_ATTITUDE_TARGET thrust {thrust!r} outside 0..1")
    return AttitudeTarget(
        source_of(msg), _target(msg), int(msg.time_boot_ms), int(msg.type_mask),
        (q[0], q[1], q[2], q[3]), rates, thrust,
    )  # fmt: skip


def _param_id(raw: str | bytes) -> str:
    text = _text(raw)
    if not text or not text.isprintable():
        raise MessageError(f"bad param_id {text!r}")
    return text


def decode_param_request_read(msg: MavlinkMessage) -> ParamRequestRead:
    """PARAM_REQUEST_READ (#20) -> :class:`ParamRequestRead` (the name is empty-safe:
    reading by index keeps whatever the name field holds)."""
    index = int(msg.param_index)
    name = _text(msg.param_id) if index >= 0 else _param_id(msg.param_id)
    return ParamRequestRead(source_of(msg), _target(msg), name, index)


def decode_param_request_list(msg: MavlinkMessage) -> ParamRequestList:
    """PARAM_REQUEST_LIST (#21) -> :class:`ParamRequestList`."""
    return ParamRequestList(source_of(msg), _target(msg))


def decode_param_set(msg: MavlinkMessage) -> ParamSet:
    """PARAM_SET (#23) -> :class:`ParamSet` (the value as on the wire)."""
    return ParamSet(
        source_of(msg), _target(msg), _param_id(msg.param_id), float(msg.param_value),
        int(msg.param_type),
    )  # fmt: skip


def decode_param_value(msg: MavlinkMessage) -> ParamValue:
    """PARAM_VALUE (#22) -> :class:`ParamValue` (the value as on the wire: its meaning
    depends on the autopilot's encoding, :mod:`offboard.mavlink.params`)."""
    return ParamValue(
        source_of(msg), _param_id(msg.param_id), float(msg.param_value), int(msg.param_type),
        int(msg.param_count), int(msg.param_index),
    )  # fmt: skip


def decode_sys_status(msg: MavlinkMessage) -> SysStatus:
    """SYS_STATUS (#1) -> :class:`SysStatus` (its error counters)."""
    return SysStatus(
        int(msg.errors_comm), int(msg.errors_count1), int(msg.errors_count2),
        int(msg.errors_count3), int(msg.errors_count4),
    )  # fmt: skip


def decode_debug_vect(msg: MavlinkMessage) -> DebugVect:
    """DEBUG_VECT (#250) -> :class:`DebugVect`."""
    return DebugVect(_text(msg.name), int(msg.time_usec), float(msg.x), float(msg.y), float(msg.z))


def decode_named_value_float(msg: MavlinkMessage) -> NamedValueFloat:
    """NAMED_VALUE_FLOAT (#251) -> :class:`NamedValueFloat`."""
    return NamedValueFloat(int(msg.time_boot_ms), _text(msg.name), float(msg.value))


def _local_frame(frame: int) -> bool:
    return frame in (FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED)


def raw_from_float_item(msg: MavlinkMessage) -> RawItem:
    """A raw item from a (deprecated, float x/y) MISSION_ITEM: local metres become m * 1e4,
    global degrees become degE7 (as MISSION_ITEM_INT carries them; non-finite: INT32_MAX)."""
    scale = LOCAL_XY_SCALE if _local_frame(msg.frame) else 1.0e7

    def to_int(value: float) -> int:
        if not math.isfinite(value):
            return INT32_MAX
        return max(-(2**31), min(INT32_MAX, round(value * scale)))

    return _raw_item(msg, to_int(msg.x), to_int(msg.y))


def raw_from_int_item(msg: MavlinkMessage) -> RawItem:
    """A raw item from a MISSION_ITEM_INT."""
    return _raw_item(msg, int(msg.x), int(msg.y))


def _raw_item(msg: MavlinkMessage, x: int, y: int) -> RawItem:
    """The fields both item messages share, with x and y as MISSION_ITEM_INT carries them."""
    return RawItem(
        seq=int(msg.seq),
        frame=int(msg.frame),
        command=int(msg.command),
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        x=x,
        y=y,
        z=float(msg.z),
        mission_type=int(getattr(msg, "mission_type", MISSION_TYPE_MISSION)),
    )


def _mission_type(msg: MavlinkMessage) -> int:
    return int(getattr(msg, "mission_type", MISSION_TYPE_MISSION))


_MISSION_REQUESTS: dict[str, Callable[[MavlinkMessage], Incoming]] = {
    "MISSION_COUNT": lambda m: CountIn(source_of(m), int(m.count), _mission_type(m), _target(m)),
    "MISSION_ITEM_INT": lambda m: ItemIn(source_of(m), raw_from_int_item(m), True, _target(m)),
    "MISSION_ITEM": lambda m: ItemIn(source_of(m), raw_from_float_item(m), False, _target(m)),
    "MISSION_REQUEST_INT": lambda m: RequestIn(
        source_of(m), int(m.seq), _mission_type(m), True, _target(m)
    ),
    "MISSION_REQUEST": lambda m: RequestIn(
        source_of(m), int(m.seq), _mission_type(m), False, _target(m)
    ),
    "MISSION_REQUEST_LIST": lambda m: RequestListIn(source_of(m), _mission_type(m), _target(m)),
    "MISSION_ACK": lambda m: AckIn(source_of(m), int(m.type), _mission_type(m), _target(m)),
    "MISSION_CLEAR_ALL": lambda m: ClearAllIn(source_of(m), _mission_type(m), _target(m)),
    "MISSION_SET_CURRENT": lambda m: SetCurrentIn(source_of(m), int(m.seq), _target(m)),
}
"""The mission protocol as the daemon receives it (from a GCS)."""

DECODERS: dict[str, Callable[[MavlinkMessage], Decoded]] = {
    "HEARTBEAT": decode_heartbeat,
    "ATTITUDE": decode_attitude,
    "LOCAL_POSITION_NED": decode_local_position,
    "COMMAND_ACK": decode_command_ack,
    "STATUSTEXT": decode_statustext,
    "COMMAND_LONG": decode_command_long,
    "COMMAND_INT": decode_command_int,
    "SET_ACTUATOR_CONTROL_TARGET": decode_actuator_target,
    "SET_ATTITUDE_TARGET": decode_attitude_target,
    "PARAM_REQUEST_READ": decode_param_request_read,
    "PARAM_REQUEST_LIST": decode_param_request_list,
    "PARAM_SET": decode_param_set,
    "PARAM_VALUE": decode_param_value,
    "SYS_STATUS": decode_sys_status,
    "DEBUG_VECT": decode_debug_vect,
    "NAMED_VALUE_FLOAT": decode_named_value_float,
    **_MISSION_REQUESTS,
}
"""Type name -> decoder, for every typed message a vehicle or the daemon receives."""

VEHICLE_TELEMETRY = frozenset(
    {"ATTITUDE", "LOCAL_POSITION_NED", "HEARTBEAT", "COMMAND_ACK", "STATUSTEXT", "PARAM_VALUE"}
)
"""What the daemon types from its vehicle."""
GCS_REQUESTS = frozenset(
    {
        "COMMAND_LONG",
        "COMMAND_INT",
        "PARAM_REQUEST_READ",
        "PARAM_REQUEST_LIST",
        "PARAM_SET",
        *_MISSION_REQUESTS,
    }
)
"""What the daemon types from ground stations (commands, missions, parameters)."""
VEHICLE_INPUTS = frozenset(
    {
        "COMMAND_LONG",
        "SET_ACTUATOR_CONTROL_TARGET",
        "SET_ATTITUDE_TARGET",
        "HEARTBEAT",
        "PARAM_REQUEST_READ",
        "PARAM_REQUEST_LIST",
        "PARAM_SET",
    }
)
"""What the emulated vehicle types from its peers."""


def decode_message(msg: MavlinkMessage, types: Collection[str] | None = None) -> Decoded | None:
    """The typed value of a pymavlink message, or None for a type not typed (or not among
    ``types`` when given).

    Raises:
        MessageError: the message is of a typed kind but has an invalid field.
    """
    kind = msg.get_type()
    if types is not None and kind not in types:
        return None
    decoder = DECODERS.get(kind)
    return None if decoder is None else decoder(msg)


def _unknown_id(msg: MavlinkMessage) -> int:
    """The message id of a ``MAVLink_unknown`` (pymavlink reports -2), read from its frame."""
    frame = bytes(msg.get_msgbuf())
    if len(frame) >= _V2_HEADER.size and frame[0] == mavlink2.PROTOCOL_MARKER_V2:
        return int(frame[7] | frame[8] << 8 | frame[9] << 16)
    return int(frame[5]) if len(frame) > 5 else -1


def decode_datagram(data: bytes, types: Collection[str] | None = None) -> list[Inbound]:
    """Every message of one datagram as a typed value; never raises.

    Bad bytes, unknown ids and refused fields become :class:`BadFrame`; valid messages that
    are not typed (or not among ``types``) become :class:`OtherMessage`.
    """
    return decode_parsed(parse_datagram(data), types)


def decode_parsed(parsed: ParsedDatagram, types: Collection[str] | None = None) -> list[Inbound]:
    """The messages of one parse (a datagram's, or a stream read's) as typed values, then a
    :class:`BadFrame` per bad stretch; never raises (see :func:`decode_datagram`)."""
    out: list[Inbound] = []
    for msg in parsed.messages:
        if isinstance(msg, mavlink2.MAVLink_unknown):
            out.append(BadFrame(f"unknown message id {_unknown_id(msg)}"))
            continue
        try:
            value = decode_message(msg, types)
        except MessageError as err:
            out.append(BadFrame(str(err)))
            continue
        out.append(OtherMessage(source_of(msg), int(msg.get_msgId())) if value is None else value)
    out.extend(BadFrame(reason) for reason in parsed.bad)
    return out


_MISSION_REPLIES: dict[str, Callable[[MavlinkMessage], Outgoing]] = {
    "MISSION_COUNT": lambda m: CountOut(
        _target(m), int(m.count), _mission_type(m), read_extensions(m)["opaque_id"]
    ),
    "MISSION_REQUEST_INT": lambda m: RequestOut(_target(m), int(m.seq), _mission_type(m)),
    "MISSION_ITEM_INT": lambda m: ItemOut(_target(m), raw_from_int_item(m), True),
    "MISSION_ITEM": lambda m: ItemOut(_target(m), raw_from_float_item(m), False),
    "MISSION_ACK": lambda m: AckOut(
        _target(m), int(m.type), _mission_type(m), read_extensions(m)["opaque_id"]
    ),
    "MISSION_CURRENT": lambda m: CurrentOut(
        int(m.seq),
        int(m.total),
        int(m.mission_state),
        int(m.mission_mode),
        read_extensions(m)["mission_id"],
    ),
    "MISSION_ITEM_REACHED": lambda m: ReachedOut(int(m.seq)),
    "STATUSTEXT": lambda m: StatusTextOut(int(m.severity), _text(m.text)),
}


def decode_mission_reply(msg: MavlinkMessage) -> Outgoing | None:
    """The mission protocol as a ground station receives it (the daemon's replies), or None."""
    decoder = _MISSION_REPLIES.get(msg.get_type())
    return None if decoder is None else decoder(msg)


def decode_esc_status(frame: bytes) -> EscStatus | None:
    """ESC_STATUS from a whole MAVLink 2 frame (e.g. ``MAVLink_unknown.get_msgbuf()``).

    Returns ``None`` if the frame is not a valid, unsigned ESC_STATUS.
    """
    if len(frame) < _V2_HEADER.size + 2 or frame[0] != mavlink2.PROTOCOL_MARKER_V2:
        return None
    _, length, incompat, _, _, _, _, low, high = _V2_HEADER.unpack(frame[: _V2_HEADER.size])
    if (low | high << 16) != MSG_ID_ESC_STATUS or incompat != 0:
        return None
    if len(frame) != _V2_HEADER.size + length + 2:
        return None
    payload = frame[_V2_HEADER.size : _V2_HEADER.size + length]
    crc = x25_crc(frame[1 : _V2_HEADER.size] + payload + bytes([ESC_STATUS_CRC_EXTRA]))
    if struct.unpack("<H", frame[-2:])[0] != crc:
        return None
    padded = payload[: _ESC_STATUS_PAYLOAD.size].ljust(_ESC_STATUS_PAYLOAD.size, b"\x00")
    fields = _ESC_STATUS_PAYLOAD.unpack(padded)
    return EscStatus(
        time_usec=int(fields[0]),
        rpm=(fields[1], fields[2], fields[3], fields[4]),
        index=int(fields[13]),
    )


def sender_ids(msg: MavlinkMessage) -> tuple[int, int]:
    """(system id, component id) of a received message's sender.

    pymavlink leaves both 0 on a ``MAVLink_unknown`` (ESC_STATUS among them); they are read
    from its frame header then.
    """
    if isinstance(msg, mavlink2.MAVLink_unknown):
        frame = bytes(msg.get_msgbuf())
        if len(frame) >= _V2_HEADER.size and frame[0] == mavlink2.PROTOCOL_MARKER_V2:
            return int(frame[5]), int(frame[6])
        if len(frame) > 4:
            return int(frame[3]), int(frame[4])
        return 0, 0
    return int(msg.get_srcSystem()), int(msg.get_srcComponent())


def decode_unknown_esc_status(msg: MavlinkMessage) -> EscStatus | None:
    """ESC_STATUS from a received pymavlink message (pymavlink yields it as
    ``MAVLink_unknown``), or None if ``msg`` is anything else or not a valid ESC_STATUS."""
    if not isinstance(msg, mavlink2.MAVLink_unknown):
        return None
    return decode_esc_status(bytes(msg.get_msgbuf()))


# ---------------------------------------------------------------------------- extensions
def _frame_v2(mav: Mavlink, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
    """A MAVLink 2 frame built from public pieces: header from ``mav`` (seq, sender ids),
    payload with trailing zeros truncated as MAVLink 2 does, X.25 CRC with ``crc_extra``.

    Raises:
        LinkError: ``mav`` signs outgoing frames (hand-built frames are never signed).
    """
    if mav.signing.sign_outgoing:
        raise LinkError(f"message {msg_id}: cannot sign a hand-built frame")
    payload = payload.rstrip(b"\x00") or b"\x00"
    header = _V2_HEADER.pack(
        mavlink2.PROTOCOL_MARKER_V2, len(payload), 0, 0, mav.seq, mav.srcSystem,
        mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16,
    )  # fmt: skip
    crc = mavlink2.x25crc(header[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


class ExtendedMessage:
    """A pymavlink message plus extension fields its dialect lacks, packed after its own.

    Reads like the message (its attributes, the extension fields too) and packs with the
    message's CRC extra. Only for messages of scalar fields (MISSION_COUNT, MISSION_ACK,
    MISSION_CURRENT).
    """

    def __init__(self, msg: MavlinkMessage, extra: Sequence[tuple[str, str, int]]):
        self._msg = msg
        self._extra = tuple(extra)
        for name, _, value in self._extra:
            setattr(msg, name, value)

    def pack(self, mav: Mavlink) -> bytes:
        """The MAVLink 2 frame, with ``mav``'s sequence number and sender ids."""
        msg = self._msg
        payload = msg.unpacker.pack(*(getattr(msg, f) for f in msg.ordered_fieldnames))
        codes = "".join(code for _, code, _ in self._extra)
        payload += struct.pack("<" + codes, *(value for _, _, value in self._extra))
        return _frame_v2(mav, int(msg.get_msgId()), int(msg.crc_extra), payload)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._msg, name)


def with_extensions(msg: MavlinkMessage, **values: int) -> MavlinkMessage:
    """``msg`` carrying the named extension fields (0 for any of its extensions not given).

    Fields the dialect already defines are set on the message itself.
    """
    known = list(EXTENSIONS.get(msg.get_type(), ()))
    missing = [(name, code) for name, code in known if name not in msg.fieldnames]
    for name, value in values.items():
        if name in msg.fieldnames:
            setattr(msg, name, value)
    if not missing:
        return msg
    return ExtendedMessage(msg, [(name, code, int(values.get(name, 0))) for name, code in missing])


def read_extensions(msg: MavlinkMessage) -> dict[str, int]:
    """The extension fields of a received message that its dialect does not know (0 when the
    sender left them out or truncated them as trailing zeros)."""
    fields = [(n, c) for n, c in EXTENSIONS.get(msg.get_type(), ()) if n not in msg.fieldnames]
    if not fields:
        return {n: int(getattr(msg, n)) for n, _ in EXTENSIONS.get(msg.get_type(), ())}
    frame = bytes(msg.get_msgbuf())
    if not frame or frame[0] != mavlink2.PROTOCOL_MARKER_V2:  # MAVLink 1: no extensions
        return {n: 0 for n, _ in fields}
    payload = frame[_V2_HEADER.size : _V2_HEADER.size + frame[1]]
    tail_format = "<" + "".join(c for _, c in fields)
    size = struct.calcsize(tail_format)
    tail = payload[msg.unpacker.size :].ljust(size, b"\0")
    values = struct.unpack(tail_format, tail[:size])
    return {name: int(v) for (name, _), v in zip(fields, values, strict=True)}


# ---------------------------------------------------------------------------- encoding
def _ascii(text: str, limit: int) -> bytes:
    return text.encode("ascii", "replace")[:limit]


def _scale_xy(frame: int) -> float:
    return LOCAL_XY_SCALE if _local_frame(frame) else 1.0e7


def _encode_item(mav: Mavlink, target: Peer, r: RawItem, is_int: bool) -> MavlinkMessage:
    t = (target.system_id, target.component_id)
    if is_int:
        return mav.mission_item_int_encode(
            *t, r.seq, r.frame, r.command, r.current, r.autocontinue,
            r.param1, r.param2, r.param3, r.param4, r.x, r.y, r.z, r.mission_type,
        )  # fmt: skip
    scale = _scale_xy(r.frame)
    return mav.mission_item_encode(
        *t, r.seq, r.frame, r.command, r.current, r.autocontinue,
        r.param1, r.param2, r.param3, r.param4, r.x / scale, r.y / scale, r.z, r.mission_type,
    )  # fmt: skip


def _encode_mission(mav: Mavlink, value: Outgoing | Incoming) -> MavlinkMessage:
    if isinstance(value, CountOut):
        t = value.target
        msg = mav.mission_count_encode(t.system_id, t.component_id, value.count, value.mission_type)
        return with_extensions(msg, opaque_id=value.opaque_id)
    if isinstance(value, RequestOut):
        t = value.target
        return mav.mission_request_int_encode(
            t.system_id, t.component_id, value.seq, value.mission_type
        )
    if isinstance(value, ItemOut):
        return _encode_item(mav, value.target, value.item, value.is_int)
    if isinstance(value, AckOut):
        t = value.target
        msg = mav.mission_ack_encode(t.system_id, t.component_id, value.result, value.mission_type)
        return with_extensions(msg, opaque_id=value.opaque_id)
    if isinstance(value, CurrentOut):
        msg = mav.mission_current_encode(
            value.seq, value.total, value.mission_state, value.mission_mode
        )
        return with_extensions(msg, mission_id=value.mission_id)
    if isinstance(value, ReachedOut):
        return mav.mission_item_reached_encode(value.seq)
    if isinstance(value, StatusTextOut):
        return mav.statustext_encode(value.severity, _ascii(value.text, STATUSTEXT_MAX_CHARS))
    t = value.target
    ids = (t.system_id, t.component_id)
    if isinstance(value, CountIn):
        return mav.mission_count_encode(*ids, value.count, value.mission_type)
    if isinstance(value, ItemIn):
        return _encode_item(mav, t, value.item, value.is_int)
    if isinstance(value, RequestIn):
        if value.is_int:
            return mav.mission_request_int_encode(*ids, value.seq, value.mission_type)
        return mav.mission_request_encode(*ids, value.seq, value.mission_type)
    if isinstance(value, RequestListIn):
        return mav.mission_request_list_encode(*ids, value.mission_type)
    if isinstance(value, AckIn):
        return mav.mission_ack_encode(*ids, value.result, value.mission_type)
    if isinstance(value, ClearAllIn):
        return mav.mission_clear_all_encode(*ids, value.mission_type)
    return mav.mission_set_current_encode(*ids, value.seq)


def encode(mav: Mavlink, value: Encodable) -> MavlinkMessage:
    """The pymavlink message for a typed value (packed later with ``mav``'s header).

    ESC_STATUS has no pymavlink message: use :meth:`Encoder.pack`.

    Raises:
        LinkError: ``value`` is an :class:`EscStatus`.
    """
    if isinstance(value, Heartbeat):
        return mav.heartbeat_encode(
            value.mav_type, value.autopilot, value.base_mode, value.custom_mode,
            value.system_status,
        )  # fmt: skip
    if isinstance(value, StampedAttitude):
        a = value.attitude
        return mav.attitude_encode(
            value.time_boot_ms, a.roll_rad, a.pitch_rad, a.yaw_rad,
            a.rollspeed_rad_s, a.pitchspeed_rad_s, a.yawspeed_rad_s,
        )  # fmt: skip
    if isinstance(value, StampedPosition):
        p = value.position
        return mav.local_position_ned_encode(
            value.time_boot_ms, p.x_m, p.y_m, p.z_m, p.vx_m_s, p.vy_m_s, p.vz_m_s
        )
    if isinstance(value, CommandLong):
        t = value.target
        return mav.command_long_encode(
            t.system_id, t.component_id, value.command, value.confirmation, *value.params
        )
    if isinstance(value, CommandInt):
        t = value.target
        return mav.command_int_encode(
            t.system_id, t.component_id, value.frame, value.command, 0, 0, *value.params4,
            value.x, value.y, value.z,
        )  # fmt: skip
    if isinstance(value, CommandAck):
        t = value.target
        return mav.command_ack_encode(
            value.command, value.result, 0, 0, t.system_id, t.component_id
        )
    if isinstance(value, ActuatorTarget):
        t = value.target
        return mav.set_actuator_control_target_encode(
            value.time_usec, value.group_mlx, t.system_id, t.component_id, list(value.controls)
        )
    if isinstance(value, AttitudeTarget):
        t, r = value.target, value.body_rates_frd_rad_s
        return mav.set_attitude_target_encode(
            value.time_boot_ms, t.system_id, t.component_id, value.type_mask,
            list(value.q_wxyz), r[0], r[1], r[2], value.thrust,
        )  # fmt: skip
    if isinstance(value, ParamRequestRead):
        t = value.target
        return mav.param_request_read_encode(
            t.system_id, t.component_id, _ascii(value.param_id, PARAM_ID_CHARS), value.index
        )
    if isinstance(value, ParamRequestList):
        return mav.param_request_list_encode(value.target.system_id, value.target.component_id)
    if isinstance(value, ParamSet):
        t = value.target
        return mav.param_set_encode(
            t.system_id, t.component_id, _ascii(value.param_id, PARAM_ID_CHARS), value.value,
            value.param_type,
        )  # fmt: skip
    if isinstance(value, ParamValue):
        return mav.param_value_encode(
            _ascii(value.param_id, PARAM_ID_CHARS), value.value, value.param_type,
            value.count, value.index,
        )  # fmt: skip
    if isinstance(value, SysStatus):
        return mav.sys_status_encode(
            0, 0, 0, 0, 16000, -1, -1, 0,
            min(value.errors_comm, 65535), min(value.errors_count1, 65535),
            min(value.errors_count2, 65535), min(value.errors_count3, 65535),
            min(value.errors_count4, 65535),
        )  # fmt: skip
    if isinstance(value, StatusText):
        return mav.statustext_encode(value.severity, _ascii(value.text, STATUSTEXT_MAX_CHARS))
    if isinstance(value, DebugVect):
        return mav.debug_vect_encode(
            _ascii(value.name, _NAME_CHARS), value.time_usec, value.x, value.y, value.z
        )
    if isinstance(value, NamedValueFloat):
        return mav.named_value_float_encode(
            value.time_boot_ms, _ascii(value.name, _NAME_CHARS), value.value
        )
    if isinstance(value, AutopilotVersion | ProtocolVersion | MessageInterval):
        return _encode_identity(mav, value)
    if isinstance(value, EscStatus | AvailableMode | CurrentMode):
        raise LinkError(f"{type(value).__name__} has no pymavlink message; pack it with an Encoder")
    if isinstance(value, MAP_TYPES):
        return _encode_map(mav, value)
    return _encode_mission(mav, value)


MAP_TYPES = (GlobalPosition, HomePosition, GlobalOrigin, ExtendedSysState, VfrHud, SystemHealth)
"""The map messages pymavlink's common dialect has (:func:`_encode_map`)."""


def _e7(deg: float) -> int:
    return round(deg * 1e7)


def _mm(m: float) -> int:
    return round(m * 1000.0)


def _cm_s(m_s: float) -> int:
    return max(-INT16_MAX, min(INT16_MAX, round(m_s * 100.0)))


def _encode_map(
    mav: Mavlink,
    value: GlobalPosition | HomePosition | GlobalOrigin | ExtendedSysState | VfrHud | SystemHealth,
) -> MavlinkMessage:
    """The map and flight-state messages (degrees to 1e-7 deg, m to mm, m/s to cm/s)."""
    if isinstance(value, GlobalPosition):
        vn, ve, vd = value.velocity_ned_m_s
        hdg = UINT16_MAX if value.heading_deg is None else round(value.heading_deg * 100) % 36000
        return mav.global_position_int_encode(
            value.time_boot_ms, _e7(value.lat_deg), _e7(value.lon_deg), _mm(value.alt_m),
            _mm(value.relative_alt_m), _cm_s(vn), _cm_s(ve), _cm_s(vd), hdg,
        )  # fmt: skip
    if isinstance(value, HomePosition):
        x, y, z = value.local_ned_m
        return mav.home_position_encode(
            _e7(value.lat_deg), _e7(value.lon_deg), _mm(value.alt_m), x, y, z,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, value.time_usec,
        )  # fmt: skip
    if isinstance(value, GlobalOrigin):
        return mav.gps_global_origin_encode(
            _e7(value.lat_deg), _e7(value.lon_deg), _mm(value.alt_m), value.time_usec
        )
    if isinstance(value, ExtendedSysState):
        return mav.extended_sys_state_encode(value.vtol_state, value.landed_state)
    if isinstance(value, VfrHud):
        return mav.vfr_hud_encode(
            value.airspeed_m_s, value.groundspeed_m_s, value.heading_deg % 360,
            max(0, min(100, value.throttle_pct)), value.alt_m, value.climb_m_s,
        )  # fmt: skip
    return mav.sys_status_encode(
        value.present, value.enabled, value.healthy, max(0, min(1000, value.load_permille)),
        UINT16_MAX, -1, -1, 0, min(value.errors_comm, UINT16_MAX), 0, 0, 0, 0,
    )  # fmt: skip


_ZEROS8 = [0] * 8


def _encode_identity(
    mav: Mavlink, value: AutopilotVersion | ProtocolVersion | MessageInterval
) -> MavlinkMessage:
    if isinstance(value, AutopilotVersion):
        return mav.autopilot_version_encode(
            value.capabilities, value.flight_sw_version, 0, 0, 0, _ZEROS8, _ZEROS8, _ZEROS8,
            value.vendor_id, value.product_id, value.uid,
        )  # fmt: skip
    if isinstance(value, ProtocolVersion):
        raise LinkError("PROTOCOL_VERSION has no pymavlink message; pack it with an Encoder")
    return mav.message_interval_encode(value.message_id, value.interval_us)


_V1_HEADER = struct.Struct("<BBBBBB")


def frame_as_v1(frame: bytes) -> bytes | None:
    """A MAVLink 2 frame re-packed as MAVLink 1, for a peer that speaks only MAVLink 1.

    The payload is the MAVLink 1 message's (its base fields: extensions dropped, trailing
    zeros MAVLink 2 truncated put back), with the same sequence number, sender ids and CRC
    extra. A MAVLink 1 frame is returned as it is.

    Returns:
        None when the message has no MAVLink 1 form (id above 255, or not in the MAVLink 1
        common dialect: ESC_STATUS), or the frame is signed or malformed.
    """
    if frame[:1] == bytes([_STX_V1]):
        return frame
    if len(frame) < _V2_HEADER.size + 2 or frame[0] != _STX_V2:
        return None
    _, length, incompat, _, seq, system, component, low, high = _V2_HEADER.unpack(
        frame[: _V2_HEADER.size]
    )
    msg_id = low | high << 16
    kind = mavlink1.mavlink_map.get(msg_id) if msg_id <= 255 else None
    if kind is None or incompat != 0 or len(frame) != _V2_HEADER.size + length + 2:
        return None
    size = kind.unpacker.size
    payload = frame[_V2_HEADER.size : _V2_HEADER.size + length][:size].ljust(size, b"\x00")
    header = _V1_HEADER.pack(_STX_V1, size, seq, system, component, msg_id)
    crc = mavlink2.x25crc(header[1:] + payload)
    crc.accumulate(bytes([kind.crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


def is_unverified(msg: MavlinkMessage) -> bool:
    """Whether a received message is of an id pymavlink does not know (``MAVLink_unknown``):
    without its CRC extra its checksum was not checked, so any bytes that look like a frame
    header give one."""
    return isinstance(msg, mavlink2.MAVLink_unknown)


def is_v1(msg: MavlinkMessage) -> bool:
    """Whether a received message came in a MAVLink 1 frame."""
    return bool(msg.get_msgbuf()[:1] == _STX_V1_BYTE)


def frame_of(msg: MavlinkMessage) -> bytes:
    """The frame a received message came in, as it was on the wire (signature included)."""
    return bytes(msg.get_msgbuf())


def is_signed(msg: MavlinkMessage) -> bool:
    """Whether a received message was signed and its signature verified with the link's key.

    True only for a message an endpoint with signing on (``link.gcs_signing`` /
    ``link.vehicle_signing``, :mod:`offboard.io.link_signing`) checked and accepted as signed:
    good signature, fresh timestamp. False for a message accepted unsigned (the link's
    allow-list, or signing off), and for anything parsed elsewhere (our parsers carry no
    key, so pymavlink never marks a message signed by itself).
    """
    return bool(getattr(msg, "_signed", False))


def mark_signed(msg: MavlinkMessage, link_id: int) -> None:
    """Record on a received message that its signature was verified (see :func:`is_signed`);
    pymavlink's own ``_signed`` / ``_link_id`` attributes, read by ``get_signed()``."""
    msg._signed = True
    msg._link_id = link_id


_ACTUATOR_TARGET = mavlink2.MAVLink_set_actuator_control_target_message
_ATTITUDE_TARGET = mavlink2.MAVLink_set_attitude_target_message
_ACTUATOR_TARGET_CRC_EXTRA = bytes([_ACTUATOR_TARGET.crc_extra])
_ATTITUDE_TARGET_CRC_EXTRA = bytes([_ATTITUDE_TARGET.crc_extra])
_CRC = struct.Struct("<H")


def _setpoint_frame(mav: Mavlink, value: ActuatorTarget | AttitudeTarget) -> bytes:
    """The unsigned MAVLink 2 frame of a command (SET_ACTUATOR_CONTROL_TARGET or
    SET_ATTITUDE_TARGET) with ``mav``'s header, byte for byte what pymavlink's encode and
    pack give (its struct, its zero trimming, its CRC), without building its message."""
    t = value.target
    if isinstance(value, ActuatorTarget):
        c = value.controls
        msg_id, crc_extra = _ACTUATOR_TARGET.id, _ACTUATOR_TARGET_CRC_EXTRA
        payload = _ACTUATOR_TARGET.unpacker.pack(
            value.time_usec, c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7],
            value.group_mlx, t.system_id, t.component_id,
        )  # fmt: skip
    else:
        q, r = value.q_wxyz, value.body_rates_frd_rad_s
        msg_id, crc_extra = _ATTITUDE_TARGET.id, _ATTITUDE_TARGET_CRC_EXTRA
        payload = _ATTITUDE_TARGET.unpacker.pack(
            value.time_boot_ms, q[0], q[1], q[2], q[3], r[0], r[1], r[2], value.thrust,
            t.system_id, t.component_id, value.type_mask,
        )  # fmt: skip
    payload = payload.rstrip(b"\x00") or payload[:1]  # (MAVLink 2: trailing zeros cut, 1 kept)
    frame = _V2_HEADER.pack(
        _STX_V2, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
        msg_id & 0xFFFF, msg_id >> 16,
    ) + payload  # fmt: skip
    out: bytes = frame + _CRC.pack(x25_crc(frame[1:] + crc_extra))
    return out


class Encoder:
    """Packs typed values (and pymavlink messages) into MAVLink 2 frames.

    The header's sender is, in order: the ``sender`` given to :meth:`pack`, the value's own
    ``source`` if it has one, else the encoder's ids. The sequence number advances with
    every frame.

    Args:
        system_id, component_id: the encoder's own ids (set explicitly, never 255/0).
    """

    def __init__(self, system_id: int, component_id: int):
        self.mav: Mavlink = new_mavlink(system_id, component_id)
        self.identity = Peer(system_id, component_id)

    def pack(self, value: Encodable, sender: Peer | None = None) -> bytes:
        """One frame for ``value``.

        Raises:
            LinkError: the frame cannot be built (a hand-built one while signing).
        """
        if sender is None:
            sender = getattr(value, "source", None)
        mav = self.mav
        if sender is not None:
            mav.srcSystem, mav.srcComponent = sender.system_id, sender.component_id
        try:
            if isinstance(value, ActuatorTarget | AttitudeTarget) and not mav.signing.sign_outgoing:
                return self._advance(_setpoint_frame(mav, value))
            if isinstance(value, EscStatus):
                return self._advance(self._esc_status(value))
            if isinstance(value, AvailableMode | CurrentMode):
                return self._advance(self._mode_frame(value))
            if isinstance(value, ProtocolVersion):
                return self._advance(self._protocol_version(value))
            return self._advance(bytes(encode(mav, value).pack(mav)))
        finally:
            mav.srcSystem, mav.srcComponent = self.identity.system_id, self.identity.component_id

    def pack_mavlink(self, msg: MavlinkMessage) -> bytes:
        """One frame for a pymavlink message built with :attr:`mav` (the ground-side client's
        raw path)."""
        return self._advance(bytes(msg.pack(self.mav)))

    def _advance(self, frame: bytes) -> bytes:
        self.mav.seq = (self.mav.seq + 1) % 256
        return frame

    def _mode_frame(self, value: AvailableMode | CurrentMode) -> bytes:
        """AVAILABLE_MODES or CURRENT_MODE (development dialect), built by hand."""
        if isinstance(value, CurrentMode):
            payload = _CURRENT_MODE_PAYLOAD.pack(
                value.custom_mode, value.intended_custom_mode, value.standard_mode
            )
            return _frame_v2(self.mav, MSG_ID_CURRENT_MODE, CURRENT_MODE_CRC_EXTRA, payload)
        payload = _AVAILABLE_MODES_PAYLOAD.pack(
            value.custom_mode, value.properties, value.number_modes, value.mode_index,
            value.standard_mode, _ascii(value.mode_name, MODE_NAME_CHARS - 1),
        )  # fmt: skip
        return _frame_v2(self.mav, MSG_ID_AVAILABLE_MODES, AVAILABLE_MODES_CRC_EXTRA, payload)

    def _protocol_version(self, value: ProtocolVersion) -> bytes:
        payload = _PROTOCOL_VERSION_PAYLOAD.pack(
            value.version, value.min_version, value.max_version, *_ZEROS8, *_ZEROS8
        )
        return _frame_v2(self.mav, MSG_ID_PROTOCOL_VERSION, PROTOCOL_VERSION_CRC_EXTRA, payload)

    def _esc_status(self, value: EscStatus) -> bytes:
        payload = _ESC_STATUS_PAYLOAD.pack(value.time_usec, *value.rpm, *([0.0] * 8), value.index)
        return _frame_v2(self.mav, MSG_ID_ESC_STATUS, ESC_STATUS_CRC_EXTRA, payload)


__all__ = [
    "DECODERS",
    "EXTENSIONS",
    "GCS_REQUESTS",
    "VEHICLE_INPUTS",
    "VEHICLE_TELEMETRY",
    "DatagramParser",
    "Decoded",
    "Encodable",
    "Encoder",
    "Inbound",
    "Mavlink",
    "MavlinkMessage",
    "ParsedDatagram",
    "StreamParser",
    "decode_actuator_target",
    "decode_attitude",
    "decode_command_ack",
    "decode_command_int",
    "decode_command_long",
    "decode_datagram",
    "decode_esc_status",
    "decode_heartbeat",
    "decode_local_position",
    "decode_message",
    "decode_mission_reply",
    "decode_parsed",
    "decode_setup_signing",
    "decode_statustext",
    "decode_unknown_esc_status",
    "encode",
    "frame_as_v1",
    "frame_of",
    "is_signed",
    "is_unverified",
    "is_v1",
    "mark_signed",
    "new_mavlink",
    "parse_datagram",
    "raw_frame",
    "raw_from_float_item",
    "raw_from_int_item",
    "read_extensions",
    "sender_ids",
    "source_of",
    "with_extensions",
]
