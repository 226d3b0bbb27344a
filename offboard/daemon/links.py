"""The daemon's two link roles over an :class:`~offboard.io.endpoint.Endpoint`: vehicle and GCS.

Both speak only :mod:`offboard.mavlink.messages` values; :mod:`offboard.mavlink.codec` decodes
(validating) and encodes. A message with an invalid field is counted and dropped, never
handed on.

The vehicle link also types ESC_STATUS into :class:`MeasuredRotors`: rotor speeds of motors
1..4 in rad/s, read from the ESC slots ``daemon.motor_channels`` names (slot
``channel - index`` of the ESC_STATUS whose ``index`` block holds the channels; the four
channels must lie in one block of four), each checked finite and within 0..2x the motor's
maximum speed, else the message is counted in ``rejected``.

The GCS link applies the authorisation policy (:mod:`offboard.core.authority`) to every
message, once, before any handler sees it: a write (mission upload, command, PARAM_SET) from
a sender the policy does not trust comes out of :meth:`GcsLink.receive` as :class:`Refused`,
for the daemon to answer DENIED (:mod:`offboard.daemon.refusals`); a trusted sender's address
is kept in the endpoint's peer table against floods (:meth:`Endpoint.trust`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

from offboard.core.authority import DEFAULT_ALLOWED_SYSIDS, GcsAuthority, Kind, kind_of
from offboard.daemon.stream_rates import MSG_ID_DEBUG_VECT, MSG_ID_NAMED_VALUE_FLOAT, StreamRates
from offboard.errors import MessageError
from offboard.io.endpoint import Endpoint
from offboard.mavlink.codec import (
    GCS_REQUESTS,
    VEHICLE_TELEMETRY,
    Encodable,
    decode_datagram,
    decode_message,
    decode_setup_signing,
    decode_unknown_esc_status,
    is_signed,
    raw_frame,
    sender_ids,
)
from offboard.mavlink.messages import (
    ActuatorTarget,
    CommandAck,
    CommandInt,
    CommandLong,
    DebugVect,
    EscStatus,
    Heartbeat,
    NamedValueFloat,
    Peer,
    RawFrame,
    StampedAttitude,
    StampedPosition,
    StatusText,
)
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_TYPE_ONBOARD_CONTROLLER,
    MSG_ID_ATTITUDE,
    MSG_ID_ESC_STATUS,
    MSG_ID_HEARTBEAT,
    MSG_ID_LOCAL_POSITION_NED,
    MSG_ID_STATUSTEXT,
    MSG_ID_SYS_STATUS,
)
from offboard.mavlink.messages.map import MSG_ID_BATTERY_STATUS
from offboard.mavlink.messages.mission import Incoming
from offboard.mavlink.messages.param import (
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
)
from offboard.mavlink.messages.setpoint import BODY_RATES_MASK, AttitudeTarget
from offboard.mavlink.messages.signing import MSG_ID_SETUP_SIGNING, SetupSigning

FORWARDED_TO_GCS = frozenset(
    {
        MSG_ID_HEARTBEAT,
        MSG_ID_ATTITUDE,
        MSG_ID_LOCAL_POSITION_NED,
        MSG_ID_SYS_STATUS,
        MSG_ID_STATUSTEXT,
        MSG_ID_ESC_STATUS,  # development dialect; relayed as raw bytes
        MSG_ID_BATTERY_STATUS,  # when the vehicle has a battery monitor
    }
)
"""Vehicle messages relayed, unchanged (but the HEARTBEAT's mode flag, see
:meth:`GcsLink.relay`), to ground stations."""

GCS_ROUTED_TYPES = GCS_REQUESTS
"""GCS message types the daemon decodes (parameter requests go to its parameter service,
the rest to the session or the GCS handler)."""

_IDENTITY_WXYZ = (1.0, 0.0, 0.0, 0.0)
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
"""One revolution a minute in rad/s."""
ESC_LIMIT_FACTOR = 2.0
"""A measured rotor speed above this many times the motor's maximum is refused."""


@dataclass(frozen=True)
class MeasuredRotors:
    """Rotor speeds the vehicle measured (ESC_STATUS), in the model's motor order.

    Attributes:
        time_usec: the vehicle's stamp of the measurement, us.
        rad_s: motors 1..4 (front, right, rear, left), rad/s.
    """

    time_usec: int
    rad_s: tuple[float, float, float, float]


VehicleMessage = (
    Heartbeat
    | StampedAttitude
    | StampedPosition
    | CommandAck
    | StatusText
    | MeasuredRotors
    | ParamValue
)
"""What the daemon types from its vehicle."""
GcsRequest = CommandLong | CommandInt | Incoming
"""What the daemon's GCS handler receives."""
GcsInbound = GcsRequest | ParamRequestRead | ParamRequestList | ParamSet
"""What the daemon takes from ground stations (parameter requests go to its parameter
service, :mod:`offboard.daemon.params`; the rest to the session or the GCS handler)."""


@dataclass(frozen=True)
class Refused:
    """A ground-station message the authorisation policy refused.

    Attributes:
        value: the message (its ``source`` is who asked).
        kind: what it asked (a mission write, a command, a parameter write).
        reason: why, e.g. ``command from sysid 200: not authorised``.
    """

    value: GcsInbound
    kind: Kind
    reason: str


def _our_heartbeat(
    source: Peer, system_status: int, base_mode: int = 0, custom_mode: int = 0
) -> Heartbeat:
    """Our HEARTBEAT (onboard controller, no autopilot): MAV_STATE ``system_status``, the
    session state in ``custom_mode`` and the vehicle's armed flag in ``base_mode``."""
    return Heartbeat(
        source,
        MAV_TYPE_ONBOARD_CONTROLLER,
        MAV_AUTOPILOT_INVALID,
        base_mode,
        custom_mode,
        system_status,
    )


class VehicleLink:
    """The daemon's link to the vehicle: typed sends and receives.

    Args:
        endpoint: the endpoint (UDP, TCP or serial; our ids set on it).
        vehicle_system_id, vehicle_component_id: the vehicle we accept from and command.

    ESC_STATUS is relayed only until :meth:`measure_rotors` says where the motors are.
    """

    def __init__(self, endpoint: Endpoint, vehicle_system_id: int, vehicle_component_id: int):
        self.endpoint = endpoint
        self.vehicle_system_id = vehicle_system_id
        self.vehicle_component_id = vehicle_component_id
        self.vehicle = Peer(vehicle_system_id, vehicle_component_id)
        self.rejected = 0
        self.foreign = 0
        self.last_rejection = ""
        self._unacknowledged: dict[tuple[int, tuple[float, ...]], int] = {}
        """Sends of each (command, params) since the command's last COMMAND_ACK."""
        self._esc_index = 0
        self._esc_slots: tuple[int, ...] = (0, 1, 2, 3)
        self._esc_limits_rad_s: tuple[float, ...] | None = None
        """Refusal limit per motor, rad/s; None: ESC_STATUS is not typed."""

    def measure_rotors(
        self, motor_channels: Sequence[int], motor_max_rad_s: Sequence[float]
    ) -> bool:
        """Type ESC_STATUS into :class:`MeasuredRotors` from now on.

        Args:
            motor_channels: actuator output of motors 1..4 (``daemon.motor_channels``).
            motor_max_rad_s: maximum speed of motors 1..4, rad/s (twice it is refused).

        Returns:
            False (and ESC_STATUS stays relayed only) if the channels do not lie in one
            ESC_STATUS block of four.
        """
        channels = [int(c) for c in motor_channels]
        block = min(channels) // 4 * 4
        slots = tuple(c - block for c in channels)
        if max(slots) >= 4:
            self._esc_limits_rad_s = None
            return False
        self._esc_index, self._esc_slots = block, slots
        self._esc_limits_rad_s = tuple(ESC_LIMIT_FACTOR * float(m) for m in motor_max_rad_s)
        return True

    def fileno(self) -> int:
        """Descriptor for ``select`` now (a stream endpoint's changes when it reconnects)."""
        return self.endpoint.fileno()

    def receive(self) -> list[tuple[RawFrame, VehicleMessage | None, int, int]]:
        """Messages from our vehicle: (frame, decoded or None if unused, arrival ns, read ns).

        Messages from other systems or components are counted in ``foreign`` and dropped;
        messages with invalid fields are counted in ``rejected`` and dropped.
        """
        out: list[tuple[RawFrame, VehicleMessage | None, int, int]] = []
        for msg, arrival_ns, read_ns in self.endpoint.receive_timed():
            if sender_ids(msg) != (self.vehicle_system_id, self.vehicle_component_id):
                self.foreign += 1
                continue
            try:
                # VEHICLE_TELEMETRY decodes to nothing else (no isinstance: the latency path)
                value = cast("VehicleMessage | None", decode_message(msg, VEHICLE_TELEMETRY))
                if value is None and self._esc_limits_rad_s is not None:
                    value = self._rotors(decode_unknown_esc_status(msg))
            except MessageError as err:
                self.rejected += 1
                self.last_rejection = str(err)
                continue
            if isinstance(value, CommandAck):
                for key in [k for k in self._unacknowledged if k[0] == value.command]:
                    del self._unacknowledged[key]
            out.append((raw_frame(msg), value, arrival_ns, read_ns))
        return out

    def _rotors(self, esc: EscStatus | None) -> MeasuredRotors | None:
        """Motor speeds from an ESC_STATUS of our channels' block (None: not one).

        Raises:
            MessageError: a speed is not finite or outside 0..2x the motor's maximum.
        """
        limits = self._esc_limits_rad_s
        if esc is None or limits is None or esc.index != self._esc_index:
            return None
        w = [esc.rpm[slot] * RPM_TO_RAD_S for slot in self._esc_slots]
        for motor, (value, limit) in enumerate(zip(w, limits, strict=True)):
            if not (math.isfinite(value) and 0.0 <= value <= limit):
                raise MessageError(
                    f"ESC_STATUS motor {motor + 1}: {value:g} rad/s outside [0, {limit:g}]"
                )
        return MeasuredRotors(esc.time_usec, (w[0], w[1], w[2], w[3]))

    def _send(self, value: Encodable) -> bool:
        return self.endpoint.send(value)

    def send_heartbeat(self, system_status: int, base_mode: int = 0, custom_mode: int = 0) -> bool:
        """Our HEARTBEAT: MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, a MAV_STATE."""
        heartbeat = _our_heartbeat(self.endpoint.identity, system_status, base_mode, custom_mode)
        return self._send(heartbeat)

    def send_command_long(self, command: int, params: Sequence[float]) -> bool:
        """COMMAND_LONG to the vehicle with up to 7 params (zeros after).

        ``confirmation`` counts the re-sends of the same command and params since the
        command's last COMMAND_ACK (0 the first time), as the command protocol asks of a
        retransmission.
        """
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        seven = (p[0], p[1], p[2], p[3], p[4], p[5], p[6])
        key = (command, seven)
        confirmation = self._unacknowledged.get(key, 0)
        self._unacknowledged[key] = min(confirmation + 1, 255)
        value = CommandLong(self.endpoint.identity, self.vehicle, command, seven, confirmation)
        return self._send(value)

    def request_message_interval(self, message_id: int, rate_hz: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL for ``message_id`` at ``rate_hz``."""
        return self.send_command_long(MAV_CMD_SET_MESSAGE_INTERVAL, [message_id, 1e6 / rate_hz])

    def send_arm(self, arm: bool) -> bool:
        """MAV_CMD_COMPONENT_ARM_DISARM (param1 1 arms, 0 disarms)."""
        return self.send_command_long(MAV_CMD_COMPONENT_ARM_DISARM, [1.0 if arm else 0.0])

    def send_actuator_controls(
        self, time_usec: int, group_mlx: int, controls: list[float]
    ) -> int | None:
        """SET_ACTUATOR_CONTROL_TARGET (#139) to the vehicle (8 controls); when it left, ns
        (``time.time_ns``: :meth:`offboard.io.endpoint.Endpoint.send_timed`), None if not sent."""
        value = ActuatorTarget(
            self.endpoint.identity, self.vehicle, time_usec, group_mlx, tuple(controls)
        )
        return self.endpoint.send_timed(value)

    def send_attitude_target(
        self, time_boot_ms: int, body_rates_frd_rad_s: tuple[float, float, float], thrust: float
    ) -> int | None:
        """SET_ATTITUDE_TARGET (#82), type_mask 128: body rates FRD (rad/s) and normalised
        thrust, the attitude ignored (identity quaternion); when it left, ns, None if not
        sent (as :meth:`send_actuator_controls`)."""
        value = AttitudeTarget(
            self.endpoint.identity,
            self.vehicle,
            time_boot_ms,
            BODY_RATES_MASK,
            _IDENTITY_WXYZ,
            body_rates_frd_rad_s,
            thrust,
        )
        return self.endpoint.send_timed(value)

    def request_param(self, name: str) -> bool:
        """PARAM_REQUEST_READ of ``name`` (by name: index -1)."""
        return self._send(ParamRequestRead(self.endpoint.identity, self.vehicle, name))

    def send_statustext(self, severity: int, text: str) -> bool:
        """STATUSTEXT (50 characters at most)."""
        return self._send(StatusText(severity, text))


class GcsLink:
    """The daemon's ground-station endpoint: relays vehicle telemetry, routes GCS requests.

    Args:
        endpoint: the endpoint (usually ``udpin``, with fixed GCS targets).
        system_id: our system id (GCS requests for other systems are ignored).
        rates: the streams' intervals ground stations set (:mod:`.stream_rates`).
        authority: who may write (default: the default system ids, no signing).

    The latest relayed frame of each kind is kept in :attr:`latest_relayed` (for
    MAV_CMD_REQUEST_MESSAGE, :mod:`.identity`).
    """

    def __init__(
        self,
        endpoint: Endpoint,
        system_id: int,
        rates: StreamRates | None = None,
        authority: GcsAuthority | None = None,
    ):
        self.endpoint = endpoint
        self.system_id = system_id
        self.rates = rates or StreamRates()
        self.authority = authority or GcsAuthority.of(DEFAULT_ALLOWED_SYSIDS)
        self.latest_relayed: dict[int, RawFrame] = {}
        self.rejected = 0
        self.last_rejection = ""
        self.setup_requests: list[SetupSigning] = []
        """SETUP_SIGNING messages for our system received and not yet taken
        (:meth:`take_setup_requests`)."""
        self.refused = 0
        """Writes refused by the authorisation policy."""

    def fileno(self) -> int:
        """Descriptor for ``select``."""
        return self.endpoint.fileno()

    def take_setup_requests(self) -> list[SetupSigning]:
        """The SETUP_SIGNING messages received since the last call (for
        :class:`offboard.daemon.signing.DaemonSigning`)."""
        taken, self.setup_requests = self.setup_requests, []
        return taken

    def receive(self) -> list[GcsInbound | Refused]:
        """GCS requests for our system (or broadcast): those the policy allows, for the
        handlers; the writes it refuses as :class:`Refused`, counted in ``refused``.

        Every message from a trusted sender (any kind, HEARTBEAT included) keeps its address
        among the endpoint's trusted peers. Requests with invalid fields are counted in
        ``rejected`` and dropped. SETUP_SIGNING messages for our system are kept aside in
        :attr:`setup_requests` (for :class:`offboard.daemon.signing.DaemonSigning`, which
        applies its own rules).
        """
        out: list[GcsInbound | Refused] = []
        authority = self.authority
        for msg, _, _ in self.endpoint.receive_timed():
            system_id, component_id = sender_ids(msg)
            signed = is_signed(msg)
            if authority.trusts(system_id, signed):
                self.endpoint.trust(Peer(system_id, component_id))
            if msg.get_msgId() == MSG_ID_SETUP_SIGNING:
                request = decode_setup_signing(msg)
                if request.target.system_id in (0, self.system_id):
                    self.setup_requests.append(request)
                continue
            try:
                value = decode_message(msg, GCS_REQUESTS)
            except MessageError as err:
                self.rejected += 1
                self.last_rejection = str(err)
                continue
            if not isinstance(value, GcsInbound):
                continue
            if value.target.system_id not in (0, self.system_id):
                continue
            kind = kind_of(value)
            decision = authority.decide(system_id, signed, kind)
            if decision.allowed:
                out.append(value)
            else:
                self.refused += 1
                out.append(Refused(value, kind, decision.reason))
        return out

    def relay(self, frame: RawFrame) -> bool:
        """Forward a vehicle frame unchanged (its own ids) if it is one GCSs want.

        The vehicle's HEARTBEAT goes on with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED cleared (its
        custom_mode kept): the flight mode ground stations show is the daemon's (its own
        HEARTBEAT, CURRENT_MODE), and MAVSDK takes the mode of every HEARTBEAT with that flag.
        """
        if frame.message_id not in FORWARDED_TO_GCS:
            return False
        self.latest_relayed[frame.message_id] = frame
        if not self.endpoint.peers or not self.rates.allow(frame.message_id):
            return False
        if frame.message_id == MSG_ID_HEARTBEAT:
            beats = [v for v in decode_datagram(frame.data) if isinstance(v, Heartbeat)]
            if beats:
                b = beats[0]
                base = b.base_mode & ~MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                heartbeat = Heartbeat(
                    b.source, b.mav_type, b.autopilot, base, b.custom_mode, b.system_status
                )
                return self.endpoint.send(heartbeat)
        return self.endpoint.send_bytes(frame.data)

    def send(self, value: Encodable, sender: Peer | None = None) -> bool:
        """Send a typed value (header: ``sender``, else the value's source, else our ids)."""
        if not self.endpoint.peers:
            return False
        return self.endpoint.send(value, sender)

    def send_heartbeat(self, system_status: int, base_mode: int = 0, custom_mode: int = 0) -> bool:
        """Our HEARTBEAT on the GCS link."""
        heartbeat = _our_heartbeat(self.endpoint.identity, system_status, base_mode, custom_mode)
        return self.send(heartbeat)

    def send_statustext(self, severity: int, text: str) -> bool:
        """STATUSTEXT to ground stations."""
        return self.send(StatusText(severity, text))

    def send_solver_telemetry(
        self, time_usec: int, solve_time_ms: float, slack: float, status_code: int
    ) -> bool:
        """DEBUG_VECT ``mpc``: x = solve time (ms), y = slack (rad or m), z = ladder rung."""
        if not self.rates.allow(MSG_ID_DEBUG_VECT):
            return False
        return self.send(DebugVect("mpc", time_usec, solve_time_ms, slack, float(status_code)))

    def send_named_value(self, time_boot_ms: int, name: str, value: float) -> bool:
        """NAMED_VALUE_FLOAT (name cut to 10 characters)."""
        if not self.rates.allow(MSG_ID_NAMED_VALUE_FLOAT):
            return False
        return self.send(NamedValueFloat(time_boot_ms, name, value))

    def send_command_ack(self, command: int, result: int, requester: Peer) -> bool:
        """COMMAND_ACK from us to ``requester`` (a GCS that sent a COMMAND_LONG)."""
        return self.send(CommandAck(self.endpoint.identity, requester, command, result))


__all__ = [
    "FORWARDED_TO_GCS",
    "GCS_ROUTED_TYPES",
    "GcsInbound",
    "GcsLink",
    "GcsRequest",
    "MeasuredRotors",
    "Refused",
    "VehicleLink",
    "VehicleMessage",
]
