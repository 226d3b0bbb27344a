"""Write faults of the daemon's files: counted, logged once, told to ground stations once.

A write error of a log (the CSV flight log, the tlog), of the mission progress sidecar or a
mission file found unusable at start must never reach the control tick. The writer catches
the ``OSError``, stops (or keeps aside) what failed and reports it here:

* every fault is counted (``counters``: ``flight_log_write_errors``, ``tlog_write_errors``,
  ... end up in the run summary's ``counters``);
* the first fault of each counter (each file: the flight log, the tlog, ...) writes one log
  line with the details (path, errno);
* the first fault of each *topic* (``log`` for the flight log and the tlog together, since
  both live in the log directory and a full disk stops both) also queues one
  :class:`Notice` for the daemon to send as a STATUSTEXT, off the control tick;
* notices are kept (:attr:`WriteFaults.sticky`): a ground station that connects later is
  told too.

Nothing here raises.
"""

from __future__ import annotations

import errno as errno_codes
import logging
import os
from collections import Counter
from dataclasses import dataclass

_LOG = logging.getLogger("offboard.io.write_faults")

STATUSTEXT_CHARS = 50
"""A STATUSTEXT carries at most this many characters."""
MAX_STICKY = 8
"""Notices kept for ground stations that connect later (the first ones win)."""


@dataclass(frozen=True)
class Notice:
    """A STATUSTEXT to send: MAV_SEVERITY (0..7) and at most 50 characters."""

    severity: int
    text: str


def reason(err: OSError | str) -> str:
    """A short reason for a STATUSTEXT: ``disk full``, ``file too large``, the strerror."""
    if isinstance(err, str):
        return err
    if err.errno == errno_codes.ENOSPC:
        return "disk full"
    if err.errno == errno_codes.EFBIG:
        return "file too large"
    if err.errno == errno_codes.EROFS:
        return "read-only filesystem"
    if err.errno == errno_codes.EACCES:
        return "permission denied"
    return err.strerror or type(err).__name__


class WriteFaults:
    """The daemon's file faults (see the module docstring)."""

    def __init__(self) -> None:
        self.counters: Counter[str] = Counter()
        self._told: set[str] = set()
        self._logged: set[str] = set()
        self._pending: list[Notice] = []
        self._sticky: list[Notice] = []

    def count(self, name: str, amount: int = 1) -> None:
        """Add ``amount`` to the counter ``name`` (no log line, no notice)."""
        self.counters[name] += amount

    def fault(
        self,
        topic: str,
        counter: str,
        severity: int,
        text: str,
        path: str | os.PathLike[str] | None = None,
        err: OSError | str | None = None,
    ) -> bool:
        """Count a fault in ``counter``; the first of ``counter`` is logged, the first of
        ``topic`` is also told.

        Args:
            topic: what the ground station is told about once (``log``, ``mission``).
            counter: the run summary counter to increment.
            severity: MAV_SEVERITY of the notice (3 error, 4 warning, ...).
            text: the STATUSTEXT (cut to 50 characters) and the log line's message.
            path: the file concerned, for the log line.
            err: the error, for the log line.

        Returns:
            True if this fault was the first of its counter (logged).
        """
        self.counters[counter] += 1
        if counter in self._logged:
            return False
        self._logged.add(counter)
        fields: dict[str, object] = {"topic": topic, "counter": counter, "text": text}
        if path is not None:
            fields["path"] = os.fspath(path)
        if isinstance(err, OSError):
            fields["error"] = err.strerror or str(err)
            fields["errno"] = errno_codes.errorcode.get(err.errno or 0, err.errno)
        elif err is not None:
            fields["error"] = err
        _LOG.log(
            logging.ERROR if severity <= 3 else logging.WARNING,
            "write fault",
            extra={"fields": fields},
        )
        if topic in self._told:
            return True
        self._told.add(topic)
        notice = Notice(severity, text[:STATUSTEXT_CHARS])
        self._pending.append(notice)
        if len(self._sticky) < MAX_STICKY:
            self._sticky.append(notice)
        return True

    def drain(self) -> list[Notice]:
        """The notices not yet sent (each is returned once)."""
        out, self._pending = self._pending, []
        return out

    @property
    def sticky(self) -> tuple[Notice, ...]:
        """Every notice so far: what a ground station that connects now is told."""
        return tuple(self._sticky)


__all__ = ["MAX_STICKY", "STATUSTEXT_CHARS", "Notice", "WriteFaults", "reason"]
