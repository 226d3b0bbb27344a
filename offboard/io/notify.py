"""The systemd notify protocol (``sd_notify``), spoken directly over an AF_UNIX datagram socket.

systemd passes the socket path in ``NOTIFY_SOCKET`` (a filesystem path, or ``@name`` for the
abstract namespace) and, with ``WatchdogSec=``, the watchdog interval in ``WATCHDOG_USEC``.
Each message is one datagram of newline-separated ``KEY=VALUE`` lines: ``READY=1``,
``WATCHDOG=1``, ``STATUS=...``, ``STOPPING=1``. Without ``NOTIFY_SOCKET`` every call is a
no-op, so the daemon runs the same with or without systemd installed.

The environment is read once, by :meth:`Notifier.from_environ`, with the mapping passed in.
"""

from __future__ import annotations

import errno
import logging
import socket
from collections.abc import Mapping

_LOG = logging.getLogger(__name__)


def socket_address(value: str) -> str | bytes:
    """The ``connect`` address for a ``NOTIFY_SOCKET`` value (``@`` is the abstract namespace).

    Raises:
        ValueError: the value is empty or not an absolute path / ``@`` name.
    """
    if value.startswith("@") and len(value) > 1:
        return b"\0" + value[1:].encode()
    if value.startswith("/"):
        return value
    raise ValueError(f"NOTIFY_SOCKET must be an absolute path or @name, got {value!r}")


class Notifier:
    """Sends notify datagrams; every method is a no-op when there is no socket.

    Args:
        address: the socket address (from :func:`socket_address`), or None to disable.
        watchdog_interval_s: systemd's watchdog interval (``WATCHDOG_USEC``), or None.
    """

    def __init__(self, address: str | bytes | None, watchdog_interval_s: float | None = None):
        self.address = address
        self.watchdog_interval_s = watchdog_interval_s
        self.sent = 0
        self.errors = 0
        self._sock: socket.socket | None = None
        self._last_watchdog_s: float | None = None
        if address is not None:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.setblocking(False)

    @classmethod
    def from_environ(cls, environ: Mapping[str, str], pid: int | None = None) -> Notifier:
        """Build from ``NOTIFY_SOCKET`` / ``WATCHDOG_USEC`` (and ``WATCHDOG_PID``, if set).

        A malformed value disables the feature with a warning rather than failing the start.
        """
        raw = environ.get("NOTIFY_SOCKET", "")
        address: str | bytes | None = None
        if raw:
            try:
                address = socket_address(raw)
            except ValueError as err:
                _LOG.warning("notify disabled: %s", err)
        interval_s: float | None = None
        usec = environ.get("WATCHDOG_USEC", "")
        watchdog_pid = environ.get("WATCHDOG_PID", "")
        pid_matches = not watchdog_pid or pid is None or watchdog_pid == str(pid)
        if usec and pid_matches:
            try:
                interval_s = int(usec) / 1e6
            except ValueError:
                _LOG.warning("ignoring malformed WATCHDOG_USEC=%r", usec)
            if interval_s is not None and interval_s <= 0:
                interval_s = None
        return cls(address, interval_s)

    @property
    def enabled(self) -> bool:
        """True when a notify socket is configured."""
        return self._sock is not None

    def send(self, *assignments: str) -> bool:
        """Send one datagram of ``KEY=VALUE`` lines; False if it could not be sent."""
        if self._sock is None or self.address is None:
            return False
        payload = "\n".join(assignments).encode()
        try:
            self._sock.sendto(payload, self.address)
        except OSError as err:
            self.errors += 1
            if err.errno not in (errno.EAGAIN, errno.ECONNREFUSED, errno.ENOENT):
                _LOG.warning("notify send failed: %s", err)
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        """``READY=1`` (and an optional ``STATUS=``): start-up is complete."""
        return self.send("READY=1", *((f"STATUS={status}",) if status else ()))

    def status(self, text: str) -> bool:
        """``STATUS=...``: a one-line state shown by ``systemctl status``."""
        return self.send(f"STATUS={text}")

    def stopping(self) -> bool:
        """``STOPPING=1``: shutdown has begun."""
        return self.send("STOPPING=1")

    def watchdog(self, now_s: float) -> bool:
        """``WATCHDOG=1``, at most once per half watchdog interval (every call if unknown).

        Call it from the control tick: when the tick stops, the pings stop and systemd
        restarts the service.

        Args:
            now_s: monotonic time, s.
        """
        if self._sock is None:
            return False
        if (
            self.watchdog_interval_s is not None
            and self._last_watchdog_s is not None
            and now_s - self._last_watchdog_s < self.watchdog_interval_s / 2.0
        ):
            return False
        self._last_watchdog_s = now_s
        return self.send("WATCHDOG=1")

    def close(self) -> None:
        """Close the socket."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None


__all__ = ["Notifier", "socket_address"]
