"""Run a campaign on Dask distributed, streaming results to Parquet, resumable.

The campaign is cut into chunks of ``spec.chunk_flights`` consecutive flights; each chunk is
one Dask task (:func:`fly_chunk_task`) that flies its flights together
(:func:`sim.campaign.runner.fly_chunk`) and returns their result columns. As each chunk
finishes, this process writes it to ``DIR/results/chunk-NNNNNN.parquet`` (pyarrow; written to
a temporary name, then renamed, so a file present is a chunk complete). A rerun in the same
directory flies only the chunks that have no file; a directory belongs to one spec (its
fingerprint is in ``DIR/campaign.json``) and a different spec is refused.

By default an embedded ``LocalCluster`` runs one single-threaded worker process per core;
``scheduler="tcp://HOST:8786"`` runs on an existing cluster unchanged (its workers need this
package installed). Dask reschedules the tasks of a worker that dies; each worker keeps its
controllers in a :class:`ControllerPoolPlugin` (built once per configuration, reused).
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import resource
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from distributed import Client, LocalCluster, WorkerPlugin, as_completed, get_worker
from distributed.scheduler import KilledWorker

from offboard.errors import OffboardError
from sim.campaign.runner import ChunkResult, ControllerPool, fly_chunk, result_columns
from sim.campaign.spec import CampaignSpec

PLUGIN_NAME = "offboard-controller-pool"
RESULTS_DIR = "results"
MANIFEST = "campaign.json"
WORKER_MEMORY_LIMIT = "2GiB"
"""The nanny restarts a worker past this (the target is under 1 GB; this is the backstop)."""


_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 << 20
"""Allocations from this size up are mapped apart (glibc's largest mmap threshold)."""
TRIM_THRESHOLD_BYTES = 256 << 20
"""Free memory a worker keeps at the top of its heap before giving it back, bytes."""


def keep_freed_memory() -> bool:
    """Let this process's allocator reuse freed memory (glibc; False where not applied).

    Dask's nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536``: every free past 64 KB
    goes back to the OS and glibc stops raising its mmap threshold, so each tick's numpy
    temporaries of a 500-flight chunk (up to about 1 MB) are mapped, faulted in page by page
    and unmapped again: a chunk took 1.5x the CPU (measured: 43 against 73-80 flights of 40 s
    per CPU second with this). A worker's memory is bounded by its chunk whatever it keeps.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    mallopt = getattr(libc, "mallopt", None)
    if mallopt is None:
        return False
    mapped = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
    trimmed = mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    return bool(mapped) and bool(trimmed)


class CampaignError(OffboardError):
    """A campaign cannot run here (another spec's results directory, a failed chunk)."""


class ControllerPoolPlugin(WorkerPlugin):
    """Gives each Dask worker one :class:`~sim.campaign.runner.ControllerPool`."""

    name = PLUGIN_NAME

    def __init__(self) -> None:
        self.pool: ControllerPool | None = None  # made on the worker (a pool does not pickle)

    def setup(self, worker: Any) -> None:
        """A fresh pool per worker (the plugin is copied to each), and an allocator that
        keeps freed memory (:func:`keep_freed_memory`)."""
        keep_freed_memory()
        self.pool = ControllerPool()


def _worker_pool() -> ControllerPool:
    """This worker's pool (a private one outside Dask)."""
    try:
        worker = get_worker()
    except ValueError:
        return ControllerPool()
    plugin = worker.plugins.get(PLUGIN_NAME)
    if isinstance(plugin, ControllerPoolPlugin) and plugin.pool is not None:
        return plugin.pool
    return ControllerPool()


def chunk_indices(spec: CampaignSpec, chunk: int) -> list[int]:
    """The flight indices of chunk ``chunk``."""
    start = chunk * spec.chunk_flights
    return list(range(start, min(start + spec.chunk_flights, spec.flights)))


def chunk_count(spec: CampaignSpec) -> int:
    """How many chunks the campaign has."""
    return math.ceil(spec.flights / spec.chunk_flights)


def fly_chunk_task(spec: CampaignSpec, chunk: int) -> tuple[int, ChunkResult, float, int]:
    """One Dask task: (chunk, its results, CPU seconds spent, worker peak RSS in bytes)."""
    started = time.process_time()
    result = fly_chunk(spec, chunk_indices(spec, chunk), _worker_pool())
    return chunk, result, time.process_time() - started, peak_rss_bytes()


def peak_rss_bytes() -> int:
    """This process's peak resident set size, bytes."""
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def schema() -> pa.Schema:
    """The Parquet schema of the results."""
    fields = []
    for name in result_columns():
        if name in ("index", "sample", "degraded_ticks"):
            fields.append(pa.field(name, pa.int64()))
        elif name in ("reference", "controller"):
            fields.append(pa.field(name, pa.string()))
        elif name == "survived":
            fields.append(pa.field(name, pa.bool_()))
        else:
            fields.append(pa.field(name, pa.float64()))
    return pa.schema(fields)


def _chunk_path(out: Path, chunk: int) -> Path:
    return out / RESULTS_DIR / f"chunk-{chunk:06d}.parquet"


def write_chunk(out: Path, chunk: int, result: ChunkResult) -> None:
    """Write a chunk's results atomically (temporary file, then rename)."""
    path = _chunk_path(out, chunk)
    table = pa.Table.from_pydict(result.columns, schema=schema())
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def done_chunks(out: Path) -> set[int]:
    """The chunks whose results are on disk."""
    folder = out / RESULTS_DIR
    if not folder.is_dir():
        return set()
    return {int(p.stem.split("-")[1]) for p in folder.glob("chunk-*.parquet")}


def read_results(out: Path) -> pa.Table:
    """Every finished flight's results, in flight order.

    Raises:
        CampaignError: no results in ``out``.
    """
    files = sorted((out / RESULTS_DIR).glob("chunk-*.parquet"))
    if not files:
        raise CampaignError(f"no results in {out / RESULTS_DIR}")
    table = pa.concat_tables([pq.read_table(f) for f in files])
    return table.sort_by("index")


def _prepare(out: Path, spec: CampaignSpec, spec_text: str, base_dir: Path) -> None:
    """Create ``out`` for ``spec``, or check that it already belongs to it."""
    (out / RESULTS_DIR).mkdir(parents=True, exist_ok=True)
    manifest = out / MANIFEST
    if manifest.exists():
        recorded = json.loads(manifest.read_text())
        if recorded.get("fingerprint") != spec.fingerprint:
            raise CampaignError(
                f"{out} holds the results of another spec ({recorded.get('name')}, "
                f"fingerprint {recorded.get('fingerprint')}); use a new --out directory"
            )
        return
    manifest.write_text(
        json.dumps(
            {
                "name": spec.name,
                "fingerprint": spec.fingerprint,
                "flights": spec.flights,
                "chunk_flights": spec.chunk_flights,
                "samples": spec.samples,
                "references": [r.name for r in spec.references],
                "controllers": [c.name for c in spec.controllers],
                "base_dir": str(base_dir.resolve()),
            },
            indent=2,
        )
        + "\n"
    )
    (out / "spec.yaml").write_text(spec_text)


@dataclass(frozen=True)
class Progress:
    """Where a run is, after a chunk.

    Attributes:
        chunk: the chunk that just finished.
        flights_done: flights with results on disk.
        flights_total: flights of the campaign.
        flights_this_run: flights flown by this run so far.
        elapsed_s: wall time of this run so far, s.
    """

    chunk: int
    flights_done: int
    flights_total: int
    flights_this_run: int
    elapsed_s: float


@dataclass(frozen=True)
class RunSummary:
    """What a run did.

    Attributes:
        flights_total: flights of the campaign.
        flights_flown: flights this run flew (0 when everything was already done).
        chunks_flown: chunks this run flew.
        wall_time_s: wall time of this run, from the cluster's start, s.
        fly_time_s: wall time from the first task's submission to the last result, s.
        cpu_time_s: CPU time the workers spent flying, s.
        ticks: controller ticks flown.
        workers: Dask workers used.
        peak_worker_rss_bytes: the largest peak RSS a worker reported, bytes.
        complete: whether every flight now has results.
    """

    flights_total: int
    flights_flown: int
    chunks_flown: int
    wall_time_s: float
    fly_time_s: float
    cpu_time_s: float
    ticks: int
    workers: int
    peak_worker_rss_bytes: int
    complete: bool


ProgressCallback = Callable[[Progress, Client], None]


def _local_client(workers: int | None) -> Client:
    n = workers if workers is not None else (os.cpu_count() or 1)
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        memory_limit=WORKER_MEMORY_LIMIT,
        host="127.0.0.1",
    )
    return Client(cluster)


def run_campaign(
    spec: CampaignSpec,
    out: Path,
    *,
    spec_text: str = "",
    base_dir: Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    client: Client | None = None,
    progress: ProgressCallback | None = None,
) -> RunSummary:
    """Fly the campaign's unfinished chunks; results stream to ``out`` as they come.

    Args:
        spec: the campaign.
        out: results directory (created; reused by a rerun of the same spec).
        spec_text: the spec file's text, kept as ``out/spec.yaml``.
        base_dir: the directory the spec's relative file names start from (its file's).
        scheduler: address of an existing Dask scheduler (``tcp://HOST:8786``), or None for
            an embedded LocalCluster.
        workers: LocalCluster worker processes (default: one per core).
        client: an existing Dask client to use (tests); it is not closed.
        progress: called after each chunk is written.

    Raises:
        CampaignError: ``out`` belongs to another spec, or a chunk failed on every try.
        KeyboardInterrupt: interrupted; the finished chunks are on disk.
    """
    started = time.perf_counter()
    out = Path(out)
    _prepare(out, spec, spec_text, base_dir if base_dir is not None else Path.cwd())
    done = done_chunks(out)
    todo = [c for c in range(chunk_count(spec)) if c not in done]
    flights_done = sum(len(chunk_indices(spec, c)) for c in done)
    own = client is None
    if todo and client is None:
        client = Client(scheduler) if scheduler else _local_client(workers)
    flown = ticks = 0
    cpu = 0.0
    peak_rss = 0
    fly_started = time.perf_counter()
    n_workers = 0
    try:
        if todo and client is not None:
            client.register_plugin(ControllerPoolPlugin(), name=PLUGIN_NAME)
            n_workers = len(client.scheduler_info()["workers"])
            fly_started = time.perf_counter()
            futures = [
                client.submit(
                    fly_chunk_task, spec, c, pure=False, key=f"chunk-{spec.fingerprint}-{c}"
                )
                for c in todo
            ]
            for future in as_completed(futures):
                try:
                    chunk, result, chunk_cpu, rss = future.result()
                except KilledWorker as err:
                    raise CampaignError(f"a chunk killed every worker it ran on: {err}") from err
                write_chunk(out, chunk, result)
                future.release()
                n = len(result.columns["index"])
                flown += n
                flights_done += n
                ticks += result.ticks
                cpu += chunk_cpu
                peak_rss = max(peak_rss, rss)
                if progress is not None:
                    elapsed = time.perf_counter() - started
                    progress(Progress(chunk, flights_done, spec.flights, flown, elapsed), client)
    finally:
        if own and client is not None:
            cluster = client.cluster
            client.close()
            if cluster is not None:
                cluster.close()
    end = time.perf_counter()
    return RunSummary(
        flights_total=spec.flights,
        flights_flown=flown,
        chunks_flown=len(todo),
        wall_time_s=end - started,
        fly_time_s=end - fly_started if todo else 0.0,
        cpu_time_s=cpu,
        ticks=ticks,
        workers=n_workers,
        peak_worker_rss_bytes=peak_rss,
        complete=flights_done == spec.flights,
    )


def progress_bar(stream: Any = sys.stderr, width: int = 30) -> ProgressCallback:
    """A progress bar on ``stream`` (redrawn in place on a terminal, one line per chunk
    otherwise)."""
    tty = bool(getattr(stream, "isatty", lambda: False)())

    def show(p: Progress, _client: Client) -> None:
        frac = p.flights_done / max(p.flights_total, 1)
        bar = "#" * round(frac * width)
        rate = p.flights_this_run / p.elapsed_s if p.elapsed_s > 0 else 0.0
        left = (p.flights_total - p.flights_done) / rate if rate > 0 else math.inf
        eta = f"{left:4.0f} s left" if math.isfinite(left) else "     "
        line = (
            f"[{bar:<{width}s}] {p.flights_done}/{p.flights_total} flights "
            f"{rate:6.1f} flights/s {eta}"
        )
        stream.write(("\r" + line) if tty else (line + "\n"))
        if tty and p.flights_done == p.flights_total:
            stream.write("\n")
        stream.flush()

    return show


__all__ = [
    "CampaignError",
    "ControllerPoolPlugin",
    "Progress",
    "RunSummary",
    "chunk_count",
    "chunk_indices",
    "done_chunks",
    "fly_chunk_task",
    "keep_freed_memory",
    "peak_rss_bytes",
    "progress_bar",
    "read_results",
    "run_campaign",
    "schema",
    "write_chunk",
]
