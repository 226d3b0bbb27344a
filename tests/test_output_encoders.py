"""Output encoders against hand-computed cases: a wrong sign or frame fails here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offboard.config import Config
from offboard.core.control.flight import make_flight_controller
from offboard.core.model import PHI, PHID, PSID, THETAD, VehicleParams, hover_trim
from offboard.core.output import (
    AttitudeRateEncoder,
    MotorControls,
    MotorEncoder,
    RateSetpoint,
    make_encoder,
)
from offboard.errors import ConfigError
from offboard.mavlink.motors import encode_controls

TS = 0.05
HOVER_THROTTLE = 0.42
P = VehicleParams.from_config(Config().vehicle)
M, G, B, L, D = P.mass_kg, P.gravity_m_s2, P.thrust_coefficient_n_s2, P.arm_length_m, None
W_HOVER = math.sqrt(M * G / (4 * B))  # 192.77 rad/s


def encoder(hover_throttle: float | None = HOVER_THROTTLE) -> AttitudeRateEncoder:
    return AttitudeRateEncoder(P, TS, 10.0, hover_throttle)


def at_hover() -> np.ndarray:
    return hover_trim(P, 10.0)[0]


def control(u: list[float], x: np.ndarray | None = None) -> RateSetpoint:
    out = encoder().control(np.array(u), at_hover() if x is None else x)
    assert isinstance(out, RateSetpoint)
    return out


def test_hover_gives_no_rates_and_the_hover_throttle() -> None:
    out = control([W_HOVER] * 4)
    assert out.body_rates_frd_rad_s == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert out.thrust == pytest.approx(HOVER_THROTTLE, rel=1e-12)


def test_idle_and_hover_setpoints() -> None:
    e = encoder()
    assert e.idle() == RateSetpoint((0.0, 0.0, 0.0), 0.0)
    assert e.hover() == RateSetpoint((0.0, 0.0, 0.0), HOVER_THROTTLE)
    unknown = encoder(None)
    assert unknown.idle().thrust == 0.0
    assert unknown.hover() is None
    assert unknown.control(np.full(4, W_HOVER), at_hover()) is None


def test_a_roll_differential_rolls_right_positive_in_frd() -> None:
    # Left rotor (4) faster, right (2) slower: rolls right (+x, FLU and FRD alike).
    # By hand, at rest: p(Ts) = Ts * L b (W4^2 - W2^2) / Ixx.
    delta = 5.0
    w2, w4 = W_HOVER - delta, W_HOVER + delta
    expected_p = TS * L * B * (w4**2 - w2**2) / P.ixx_kg_m2
    assert expected_p == pytest.approx(0.7711, abs=1e-4)
    out = control([W_HOVER, w2, W_HOVER, w4])
    p, q, r = out.body_rates_frd_rad_s
    assert p == pytest.approx(expected_p, rel=1e-6)
    assert q == pytest.approx(0.0, abs=1e-9)
    assert r == pytest.approx(0.0, abs=1e-9)
    # mirrored: negative
    assert control([W_HOVER, w4, W_HOVER, w2]).body_rates_frd_rad_s[0] == pytest.approx(
        -expected_p, rel=1e-6
    )


def test_a_pitch_differential_has_its_sign_flipped_to_frd() -> None:
    # Rear rotor (3) faster: nose down, theta up in FLU (about +y left) -> q_FRD < 0.
    delta = 4.0
    w1, w3 = W_HOVER - delta, W_HOVER + delta
    expected_q_flu = TS * L * B * (w3**2 - w1**2) / P.iyy_kg_m2
    out = control([w1, W_HOVER, w3, W_HOVER])
    p, q, r = out.body_rates_frd_rad_s
    assert q == pytest.approx(-expected_q_flu, rel=1e-6)
    assert q < 0.0
    assert p == pytest.approx(0.0, abs=1e-9)
    assert r == pytest.approx(0.0, abs=1e-9)


def test_a_yaw_differential_has_its_sign_flipped_to_frd() -> None:
    # Clockwise rotors (1, 3) faster: psi grows (counter-clockwise seen from above, FLU z
    # up) at Ts * d (W1^2 - W2^2 + W3^2 - W4^2) / Izz; FRD yaw rate (z down) is its negative.
    delta = 10.0
    hi, lo = W_HOVER + delta, W_HOVER - delta
    d = P.drag_coefficient_n_m_s2
    expected_r_flu = TS * d * (2 * hi**2 - 2 * lo**2) / P.izz_kg_m2
    out = control([hi, lo, hi, lo])
    p, q, r = out.body_rates_frd_rad_s
    assert r == pytest.approx(-expected_r_flu, rel=1e-6)
    assert r < 0.0
    assert (p, q) == pytest.approx((0.0, 0.0), abs=1e-9)
    # thrust of sum W^2 = 4 Wh^2 + 4 delta^2, by hand
    assert out.thrust == pytest.approx(HOVER_THROTTLE * (1 + delta**2 / W_HOVER**2), rel=1e-9)


def test_rates_come_from_the_state_one_period_ahead_with_the_kinematics() -> None:
    # Rolled 30 deg and yawing at 0.2 rad/s (Euler rate), hover speeds: the FLU body rates
    # of x(k+1) are q = sin(phi) cos(theta) psid, r = cos(phi) cos(theta) psid (theta 0).
    x = at_hover()
    x[PHI], x[PSID] = math.radians(30.0), 0.2
    out = encoder().control(np.full(4, W_HOVER), x)
    assert out is not None
    p, q, r = out.body_rates_frd_rad_s
    # phi(k+1) = phi + 0 (no roll rate); psid(k+1) = psid (no yaw torque)
    assert p == pytest.approx(0.0, abs=1e-9)
    assert q == pytest.approx(-math.sin(math.radians(30.0)) * 0.2, rel=1e-6)
    assert r == pytest.approx(-math.cos(math.radians(30.0)) * 0.2, rel=1e-6)
    # and a roll rate already there is carried: p(k+1) = phid
    x2 = at_hover()
    x2[PHID], x2[THETAD] = 0.3, -0.1
    out2 = encoder().control(np.full(4, W_HOVER), x2)
    assert out2 is not None
    assert out2.body_rates_frd_rad_s[:2] == pytest.approx((0.3, 0.1), abs=2e-3)


def test_thrust_is_clamped_to_0_1() -> None:
    assert control([0.0] * 4).thrust == 0.0
    top = control([471.0] * 4)  # 6x the hover thrust at 0.42: clamped
    assert top.thrust == 1.0
    half = control([W_HOVER / math.sqrt(2)] * 4)
    assert half.thrust == pytest.approx(HOVER_THROTTLE / 2, rel=1e-9)


def test_a_16_state_with_rotor_speeds_uses_the_rigid_body_model() -> None:
    x16 = np.concatenate([at_hover(), np.full(4, W_HOVER + 50.0)])
    delta = 5.0
    u = [W_HOVER, W_HOVER - delta, W_HOVER, W_HOVER + delta]
    assert encoder().control(np.array(u), x16) == control(u)


def test_a_non_finite_command_is_not_encoded() -> None:
    assert encoder().control(np.array([math.nan, 1.0, 1.0, 1.0]), at_hover()) is None


def test_a_hover_throttle_outside_0_1_is_refused() -> None:
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(ConfigError, match="hover_throttle"):
            encoder(bad)


def test_per_motor_modes_keep_encode_controls() -> None:
    channels, top = (3, 2, 1, 0), P.motor_max_rad_s
    u = np.array([100.0, 150.0, 200.0, 250.0])
    for mode, group in (("actuator", 0), ("motor_speed", 2)):
        e = make_encoder(mode, P, TS, 10.0, channels)
        assert isinstance(e, MotorEncoder)
        out = e.control(u, at_hover())
        assert out == MotorControls(group, tuple(encode_controls(u.tolist(), mode, channels, top)))
        assert e.idle().controls == (0.0,) * 8
        hover = e.hover().controls
        expect = W_HOVER / top[0] if mode == "actuator" else W_HOVER
        assert [hover[c] for c in channels] == pytest.approx([expect] * 4)
    with pytest.raises(ConfigError, match="output_mode"):
        MotorEncoder("attitude_rate", channels, top, [W_HOVER] * 4)


def test_the_flight_controller_exposes_the_state_it_acted_on() -> None:
    config = Config()
    fc = make_flight_controller(config, clock=lambda: 0.0)
    assert fc.carried_state is None
    x, u = hover_trim(P, config.mpc.hover_altitude_m)
    fc.reset(x, u, 0.0)
    preview = np.tile(np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0]), (fc.horizon, 1))
    fc.step(x, preview, 0.02, 0.0)
    assert fc.carried_state is not None
    assert fc.carried_state.shape[0] == fc.compensator.n_states
    assert fc.carried_state[:12] == pytest.approx(x, abs=1e-6)  # carried at hover: still hover
