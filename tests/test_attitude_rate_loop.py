"""The attitude-rate conversion against the emulator's inner loop, in process.

The MPC's rotor speeds become SET_ATTITUDE_TARGET's body rates and thrust
(:class:`~offboard.core.output.attitude_rate.AttitudeRateEncoder`); the emulated autopilot's
400 Hz rate loop and mixer (:class:`~sim.rate_loop.RateLoop`) turn them back into rotor
speeds on the RK4 plant. If a frame or a sign of the conversion were wrong the vehicle would
not follow: the last test flips one and sees the flight lost.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from offboard.config import Config
from offboard.core.control.flight import make_flight_controller
from offboard.core.model import PHI, THETA, FloatArray, VehicleParams
from offboard.core.output import AttitudeRateEncoder, RateSetpoint
from offboard.core.reference import Helix, Reference, Step, Steps, preview
from sim.plant import Plant, PlantOptions
from sim.rate_loop import RateLoop, hover_throttle

INNER_DT_S = 0.0025
PERIOD_S = 0.05


def _fly(
    reference: Reference,
    start_m: tuple[float, float, float],
    duration_s: float,
    flip_pitch: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """(true states, reference rows) per tick of an in-process attitude-rate flight."""
    config = Config()
    nominal = VehicleParams.from_config(config.vehicle)
    state = np.zeros(12)
    state[[0, 2, 4]] = start_m
    plant = Plant(nominal, state, PlantOptions(substeps=1, ground=False))
    controller = make_flight_controller(config, time.perf_counter)
    hover = np.full(4, nominal.hover_speed_rad_s)
    controller.reset(plant.measure(), hover, 0.0)
    encoder = AttitudeRateEncoder(
        nominal, PERIOD_S, config.mpc.hover_altitude_m, hover_throttle(nominal)
    )
    inner = RateLoop(nominal)
    states, refs = [], []
    for k in range(round(duration_s / PERIOD_S)):
        t_s = k * PERIOD_S
        rows = preview(reference, t_s + controller.lead_s(0.0), PERIOD_S, controller.horizon)
        result = controller.step(plant.measure(), rows, 0.0, t_s)
        carried = controller.carried_state
        if carried is None:
            pytest.fail("no carried state after a step")
        setpoint = encoder.control(result.u, carried)
        if not isinstance(setpoint, RateSetpoint):
            pytest.fail(f"no setpoint at {t_s} s")
        p, q, r = setpoint.body_rates_frd_rad_s
        rates = np.array([p, -q if flip_pitch else q, r])
        states.append(plant.state.copy())
        refs.append(reference.sample(np.array([t_s]))[0])
        if max(abs(plant.state[PHI]), abs(plant.state[THETA])) > np.radians(60.0):
            break
        for _ in range(round(PERIOD_S / INNER_DT_S)):
            plant.advance(inner.step(plant.state, rates, setpoint.thrust, INNER_DT_S), INNER_DT_S)
    return np.array(states), np.array(refs)


def _tilt_deg(states: FloatArray) -> float:
    return float(np.degrees(np.max(np.abs(states[:, [PHI, THETA]]))))


def test_the_helix_through_the_rate_loop() -> None:
    states, refs = _fly(Helix(), (2.0, 0.0, 0.0), 30.0)
    after = slice(round(10.0 / PERIOD_S), None)
    error = states[after][:, [0, 2, 4]] - refs[after][:, 0:3]
    rms_m = float(np.sqrt(np.mean(np.sum(error**2, axis=1))))
    print(
        f"\nhelix through the rate loop: RMS {rms_m * 1000:.2f} mm, "
        f"tilt {_tilt_deg(states):.2f} deg"
    )
    assert rms_m < 0.01
    assert _tilt_deg(states) < 5.5


def test_the_step_through_the_rate_loop() -> None:
    step = Steps((0.0, 0.0, 10.0), (Step(0.0, 0, 10.0),))
    states, _ = _fly(step, (0.0, 0.0, 10.0), 20.0)
    overshoot_pct = (float(np.max(states[:, 0])) - 10.0) / 10.0 * 100.0
    print(
        f"\nstep through the rate loop: overshoot {overshoot_pct:.1f} %, "
        f"tilt {_tilt_deg(states):.2f} deg"
    )
    assert overshoot_pct < 15.0
    assert abs(float(states[-1, 0]) - 10.0) < 0.2
    assert _tilt_deg(states) < 10.0


def test_a_wrong_pitch_sign_loses_the_step() -> None:
    step = Steps((0.0, 0.0, 10.0), (Step(0.0, 0, 10.0),))
    states, _ = _fly(step, (0.0, 0.0, 10.0), 10.0, flip_pitch=True)
    print(f"\npitch sign flipped: tilt {_tilt_deg(states):.1f} deg, x {states[-1, 0]:.2f} m")
    assert _tilt_deg(states) > 45.0
