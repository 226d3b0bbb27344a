"""The MPC flying the RK4 plant (Ts/10) in-process: the paper's closed-loop claims."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
import pytest

from offboard.config import Config, profile_config
from offboard.core.model import VehicleParams, hover_trim
from offboard.core.reference import Helix, Reference, Step, Steps
from sim.experiments.backend import InProcessBackend, LostPredicate
from sim.experiments.flights import FlightRecord, FlightSpec
from sim.experiments.metrics import flight_metrics
from sim.experiments.scenarios import SECTION_5_3_STEPS
from sim.plant import PlantOptions

CONFIG = profile_config("paper")
PARAMS = VehicleParams.from_config(CONFIG.vehicle)
TS = CONFIG.mpc.period_s
FIVE_DEG = math.radians(5.0)
ANGLE_TOL = math.radians(0.05)


def with_mpc(**changes: object) -> Config:
    return CONFIG.replace(mpc=dataclasses.replace(CONFIG.mpc, **changes))


def upside_down_or_grounded(state: np.ndarray, reference_row: np.ndarray) -> bool:
    """Upside down, or on the ground: the flight is lost."""
    return bool(abs(state[6]) > math.pi / 2 or abs(state[8]) > math.pi / 2 or state[4] < 0.0)


def never_lost(state: np.ndarray, reference_row: np.ndarray) -> bool:
    """The flight runs its whole duration."""
    return False


def fly(
    config: Config,
    start: np.ndarray,
    reference: Reference,
    duration_s: float,
    rms_after_s: float = 0.0,
    lost: LostPredicate = upside_down_or_grounded,
) -> FlightRecord:
    """The MPC of ``config`` flying the nominal plant (ground at z = 0) from ``start``."""
    spec = FlightSpec(
        key="test",
        label="test",
        config=config,
        initial_state=tuple(float(v) for v in start),
        reference=reference,
        duration_s=duration_s,
        plant_options=PlantOptions(),
        rms_after_s=rms_after_s,
    )
    return InProcessBackend(lost=lost).fly(spec)


def fly_from_hover(config: Config, reference: Reference, duration_s: float) -> FlightRecord:
    return fly(config, hover_trim(PARAMS, 10.0)[0], reference, duration_s)


X_STEP = Steps((0.0, 0.0, 10.0), (Step(0.0, 0, 10.0),))


def overshoot_pct(log: FlightRecord) -> float:
    return float((log.outputs[:, 0].max() - 10.0) / 10.0 * 100.0)


def settling_time_s(log: FlightRecord, band_m: float = 0.2) -> float:
    t = np.asarray(log.time_s)
    outside = np.abs(log.outputs[:, 0] - 10.0) > band_m
    return float(t[np.nonzero(outside)[0][-1] + 1]) if outside.any() else 0.0


@pytest.fixture(scope="module")
def x_step_logs() -> dict[int, FlightRecord]:
    return {n: fly_from_hover(with_mpc(prediction_horizon=n), X_STEP, 30.0) for n in (30, 70)}


def test_x_step_at_n70_settles_inside_the_band_and_the_motor_limits(
    x_step_logs: dict[int, FlightRecord],
) -> None:
    log = x_step_logs[70]
    y = log.outputs
    commands = np.asarray(log.command_rad_s)
    settle = settling_time_s(log)
    print(f"N=70: overshoot {overshoot_pct(log):.1f} %, settling (2 %) {settle:.2f} s")
    assert settle < 20.0
    assert abs(y[-1, 0] - 10.0) < 0.01
    assert np.all(np.abs(y[:, 3:5]) <= FIVE_DEG + ANGLE_TOL)
    assert np.all(commands >= PARAMS.u_min_rad_s)
    assert np.all(commands <= PARAMS.u_max_rad_s)
    assert set(log.status) == {"optimal"}


def test_shorter_prediction_horizon_overshoots_more(x_step_logs: dict[int, FlightRecord]) -> None:
    n30, n70 = overshoot_pct(x_step_logs[30]), overshoot_pct(x_step_logs[70])
    print(f"overshoot N=30 {n30:.1f} %, N=70 {n70:.1f} %")
    assert n30 > 2.0 * n70
    assert n70 < 10.0


def test_helix_is_tracked_to_a_centimetre() -> None:
    xi, _ = hover_trim(PARAMS, 0.0)
    xi[0] = 2.0  # on the helix's first point
    log = fly(CONFIG, xi, Helix(), 60.0, rms_after_s=10.0, lost=never_lost)
    rms = flight_metrics(log).tracking_rms_m
    print(f"helix RMS after 10 s: {rms * 1e3:.3f} mm")
    assert rms <= 0.01
    assert np.all(np.abs(log.outputs[:, 3:5]) <= FIVE_DEG + ANGLE_TOL)


def test_section_5_3_without_constraints_is_lost_and_with_them_converges() -> None:
    free = fly_from_hover(with_mpc(output_constraints=()), SECTION_5_3_STEPS, 70.0)
    held = fly_from_hover(CONFIG, SECTION_5_3_STEPS, 70.0)
    free_y, held_y = free.outputs, held.outputs
    lost_at = free.time_s[-1]
    print(
        f"unconstrained: lost at t = {lost_at:.2f} s, peak roll/pitch "
        f"{np.degrees(np.abs(free_y[:, 3:5]).max()):.0f} deg; constrained peak "
        f"{np.degrees(np.abs(held_y[:, 3:5]).max()):.2f} deg"
    )
    # Unconstrained: roll and pitch swing far past 5 degrees and the vehicle is lost once
    # the preview sees all three references change at once (t = 40 s).
    assert np.degrees(np.abs(free_y[:, 3:5]).max()) > 30.0
    assert 35.0 < lost_at < 45.0
    # Constrained: inside the band throughout, and back at the final target.
    assert held.time_s[-1] == pytest.approx(70.0 - TS)
    assert np.all(np.abs(held_y[:, 3:5]) <= FIVE_DEG + ANGLE_TOL)
    np.testing.assert_allclose(held_y[-1, 0:3], [0.0, 0.0, 10.0], atol=0.05)


def test_simultaneous_steps_run_relaxed_and_still_reach_the_target() -> None:
    target = Steps((0.0, 0.0, 10.0), (Step(0.0, 0, 10.0), Step(0.0, 1, 10.0), Step(0.0, 2, 20.0)))
    log = fly_from_hover(CONFIG, target, 40.0)
    counts = Counter(log.status)
    y = log.outputs
    peak_deg = float(np.degrees(np.abs(y[:, 3:5]).max()))
    print(
        f"simultaneous xyz steps: {counts['relaxed']} relaxed ticks, peak angle {peak_deg:.1f} deg"
    )
    assert counts["relaxed"] >= 1  # the hard QP did turn infeasible
    assert log.status.index("relaxed") < 20  # within a few ticks of the start
    assert log.time_s[-1] == pytest.approx(40.0 - TS)  # not lost
    np.testing.assert_allclose(y[-1, 0:3], [10.0, 10.0, 20.0], atol=0.05)
    commands = np.asarray(log.command_rad_s)
    assert np.all(commands >= PARAMS.u_min_rad_s)
    assert np.all(commands <= PARAMS.u_max_rad_s)
