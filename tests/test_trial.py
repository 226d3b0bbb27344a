"""A controller's trial before it may fly (offboard.core.control.trial)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from offboard.config import Config, profile_config
from offboard.core.control.flight import make_flight_controller
from offboard.core.control.trial import trial
from offboard.core.model import VehicleParams, hover_trim


def _trial(config: Config) -> str | None:
    controller = make_flight_controller(config, time.perf_counter)
    params = VehicleParams.from_config(config.vehicle)
    return trial(controller, params, config.mpc.period_s)


def test_the_flight_profile_the_paper_and_the_baselines_pass() -> None:
    config = Config()
    assert _trial(config) is None
    assert _trial(profile_config("paper")) is None
    assert _trial(config.replace(controller="pid")) is None
    assert _trial(config.replace(controller="backstepping")) is None


def test_an_mpc_that_cannot_fly_a_step_fails_with_the_reason() -> None:
    config = Config()
    config = config.replace(mpc=dataclasses.replace(config.mpc, prediction_horizon=1000))
    unfit = _trial(config)
    assert unfit is not None
    assert unfit.startswith("1 m step trial, tick 1: ")
    assert "fallback" in unfit


class SlowClock:
    """A clock that advances ``step_s`` per read after ``fast_reads`` reads at 1 us each."""

    def __init__(self, step_s: float, fast_reads: int = 0, slow_reads: int = 10**9) -> None:
        self.now_s = 0.0
        self.reads = 0
        self.step_s, self.fast_reads, self.slow_reads = step_s, fast_reads, slow_reads

    def __call__(self) -> float:
        self.reads += 1
        slow = self.fast_reads < self.reads <= self.fast_reads + self.slow_reads
        self.now_s += self.step_s if slow else 1e-6
        return self.now_s


def test_one_slow_solve_is_tolerated_a_controller_always_too_slow_is_not() -> None:
    config = Config()
    params = VehicleParams.from_config(config.vehicle)
    deadline_s = config.solver.deadline_s
    # every solve timed at twice the deadline: unfit
    always = make_flight_controller(config, SlowClock(2 * deadline_s))
    unfit = trial(always, params, config.mpc.period_s)
    assert unfit == "hover trial: every tick over the solver's deadline"
    # the first solve slow (the second read of the clock late), the rest fast: fit
    probe = make_flight_controller(config, SlowClock(2 * deadline_s, fast_reads=1, slow_reads=1))
    xi, u = hover_trim(params)
    probe.reset(xi, u, 0.0)
    rows = np.zeros((probe.horizon, 6))
    rows[:, 2] = xi[2]
    assert probe.step(xi, rows, 0.0, 0.0).reason.startswith("deadline overrun")
    once = make_flight_controller(config, SlowClock(2 * deadline_s, fast_reads=1, slow_reads=1))
    assert trial(once, params, config.mpc.period_s) is None
