"""The rotor-speed-scheduled input matrix (``mpc.schedule_input_matrix``)."""

from __future__ import annotations

import dataclasses
import time
from collections import Counter

import numpy as np
import pytest

from offboard.config import ConfigError, profile_config
from offboard.core.control.mpc import MPC
from offboard.core.model import VehicleParams, hover_trim
from sim.experiments import scenarios
from sim.experiments.backend import InProcessBackend
from sim.experiments.metrics import flight_metrics

PAPER = profile_config("paper")
SCHEDULED = PAPER.replace(mpc=dataclasses.replace(PAPER.mpc, schedule_input_matrix=True))
PARAMS = VehicleParams.from_config(PAPER.vehicle)


def test_the_scheduled_prediction_is_the_model_with_b_scaled_by_rotor_speed() -> None:
    mpc = MPC(SCHEDULED, clock=time.perf_counter)
    xi, u_bar = hover_trim(PARAMS, 10.0)
    u_prev = u_bar * np.array([1.3, 0.8, 1.1, 0.9])
    mpc.reset(xi, u_prev)
    preview = np.zeros((mpc.horizon, 6))
    preview[:, 0] = 2.0
    preview[:, 2] = 12.0
    result = mpc.step(xi, preview)
    assert result.prediction is not None
    plan = result.planned_inputs
    assert plan is not None
    # Roll the incremental model forward with B's columns scaled by u_prev / u_bar.
    model = mpc.model
    b = model.b * (u_prev / u_bar)[None, :]
    x_prev = mpc_x_prev(mpc, xi, u_prev)
    x, dx = xi.copy(), xi - x_prev
    outputs = []
    u_last = u_prev
    for k in range(mpc.horizon):
        u_k = plan[min(k, len(plan) - 1)]
        du = u_k - u_last if k < len(plan) else np.zeros(4)
        u_last = u_k
        dx = model.a @ dx + b @ du
        x = x + dx
        outputs.append(model.c @ x)
    np.testing.assert_allclose(result.predicted_outputs, np.array(outputs), atol=1e-9)


def mpc_x_prev(mpc: MPC, xi: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
    """x(k-1) as ``MPC.reset`` reconstructs it (hover model, fixed B)."""
    m = mpc.model
    deviation = xi - m.xi_bar - m.b @ (u_prev - m.u_bar)
    out: np.ndarray = m.xi_bar + np.linalg.solve(m.a, deviation)
    return out


def _fly_xyz_step(config_mpc: bool) -> tuple[Counter[str], float, float]:
    base = SCHEDULED if config_mpc else PAPER
    spec = next(s for s in scenarios.xyz_step_flights(base) if s.key.startswith("mpc"))
    record = InProcessBackend().fly(spec)
    metrics = flight_metrics(record)
    steps = np.abs(np.diff(np.asarray(record.command_rad_s), axis=0)).max()
    return Counter(record.status), max(metrics.peak_roll_deg, metrics.peak_pitch_deg), steps


@pytest.mark.slow
def test_from_the_tilted_start_scheduling_keeps_the_bands_where_the_fixed_model_cannot() -> None:
    fixed_status, fixed_peak, fixed_step = _fly_xyz_step(False)
    status, peak, step = _fly_xyz_step(True)
    print(
        f"\nxyz steps from -4/-4/10 deg, paper tuning: fixed {dict(fixed_status)}, peak "
        f"{fixed_peak:.1f} deg, largest rotor step {fixed_step:.0f} rad/s; scheduled "
        f"{dict(status)}, peak {peak:.2f} deg, largest rotor step {step:.0f} rad/s"
    )
    assert fixed_status["relaxed"] >= 1
    assert fixed_peak > 10.0
    assert status["relaxed"] == 0
    assert peak < 6.0
    assert step < 0.5 * fixed_step


def test_scheduling_needs_the_12_state_model() -> None:
    with pytest.raises(ConfigError, match="schedule_input_matrix"):
        dataclasses.replace(PAPER.mpc, schedule_input_matrix=True, motor_time_constant_s=0.03)
