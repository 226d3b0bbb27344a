"""What a daemon run did: the exit report (one JSON line) and what the tests read."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field


@dataclass
class RunSummary:
    """What a run did, for the exit report (JSON) and the tests.

    Times are s, latencies ms. ``counters`` are the safety monitor's and the daemon's own
    (``session_<state>``: entries into each state; ``vehicle_arms``: accepted arms).
    ``session_state`` is the state at exit; ``exit_reason`` why the run ended (``stopped``,
    ``limit``, ``no_vehicle``).
    """

    clock: str
    session_state: str = ""
    exit_reason: str = ""
    ticks: int = 0
    commanded_ticks: int = 0
    flight_time_s: float = 0.0
    wall_time_s: float = 0.0
    flying_wall_s: float = 0.0
    real_time_factor: float = math.nan
    resent_commands: int = 0
    latency_p50_ms: float = math.nan
    latency_p99_ms: float = math.nan
    latency_max_ms: float = math.nan
    processing_p50_ms: float = math.nan
    processing_p99_ms: float = math.nan
    state_age_p50_ms: float = math.nan
    state_age_p99_ms: float = math.nan
    rotor_measurements_used: int = 0
    jitter_p50_ms: float = math.nan
    jitter_p99_ms: float = math.nan
    jitter_max_ms: float = math.nan
    overruns: int = 0
    rx_rejected: int = 0
    rx_bad: int = 0
    counters: dict[str, int] = field(default_factory=dict)
    log_path: str = ""

    def to_json(self) -> str:
        """One line of JSON (NaN as null)."""
        data = {
            k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in asdict(self).items()
        }
        return json.dumps(data, sort_keys=True)


__all__ = ["RunSummary"]
