"""MAVLink endpoints of the daemon: the only importer of pymavlink in ``offboard`` (missions aside).

Messages are decoded once, here, into frozen dataclasses whose every field is validated: a
message with a non-finite or out-of-range field raises :class:`MessageError` and is never
applied. Messages are encoded here on the way out, always with our own system and component
ids (pymavlink defaults to 255/0) and MAVLink 2 of the common dialect.

Endpoints are plain non-blocking UDP sockets with one pymavlink parser each, so the daemon
can ``select`` on several of them and time a datagram from arrival to departure:

* ``udpout:HOST:PORT`` sends to HOST:PORT (from an ephemeral port) and hears the replies;
  the daemon must talk first so that the peer learns its address;
* ``udpin:HOST:PORT`` binds HOST:PORT and answers whoever sent to it (up to
  :data:`MAX_PEERS` peers, most recent first). Port 0 binds an ephemeral port.
"""

from __future__ import annotations

import errno
import math
import socket
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, BinaryIO, Literal

from pymavlink.dialects.v20 import common as mavlink2

from offboard.core.frames import AttitudeFRD, LocalPositionNED
from offboard.errors import LinkError, MessageError

MAX_PEERS = 8
SO_TIMESTAMPNS = 35
"""Linux ``SO_TIMESTAMPNS`` (= ``SCM_TIMESTAMPNS``; the socket module does not export it)."""
_TIMESPEC = struct.Struct("@ll")
MAX_DATAGRAM_BYTES = 65535
MAX_POSITION_M = 1.0e6
MAX_VELOCITY_M_S = 1.0e3
MAX_BODY_RATE_RAD_S = 100.0
ANGLE_SLACK_RAD = 1.0e-3

MSG_ID_ATTITUDE = mavlink2.MAVLINK_MSG_ID_ATTITUDE
MSG_ID_LOCAL_POSITION_NED = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MAV_CMD_COMPONENT_ARM_DISARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_SET_MESSAGE_INTERVAL = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_RESULT_ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
MAV_RESULT_UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED
MAV_RESULT_DENIED = mavlink2.MAV_RESULT_DENIED
MAV_STATE_STANDBY = mavlink2.MAV_STATE_STANDBY
MAV_STATE_ACTIVE = mavlink2.MAV_STATE_ACTIVE
MAV_STATE_CRITICAL = mavlink2.MAV_STATE_CRITICAL
MAV_STATE_EMERGENCY = mavlink2.MAV_STATE_EMERGENCY
MAV_STATE_BOOT = mavlink2.MAV_STATE_BOOT

FORWARDED_TO_GCS = frozenset(
    {
        mavlink2.MAVLINK_MSG_ID_HEARTBEAT,
        mavlink2.MAVLINK_MSG_ID_ATTITUDE,
        mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        mavlink2.MAVLINK_MSG_ID_SYS_STATUS,
        mavlink2.MAVLINK_MSG_ID_STATUSTEXT,
        291,  # ESC_STATUS (development dialect; relayed as raw bytes)
    }
)
"""Vehicle messages relayed, unchanged, to ground stations."""

GCS_ROUTED_TYPES = frozenset(
    {
        "COMMAND_LONG",
        "COMMAND_INT",
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_ACK",
        "MISSION_CLEAR_ALL",
        "MISSION_SET_CURRENT",
    }
)
"""GCS message types handed to the daemon's GCS handler."""

MavlinkMessage = Any
"""A pymavlink message object (pymavlink ships no type information)."""


@dataclass(frozen=True)
class UdpUrl:
    """A parsed endpoint URL.

    Attributes:
        mode: ``udpin`` (bind and answer) or ``udpout`` (send to a fixed address).
        host: IPv4 address or host name.
        port: UDP port (0 with ``udpin``: an ephemeral one).
    """

    mode: Literal["udpin", "udpout"]
    host: str
    port: int


def parse_url(url: str) -> UdpUrl:
    """Parse ``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` (``udp:`` is ``udpin:``).

    Raises:
        LinkError: anything else, naming the URL.
    """
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in ("udp", "udpin", "udpout") or not parts[1]:
        raise LinkError(f"unsupported MAVLink URL {url!r} (expected udpin:HOST:PORT or udpout:...)")
    try:
        port = int(parts[2])
    except ValueError:
        raise LinkError(f"bad port in MAVLink URL {url!r}") from None
    mode: Literal["udpin", "udpout"] = "udpout" if parts[0] == "udpout" else "udpin"
    if not (0 <= port <= 65535) or (mode == "udpout" and port == 0):
        raise LinkError(f"port out of range in MAVLink URL {url!r}")
    return UdpUrl(mode, parts[1], port)


# ---------------------------------------------------------------------------- decoded values


@dataclass(frozen=True)
class Heartbeat:
    """A validated HEARTBEAT.

    Attributes:
        system_id, component_id: the sender.
        mav_type, autopilot, base_mode, custom_mode, system_status: the fields.
    """

    system_id: int
    component_id: int
    mav_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        """MAV_MODE_FLAG_SAFETY_ARMED is set."""
        return bool(self.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


@dataclass(frozen=True)
class StampedAttitude:
    """ATTITUDE with its ``time_boot_ms`` (vehicle clock, ms)."""

    time_boot_ms: int
    attitude: AttitudeFRD


@dataclass(frozen=True)
class StampedPosition:
    """LOCAL_POSITION_NED with its ``time_boot_ms`` (vehicle clock, ms)."""

    time_boot_ms: int
    position: LocalPositionNED


@dataclass(frozen=True)
class CommandAck:
    """COMMAND_ACK: which command and the MAV_RESULT."""

    command: int
    result: int


@dataclass(frozen=True)
class StatusText:
    """STATUSTEXT from the vehicle: MAV_SEVERITY and text."""

    severity: int
    text: str


VehicleMessage = Heartbeat | StampedAttitude | StampedPosition | CommandAck | StatusText


def _finite(name: str, value: float, limit: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise MessageError(f"{name} is not finite ({v})")
    if abs(v) > limit:
        raise MessageError(f"{name} = {v:.6g} outside +-{limit:.6g}")
    return v


def decode_attitude(msg: MavlinkMessage) -> StampedAttitude:
    """ATTITUDE (#30) -> :class:`StampedAttitude`.

    Raises:
        MessageError: a non-finite field, an angle outside its range (roll and yaw +-pi,
            pitch +-pi/2) or a body rate beyond 100 rad/s.
    """
    pi = math.pi + ANGLE_SLACK_RAD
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
        system_id=int(msg.get_srcSystem()),
        component_id=int(msg.get_srcComponent()),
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
    return CommandAck(command=int(msg.command), result=result)


def decode_statustext(msg: MavlinkMessage) -> StatusText:
    """STATUSTEXT (#253) -> :class:`StatusText` (text stripped of NULs and non-printables)."""
    raw = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
    text = "".join(c for c in raw.rstrip("\0") if c.isprintable())
    return StatusText(severity=max(0, min(7, int(msg.severity))), text=text)


_DECODERS: dict[str, Callable[[MavlinkMessage], VehicleMessage]] = {
    "ATTITUDE": decode_attitude,
    "LOCAL_POSITION_NED": decode_local_position,
    "HEARTBEAT": decode_heartbeat,
    "COMMAND_ACK": decode_command_ack,
    "STATUSTEXT": decode_statustext,
}


def decode_vehicle_message(msg: MavlinkMessage) -> VehicleMessage | None:
    """The typed value of a vehicle message, or None for a type the daemon does not use.

    Raises:
        MessageError: the message is of a used type but has an invalid field.
    """
    decoder = _DECODERS.get(msg.get_type())
    if decoder is None:
        return None
    return decoder(msg)


# --------------------------------------------------------------------------------- endpoint


@dataclass
class LinkCounters:
    """Traffic counters of one endpoint."""

    rx_datagrams: int = 0
    rx_messages: int = 0
    rx_bad: int = 0
    tx_messages: int = 0
    tx_errors: int = 0


def _reset_parser(mav: MavlinkMessage) -> None:
    """Drop any partial frame: a UDP datagram carries whole messages, never half of one."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False


class UdpEndpoint:
    """One MAVLink 2 endpoint on a non-blocking UDP socket.

    Args:
        url: ``udpin:HOST:PORT`` or ``udpout:HOST:PORT``.
        system_id, component_id: our identity, stamped on everything we send.
        tlog: optional binary file receiving every datagram in and out, tlog format (a
            big-endian 64-bit microsecond wall-clock stamp before each message).

    Raises:
        LinkError: the URL is bad or the socket cannot be opened.
    """

    def __init__(
        self, url: str, system_id: int, component_id: int, tlog: BinaryIO | None = None
    ) -> None:
        self.url = parse_url(url)
        self.system_id = system_id
        self.component_id = component_id
        self.counters = LinkCounters()
        self._tlog = tlog
        self.mav: MavlinkMessage = mavlink2.MAVLink(None, system_id, component_id)
        self._parser: MavlinkMessage = mavlink2.MAVLink(None, system_id, component_id)
        self._parser.robust_parsing = True
        self._peers: list[tuple[str, int]] = []
        try:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.setblocking(False)
            if self.url.mode == "udpin":
                self._sock.bind((self.url.host, self.url.port))
            else:
                self._peers = [(socket.gethostbyname(self.url.host), self.url.port)]
                self._sock.bind(("0.0.0.0", 0))
        except OSError as err:
            raise LinkError(f"cannot open {url}: {err.strerror or err}") from err
        self._cmsg_size = 0
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            self._cmsg_size = socket.CMSG_SPACE(_TIMESPEC.size)
        except OSError:
            self.kernel_timestamps = False
        else:
            self.kernel_timestamps = True

    @property
    def local_port(self) -> int:
        """The UDP port we are bound to."""
        port: int = self._sock.getsockname()[1]
        return port

    @property
    def peers(self) -> tuple[tuple[str, int], ...]:
        """Addresses we send to."""
        return tuple(self._peers)

    def fileno(self) -> int:
        """The socket's descriptor, for ``select``."""
        return self._sock.fileno()

    def receive(self) -> list[tuple[MavlinkMessage, int]]:
        """Every message waiting on the socket with its arrival time (see :meth:`receive_timed`)."""
        return [(msg, arrival_ns) for msg, arrival_ns, _ in self.receive_timed()]

    def receive_timed(self) -> list[tuple[MavlinkMessage, int, int]]:
        """Every message waiting on the socket: (message, arrival ns, read ns).

        Both times are on the ``time.time_ns`` clock: the arrival is the kernel's receive
        timestamp of the datagram where the system gives one (Linux ``SO_TIMESTAMPNS``), else
        the time ``recvmsg`` returned, which is the read time. Garbage, bad CRCs and truncated
        frames are counted in ``counters.rx_bad`` and dropped.
        """
        out: list[tuple[MavlinkMessage, int, int]] = []
        while True:
            try:
                data, ancillary, _, addr = self._sock.recvmsg(MAX_DATAGRAM_BYTES, self._cmsg_size)
            except BlockingIOError:
                return out
            except OSError as err:  # e.g. ECONNREFUSED from an ICMP error: nothing to read
                if err.errno in (errno.ECONNREFUSED, errno.ECONNRESET):
                    continue
                raise LinkError(f"{self.url.mode}:{self.url.port}: receive failed: {err}") from err
            read_ns = arrival_ns = time.time_ns()
            for level, kind, payload in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = _TIMESPEC.unpack_from(payload)
                    arrival_ns = sec * 1_000_000_000 + nsec
            self.counters.rx_datagrams += 1
            if self.url.mode == "udpin":
                self._learn_peer(addr)
            if self._tlog is not None:
                self._write_tlog(data)
            try:
                messages = self._parser.parse_buffer(data) or []
            except mavlink2.MAVError:
                messages = []
                self.counters.rx_bad += 1
            _reset_parser(self._parser)
            for msg in messages:
                if msg.get_type() == "BAD_DATA":
                    self.counters.rx_bad += 1
                    continue
                self.counters.rx_messages += 1
                out.append((msg, arrival_ns, read_ns))

    def _learn_peer(self, addr: tuple[str, int]) -> None:
        if self._peers and self._peers[0] == addr:
            return
        if addr in self._peers:
            self._peers.remove(addr)
        self._peers.insert(0, addr)
        del self._peers[MAX_PEERS:]

    def _write_tlog(self, data: bytes) -> None:
        if self._tlog is not None:
            self._tlog.write(struct.pack(">Q", time.time_ns() // 1000) + data)

    def send(self, msg: MavlinkMessage) -> bool:
        """Pack ``msg`` with our ids and send it to every peer; False if nobody got it."""
        return self.send_bytes(msg.pack(self.mav))

    def send_bytes(self, data: bytes) -> bool:
        """Send an already packed message (e.g. a relayed one) to every peer."""
        delivered = False
        for peer in self._peers:
            try:
                self._sock.sendto(data, peer)
            except OSError:
                self.counters.tx_errors += 1
                continue
            delivered = True
        if delivered:
            self.counters.tx_messages += 1
            if self._tlog is not None:
                self._write_tlog(data)
        return delivered

    def close(self) -> None:
        """Close the socket (and the tlog, which the endpoint owns)."""
        self._sock.close()
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None


# ---------------------------------------------------------------------------------- encoders


class VehicleLink:
    """The daemon's link to the vehicle: typed sends and receives.

    Args:
        endpoint: the UDP endpoint (our ids set on it).
        vehicle_system_id, vehicle_component_id: the vehicle we accept from and command.
    """

    def __init__(self, endpoint: UdpEndpoint, vehicle_system_id: int, vehicle_component_id: int):
        self.endpoint = endpoint
        self.vehicle_system_id = vehicle_system_id
        self.vehicle_component_id = vehicle_component_id
        self._mav = endpoint.mav
        self.rejected = 0
        self.foreign = 0
        self.last_rejection = ""
        self._unacknowledged: dict[tuple[int, tuple[float, ...]], int] = {}
        """Sends of each (command, params) since the command's last COMMAND_ACK."""

    def fileno(self) -> int:
        """Descriptor for ``select``."""
        return self.endpoint.fileno()

    def receive(self) -> list[tuple[MavlinkMessage, VehicleMessage | None, int, int]]:
        """Messages from our vehicle: (raw, decoded or None if unused, arrival ns, read ns).

        Messages from other systems or components are counted in ``foreign`` and dropped;
        messages with invalid fields are counted in ``rejected`` and dropped.
        """
        out: list[tuple[MavlinkMessage, VehicleMessage | None, int, int]] = []
        for msg, arrival_ns, read_ns in self.endpoint.receive_timed():
            if (
                msg.get_srcSystem() != self.vehicle_system_id
                or msg.get_srcComponent() != self.vehicle_component_id
            ):
                self.foreign += 1
                continue
            try:
                value = decode_vehicle_message(msg)
            except MessageError as err:
                self.rejected += 1
                self.last_rejection = str(err)
                continue
            if isinstance(value, CommandAck):
                for key in [k for k in self._unacknowledged if k[0] == value.command]:
                    del self._unacknowledged[key]
            out.append((msg, value, arrival_ns, read_ns))
        return out

    def send_heartbeat(self, system_status: int) -> bool:
        """Our HEARTBEAT: MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, a MAV_STATE."""
        return self.endpoint.send(heartbeat_message(self._mav, system_status))

    def send_command_long(self, command: int, params: Sequence[float]) -> bool:
        """COMMAND_LONG to the vehicle with up to 7 params (zeros after).

        ``confirmation`` counts the re-sends of the same command and params since the
        command's last COMMAND_ACK (0 the first time), as the command protocol asks of a
        retransmission.
        """
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        key = (command, tuple(p[:7]))
        confirmation = self._unacknowledged.get(key, 0)
        self._unacknowledged[key] = min(confirmation + 1, 255)
        msg = self._mav.command_long_encode(
            self.vehicle_system_id, self.vehicle_component_id, command, confirmation, *p[:7]
        )
        return self.endpoint.send(msg)

    def request_message_interval(self, message_id: int, rate_hz: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL for ``message_id`` at ``rate_hz``."""
        return self.send_command_long(MAV_CMD_SET_MESSAGE_INTERVAL, [message_id, 1e6 / rate_hz])

    def send_arm(self, arm: bool) -> bool:
        """MAV_CMD_COMPONENT_ARM_DISARM (param1 1 arms, 0 disarms)."""
        return self.send_command_long(MAV_CMD_COMPONENT_ARM_DISARM, [1.0 if arm else 0.0])

    def send_actuator_controls(self, time_usec: int, group_mlx: int, controls: list[float]) -> bool:
        """SET_ACTUATOR_CONTROL_TARGET (#139) to the vehicle (8 controls)."""
        msg = self._mav.set_actuator_control_target_encode(
            time_usec, group_mlx, self.vehicle_system_id, self.vehicle_component_id, controls
        )
        return self.endpoint.send(msg)

    def send_statustext(self, severity: int, text: str) -> bool:
        """STATUSTEXT (50 characters at most)."""
        return self.endpoint.send(statustext_message(self._mav, severity, text))


def heartbeat_message(mav: MavlinkMessage, system_status: int) -> MavlinkMessage:
    """Our HEARTBEAT (onboard controller, no autopilot) with MAV_STATE ``system_status``."""
    return mav.heartbeat_encode(
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, system_status
    )


def statustext_message(mav: MavlinkMessage, severity: int, text: str) -> MavlinkMessage:
    """A STATUSTEXT, the text cut to the 50 bytes MAVLink carries."""
    return mav.statustext_encode(severity, text.encode("ascii", "replace")[:50])


class GcsLink:
    """The daemon's ground-station endpoint: relays vehicle telemetry, routes GCS requests.

    Args:
        endpoint: the UDP endpoint (usually ``udpin``).
        system_id: our system id (GCS requests for other systems are ignored).
    """

    def __init__(self, endpoint: UdpEndpoint, system_id: int):
        self.endpoint = endpoint
        self.system_id = system_id
        self.mav: MavlinkMessage = endpoint.mav

    def fileno(self) -> int:
        """Descriptor for ``select``."""
        return self.endpoint.fileno()

    def receive(self) -> list[MavlinkMessage]:
        """GCS messages for our system that the GCS handler should see."""
        out = []
        for msg, _, _ in self.endpoint.receive_timed():
            if msg.get_type() not in GCS_ROUTED_TYPES:
                continue
            target = getattr(msg, "target_system", 0)
            if target in (0, self.system_id):
                out.append(msg)
        return out

    def relay(self, msg: MavlinkMessage) -> bool:
        """Forward a vehicle message unchanged (its own ids) if it is one GCSs want."""
        if msg.get_msgId() not in FORWARDED_TO_GCS or not self.endpoint.peers:
            return False
        return self.endpoint.send_bytes(bytes(msg.get_msgbuf()))

    def send(self, msg: MavlinkMessage) -> bool:
        """Send a message built with :attr:`mav` (our ids)."""
        if not self.endpoint.peers:
            return False
        return self.endpoint.send(msg)

    def send_heartbeat(self, system_status: int) -> bool:
        """Our HEARTBEAT on the GCS link."""
        return self.send(heartbeat_message(self.mav, system_status))

    def send_statustext(self, severity: int, text: str) -> bool:
        """STATUSTEXT to ground stations."""
        return self.send(statustext_message(self.mav, severity, text))

    def send_solver_telemetry(
        self, time_usec: int, solve_time_ms: float, slack: float, status_code: int
    ) -> bool:
        """DEBUG_VECT ``mpc``: x = solve time (ms), y = slack (rad or m), z = ladder rung."""
        if not self.endpoint.peers:
            return False
        msg = self.mav.debug_vect_encode(b"mpc", time_usec, solve_time_ms, slack, status_code)
        return self.endpoint.send(msg)

    def send_named_value(self, time_boot_ms: int, name: str, value: float) -> bool:
        """NAMED_VALUE_FLOAT (name cut to 10 characters)."""
        if not self.endpoint.peers:
            return False
        msg = self.mav.named_value_float_encode(time_boot_ms, name.encode()[:10], value)
        return self.endpoint.send(msg)

    def send_command_ack(self, command: int, result: int, target: MavlinkMessage) -> bool:
        """COMMAND_ACK for a request ``target`` (a COMMAND_LONG) from a GCS."""
        msg = self.mav.command_ack_encode(
            command, result, 0, 0, target.get_srcSystem(), target.get_srcComponent()
        )
        return self.send(msg)


__all__ = [
    "FORWARDED_TO_GCS",
    "GCS_ROUTED_TYPES",
    "CommandAck",
    "GcsLink",
    "Heartbeat",
    "LinkCounters",
    "StampedAttitude",
    "StampedPosition",
    "StatusText",
    "UdpEndpoint",
    "UdpUrl",
    "VehicleLink",
    "VehicleMessage",
    "decode_attitude",
    "decode_command_ack",
    "decode_heartbeat",
    "decode_local_position",
    "decode_statustext",
    "decode_vehicle_message",
    "parse_url",
]
