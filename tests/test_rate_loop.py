"""The emulated autopilots' inner loop (sim/rate_loop.py, sim/mixer.py), in process on the
RK4 plant at the personalities' 2.5 ms physics step."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from offboard.config import VehicleConfig
from offboard.core.model import PHI, PHID, THETA, ZD, FloatArray, VehicleParams, Z
from offboard.errors import ConfigError
from sim.mixer import mix
from sim.plant import Plant, PlantOptions
from sim.rate_loop import RateGains, RateLoop, hover_throttle, max_thrust_n, measured_body_rates_flu

NOMINAL = VehicleParams.from_config(VehicleConfig())
DT_S = 0.0025


def _fly(
    rates_frd: tuple[float, float, float] | None,
    thrust: float,
    duration_s: float,
    *,
    x0: FloatArray | None = None,
    lag_s: float = 0.0,
    params: VehicleParams = NOMINAL,
    level_gain_per_s: float = 0.0,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Times (s), FLU body rates and states of a flight at constant setpoints (or, with
    ``rates_frd`` None, rates from a proportional levelling law)."""
    state = np.zeros(12)
    state[Z] = 10.0
    if x0 is not None:
        state = x0.copy()
    plant = Plant(params, state, PlantOptions(substeps=1, motor_time_constant_s=lag_s))
    loop = RateLoop(NOMINAL)
    times, rates, states = [], [], []
    for k in range(round(duration_s / DT_S)):
        xi = plant.state
        if rates_frd is None:
            # a levelling outer loop, FRD: roll rate = -k roll, pitch rate = -k pitch (= k theta)
            setpoint = np.array([-level_gain_per_s * xi[PHI], level_gain_per_s * xi[THETA], 0.0])
        else:
            setpoint = np.array(rates_frd)
        plant.advance(loop.step(xi, setpoint, thrust, DT_S), DT_S)
        times.append((k + 1) * DT_S)
        rates.append(measured_body_rates_flu(plant.state))
        states.append(plant.state.copy())
    return np.array(times), np.array(rates), np.array(states)


def _step_figures(times: FloatArray, response: FloatArray, step: float) -> tuple[float, float]:
    """(63 % rise time in s, overshoot as a fraction) of a step response."""
    normalised = response / step
    first = int(np.argmax(normalised >= 0.632))
    return float(times[first]), float(normalised.max() - 1.0)


@pytest.mark.parametrize("step_rad_s", [0.5, 1.0, -1.0])
def test_roll_rate_step_time_constant_20_to_40_ms_overshoot_at_most_10_percent(
    step_rad_s: float,
) -> None:
    times, rates, _ = _fly((step_rad_s, 0.0, 0.0), hover_throttle(NOMINAL), 0.5)
    tau_s, overshoot = _step_figures(times, rates[:, 0], step_rad_s)
    assert 0.020 <= tau_s <= 0.040
    assert overshoot <= 0.10
    assert abs(rates[-1, 0] - step_rad_s) < 0.05 * abs(step_rad_s)
    assert np.max(np.abs(rates[:, 1:])) < 0.02 * abs(step_rad_s)  # pitch and yaw stay still


def test_pitch_rate_setpoint_is_frd_so_positive_pitches_nose_up() -> None:
    # FRD pitch rate +0.5: nose up; the model's theta is -pitch, so its FLU q is -0.5
    times, rates, states = _fly((0.0, 0.5, 0.0), hover_throttle(NOMINAL), 0.3)
    tau_s, overshoot = _step_figures(times, -rates[:, 1], 0.5)
    assert 0.020 <= tau_s <= 0.040
    assert overshoot <= 0.10
    assert states[-1, THETA] < -0.05


def test_yaw_rate_follows_more_slowly_but_follows() -> None:
    _, rates, _ = _fly((0.0, 0.0, 0.3), hover_throttle(NOMINAL), 1.5)
    assert rates[-1, 2] == pytest.approx(-0.3, abs=0.015)  # FRD +0.3 is FLU -0.3


def test_hover_throttle_holds_altitude_on_the_nominal_vehicle() -> None:
    thrust = hover_throttle(NOMINAL)
    assert thrust == pytest.approx(4.0 * 9.81 / max_thrust_n(NOMINAL))
    assert thrust == pytest.approx(0.1673, abs=1e-4)
    _, _rates, states = _fly((0.0, 0.0, 0.0), thrust, 5.0)
    assert abs(states[-1, Z] - 10.0) < 0.01
    assert abs(states[-1, ZD]) < 0.01
    assert np.max(np.abs(states[:, [PHI, THETA]])) < 1e-6


def test_mixer_inverts_the_model_allocation_when_nothing_saturates() -> None:
    thrust_n, torque = 40.0, np.array([0.3, -0.2, 0.01])
    result = mix(thrust_n, torque, NOMINAL)
    w2 = np.square(result.omega_rad_s)
    b, d, arm = 2.64e-4, 7.5e-7, 0.5
    assert b * w2.sum() == pytest.approx(thrust_n)
    assert arm * b * (w2[3] - w2[1]) == pytest.approx(0.3)
    assert arm * b * (w2[2] - w2[0]) == pytest.approx(-0.2)
    assert d * (w2[0] - w2[1] + w2[2] - w2[3]) == pytest.approx(0.01)
    assert not result.saturated


def test_mixer_keeps_roll_and_pitch_then_thrust_and_cuts_yaw_first() -> None:
    b, arm = 2.64e-4, 0.5
    full = max_thrust_n(NOMINAL)
    # full thrust and a roll torque: the collective drops so that the roll torque stays whole
    result = mix(full, np.array([2.0, 0.0, 0.0]), NOMINAL)
    w2 = np.square(result.omega_rad_s)
    assert arm * b * (w2[3] - w2[1]) == pytest.approx(2.0)
    assert result.thrust_n < full
    assert result.roll_pitch_scale == 1.0
    assert np.all(result.omega_rad_s <= NOMINAL.u_max_rad_s + 1e-9)
    # near hover a large yaw demand is cut, roll kept, thrust kept
    hover_n = 4.0 * 9.81
    result = mix(hover_n, np.array([1.0, 0.0, 5.0]), NOMINAL)
    w2 = np.square(result.omega_rad_s)
    assert result.yaw_scale < 1.0
    assert result.roll_pitch_scale == 1.0
    assert arm * b * (w2[3] - w2[1]) == pytest.approx(1.0)
    assert b * w2.sum() == pytest.approx(hover_n)
    # a roll torque beyond the motors' range is scaled down, still in its direction
    result = mix(hover_n, np.array([100.0, 50.0, 0.0]), NOMINAL)
    w2 = np.square(result.omega_rad_s)
    assert 0.0 < result.roll_pitch_scale < 1.0
    roll, pitch = arm * b * (w2[3] - w2[1]), arm * b * (w2[2] - w2[0])
    assert pitch / roll == pytest.approx(0.5)


def test_mixer_respects_an_asymmetric_motor_limit() -> None:
    weak = dataclasses.replace(
        NOMINAL, motor_max_rad_s=(471.24, 471.24, 2700 * 2 * math.pi / 60, 471.24)
    )
    result = mix(max_thrust_n(NOMINAL), np.array([0.0, 0.0, 0.0]), weak)
    assert result.omega_rad_s[2] <= weak.motor_max_rad_s[2] + 1e-9
    # the collective is limited by motor 3 so that pitch stays balanced
    w2 = np.square(result.omega_rad_s)
    assert w2[2] - w2[0] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("thrust", [1.0, 0.0, 0.5])
def test_saturated_thrust_keeps_the_vehicle_level_able(thrust: float) -> None:
    # tilted 25 deg in roll and -20 deg in pitch, rolling at 2 rad/s, at full, zero or
    # half thrust: a levelling outer loop on the inner loop brings it level within 1 s
    x0 = np.zeros(12)
    x0[Z], x0[PHI], x0[THETA], x0[PHID] = 50.0, math.radians(25), math.radians(-20), 2.0
    _, _, states = _fly(None, thrust, 1.0, x0=x0, level_gain_per_s=6.0)
    assert abs(states[-1, PHI]) < math.radians(1.0)
    assert abs(states[-1, THETA]) < math.radians(1.0)
    assert np.max(np.abs(states[:, PHI])) < math.radians(45.0)


def test_a_motor_lag_slows_the_step_but_it_stays_bounded() -> None:
    times, rates, _ = _fly((1.0, 0.0, 0.0), hover_throttle(NOMINAL), 0.5, lag_s=0.01)
    tau_s, overshoot = _step_figures(times, rates[:, 0], 1.0)
    assert tau_s <= 0.045
    assert overshoot <= 0.10


def test_gains_are_replaceable_and_checked() -> None:
    gains = RateGains().with_gain("roll", "p_per_s", 50.0)
    assert gains.roll.p_per_s == 50.0
    assert gains.pitch.p_per_s == 33.0
    with pytest.raises(ConfigError, match="axis"):
        RateGains().with_gain("heave", "p_per_s", 1.0)
    with pytest.raises(ConfigError, match="gain"):
        RateGains().with_gain("roll", "q", 1.0)
    with pytest.raises(ConfigError, match=">= 0"):
        RateGains().with_gain("roll", "p_per_s", -1.0)
