"""Real-time flights over MAVLink: emulator and daemon as processes on the wall clock.

``daemon.clock: realtime``, the emulator not in lockstep, UDP on 127.0.0.1 with ephemeral
ports (:func:`offboard_tools.sitl.fly_sitl`). The MPC section is written out in full here
(N 90, rho 10, the delay compensation on), so these flights do not move when the shipped
defaults do. The paper's tuning (N 70, rho 0.01) with the same compensation also flies the
step and the lossy helix in real time, but it sits at its +-5 deg bands and has little delay
margin: one lossy helix in six measured lost the roll loop in its first second, so the
tests fly the damped tuning. Each flight takes its flight time in wall time plus about 2 s.

Run with ``pytest -s`` to print the figures (tracking RMS, peak tilt, ladder rungs, state
age and tick jitter p99).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from offboard.config import Config
from offboard.config.schema import MPCConfig, OutputConstraint, StepConfig
from offboard_tools.sitl import SitlResult, fly_sitl

ACTUATOR_DELAY_S = 0.01
"""The compensation's actuator delay: the emulator applies a command from its next 10 ms
physics step boundary (0..10 ms after arrival), plus transport and scheduling."""


def realtime_mpc(actuator_delay_s: float = ACTUATOR_DELAY_S, **changes: Any) -> MPCConfig:
    """N 90, M 5, rho 10, the paper's output weights and +-5 deg bands, compensation on."""
    mpc = MPCConfig(
        period_s=0.05,
        prediction_horizon=90,
        control_horizon=5,
        output_weights=(1.0, 1.0, 1.0, 0.0, 0.0, 10.0),
        rate_weights=(0.0, 0.0),
        input_weights=(10.0, 10.0, 10.0, 10.0),
        output_constraints=(
            OutputConstraint("roll", -5.0, 5.0),
            OutputConstraint("pitch", -5.0, 5.0),
        ),
        prediction_model="derived",
        hover_altitude_m=10.0,
        max_shifted_ticks=4,
        move_steps=(),
        translation_increment_gain=1.0,
        actuator_delay_s=actuator_delay_s,
        motor_time_constant_s=0.0,
    )
    return dataclasses.replace(mpc, **changes)


def _report(name: str, result: SitlResult) -> dict[str, Any]:
    s, m = result.summary, result.metrics
    figures = {
        "tracking_rms_m": m.get("tracking_rms_m"),
        "max_tilt_deg": m.get("max_tilt_deg"),
        "rungs": {k[6:]: v for k, v in m.items() if k.startswith("ticks_")},
        "final_position_m": m.get("final_position_m"),
        "state_age_p50_ms": s.get("state_age_p50_ms"),
        "state_age_p99_ms": s.get("state_age_p99_ms"),
        "jitter_p99_ms": s.get("jitter_p99_ms"),
        "processing_p99_ms": s.get("processing_p99_ms"),
        "rotor_measurements_used": s.get("rotor_measurements_used"),
        "handovers": s["counters"].get("verdict_handover", 0),
    }
    print(f"\n{name}: {json.dumps(figures)}")
    return figures


def _no_handover(result: SitlResult) -> None:
    counters = result.summary["counters"]
    assert counters.get("verdict_handover", 0) == 0, (counters, result.workdir)
    assert result.metrics.get("ticks_fallback", 0) == 0, (result.metrics, result.workdir)


@pytest.mark.slow
def test_realtime_step_flies(tmp_path: Path) -> None:
    """The 10 m x step at 2 s, on the wall clock, flown by the shipped flight profile: no
    handover, tilt < 10 deg, on target."""
    base = Config()
    config = base.replace(
        reference=dataclasses.replace(
            base.reference,
            kind="steps",
            position_m=(0.0, 0.0, 10.0),
            steps=(StepConfig(2.0, "x", 10.0),),
        ),
    )
    result = fly_sitl(config, 15.0, lockstep=False, workdir=tmp_path, after_s=12.0, timeout_s=60)
    figures = _report("real-time step", result)
    _no_handover(result)
    assert figures["max_tilt_deg"] < 10.0
    final = figures["final_position_m"]
    assert abs(final[0] - 10.0) < 0.1
    assert abs(final[1]) < 0.1
    assert abs(final[2] - 10.0) < 0.1
    assert result.summary["commanded_ticks"] >= 0.95 * 15.0 / 0.05


@pytest.mark.slow
def test_realtime_helix_with_datagram_loss_and_jitter(tmp_path: Path) -> None:
    """The helix with 20 % of the vehicle's datagrams dropped and the rest delayed 0..30 ms,
    flown by the shipped flight profile with the shipped link settings (the 5 s heartbeat
    timeout is five missed 1 Hz heartbeats, the MAVLink heartbeat protocol's RF-link rule:
    at 20 % loss five in a row are lost about once in 15 minutes)."""
    base = Config()
    config = base.replace(
        reference=dataclasses.replace(base.reference, kind="helix", position_m=(0.0, 0.0, 10.0)),
    )
    faults = ("--link-loss", "0.2", "--link-jitter-ms", "30", "--link-seed", "0")
    result = fly_sitl(
        config,
        25.0,
        lockstep=False,
        emulator_args=faults,
        workdir=tmp_path,
        after_s=10.0,
        timeout_s=70,
    )
    figures = _report("real-time helix, 20 % loss, 0-30 ms jitter", result)
    _no_handover(result)
    assert figures["tracking_rms_m"] <= 0.10
    assert figures["max_tilt_deg"] < 10.0
    # the emulator's exit line: "link faults dropped D of S sent, ..."
    emulator_err = (result.workdir / "emulator.err").read_text(encoding="utf-8")
    words = emulator_err.split("link faults dropped ", 1)[1].split()
    dropped, sent = int(words[0]), int(words[2])
    assert 0.15 < dropped / sent < 0.25


@pytest.mark.slow
def test_realtime_measured_rotor_speeds_reach_the_controller(tmp_path: Path) -> None:
    """Rotor lag in the emulator and rotor states in the MPC: ESC_STATUS is requested at the
    state rate and used on (nearly) every tick; the hover holds."""
    base = Config()
    config = base.replace(mpc=realtime_mpc(motor_time_constant_s=0.03))
    result = fly_sitl(
        config,
        6.0,
        lockstep=False,
        emulator_args=("--motor-lag-s", "0.03"),
        workdir=tmp_path,
        after_s=1.0,
        timeout_s=40,
    )
    figures = _report("real-time hover, measured rotor speeds", result)
    _no_handover(result)
    commanded = result.summary["commanded_ticks"]
    assert figures["rotor_measurements_used"] >= 0.9 * commanded
    assert figures["tracking_rms_m"] < 0.05
