"""The log directory, bounded: at most ``daemon.log_keep`` runs and ``daemon.log_max_mb``.

A run's files share a stem (``flight-20261217T062000Z``: the CSV flight log ``.csv`` and
the tlog ``.tlog``); runs are ordered by stem, which is the run's UTC start stamp, oldest
first. :meth:`LogDirectory.prune` deletes whole runs, oldest first, until both bounds hold,
and never the current run's files. Only files named ``flight-*`` are touched. Errors
(a file that cannot be deleted) are reported to :class:`~offboard.io.write_faults.WriteFaults`
and never raised.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from offboard.io.write_faults import WriteFaults, reason
from offboard.mavlink.messages.enums import MAV_SEVERITY_WARNING

RUN_PREFIX = "flight-"
"""The file names of the runs' logs begin so (``offboard.io.flightlog.run_stem``)."""
BYTES_PER_MB = 1024 * 1024


def stem_of(name: str) -> str:
    """The run a log file belongs to: its name up to the first dot."""
    return name.split(".", 1)[0]


@dataclass(frozen=True)
class PruneResult:
    """What :meth:`LogDirectory.prune` did.

    Attributes:
        deleted: files deleted.
        current_bytes: the size of the current run's files, bytes.
        total_bytes: the size of every run's files left, bytes.
    """

    deleted: int
    current_bytes: int
    total_bytes: int


class LogDirectory:
    """The runs' logs in ``path`` (see the module docstring).

    Args:
        path: the log directory.
        max_bytes: the most the runs' files may take together, bytes.
        keep_runs: the most runs kept, the current one included (>= 1).
        faults: where errors go (or None: dropped).
    """

    def __init__(
        self, path: Path, max_bytes: int, keep_runs: int, faults: WriteFaults | None = None
    ) -> None:
        self.path = path
        self.max_bytes = max_bytes
        self.keep_runs = max(1, keep_runs)
        self._faults = faults

    def runs(self) -> dict[str, list[tuple[Path, int]]]:
        """Each run's files with their sizes (bytes), by stem; empty if unreadable."""
        runs: dict[str, list[tuple[Path, int]]] = {}
        try:
            entries = list(os.scandir(self.path))
        except OSError:
            return runs
        for entry in entries:
            if not entry.name.startswith(RUN_PREFIX):
                continue
            try:
                if not entry.is_file(follow_symlinks=False):
                    continue
                size = entry.stat(follow_symlinks=False).st_size
            except OSError:
                continue
            runs.setdefault(stem_of(entry.name), []).append((Path(entry.path), size))
        return runs

    def unique_stem(self, stem: str) -> str:
        """``stem``, or ``stem-1``, ``stem-2``, ... if a run already has it (two starts in
        the same second must not overwrite each other's logs)."""
        taken = set(self.runs())
        candidate, n = stem, 0
        while candidate in taken:
            n += 1
            candidate = f"{stem}-{n}"
        return candidate

    def prune(self, current: str | None, reserve_runs: int = 0) -> PruneResult:
        """Delete the oldest runs other than ``current`` until at most ``keep_runs -
        reserve_runs`` runs are left and their files take at most ``max_bytes``.

        Args:
            current: the stem of the running run (never deleted), or None.
            reserve_runs: runs about to be created (1 before a run starts).
        """
        runs = self.runs()
        sizes = {stem: sum(size for _, size in files) for stem, files in runs.items()}
        total = sum(sizes.values())
        count = len(runs) + reserve_runs
        deleted = 0
        for stem in sorted(runs):
            if count <= self.keep_runs and total <= self.max_bytes:
                break
            if stem == current:
                continue
            for path, _ in runs[stem]:
                try:
                    path.unlink()
                except FileNotFoundError:
                    pass
                except OSError as err:
                    if self._faults is not None:
                        self._faults.fault(
                            "log_prune",
                            "log_prune_errors",
                            MAV_SEVERITY_WARNING,
                            f"Old logs not deleted: {reason(err)}",
                            path,
                            err,
                        )
                    continue
                deleted += 1
            total -= sizes[stem]
            count -= 1
        if deleted and self._faults is not None:
            self._faults.count("log_files_deleted", deleted)
        current_bytes = sizes.get(current, 0) if current is not None else 0
        return PruneResult(deleted, current_bytes, total)


__all__ = ["BYTES_PER_MB", "RUN_PREFIX", "LogDirectory", "PruneResult", "stem_of"]
