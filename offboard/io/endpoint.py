"""One endpoint interface over every MAVLink link, and the one way to open one.

:class:`Endpoint` is what the daemon (:mod:`offboard.daemon.links`, :mod:`offboard.daemon.run`,
:mod:`offboard.daemon.mission_endpoint`) and the operator CLIs (:mod:`offboard.operator.link`)
use of a link; :func:`open_endpoint` opens the right one for a URL
(:mod:`offboard.io.link_url`):

* ``udpin:`` / ``udpout:`` / ``udp:``: :class:`offboard.io.udp.UdpEndpoint` (datagrams,
  kernel receive timestamps);
* ``tcp:HOST:PORT`` and ``serial:DEVICE:BAUD``: :class:`offboard.io.stream.StreamEndpoint`
  over :class:`offboard.io.tcp.TcpTransport` or :class:`offboard.io.uart.SerialTransport`
  (byte streams: frames reassembled, arrival time = read time, reconnection when the peer
  or device goes away and comes back).

Every endpoint is used in a ``select`` loop through :meth:`Endpoint.fileno`, which a stream
endpoint changes when it reconnects: ask it on every iteration, never keep it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import BinaryIO, Protocol

from offboard.errors import LinkError
from offboard.io.counters import LinkCounters
from offboard.io.link_url import CLIENT_FORMS, LinkUrl, PtyUrl, SerialUrl, TcpUrl, parse_link_url
from offboard.io.stream import StreamEndpoint
from offboard.io.tcp import TcpTransport
from offboard.io.uart import SerialTransport
from offboard.io.udp import UdpEndpoint, UdpUrl
from offboard.mavlink.codec import Encodable, Mavlink, MavlinkMessage
from offboard.mavlink.messages import Peer
from offboard.mavlink.signing import LinkSigning


class Endpoint(Protocol):
    """A MAVLink 2 endpoint: our identity, typed and raw sends, timed receives, ``select``."""

    @property
    def url(self) -> LinkUrl:
        """The parsed URL the endpoint was opened with."""
        ...

    @property
    def counters(self) -> LinkCounters:
        """Traffic counters (``rx_bad``, ``tx_errors``, ``link_drops`` ...)."""
        ...

    @property
    def signing(self) -> LinkSigning | None:
        """The link's signing state (None: signing off; :mod:`offboard.io.link_signing`)."""
        ...

    @property
    def identity(self) -> Peer:
        """Our (system, component), stamped on what we send."""
        ...

    @property
    def mav(self) -> Mavlink:
        """The pymavlink encoder with our ids (for :meth:`send_mavlink`)."""
        ...

    @property
    def peers(self) -> tuple[tuple[str, int], ...]:
        """Who we send to now (empty: nobody; a stream that is down has no peer)."""
        ...

    @property
    def local_port(self) -> int:
        """Our local UDP / TCP port (0 where there is none, as on a serial line)."""
        ...

    def fileno(self) -> int:
        """The descriptor to ``select`` on now (ask on every iteration)."""
        ...

    def receive(self) -> list[tuple[MavlinkMessage, int]]:
        """Every message waiting: (pymavlink message, arrival ns)."""
        ...

    def receive_timed(self) -> list[tuple[MavlinkMessage, int, int]]:
        """Every message waiting: (pymavlink message, arrival ns, read ns), ``time.time_ns``."""
        ...

    def send(self, value: Encodable, sender: Peer | None = None) -> bool:
        """Encode a typed value and send it; False if nobody got it."""
        ...

    def send_timed(self, value: Encodable) -> int | None:
        """Send a typed value; when it left, ns (``time.time_ns``), None if nobody got it: the
        kernel's transmit stamp on a UDP endpoint opened with ``departure_stamps``, else the
        time the send returned."""
        ...

    def trust(self, sender: Peer) -> None:
        """Keep the address ``sender`` was heard from among the peers a flood of new ones
        cannot push out (UDP; a stream has its one peer anyway)."""
        ...

    def send_mavlink(self, msg: MavlinkMessage) -> bool:
        """Send a pymavlink message built with :attr:`mav`."""
        ...

    def send_bytes(self, data: bytes) -> bool:
        """Send an already packed frame."""
        ...

    def close(self) -> None:
        """Close the link (and its tlog)."""
        ...


def open_endpoint(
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
) -> Endpoint:
    """Open the endpoint of ``url`` (one of :data:`offboard.io.link_url.CLIENT_FORMS`).

    Args:
        url: ``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT`` or
            ``serial:DEVICE:BAUD``.
        system_id, component_id: our identity.
        tlog: optional binary file receiving the traffic in tlog format (the endpoint owns it).
        targets, broadcast: UDP only (:class:`offboard.io.udp.UdpEndpoint`): ``HOST:PORT``
            addresses always sent to, and a broadcast one; a stream link has its one peer
            and ignores them (see :func:`takes_targets`).
        signing: MAVLink 2 signing on this link (None: off): everything sent is signed, and
            only frames signed with its key (or on its allow-list) are received.
        departure_stamps: UDP only: :meth:`Endpoint.send_timed` gives the kernel's transmit
            stamps (:mod:`offboard.io.departure`).
        bind, peer: UDP only: the address a ``udpout`` link binds, the one peer a ``udpin``
            link is pinned to (:class:`offboard.io.udp.UdpEndpoint`); a stream ignores them
            (a TCP connection and a serial device have one peer by nature).

    Raises:
        LinkError: the URL is not one of the accepted forms (the message lists them), or a UDP
            socket cannot be bound, or a TCP host does not resolve. A TCP server or a serial
            device that is not there yet is not an error: the endpoint keeps trying.
    """
    parsed = parse_link_url(url, CLIENT_FORMS)
    if isinstance(parsed, UdpUrl):
        return UdpEndpoint(
            url,
            system_id,
            component_id,
            tlog,
            targets,
            broadcast,
            signing=signing,
            departure_stamps=departure_stamps,
            bind=bind,
            peer=peer,
        )
    if isinstance(parsed, TcpUrl) and parsed.mode == "tcp":
        transport: TcpTransport | SerialTransport = TcpTransport(parsed)
    elif isinstance(parsed, SerialUrl):
        transport = SerialTransport(parsed)
    else:
        raise LinkError(f"{url!r}: a server form (the emulator's), not a client's")
    return StreamEndpoint(parsed, transport, system_id, component_id, tlog, signing=signing)


def takes_targets(url: str) -> bool:
    """Whether the endpoint of ``url`` sends to fixed targets (a UDP one does).

    Raises:
        LinkError: the URL is not one of the accepted forms.
    """
    return isinstance(parse_link_url(url, CLIENT_FORMS), UdpUrl)


__all__ = ["Endpoint", "PtyUrl", "open_endpoint", "takes_targets"]
