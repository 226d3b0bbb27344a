"""The ground-station side of the mission protocol, for ``offboard mission`` and tests.

:class:`MissionClient` speaks to the daemon (sysid 1, compid 191 by default) from the CLI's
ids (255 / 190) over an ``offboard.io.udp`` UDP endpoint. Every wait is bounded: a request not
answered within ``timeout_s`` is re-sent up to ``retries`` times (the spec's GCS side), then
:class:`TransferTimeoutError` is raised. A MISSION_ACK that is not ACCEPTED raises
:class:`MissionRejectedError` naming the item being transferred, the MAV_MISSION_RESULT and the
daemon's STATUSTEXT reason.
"""

from __future__ import annotations

import select
import time
from collections import deque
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
from offboard.io.udp import UdpEndpoint
from offboard.mavlink.codec import Encodable, raw_from_int_item, read_extensions
from offboard.mavlink.messages import CommandLong, Heartbeat, Peer
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_INVALID,
    MAV_STATE_ACTIVE,
    MAV_TYPE_GCS,
    command_name,
    command_result_name,
)
from offboard.mavlink.messages.mission import (
    AckIn,
    ClearAllIn,
    CountIn,
    ItemIn,
    RequestIn,
    RequestListIn,
)
from offboard.mavlink.motors import CLI_COMPONENT_ID, CLI_SYSTEM_ID, DAEMON_COMPONENT_ID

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
    """

    def __init__(
        self,
        url: str,
        target_system: int = 1,
        target_component: int = DAEMON_COMPONENT_ID,
        timeout_s: float = 1.5,
        retries: int = 5,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._link = UdpEndpoint(url, CLI_SYSTEM_ID, CLI_COMPONENT_ID)
        self._mav = self._link.mav
        self.target_system = target_system
        self.target_component = target_component
        self._me = Peer(CLI_SYSTEM_ID, CLI_COMPONENT_ID)
        self._target = Peer(target_system, target_component)
        self.timeout_s = timeout_s
        self.retries = retries
        self._clock = clock
        self._inbox: deque[Any] = deque()
        self.statustexts: list[str] = []
        """Every STATUSTEXT the daemon sent while we listened."""
        self.reached: list[int] = []
        """Every MISSION_ITEM_REACHED seq seen while we listened."""

    def close(self) -> None:
        """Close the socket."""
        self._link.close()

    def __enter__(self) -> MissionClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ plumbing
    def send(self, msg: Any) -> None:
        """Send a raw pymavlink message built with :attr:`mav` (tests of odd requests)."""
        self._link.send_mavlink(msg)

    def _send(self, value: Encodable) -> None:
        """Send a typed value (encoded by :mod:`offboard.mavlink.codec`)."""
        self._link.send(value)

    @property
    def mav(self) -> Any:
        """The pymavlink encoder with our ids (for :meth:`send`)."""
        return self._mav

    def heartbeat(self) -> None:
        """Announce ourselves (a GCS heartbeat), so a udpin peer learns our address."""
        self._send(Heartbeat(self._me, MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE))

    def _from_target(self, msg: Any) -> bool:
        return bool(
            msg.get_srcSystem() == self.target_system
            and msg.get_srcComponent() == self.target_component
        )

    def receive(self, types: Sequence[str], until_s: float) -> Any | None:
        """The next message of one of ``types`` from the target before ``until_s``, or None.

        STATUSTEXT and MISSION_ITEM_REACHED from the target are recorded on the way.
        """
        while True:
            while self._inbox:
                msg = self._inbox.popleft()
                if not self._from_target(msg):
                    continue
                kind = msg.get_type()
                if kind == "STATUSTEXT":
                    text = msg.text if isinstance(msg.text, str) else msg.text.decode()
                    self.statustexts.append(text.rstrip("\0"))
                elif kind == "MISSION_ITEM_REACHED":
                    self.reached.append(int(msg.seq))
                if kind in types:
                    return msg
            remaining = until_s - self._clock()
            if remaining <= 0:
                return None
            readable, _, _ = select.select([self._link], [], [], remaining)
            if readable:
                self._inbox.extend(entry[0] for entry in self._link.receive())

    def flush(self) -> None:
        """Drop every message already received (STATUSTEXT / REACHED still recorded)."""
        while True:
            readable, _, _ = select.select([self._link], [], [], 0.0)
            if not readable:
                break
            self._inbox.extend(entry[0] for entry in self._link.receive())
        self.receive((), self._clock())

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
        """COMMAND_LONG, re-sent (confirmation counting up) until a COMMAND_ACK comes.

        Raises:
            CommandFailedError: answered with anything but MAV_RESULT_ACCEPTED.
            TransferTimeoutError: no COMMAND_ACK within the retries.
        """
        self.heartbeat()
        texts_before = len(self.statustexts)
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        seven = (p[0], p[1], p[2], p[3], p[4], p[5], p[6])
        for confirmation in range(self.retries + 1):
            self._send(CommandLong(self._me, self._target, command, seven, confirmation))
            until = self._clock() + self.timeout_s
            while True:
                ack = self.receive(("COMMAND_ACK",), until)
                if ack is None or int(ack.command) == command:
                    break
            if ack is not None:
                self.receive(("STATUSTEXT",), self._clock() + 0.05)
                if int(ack.result) != 0:
                    raise CommandFailedError(
                        command, int(ack.result), self._last_reason(texts_before)
                    )
                return 0
        raise TransferTimeoutError(
            f"command {command_name(command)}: no COMMAND_ACK from the daemon"
        )

    def status(self, wait_s: float = 2.5) -> MissionStatus:
        """The next MISSION_CURRENT sent after this call (streamed at 1 Hz).

        Raises:
            TransferTimeoutError: none within ``wait_s``.
        """
        self.heartbeat()
        self.flush()
        msg = self.receive(("MISSION_CURRENT",), self._clock() + wait_s)
        if msg is None:
            raise TransferTimeoutError("status: no MISSION_CURRENT from the daemon")
        return MissionStatus(
            int(msg.seq),
            int(getattr(msg, "total", 0)),
            int(getattr(msg, "mission_state", 0)),
            int(getattr(msg, "mission_mode", 0)),
        )
