"""MAVLink link URLs: the one parser of every form the daemon, the CLIs and the emulator take.

Client forms (the daemon's ``link.vehicle_url`` / ``link.gcs_url``, the operator CLIs):

* ``udpin:HOST:PORT`` (``udp:`` is the same): bind and answer whoever sends (port 0: any);
* ``udpout:HOST:PORT``: send to HOST:PORT and hear the replies;
* ``tcp:HOST:PORT``: a TCP client (ArduPilot SITL's serial0 is ``tcp:127.0.0.1:5760``),
  reconnecting when the server goes away;
* ``serial:DEVICE:BAUD``: a serial line, e.g. ``serial:/dev/ttyAMA0:921600`` (the device path
  may hold colons, as ``/dev/serial/by-path/...`` names do: the baud is after the last one),
  reopened when the device goes away.

The emulator (``offboard-sim serve --listen``) serves the same UDP and serial forms and two
server forms: ``tcpin:HOST:PORT`` (a TCP server for one client at a time; port 0: any) and
``pty:`` / ``pty:BAUD`` (a pseudo-terminal pair whose slave a client opens with
``serial:SLAVE:BAUD``; 921600 baud unless given).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from offboard.errors import LinkError
from offboard.io.udp import UdpUrl

CLIENT_FORMS = (
    "udpin:HOST:PORT",
    "udpout:HOST:PORT",
    "tcp:HOST:PORT",
    "serial:/dev/ttyXXX:BAUD",
)
"""What :func:`offboard.io.endpoint.open_endpoint` opens."""
SERVER_FORMS = (
    "udpin:HOST:PORT",
    "udpout:HOST:PORT",
    "tcpin:HOST:PORT",
    "pty:[BAUD]",
    "serial:/dev/ttyXXX:BAUD",
)
"""What the emulator serves."""
DEFAULT_PTY_BAUD = 921600
"""A ``pty:`` link's baud when the URL names none (what the emulator paces its sends at)."""
MAX_BAUD = 20_000_000


@dataclass(frozen=True)
class TcpUrl:
    """``tcp:HOST:PORT`` (client) or ``tcpin:HOST:PORT`` (server; port 0: ephemeral)."""

    mode: Literal["tcp", "tcpin"]
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


@dataclass(frozen=True)
class SerialUrl:
    """``serial:DEVICE:BAUD``: a serial device path and its baud rate (bit/s)."""

    device: str
    baud: int

    def __str__(self) -> str:
        return f"serial:{self.device}:{self.baud}"


@dataclass(frozen=True)
class PtyUrl:
    """``pty:BAUD``: a pseudo-terminal pair the emulator creates, paced at ``baud`` bit/s."""

    baud: int

    def __str__(self) -> str:
        return f"pty:{self.baud}"


LinkUrl = UdpUrl | TcpUrl | SerialUrl | PtyUrl
"""Any parsed link URL."""


def url_text(url: LinkUrl) -> str:
    """``url`` as text again (the form :func:`parse_link_url` reads)."""
    if isinstance(url, UdpUrl):
        return f"{url.mode}:{url.host}:{url.port}"
    return str(url)


def parse_link_url(url: str, forms: tuple[str, ...] = CLIENT_FORMS) -> LinkUrl:
    """Parse a link URL of one of ``forms`` (:data:`CLIENT_FORMS` by default).

    Raises:
        LinkError: not one of ``forms``, or a bad host, port or baud; the message names the
            URL and lists the accepted forms.
    """
    scheme, sep, rest = url.partition(":")
    accepted = {form.split(":", 1)[0] for form in forms}
    if "udpin" in accepted:
        accepted.add("udp")
    if not sep or scheme not in accepted:
        raise _bad(url, f"unknown scheme {scheme!r}" if sep else "no scheme", forms)
    if scheme == "pty":
        return PtyUrl(_baud(url, rest, forms) if rest else DEFAULT_PTY_BAUD)
    if scheme == "serial":
        device, sep, baud = rest.rpartition(":")
        if not sep or not device:
            raise _bad(url, "expected serial:DEVICE:BAUD", forms)
        return SerialUrl(device, _baud(url, baud, forms))
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host or ":" in host:
        raise _bad(url, f"expected {scheme}:HOST:PORT", forms)
    try:
        port = int(port_text)
    except ValueError:
        raise _bad(url, f"bad port {port_text!r}", forms) from None
    listens = scheme in ("udp", "udpin", "tcpin")
    if not (0 <= port <= 65535) or (port == 0 and not listens):
        raise _bad(url, f"port {port} out of range", forms)
    if scheme in ("tcp", "tcpin"):
        return TcpUrl("tcp" if scheme == "tcp" else "tcpin", host, port)
    return UdpUrl("udpout" if scheme == "udpout" else "udpin", host, port)


def _baud(url: str, text: str, forms: tuple[str, ...]) -> int:
    try:
        baud = int(text)
    except ValueError:
        raise _bad(url, f"bad baud rate {text!r}", forms) from None
    if not (1 <= baud <= MAX_BAUD):
        raise _bad(url, f"baud rate {baud} out of range", forms)
    return baud


def _bad(url: str, why: str, forms: tuple[str, ...]) -> LinkError:
    return LinkError(f"unsupported MAVLink URL {url!r}: {why} (accepted: {', '.join(forms)})")


__all__ = [
    "CLIENT_FORMS",
    "DEFAULT_PTY_BAUD",
    "SERVER_FORMS",
    "LinkUrl",
    "PtyUrl",
    "SerialUrl",
    "TcpUrl",
    "parse_link_url",
    "url_text",
]
