"""``offboard-sim campaign bench``: campaign throughput and scaling, as JSON.

* ``throughput``: 40-s flights of the flight profile's MPC (10 m x step, small delay, lag and
  mass perturbations that all survive) flown by one chunk of ``--flights`` (its MPCs stepped
  together), after a warm-up chunk has built the controllers (a campaign builds them once
  per worker); per wall second and per CPU second. It runs in a child process whose BLAS
  and OpenMP use one thread, as a campaign worker's do (Dask's nanny sets the same
  variables): the figure is per core.
* ``scaling``: the same kind of campaign (``scaling_flights`` flights) through the engine on
  a LocalCluster of 1 worker, then of 2; ``ratio`` = 1-worker time / 2-worker time, timed
  from the first task to the last result (cluster start-up excluded, controller builds
  included).
* ``campaign`` (with ``--campaign-flights N``): a whole campaign of N such flights on the
  default LocalCluster, wall time from the start (cluster start-up included) and the largest
  worker peak RSS.

Each engine figure also gives the CPU seconds the workers spent flying their chunks (controller
builds included) and flights per such second: unlike the wall times, they hardly move when
other work shares the machine.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from sim.campaign.spec import CampaignSpec, spec_from_text

BENCH_CHUNK = 500
SCALING_CHUNKS = 16
ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The environment of a campaign worker's numerical libraries: one thread each."""


def bench_spec_text(samples: int, duration_s: float, chunk: int = BENCH_CHUNK) -> str:
    """The benchmark's spec (YAML)."""
    return yaml.safe_dump(
        {
            "name": "bench",
            "seed": 16,
            "samples": samples,
            "duration_s": duration_s,
            "chunk_flights": chunk,
            "references": [{"step": {"axis": "x", "size_m": 10.0}}],
            "controllers": [{"name": "flight", "profile": "flight"}],
            "parameters": {
                "input_delay_s": {"uniform": [0.0, 0.01]},
                "motor_time_constant_s": {"uniform": [0.0, 0.01]},
                "mass_scale": {"uniform": [0.95, 1.05]},
            },
        },
        sort_keys=False,
    )


def throughput(flights: int, duration_s: float) -> dict[str, Any]:
    """Flights per second on one core, after a warm-up chunk (in a child process with
    :data:`ONE_THREAD`, unless this one already has it).

    Raises:
        CampaignError: the child process failed.
    """
    if all(os.environ.get(k) == v for k, v in ONE_THREAD.items()):
        return _throughput_here(flights, duration_s)
    from sim.campaign.engine import CampaignError

    child = subprocess.run(
        [sys.executable, "-m", "sim.campaign.bench", str(flights), repr(duration_s)],
        env={**os.environ, **ONE_THREAD},
        capture_output=True,
        text=True,
        check=False,
    )
    if child.returncode != 0:
        raise CampaignError(f"the throughput benchmark failed: {child.stderr.strip()[-2000:]}")
    figures: dict[str, Any] = json.loads(child.stdout)
    return figures


def _throughput_here(flights: int, duration_s: float) -> dict[str, Any]:
    """:func:`throughput` in this process."""
    from sim.campaign.runner import ControllerPool, fly_chunk

    spec = spec_from_text(bench_spec_text(2 * flights, duration_s, flights))
    pool = ControllerPool()
    fly_chunk(spec, list(range(flights)), pool)  # builds the controllers
    wall0, cpu0 = time.perf_counter(), time.process_time()
    result = fly_chunk(spec, list(range(flights, 2 * flights)), pool)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    scale = duration_s / 40.0  # in 40-s flights
    return {
        "flights": flights,
        "duration_s": duration_s,
        "survived": int(sum(bool(v) for v in result.columns["survived"])),
        "wall_s": round(wall, 3),
        "cpu_s": round(cpu, 3),
        "flights_40s_per_wall_s": round(flights * scale / wall, 2),
        "flights_40s_per_cpu_s": round(flights * scale / cpu, 2),
        "us_per_flight_tick_cpu": round(cpu / max(result.ticks, 1) * 1e6, 2),
    }


def _engine_time(spec: CampaignSpec, text: str, workers: int) -> dict[str, Any]:
    from sim.campaign.engine import run_campaign

    out = Path(tempfile.mkdtemp(prefix="campaign-bench-"))
    try:
        summary = run_campaign(spec, out, spec_text=text, workers=workers)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return {
        "workers": workers,
        "flights": summary.flights_flown,
        "fly_time_s": round(summary.fly_time_s, 2),
        "wall_time_s": round(summary.wall_time_s, 2),
        "flights_per_s": round(summary.flights_flown / summary.fly_time_s, 2),
        "worker_cpu_s": round(summary.cpu_time_s, 2),
        "flights_per_worker_cpu_s": round(summary.flights_flown / max(summary.cpu_time_s, 1e-9), 2),
        "peak_worker_rss_mb": round(summary.peak_worker_rss_bytes / 1e6, 1),
    }


def scaling(flights: int, duration_s: float) -> dict[str, Any]:
    """The same campaign on 1 worker, then 2; their time ratio.

    In :data:`SCALING_CHUNKS` chunks: the 2 workers finish within a chunk of each other,
    and a chunk's time is what one worker slowed by anything else on the machine adds."""
    chunk = min(BENCH_CHUNK, max(1, flights // SCALING_CHUNKS))
    text = bench_spec_text(flights, duration_s, chunk)
    spec = spec_from_text(text)
    one = _engine_time(spec, text, 1)
    two = _engine_time(spec, text, 2)
    return {"one": one, "two": two, "ratio": round(one["fly_time_s"] / two["fly_time_s"], 3)}


def campaign(flights: int, duration_s: float) -> dict[str, Any]:
    """A whole campaign of ``flights`` through the engine on the default LocalCluster (one
    worker per core), timed from the command's start (cluster start-up included)."""
    text = bench_spec_text(flights, duration_s)
    result = _engine_time(spec_from_text(text), text, os.cpu_count() or 1)
    return result


def run_bench(
    flights: int,
    duration_s: float,
    scaling_flights: int,
    progress: Callable[[str], None],
    campaign_flights: int = 0,
) -> dict[str, Any]:
    """Every figure (see the module doc)."""
    progress(f"throughput: {flights} flights of {duration_s:g} s in this process ...")
    figures: dict[str, Any] = {"throughput": throughput(max(1, flights), duration_s)}
    if scaling_flights > 0:
        progress(f"scaling: {scaling_flights} flights on 1 worker, then on 2 ...")
        figures["scaling"] = scaling(scaling_flights, duration_s)
    if campaign_flights > 0:
        progress(f"campaign: {campaign_flights} flights on the default LocalCluster ...")
        figures["campaign"] = campaign(campaign_flights, duration_s)
    return figures


__all__ = ["bench_spec_text", "run_bench", "scaling", "throughput"]

if __name__ == "__main__":  # the child process of :func:`throughput`: FLIGHTS DURATION_S
    print(json.dumps(_throughput_here(int(sys.argv[1]), float(sys.argv[2]))))
