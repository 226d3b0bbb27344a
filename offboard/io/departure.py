"""When a frame left: the kernel's transmit timestamp of a datagram (Linux ``SO_TIMESTAMPING``).

The daemon's latency is from a state's arrival (the kernel's receive timestamp,
``SO_TIMESTAMPNS``) to its command's departure. The time ``sendto`` returns is not the
departure: on loopback, and on a loaded machine, the send wakes the receiver, which may run
first, so the sender gets its CPU back a millisecond or more after the frame left. The kernel
stamps the frame as its driver transmits it (``SOF_TIMESTAMPING_TX_SOFTWARE``: loopback, and
the network drivers that call ``skb_tx_timestamp``), on the ``time.time_ns`` clock, and hands
the stamp back on the socket's error queue.

Only the frames sent with :data:`STAMP_REQUEST` are stamped (a per-message control message):
the socket is set to report software stamps and to return the stamp alone
(``SOF_TIMESTAMPING_OPT_TSONLY``), and :func:`read_departures_since_ns` reads the stamps of
the frames just sent from the error queue, past any older one left there (no drain before a
send: one system call less on the latency path). An error queue left full would keep
``select`` waking (it reports the socket readable) and would count against the receive
buffer: :func:`drain` empties it (the endpoint does when it is woken with nothing to read).
"""

from __future__ import annotations

import socket
import struct

SO_TIMESTAMPING = 37
"""Linux ``SO_TIMESTAMPING`` (= ``SCM_TIMESTAMPING``; the socket module does not export it)."""
SOF_TIMESTAMPING_TX_SOFTWARE = 1 << 1
SOF_TIMESTAMPING_SOFTWARE = 1 << 4
SOF_TIMESTAMPING_OPT_TSONLY = 1 << 11
_TIMESPEC = struct.Struct("@ll")
STAMP_REQUEST: list[tuple[int, int, bytes]] = [
    (socket.SOL_SOCKET, SO_TIMESTAMPING, struct.pack("@I", SOF_TIMESTAMPING_TX_SOFTWARE))
]
"""``sendmsg`` ancillary data asking for the transmit stamp of that one message."""
STAMPS_CMSG_SPACE = socket.CMSG_SPACE(3 * _TIMESPEC.size)
"""Room for one ``SCM_TIMESTAMPING`` message (three timespecs: software, two hardware)."""
_ERRQUEUE_CMSG_SPACE = 512
"""An error-queue entry carries the stamps, the extended error and, with ``SO_TIMESTAMPNS``
on, a second copy of the time: room for all of them."""
MAX_DRAINED = 64
"""Entries read from the error queue in one call (it holds a few: one per stamped frame)."""


def enable(sock: socket.socket) -> bool:
    """Let ``sock`` report software transmit stamps of the frames that ask for one.

    Returns False where the kernel refuses (not Linux, or too old): the caller then falls back
    to the time its send returned.
    """
    try:
        sock.setsockopt(
            socket.SOL_SOCKET,
            SO_TIMESTAMPING,
            SOF_TIMESTAMPING_SOFTWARE | SOF_TIMESTAMPING_OPT_TSONLY,
        )
    except OSError:
        return False
    return True


def _next_entry_ns(sock: socket.socket) -> list[int] | None:
    """The transmit stamps (ns, ``time.time_ns`` clock) of the next entry of ``sock``'s error
    queue, in order; None when the queue is empty (or holds an ICMP error: nothing of ours)."""
    try:
        _, ancillary, _, _ = sock.recvmsg(1, _ERRQUEUE_CMSG_SPACE, socket.MSG_ERRQUEUE)
    except (BlockingIOError, InterruptedError):
        return None
    except OSError:
        return None  # (an ICMP error queued by the kernel)
    stamps: list[int] = []
    for level, kind, payload in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPING:
            sec, nsec = _TIMESPEC.unpack_from(payload)
            if sec or nsec:
                stamps.append(sec * 1_000_000_000 + nsec)
    return stamps


def read_departure_ns(sock: socket.socket) -> int | None:
    """Empty ``sock``'s error queue; the latest transmit stamp in it, ns (``time.time_ns``
    clock), or None if it held none."""
    latest: int | None = None
    for _ in range(MAX_DRAINED):
        stamps = _next_entry_ns(sock)
        if stamps is None:
            break
        if stamps:
            latest = stamps[-1]
    return latest


def read_departures_since_ns(sock: socket.socket, since_ns: int, count: int) -> int | None:
    """The latest transmit stamp at or after ``since_ns`` (ns, ``time.time_ns`` clock) of the
    ``count`` frames just sent, or None if none of them has one yet.

    Reads the error queue until ``count`` such stamps came (loopback stamps a frame before
    its send returns: no read is wasted on an empty queue) or the queue is empty; older
    stamps (left over from earlier sends) are read past. What is left is drained by the next
    call, or by :func:`drain`.
    """
    latest: int | None = None
    found = 0
    for _ in range(MAX_DRAINED):
        stamps = _next_entry_ns(sock)
        if stamps is None:
            break
        for stamp_ns in stamps:
            if stamp_ns >= since_ns:
                latest = stamp_ns if latest is None else max(latest, stamp_ns)
                found += 1
        if found >= count:
            break
    return latest


def drain(sock: socket.socket) -> None:
    """Empty ``sock``'s error queue (stamps that came after their frame's send was timed)."""
    read_departure_ns(sock)


__all__ = [
    "SO_TIMESTAMPING",
    "STAMPS_CMSG_SPACE",
    "STAMP_REQUEST",
    "drain",
    "enable",
    "read_departure_ns",
    "read_departures_since_ns",
]
