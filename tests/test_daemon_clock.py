"""The real-time rate limiter, its jitter / overrun figures, and the CSV flight log."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from offboard.daemon.timing import LatencyStats, RateLimiter, RingBuffer
from offboard.io.flightlog import COLUMNS, FlightLog


def test_rate_limiter_schedules_on_the_period() -> None:
    rl = RateLimiter(0.05, start_s=10.0)
    assert rl.due(10.0)
    assert rl.start_tick(10.002) == pytest.approx(0.002)
    assert not rl.due(10.03)
    assert rl.remaining(10.03) == pytest.approx(0.02)
    assert rl.start_tick(10.05) == pytest.approx(0.0)
    assert rl.next_tick_s == pytest.approx(10.10)
    assert rl.overruns == 0


def test_missed_periods_are_overruns_and_not_caught_up() -> None:
    rl = RateLimiter(0.05, start_s=0.0)
    rl.start_tick(0.0)
    late = rl.start_tick(0.18)  # due at 0.05: 0.13 s late, two whole periods missed
    assert late == pytest.approx(0.13)
    assert rl.overruns == 2
    assert rl.next_tick_s == pytest.approx(0.20)  # the next slot, not a burst of three
    report = rl.report()
    assert report.ticks == 2
    assert report.jitter_max_ms == pytest.approx(130.0)


def test_jitter_percentiles() -> None:
    rl = RateLimiter(0.05, start_s=0.0)
    for k in range(100):
        rl.start_tick(k * 0.05 + (0.004 if k == 99 else 0.001))
    report = rl.report()
    assert report.jitter_p50_ms == pytest.approx(1.0)
    assert 1.0 <= report.jitter_p99_ms <= 4.0
    assert report.jitter_max_ms == pytest.approx(4.0)


def test_ring_buffer_and_latency() -> None:
    ring = RingBuffer(4)
    assert math.isnan(ring.percentile(50))
    for v in range(10):
        ring.add(float(v))
    assert ring.count == 10
    assert sorted(ring.values()) == [6.0, 7.0, 8.0, 9.0]
    lat = LatencyStats()
    for ns in (100_000, 200_000, 300_000):
        lat.add_ns(ns)
    report = lat.report()
    assert report.samples == 3
    assert report.p50_ms == pytest.approx(0.2)
    assert report.max_ms == pytest.approx(0.3)


def test_flight_log_rows_are_on_disk_at_once(tmp_path: Path) -> None:
    log = FlightLog(tmp_path / "sub" / "flight.csv")
    state = np.arange(12, dtype=float)
    ref = np.array([1.0, 2.0, 3.0, 0.0, 0.0, 0.5])
    log.write(
        0.05, 50, 1.0, "command", "optimal", state, ref, np.full(4, 192.8), 1e-4, 0.0, 3, 250.0
    )
    log.write(0.10, 100, 1.05, "handover", "none", state, ref, None, 0.0, 0.0, 0, 0.0)
    with (tmp_path / "sub" / "flight.csv").open() as f:  # before close: line-buffered
        rows = list(csv.DictReader(f))
    log.close()
    assert list(rows[0]) == list(COLUMNS)
    assert rows[0]["motor3_rad_s"] == "192.800"
    assert float(rows[0]["ref_yaw_deg"]) == pytest.approx(-28.6479, abs=1e-4)  # psi 0.5 rad
    assert rows[0]["solve_ms"] == "0.1000"
    assert rows[0]["command_latency_ms"] == "0.2500"  # the deprecated latency_us, 250 us
    assert rows[1]["motor1_rad_s"] == ""
    assert rows[1]["verdict"] == "handover"
    assert rows[1]["command_latency_ms"] == ""  # no command went out
    assert float(rows[1]["down_m"]) == -4.0  # model z = 4 m up
