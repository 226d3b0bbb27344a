"""The vehicle link's tlog file, whose write errors stop the tlog instead of the daemon.

The endpoints (:mod:`offboard.io.udp`, :mod:`offboard.io.stream`) write every datagram to a
binary file object; :func:`open_tlog` gives them a buffered writer over
:class:`GuardedTlogFile`, a raw file that catches ``OSError`` (a full disk, a file-size
limit): the first error stops the tlog for the rest of the run (what was written stays),
is reported once to :class:`~offboard.io.write_faults.WriteFaults` (topic ``log``, counter
``tlog_write_errors``) and the bytes dropped afterwards are counted in ``tlog_bytes_lost``.
Writes and the close never raise, so no exception reaches the endpoint or the control tick.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import TYPE_CHECKING

from offboard.io.write_faults import WriteFaults, reason
from offboard.mavlink.messages.enums import MAV_SEVERITY_WARNING

if TYPE_CHECKING:
    from _typeshed import ReadableBuffer


class GuardedTlogFile(io.FileIO):
    """A raw file opened for writing whose errors are reported to ``faults``, not raised.

    Args:
        path: the file to create.
        faults: the daemon's write faults.

    Raises:
        OSError: the file cannot be created (:func:`open_tlog` reports that).
    """

    def __init__(self, path: Path, faults: WriteFaults) -> None:
        super().__init__(path, "wb")
        self.path = path
        self._faults = faults
        self.failed = False

    def write(self, data: ReadableBuffer, /) -> int:
        """Write ``data``; after an error, drop it (counted) and claim it written."""
        size = memoryview(data).nbytes
        if self.failed:
            self._faults.count("tlog_bytes_lost", size)
            return size
        try:
            written = super().write(data)
        except OSError as err:
            self.failed = True
            self._faults.fault(
                "log",
                "tlog_write_errors",
                MAV_SEVERITY_WARNING,
                f"tlog stopped: {reason(err)}",
                self.path,
                err,
            )
            self._faults.count("tlog_bytes_lost", size)
            return size
        return size if written is None else written

    def close(self) -> None:
        """Close the file (an error at close is dropped: the tlog is best effort)."""
        with contextlib.suppress(OSError):
            super().close()


def open_tlog(path: Path, faults: WriteFaults) -> io.BufferedWriter | None:
    """The tlog at ``path`` (parent directories created), or None (reported) if it cannot
    be created."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        raw = GuardedTlogFile(path, faults)
    except OSError as err:
        faults.fault(
            "log",
            "tlog_write_errors",
            MAV_SEVERITY_WARNING,
            f"tlog not written: {reason(err)}",
            path,
            err,
        )
        return None
    return io.BufferedWriter(raw)


__all__ = ["GuardedTlogFile", "open_tlog"]
