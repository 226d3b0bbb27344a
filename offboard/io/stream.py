"""MAVLink over a byte stream (TCP client, serial line), reconnecting, select-able.

A stream carries frames cut anywhere: :class:`offboard.mavlink.codec.StreamParser` reassembles
them (and counts garbage in ``counters.rx_bad``). The arrival time of a message is the time
the read that completed its frame returned: only UDP has kernel receive timestamps
(``SO_TIMESTAMPNS``), so over a stream the arrival time is the read time.

Reconnection. When the peer goes away (a TCP peer closes or resets; a serial device reports
EIO / ENXIO or end of file, as an unplugged USB adapter or a closed pty master does), the
endpoint closes the descriptor, logs one warning, counts ``counters.link_drops`` and retries
about once a second (:data:`RETRY_S`) until the link is back (one info line, and
``counters.link_reconnects``). It never blocks and never raises into its caller: a TCP connect
is non-blocking, a serial device is opened with ``O_NONBLOCK``. Sends while the link is down
are dropped and counted in ``counters.tx_errors``. A link that cannot be had at the start is
retried the same way (the daemon then waits for its vehicle as it would over UDP).

The descriptor changes on reconnection, so a ``select`` user must ask :meth:`fileno` on every
iteration. While down, :meth:`fileno` is a :class:`~offboard.io.retry_timer.RetryTimer` armed
for the next attempt (it becomes readable when the attempt is due: the caller's
:meth:`receive_timed` then makes it); while a TCP connect is in progress it is the connecting
socket (readable when the connect fails, or once the connected peer sends). A connect that
succeeds to a silent peer is noticed by the next send or receive, and one that hangs is given
up after :data:`CONNECT_TIMEOUT_S` the same way.

With a :class:`~offboard.mavlink.signing.LinkSigning`, every frame sent is signed and only
signed, fresh frames (or those on its allow-list) are received (:mod:`offboard.io.link_signing`).

Sends are written at once; what the kernel does not take (a full socket buffer, a serial line
slower than the traffic) waits in a buffer of :data:`TX_BACKLOG_BYTES`, written before the
next frame; a frame that does not fit is dropped and counted in ``tx_errors``.
"""

from __future__ import annotations

import logging
import select
import struct
import time
from collections.abc import Callable
from typing import BinaryIO, Literal, Protocol

from offboard.io.counters import LinkCounters
from offboard.io.link_signing import admit, sign_out
from offboard.io.link_url import SerialUrl, TcpUrl, url_text
from offboard.io.retry_timer import RetryTimer
from offboard.mavlink.codec import Encodable, Encoder, Mavlink, MavlinkMessage, StreamParser
from offboard.mavlink.messages import Peer
from offboard.mavlink.signing import LinkSigning

RETRY_S = 1.0
"""A link that is down is tried again this often, s."""
CONNECT_TIMEOUT_S = 3.0
"""A TCP connect still in progress after this long is abandoned (and retried), s."""
TX_BACKLOG_BYTES = 4096
"""Bytes a stream endpoint holds for the kernel at most; a frame beyond is dropped."""
READ_BYTES = 65536

_LOG = logging.getLogger("offboard.io.stream")


class Transport(Protocol):
    """What :class:`StreamEndpoint` needs of a byte stream (TCP socket, serial device)."""

    def open(self) -> bool:
        """Start opening; True if open now, False if a connect is in progress.

        Raises:
            OSError: it cannot be opened now (retried later).
        """
        ...

    def connected(self) -> bool:
        """Whether an open in progress has completed.

        Raises:
            OSError: it failed.
        """
        ...

    def fileno(self) -> int:
        """The descriptor (valid between :meth:`open` and :meth:`close`)."""
        ...

    def read(self, size: int) -> bytes:
        """Up to ``size`` bytes; b'' at end of stream.

        Raises:
            BlockingIOError: nothing to read now.
            OSError: the stream failed.
        """
        ...

    def write(self, data: bytes) -> int:
        """Write what the kernel takes now; returns the count.

        Raises:
            BlockingIOError: nothing can be written now.
            OSError: the stream failed.
        """
        ...

    def close(self) -> None:
        """Close the descriptor (idempotent)."""
        ...

    def peer(self) -> tuple[str, int]:
        """Who we talk to: (host, port) or (device, baud)."""
        ...

    def local_port(self) -> int:
        """Our local port (0 if there is none, as on a serial line)."""
        ...


class StreamEndpoint:
    """One MAVLink 2 endpoint on a reconnecting byte stream (see the module docstring).

    Args:
        url: the parsed ``tcp:`` or ``serial:`` URL.
        transport: the byte stream.
        system_id, component_id: our identity, stamped on everything we send.
        tlog: optional binary file receiving every read and every frame sent, tlog format
            (a big-endian 64-bit microsecond wall-clock stamp before each chunk).
        clock: monotonic clock for the retries, s.
        signing: sign what is sent and refuse what is not signed with its key (None: off).

    Raises:
        LinkError: the retry timer cannot be created.
    """

    def __init__(
        self,
        url: TcpUrl | SerialUrl,
        transport: Transport,
        system_id: int,
        component_id: int,
        tlog: BinaryIO | None = None,
        clock: Callable[[], float] = time.monotonic,
        signing: LinkSigning | None = None,
    ) -> None:
        self.url = url
        self.signing = signing
        """The link's signing state (None: signing off)."""
        self.system_id = system_id
        self.component_id = component_id
        self.counters = LinkCounters()
        self.encoder = Encoder(system_id, component_id)
        self._transport = transport
        self._tlog = tlog
        self._clock = clock
        self._parser = StreamParser()
        self._timer = RetryTimer()
        self._backlog = bytearray()
        self.state: Literal["up", "connecting", "down"] = "down"
        self._was_up = False
        self._reported = False
        """Whether the current outage has been logged."""
        self._down_since_s = clock()
        self._connect_deadline_s = 0.0
        self._attempt()

    # ------------------------------------------------------------------ identity
    @property
    def identity(self) -> Peer:
        """Our (system, component)."""
        return self.encoder.identity

    @property
    def mav(self) -> Mavlink:
        """The pymavlink encoder with our ids (send what it builds with :meth:`send_mavlink`)."""
        return self.encoder.mav

    @property
    def peers(self) -> tuple[tuple[str, int], ...]:
        """The peer while the link is up, else nobody."""
        return (self._transport.peer(),) if self.state == "up" else ()

    @property
    def local_port(self) -> int:
        """Our local TCP port while connected (0 on a serial line, or while down)."""
        return self._transport.local_port() if self.state == "up" else 0

    @property
    def up(self) -> bool:
        """Whether the link is up."""
        return self.state == "up"

    def fileno(self) -> int:
        """The descriptor to ``select`` on now (it changes on reconnection: ask every time).

        Up: the socket or device. Connecting: the connecting socket. Down: the retry timer,
        readable when the next attempt is due.
        """
        if self.state == "down":
            return self._timer.fileno()
        return self._transport.fileno()

    # ------------------------------------------------------------------ connection
    def _attempt(self) -> None:
        """Try to (re)open now; never raises."""
        self._timer.clear()
        try:
            done = self._transport.open()
        except OSError as err:
            self._failed(err.strerror or str(err))
            return
        if done:
            self._came_up()
        else:
            self.state = "connecting"
            self._connect_deadline_s = self._clock() + CONNECT_TIMEOUT_S

    def _came_up(self) -> None:
        self.state = "up"
        self._parser.reset()
        self._backlog.clear()
        fields = {"url": url_text(self.url), "down_s": round(self._clock() - self._down_since_s, 3)}
        if self._was_up:
            self.counters.link_reconnects += 1
            _LOG.warning(f"{url_text(self.url)}: link back", extra={"fields": fields})
        else:
            _LOG.info(f"{url_text(self.url)}: link up", extra={"fields": fields})
        self._was_up = True
        self._reported = False

    def _failed(self, reason: str) -> None:
        """An attempt failed: close, report once per outage, retry in :data:`RETRY_S`."""
        self._transport.close()
        self.state = "down"
        self._timer.arm(RETRY_S)
        if not self._reported:
            self._reported = True
            _LOG.warning(
                f"{url_text(self.url)}: not connected ({reason}); retrying every {RETRY_S:g} s",
                extra={"fields": {"url": url_text(self.url), "reason": reason}},
            )

    def _lost(self, reason: str) -> None:
        """The link was up and went away."""
        self.counters.link_drops += 1
        self._down_since_s = self._clock()
        self._transport.close()
        self.state = "down"
        self._timer.arm(RETRY_S)
        self._reported = True
        _LOG.warning(
            f"{url_text(self.url)}: link lost ({reason}); retrying every {RETRY_S:g} s",
            extra={"fields": {"url": url_text(self.url), "reason": reason}},
        )

    def _service(self) -> None:
        """Advance the connection: a due retry, a connect that completed, failed or hung."""
        if self.state == "down":
            if self._timer_due():
                self._attempt()
            return
        if self.state == "connecting":
            try:
                done = self._transport.connected()
            except OSError as err:
                self._failed(err.strerror or str(err))
                return
            if done:
                self._came_up()
            elif self._clock() >= self._connect_deadline_s:
                self._failed(f"connect timed out after {CONNECT_TIMEOUT_S:g} s")

    def _timer_due(self) -> bool:
        readable, _, _ = select.select([self._timer.fileno()], [], [], 0.0)
        return bool(readable)

    def trust(self, sender: Peer) -> None:
        """Nothing: a stream has its one peer (nothing can push it out)."""

    # ------------------------------------------------------------------ receiving
    def receive(self) -> list[tuple[MavlinkMessage, int]]:
        """Every complete message waiting, with its arrival time (see :meth:`receive_timed`)."""
        return [(msg, arrival_ns) for msg, arrival_ns, _ in self.receive_timed()]

    def receive_timed(self) -> list[tuple[MavlinkMessage, int, int]]:
        """Every complete message waiting: (pymavlink message, arrival ns, read ns).

        Both times are the ``time.time_ns`` of the read that completed the frame: a stream has
        no kernel receive timestamps. Also where a link that is down is retried (when its
        timer says so) and a connect in progress is completed. Never raises: a stream that
        fails is reported and retried (see the module docstring).
        """
        self._service()
        out: list[tuple[MavlinkMessage, int, int]] = []
        if self.state != "up":
            return out
        self._flush_backlog()
        while self.state == "up":
            try:
                data = self._transport.read(READ_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as err:
                self._lost(err.strerror or str(err))
                break
            if not data:
                self._lost("end of stream")
                break
            read_ns = time.time_ns()
            self.counters.rx_datagrams += 1
            if self._tlog is not None:
                self._write_tlog(data)
            parsed = self._parser.parse(data)
            self.counters.rx_bad += len(parsed.bad)
            self.counters.rx_messages += len(parsed.messages)
            messages = parsed.messages
            if self.signing is not None:
                messages = tuple(admit(self.signing, messages, self.counters, read_ns))
            out.extend((msg, read_ns, read_ns) for msg in messages)
        return out

    # ------------------------------------------------------------------ sending
    def send(self, value: Encodable, sender: Peer | None = None) -> bool:
        """Encode a typed value and send it; False if it was not sent (link down, buffer full).

        ``sender``: the header's ids if not the value's ``source`` or ours.
        """
        return self.send_bytes(self.encoder.pack(value, sender))

    def send_timed(self, value: Encodable) -> int | None:
        """Send ``value``; the time the write returned, ns (``time.time_ns`` clock), or None
        if it was not sent. (A byte stream has no kernel transmit stamp per frame here.)"""
        return time.time_ns() if self.send(value) else None

    def send_mavlink(self, msg: MavlinkMessage) -> bool:
        """Pack a pymavlink message built with :attr:`mav` and send it."""
        return self.send_bytes(self.encoder.pack_mavlink(msg))

    def send_bytes(self, data: bytes) -> bool:
        """Send an already packed frame (signed first when signing is on); False (counted in
        ``tx_errors``, or ``tx_unsigned_dropped`` if it cannot be signed) if it was dropped."""
        if self.signing is not None:
            signed = sign_out(self.signing, data, self.counters)
            if signed is None:
                return False
            data = signed
        if self.state != "up":
            self._service()
        if self.state != "up" or not self._write(data):
            self.counters.tx_errors += 1
            return False
        self.counters.tx_messages += 1
        if self._tlog is not None:
            self._write_tlog(data)
        return True

    def _write(self, data: bytes) -> bool:
        """Write ``data`` after the backlog, or keep it in the backlog; False: dropped."""
        if not self._flush_backlog():
            if self.state != "up" or len(self._backlog) + len(data) > TX_BACKLOG_BYTES:
                return False
            self._backlog += data
            return True
        try:
            written = self._transport.write(data)
        except (BlockingIOError, InterruptedError):
            written = 0
        except OSError as err:
            self._lost(err.strerror or str(err))
            return False
        if written < len(data):
            self._backlog += data[written:]
        return True

    def _flush_backlog(self) -> bool:
        """Write what waits; True if nothing waits any more."""
        while self._backlog and self.state == "up":
            try:
                written = self._transport.write(bytes(self._backlog))
            except (BlockingIOError, InterruptedError):
                return False
            except OSError as err:
                self._lost(err.strerror or str(err))
                return False
            if written <= 0:
                return False
            del self._backlog[:written]
        return not self._backlog

    def _write_tlog(self, data: bytes) -> None:
        if self._tlog is not None:
            self._tlog.write(struct.pack(">Q", time.time_ns() // 1000) + data)

    def close(self) -> None:
        """Close the stream, the retry timer and the tlog (which the endpoint owns)."""
        self._transport.close()
        self._timer.close()
        self.state = "down"
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None


__all__ = [
    "CONNECT_TIMEOUT_S",
    "RETRY_S",
    "TX_BACKLOG_BYTES",
    "StreamEndpoint",
    "Transport",
]
