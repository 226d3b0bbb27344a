"""frames.py: NED/FRD <-> model NWU/FLU, body rates <-> Euler-angle rates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard.core.frames import (
    AttitudeFRD,
    LocalPositionNED,
    body_rates_from_euler_rates,
    euler_rates_from_body_rates,
    mavlink_from_state,
    model_from_ned_position,
    model_yaw_from_ned,
    ned_yaw_from_model,
    state_from_mavlink,
)

finite = st.floats(-50, 50)
tilt = st.floats(-1.4, 1.4)  # away from the theta = +-90 deg singularity
rate = st.floats(-5, 5)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(finite, min_size=6, max_size=6),
    tilt,
    tilt,
    st.floats(-math.pi + 1e-6, math.pi - 1e-6),
    st.lists(rate, min_size=3, max_size=3),
)
def test_state_round_trips_through_mavlink(
    pos_vel: list[float], phi: float, theta: float, psi: float, rates: list[float]
) -> None:
    xi = np.zeros(12)
    xi[[0, 1, 2, 3, 4, 5]] = pos_vel
    xi[[6, 8, 10]] = phi, theta, psi
    xi[[7, 9, 11]] = rates
    attitude, position = mavlink_from_state(xi)
    np.testing.assert_allclose(state_from_mavlink(attitude, position), xi, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(tilt, tilt, st.lists(rate, min_size=3, max_size=3))
def test_body_and_euler_rates_are_inverse(phi: float, theta: float, rates: list[float]) -> None:
    euler = np.array(rates)
    body = body_rates_from_euler_rates(phi, theta, euler)
    np.testing.assert_allclose(euler_rates_from_body_rates(phi, theta, body), euler, atol=1e-9)


def test_signs_of_the_axis_flip() -> None:
    attitude = AttitudeFRD(
        roll_rad=0.1,
        pitch_rad=-0.2,  # nose down in NED/FRD
        yaw_rad=0.3,
        rollspeed_rad_s=0.0,
        pitchspeed_rad_s=0.0,
        yawspeed_rad_s=0.0,
    )
    position = LocalPositionNED(1.0, 2.0, -10.0, 0.5, -0.5, -1.0)
    xi = state_from_mavlink(attitude, position)
    np.testing.assert_allclose(xi[[0, 2, 4]], [1.0, -2.0, 10.0])  # NWU: 10 m up
    np.testing.assert_allclose(xi[[1, 3, 5]], [0.5, 0.5, 1.0])  # climbing at 1 m/s
    np.testing.assert_allclose(xi[[6, 8, 10]], [0.1, 0.2, -0.3])  # theta > 0 is nose down


def test_level_body_rates_equal_euler_rates_but_tilted_ones_do_not() -> None:
    pqr = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(euler_rates_from_body_rates(0.0, 0.0, pqr), pqr)
    tilted = euler_rates_from_body_rates(0.3, 0.2, pqr)
    assert np.max(np.abs(tilted - pqr)) > 0.05


def test_positions_are_their_own_inverse() -> None:
    p = np.array([3.0, -4.0, 5.0])
    np.testing.assert_allclose(model_from_ned_position(model_from_ned_position(p)), p)


@settings(max_examples=200, deadline=None)
@given(st.floats(-20.0, 20.0))
def test_yaw_round_trips_unwrapped(psi_rad: float) -> None:
    # A reference may turn more than once: the conversion keeps the turns (no wrap).
    assert model_yaw_from_ned(ned_yaw_from_model(psi_rad)) == psi_rad
    assert ned_yaw_from_model(model_yaw_from_ned(psi_rad)) == psi_rad


def test_a_heading_west_of_north_is_a_negative_ned_yaw() -> None:
    # psi > 0 turns the nose counter-clockwise seen from above (NWU z up), i.e. towards west.
    assert ned_yaw_from_model(math.radians(30.0)) == -math.radians(30.0)
    attitude, _ = mavlink_from_state(np.array([0.0] * 10 + [math.radians(30.0), 0.0]))
    assert attitude.yaw_rad == pytest.approx(ned_yaw_from_model(math.radians(30.0)), abs=1e-15)
