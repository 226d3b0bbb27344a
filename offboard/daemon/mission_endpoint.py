"""The mission shell: pymavlink messages in, :class:`MissionService` in the middle, replies out.

:class:`MissionEndpoint` is what the daemon embeds on its GCS link: hand it every received
message (``handle_message``), call ``poll`` often and ``tick`` once per control period with the
vehicle state. It decodes MAVLink once into :mod:`.messages` values, and encodes the service's
replies once. Replies to a request go out with the source component the request addressed
(so the daemon can answer for compid 191 and, presented as the vehicle's autopilot, for 1);
streams (MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT) go out as ``stream_component_id``.

:class:`MissionServer` hosts an endpoint on its own UDP endpoint (``offboard.mavlink.link``) in a
thread, with a 1 Hz HEARTBEAT: the standalone ``offboard mission serve`` and the UDP tests use
it. The daemon embeds the endpoint through :mod:`.gcs` instead.

opaque_id: pymavlink 2.4.50's common dialect predates the ``opaque_id`` / ``mission_id``
extension fields; :mod:`offboard.mavlink.extensions` appends them on the wire (older parsers
ignore them).
"""

from __future__ import annotations

import logging
import math
import select
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from offboard.core.mission.items import (
    FRAME_LOCAL_NED,
    FRAME_LOCAL_OFFSET_NED,
    INT32_MAX,
    LOCAL_XY_SCALE,
    RawItem,
)
from offboard.core.mission.messages import (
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
    Peer,
    ReachedOut,
    RequestIn,
    RequestListIn,
    RequestOut,
    SetCurrentIn,
    StatusTextOut,
)
from offboard.core.mission.service import RESULT_UNSUPPORTED, ArmRequest, MissionService
from offboard.core.model import FloatArray
from offboard.mavlink.extensions import with_extensions
from offboard.mavlink.link import UdpEndpoint
from offboard.mavlink.motors import DAEMON_COMPONENT_ID

_log = logging.getLogger(__name__)

ArmHandler = Callable[[ArmRequest], "int | None"]
"""Carries out an ARM/DISARM request; returns a MAV_RESULT now, or None to answer later with
:meth:`MissionEndpoint.send_command_ack`."""


def _local_frame(frame: int) -> bool:
    return frame in (FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED)


def raw_from_float_item(msg: Any) -> RawItem:
    """A raw item from a (deprecated, float x/y) MISSION_ITEM: local metres become m * 1e4,
    global degrees become degE7 (as MISSION_ITEM_INT carries them)."""
    scale = LOCAL_XY_SCALE if _local_frame(msg.frame) else 1.0e7

    def to_int(value: float) -> int:
        if not math.isfinite(value):
            return INT32_MAX
        return max(-(2**31), min(INT32_MAX, round(value * scale)))

    return _raw_item(msg, to_int(msg.x), to_int(msg.y))


def raw_from_int_item(msg: Any) -> RawItem:
    """A raw item from a MISSION_ITEM_INT."""
    return _raw_item(msg, msg.x, msg.y)


def _raw_item(msg: Any, x: int, y: int) -> RawItem:
    """The fields both item messages share, with x and y as MISSION_ITEM_INT carries them."""
    return RawItem(
        seq=msg.seq,
        frame=msg.frame,
        command=msg.command,
        current=msg.current,
        autocontinue=msg.autocontinue,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        x=x,
        y=y,
        z=msg.z,
        mission_type=getattr(msg, "mission_type", 0),
    )


def decode(msg: Any) -> Incoming | None:
    """The mission-protocol meaning of a pymavlink message, or None."""
    kind = msg.get_type()
    source = Peer(msg.get_srcSystem(), msg.get_srcComponent())
    mission_type = getattr(msg, "mission_type", 0)
    if kind == "MISSION_COUNT":
        return CountIn(source, msg.count, mission_type)
    if kind == "MISSION_ITEM_INT":
        return ItemIn(source, raw_from_int_item(msg), True)
    if kind == "MISSION_ITEM":
        return ItemIn(source, raw_from_float_item(msg), False)
    if kind == "MISSION_REQUEST_INT":
        return RequestIn(source, msg.seq, mission_type, True)
    if kind == "MISSION_REQUEST":
        return RequestIn(source, msg.seq, mission_type, False)
    if kind == "MISSION_REQUEST_LIST":
        return RequestListIn(source, mission_type)
    if kind == "MISSION_ACK":
        return AckIn(source, msg.type, mission_type)
    if kind == "MISSION_CLEAR_ALL":
        return ClearAllIn(source, mission_type)
    if kind == "MISSION_SET_CURRENT":
        return SetCurrentIn(source, msg.seq)
    return None


def encode(mav: Any, out: Outgoing) -> Any:
    """The pymavlink message for an outgoing value (``mav``: a pymavlink MAVLink object)."""
    if isinstance(out, CountOut):
        msg = mav.mission_count_encode(
            out.target.system_id, out.target.component_id, out.count, out.mission_type
        )
        return with_extensions(msg, opaque_id=out.opaque_id)
    if isinstance(out, RequestOut):
        return mav.mission_request_int_encode(
            out.target.system_id, out.target.component_id, out.seq, out.mission_type
        )
    if isinstance(out, ItemOut):
        r = out.item
        t = out.target
        if out.is_int:
            return mav.mission_item_int_encode(
                t.system_id, t.component_id, r.seq, r.frame, r.command, r.current,
                r.autocontinue, r.param1, r.param2, r.param3, r.param4, r.x, r.y, r.z,
                r.mission_type,
            )  # fmt: skip
        scale = LOCAL_XY_SCALE if _local_frame(r.frame) else 1.0e7
        return mav.mission_item_encode(
            t.system_id, t.component_id, r.seq, r.frame, r.command, r.current,
            r.autocontinue, r.param1, r.param2, r.param3, r.param4, r.x / scale, r.y / scale,
            r.z, r.mission_type,
        )  # fmt: skip
    if isinstance(out, AckOut):
        msg = mav.mission_ack_encode(
            out.target.system_id, out.target.component_id, out.result, out.mission_type
        )
        return with_extensions(msg, opaque_id=out.opaque_id)
    if isinstance(out, CurrentOut):
        msg = mav.mission_current_encode(out.seq, out.total, out.mission_state, out.mission_mode)
        return with_extensions(msg, mission_id=out.mission_id)
    if isinstance(out, ReachedOut):
        return mav.mission_item_reached_encode(out.seq)
    return mav.statustext_encode(out.severity, out.text.encode("ascii", "replace")[:50])


class MissionEndpoint:
    """Drives a :class:`MissionService` from pymavlink messages.

    Args:
        service: the mission service.
        mav: a pymavlink ``MAVLink`` object with our source ids, used to encode (its
            ``srcComponent`` is switched while a reply is packed and sent).
        send: sends one encoded message (packing it with ``mav``).
        system_id: our system id (messages for other systems are ignored).
        component_ids: component ids we answer for (0, broadcast, is always accepted).
        on_arm: carries out ARM/DISARM (default: MAV_RESULT_DENIED, no vehicle here).
        answer_unknown_commands: answer commands addressed to us that are not mission
            commands with MAV_RESULT_UNSUPPORTED (so a GCS does not wait for a timeout).
    """

    def __init__(
        self,
        service: MissionService,
        mav: Any,
        send: Callable[[Any], object],
        system_id: int = 1,
        component_ids: Iterable[int] = (DAEMON_COMPONENT_ID,),
        on_arm: ArmHandler | None = None,
        answer_unknown_commands: bool = False,
    ) -> None:
        self.service = service
        self._answer_unknown = answer_unknown_commands
        self._mav = mav
        self._send_raw = send
        self._system_id = system_id
        self._component_ids = tuple(component_ids)
        self._stream_component: int = int(mav.srcComponent)
        self._on_arm = on_arm

    def _addressed(self, msg: Any) -> int | None:
        """The component id the message addressed, if it is for us; else None."""
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        if target_system not in (0, self._system_id):
            return None
        if target_component == 0:
            return self._stream_component
        return target_component if target_component in self._component_ids else None

    def _send(self, outgoing: Iterable[Outgoing], component_id: int) -> None:
        saved = self._mav.srcComponent
        self._mav.srcComponent = component_id
        try:
            for out in outgoing:
                if isinstance(out, StatusTextOut):
                    _log.info("mission: %s", out.text)
                elif isinstance(out, ReachedOut):
                    _log.info("mission: item %d reached", out.seq)
                self._send_raw(encode(self._mav, out))
        finally:
            self._mav.srcComponent = saved

    def handle_message(
        self,
        msg: Any,
        now_s: float,
        t_s: float | None = None,
        state: FloatArray | None = None,
    ) -> bool:
        """Process a received message; True if it was ours (mission protocol or command).

        Args:
            msg: a pymavlink message.
            now_s: monotonic time, s (transfer timeouts).
            t_s: flight time, s, or None if not flying (for commands).
            state: latest vehicle state, model frame, or None (for commands).
        """
        if msg.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
            return self._command(msg, t_s, state)
        incoming = decode(msg)
        if incoming is None:
            return False
        component = self._addressed(msg)
        if component is None:
            return False
        self._send(self.service.handle(incoming, now_s), component)
        return True

    def _command(self, msg: Any, t_s: float | None, state: FloatArray | None) -> bool:
        component = self._addressed(msg)
        if component is None:
            return False
        if msg.get_type() == "COMMAND_INT":
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
        else:
            params = (
                msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7
            )  # fmt: skip
        requester = Peer(msg.get_srcSystem(), msg.get_srcComponent())
        outcome = self.service.command(msg.command, params, t_s, state, requester)
        if outcome is None:
            if not self._answer_unknown:
                return False
            self.send_command_ack(requester, msg.command, RESULT_UNSUPPORTED, component)
            return True
        result = outcome.result
        if outcome.action is not None:
            result = self._on_arm(outcome.action) if self._on_arm is not None else 2
        if result is not None:
            self.send_command_ack(requester, msg.command, result, component)
        self._send(outcome.outgoing, self._stream_component)
        return True

    def send_command_ack(
        self, peer: Peer, command: int, result: int, component_id: int | None = None
    ) -> None:
        """COMMAND_ACK to ``peer`` (e.g. once a forwarded ARM has been answered)."""
        saved = self._mav.srcComponent
        self._mav.srcComponent = component_id or self._stream_component
        try:
            self._send_raw(
                self._mav.command_ack_encode(
                    command, result, 0, 0, peer.system_id, peer.component_id
                )
            )
        finally:
            self._mav.srcComponent = saved

    def poll(self, now_s: float) -> None:
        """Timeouts, retries and the MISSION_CURRENT stream (monotonic s)."""
        self._send(self.service.poll(now_s), self._stream_component)

    def tick(self, t_s: float, state: FloatArray) -> None:
        """Once per control period at flight time ``t_s``: advance the mission (the preview
        is then ``service.preview``)."""
        self._send(self.service.update(t_s, state), self._stream_component)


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
        heartbeat_autopilot: int = mavlink2.MAV_AUTOPILOT_INVALID,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._link = UdpEndpoint(url, system_id, component_id)
        self._lock = threading.Lock()
        self._clock = clock
        self._flight = flight
        self._autopilot = heartbeat_autopilot
        self.endpoint = MissionEndpoint(
            service, self._link.mav, self._link.send, system_id, (component_id,)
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
            readable, _, _ = select.select([self._link], [], [], 0.05)
            messages = [entry[0] for entry in self._link.receive()] if readable else []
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
                        self._link.mav.heartbeat_encode(
                            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                            self._autopilot,
                            0,
                            0,
                            mavlink2.MAV_STATE_ACTIVE,
                        )
                    )
