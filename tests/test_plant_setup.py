"""Emulator start state from config: altitude and attitude, through frames.py."""

from __future__ import annotations

import dataclasses
import math

import pytest

from offboard.config import Config, ConfigError
from sim.config import EmulatorConfig
from sim.plant_setup import plant_setup


def test_the_papers_tilted_start_is_given_as_mavlink_attitude() -> None:
    emu = dataclasses.replace(EmulatorConfig(), initial_attitude_deg=(-4.0, 4.0, -10.0))
    xi = plant_setup(Config(), emu, 0.05).initial_state
    # Model frame (NWU/FLU): phi = roll, theta = -pitch, psi = -yaw: the paper's -4/-4/10.
    assert [math.degrees(a) for a in xi[[6, 8, 10]]] == pytest.approx([-4.0, -4.0, 10.0])
    assert xi[4] == pytest.approx(10.0)


def test_an_impossible_start_attitude_is_refused() -> None:
    with pytest.raises(ConfigError, match="initial_attitude_deg"):
        EmulatorConfig(initial_attitude_deg=(95.0, 0.0, 0.0))
