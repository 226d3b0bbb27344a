"""ParamReader: retries, give-up, decoding, range checks, restart."""

from __future__ import annotations

import math
import struct

from offboard.core.autopilots import ArduPilotAutopilot, ParamReadings, Px4Autopilot
from offboard.daemon.vehicle_params import RETRY_S, TRIES, ParamReader
from offboard.mavlink.messages import Peer
from offboard.mavlink.messages.param import (
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParamValue,
)

VEHICLE = Peer(1, 1)


def value(name: str, wire: float, kind: int = MAV_PARAM_TYPE_REAL32) -> ParamValue:
    return ParamValue(VEHICLE, name, wire, kind, 4, 0)


def px4_reader() -> ParamReader:
    a = Px4Autopilot()
    reader = ParamReader(a.parameters, a.param_encoding)
    reader.restart(0.0)
    return reader


def test_requests_are_retried_then_given_up() -> None:
    reader = px4_reader()
    assert reader.due(0.0) == ["MPC_THR_HOVER", "COM_OF_LOSS_T"]
    assert reader.due(0.1) == []  # not before RETRY_S
    assert reader.on_value(value("COM_OF_LOSS_T", 1.0))
    assert reader.due(RETRY_S) == ["MPC_THR_HOVER"]
    now = RETRY_S
    for _ in range(TRIES - 2):
        now += RETRY_S
        assert reader.due(now) == ["MPC_THR_HOVER"]
    assert reader.requests == TRIES + 1
    assert reader.due(now + RETRY_S) == []  # out of tries: given up
    assert reader.settled
    readings = reader.take_changes()
    assert readings == ParamReadings(
        values={"COM_OF_LOSS_T": 1.0}, unavailable=frozenset({"MPC_THR_HOVER"})
    )
    assert reader.take_changes() is None
    # a late answer still counts
    reader.on_value(value("MPC_THR_HOVER", 0.4))
    late = reader.take_changes()
    assert late is not None
    assert late.values["MPC_THR_HOVER"] == 0.4
    assert not late.unavailable


def test_values_are_decoded_with_the_adapters_encoding_and_range_checked() -> None:
    a = ArduPilotAutopilot()
    reader = ParamReader(a.parameters, a.param_encoding)
    reader.restart(0.0)
    reader.on_value(value("ATC_ANGLE_BOOST", 1.0, MAV_PARAM_TYPE_INT8))  # cast
    reader.on_value(value("GUID_OPTIONS", 8.0, MAV_PARAM_TYPE_INT32))
    reader.on_value(value("MOT_THST_HOVER", 1.5))  # outside 0.01..0.99: refused
    reader.on_value(value("GUID_TIMEOUT", math.nan))  # not finite: refused
    reader.on_value(value("SOMETHING_ELSE", 3.0))  # not ours: ignored
    r = reader.readings
    assert r.values == {"ATC_ANGLE_BOOST": 1.0, "GUID_OPTIONS": 8.0}
    assert r.refused["MOT_THST_HOVER"] == 1.5
    assert math.isnan(r.refused["GUID_TIMEOUT"])
    # PX4 encodes integers bytewise: an INT32 of 8 is a tiny float on the wire
    p = ParamReader(a.parameters, "bytewise")
    wire = struct.unpack("<f", struct.pack("<i", 8))[0]
    p.on_value(value("GUID_OPTIONS", wire, MAV_PARAM_TYPE_INT32))
    assert p.readings.values == {"GUID_OPTIONS": 8.0}


def test_a_restart_reads_everything_again() -> None:
    reader = px4_reader()
    reader.due(0.0)
    reader.on_value(value("MPC_THR_HOVER", 0.5))
    reader.restart(10.0)
    assert reader.readings == ParamReadings()
    assert reader.due(10.0) == ["MPC_THR_HOVER", "COM_OF_LOSS_T"]
