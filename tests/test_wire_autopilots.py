"""The wire conventions of real autopilots: SET_ATTITUDE_TARGET, the parameter protocol,
PX4 and ArduPilot mode numbers."""

from __future__ import annotations

import math
import struct

import pytest

from offboard.errors import MessageError
from offboard.mavlink.ardupilot_modes import CopterMode, copter_mode_name
from offboard.mavlink.codec import Encoder, decode_datagram, new_mavlink
from offboard.mavlink.messages import AttitudeTarget, BadFrame, ParamValue, Peer
from offboard.mavlink.messages.param import (
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
)
from offboard.mavlink.params import decode_param_value, encode_param_value
from offboard.mavlink.px4_modes import (
    LAND_MODE,
    OFFBOARD_MODE,
    Px4MainMode,
    px4_custom_mode,
    px4_mode_name,
    px4_modes,
)

DAEMON = Peer(1, 191)
VEHICLE = Peer(1, 1)


def test_px4_custom_mode_packs_main_and_sub_as_px4_does() -> None:
    # PX4 px4_custom_mode.h: main_mode in byte 2, sub_mode in byte 3
    assert OFFBOARD_MODE == 6 << 16 == 393216
    assert LAND_MODE == (4 << 16) | (6 << 24)
    assert px4_modes(px4_custom_mode(Px4MainMode.AUTO, 3)) == (4, 3)
    assert px4_mode_name(OFFBOARD_MODE) == "offboard"
    assert px4_mode_name(LAND_MODE) == "auto.land"
    assert px4_mode_name(px4_custom_mode(42)) == "mode 42.0"


def test_copter_modes_are_arducopter_numbers() -> None:
    assert int(CopterMode.GUIDED_NOGPS) == 20
    assert int(CopterMode.GUIDED) == 4
    assert int(CopterMode.LAND) == 9
    assert copter_mode_name(20) == "guided_nogps"
    assert copter_mode_name(99) == "mode 99"


def test_px4_integers_travel_bytewise_ardupilot_integers_cast() -> None:
    wire = encode_param_value(1, MAV_PARAM_TYPE_INT32, "bytewise")
    assert wire == struct.unpack("<f", struct.pack("<i", 1))[0]  # 1.4e-45, not 1.0
    assert decode_param_value(wire, MAV_PARAM_TYPE_INT32, "bytewise") == 1.0
    assert encode_param_value(8, MAV_PARAM_TYPE_INT8, "cast") == 8.0
    assert decode_param_value(8.0, MAV_PARAM_TYPE_INT8, "cast") == 8.0
    assert decode_param_value(0.5, MAV_PARAM_TYPE_REAL32, "cast") == 0.5
    for value in (-7, 0, 1, 123456):
        for encoding in ("bytewise", "cast"):
            wire = encode_param_value(value, MAV_PARAM_TYPE_INT32, encoding)
            assert decode_param_value(wire, MAV_PARAM_TYPE_INT32, encoding) == value


@pytest.mark.parametrize(
    ("wire", "param_type"),
    [
        (math.nan, MAV_PARAM_TYPE_REAL32),
        (0.5, MAV_PARAM_TYPE_INT8),
        (300.0, MAV_PARAM_TYPE_INT8),
        (1.0, 77),
    ],
)
def test_bad_parameter_values_are_refused(wire: float, param_type: int) -> None:
    with pytest.raises(MessageError):
        decode_param_value(wire, param_type, "cast")


def test_attitude_target_round_trips_and_refuses_bad_thrust() -> None:
    encoder = Encoder(1, 191)
    value = AttitudeTarget(
        DAEMON, VEHICLE, 1234, 128, (1.0, 0.0, 0.0, 0.0), (0.5, -0.25, 0.125), 0.375
    )
    (decoded,) = decode_datagram(encoder.pack(value))
    assert decoded == value
    mav = new_mavlink(1, 191)
    for thrust in (1.5, -0.1, math.nan):
        msg = mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, thrust)
        (bad,) = decode_datagram(bytes(msg.pack(mav)))
        assert isinstance(bad, BadFrame)
        assert "thrust" in bad.reason


def test_param_value_round_trips() -> None:
    value = ParamValue(VEHICLE, "MOT_THST_HOVER", 0.25, MAV_PARAM_TYPE_REAL32, 12, 3)
    (decoded,) = decode_datagram(Encoder(1, 1).pack(value))
    assert decoded == value
