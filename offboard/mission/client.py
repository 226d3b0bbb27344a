"""The ground-station side of the mission protocol, for ``offboard mission`` and tests.

:class:`MissionClient` speaks to the daemon (sysid 1, compid 191 by default) from the CLI's
ids (255 / 190) through a :class:`~offboard.operator.link.GroundLink` (which also records the
daemon's telemetry: :attr:`MissionClient.telemetry`). Every wait is bounded: a request not
answered within ``timeout_s`` is re-sent up to ``retries`` times (the spec's GCS side), then
:class:`TransferTimeoutError` is raised. A MISSION_ACK that is not ACCEPTED raises
:class:`MissionRejectedError` naming the item being transferred, the MAV_MISSION_RESULT and the
daemon's STATUSTEXT reason.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from offboard.core.mission.items import (
    MISSION_ACCEPTED,
    MISSION_TYPE_MISSION,
    RawItem,
    mission_result_name,
)
from offboard.errors import OffboardError
from offboard.mavlink.codec import Encodable, raw_from_int_item, read_extensions
from offboard.mavlink.messages import Peer
from offboard.mavlink.messages.enums import command_name, command_result_name
from offboard.mavlink.messages.mission import (
    AckIn,
    ClearAllIn,
    CountIn,
    ItemIn,
    RequestIn,
    RequestListIn,
)
from offboard.mavlink.motors import DAEMON_COMPONENT_ID
from offboard.mavlink.signing import LinkSigning
from offboard.operator.link import GroundLink
from offboard.operator.telemetry import Telemetry

Progress = Callable[[int, int], None]
"""Called with (items done, items total) during a transfer."""


class TransferTimeoutError(OffboardError):
    """The daemon did not answer within the retries."""


class MissionRejectedError(OffboardError):
    """The daemon answered a transfer with a MISSION_ACK error.

    Attributes:
        result: the MAV_MISSION_RESULT.
        seq: the item being transferred when it was rejected (None: the whole transfer).
        reason: the daemon's STATUSTEXT about it, if one came.
    """

    def __init__(self, result: int, seq: int | None, reason: str | None) -> None:
        self.result = result
        self.seq = seq
        self.reason = reason
        where = f"item {seq}: " if seq is not None else ""
        because = f" ({reason})" if reason else ""
        super().__init__(f"{where}rejected with {mission_result_name(result)}{because}")


class CommandFailedError(OffboardError):
    """A COMMAND_LONG was answered with a MAV_RESULT other than ACCEPTED."""

    def __init__(self, command: int, result: int, reason: str | None) -> None:
        self.command = command
        self.result = result
        because = f" ({reason})" if reason else ""
        super().__init__(
            f"command {command_name(command)} answered {command_result_name(result)}{because}"
        )


@dataclass(frozen=True)
class UploadReport:
    """A finished upload: items, time taken (s), re-sent messages, the mission id."""

    count: int
    duration_s: float
    resent: int
    opaque_id: int | None


@dataclass(frozen=True)
class MissionStatus:
    """MISSION_CURRENT as received."""

    seq: int
    total: int
    mission_state: int
    mission_mode: int


class MissionClient:
    """GCS-side mission transfers and commands.

    Args:
        url: where the daemon listens, e.g. ``udpout:127.0.0.1:14551``.
        target_system, target_component: the daemon's ids.
        timeout_s: wait per request before re-sending, s.
        retries: re-sends of one request before giving up.
        clock: monotonic clock, s.
        signing: MAVLink 2 signing with the daemon's GCS key (None: unsigned).
    """

    def __init__(
        self,
        url: str,
        target_system: int = 1,
        target_component: int = DAEMON_COMPONENT_ID,
        timeout_s: float = 1.5,
        retries: int = 5,
        clock: Callable[[], float] = time.monotonic,
        signing: LinkSigning | None = None,
    ) -> None:
        self._target = Peer(target_system, target_component)
        self._ground = GroundLink(url, self._target, clock, signing)
        self.target_system = target_system
        self.target_component = target_component
        self._me = self._ground.me
        self.timeout_s = timeout_s
        self.retries = retries
        self._clock = clock

    def close(self) -> None:
        """Close the socket."""
        self._ground.close()

    def __enter__(self) -> MissionClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ plumbing
    @property
    def link(self) -> GroundLink:
        """The ground link underneath (its telemetry, its waits)."""
        return self._ground

    @property
    def telemetry(self) -> Telemetry:
        """Everything heard from the daemon and its vehicle so far."""
        return self._ground.telemetry

    @property
    def statustexts(self) -> list[str]:
        """Every STATUSTEXT the daemon sent while we listened."""
        return [t.text for t in self.telemetry.texts if t.sender == "daemon"]

    @property
    def reached(self) -> list[int]:
        """Every MISSION_ITEM_REACHED seq seen while we listened."""
        return self.telemetry.reached

    def send(self, msg: Any) -> None:
        """Send a raw pymavlink message built with :attr:`mav` (tests of odd requests)."""
        self._ground.send_mavlink(msg)

    def _send(self, value: Encodable) -> None:
        """Send a typed value (encoded by :mod:`offboard.mavlink.codec`)."""
        self._ground.send(value)

    @property
    def mav(self) -> Any:
        """The pymavlink encoder with our ids (for :meth:`send`)."""
        return self._ground.mav

    def heartbeat(self) -> None:
        """Announce ourselves (a GCS heartbeat), so a udpin peer learns our address."""
        self._ground.heartbeat()

    def receive(self, types: Sequence[str], until_s: float) -> Any | None:
        """The next message of one of ``types`` from the target before ``until_s``, or None.

        Everything read on the way is recorded in :attr:`telemetry` (STATUSTEXT,
        MISSION_ITEM_REACHED among it).
        """
        return self._ground.receive(types, until_s)

    def _last_reason(self, since: int) -> str | None:
        texts = self.statustexts[since:]
        return texts[-1] if texts else None

    # ------------------------------------------------------------------ transfers
    def upload(self, items: Sequence[RawItem], progress: Progress | None = None) -> UploadReport:
        """Upload ``items`` (seq 0..n-1) and wait for the final MISSION_ACK.

        Raises:
            MissionRejectedError: the daemon refused (with the item and reason).
            TransferTimeoutError: no answer within the retries.
        """
        t0 = self._clock()
        texts_before = len(self.statustexts)
        self.heartbeat()
        last_sent: Encodable = CountIn(self._me, len(items), MISSION_TYPE_MISSION, self._target)
        self._send(last_sent)
        resent, attempts, current_seq = 0, 0, None
        wanted = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
        while True:
            msg = self.receive(wanted, self._clock() + self.timeout_s)
            if msg is None:
                attempts += 1
                if attempts > self.retries:
                    where = f" at item {current_seq}" if current_seq is not None else ""
                    raise TransferTimeoutError(f"upload: no answer from the daemon{where}")
                resent += 1
                self._send(last_sent)
                continue
            if msg.get_type() == "MISSION_ACK" and (
                getattr(msg, "mission_type", 0) != MISSION_TYPE_MISSION
            ):
                # Another transfer's ACK: not an answer, and it must not keep us waiting.
                attempts += 1
                if attempts > self.retries:
                    raise TransferTimeoutError("upload: only unrelated answers from the daemon")
                continue
            attempts = 0
            if msg.get_type() == "MISSION_ACK":
                # let a STATUSTEXT sent with the ACK arrive
                self.receive(("STATUSTEXT",), self._clock() + 0.05)
                if msg.type != MISSION_ACCEPTED:
                    raise MissionRejectedError(
                        msg.type, current_seq, self._last_reason(texts_before)
                    )
                if progress is not None:
                    progress(len(items), len(items))
                return UploadReport(
                    len(items), self._clock() - t0, resent, read_extensions(msg)["opaque_id"]
                )
            seq = int(msg.seq)
            if not 0 <= seq < len(items):
                continue
            current_seq = seq
            if progress is not None:
                progress(seq, len(items))
            as_int = msg.get_type() == "MISSION_REQUEST_INT"
            last_sent = ItemIn(self._me, items[seq], as_int, self._target)
            self._send(last_sent)

    def _request(self, value: Encodable, types: Sequence[str], what: str) -> Any:
        for _ in range(self.retries + 1):
            self._send(value)
            reply = self.receive(types, self._clock() + self.timeout_s)
            if reply is not None:
                return reply
        raise TransferTimeoutError(f"{what}: no answer from the daemon")

    def download(self, progress: Progress | None = None) -> list[RawItem]:
        """Download the mission in force.

        Raises:
            MissionRejectedError: the daemon answered with a MISSION_ACK error.
            TransferTimeoutError: no answer within the retries.
        """
        self.heartbeat()
        request_list = RequestListIn(self._me, MISSION_TYPE_MISSION, self._target)
        reply = self._request(request_list, ("MISSION_COUNT", "MISSION_ACK"), "download")
        if reply.get_type() == "MISSION_ACK":
            raise MissionRejectedError(reply.type, None, None)
        count = int(reply.count)
        items: list[RawItem] = []
        for seq in range(count):
            if progress is not None:
                progress(seq, count)
            request = RequestIn(self._me, seq, MISSION_TYPE_MISSION, True, self._target)
            for _ in range(self.retries + 1):
                answer = self._request(
                    request, ("MISSION_ITEM_INT", "MISSION_ACK"), f"download item {seq}"
                )
                if answer.get_type() == "MISSION_ACK":
                    raise MissionRejectedError(answer.type, seq, None)
                if int(answer.seq) == seq:
                    break
            else:
                raise TransferTimeoutError(
                    f"download: the daemon kept sending items other than {seq}"
                )
            items.append(raw_from_int_item(answer))
        self._send(AckIn(self._me, MISSION_ACCEPTED, MISSION_TYPE_MISSION, self._target))
        if progress is not None:
            progress(count, count)
        return items

    def clear(self) -> None:
        """MISSION_CLEAR_ALL.

        Raises:
            MissionRejectedError, TransferTimeoutError: as for uploads.
        """
        self.heartbeat()
        clear = ClearAllIn(self._me, MISSION_TYPE_MISSION, self._target)
        ack = self._request(clear, ("MISSION_ACK",), "clear")
        if ack.type != MISSION_ACCEPTED:
            raise MissionRejectedError(ack.type, None, None)

    def command(self, command: int, params: Sequence[float] = ()) -> int:
        """COMMAND_LONG, re-sent every ``timeout_s`` (confirmation counting up) until a
        COMMAND_ACK comes, at most ``retries`` times.

        Raises:
            CommandFailedError: answered with anything but MAV_RESULT_ACCEPTED.
            TransferTimeoutError: no COMMAND_ACK within the retries.
        """
        outcome = self._ground.command(
            command,
            params,
            resend_s=self.timeout_s,
            timeout_s=self.timeout_s * (self.retries + 1),
        )
        if outcome.result is None:
            raise TransferTimeoutError(
                f"command {command_name(command)}: no COMMAND_ACK from the daemon"
            )
        if not outcome.accepted:
            daemon_texts = [t.text for t in outcome.texts if t.sender == "daemon"]
            reason = daemon_texts[-1] if daemon_texts else None
            raise CommandFailedError(command, outcome.result, reason)
        return 0

    def status(self, wait_s: float = 2.5) -> MissionStatus:
        """The next MISSION_CURRENT sent after this call (streamed at 1 Hz).

        Raises:
            TransferTimeoutError: none within ``wait_s``.
        """
        self.heartbeat()
        asked_s = self._clock()
        came = self._ground.wait_for(
            lambda t: t.mission is not None and t.mission.at_s >= asked_s, asked_s + wait_s
        )
        heard = self.telemetry.mission
        if not came or heard is None:
            raise TransferTimeoutError("status: no MISSION_CURRENT from the daemon")
        current = heard.value
        return MissionStatus(
            current.seq, current.total, current.mission_state, current.mission_mode
        )
