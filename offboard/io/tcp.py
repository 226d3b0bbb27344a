"""A TCP client byte stream for :class:`offboard.io.stream.StreamEndpoint` (``tcp:HOST:PORT``).

Non-blocking from the connect on; ``TCP_NODELAY`` so that a command frame leaves at once.
The host name is resolved once, when the transport is built (a later DNS lookup could
block the daemon's loop).
"""

from __future__ import annotations

import errno
import os
import socket

from offboard.errors import LinkError
from offboard.io.link_url import TcpUrl

_IN_PROGRESS = frozenset({errno.EINPROGRESS, errno.EWOULDBLOCK, errno.EALREADY})


class TcpTransport:
    """A TCP client to ``url``'s host and port.

    Raises:
        LinkError: the host name does not resolve.
    """

    def __init__(self, url: TcpUrl) -> None:
        try:
            self._address = (socket.gethostbyname(url.host), url.port)
        except OSError as err:
            raise LinkError(f"cannot resolve {url}: {err.strerror or err}") from err
        self._sock: socket.socket | None = None

    def open(self) -> bool:
        """Start a non-blocking connect; True if it completed at once."""
        self.close()
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        code = sock.connect_ex(self._address)
        if code not in (0, *_IN_PROGRESS):
            sock.close()
            raise OSError(code, os.strerror(code))
        self._sock = sock
        return code == 0

    def connected(self) -> bool:
        """Whether the connect has completed (raises OSError if it failed)."""
        sock = self._require()
        code = sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
        if code != 0:
            raise OSError(code, os.strerror(code))
        try:
            sock.getpeername()
        except OSError as err:
            if err.errno == errno.ENOTCONN:
                return False
            raise
        return True

    def _require(self) -> socket.socket:
        if self._sock is None:
            raise OSError(errno.ENOTCONN, "not connected")
        return self._sock

    def fileno(self) -> int:
        """The socket's descriptor."""
        return self._require().fileno()

    def read(self, size: int) -> bytes:
        """Up to ``size`` bytes (b'' when the peer closed)."""
        return self._require().recv(size)

    def write(self, data: bytes) -> int:
        """What the socket takes now."""
        return self._require().send(data, socket.MSG_NOSIGNAL)

    def close(self) -> None:
        """Close the socket."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def peer(self) -> tuple[str, int]:
        """The server's (address, port)."""
        return self._address

    def local_port(self) -> int:
        """Our ephemeral port (0 when not connected)."""
        if self._sock is None:
            return 0
        return int(self._sock.getsockname()[1])


__all__ = ["TcpTransport"]
