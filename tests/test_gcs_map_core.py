"""The pure pieces of the map and the modes: flat earth, the modes table, the mode requests,
the health bits."""

from __future__ import annotations

import math

import pytest

from offboard.core.control.base import ControlStatus
from offboard.core.geo import GeoPoint, global_from_local_ned
from offboard.core.mission.items import Home
from offboard.core.session.actions import Kind, Ticket
from offboard.core.session.commands import (
    BadRequestError,
    UnsupportedModeError,
    session_request,
)
from offboard.core.session.modes import (
    SESSION_MODE_NUMBERS,
    SessionState,
    session_state_from_mode,
)
from offboard.core.session.standard_modes import (
    GCS_MODES,
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_LANDED_STATE_TAKEOFF,
    MAV_LANDED_STATE_UNDEFINED,
    heartbeat_custom_mode,
    landed_state,
)
from offboard.core.sys_health import CONTROL_BITS, STATE_BITS, HealthInputs, health_bits
from offboard.mavlink.px4_modes import px4_modes

S = SessionState
TICKET = Ticket(0)
DO_SET_MODE = 176
DO_SET_STANDARD_MODE = 262
CUSTOM = 1.0
ARMED_CUSTOM = 129.0  # what MAVSDK sends while armed: CUSTOM_MODE_ENABLED | SAFETY_ARMED


# ---------------------------------------------------------------------------- flat earth
def test_a_kilometre_north_and_east_by_hand() -> None:
    # 1000 m / 6 378 137 m = 1.567855943e-4 rad = 0.008983152841 deg (north, any latitude);
    # east at 60 deg: divided by cos 60 = 0.5 -> 0.017966305682 deg; 12 m down: 488 - 12.
    origin = GeoPoint(60.0, 10.0, 488.0)
    p = global_from_local_ned(origin, 1000.0, 1000.0, 12.0)
    assert p.lat_deg == pytest.approx(60.008983152841, abs=1e-11)
    assert p.lon_deg == pytest.approx(10.017966305682, abs=1e-11)
    assert p.alt_m == pytest.approx(476.0)


def test_the_map_is_the_inverse_of_the_missions_global_frames() -> None:
    # a waypoint planned on the map at the vehicle's drawn position is where the vehicle is
    home = Home(47.397742, 8.545594, 488.0)
    origin = GeoPoint(home.latitude_deg, home.longitude_deg, home.altitude_m)
    for north, east in ((0.0, 0.0), (350.0, -1200.0), (-2500.0, 40.0)):
        p = global_from_local_ned(origin, north, east, 0.0)
        back = home.ned_from_global(p.lat_deg, p.lon_deg)
        assert back == pytest.approx((north, east), abs=1e-6)


def test_longitude_wraps_at_the_antimeridian() -> None:
    p = global_from_local_ned(GeoPoint(0.0, 179.999, 0.0), 0.0, 1000.0, 0.0)
    assert -180.0 <= p.lon_deg < -179.99


def test_no_tangent_plane_at_a_pole() -> None:
    with pytest.raises(ValueError, match="pole"):
        global_from_local_ned(GeoPoint(89.5, 0.0, 0.0), 1.0, 1.0, 0.0)


# ---------------------------------------------------------------------------- modes
@pytest.mark.parametrize("state", list(SessionState))
def test_the_heartbeat_custom_mode_keeps_the_session_number_and_carries_px4s_mode(
    state: SessionState,
) -> None:
    custom = heartbeat_custom_mode(state)
    assert session_state_from_mode(custom) is state
    assert custom & 0xFFFF == SESSION_MODE_NUMBERS[state]
    mode = GCS_MODES[state]
    assert px4_modes(custom) == (mode.px4_main, mode.px4_sub)


def test_the_flying_states_read_as_px4s_auto_modes() -> None:
    # what MAVSDK's flight_mode shows (PX4 decoding): HOLD, MISSION, TAKEOFF, LAND, READY
    assert px4_modes(heartbeat_custom_mode(S.HOLD)) == (4, 3)
    assert px4_modes(heartbeat_custom_mode(S.MISSION)) == (4, 4)
    assert px4_modes(heartbeat_custom_mode(S.TAKEOFF)) == (4, 2)
    assert px4_modes(heartbeat_custom_mode(S.LANDING)) == (4, 6)
    assert px4_modes(heartbeat_custom_mode(S.STANDBY)) == (4, 1)
    assert px4_modes(heartbeat_custom_mode(S.REFERENCE)) == (6, 0)  # offboard


def test_standard_modes_of_the_states() -> None:
    standard = {s: m.standard_mode for s, m in GCS_MODES.items() if m.standard_mode}
    assert standard == {S.HOLD: 1, S.MISSION: 6, S.LANDING: 7, S.TAKEOFF: 8}
    assert all(GCS_MODES[s].selectable for s in standard)
    assert not any(m.selectable for s, m in GCS_MODES.items() if s not in standard)


def test_landed_state_follows_the_session() -> None:
    assert landed_state(S.DISCONNECTED, None) == MAV_LANDED_STATE_UNDEFINED
    assert landed_state(S.STANDBY, 0.0) == MAV_LANDED_STATE_ON_GROUND
    assert landed_state(S.LANDED, 0.0) == MAV_LANDED_STATE_ON_GROUND
    assert landed_state(S.TAKEOFF, 0.1) == MAV_LANDED_STATE_TAKEOFF
    assert landed_state(S.HOLD, 5.0) == MAV_LANDED_STATE_IN_AIR
    assert landed_state(S.MISSION, 5.0) == MAV_LANDED_STATE_IN_AIR
    assert landed_state(S.LANDING, 1.0) == MAV_LANDED_STATE_LANDING
    # the vehicle flies itself: its height decides
    assert landed_state(S.VEHICLE_FAILSAFE, 4.0) == MAV_LANDED_STATE_IN_AIR
    assert landed_state(S.HANDOVER, 0.05) == MAV_LANDED_STATE_ON_GROUND
    assert landed_state(S.HANDOVER, None) == MAV_LANDED_STATE_UNDEFINED


# ---------------------------------------------------------------------------- requests
@pytest.mark.parametrize(
    ("mode", "kind"),
    [(1, Kind.HOLD), (7, Kind.LAND), (8, Kind.TAKEOFF), (6, Kind.MISSION_START)],
)
def test_set_standard_mode_is_a_session_request(mode: int, kind: Kind) -> None:
    request = session_request(DO_SET_STANDARD_MODE, [float(mode)], TICKET, ground=False)
    assert request is not None
    assert request.kind is kind


@pytest.mark.parametrize("mode", [0.0, 2.0, 3.0, 4.0, 5.0, 9.0, 1.5, math.nan, math.inf, -1.0])
def test_other_standard_modes_are_refused_with_the_reason(mode: float) -> None:
    with pytest.raises(UnsupportedModeError, match=r"standard mode .* not supported") as err:
        session_request(DO_SET_STANDARD_MODE, [mode], TICKET, ground=False)
    assert err.value.result == 4  # MAV_RESULT_FAILED, as the standard modes service asks


@pytest.mark.parametrize(
    ("sub", "kind"), [(3, Kind.HOLD), (6, Kind.LAND), (2, Kind.TAKEOFF), (4, Kind.MISSION_START)]
)
@pytest.mark.parametrize("base", [CUSTOM, ARMED_CUSTOM])
def test_mavsdks_px4_set_mode_is_a_session_request(base: float, sub: int, kind: Kind) -> None:
    # MAVSDK Action.hold: DO_SET_MODE(129 or 1, 4 AUTO, 3 LOITER); MissionRaw.start_mission:
    # AUTO.MISSION; on the ground
    request = session_request(DO_SET_MODE, [base, 4.0, float(sub)], TICKET, ground=True)
    assert request is not None
    assert request.kind is kind


def test_px4_auto_mission_in_the_air_is_left_to_the_mission_service() -> None:
    # it starts or resumes the mission there (a paused one resumes where it was)
    assert session_request(DO_SET_MODE, [CUSTOM, 4.0, 4.0], TICKET, ground=False) is None


@pytest.mark.parametrize(
    ("params", "reason"),
    [
        ([CUSTOM, 4.0, 5.0], "PX4 mode 4.5 not supported"),  # AUTO.RTL
        ([CUSTOM, 6.0, 0.0], "PX4 mode 6.0 not supported"),  # OFFBOARD
        ([CUSTOM, 3.0, 0.0], "PX4 mode 3.0 not supported"),  # POSCTL
        ([CUSTOM, 4.0, math.nan], "PX4 mode 4.nan not supported"),
        ([0.0, 4.0, 3.0], "without the custom mode flag"),
        ([math.nan, 4.0, 3.0], "without the custom mode flag"),
    ],
)
def test_other_set_modes_are_refused_with_the_reason(params: list[float], reason: str) -> None:
    with pytest.raises(BadRequestError, match=reason) as err:
        session_request(DO_SET_MODE, params, TICKET, ground=True)
    assert err.value.result == 2  # MAV_RESULT_DENIED


# ---------------------------------------------------------------------------- health
def _inputs(**changes: object) -> HealthInputs:
    base: dict[str, object] = {
        "session": S.HOLD,
        "armed": True,
        "state_seen": True,
        "state_fresh": True,
        "vehicle_seen": True,
        "heartbeat_fresh": True,
        "commanding": True,
        "rung": ControlStatus.OPTIMAL,
    }
    base.update(changes)
    return HealthInputs(**base)  # type: ignore[arg-type]


def test_health_bits_say_what_works() -> None:
    present, enabled, healthy = health_bits(_inputs())
    assert present & enabled & healthy & (CONTROL_BITS | STATE_BITS) == CONTROL_BITS | STATE_BITS
    _, _, stale = health_bits(_inputs(state_fresh=False))
    assert not stale & STATE_BITS
    _, _, fallback = health_bits(_inputs(rung=ControlStatus.FALLBACK))
    assert not fallback & CONTROL_BITS
    _, standby_enabled, _ = health_bits(_inputs(session=S.STANDBY, commanding=False))
    assert not standby_enabled & CONTROL_BITS
    never, _, _ = health_bits(_inputs(state_seen=False, vehicle_seen=False))
    assert not never & STATE_BITS
    _, _, lost = health_bits(_inputs(heartbeat_fresh=False))
    assert not lost & 32768  # MOTOR_OUTPUTS
    _, _, crashed = health_bits(_inputs(session=S.CRASHED, commanding=False))
    assert not crashed & 268435456  # PREARM_CHECK
