"""The ground side's telemetry record and status report (pure: times are arguments)."""

from __future__ import annotations

import json
import math

import pytest

from offboard.core.control.base import ControlStatus
from offboard.core.frames import AttitudeFRD
from offboard.core.session.modes import SESSION_MODE_NUMBERS
from offboard.daemon.loop import STATUS_CODES
from offboard.mavlink.messages import DebugVect, Heartbeat, NamedValueFloat, Peer, StatusText
from offboard.mavlink.messages.mission import CurrentOut, ReachedOut
from offboard.mavlink.px4_modes import LAND_MODE
from offboard.operator.telemetry import (
    NO_MISSION_TOTAL,
    MissionProgress,
    Telemetry,
    mission_state_name,
    rung_name,
    session_name,
    status_report,
    tilt_deg,
    vehicle_mode_name,
)
from tests.fake_daemon import (
    DAEMON,
    VEHICLE,
    attitude,
    daemon_heartbeat,
    position,
    vehicle_heartbeat,
)


def test_rung_names_are_the_daemons_debug_vect_codes() -> None:
    assert {rung_name(code): status for status, code in STATUS_CODES.items()} == {
        status.value: status for status in ControlStatus
    }
    assert rung_name(len(ControlStatus)) == f"rung {len(ControlStatus)}"
    assert rung_name(math.nan) == "rung nan"
    assert rung_name(0.5) == "rung 0.5"


def test_session_and_mission_state_names() -> None:
    for state, number in SESSION_MODE_NUMBERS.items():
        assert session_name(number) == state.value
    assert session_name(42) == "mode 42"
    assert mission_state_name(3) == "active"
    assert mission_state_name(2) == "not started"
    assert mission_state_name(0) == "unknown"


@pytest.mark.parametrize(
    ("roll_deg", "pitch_deg", "tilt"),
    [(0.0, 0.0, 0.0), (30.0, 0.0, 30.0), (0.0, -20.0, 20.0), (180.0, 0.0, 180.0)],
)
def test_tilt_is_the_angle_of_the_body_axis_from_the_vertical(
    roll_deg: float, pitch_deg: float, tilt: float
) -> None:
    a = AttitudeFRD(math.radians(roll_deg), math.radians(pitch_deg), 1.0, 0.0, 0.0, 0.0)
    assert tilt_deg(a) == pytest.approx(tilt)


def full_record(at_s: float) -> Telemetry:
    t = Telemetry(DAEMON, VEHICLE)
    t.record(DAEMON, daemon_heartbeat(6, armed=True), at_s)
    t.record(VEHICLE, vehicle_heartbeat(2, armed=False), at_s)
    t.record(VEHICLE, position(3.0, -4.0, -8.0), at_s)
    t.record(VEHICLE, attitude(0.0, 0.0, -math.pi / 2), at_s)
    t.record(DAEMON, DebugVect("mpc", 0, 0.02, 0.0, 3.0), at_s)
    t.record(DAEMON, CurrentOut(1, 3, 3, 1, 0), at_s)
    t.record(DAEMON, NamedValueFloat(0, "wp_dist", 2.0), at_s)
    t.record(DAEMON, NamedValueFloat(0, "wp_eta", 1.0), at_s)
    t.record(VEHICLE, StatusText(2, "motor 3 hot"), at_s)
    return t


def test_the_report_names_every_number_and_marks_streams_stale_by_their_bounds() -> None:
    t = full_record(10.0)
    fresh = status_report(t, 10.5, "udpout:x:1")
    assert (fresh.session, fresh.armed, fresh.vehicle_mode, fresh.vehicle_armed) == (
        "mission", True, "failsafe_land", False,
    )  # fmt: skip
    assert fresh.rung == "fallback"
    assert fresh.heading_deg == pytest.approx(270.0)
    assert fresh.mission == MissionProgress(1, 3, "active", 2.0, 1.0)
    assert fresh.last_text is not None
    assert fresh.last_text.describe() == "vehicle: [CRITICAL] motor 3 hot"
    assert fresh.stale == frozenset()
    later = status_report(t, 12.0, "udpout:x:1")  # 2 s: the 50 Hz state is stale
    assert later.stale == {"position", "attitude"}
    assert later.mission is not None
    assert later.mission.distance_m == 2.0
    old = status_report(t, 14.0, "udpout:x:1")  # 4 s: everything is, the distance is dropped
    assert old.stale == {"daemon", "vehicle", "controller", "position", "attitude", "mission"}
    assert old.mission == MissionProgress(1, 3, "active", None, None)
    assert old.ages_s["daemon"] == pytest.approx(4.0)
    t.record(DAEMON, CurrentOut(1, 3, 4, 1, 0), 10.6)  # PAUSED
    paused = status_report(t, 10.7, "udpout:x:1")
    assert paused.mission == MissionProgress(1, 3, "paused", None, None)


def test_values_from_other_components_are_ignored() -> None:
    t = Telemetry(DAEMON, VEHICLE)
    t.record(Peer(2, 1), position(1.0, 1.0, 1.0), 0.0)  # another vehicle
    t.record(DAEMON, position(1.0, 1.0, 1.0), 0.0)  # not relayed from the vehicle
    t.record(Peer(2, 1), CurrentOut(0, 1, 3, 1, 0), 0.0)  # another vehicle's mission
    t.record(DAEMON, DebugVect("other", 0, 1.0, 1.0, 1.0), 0.0)
    t.record(DAEMON, ReachedOut(4), 0.0)
    assert (t.position, t.mission, t.solver) == (None, None, None)
    assert t.reached == [4]
    report = status_report(t, 0.0, "u")
    assert not report.daemon_heard
    assert report.as_json()["position_ned_m"] is None


def test_the_mission_stream_is_the_daemons_from_either_of_its_components() -> None:
    # The daemon sends MISSION_CURRENT / MISSION_ITEM_REACHED as the autopilot it presents
    # as (compid 1); the vehicle's own are never relayed.
    t = Telemetry(DAEMON, VEHICLE)
    t.record(VEHICLE, CurrentOut(2, 5, 3, 1, 0), 1.0)
    t.record(VEHICLE, ReachedOut(1), 1.0)
    assert t.mission is not None
    assert t.mission.value.seq == 2
    assert t.reached == [1]


def test_the_json_is_strict_even_when_the_daemon_sends_nan() -> None:
    t = full_record(0.0)
    t.record(DAEMON, DebugVect("mpc", 0, math.nan, math.inf, 0.0), 0.0)
    t.record(DAEMON, NamedValueFloat(0, "wp_eta", math.nan), 0.0)
    report = status_report(t, 0.1, "u").as_json()
    json.dumps(report, allow_nan=False)
    assert (report["solve_ms"], report["slack"], report["mission"]["eta_s"]) == (None, None, None)


def test_no_negative_zero_in_the_json() -> None:
    t = Telemetry(DAEMON, VEHICLE)
    t.record(VEHICLE, position(-0.0, -0.0004, -10.0), 0.0)
    report = status_report(t, 0.0, "u").as_json()
    assert json.dumps(report["position_ned_m"]) == '{"north": 0.0, "east": 0.0, "down": -10.0}'


def test_mission_progress_lines() -> None:
    assert MissionProgress(2, 4, "active", 12.34, 4.56).describe() == (
        "item 2/4, active, 12.3 m to go, ETA 4.6 s"
    )
    assert MissionProgress(0, NO_MISSION_TOTAL, "no mission", None, None).describe() == (
        "item 0/none, no mission"
    )


def test_the_vehicle_mode_is_named_by_its_own_autopilot() -> None:
    vehicle = Peer(1, 1)
    px4 = Heartbeat(vehicle, 2, 12, 129, LAND_MODE, 4)
    ardupilot = Heartbeat(vehicle, 2, 3, 129, 20, 4)
    generic = Heartbeat(vehicle, 2, 0, 129, 3, 4)
    assert vehicle_mode_name(px4) == "auto.land"
    assert vehicle_mode_name(ardupilot) == "guided_nogps"
    assert vehicle_mode_name(generic) == "land"
