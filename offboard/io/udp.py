"""MAVLink over UDP: one non-blocking socket, select-able, timestamped, optionally logged.

One of the endpoints behind :class:`offboard.io.endpoint.Endpoint` (open any of them with
:func:`offboard.io.endpoint.open_endpoint`); TCP and serial links are in
:mod:`offboard.io.stream`.

The endpoint moves frames; :mod:`offboard.mavlink.codec` parses each datagram (no parser
state carried from one datagram to the next) and packs each value. Two modes:

* ``udpout:HOST:PORT`` sends to HOST:PORT and hears the replies, from that address only
  (the link is *pinned*: a datagram from any other address or port is counted in
  ``counters.rx_foreign`` and dropped unread). The socket is bound to ``bind``
  (``HOST[:PORT]``), by default to the local address the route to HOST leaves from
  (127.0.0.1 for a loopback HOST), on an ephemeral port; we must talk first so that the
  peer learns our address;
* ``udpin:HOST:PORT`` binds HOST:PORT and answers whoever sent to it, or, given a ``peer``
  (``HOST:PORT``), is pinned to that one peer as a ``udpout`` link is. Port 0 binds an
  ephemeral port.

The peers a ``udpin`` link answers are kept flood-proof: a peer :meth:`UdpEndpoint.trust`
names (the daemon trusts a ground station that sent an authorised message,
:mod:`offboard.core.authority`) keeps its place among up to :data:`MAX_TRUSTED` trusted
ones; every other address that sent a MAVLink message shares a pool of :data:`POOL_SIZE`
(most recent first). A flood of new source ports only churns the pool: the trusted peers
and the fixed targets keep receiving, and the tables stay bounded.

Either mode may also send to fixed ``targets`` (``HOST:PORT``: a ground station that listens
and waits to be spoken to, as QGroundControl does on 14550) and to a ``broadcast`` address
(SO_BROADCAST), before anyone has spoken. A message with a target goes only to the address
that target was heard from (:class:`offboard.io.peer_book.PeerBook`: a MISSION_ACK for one
GCS does not reach another), and a peer that spoke MAVLink 1 gets MAVLink 1 frames
(:func:`offboard.mavlink.codec.frame_as_v1`; a message with no MAVLink 1 form, such as
PROTOCOL_VERSION, goes as MAVLink 2).

With a :class:`~offboard.mavlink.signing.LinkSigning` (``signing``), every frame sent is
signed and only signed, fresh frames (or those on its allow-list) are received
(:mod:`offboard.io.link_signing`); a datagram with none of those teaches no peer.

The arrival time of a datagram is the kernel's receive timestamp where Linux gives one
(``SO_TIMESTAMPNS``), so the daemon can time a state from arrival to command departure.
"""

from __future__ import annotations

import errno
import socket
import struct
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import BinaryIO, Literal

from offboard.errors import LinkError
from offboard.io import departure
from offboard.io.counters import LinkCounters
from offboard.io.link_signing import admit, sign_out
from offboard.io.peer_book import Address, PeerBook
from offboard.mavlink.codec import (
    DatagramParser,
    Encodable,
    Encoder,
    Mavlink,
    MavlinkMessage,
    frame_as_v1,
    is_unverified,
    is_v1,
    sender_ids,
)
from offboard.mavlink.messages import Peer
from offboard.mavlink.signing import LinkSigning

MAX_TRUSTED = 8
"""Trusted peers kept (the least recently heard of them forgotten first)."""
POOL_SIZE = 8
"""Untrusted peers answered (most recent first): a telemetry viewer, a GCS not yet trusted."""
MAX_PEERS = MAX_TRUSTED + POOL_SIZE
READ_BURST = 8
"""Datagrams one :meth:`UdpEndpoint.receive_timed` reads at most: under a flood the rest
wait for the next call (the socket stays readable), so the control loop keeps its ticks."""
SO_TIMESTAMPNS = 35
"""Linux ``SO_TIMESTAMPNS`` (= ``SCM_TIMESTAMPNS``; the socket module does not export it)."""
_TIMESPEC = struct.Struct("@ll")
MAX_DATAGRAM_BYTES = 65535


@dataclass(frozen=True)
class UdpUrl:
    """A parsed endpoint URL.

    Attributes:
        mode: ``udpin`` (bind and answer) or ``udpout`` (send to a fixed address).
        host: IPv4 address or host name.
        port: UDP port (0 with ``udpin``: an ephemeral one).
    """

    mode: Literal["udpin", "udpout"]
    host: str
    port: int


def parse_url(url: str) -> UdpUrl:
    """Parse ``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` (``udp:`` is ``udpin:``).

    Raises:
        LinkError: anything else, naming the URL.
    """
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in ("udp", "udpin", "udpout") or not parts[1]:
        raise LinkError(f"unsupported MAVLink URL {url!r} (expected udpin:HOST:PORT or udpout:...)")
    try:
        port = int(parts[2])
    except ValueError:
        raise LinkError(f"bad port in MAVLink URL {url!r}") from None
    mode: Literal["udpin", "udpout"] = "udpout" if parts[0] == "udpout" else "udpin"
    if not (0 <= port <= 65535) or (mode == "udpout" and port == 0):
        raise LinkError(f"port out of range in MAVLink URL {url!r}")
    return UdpUrl(mode, parts[1], port)


def parse_bind(text: str) -> Address:
    """``HOST`` or ``HOST:PORT`` (port 0..65535; none: 0, an ephemeral one) to bind.

    Raises:
        LinkError: not of that form, or the host does not resolve.
    """
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = text, "0"
    if not host or not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise LinkError(f"bad bind address {text!r} (expected HOST or HOST:PORT)")
    try:
        return socket.gethostbyname(host), int(port_text)
    except OSError as err:
        raise LinkError(f"cannot resolve {text!r}: {err}") from err


def route_source(peer: Address) -> str:
    """The local address datagrams to ``peer`` leave from (the routing table's answer;
    nothing is sent).

    Raises:
        LinkError: no route to ``peer``.
    """
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect(peer)
        host: str = probe.getsockname()[0]
    except OSError as err:
        raise LinkError(f"no route to {peer[0]}:{peer[1]}: {err.strerror or err}") from err
    finally:
        probe.close()
    return host


def parse_address(text: str) -> Address:
    """``HOST:PORT`` (an IPv4 address or a host name, port 1..65535) as a socket address.

    Raises:
        LinkError: not of that form, or the host does not resolve.
    """
    host, sep, port_text = text.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) <= 65535:
        raise LinkError(f"bad address {text!r} (expected HOST:PORT, port 1..65535)")
    try:
        return socket.gethostbyname(host), int(port_text)
    except OSError as err:
        raise LinkError(f"cannot resolve {text!r}: {err}") from err


class UdpEndpoint:
    """One MAVLink 2 endpoint on a non-blocking UDP socket.

    Args:
        url: ``udpin:HOST:PORT`` or ``udpout:HOST:PORT``.
        system_id, component_id: our identity, stamped on everything we send.
        tlog: optional binary file receiving every datagram in and out, tlog format (a
            big-endian 64-bit microsecond wall-clock stamp before each message).
        targets: ``HOST:PORT`` addresses always sent to, spoken to or not.
        broadcast: a ``HOST:PORT`` broadcast address (e.g. ``192.168.1.255:14550``) also
            sent to, with SO_BROADCAST; None: none.
        signing: sign what is sent and refuse what is not signed with its key (None: off).
        departure_stamps: let :meth:`send_timed` read the kernel's transmit stamp of what it
            sends (:mod:`offboard.io.departure`); the vehicle link's commands use it.
        bind: ``udpout`` only: ``HOST[:PORT]`` to bind (None: the local address of the route
            to the target, an ephemeral port).
        peer: ``udpin`` only: the one ``HOST:PORT`` heard and answered (None: anyone).

    Raises:
        LinkError: the URL or an address is bad, or the socket cannot be opened.
    """

    def __init__(
        self,
        url: str,
        system_id: int,
        component_id: int,
        tlog: BinaryIO | None = None,
        targets: Sequence[str] = (),
        broadcast: str | None = None,
        signing: LinkSigning | None = None,
        departure_stamps: bool = False,
        bind: str | None = None,
        peer: str | None = None,
    ) -> None:
        self.url = parse_url(url)
        self.signing = signing
        """The link's signing state (None: signing off)."""
        self.system_id = system_id
        self.component_id = component_id
        self.counters = LinkCounters()
        self._tlog = tlog
        self.encoder = Encoder(system_id, component_id)
        self._parser = DatagramParser()
        self._peers: list[Address] = []
        """Untrusted peers heard, most recent first (at most :data:`POOL_SIZE`)."""
        self._trusted: OrderedDict[Address, None] = OrderedDict()
        """Trusted peers, the most recently heard last (at most :data:`MAX_TRUSTED`)."""
        self._pinned: Address | None = None
        """The one address heard (a pinned link), or None: anyone."""
        self._pinned_peers: tuple[Address, ...] = ()
        """A pinned link's :attr:`peers` (the pinned address, then the fixed targets)."""
        self.book = PeerBook()
        """Where each component was heard, in which MAVLink version."""
        fixed = [parse_address(t) for t in targets]
        if broadcast is not None:
            fixed.append(parse_address(broadcast))
        self._fixed: tuple[Address, ...] = tuple(dict.fromkeys(fixed))
        try:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        except OSError as err:
            raise LinkError(f"cannot open {url}: {err.strerror or err}") from err
        try:
            self._sock.setblocking(False)
            if self.url.mode == "udpin":
                self._sock.bind((self.url.host, self.url.port))
                if peer is not None:
                    self._pinned = parse_address(peer)
            else:
                self._pinned = (socket.gethostbyname(self.url.host), self.url.port)
                local = parse_bind(bind) if bind is not None else (route_source(self._pinned), 0)
                self._sock.bind(local)
            if self._pinned is not None:
                self._trusted[self._pinned] = None
                # (a pinned link learns no other peer: its peers never change)
                self._pinned_peers = tuple(dict.fromkeys([self._pinned, *self._fixed]))
            if broadcast is not None:
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        except OSError as err:
            self._sock.close()
            raise LinkError(f"cannot open {url}: {err.strerror or err}") from err
        except LinkError:
            self._sock.close()
            raise
        self._stamped_frames = 0
        """Frames the last send asked the kernel to stamp (one per peer it reached)."""
        self._cmsg_size = 0
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            self._cmsg_size = socket.CMSG_SPACE(_TIMESPEC.size)
        except OSError:
            self.kernel_timestamps = False
        else:
            self.kernel_timestamps = True
        self.departure_stamps = departure_stamps and departure.enable(self._sock)
        """Whether :meth:`send_timed` gives the kernel's transmit stamps."""
        if self.departure_stamps:
            # (a received datagram then also carries the stamps of SO_TIMESTAMPING: room for it)
            self._cmsg_size += departure.STAMPS_CMSG_SPACE

    @property
    def identity(self) -> Peer:
        """Our (system, component)."""
        return self.encoder.identity

    @property
    def mav(self) -> Mavlink:
        """The pymavlink encoder with our ids (for callers that still build pymavlink
        messages: send them with :meth:`send_mavlink`)."""
        return self.encoder.mav

    @property
    def local_port(self) -> int:
        """The UDP port we are bound to."""
        port: int = self._sock.getsockname()[1]
        return port

    @property
    def local_address(self) -> Address:
        """The address and UDP port we are bound to."""
        host, port = self._sock.getsockname()
        return str(host), int(port)

    @property
    def pinned_peer(self) -> Address | None:
        """The one address this link hears and answers (None: anyone)."""
        return self._pinned

    @property
    def peers(self) -> tuple[tuple[str, int], ...]:
        """Addresses we send to: the trusted peers (the most recently heard first), those
        heard in the pool (most recent first), then the fixed targets and the broadcast
        address."""
        if self._pinned is not None:
            return self._pinned_peers
        return tuple(dict.fromkeys([*reversed(self._trusted), *self._peers, *self._fixed]))

    @property
    def trusted_peers(self) -> tuple[Address, ...]:
        """The trusted peers, the most recently heard first."""
        return tuple(reversed(self._trusted))

    def trust(self, sender: Peer) -> None:
        """Keep the address ``sender`` (a component) was last heard from among the trusted
        peers: a flood of new source ports cannot push it out (see the module docstring).
        Nothing on a pinned link (its one peer is always kept) or for a component never
        heard."""
        if self._pinned is not None:
            return
        where = self.book.route(sender) if sender.component_id else None
        if where is None:
            return
        address = where[0]
        if address in self._trusted:
            self._trusted.move_to_end(address)
            return
        if address in self._peers:
            self._peers.remove(address)
        self._trusted[address] = None
        while len(self._trusted) > MAX_TRUSTED:
            self._trusted.popitem(last=False)

    def fileno(self) -> int:
        """The socket's descriptor, for ``select``."""
        return self._sock.fileno()

    def receive(self) -> list[tuple[MavlinkMessage, int]]:
        """Every message waiting on the socket with its arrival time (see :meth:`receive_timed`)."""
        return [(msg, arrival_ns) for msg, arrival_ns, _ in self.receive_timed()]

    def receive_timed(self) -> list[tuple[MavlinkMessage, int, int]]:
        """Every message waiting on the socket: (pymavlink message, arrival ns, read ns).

        Both times are on the ``time.time_ns`` clock: the arrival is the kernel's receive
        timestamp of the datagram where the system gives one (Linux ``SO_TIMESTAMPNS``), else
        the time ``recvmsg`` returned, which is the read time. Garbage, bad CRCs and truncated
        frames are counted in ``counters.rx_bad`` and dropped. At most :data:`READ_BURST`
        datagrams are read per call (the rest stay waiting, the socket readable).
        """
        out: list[tuple[MavlinkMessage, int, int]] = []
        for burst in range(READ_BURST):
            try:
                data, ancillary, _, addr = self._sock.recvmsg(MAX_DATAGRAM_BYTES, self._cmsg_size)
            except BlockingIOError:
                # Woken with nothing to read: a transmit stamp left on the error queue (it
                # keeps select waking). Not after datagrams were read (no system call wasted
                # on the latency path): one left then wakes the next call, which drains it.
                if self.departure_stamps and burst == 0:
                    departure.drain(self._sock)
                break
            except OSError as err:  # e.g. ECONNREFUSED from an ICMP error: nothing to read
                if err.errno in (errno.ECONNREFUSED, errno.ECONNRESET):
                    continue
                raise LinkError(f"{self.url.mode}:{self.url.port}: receive failed: {err}") from err
            read_ns = arrival_ns = time.time_ns()
            for level, kind, payload in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = _TIMESPEC.unpack_from(payload)
                    arrival_ns = sec * 1_000_000_000 + nsec
            self.counters.rx_datagrams += 1
            if self._pinned is not None and addr != self._pinned:
                self.counters.rx_foreign += 1
                continue
            if self._tlog is not None:
                self._write_tlog(data)
            parsed = self._parser.parse(data)
            self.counters.rx_bad += len(parsed.bad)
            self.counters.rx_messages += len(parsed.messages)
            messages: Sequence[MavlinkMessage] = parsed.messages
            if self.signing is not None:
                messages = admit(self.signing, messages, self.counters, read_ns)
            # Only a checked frame earns its sender a place and a route: an unknown id's
            # checksum cannot be checked, so garbage parses as one (ESC_STATUS, which the
            # vehicle link decodes itself, comes with the checked state messages)
            checked = [msg for msg in messages if not is_unverified(msg)]
            if checked and self._pinned is None:
                self._learn_peer(addr)
            for msg in checked:
                system_id, component_id = sender_ids(msg)
                self.book.learn(addr, system_id, component_id, is_v1(msg))
            out.extend((msg, arrival_ns, read_ns) for msg in messages)
        return out

    def _learn_peer(self, addr: Address) -> None:
        """A MAVLink message came from ``addr``: a trusted peer moves up among the trusted,
        any other to the front of the pool (the pool's oldest forgotten)."""
        if addr in self._trusted:
            self._trusted.move_to_end(addr)
            return
        if self._peers and self._peers[0] == addr:
            return
        if addr in self._peers:
            self._peers.remove(addr)
        self._peers.insert(0, addr)
        del self._peers[POOL_SIZE:]

    def _write_tlog(self, data: bytes) -> None:
        if self._tlog is not None:
            self._tlog.write(struct.pack(">Q", time.time_ns() // 1000) + data)

    def send(self, value: Encodable, sender: Peer | None = None) -> bool:
        """Encode a typed value and send it; False if nobody got it.

        A value with a ``target`` heard on this link goes only to where it was heard (in
        ``udpout`` mode, never anywhere but the configured address); any other value to
        every peer. ``sender``: the header's ids if not the value's
        ``source`` or ours.
        """
        return self._send_to(self.encoder.pack(value, sender), self._destinations(value))

    def send_timed(self, value: Encodable) -> int | None:
        """Send ``value`` as :meth:`send` does; when it left, ns (``time.time_ns`` clock), or
        None if nobody got it.

        The departure is the kernel's transmit stamp where the endpoint was opened with
        ``departure_stamps`` and the kernel gives one, else the time the send returned.
        """
        stamped = self.departure_stamps
        frame = self.encoder.pack(value)
        # Stamps older than this are an earlier send's (read past, not drained first: one
        # system call less on the latency path).
        sent_from_ns = time.time_ns()
        if not self._send_to(frame, self._destinations(value), stamped):
            return None
        returned_ns = time.time_ns()
        left_ns = (
            departure.read_departures_since_ns(self._sock, sent_from_ns, self._stamped_frames)
            if stamped
            else None
        )
        return returned_ns if left_ns is None else left_ns

    def _destinations(self, value: Encodable) -> Sequence[Address]:
        """Where ``value`` goes: where its target was heard (in ``udpout`` mode never anywhere
        but the configured address), else every peer."""
        target = getattr(value, "target", None)
        to = self.book.route(target if isinstance(target, Peer) else None)
        peers = self.peers
        if to is not None and self._pinned is not None:
            to = tuple(a for a in to if a in peers) or None  # only ever the configured peer
        return peers if to is None else to

    def send_mavlink(self, msg: MavlinkMessage) -> bool:
        """Pack a pymavlink message built with :attr:`mav` and send it to every peer."""
        return self.send_bytes(self.encoder.pack_mavlink(msg))

    def send_bytes(self, data: bytes) -> bool:
        """Send an already packed frame (e.g. a relayed one) to every peer."""
        return self._send_to(data, self.peers)

    def _send_to(self, data: bytes, peers: Sequence[Address], stamped: bool = False) -> bool:
        """Send ``data`` (a MAVLink 2 frame) to ``peers``, as MAVLink 1 to those that speak
        it (``stamped``: asking the kernel for each datagram's transmit stamp); signed first
        when signing is on (then as MAVLink 2 to every peer)."""
        if self.signing is not None:
            signed = sign_out(self.signing, data, self.counters)
            if signed is None:
                return False
            data = signed
        delivered = False
        as_v1: bytes | None = None
        self._stamped_frames = 0
        for peer in peers:
            frame = data
            if self.book.speaks_v1(peer):
                if as_v1 is None:
                    as_v1 = frame_as_v1(data) or data
                frame = as_v1
            try:
                if stamped:
                    self._sock.sendmsg([frame], departure.STAMP_REQUEST, 0, peer)
                    self._stamped_frames += 1
                else:
                    self._sock.sendto(frame, peer)
            except OSError:
                self.counters.tx_errors += 1
                continue
            delivered = True
        if delivered:
            self.counters.tx_messages += 1
            if self._tlog is not None:
                self._write_tlog(data)
        return delivered

    def close(self) -> None:
        """Close the socket (and the tlog, which the endpoint owns)."""
        self._sock.close()
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None


__all__ = [
    "MAX_DATAGRAM_BYTES",
    "MAX_TRUSTED",
    "POOL_SIZE",
    "LinkCounters",
    "UdpEndpoint",
    "UdpUrl",
    "parse_address",
    "parse_bind",
    "parse_url",
    "route_source",
]
