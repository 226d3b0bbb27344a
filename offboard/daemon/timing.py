"""Tick timing of the daemon: a real-time rate limiter and the jitter / overrun figures.

The rate limiter never sleeps itself: it says how long the caller may block (in ``select``)
before the next tick is due, and records, when a tick starts, how late it started (jitter)
and whether whole periods were missed (overruns). Time comes from the caller (monotonic
seconds), so it can be tested without a clock.

In lockstep the ticks come from the emulator (one per new state); :class:`LatencyStats`
records how long each state took from datagram arrival to command departure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offboard.core.model import FloatArray

STATS_WINDOW = 8192
"""Ticks kept for the percentile figures (about 7 minutes at 20 Hz)."""


class RingBuffer:
    """A fixed-size window of floats (no allocation per sample)."""

    def __init__(self, size: int = STATS_WINDOW):
        self._data = np.zeros(size)
        self._count = 0

    def add(self, value: float) -> None:
        """Record one value."""
        self._data[self._count % len(self._data)] = value
        self._count += 1

    @property
    def count(self) -> int:
        """Values ever recorded."""
        return self._count

    def values(self) -> FloatArray:
        """The values in the window (unordered)."""
        return self._data[: min(self._count, len(self._data))].copy()

    def percentile(self, q: float) -> float:
        """The q-th percentile of the window (nan if empty)."""
        values = self.values()
        return float(np.percentile(values, q)) if len(values) else math.nan


@dataclass(frozen=True)
class TimingReport:
    """Figures of a run of ticks.

    Attributes:
        ticks: ticks seen.
        overruns: periods missed entirely (a tick started more than one period late).
        jitter_p50_ms, jitter_p99_ms, jitter_max_ms: lateness of tick starts, ms.
    """

    ticks: int
    overruns: int
    jitter_p50_ms: float
    jitter_p99_ms: float
    jitter_max_ms: float


class RateLimiter:
    """Ticks every ``period_s`` on the caller's monotonic clock.

    Args:
        period_s: the tick period, s.
        start_s: time of the first tick, s.
    """

    def __init__(self, period_s: float, start_s: float):
        self.period_s = period_s
        self.next_tick_s = start_s
        self.ticks = 0
        self.overruns = 0
        self.jitter_s = RingBuffer()
        self._max_jitter_s = 0.0

    def remaining(self, now_s: float) -> float:
        """Seconds until the next tick is due (0 if due), for a ``select`` timeout."""
        return max(0.0, self.next_tick_s - now_s)

    def due(self, now_s: float) -> bool:
        """True when a tick is due."""
        return now_s >= self.next_tick_s

    def start_tick(self, now_s: float) -> float:
        """Mark the start of the due tick; returns its lateness (jitter), s.

        Missed periods are skipped (never caught up in a burst) and counted as overruns.
        """
        late_s = now_s - self.next_tick_s
        self.jitter_s.add(late_s)
        self._max_jitter_s = max(self._max_jitter_s, late_s)
        self.ticks += 1
        missed = int(late_s // self.period_s) if late_s > 0 else 0
        self.overruns += missed
        self.next_tick_s += (missed + 1) * self.period_s
        return late_s

    def report(self) -> TimingReport:
        """The jitter and overrun figures so far."""
        return TimingReport(
            ticks=self.ticks,
            overruns=self.overruns,
            jitter_p50_ms=self.jitter_s.percentile(50) * 1e3,
            jitter_p99_ms=self.jitter_s.percentile(99) * 1e3,
            jitter_max_ms=self._max_jitter_s * 1e3 if self.ticks else math.nan,
        )


@dataclass(frozen=True)
class LatencyReport:
    """State-datagram arrival to command-datagram departure, over the recorded ticks.

    Attributes:
        samples: ticks measured.
        p50_ms, p99_ms, max_ms: percentiles of the latency, ms.
    """

    samples: int
    p50_ms: float
    p99_ms: float
    max_ms: float


class LatencyStats:
    """Records per-tick latencies (ns in, ms out)."""

    def __init__(self) -> None:
        self.samples_ns = RingBuffer()
        self._max_ns = 0

    def add_ns(self, latency_ns: int) -> None:
        """Record one latency, ns."""
        self.samples_ns.add(float(latency_ns))
        self._max_ns = max(self._max_ns, latency_ns)

    def report(self) -> LatencyReport:
        """The percentiles so far."""
        return LatencyReport(
            samples=self.samples_ns.count,
            p50_ms=self.samples_ns.percentile(50) / 1e6,
            p99_ms=self.samples_ns.percentile(99) / 1e6,
            max_ms=self._max_ns / 1e6 if self.samples_ns.count else math.nan,
        )


__all__ = [
    "LatencyReport",
    "LatencyStats",
    "RateLimiter",
    "RingBuffer",
    "TimingReport",
]
