"""The MPC's divergence watchdog: the filter, the ladder hook, rung 5, and closed loops."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import NamedTuple

import numpy as np
import pytest

from offboard.config import Config
from offboard.config.schema import SafetyConfig
from offboard.core.control.base import ControlStatus
from offboard.core.control.divergence import DivergenceWatchdog, divergence_reason
from offboard.core.control.flight import make_flight_controller
from offboard.core.control.mpc import MPC
from offboard.core.model import PHI, THETA, VehicleParams
from offboard.core.reference import Helix, Hold, Reference, preview
from offboard.core.safety import Fault, SafetyMonitor
from offboard.errors import ConfigError
from sim.experiments.scenarios import initial_state
from sim.plant import (
    NoiseOptions,
    ParamScales,
    Plant,
    default_noise,
    perturbed_options,
    true_params,
)

PERIOD_S = 0.05
UNSTABLE_DELAY_S = 0.02
"""An input delay the paper's tuning (rho = 0.01) cannot take uncompensated: lost in < 1 s."""


def paper_tuning(**safety: object) -> Config:
    """The paper's aggressive tuning, built explicitly (the shipped defaults may change), no
    delay or rotor-lag compensation; ``safety`` overrides ``divergence_*`` fields."""
    base = Config()
    mpc = dataclasses.replace(
        base.mpc,
        input_weights=(0.01,) * 4,
        output_weights=(9.5, 9.5, 3000.0, 0.0, 0.0, 10.0),
        prediction_horizon=70,
        control_horizon=5,
        actuator_delay_s=0.0,
        motor_time_constant_s=0.0,
        move_steps=(),
        translation_increment_gain=1.0,
    )
    watchdog = {"divergence_enabled": True, **safety}
    return base.replace(
        controller="mpc", mpc=mpc, safety=dataclasses.replace(base.safety, **watchdog)
    )


# ------------------------------------------------------------------ the filter


def outputs(position_m: float = 0.0, attitude_rad: float = 0.0, yaw_rad: float = 0.0) -> np.ndarray:
    return np.array([position_m, 0.0, 0.0, attitude_rad, 0.0, yaw_rad])


ZERO = outputs()


def test_filter_is_an_exponential_average_of_the_innovation_norm() -> None:
    watchdog = DivergenceWatchdog(SafetyConfig(divergence_filter_ticks=4.0))
    error = np.array([0.03, 0.04, 0.0, math.radians(0.3), math.radians(0.4), 0.0])
    for k in range(1, 6):
        verdict = watchdog.update(ZERO, error)
        expected = 1.0 - 0.75**k
        assert verdict.error_position_m == pytest.approx(0.05 * expected)
        assert verdict.error_attitude_deg == pytest.approx(0.5 * expected)
        assert not verdict.diverged


def test_white_noise_never_trips_but_a_growing_oscillation_does() -> None:
    rng = np.random.default_rng(0)
    watchdog = DivergenceWatchdog(SafetyConfig())
    # The innovation of the emulator's sensor through the incremental prediction is about
    # y(k) - 2 y(k-1) + y(k-2) of the noise: std sqrt(6) x (2 cm, 0.2 deg) per axis.
    std = np.array([0.02, 0.02, 0.02, *[math.radians(0.2)] * 3]) * math.sqrt(6.0)
    peak_deg = peak_m = 0.0
    for _ in range(20_000):
        verdict = watchdog.update(ZERO, rng.normal(0.0, 1.0, 6) * std)
        assert not verdict.diverged
        peak_deg = max(peak_deg, verdict.error_attitude_deg)
        peak_m = max(peak_m, verdict.error_position_m)
    assert peak_deg < 0.7 * watchdog.bound_attitude_deg
    assert peak_m < 0.5 * watchdog.bound_position_m

    # A roll innovation alternating in sign and growing 30 % a tick (a delay-driven
    # oscillation): it trips, and the signed mean would have hidden it.
    tripped_at = None
    for k in range(40):
        amplitude_rad = math.radians(0.1) * 1.3**k * (-1) ** k
        verdict = watchdog.update(ZERO, outputs(attitude_rad=amplitude_rad))
        if verdict.tripped:
            tripped_at = k
            break
    assert tripped_at is not None
    assert verdict.diverged
    assert verdict.reason == divergence_reason(verdict.error_position_m, verdict.error_attitude_deg)
    assert verdict.error_attitude_deg > watchdog.bound_attitude_deg
    assert watchdog.trips == 1


def test_a_position_jump_trips_on_the_position_bound() -> None:
    watchdog = DivergenceWatchdog(SafetyConfig(divergence_position_m=0.5))
    verdicts = [watchdog.update(ZERO, outputs(position_m=3.0)) for _ in range(2)]
    assert [v.tripped for v in verdicts] == [True, False]
    assert verdicts[0].error_position_m == pytest.approx(0.75)
    assert verdicts[0].error_attitude_deg == 0.0


def test_yaw_innovation_is_wrapped() -> None:
    watchdog = DivergenceWatchdog(SafetyConfig())
    verdict = watchdog.update(outputs(yaw_rad=math.pi - 0.001), outputs(yaw_rad=-math.pi + 0.001))
    assert verdict.error_attitude_deg == pytest.approx(math.degrees(0.002) / 4.0)


def test_a_trip_holds_then_releases_once_settled() -> None:
    config = SafetyConfig(divergence_hold_ticks=5, divergence_filter_ticks=1.0)
    watchdog = DivergenceWatchdog(config)
    big = outputs(attitude_rad=math.radians(10.0))
    assert watchdog.update(ZERO, big).tripped
    # Still large: held past the minimum hold.
    for _ in range(10):
        verdict = watchdog.update(ZERO, big)
        assert verdict.diverged
        assert not verdict.tripped
        assert verdict.reason.startswith("divergence ")
    # Settled (below half the bound) but the hold restarts nothing: released at once.
    half = outputs(attitude_rad=math.radians(0.4 * config.divergence_attitude_deg))
    verdict = watchdog.update(ZERO, half)
    assert not verdict.diverged
    assert verdict.reason == ""
    # A new trip is counted; a settled value released only after the minimum hold.
    assert watchdog.update(ZERO, big).tripped
    held = [watchdog.update(ZERO, half).diverged for _ in range(6)]
    assert held == [True, True, True, True, False, False]
    assert watchdog.trips == 2


def test_config_bounds_and_default_off() -> None:
    assert not SafetyConfig().divergence_enabled
    assert MPC(Config(), clock=time.perf_counter).watchdog is None
    with pytest.raises(ConfigError):
        SafetyConfig(divergence_attitude_deg=0.0)
    with pytest.raises(ConfigError):
        SafetyConfig(divergence_filter_ticks=0.5)


# ------------------------------------------------------------------ rung 5 and the GCS text


def test_safety_counts_trips_reports_them_and_hands_over_at_the_limit() -> None:
    monitor = SafetyMonitor(SafetyConfig(divergence_max_trips=2), PERIOD_S, 1.0)
    reason = divergence_reason(0.01, 5.23)
    events = monitor.record_control(1.0, ControlStatus.FALLBACK, False, reason)
    (event,) = events
    assert event.current == "fallback"
    assert event.text == "rung optimal>fallback: divergence 0.01m 5.2deg"
    assert len(event.text) <= 50
    assert monitor.divergence_trips == 1
    assert not monitor.latched
    # An LQR tick for a solver failure is not a divergence trip.
    monitor.record_control(1.05, ControlStatus.OPTIMAL, False)
    monitor.record_control(1.1, ControlStatus.FALLBACK, False, "solver failed")
    assert monitor.divergence_trips == 1
    monitor.record_control(1.15, ControlStatus.OPTIMAL, False)
    events = monitor.record_control(1.2, ControlStatus.FALLBACK, False, reason)
    assert monitor.latched == frozenset({Fault.DIVERGENCE})
    assert events[-1].current == "divergence"
    assert events[-1].reason == "2 divergence trips"
    assert monitor.counters["divergence_trips"] == 2
    assessment = monitor.assess(1.25, np.array(initial_state((0.0, 0.0, 10.0))), 1.25, 1.25)
    assert Fault.DIVERGENCE in assessment.faults
    monitor.clear_latched(2.0)
    assert monitor.divergence_trips == 0


# ------------------------------------------------------------------ the MPC hook


def test_disabled_watchdog_gives_no_verdict_and_the_same_commands() -> None:
    on = MPC(paper_tuning(), clock=time.perf_counter)
    off = MPC(paper_tuning(divergence_enabled=False), clock=time.perf_counter)
    assert off.watchdog is None
    state = np.array(initial_state((0.3, -0.2, 10.0), (2.0, -1.0, 5.0)))
    ref = preview(Hold((0.0, 0.0, 10.0), 0.0), PERIOD_S, PERIOD_S, on.horizon)
    for mpc in (on, off):
        mpc.reset(state, mpc.model.u_bar)
    for _ in range(3):
        a, b = on.step(state, ref), off.step(state, ref)
        np.testing.assert_array_equal(a.u, b.u)
    assert off.divergence is None
    assert on.divergence is not None


def test_the_one_step_prediction_is_the_mpc_own_on_squared_rotor_speeds() -> None:
    """y(k|k-1) is the MPC's one-step prediction with the input term taken on squared rotor
    speeds (thrust and torques are linear in W^2): nil innovation on a model that is linear
    in W^2, and ``predicted_outputs[0]`` to second order in the move."""
    mpc = MPC(paper_tuning(), clock=time.perf_counter)
    m = mpc.model
    xi = np.array(initial_state((0.5, 0.0, 10.2), (1.0, 0.0, 0.0)))
    mpc.reset(xi, m.u_bar)
    ref = preview(Hold((0.0, 0.0, 10.0), 0.0), PERIOD_S, PERIOD_S, mpc.horizon)
    x_prev = m.xi_bar + np.linalg.solve(m.a, xi - m.xi_bar)  # as MPC.reset reconstructs it
    u_prev = m.u_bar
    worst_rad = 0.0
    for _ in range(30):
        result = mpc.step(xi, ref)
        predicted = result.predicted_outputs
        assert predicted is not None
        squared_move = (result.u**2 - u_prev**2) / (2.0 * m.u_bar)
        xi, x_prev = xi + m.a @ (xi - x_prev) + m.b @ squared_move, xi
        u_prev = result.u
        worst_rad = max(worst_rad, float(np.abs(xi[[6, 8, 10]] - predicted[0][3:]).max()))
        np.testing.assert_allclose(xi[[0, 2, 4]], predicted[0][:3], atol=1e-3)
    assert mpc.divergence is not None
    assert mpc.divergence.error_position_m < 1e-9
    assert mpc.divergence.error_attitude_deg < 1e-7
    assert 0.0 < worst_rad < math.radians(0.5)  # the linear prediction differs, slightly


# ------------------------------------------------------------------ closed loops


class Tick(NamedTuple):
    time_s: float
    tilt_deg: float
    status: ControlStatus
    reason: str
    error_position_m: float
    error_attitude_deg: float


def fly(
    config: Config,
    reference: Reference,
    start: tuple[float, ...],
    duration_s: float,
    delay_s: float = 0.0,
    noise: NoiseOptions | None = None,
) -> list[Tick]:
    """The flight controller on the RK4 plant (true tilt recorded before each command);
    stops once the vehicle passes 85 deg."""
    nominal = VehicleParams.from_config(config.vehicle)
    hover = np.full(4, nominal.hover_speed_rad_s)
    options = dataclasses.replace(perturbed_options(delay_s=delay_s, noise=noise), ground=False)
    plant = Plant(true_params(nominal, ParamScales()), np.array(start), options, omega_rad_s=hover)
    controller = make_flight_controller(config, time.perf_counter)
    controller.reset(plant.measure(), hover, 0.0)
    mpc = controller.controller
    assert isinstance(mpc, MPC)
    ticks: list[Tick] = []
    for k in range(round(duration_s / PERIOD_S)):
        t = k * PERIOD_S
        tilt_deg = math.degrees(max(abs(plant.state[PHI]), abs(plant.state[THETA])))
        r = preview(reference, t + controller.lead_s(0.0), PERIOD_S, controller.horizon)
        result = controller.step(plant.measure(), r, 0.0, t)
        v = mpc.divergence
        ticks.append(
            Tick(
                t,
                tilt_deg,
                result.status,
                result.reason,
                v.error_position_m if v else 0.0,
                v.error_attitude_deg if v else 0.0,
            )
        )
        if tilt_deg > 85.0 or not np.all(np.isfinite(plant.state)):
            break
        plant.advance(result.u, PERIOD_S)
    return ticks


HELIX_START = initial_state((2.0, 0.0, 0.0))


def first(ticks: list[Tick], predicate: object) -> int | None:
    return next((i for i, t in enumerate(ticks) if predicate(t)), None)  # type: ignore[operator]


def test_unstable_loop_is_caught_before_the_tilt_envelope_and_the_lqr_saves_it() -> None:
    """The paper's tuning with an uncompensated 20 ms input delay: without the watchdog it
    flies optimal ticks until the tilt passes the 45 deg envelope (at 0.65 s); with it,
    the divergence is flagged 2 ticks (0.1 s) earlier, the LQR rung takes over and the tilt
    never reaches the envelope."""
    envelope_deg = Config().safety.max_tilt_deg
    blind = fly(paper_tuning(divergence_enabled=False), Helix(), HELIX_START, 3.0, UNSTABLE_DELAY_S)
    over = first(blind, lambda t: t.tilt_deg > envelope_deg)
    assert over is not None
    assert {t.status for t in blind[:over]} <= {ControlStatus.OPTIMAL, ControlStatus.RELAXED}
    assert blind[-1].tilt_deg > 85.0  # lost

    watched = fly(paper_tuning(), Helix(), HELIX_START, 5.0, UNSTABLE_DELAY_S)
    trip = first(watched, lambda t: t.status is ControlStatus.FALLBACK)
    assert trip is not None
    assert over - trip >= 2  # measured: 2 ticks (trip at 0.55 s, tilt > 45 deg seen at 0.65 s)
    # The same flight up to the trip (the watchdog only watches until then).
    assert [(t.tilt_deg, t.status) for t in watched[:trip]] == [
        (t.tilt_deg, t.status) for t in blind[:trip]
    ]
    assert watched[trip].reason.startswith("divergence ")
    assert watched[trip].error_attitude_deg > Config().safety.divergence_attitude_deg
    assert watched[trip].tilt_deg < 20.0
    assert len(watched) == 100  # not lost
    assert max(t.tilt_deg for t in watched) < envelope_deg

    # Rung 5: the daemon's SafetyMonitor sees each trip as a rung change and hands over at the
    # third (the MPC comes back once the innovation settles, and the delay diverges it again).
    monitor = SafetyMonitor(paper_tuning().safety, PERIOD_S, 1.0)
    texts = []
    for t in watched:
        events = monitor.record_control(t.time_s, t.status, False, t.reason)
        texts.extend(e.text for e in events)
        if monitor.latched:
            break
    assert monitor.latched == frozenset({Fault.DIVERGENCE})
    assert texts[0].startswith("rung optimal>fallback: divergence ")
    assert texts[-1] == "latch clear>divergence: 3 divergence trips"


@pytest.mark.parametrize(
    ("reference", "start"),
    [(Hold((0.0, 0.0, 10.0), 0.0), initial_state((0.0, 0.0, 10.0))), (Helix(), HELIX_START)],
    ids=["hover", "helix"],
)
def test_noisy_nominal_flight_never_trips(reference: Reference, start: tuple[float, ...]) -> None:
    """The emulator's sensor noise (2 cm, 0.2 deg) for 40 s: no trip, well inside the bounds
    (measured: at most 0.15 m and 1.5 deg filtered, bounds 0.5 m and 3 deg)."""
    config = paper_tuning()
    ticks = fly(config, reference, start, 40.0, noise=default_noise(seed=3))
    assert len(ticks) == 800
    assert {t.status for t in ticks} == {ControlStatus.OPTIMAL}
    safety = config.safety
    assert max(t.error_position_m for t in ticks) < 0.5 * safety.divergence_position_m
    assert max(t.error_attitude_deg for t in ticks) < 0.6 * safety.divergence_attitude_deg


def test_a_trip_while_the_lqr_already_flies_counts_and_a_hold_counts_once() -> None:
    monitor = SafetyMonitor(SafetyConfig(divergence_max_trips=3), PERIOD_S, 1.0)
    reason = divergence_reason(0.01, 5.23)
    monitor.record_control(1.0, ControlStatus.FALLBACK, False, "solver failed")
    monitor.record_control(1.05, ControlStatus.FALLBACK, False, reason)  # trip on the LQR
    assert monitor.divergence_trips == 1
    for k in range(5):  # the hold's later ticks are the same trip
        monitor.record_control(1.1 + 0.05 * k, ControlStatus.FALLBACK, False, reason)
    assert monitor.divergence_trips == 1
    monitor.record_control(1.4, ControlStatus.OPTIMAL, False)
    monitor.record_control(1.45, ControlStatus.FALLBACK, False, reason)
    assert monitor.divergence_trips == 2
