"""The daemon's run logs and their faults: opened degraded rather than not at all.

:meth:`RunLogs.open` bounds the log directory (:mod:`offboard.io.logdir`: the oldest runs
deleted first, room made for this one), picks this run's stem, and opens the CSV flight log
and (``daemon.tlog``) the tlog so that a write error only stops that log
(:mod:`offboard.io.write_faults`). The daemon calls :meth:`RunLogs.poll` off the control
tick: every :data:`PRUNE_PERIOD_S` the directory is bounded again (the current run's logs
stop being written once they alone exceed ``daemon.log_max_mb``), and the notices of new
faults come back for the daemon to send as STATUSTEXT.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

from offboard.config import Config
from offboard.io.flightlog import FlightLog, run_stem
from offboard.io.logdir import BYTES_PER_MB, LogDirectory
from offboard.io.tlog import GuardedTlogFile, open_tlog
from offboard.io.write_faults import Notice, WriteFaults

PRUNE_PERIOD_S = 5.0
"""The log directory is bounded again this often while the daemon runs, s."""


@dataclass
class RunLogs:
    """This run's logs (see the module docstring).

    Attributes:
        faults: the daemon's write faults (also the mission store's).
        flight_log: the CSV flight log (stopped, not None, after a fault at open).
        tlog: the tlog file for the vehicle endpoint, or None (off, or not creatable).
        directory: the bounded log directory.
        stem: this run's file stem.
    """

    faults: WriteFaults
    flight_log: FlightLog
    tlog: io.BufferedWriter | None
    directory: LogDirectory
    stem: str
    _next_prune_s: float = field(default=0.0)

    @classmethod
    def open(
        cls, config: Config, faults: WriteFaults | None = None, log_path: Path | None = None
    ) -> RunLogs:
        """Bound ``config.daemon.log_dir`` and open this run's logs there (the flight log
        at ``log_path`` instead, if given). Never raises: faults are reported."""
        faults = faults or WriteFaults()
        cfg = config.daemon
        log_dir = Path(cfg.log_dir)
        directory = LogDirectory(
            log_dir, round(cfg.log_max_mb * BYTES_PER_MB), cfg.log_keep, faults
        )
        directory.prune(None, reserve_runs=1)
        stem = directory.unique_stem(run_stem())
        tlog = open_tlog(log_dir / f"{stem}.tlog", faults) if cfg.tlog else None
        flight_log = FlightLog(log_path or log_dir / f"{stem}.csv", faults)
        return cls(faults, flight_log, tlog, directory, stem)

    def poll(self, now_s: float) -> list[Notice]:
        """Bound the directory if it is time (``now_s``: monotonic s); the new notices."""
        if now_s >= self._next_prune_s:
            self._next_prune_s = now_s + PRUNE_PERIOD_S
            result = self.directory.prune(self.stem)
            if result.current_bytes > self.directory.max_bytes:
                self.stop("log_max_mb reached")
        return self.faults.drain()

    def stop(self, why: str) -> None:
        """Stop both logs for the rest of the run (reported once)."""
        self.flight_log.stop(why)
        raw = None if self.tlog is None else self.tlog.raw
        if isinstance(raw, GuardedTlogFile) and not raw.failed:
            raw.failed = True
            self.faults.count("tlog_write_errors")

    @property
    def sticky(self) -> tuple[Notice, ...]:
        """What a ground station that connects now is told."""
        return self.faults.sticky

    def counters(self) -> dict[str, int]:
        """The fault counters for the run summary (only those that happened)."""
        return {name: n for name, n in self.faults.counters.items() if n}

    def close(self) -> None:
        """Close the flight log (the tlog belongs to the vehicle endpoint)."""
        self.flight_log.close()


__all__ = ["PRUNE_PERIOD_S", "RunLogs"]
