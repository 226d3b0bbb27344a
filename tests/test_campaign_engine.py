"""The campaign engine on a real Dask LocalCluster: Parquet results, a resumed run finishes
the rest only and gives what an uninterrupted run gives, a killed worker's flights are flown
elsewhere, another spec's directory is refused, and the report is drawn from the Parquet."""

from __future__ import annotations

import json
import os
import platform
import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import yaml
from distributed import Client, LocalCluster

from sim.campaign.engine import (
    CampaignError,
    Progress,
    chunk_count,
    chunk_indices,
    keep_freed_memory,
    read_results,
    run_campaign,
)
from sim.campaign.report import write_report
from sim.campaign.runner import ControllerPool, fly_chunk
from sim.campaign.spec import CampaignSpec, spec_from_text

SPEC = {
    "name": "engine-test",
    "seed": 3,
    "samples": 24,
    "duration_s": 3.0,
    "rms_after_s": 1.0,
    "chunk_flights": 6,
    "references": [{"step": {"axis": "x", "size_m": 3.0}}],
    "controllers": [{"name": "flight", "profile": "flight"}, {"name": "pid", "controller": "pid"}],
    "parameters": {
        "input_delay_s": {"grid": [0.0, 0.02, 0.04]},
        "mass_scale": {"grid": [0.8, 1.0, 1.3, 2.5]},
        "noise_scale": {"choice": [0.0, 1.0]},
    },
}
TEXT = yaml.safe_dump(SPEC)


@pytest.fixture(scope="module")
def client() -> Iterator[Client]:
    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
    )
    with Client(cluster) as c:
        yield c
    cluster.close()


@pytest.fixture(scope="module")
def spec() -> CampaignSpec:
    return spec_from_text(TEXT)


@pytest.fixture(scope="module")
def expected(spec: CampaignSpec) -> pa.Table:
    """Every chunk flown in this process, without Dask."""
    pool = ControllerPool()
    tables = [
        pa.Table.from_pydict(fly_chunk(spec, chunk_indices(spec, c), pool).columns)
        for c in range(chunk_count(spec))
    ]
    return pa.concat_tables(tables).sort_by("index")


def _same(a: pa.Table, b: pa.Table) -> None:
    assert a.num_rows == b.num_rows
    for name in b.column_names:
        x = np.asarray(a.column(name).to_pylist(), dtype=object)
        y = np.asarray(b.column(name).to_pylist(), dtype=object)
        same = [
            u == v or (isinstance(u, float) and np.isnan(u) and np.isnan(v))
            for u, v in zip(x, y, strict=True)
        ]
        assert all(same), name


def test_an_interrupted_campaign_finishes_the_rest_on_rerun(
    tmp_path: Path, client: Client, spec: CampaignSpec, expected: pa.Table
) -> None:
    chunks = chunk_count(spec)

    def interrupt(p: Progress, _c: Client) -> None:
        if p.flights_this_run >= 2 * spec.chunk_flights:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(spec, tmp_path, spec_text=TEXT, client=client, progress=interrupt)
    done_first = read_results(tmp_path).num_rows
    assert 2 * spec.chunk_flights <= done_first < spec.flights
    rerun = run_campaign(spec, tmp_path, spec_text=TEXT, client=client)
    assert rerun.complete
    assert rerun.flights_flown == spec.flights - done_first
    assert rerun.chunks_flown == chunks - done_first // spec.chunk_flights
    _same(read_results(tmp_path), expected)
    again = run_campaign(spec, tmp_path, spec_text=TEXT, client=client)
    assert again.flights_flown == 0
    assert again.complete


def test_a_directory_of_another_spec_is_refused(tmp_path: Path, client: Client) -> None:
    one = spec_from_text(TEXT)
    other_text = yaml.safe_dump({**SPEC, "seed": 4})
    run_campaign(one, tmp_path, spec_text=TEXT, client=client)
    with pytest.raises(CampaignError, match="another spec"):
        run_campaign(spec_from_text(other_text), tmp_path, spec_text=other_text, client=client)


def test_the_report_is_drawn_from_the_parquet(
    tmp_path: Path, client: Client, spec: CampaignSpec
) -> None:
    run_campaign(spec, tmp_path, spec_text=TEXT, client=client)
    summary = write_report(tmp_path)
    table = read_results(tmp_path)
    survived = table.column("survived").to_pylist()
    controllers = table.column("controller").to_pylist()
    flight = [s for s, c in zip(survived, controllers, strict=True) if c == "flight"]
    group = next(g for g in summary["groups"] if g["controller"] == "flight")
    assert group["survival"] == pytest.approx(sum(flight) / len(flight))
    assert summary["survival_map"]["x"] == "input_delay_s"
    assert summary["survival_map"]["y"] == "mass_scale"
    for name in ("report.md", "report.json", "survival_map.png", "rms_histogram.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert json.loads((tmp_path / "report.json").read_text())["flights"] == spec.flights
    assert "| step | flight |" in (tmp_path / "report.md").read_text()


def test_a_killed_workers_flights_are_flown_elsewhere(
    tmp_path: Path, client: Client, spec: CampaignSpec, expected: pa.Table
) -> None:
    pids_before = set(client.run(os.getpid).values())
    killed: list[int] = []

    def kill_a_busy_worker(p: Progress, c: Client) -> None:
        if killed:
            return
        busy = [w for w, keys in c.processing().items() if keys]
        if not busy:
            return
        pid = c.run(os.getpid, workers=[busy[0]])[busy[0]]
        os.kill(pid, signal.SIGKILL)  # a worker process of this test's own LocalCluster
        killed.append(pid)

    summary = run_campaign(
        spec, tmp_path, spec_text=TEXT, client=client, progress=kill_a_busy_worker
    )
    assert killed
    assert killed[0] in pids_before
    assert summary.complete
    assert summary.flights_flown == spec.flights
    _same(read_results(tmp_path), expected)


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's")
def test_a_workers_allocator_keeps_freed_memory() -> None:
    """Workers undo the nanny's MALLOC_TRIM_THRESHOLD_ (1.5x a chunk's CPU): glibc takes it."""
    assert keep_freed_memory()
