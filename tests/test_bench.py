"""`offboard bench mpc` prints JSON figures (no timing is asserted: the machine is noisy)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from offboard.cli import main


def test_bench_mpc_prints_figures_for_every_case(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "mpc", "--ticks", "20", "--backends", "daqp,qpsolvers:daqp"]) == 0
    report = json.loads(capsys.readouterr().out)
    cases = {(c["N"], c["M"]) for c in report["cases"]}
    assert cases == {(n, m) for n in (20, 30, 50, 70, 90) for m in (3, 5, 10)}
    main_case = next(c for c in report["cases"] if (c["N"], c["M"]) == (70, 5))["backends"]
    for figures in main_case.values():
        assert figures["step"]["p50_us"] > 0
        assert figures["bare_solve"]["p99_us"] >= figures["bare_solve"]["p50_us"]
    # The same QPs through qpsolvers' DAQP give the same commands as the persistent path.
    assert main_case["qpsolvers:daqp"]["max_command_difference_vs_first_rad_s"] < 1e-3
    assert report["summary_N70_M5"]["fastest_bare_backend"] in main_case


def test_bench_mpc_takes_a_flight_profile_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The flight profile has rotor states: the grid flies its 12-state MPC, the rotor-lag
    case its own estimates (a 16-state config used to stop the bench with a shape error)."""
    config = tmp_path / "flight.yaml"
    config.write_text(
        "profile: flight\nmpc: {actuator_delay_s: 0.02, motor_time_constant_s: 0.04}\n"
    )
    argv = ["bench", "mpc", "--ticks", "20", "--backends", "daqp", "--config", str(config)]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    lag = report["rotor_lag_N70_M5"]
    assert (lag["model_states"], lag["actuator_delay_s"], lag["motor_time_constant_s"]) == (
        16,
        0.02,
        0.04,
    )
    assert report["summary_N70_M5"]["step_p99_us"] > 0
