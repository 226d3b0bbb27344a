"""``offboard identify``: the timing fit recovers the plant's delay and rotor lag."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from offboard.config import Config
from offboard.config.schema import StepConfig
from offboard.core.control.flight import make_flight_controller
from offboard.core.identify import IdentificationError, identify_timing
from offboard.core.model import FloatArray, VehicleParams, hover_trim
from offboard.core.reference import Step, Steps, preview
from offboard.operator.identify import identify_log
from offboard_tools.sitl import fly_sitl
from sim.plant import Plant, default_noise, perturbed_options

PARAMS = VehicleParams.from_config(Config().vehicle)
TS = 0.05


def estimating(delay_s: float, lag_s: float) -> Config:
    """The flight profile with its estimates at the truth (what identification is for)."""
    base = Config()
    mpc = dataclasses.replace(base.mpc, actuator_delay_s=delay_s, motor_time_constant_s=lag_s)
    return base.replace(mpc=mpc)


def fly(delay_s: float, lag_s: float, noise: bool) -> tuple[FloatArray, FloatArray]:
    """States and commands of 30 s of x and y steps on the RK4 plant (flight profile)."""
    xi, u0 = hover_trim(PARAMS, 10.0)
    options = perturbed_options(
        delay_s=delay_s, motor_lag_s=lag_s, noise=default_noise(3) if noise else None
    )
    plant = Plant(PARAMS, xi, options, omega_rad_s=u0)
    controller = make_flight_controller(estimating(delay_s, lag_s), time.perf_counter)
    controller.reset(plant.state, u0, 0.0)
    reference = Steps((0.0, 0.0, 10.0), (Step(0.0, 0, 10.0), Step(15.0, 1, -5.0)))
    states, commands = [], []
    for k in range(600):
        t = k * TS
        measured = plant.measure()
        r = preview(reference, t + controller.lead_s(0.0), TS, controller.horizon)
        result = controller.step(measured, r, 0.0, t)
        states.append(measured)
        commands.append(result.u)
        plant.advance(result.u, TS)
    return np.array(states), np.array(commands)


@pytest.mark.parametrize(("delay_s", "lag_s"), [(0.0, 0.0), (0.03, 0.04), (0.06, 0.02)])
def test_a_clean_flight_gives_the_plants_timing(delay_s: float, lag_s: float) -> None:
    states, commands = fly(delay_s, lag_s, noise=False)
    estimate = identify_timing(states, commands, TS, PARAMS)
    assert estimate.delay_s == pytest.approx(delay_s, abs=0.006)
    assert estimate.motor_time_constant_s == pytest.approx(lag_s, abs=0.006)
    assert estimate.residual_fraction < 0.05
    assert estimate.gains == pytest.approx((1.0, 1.0), abs=0.1)


def test_with_sensor_noise_the_ranges_hold_the_truth() -> None:
    states, commands = fly(0.03, 0.04, noise=True)
    estimate = identify_timing(states, commands, TS, PARAMS)
    low, high = estimate.delay_range_s
    assert low - 0.0025 <= 0.03 <= high + 0.0025
    low, high = estimate.time_constant_range_s
    assert low - 0.0025 <= 0.04 <= high + 0.0025
    # Delay and lag trade against each other; their sum is what the data pins down.
    total = estimate.delay_s + estimate.motor_time_constant_s
    assert total == pytest.approx(0.07, abs=0.01)


def test_a_log_without_motion_or_too_short_is_refused() -> None:
    xi, u0 = hover_trim(PARAMS, 10.0)
    still = np.tile(xi, (100, 1))
    with pytest.raises(IdentificationError, match="no roll or pitch motion"):
        identify_timing(still, np.tile(u0, (100, 1)), TS, PARAMS)
    with pytest.raises(IdentificationError, match="at least"):
        identify_timing(still[:10], np.tile(u0, (10, 1)), TS, PARAMS)
    bad = still.copy()
    bad[5, 7] = np.nan
    with pytest.raises(IdentificationError, match="non-finite"):
        identify_timing(bad, np.tile(u0, (100, 1)), TS, PARAMS)


@pytest.mark.slow
def test_offboard_identify_reads_a_sitl_flight_log(tmp_path: Path) -> None:
    config = estimating(0.03, 0.04)
    steps = (StepConfig(at_s=1.0, output="x", value=10.0), StepConfig(15.0, "y", -5.0))
    config = config.replace(
        reference=dataclasses.replace(config.reference, kind="steps", steps=steps)
    )
    result = fly_sitl(
        config,
        30.0,
        lockstep=True,
        emulator_args=("--input-delay-s", "0.03", "--motor-lag-s", "0.04"),
        workdir=tmp_path,
    )
    proc = subprocess.run(
        [sys.executable, "-m", "offboard.cli", "identify", str(result.flight_log)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    found = json.loads(proc.stdout)
    print(f"\nidentify on a SITL log (truth 30 ms delay, 40 ms lag): {found}")
    assert found["delay_s"] == pytest.approx(0.03, abs=0.006)
    assert found["motor_time_constant_s"] == pytest.approx(0.04, abs=0.006)
    suggested = found["suggested_config"]["mpc"]
    # Lockstep: the daemon compensated no age, so the whole delay is the actuator's.
    assert found["median_state_age_s"] == 0.0
    assert suggested["actuator_delay_s"] == pytest.approx(found["delay_s"], abs=1e-4)
    assert identify_log(Path(result.flight_log), None)["ticks"] == found["ticks"]


def test_rate_changes_the_commands_do_not_explain_are_refused() -> None:
    states, commands = fly(0.03, 0.04, noise=False)
    shuffled = np.random.default_rng(1).permutation(commands)
    with pytest.raises(IdentificationError, match="explains only"):
        identify_timing(states, shuffled, TS, PARAMS)


def test_a_file_that_is_not_a_flight_log_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.csv"
    path.write_text("a,b\n1,2\n", encoding="utf-8")
    with pytest.raises(IdentificationError, match="not a flight log"):
        identify_log(path, None)
