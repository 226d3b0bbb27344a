"""The daemon flies the emulated PX4 and ArduPilot, in real time, over UDP, TCP and a pty.

Each flight is two real processes (``offboard-sim serve --autopilot px4|ardupilot`` on the
wall clock, ``offboard run`` against it) joined by a real link on 127.0.0.1: UDP, TCP (the
emulator a TCP server, as ArduPilot SITL's serial0) or a pty pair at 921600 baud (the
daemon on ``serial:PATH:921600``, the emulator pacing what it sends at the baud rate). The
daemon detects the autopilot from its HEARTBEAT, reads its parameters, switches it to its
offboard mode (PX4 OFFBOARD after the setpoint stream, ArduPilot GUIDED_NOGPS), arms it and
flies SET_ATTITUDE_TARGET body rates and thrust through the personality's 400 Hz rate loop.

Targets (issue 13): the helix with RMS <= 5 cm, the 10 m step with <= 15 % overshoot, peak
tilt <= 10 deg, for both autopilots over every link: twelve flights, three at a time (each
personality's 400 Hz rate loop is Python). ``pytest -s`` prints each flight's figures.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path
from typing import Any

import pytest

from offboard.config import Config
from offboard.config.schema import StepConfig
from offboard.core.model import X
from offboard.io.flightlog import model_reference, model_state, read_flight_log
from offboard_tools.sitl import AUTOPILOT_ARGS, SitlError, SitlLink, SitlResult, fly_sitl
from sim.trials import run_parallel

AUTOPILOTS = ("px4", "ardupilot")
HELIX_S = 22.0
STEP_S = 15.0
STEP_AT_S = 2.0
STEP_M = 10.0


def _helix_config() -> Config:
    base = Config()
    return base.replace(
        reference=dataclasses.replace(base.reference, kind="helix", position_m=(0.0, 0.0, 10.0))
    )


def _step_config() -> Config:
    base = Config()
    return base.replace(
        reference=dataclasses.replace(
            base.reference,
            kind="steps",
            position_m=(0.0, 0.0, 10.0),
            steps=(StepConfig(STEP_AT_S, "x", STEP_M),),
        )
    )


def overshoot_pct(log_path: Path) -> float:
    """Overshoot of the x step, %: the largest x after the reference reached the target."""
    rows = [r for r in read_flight_log(log_path) if r["verdict"] == "command"]
    after = [r for r in rows if model_reference(r)[0] >= STEP_M - 1e-6]
    if not after:
        return math.nan
    peak_m = max(float(model_state(r)[X]) for r in after)
    return max(0.0, (peak_m - STEP_M) / STEP_M * 100.0)


@dataclasses.dataclass(frozen=True)
class Flight:
    autopilot: str
    link: SitlLink
    kind: str  # helix | step

    @property
    def name(self) -> str:
        return f"{self.autopilot}-{self.link}-{self.kind}"


FLIGHTS = tuple(
    Flight(a, link, kind)
    for a in AUTOPILOTS
    for link in ("udp", "tcp", "pty")
    for kind in ("helix", "step")
)
"""Both autopilots, every link, both manoeuvres."""
PARALLEL = 3
"""Flights at once (four rounds): four at once (eight Python processes with 400 Hz rate loops
on two cores) starved an emulator into a 158 ms old state on a slow host, before the
emulator's rate loop, mixer and plant were made 2-3x cheaper."""


def _fly(flight: Flight, root: Path) -> SitlResult | str:
    helix = flight.kind == "helix"
    try:
        return fly_sitl(
            _helix_config() if helix else _step_config(),
            HELIX_S if helix else STEP_S,
            lockstep=False,
            emulator_args=AUTOPILOT_ARGS[flight.autopilot],
            workdir=root / flight.name,
            after_s=10.0,
            timeout_s=90.0,
            link=flight.link,
        )
    except SitlError as err:
        return f"{flight.name}: {err}"


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> dict[str, SitlResult | str]:
    root = tmp_path_factory.mktemp("real-autopilots")
    results = run_parallel([functools.partial(_fly, f, root) for f in FLIGHTS], parallel=PARALLEL)
    return {f.name: r for f, r in zip(FLIGHTS, results, strict=True)}


def _figures(flight: Flight, result: SitlResult) -> dict[str, Any]:
    s, m = result.summary, result.metrics
    figures = {
        "tracking_rms_m": m.get("tracking_rms_m"),
        "max_tilt_deg": m.get("max_tilt_deg"),
        "rungs": {k[6:]: v for k, v in m.items() if k.startswith("ticks_")},
        "commanded_ticks": s.get("commanded_ticks"),
        "handovers": s["counters"].get("verdict_handover", 0),
        "state_age_p99_ms": s.get("state_age_p99_ms"),
        "processing_p99_ms": s.get("processing_p99_ms"),
    }
    if flight.kind == "step":
        figures["overshoot_pct"] = overshoot_pct(result.flight_log)
        figures["final_position_m"] = m.get("final_position_m")
    print(f"\n{flight.name}: {json.dumps(figures)}")
    return figures


@pytest.mark.slow
@pytest.mark.parametrize("flight", FLIGHTS, ids=lambda f: f.name)
def test_flies_the_targets(flight: Flight, flown: dict[str, SitlResult | str]) -> None:
    result = flown[flight.name]
    assert not isinstance(result, str), result
    figures = _figures(flight, result)
    duration_s = HELIX_S if flight.kind == "helix" else STEP_S
    assert figures["handovers"] == 0, (figures, result.workdir)
    assert figures["commanded_ticks"] >= 0.9 * duration_s / 0.05, (figures, result.workdir)
    assert figures["max_tilt_deg"] <= 10.0, (figures, result.workdir)
    if flight.kind == "helix":
        assert figures["tracking_rms_m"] <= 0.05, (figures, result.workdir)
    else:
        assert figures["overshoot_pct"] <= 15.0, (figures, result.workdir)
        final = figures["final_position_m"]
        assert abs(final[0] - STEP_M) < 0.5, (figures, result.workdir)
