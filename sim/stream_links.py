"""The emulator's links besides UDP: a TCP server, a pty pair and a serial device.

* ``tcpin:HOST:PORT``: a TCP server for one client at a time, as ArduPilot SITL's serial0
  (TCP 5760) is: a new client replaces the old one; port 0 binds an ephemeral port (the
  summary line reports it as ``port N``, as for UDP). A client connects with ``tcp:HOST:PORT``.
* ``pty:`` / ``pty:BAUD``: a pseudo-terminal pair (``os.openpty``), the slave in raw mode, the
  emulator on the master; a client opens the slave with ``serial:SLAVE:BAUD``. The slave's
  path is in the summary line (``device /dev/pts/N``) and, with ``--pty-link PATH``, at PATH as
  a symlink (replaced atomically, so a client reopening PATH after the emulator restarted finds
  the new pair). The emulator keeps its own descriptor of the slave open, so that its master
  never reads EIO while no client has the slave open.
* ``serial:DEVICE:BAUD``: a real serial device (pyserial opens it, as the daemon does).

Byte streams carry frames cut anywhere: each link parses what it reads with its own
:class:`offboard.mavlink.codec.StreamParser` (:meth:`decode`), so the vehicle sees whole
frames and a :class:`~offboard.mavlink.messages.BadFrame` per bad stretch, as over UDP.

A serial line (pty or device) is slow: what the emulator sends is paced at the baud rate,
10 bits a byte (8N1), by :class:`PacedTx`, a model of a UART's transmit buffer of
:data:`TX_BUFFER_BYTES`: a frame leaves when the line has sent the frames before it, and a
frame that does not fit the buffer is dropped and counted (``paced.dropped``), so a link too
slow for the telemetry shows as lost and late telemetry. :func:`telemetry_budget` says
whether the telemetry fits a baud rate.
"""

from __future__ import annotations

import contextlib
import errno
import os
import socket
import time
import tty
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from offboard.errors import LinkError
from offboard.io.link_url import PtyUrl, SerialUrl, TcpUrl
from offboard.io.uart import SerialTransport
from offboard.mavlink.codec import ParsedDatagram, StreamParser

TX_BUFFER_BYTES = 1024
"""The modelled UART transmit buffer: frames beyond it are dropped, bytes."""
BITS_PER_BYTE = 10
"""8N1: a start bit, 8 data bits, a stop bit."""
BACKLOG_LIMIT_BYTES = 65536
"""What a stream link holds for the kernel at most (a TCP client that stopped reading)."""
READ_BYTES = 65536
V2_OVERHEAD_BYTES = 12
"""MAVLink 2 header (10) and CRC (2) around each payload."""
PAYLOAD_BYTES = {
    "ATTITUDE": 28,
    "LOCAL_POSITION_NED": 28,
    "ESC_STATUS": 57,
    "HEARTBEAT": 9,
    "SYS_STATUS": 43,
}
"""Largest payload of each message the emulator streams, bytes (MAVLink 2 trims trailing
zeros, so frames are often shorter: the budget is an upper bound)."""


def telemetry_bytes_per_s(state_rate_hz: float, esc_rate_hz: float) -> float:
    """Bytes a second of the emulator's stream: ATTITUDE + LOCAL_POSITION_NED at
    ``state_rate_hz``, ESC_STATUS at ``esc_rate_hz``, HEARTBEAT and SYS_STATUS at 1 Hz."""
    frame = {name: size + V2_OVERHEAD_BYTES for name, size in PAYLOAD_BYTES.items()}
    return (
        (frame["ATTITUDE"] + frame["LOCAL_POSITION_NED"]) * state_rate_hz
        + frame["ESC_STATUS"] * esc_rate_hz
        + frame["HEARTBEAT"]
        + frame["SYS_STATUS"]
    )


def telemetry_budget(baud: int, state_rate_hz: float, esc_rate_hz: float) -> str:
    """One line: the telemetry's share of a serial line at ``baud`` (10 bits a byte)."""
    need = telemetry_bytes_per_s(state_rate_hz, esc_rate_hz)
    have = baud / BITS_PER_BYTE
    verdict = "fits" if need <= 0.5 * have else "tight" if need <= have else "does NOT fit"
    return (
        f"telemetry {need:.0f} B/s (state {state_rate_hz:g} Hz, ESC {esc_rate_hz:g} Hz) of "
        f"{have:.0f} B/s at {baud} baud: {100 * need / have:.0f} %, {verdict}"
    )


class PacedTx:
    """Frames released at a serial line's pace through a bounded transmit buffer.

    Args:
        baud: line rate, bit/s (10 bits a byte).
        capacity_bytes: the buffer; a frame that would overflow it is dropped.
    """

    def __init__(self, baud: int, capacity_bytes: int = TX_BUFFER_BYTES) -> None:
        self.byte_s = BITS_PER_BYTE / baud
        self.capacity_bytes = capacity_bytes
        self._queue: deque[tuple[float, bytes]] = deque()
        self._queued_bytes = 0
        self._busy_until_s = 0.0
        self.offered = 0
        self.dropped = 0

    def offer(self, frame: bytes, now_s: float) -> bool:
        """Queue ``frame`` at ``now_s`` (monotonic, s); False if the buffer is full."""
        self.offered += 1
        if self._queued_bytes + len(frame) > self.capacity_bytes:
            self.dropped += 1
            return False
        done_s = max(now_s, self._busy_until_s) + len(frame) * self.byte_s
        self._busy_until_s = done_s
        self._queue.append((done_s, frame))
        self._queued_bytes += len(frame)
        return True

    def due(self, now_s: float) -> list[bytes]:
        """The frames whose last byte has left the line by ``now_s``."""
        out: list[bytes] = []
        while self._queue and self._queue[0][0] <= now_s:
            frame = self._queue.popleft()[1]
            self._queued_bytes -= len(frame)
            out.append(frame)
        return out

    def next_due_s(self) -> float | None:
        """When the next frame is due (None: nothing queued)."""
        return self._queue[0][0] if self._queue else None


class EmulatorLink(Protocol):
    """What :class:`sim.emulator.Emulator` needs of a link (UDP, TCP server, pty, serial)."""

    send_errors: int

    @property
    def port(self) -> int:
        """The local port (0 for a pty or a serial device)."""
        ...

    @property
    def url(self) -> str:
        """What is served, as a URL (the actual port of port 0)."""
        ...

    def describe(self) -> str:
        """Extra words for the summary line ('' if none)."""
        ...

    def filenos(self) -> list[int]:
        """The descriptors to ``select`` on now."""
        ...

    def receive(self) -> list[bytes]:
        """What waits (datagrams, or stream chunks in order), non-blocking."""
        ...

    def parse(self, data: bytes) -> ParsedDatagram:
        """The frames of one received datagram or chunk (a stream's parser keeps state)."""
        ...

    def send(self, frame: bytes) -> None:
        """Send (or queue, on a paced line) one frame."""
        ...

    def pump(self, now_s: float) -> None:
        """Write what a paced line has due by ``now_s``."""
        ...

    def next_due_s(self) -> float | None:
        """When a paced frame is next due (None: nothing queued)."""
        ...

    def close(self) -> None:
        """Release the descriptors."""
        ...


class _Backlog:
    """Bytes a non-blocking stream did not take yet, written before the next frame."""

    def __init__(self, limit_bytes: int = BACKLOG_LIMIT_BYTES) -> None:
        self.data = bytearray()
        self.limit_bytes = limit_bytes

    def write(self, writer: Callable[[bytes], int], frame: bytes) -> bool:
        """Write the backlog then ``frame`` (keeping what is not taken); False: dropped.

        Raises:
            OSError: the stream failed (not a full buffer).
        """
        if self.data:
            self._flush(writer)
        if self.data:
            if len(self.data) + len(frame) > self.limit_bytes:
                return False
            self.data += frame
            return True
        try:
            written = writer(frame)
        except (BlockingIOError, InterruptedError):
            written = 0
        if written < len(frame):
            if len(frame) - written > self.limit_bytes:
                return False
            self.data += frame[written:]
        return True

    def _flush(self, writer: Callable[[bytes], int]) -> None:
        while self.data:
            try:
                written = writer(bytes(self.data))
            except (BlockingIOError, InterruptedError):
                return
            if written <= 0:
                return
            del self.data[:written]


class TcpServerLink:
    """``tcpin:HOST:PORT``: one TCP client at a time; a new client replaces the old one.

    Raises:
        LinkError: the port cannot be bound.
    """

    def __init__(self, url: TcpUrl) -> None:
        self.host = url.host
        self.send_errors = 0
        self.clients = 0
        """Clients accepted so far."""
        self._client: socket.socket | None = None
        self._parser = StreamParser()
        self._backlog = _Backlog()
        try:
            self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._listener.bind((url.host, url.port))
            self._listener.listen(1)
            self._listener.setblocking(False)
        except OSError as err:
            raise LinkError(f"cannot serve {url}: {err.strerror or err}") from err

    @property
    def port(self) -> int:
        """The port bound (the ephemeral one for port 0)."""
        return int(self._listener.getsockname()[1])

    @property
    def url(self) -> str:
        """``tcpin:HOST:PORT`` with the actual port."""
        return f"tcpin:{self.host}:{self.port}"

    def describe(self) -> str:
        """How a client connects."""
        return f"(a client connects with tcp:{self.host}:{self.port})"

    def filenos(self) -> list[int]:
        """The listener, and the client if there is one."""
        fds = [self._listener.fileno()]
        if self._client is not None:
            fds.append(self._client.fileno())
        return fds

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # e.g. ECONNABORTED: the client gave up before we took it
            self._drop_client()
            client.setblocking(False)
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._client = client
            self.clients += 1

    def _drop_client(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        self._parser.reset()
        self._backlog.data.clear()

    def receive(self) -> list[bytes]:
        """New clients accepted, then every chunk the client sent (its end: it is dropped)."""
        self._accept()
        out: list[bytes] = []
        while self._client is not None:
            try:
                data = self._client.recv(READ_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                data = b""
            if not data:
                self._drop_client()
                break
            out.append(data)
        return out

    def parse(self, data: bytes) -> ParsedDatagram:
        """A chunk through the stream parser."""
        return self._parser.parse(data)

    def send(self, frame: bytes) -> None:
        """Send to the client (nobody connected: the frame is dropped, as UDP with no peer)."""
        client = self._client
        if client is None:
            return
        try:
            sent = self._backlog.write(lambda b: client.send(b, socket.MSG_NOSIGNAL), frame)
        except OSError:
            self._drop_client()
            sent = False
        if not sent:
            self.send_errors += 1

    def pump(self, now_s: float) -> None:
        """Nothing is paced on TCP."""

    def next_due_s(self) -> float | None:
        """Nothing is paced on TCP."""
        return None

    def close(self) -> None:
        """Close the client and the listener."""
        self._drop_client()
        self._listener.close()


class _PacedStream:
    """A serial-like stream: reads parsed as a stream, sends paced at the baud rate."""

    def __init__(self, baud: int) -> None:
        self.baud = baud
        self.send_errors = 0
        self.paced = PacedTx(baud)
        self._parser = StreamParser()
        self._backlog = _Backlog(TX_BUFFER_BYTES)

    @property
    def port(self) -> int:
        """A serial line has no port."""
        return 0

    def parse(self, data: bytes) -> ParsedDatagram:
        """A chunk through the stream parser."""
        return self._parser.parse(data)

    def send(self, frame: bytes) -> None:
        """Queue a frame on the paced line (a full buffer drops it: ``paced.dropped``)."""
        self.paced.offer(frame, time.monotonic())

    def next_due_s(self) -> float | None:
        """When the line has its next frame sent."""
        return self.paced.next_due_s()

    def pump(self, now_s: float) -> None:
        """Write the frames the line has sent by ``now_s``."""
        for frame in self.paced.due(now_s):
            try:
                if not self._backlog.write(self._write, frame):
                    self.send_errors += 1
            except OSError:
                self.send_errors += 1

    def _write(self, data: bytes) -> int:
        raise NotImplementedError


class PtyLink(_PacedStream):
    """``pty:BAUD``: the master of a new pty pair; a client opens the slave.

    Args:
        url: the parsed URL (its baud paces what we send).
        link_path: where to put a symlink to the slave (replaced atomically), or None.

    Raises:
        LinkError: no pty can be created, or the symlink cannot be written.
    """

    def __init__(self, url: PtyUrl, link_path: Path | None = None) -> None:
        super().__init__(url.baud)
        try:
            self._master, self._slave = os.openpty()
            tty.setraw(self._slave)
            os.set_blocking(self._master, False)
            self.slave_path = os.ttyname(self._slave)
        except OSError as err:
            raise LinkError(f"cannot create a pty pair: {err.strerror or err}") from err
        self.link_path = link_path
        if link_path is not None:
            temporary = link_path.with_name(f".{link_path.name}.{os.getpid()}")
            try:
                with contextlib.suppress(FileNotFoundError):
                    temporary.unlink()
                temporary.symlink_to(self.slave_path)
                temporary.replace(link_path)
            except OSError as err:
                self.close()
                raise LinkError(f"cannot link {link_path} to the pty: {err.strerror}") from err

    @property
    def url(self) -> str:
        """``pty:BAUD``."""
        return f"pty:{self.baud}"

    def describe(self) -> str:
        """The slave's path, how a client opens it."""
        where = self.slave_path if self.link_path is None else str(self.link_path)
        return f"device {self.slave_path} (a client opens serial:{where}:{self.baud})"

    def filenos(self) -> list[int]:
        """The master."""
        return [self._master]

    def receive(self) -> list[bytes]:
        """What the client wrote to the slave."""
        out: list[bytes] = []
        while True:
            try:
                data = os.read(self._master, READ_BYTES)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError as err:  # EIO cannot happen while we hold the slave; be safe
                if err.errno == errno.EIO:
                    return out
                raise LinkError(f"pty {self.slave_path}: {err.strerror}") from err
            if not data:
                return out
            out.append(data)

    def _write(self, data: bytes) -> int:
        return os.write(self._master, data)

    def close(self) -> None:
        """Close both ends; remove the symlink if it still points to our slave."""
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        link = self.link_path
        if link is not None:
            with contextlib.suppress(OSError):
                if os.readlink(link) == self.slave_path:
                    link.unlink()


class SerialDeviceLink(_PacedStream):
    """``serial:DEVICE:BAUD``: a real device (a USB adapter wired to the companion computer).

    Raises:
        LinkError: the device cannot be opened.
    """

    def __init__(self, url: SerialUrl) -> None:
        super().__init__(url.baud)
        self.device = url.device
        self._transport = SerialTransport(url)
        try:
            self._transport.open()
        except OSError as err:
            raise LinkError(f"cannot open {url}: {err.strerror or err}") from err

    @property
    def url(self) -> str:
        """``serial:DEVICE:BAUD``."""
        return f"serial:{self.device}:{self.baud}"

    def describe(self) -> str:
        """The device."""
        return f"device {self.device}"

    def filenos(self) -> list[int]:
        """The device."""
        return [self._transport.fileno()]

    def receive(self) -> list[bytes]:
        """What the device received.

        Raises:
            LinkError: the device failed (unplugged).
        """
        out: list[bytes] = []
        while True:
            try:
                data = self._transport.read(READ_BYTES)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError as err:
                raise LinkError(f"{self.url}: {err.strerror or err}") from err
            if not data:
                return out
            out.append(data)

    def _write(self, data: bytes) -> int:
        return self._transport.write(data)

    def close(self) -> None:
        """Close the device."""
        self._transport.close()


__all__ = [
    "BITS_PER_BYTE",
    "TX_BUFFER_BYTES",
    "EmulatorLink",
    "PacedTx",
    "PtyLink",
    "SerialDeviceLink",
    "TcpServerLink",
    "telemetry_budget",
    "telemetry_bytes_per_s",
]
