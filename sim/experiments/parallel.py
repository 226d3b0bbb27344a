"""Fly many in-process flights over a few worker processes, deterministically.

Each flight is a pure function of its spec (seeds fixed in the spec), so the results do not
depend on how many processes fly them nor on their order; they come back in the specs'
order. Workers return the flight's metrics, and its record only when asked (records are large).
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
from collections.abc import Callable, Collection, Iterator, Sequence

from sim.experiments.backend import InProcessBackend, LostPredicate
from sim.experiments.flights import FlightRecord, FlightSpec, is_lost
from sim.experiments.metrics import FlightMetrics, flight_metrics

DEFAULT_PROCESSES = 2
"""Worker processes by default (the study's machines are shared: keep it small)."""
CHUNK_FLIGHTS = 4
"""Flights handed to a worker at a time."""

FlownFlight = tuple[FlightMetrics, FlightRecord | None]


def _fly_one(job: tuple[FlightSpec, bool, LostPredicate]) -> FlownFlight:
    """Fly one spec in-process; the record only if ``keep`` (the job's second item)."""
    spec, keep, lost = job
    record = InProcessBackend(lost=lost).fly(spec)
    return flight_metrics(record), record if keep else None


def fly_many(
    specs: Sequence[FlightSpec],
    processes: int = DEFAULT_PROCESSES,
    lost: LostPredicate = is_lost,
    keep: Collection[str] = (),
    progress: Callable[[str], None] | None = None,
) -> Iterator[FlownFlight]:
    """Fly ``specs`` and yield (metrics, record if its key is in ``keep``) in their order.

    Args:
        specs: the flights (keys need not be unique; each is flown).
        processes: worker processes (1: fly in this process).
        lost: when a flight stops early; a module-level function (it is pickled).
        keep: keys of the flights whose records are returned.
        progress: called with one line per flight flown.
    """
    jobs = [(spec, spec.key in keep, lost) for spec in specs]
    total = len(jobs)

    def report(index: int, flown: FlownFlight) -> FlownFlight:
        if progress is not None:
            m = flown[0]
            lost_note = f", LOST at {m.lost_at_s:.2f} s" if m.lost_at_s is not None else ""
            progress(f"[{index:4d}/{total}] {m.key:<60s} {m.wall_time_s:5.2f} s{lost_note}")
        return flown

    if processes <= 1:
        for i, job in enumerate(jobs, start=1):
            yield report(i, _fly_one(job))
        return
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(processes, mp_context=context) as pool:
        for i, flown in enumerate(pool.map(_fly_one, jobs, chunksize=CHUNK_FLIGHTS), start=1):
            yield report(i, flown)


__all__ = ["DEFAULT_PROCESSES", "FlownFlight", "fly_many"]
