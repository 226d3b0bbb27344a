"""The ground station's end of the daemon's GCS link, for ``offboard`` operator commands,
``offboard status`` and ``offboard mission`` (its :class:`~offboard.mission.client.MissionClient`
is built on it).

:class:`GroundLink` speaks from the CLI's ids (255 / 190) over an endpoint of
:func:`offboard.io.endpoint.open_endpoint`, usually ``udpout:HOST:PORT`` (we talk first, with
a GCS HEARTBEAT, so that the daemon learns our address). Once announced, it keeps announcing
itself at 1 Hz while it waits, so that the daemon keeps us among its peers. Every message it
reads is decoded by :mod:`offboard.mavlink.codec` and recorded in its
:class:`~offboard.operator.telemetry.Telemetry`, whichever wait read it; a message with an
invalid field is counted in ``rejected`` and dropped. Every wait is bounded by a deadline on
the link's monotonic clock (s).

:meth:`GroundLink.command` is the GCS side of the MAVLink command protocol: COMMAND_LONG to the
daemon, re-sent with the same params and ``confirmation`` counting up until the daemon's
COMMAND_ACK for it comes or the time is up (MAV_RESULT_IN_PROGRESS stops the re-sends and
waits on for the final answer).
"""

from __future__ import annotations

import select
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from offboard.errors import MessageError
from offboard.io.endpoint import open_endpoint
from offboard.mavlink.codec import (
    Encodable,
    MavlinkMessage,
    decode_message,
    decode_mission_reply,
    sender_ids,
)
from offboard.mavlink.messages import CommandAck, CommandLong, Heartbeat, Peer
from offboard.mavlink.messages.command import Params7
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_INVALID,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_IN_PROGRESS,
    MAV_STATE_ACTIVE,
    MAV_TYPE_GCS,
)
from offboard.mavlink.motors import (
    CLI_COMPONENT_ID,
    CLI_SYSTEM_ID,
    DAEMON_COMPONENT_ID,
    VEHICLE_COMPONENT_ID,
)
from offboard.mavlink.signing import LinkSigning
from offboard.operator.telemetry import Telemetry, Text

DEFAULT_URL = "udpout:127.0.0.1:14551"
"""Where the daemon's GCS link listens by default (``link.gcs_url: udpin:127.0.0.1:14551``)."""
DAEMON = Peer(1, DAEMON_COMPONENT_ID)
"""The daemon's default ids."""
HEARTBEAT_PERIOD_S = 1.0
"""Our GCS HEARTBEAT period while we wait (the heartbeat protocol's 1 Hz)."""
SETTLE_GRACE_S = 0.05
"""After the daemon is first heard, how long :meth:`GroundLink.settle` listens on, s (for
what the daemon sends a new peer, its latest STATUSTEXT, to arrive)."""
REASON_WAIT_S = 0.05
"""After a refusal, how long we listen for a STATUSTEXT giving its reason, s."""
TELEMETRY_TYPES = frozenset(
    {
        "HEARTBEAT",
        "ATTITUDE",
        "LOCAL_POSITION_NED",
        "STATUSTEXT",
        "DEBUG_VECT",
        "NAMED_VALUE_FLOAT",
        "COMMAND_ACK",
    }
)
"""What a ground station types through the codec's decoders (the mission replies, such as
MISSION_CURRENT and MISSION_ITEM_REACHED, through its mission-reply decoder)."""

MISSION_STREAM = frozenset({"MISSION_CURRENT", "MISSION_ITEM_REACHED"})
"""The daemon's mission stream, sent from its vehicle's compid (1) as well as its own."""

TextHandler = Callable[[Text], None]
"""Called with each STATUSTEXT heard while a command waits for its answer."""


@dataclass(frozen=True)
class CommandOutcome:
    """How a command ended.

    Attributes:
        command: the MAV_CMD sent.
        result: the MAV_RESULT of its final COMMAND_ACK; None: no answer in time.
        sends: COMMAND_LONG transmissions (confirmation 0 .. sends - 1).
        texts: the STATUSTEXTs heard from the first send to the end, in order.
        elapsed_s: from the call to the end, s.
    """

    command: int
    result: int | None
    sends: int
    texts: tuple[Text, ...]
    elapsed_s: float

    @property
    def accepted(self) -> bool:
        """Answered MAV_RESULT_ACCEPTED."""
        return self.result == MAV_RESULT_ACCEPTED

    @property
    def reason(self) -> str | None:
        """The last STATUSTEXT the daemon sent meanwhile (else the vehicle's), or None."""
        for sender in ("daemon", "vehicle"):
            texts = [t.text for t in self.texts if t.sender == sender]
            if texts:
                return texts[-1]
        return None


def seven_params(params: Sequence[float]) -> Params7:
    """Up to seven params as COMMAND_LONG carries them (zeros after the given ones)."""
    p = [float(v) for v in params] + [0.0] * (7 - len(params))
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6])


class GroundLink:
    """A ground station's link to the daemon.

    Args:
        url: where the daemon's GCS link listens, e.g. ``udpout:127.0.0.1:14551``.
        daemon: the daemon's ids; its vehicle is the same system, component 1.
        clock: monotonic clock, s.
        signing: sign what we send and take only what is signed with its key (the daemon's
            ``link.gcs_signing`` key; :func:`offboard.io.signing_store.client_signing`);
            None: unsigned.

    Raises:
        LinkError: the URL is bad or the socket cannot be opened.
    """

    def __init__(
        self,
        url: str,
        daemon: Peer = DAEMON,
        clock: Callable[[], float] = time.monotonic,
        signing: LinkSigning | None = None,
    ) -> None:
        self.url = url
        self._link = open_endpoint(url, CLI_SYSTEM_ID, CLI_COMPONENT_ID, signing=signing)
        self.me = self._link.identity
        self.daemon = daemon
        self.vehicle = Peer(daemon.system_id, VEHICLE_COMPONENT_ID)
        self.telemetry = Telemetry(daemon, self.vehicle)
        self.rejected = 0
        """Messages dropped for an invalid field."""
        self.last_rejection = ""
        self._clock = clock
        self._inbox: deque[MavlinkMessage] = deque()
        self._next_heartbeat_s: float | None = None
        """When the next keep-alive HEARTBEAT is due; None until we first announce ourselves."""

    def close(self) -> None:
        """Close the socket."""
        self._link.close()

    def __enter__(self) -> GroundLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def now(self) -> float:
        """The link's clock, s."""
        return self._clock()

    # ------------------------------------------------------------------ sending
    @property
    def mav(self) -> Any:
        """The pymavlink encoder with our ids (for :meth:`send_mavlink`)."""
        return self._link.mav

    def send(self, value: Encodable) -> None:
        """Send a typed value (encoded by :mod:`offboard.mavlink.codec`)."""
        self._link.send(value)

    def send_mavlink(self, msg: MavlinkMessage) -> None:
        """Send a raw pymavlink message built with :attr:`mav` (tests of odd requests)."""
        self._link.send_mavlink(msg)

    def heartbeat(self) -> None:
        """Announce ourselves now (a GCS HEARTBEAT); from now on also at 1 Hz while waiting."""
        self.send(Heartbeat(self.me, MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE))
        self._next_heartbeat_s = self._clock() + HEARTBEAT_PERIOD_S

    # ------------------------------------------------------------------ receiving
    def poll(self, until_s: float) -> list[MavlinkMessage]:
        """Wait until datagrams arrive or ``until_s``; record and return what was read.

        Sends the keep-alive HEARTBEAT when it is due (the wait wakes up for it).
        """
        wake = until_s if self._next_heartbeat_s is None else min(until_s, self._next_heartbeat_s)
        timeout_s = max(0.0, wake - self._clock())
        readable, _, _ = select.select([self._link.fileno()], [], [], timeout_s)
        messages = [msg for msg, _ in self._link.receive()] if readable else []
        at_s = self._clock()
        for msg in messages:
            self._record(msg, at_s)
        if self._next_heartbeat_s is not None and at_s >= self._next_heartbeat_s:
            self.heartbeat()
        return messages

    def _record(self, msg: MavlinkMessage, at_s: float) -> None:
        try:
            typed = decode_message(msg, TELEMETRY_TYPES)
            value = typed if typed is not None else decode_mission_reply(msg)
        except MessageError as err:
            self.rejected += 1
            self.last_rejection = str(err)
            return
        if value is not None:
            self.telemetry.record(Peer(*sender_ids(msg)), value, at_s)

    def listen(self, until_s: float) -> None:
        """Read (and record) everything that comes until ``until_s``."""
        while self._clock() < until_s:
            self.poll(until_s)

    def wait_for(self, done: Callable[[Telemetry], bool], until_s: float) -> bool:
        """Read until ``done(telemetry)`` holds (True) or ``until_s`` passes (False)."""
        while not done(self.telemetry):
            if self._clock() >= until_s:
                return False
            self.poll(until_s)
        return True

    def settle(self, until_s: float) -> bool:
        """Listen until the daemon is first heard (itself, or its vehicle relayed: either
        means it has heard us), then :data:`SETTLE_GRACE_S` more (for what it sends a new
        peer), or until ``until_s``. True if it was heard."""
        heard = self.wait_for(lambda t: t.first_s is not None, until_s)
        if heard:
            self.listen(min(until_s, self._clock() + SETTLE_GRACE_S))
        return heard

    def receive(self, types: Sequence[str], until_s: float) -> MavlinkMessage | None:
        """The next raw message of one of ``types`` from the daemon before ``until_s``, or
        None. Other messages are dropped (after being recorded in the telemetry). The
        daemon's mission stream (:data:`MISSION_STREAM`) is taken from its vehicle's compid
        too: the daemon sends it as the autopilot it presents as."""
        while True:
            while self._inbox:
                msg = self._inbox.popleft()
                kind = msg.get_type()
                if kind not in types:
                    continue
                sender = Peer(*sender_ids(msg))
                if sender == self.daemon or (sender == self.vehicle and kind in MISSION_STREAM):
                    return msg
            if self._clock() >= until_s:
                return None
            self._inbox.extend(self.poll(until_s))

    # ------------------------------------------------------------------ commands
    def command(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        resend_s: float,
        timeout_s: float,
        settle_s: float = 0.0,
        on_text: TextHandler | None = None,
    ) -> CommandOutcome:
        """Send ``command`` to the daemon and wait for its final COMMAND_ACK.

        Args:
            params: param1..param7 (zeros after the given ones).
            resend_s: re-send after this long without an answer, s.
            timeout_s: give up this long after the call, s.
            settle_s: before the first send, listen up to this long for the daemon (and for
                the STATUSTEXT it replays to a new peer, which is then not taken for this
                command's reason), s.
            on_text: called with each STATUSTEXT heard from the first send on.
        """
        start = self._clock()
        deadline = start + timeout_s
        self.heartbeat()
        if settle_s > 0.0:
            self.settle(min(deadline, start + settle_s))
        texts_from = texts_seen = len(self.telemetry.texts)
        acks_seen = len(self.telemetry.acks)
        seven = seven_params(params)
        sends = 0
        next_send_s = self._clock()
        in_progress = False
        result: int | None = None
        while result is None:
            now = self._clock()
            if now >= deadline:
                break
            if not in_progress and now >= next_send_s:
                confirmation = min(sends, 255)
                self.send(CommandLong(self.me, self.daemon, command, seven, confirmation))
                sends += 1
                next_send_s = now + resend_s
            self.poll(deadline if in_progress else min(deadline, next_send_s))
            texts_seen = self._hand_on(texts_seen, on_text)
            for ack in self._answers(command, acks_seen):
                if ack.result == MAV_RESULT_IN_PROGRESS:
                    in_progress = True
                else:
                    result = ack.result
            acks_seen = len(self.telemetry.acks)
        if result is not None and result != MAV_RESULT_ACCEPTED:
            self.listen(self._clock() + REASON_WAIT_S)
            self._hand_on(texts_seen, on_text)
        return CommandOutcome(
            command,
            result,
            sends,
            tuple(self.telemetry.texts[texts_from:]),
            self._clock() - start,
        )

    def _hand_on(self, seen: int, on_text: TextHandler | None) -> int:
        """Give the STATUSTEXTs heard since index ``seen`` to ``on_text``; the new count."""
        texts = self.telemetry.texts
        if on_text is not None:
            for text in texts[seen:]:
                on_text(text)
        return len(texts)

    def _answers(self, command: int, seen: int) -> list[CommandAck]:
        """COMMAND_ACKs since index ``seen`` that answer ``command`` for us (or for nobody in
        particular: target 0/0)."""
        return [
            heard.value
            for heard in self.telemetry.acks[seen:]
            if heard.value.command == command and heard.value.target in (self.me, Peer(0, 0))
        ]


__all__ = [
    "DAEMON",
    "DEFAULT_URL",
    "HEARTBEAT_PERIOD_S",
    "TELEMETRY_TYPES",
    "CommandOutcome",
    "GroundLink",
    "TextHandler",
    "seven_params",
]
