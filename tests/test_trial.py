"""A controller's trial before it may fly (offboard.core.control.trial)."""

from __future__ import annotations

import dataclasses
import time

from offboard.config import Config, profile_config
from offboard.core.control.flight import make_flight_controller
from offboard.core.control.trial import trial
from offboard.core.model import VehicleParams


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
