"""A serial-line byte stream for :class:`offboard.io.stream.StreamEndpoint`
(``serial:DEVICE:BAUD``), opened with pyserial.

pyserial opens the device (``O_NONBLOCK``, no controlling terminal), sets raw mode and the
baud rate (any rate the driver takes; a pty ignores it) and flushes what was waiting; then
VMIN is set to 1, so that a read of an idle line is EAGAIN and a read of 0 bytes means the
line hung up (a pty slave whose master closed reads end of file). Reads and writes go straight
to its descriptor, so that a vanished device shows as an ``OSError`` (EIO, ENXIO) or end of
file, which the endpoint turns into a reconnection.
"""

from __future__ import annotations

import contextlib
import os
import termios

import serial

from offboard.io.link_url import SerialUrl


class SerialTransport:
    """The serial device of ``url`` at its baud rate."""

    def __init__(self, url: SerialUrl) -> None:
        self.url = url
        self._port: serial.Serial | None = None
        self._fd = -1

    def open(self) -> bool:
        """Open and configure the device (raises OSError if it cannot be opened now)."""
        self.close()
        port = serial.Serial()
        port.port = self.url.device
        port.baudrate = self.url.baud
        port.timeout = 0
        port.write_timeout = 0
        try:
            port.open()
        except (serial.SerialException, ValueError) as err:
            raise OSError(getattr(err, "errno", None), str(err)) from err
        self._port = port
        self._fd = fd = port.fileno()
        os.set_blocking(fd, False)
        # pyserial's timeout 0 is VMIN 0, where an empty read returns 0 bytes: make it VMIN 1
        # so that an empty line is EAGAIN and 0 bytes means the line hung up.
        attributes = termios.tcgetattr(fd)
        attributes[6][termios.VMIN] = 1
        attributes[6][termios.VTIME] = 0
        termios.tcsetattr(fd, termios.TCSANOW, attributes)
        return True

    def connected(self) -> bool:
        """A serial device is open at once."""
        return self._port is not None

    def fileno(self) -> int:
        """The device's descriptor."""
        return self._fd

    def read(self, size: int) -> bytes:
        """Up to ``size`` bytes."""
        return os.read(self._fd, size)

    def write(self, data: bytes) -> int:
        """What the driver takes now."""
        return os.write(self._fd, data)

    def close(self) -> None:
        """Close the device (an error closing a vanished device is ignored)."""
        if self._port is not None:
            with contextlib.suppress(OSError, serial.SerialException):  # a vanished device
                self._port.close()
            self._port = None
            self._fd = -1

    def peer(self) -> tuple[str, int]:
        """(device path, baud)."""
        return (self.url.device, self.url.baud)

    def local_port(self) -> int:
        """A serial line has no port."""
        return 0


__all__ = ["SerialTransport"]
