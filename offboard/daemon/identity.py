"""Who the daemon is to a ground station: AUTOPILOT_VERSION, PROTOCOL_VERSION, stream rates.

:class:`GcsIdentity` answers, on the GCS link and before the session or the mission handler
see them, the COMMAND_LONG / COMMAND_INT a ground station sends on connect:

* MAV_CMD_REQUEST_MESSAGE (512, param1 = message id): COMMAND_ACK ACCEPTED, then the
  message: AUTOPILOT_VERSION (148), PROTOCOL_VERSION (300), or the latest frame relayed from
  the vehicle of a kind the daemon relays (HEARTBEAT, ATTITUDE ...; TEMPORARILY_REJECTED
  before the first one); a kind another module provides (:meth:`GcsIdentity.provide`);
  UNSUPPORTED for any other id, DENIED for an id that is not a whole number 0..2^24-1;
* the legacy MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (520) and MAV_CMD_REQUEST_PROTOCOL_VERSION
  (519): ACCEPTED, then the message;
* MAV_CMD_SET_MESSAGE_INTERVAL (511): :mod:`.stream_rates` (relayed streams are rate-limited
  at the relay, never forwarded to the vehicle).

It answers for the daemon's compid (191) and, as the mission protocol does, for the vehicle's
autopilot compid (1), which is the component QGC and MAVSDK talk to; a request for compid 0
is answered as the autopilot. Each answer is sent as the component addressed, to the
requester only (:mod:`offboard.io.peer_book`).

AUTOPILOT_VERSION tells what is true of the daemon's GCS link: MISSION_INT and MISSION_FLOAT
(both item forms are served), COMMAND_INT, MAVLINK2, PARAM_FLOAT and PARAM_ENCODE_C_CAST
(:data:`PARAM_PROTOCOL`: the parameter protocol is served, every value REAL32); not
SET_ATTITUDE_TARGET (the daemon sends it to its vehicle but takes none from a GCS);
never MISSION_FENCE or MISSION_RALLY (fence and rally downloads are answered empty, uploads
refused). ``flight_sw_version`` is the package version (a development build), ``uid`` the
installation's (``link.uid``, else a hash of /etc/machine-id: the same across runs and
restarts, never random), vendor and product ids 0.
"""

from __future__ import annotations

import hashlib
import logging
import math
from collections.abc import Callable
from pathlib import Path

from offboard import __version__
from offboard.config import Config
from offboard.daemon.links import FORWARDED_TO_GCS, GcsLink, GcsRequest
from offboard.mavlink.codec import Encodable
from offboard.mavlink.messages import CommandAck, CommandInt, CommandLong, Peer, RawFrame
from offboard.mavlink.messages.enums import (
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    command_name,
    command_result_name,
)
from offboard.mavlink.messages.identity import (
    CAP_COMMAND_INT,
    CAP_MAVLINK2,
    CAP_MISSION_FLOAT,
    CAP_MISSION_INT,
    CAP_PARAM_ENCODE_C_CAST,
    CAP_PARAM_FLOAT,
    CAP_SET_ATTITUDE_TARGET,
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_REQUEST_PROTOCOL_VERSION,
    MAVLINK_VERSION_1,
    MAVLINK_VERSION_2,
    MSG_ID_AUTOPILOT_VERSION,
    MSG_ID_PROTOCOL_VERSION,
    AutopilotVersion,
    ProtocolVersion,
    software_version,
)

_LOG = logging.getLogger("offboard.daemon.identity")

PARAM_PROTOCOL = True
"""The daemon serves the parameter protocol on its GCS link (PARAM_REQUEST_LIST / READ /
SET, :mod:`offboard.daemon.params`), every value REAL32: AUTOPILOT_VERSION claims
PARAM_FLOAT and PARAM_ENCODE_C_CAST (integers are never sent bytewise)."""
ACCEPTS_ATTITUDE_TARGET = False
"""The daemon sends SET_ATTITUDE_TARGET to its vehicle but takes none from a GCS, so it does
not claim MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET (a capability is what the component
accepts)."""
BASE_CAPABILITIES = CAP_MISSION_FLOAT | CAP_MISSION_INT | CAP_COMMAND_INT | CAP_MAVLINK2
"""What is always true of the GCS link."""
MACHINE_ID = Path("/etc/machine-id")
MAX_MESSAGE_ID = 2**24 - 1

Provider = Callable[[Peer], "Encodable | None"]
"""Builds a message a GCS asked for (to ``target``); None: not available now."""


def installation_uid(configured: int, machine_id: Path = MACHINE_ID) -> int:
    """AUTOPILOT_VERSION.uid: ``configured`` if not 0, else the first 8 bytes of a BLAKE2b
    hash of ``machine_id``'s contents (0 if it cannot be read or is empty)."""
    if configured:
        return configured
    try:
        text = machine_id.read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError) as err:
        _LOG.warning("no installation uid", extra={"fields": {"reason": str(err)}})
        return 0
    if not text:
        return 0
    digest = hashlib.blake2b(text.encode(), digest_size=8, person=b"offboard-uid").digest()
    return int.from_bytes(digest, "little") or 1


def capabilities(attitude_target: bool, param_protocol: bool = PARAM_PROTOCOL) -> int:
    """The MAV_PROTOCOL_CAPABILITY bits that are true (see the module docstring)."""
    bits = BASE_CAPABILITIES
    if attitude_target and ACCEPTS_ATTITUDE_TARGET:
        bits |= CAP_SET_ATTITUDE_TARGET
    if param_protocol:
        bits |= CAP_PARAM_FLOAT | CAP_PARAM_ENCODE_C_CAST
    return bits


class GcsIdentity:
    """Answers a ground station's identity and stream requests (module docstring).

    Args:
        config: the whole config (``link`` ids and ``uid``).
        gcs: the GCS link to answer on.
        attitude_target: whether the vehicle is flown with SET_ATTITUDE_TARGET now.
        uid: AUTOPILOT_VERSION.uid (default: :func:`installation_uid` of ``link.uid``).
    """

    def __init__(
        self,
        config: Config,
        gcs: GcsLink,
        attitude_target: Callable[[], bool] = lambda: False,
        uid: int | None = None,
    ) -> None:
        link = config.link
        self._gcs = gcs
        self._system_id = link.system_id
        self._own = link.component_id
        self._autopilot = link.vehicle_component_id
        self._attitude_target = attitude_target
        self.uid = installation_uid(link.uid) if uid is None else uid
        self.flight_sw_version = software_version(__version__)
        self._providers: dict[int, Provider] = {
            MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            MSG_ID_PROTOCOL_VERSION: self.protocol_version,
        }
        self.answered = 0
        """Requests answered (any result)."""

    def provide(self, message_id: int, provider: Provider) -> None:
        """Answer MAV_CMD_REQUEST_MESSAGE for ``message_id`` with ``provider``'s message."""
        self._providers[message_id] = provider

    def autopilot_version(self, target: Peer) -> AutopilotVersion:
        """AUTOPILOT_VERSION for ``target``."""
        return AutopilotVersion(
            capabilities(self._attitude_target()), self.flight_sw_version, self.uid, 0, 0, target
        )

    def protocol_version(self, target: Peer) -> ProtocolVersion:
        """PROTOCOL_VERSION for ``target``: MAVLink 2 spoken, MAVLink 1 peers answered in
        kind."""
        return ProtocolVersion(MAVLINK_VERSION_2, MAVLINK_VERSION_1, MAVLINK_VERSION_2, target)

    def _component(self, target: Peer) -> int | None:
        if target.system_id not in (0, self._system_id):
            return None
        if target.component_id == 0:
            return self._autopilot
        if target.component_id in (self._own, self._autopilot):
            return target.component_id
        return None

    def handle(self, msg: GcsRequest) -> bool:
        """Answer ``msg`` if it is one of ours; True if it was (nothing else sees it then)."""
        if not isinstance(msg, CommandLong | CommandInt):
            return False
        if msg.command not in (
            MAV_CMD_REQUEST_MESSAGE,
            MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            MAV_CMD_REQUEST_PROTOCOL_VERSION,
            MAV_CMD_SET_MESSAGE_INTERVAL,
        ):
            return False
        component = self._component(msg.target)
        if component is None:
            return False
        sender = Peer(self._system_id, component)
        p = msg.params
        if msg.command == MAV_CMD_SET_MESSAGE_INTERVAL:
            self._ack(msg, sender, self._gcs.rates.set_interval(p[0], p[1]))
            return True
        if msg.command == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            wanted: float = MSG_ID_AUTOPILOT_VERSION
        elif msg.command == MAV_CMD_REQUEST_PROTOCOL_VERSION:
            wanted = MSG_ID_PROTOCOL_VERSION
        else:
            wanted = p[0]
        if not (math.isfinite(wanted) and wanted == int(wanted) and 0 <= wanted <= MAX_MESSAGE_ID):
            self._ack(msg, sender, MAV_RESULT_DENIED)
            return True
        self._request(msg, sender, int(wanted))
        return True

    def _request(self, msg: CommandLong | CommandInt, sender: Peer, message_id: int) -> None:
        provider = self._providers.get(message_id)
        if provider is not None:
            value = provider(msg.source)
            if value is None:
                self._ack(msg, sender, MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self._ack(msg, sender, MAV_RESULT_ACCEPTED)
            self._gcs.send(value, sender)
            return
        if message_id in FORWARDED_TO_GCS:
            frame: RawFrame | None = self._gcs.latest_relayed.get(message_id)
            if frame is None:
                self._ack(msg, sender, MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self._ack(msg, sender, MAV_RESULT_ACCEPTED)
            self._gcs.endpoint.send_bytes(frame.data)
            return
        self._ack(msg, sender, MAV_RESULT_UNSUPPORTED)

    def _ack(self, msg: CommandLong | CommandInt, sender: Peer, result: int) -> None:
        self.answered += 1
        _LOG.info(
            "gcs request",
            extra={
                "fields": {
                    "command": command_name(msg.command),
                    "param1": msg.params[0],
                    "result": command_result_name(result),
                    "from": f"{msg.source.system_id}/{msg.source.component_id}",
                    "as": sender.component_id,
                }
            },
        )
        self._gcs.send(CommandAck(sender, msg.source, msg.command, result), sender)


__all__ = [
    "BASE_CAPABILITIES",
    "PARAM_PROTOCOL",
    "GcsIdentity",
    "capabilities",
    "installation_uid",
]
