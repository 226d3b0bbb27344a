"""The emulated autopilot's own stabiliser: the position-hold law and its modes, pure."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offboard.config import VehicleConfig
from offboard.core.model import (
    N_STATES,
    PHI,
    PSID,
    THETA,
    XD,
    YD,
    ZD,
    VehicleParams,
    X,
    Y,
    Z,
    hover_trim,
)
from sim.plant import Plant, PlantOptions
from sim.stabiliser import Stabiliser, StabiliserGains, hold_velocity

NOMINAL = VehicleParams.from_config(VehicleConfig())
DT_S = 0.01
"""The emulator's physics step, the stabiliser's period, s."""
TARGET = (2.0, -1.0, 10.0)


def state_at(
    position: tuple[float, float, float], velocity: tuple[float, float, float]
) -> np.ndarray:
    xi = np.zeros(N_STATES)
    xi[[X, Y, Z]] = position
    xi[[XD, YD, ZD]] = velocity
    return xi


def test_hold_velocity_is_proportional_then_bounded() -> None:
    gains = StabiliserGains(position_per_s=0.5, max_speed_m_s=1.0, altitude_per_s=2.0)
    vx, vy, vz = hold_velocity(state_at((1.0, -1.2, 10.1), (0, 0, 0)), TARGET, gains)
    assert (vx, vy, vz) == pytest.approx((0.5, 0.1, -0.2))
    # far off: the horizontal demand keeps the error's direction at max_speed_m_s
    vx, vy, vz = hold_velocity(state_at((-10.0, -17.0, 0.0), (0, 0, 0)), TARGET, gains)
    assert math.hypot(vx, vy) == pytest.approx(1.0)
    assert vy / vx == pytest.approx(16.0 / 12.0)
    assert vz == gains.max_climb_m_s
    vz_down = hold_velocity(state_at((*TARGET[:2], 30.0), (0, 0, 0)), TARGET, gains)[2]
    assert vz_down == -gains.max_climb_m_s
    assert hold_velocity(state_at(TARGET, (3.0, 0, 0)), TARGET, gains) == (0.0, 0.0, 0.0)


def fly_hold(xi: np.ndarray, seconds: float, mass_scale: float = 1.0) -> list[tuple[float, ...]]:
    """Hold TARGET from ``xi`` on the nominal plant (or a heavier one); states per step."""
    true = (
        NOMINAL
        if mass_scale == 1.0
        else NOMINAL.__class__(**{**NOMINAL.__dict__, "mass_kg": NOMINAL.mass_kg * mass_scale})
    )
    plant = Plant(true, xi, PlantOptions(substeps=2))
    stabiliser = Stabiliser(NOMINAL)
    out = []
    for _ in range(round(seconds / DT_S)):
        plant.advance(stabiliser.hold(plant.state, TARGET, DT_S), DT_S)
        out.append(tuple(float(v) for v in plant.state))
    return out


@pytest.mark.parametrize(
    ("offset", "drift"),
    [
        ((1.0, 0.0, 0.0), (0.5, 0.0, 0.0)),  # drifting away
        ((1.0, 0.0, 0.0), (-0.5, 0.0, 0.0)),  # drifting towards, past the point
        ((0.0, -1.0, 0.0), (0.0, -0.5, 0.0)),
        ((0.0, 0.0, 1.0), (0.0, 0.0, 0.5)),
        ((0.0, 0.0, -1.0), (0.0, 0.0, -0.5)),
        ((0.6, 0.6, 0.5), (0.3, 0.3, 0.3)),  # 1 m off diagonally, 0.5 m/s away
    ],
)
def test_hold_converges_within_0_3_m_in_10_s_from_1_m_and_0_5_m_s(
    offset: tuple[float, float, float], drift: tuple[float, float, float]
) -> None:
    start = (TARGET[0] + offset[0], TARGET[1] + offset[1], TARGET[2] + offset[2])
    states = fly_hold(state_at(start, drift), 15.0)
    error = [math.dist((s[X], s[Y], s[Z]), TARGET) for s in states]
    assert max(error[999:]) < 0.3  # from 10 s on
    assert error[-1] < 0.05  # and still converging
    assert max(max(abs(s[PHI]), abs(s[THETA])) for s in states) <= math.radians(12)


def test_hold_keeps_altitude_on_a_heavier_vehicle() -> None:
    xi, _ = hover_trim(NOMINAL)
    xi[[X, Y]] = TARGET[:2]
    states = fly_hold(xi, 15.0, mass_scale=1.2)
    assert abs(states[-1][Z] - TARGET[2]) < 0.05  # the vertical integrator takes the weight
    assert min(s[Z] for s in states) > TARGET[2] - 1.0


def test_land_descends_at_the_set_speed_over_its_spot() -> None:
    xi = state_at((0.5, 0.0, 5.0), (0.5, 0.0, 0.0))
    plant = Plant(NOMINAL, xi, PlantOptions(substeps=2))
    stabiliser = Stabiliser(NOMINAL)
    while not plant.touchdowns and plant.time_s < 30.0:
        plant.advance(stabiliser.land(plant.state, (0.0, 0.0), 0.5, DT_S), DT_S)
        if 0.1 < plant.state[Z] < 2.0:
            assert -plant.state[ZD] == pytest.approx(0.5, abs=0.05)
    assert plant.touchdowns
    assert plant.touchdowns[0].descent_speed_m_s == pytest.approx(0.5, abs=0.05)
    assert math.hypot(plant.state[X], plant.state[Y]) < 0.2


def test_failsafe_law_levels_and_damps_velocity_and_yaw() -> None:
    xi = state_at((0.0, 0.0, 10.0), (1.0, -1.0, 0.0))
    xi[PSID] = 0.5
    plant = Plant(NOMINAL, xi, PlantOptions(substeps=2))
    stabiliser = Stabiliser(NOMINAL)
    for _ in range(800):
        plant.advance(stabiliser.command(plant.state, 0.7, DT_S), DT_S)
    s = plant.state
    assert math.hypot(s[XD], s[YD]) < 0.05
    assert -s[ZD] == pytest.approx(0.7, abs=0.02)
    assert abs(s[PSID]) < 0.01
