"""The mission shell: typed requests in, :class:`MissionService` in the middle, replies out.

:class:`MissionEndpoint` is what the daemon embeds on its GCS link: hand it every received
request (``handle_message``: :mod:`offboard.mavlink.messages.mission` values, COMMAND_LONG or
COMMAND_INT, as :mod:`offboard.mavlink.codec` decodes them), call ``poll`` often and ``tick``
once per control period with the vehicle state. Replies to a request go out with the source
component the request addressed (so the daemon can answer for compid 191 and, presented as
the vehicle's autopilot, for 1); a request for component 0 and the streams
(MISSION_CURRENT, MISSION_ITEM_REACHED) go out as the endpoint's ``stream_component_id``: its
own component by default, the autopilot's (1) in the daemon, so that a ground station sees
every mission message from the one component it talks to. The streams' STATUSTEXTs
("Landed" ...) go out as our own component, like every other STATUSTEXT of the daemon.

:class:`MissionServer` hosts an endpoint on its own link
(:func:`offboard.io.endpoint.open_endpoint`) in a thread, with a 1 Hz HEARTBEAT: the
standalone ``offboard mission serve`` and the UDP tests use it. The daemon embeds the
endpoint through :mod:`.gcs` instead.
"""

from __future__ import annotations

import logging
import select
import threading
import time
from collections.abc import Callable, Iterable

from offboard.core.mission.items import mission_result_name
from offboard.core.mission.service import ArmRequest, MissionService
from offboard.core.model import FloatArray
from offboard.errors import MessageError
from offboard.io.endpoint import open_endpoint
from offboard.io.logsetup import log_fields
from offboard.mavlink.codec import GCS_REQUESTS, Encodable, decode_message
from offboard.mavlink.messages import CommandAck, CommandInt, CommandLong, Heartbeat, Peer
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_INVALID,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MAV_STATE_ACTIVE,
    MAV_TYPE_ONBOARD_CONTROLLER,
    command_name,
    command_result_name,
    severity_name,
)
from offboard.mavlink.messages.mission import (
    AckOut,
    Incoming,
    Outgoing,
    ReachedOut,
    StatusTextOut,
)
from offboard.mavlink.motors import DAEMON_COMPONENT_ID

_log = logging.getLogger(__name__)

DAEMON = Peer(1, DAEMON_COMPONENT_ID)
"""The daemon's default ids."""

ArmHandler = Callable[[ArmRequest], "int | None"]
"""Carries out an ARM/DISARM request; returns a MAV_RESULT now, or None to answer later with
:meth:`MissionEndpoint.send_command_ack`."""

Send = Callable[[Encodable, Peer], object]
"""Sends one typed value with the given header sender."""

Request = Incoming | CommandLong | CommandInt
"""What :meth:`MissionEndpoint.handle_message` takes."""


class MissionEndpoint:
    """Drives a :class:`MissionService` from typed requests.

    Args:
        service: the mission service.
        send: sends one typed value as the given sender (system, component).
        identity: our ids; streams go out as this component.
        component_ids: component ids we answer for (0, broadcast, is always accepted).
        on_arm: carries out ARM/DISARM (default: MAV_RESULT_DENIED, no vehicle here).
        answer_unknown_commands: answer commands addressed to us that are not mission
            commands with MAV_RESULT_UNSUPPORTED (so a GCS does not wait for a timeout).
        stream_component_id: the component streams and answers to component 0 come from
            (default: ``identity``'s).
    """

    def __init__(
        self,
        service: MissionService,
        send: Send,
        identity: Peer = DAEMON,
        component_ids: Iterable[int] = (DAEMON_COMPONENT_ID,),
        on_arm: ArmHandler | None = None,
        answer_unknown_commands: bool = False,
        stream_component_id: int | None = None,
    ) -> None:
        self.service = service
        self._answer_unknown = answer_unknown_commands
        self._send_value = send
        self._identity = identity
        self._component_ids = tuple(component_ids)
        self._on_arm = on_arm
        self._stream = identity.component_id if stream_component_id is None else stream_component_id

    def _as(self, component_id: int) -> Peer:
        return Peer(self._identity.system_id, component_id)

    def _addressed(self, target: Peer) -> int | None:
        """The component id the request addressed, if it is for us; else None."""
        if target.system_id not in (0, self._identity.system_id):
            return None
        if target.component_id == 0:
            return self._stream
        return target.component_id if target.component_id in self._component_ids else None

    def _send(self, outgoing: Iterable[Outgoing], component_id: int) -> None:
        sender = self._as(component_id)
        for out in outgoing:
            self._send_one(out, sender)

    def _stream_out(self, outgoing: Iterable[Outgoing]) -> None:
        """The streams: the mission's messages as ``stream_component_id``, its texts (like
        every other STATUSTEXT of ours) as our own component."""
        for out in outgoing:
            mine = isinstance(out, StatusTextOut)
            self._send_one(out, self._as(self._identity.component_id if mine else self._stream))

    def _send_one(self, out: Outgoing, sender: Peer) -> None:
        if isinstance(out, StatusTextOut):
            _log.info(
                "mission statustext",
                extra=log_fields(severity=severity_name(out.severity), text=out.text),
            )
        elif isinstance(out, ReachedOut):
            _log.info("mission item reached", extra=log_fields(seq=out.seq))
        elif isinstance(out, AckOut):
            _log.info(
                "mission ack",
                extra=log_fields(
                    result=mission_result_name(out.result),
                    to_system=out.target.system_id,
                    to_component=out.target.component_id,
                ),
            )
        self._send_value(out, sender)

    def handle_message(
        self,
        msg: Request,
        now_s: float,
        t_s: float | None = None,
        state: FloatArray | None = None,
    ) -> bool:
        """Process a received request; True if it was ours (mission protocol or command).

        Args:
            msg: a decoded request.
            now_s: monotonic time, s (transfer timeouts).
            t_s: flight time, s, or None if not flying (for commands).
            state: latest vehicle state, model frame, or None (for commands).
        """
        component = self._addressed(msg.target)
        if component is None:
            return False
        if isinstance(msg, CommandLong | CommandInt):
            return self._command(msg, component, t_s, state)
        self._send(self.service.handle(msg, now_s), component)
        return True

    def _command(
        self,
        msg: CommandLong | CommandInt,
        component: int,
        t_s: float | None,
        state: FloatArray | None,
    ) -> bool:
        requester = msg.source
        outcome = self.service.command(msg.command, msg.params, t_s, state, requester)
        if outcome is None:
            if not self._answer_unknown:
                return False
            self.send_command_ack(requester, msg.command, MAV_RESULT_UNSUPPORTED, component)
            return True
        result = outcome.result
        if outcome.action is not None:
            result = self._on_arm(outcome.action) if self._on_arm is not None else MAV_RESULT_DENIED
        if result is not None:
            self.send_command_ack(requester, msg.command, result, component)
        self._send(outcome.outgoing, component)
        return True

    def send_outgoing(self, out: Outgoing) -> None:
        """Send one of the service's messages as the streams go."""
        self._stream_out((out,))

    def send_command_ack(
        self, peer: Peer, command: int, result: int, component_id: int | None = None
    ) -> None:
        """COMMAND_ACK to ``peer`` (e.g. once a forwarded ARM has been answered)."""
        sender = self._as(component_id or self._stream)
        _log.info(
            "command ack",
            extra=log_fields(
                command=command_name(command),
                result=command_result_name(result),
                to_system=peer.system_id,
                to_component=peer.component_id,
            ),
        )
        self._send_value(CommandAck(sender, peer, command, result), sender)

    def poll(self, now_s: float) -> None:
        """Timeouts, retries and the MISSION_CURRENT stream (monotonic s)."""
        self._stream_out(self.service.poll(now_s))

    def tick(self, t_s: float, state: FloatArray) -> None:
        """Once per control period at flight time ``t_s``: advance the mission (the preview
        is then ``service.preview``)."""
        self._stream_out(self.service.update(t_s, state))


class MissionServer:
    """A :class:`MissionEndpoint` on its own UDP endpoint, served by a thread.

    Without a vehicle it cannot fly: commands see no flight time unless ``flight`` gives
    one (tests pass a fixed hover state and the wall clock).

    Args:
        service: the mission service.
        url: ``udpin:HOST:PORT`` to listen on (port 0: ephemeral, see :attr:`port`).
        system_id, component_id: our ids (the daemon's 1 / 191).
        flight: gives (flight time s, state) or None, per loop.
        heartbeat_autopilot: HEARTBEAT autopilot field (MAV_AUTOPILOT_INVALID by default).
        clock: monotonic clock, s.
    """

    def __init__(
        self,
        service: MissionService,
        url: str,
        system_id: int = 1,
        component_id: int = DAEMON_COMPONENT_ID,
        flight: Callable[[], tuple[float, FloatArray] | None] | None = None,
        heartbeat_autopilot: int = MAV_AUTOPILOT_INVALID,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._link = open_endpoint(url, system_id, component_id)
        self._lock = threading.Lock()
        self._clock = clock
        self._flight = flight
        self._autopilot = heartbeat_autopilot
        self.endpoint = MissionEndpoint(
            service, self._link.send, Peer(system_id, component_id), (component_id,)
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mission-server", daemon=True)

    @property
    def port(self) -> int:
        """The UDP port bound (useful with port 0)."""
        return self._link.local_port

    @property
    def lock(self) -> threading.Lock:
        """Held while the endpoint works (take it to read the service from another thread)."""
        return self._lock

    def start(self) -> MissionServer:
        """Start serving; returns self."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close the socket."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._link.close()

    def _run(self) -> None:
        next_heartbeat = self._clock()
        while not self._stop.is_set():
            readable, _, _ = select.select([self._link.fileno()], [], [], 0.05)
            messages = self._requests() if readable else []
            now = self._clock()
            with self._lock:
                flight = self._flight() if self._flight is not None else None
                t_s, state = flight if flight is not None else (None, None)
                for msg in messages:
                    self.endpoint.handle_message(msg, now, t_s, state)
                if flight is not None:
                    self.endpoint.tick(flight[0], flight[1])
                self.endpoint.poll(now)
                if now >= next_heartbeat and self._link.peers:
                    next_heartbeat = now + 1.0
                    self._link.send(
                        Heartbeat(
                            self._link.identity,
                            MAV_TYPE_ONBOARD_CONTROLLER,
                            self._autopilot,
                            0,
                            0,
                            MAV_STATE_ACTIVE,
                        )
                    )

    def _requests(self) -> list[Request]:
        """The decoded requests waiting on the socket (invalid ones logged and dropped)."""
        out: list[Request] = []
        for msg, _ in self._link.receive():
            try:
                value = decode_message(msg, GCS_REQUESTS)
            except MessageError as err:
                _log.warning(
                    "refused gcs message", extra=log_fields(message=msg.get_type(), reason=str(err))
                )
                continue
            if isinstance(value, Request):
                out.append(value)
        return out
