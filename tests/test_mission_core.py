"""Pure mission core: items, validation, protocol state machine, store, trajectory, executor."""

from __future__ import annotations

import math
import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from offboard.config import Config, MissionConfig
from offboard.core.mission import items as it
from offboard.core.mission.executor import CurrentChanged, ItemReached, MissionState
from offboard.core.mission.persistence import MemoryMissionStore
from offboard.core.mission.service import MissionService
from offboard.core.mission.trajectory import Leg, MotionLimits, Pose, Profile
from offboard.core.reference import Helix
from offboard.errors import MissionError
from offboard.io.mission_store import MissionStore
from offboard.mavlink.messages.enums import MAV_RESULT_NAMES
from offboard.mavlink.messages.mission import (
    AckIn,
    AckOut,
    ClearAllIn,
    CountIn,
    CountOut,
    ItemIn,
    ItemOut,
    Peer,
    ReachedOut,
    RequestIn,
    RequestListIn,
    RequestOut,
)

GCS = Peer(255, 190)
OTHER = Peer(250, 190)
SQUARE = [(5.0, 0.0), (5.0, 5.0), (0.0, 5.0), (0.0, 0.0)]


def square_items(altitude_m: float = 10.0, hold_s: float = 1.0) -> list[it.RawItem]:
    return [
        it.raw_waypoint(i, n, e, -altitude_m, hold_s=hold_s, acceptance_radius_m=0.3)
        for i, (n, e) in enumerate(SQUARE)
    ]


def service(tmp_path: Path, **mission: object) -> MissionService:
    """A service whose missions are kept in the real store, ``tmp_path / "m.json"``."""
    config = Config().replace(
        mission=replace(MissionConfig(), storage_path=str(tmp_path / "m.json"), **mission)
    )
    return MissionService(config, 0.0, MissionStore.for_config(config))


def upload(svc: MissionService, raw: list[it.RawItem], now_s: float = 0.0) -> list[object]:
    out: list[object] = list(svc.handle(CountIn(GCS, len(raw)), now_s))
    for item in raw:
        out += svc.handle(ItemIn(GCS, item), now_s)
    return out


def acks(out: list[object]) -> list[AckOut]:
    return [o for o in out if isinstance(o, AckOut)]


def hover_state(x: float = 0.0, y: float = 0.0, z: float = 10.0) -> np.ndarray:
    state = np.zeros(12)
    state[0], state[2], state[4] = x, y, z
    return state


# ---------------------------------------------------------------------------- constants
def test_our_constants_are_the_common_dialect_values() -> None:
    assert it.CMD_HELIX == mavlink2.MAV_CMD_USER_1 == 31010
    assert it.FRAME_LOCAL_NED == mavlink2.MAV_FRAME_LOCAL_NED
    assert it.FRAME_LOCAL_OFFSET_NED == mavlink2.MAV_FRAME_LOCAL_OFFSET_NED
    assert it.CMD_DO_CHANGE_SPEED == mavlink2.MAV_CMD_DO_CHANGE_SPEED
    for code, name in it.MISSION_RESULT_NAMES.items():
        assert getattr(mavlink2, name) == code
    for code, name in MAV_RESULT_NAMES.items():  # this pymavlink lacks MAV_RESULT_CANCELLED
        assert getattr(mavlink2, name, code) == code


def test_local_xy_is_metres_times_1e4() -> None:
    assert it.raw_waypoint(0, 5.0, -2.5, -10.0).x == 50000
    assert it.raw_waypoint(0, 5.0, -2.5, -10.0).y == -25000
    with pytest.raises(MissionError):
        it.local_xy(1.0e6)


# ---------------------------------------------------------------------------- validation
LIMITS = it.SpeedLimits(5.0, 2.0)


@pytest.mark.parametrize(
    ("field", "code"),
    [
        ("param1", it.MISSION_INVALID_PARAM1),
        ("param2", it.MISSION_INVALID_PARAM2),
        ("param3", it.MISSION_INVALID_PARAM3),
        ("param4", it.MISSION_INVALID_PARAM4),
        ("z", it.MISSION_INVALID_PARAM7),
    ],
)
def test_non_finite_helix_parameters_name_their_field(field: str, code: int) -> None:
    raw = replace(it.raw_helix(3, (0, 0, -10), 2, 0.2, 0.2, 10), **{field: math.inf})
    with pytest.raises(MissionError) as err:
        it.decode_item(raw, LIMITS)
    assert err.value.result == code
    assert err.value.seq == 3


def test_unsupported_command_and_frame_are_refused() -> None:
    wp = it.raw_waypoint(0, 1, 1, -10)
    with pytest.raises(MissionError) as err:
        it.decode_item(replace(wp, command=mavlink2.MAV_CMD_NAV_LOITER_UNLIM), LIMITS)
    assert err.value.result == it.MISSION_UNSUPPORTED
    with pytest.raises(MissionError) as err:
        it.decode_item(replace(wp, frame=mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT), LIMITS)
    assert err.value.result == it.MISSION_UNSUPPORTED_FRAME


def test_waypoint_decodes_hold_acceptance_and_yaw() -> None:
    item = it.decode_item(it.raw_waypoint(2, 5, 0, -10, hold_s=3, acceptance_radius_m=0.4), LIMITS)
    assert isinstance(item, it.Waypoint)
    assert item.hold_s == 3
    assert item.acceptance_radius_m == pytest.approx(0.4)
    assert item.yaw_deg is None
    assert item.position == it.PositionNED(5.0, 0.0, -10.0)


def test_change_speed_beyond_the_limit_is_refused() -> None:
    raw = it.RawItem(0, it.FRAME_MISSION, it.CMD_DO_CHANGE_SPEED, 0, 1, 1, 9.0, -1, 0, 0, 0, 0)
    with pytest.raises(MissionError) as err:
        it.decode_item(raw, LIMITS)
    assert err.value.result == it.MISSION_INVALID_PARAM2


# ---------------------------------------------------------------------------- protocol
def test_upload_requests_every_item_then_accepts_and_persists(tmp_path: Path) -> None:
    svc = service(tmp_path)
    out = upload(svc, square_items())
    requests = [o.seq for o in out if isinstance(o, RequestOut)]
    assert requests == [0, 1, 2, 3]
    (ack,) = acks(out)
    assert ack.result == it.MISSION_ACCEPTED
    assert ack.opaque_id == svc.mission.opaque_id != 0
    assert svc.mission.count == 4
    assert (tmp_path / "m.json").exists()


def test_download_returns_the_items_as_uploaded(tmp_path: Path) -> None:
    svc = service(tmp_path)
    raw = square_items()
    upload(svc, raw)
    (count,) = svc.handle(RequestListIn(GCS), 1.0)
    assert isinstance(count, CountOut)
    assert count.count == 4
    assert count.opaque_id == svc.mission.opaque_id
    got = []
    for seq in range(4):
        (item,) = svc.handle(RequestIn(GCS, seq), 1.0)
        assert isinstance(item, ItemOut)
        got.append(item.item)
    assert all(a.same_content(b) for a, b in zip(raw, got, strict=True))


@pytest.mark.parametrize(
    ("bad", "code"),
    [
        (lambda r: replace(r, param1=math.nan), it.MISSION_INVALID_PARAM1),
        (lambda r: replace(r, x=it.local_xy(500.0)), it.MISSION_INVALID_PARAM5_X),
        (lambda r: replace(r, z=-500.0), it.MISSION_INVALID_PARAM7),
        (lambda r: replace(r, command=17), it.MISSION_UNSUPPORTED),
        (lambda r: replace(r, frame=0), it.MISSION_UNSUPPORTED_FRAME),
    ],
)
def test_a_bad_item_is_refused_with_its_code_and_the_old_mission_stays(
    tmp_path: Path, bad: object, code: int
) -> None:
    svc = service(tmp_path)
    upload(svc, square_items())
    before = svc.mission
    stored = (tmp_path / "m.json").read_text()
    new = square_items(altitude_m=12.0)
    new[2] = bad(new[2])  # type: ignore[operator]
    out = upload(svc, new, 5.0)
    assert acks(out)[-1].result == code
    assert svc.mission is before
    assert (tmp_path / "m.json").read_text() == stored


def test_too_many_items_is_no_space(tmp_path: Path) -> None:
    svc = service(tmp_path, max_items=3)
    (ack, _text) = svc.handle(CountIn(GCS, 4), 0.0)
    assert isinstance(ack, AckOut)
    assert ack.result == it.MISSION_NO_SPACE


def test_an_item_beyond_the_expected_one_is_out_of_sequence(tmp_path: Path) -> None:
    svc = service(tmp_path)
    raw = square_items()
    svc.handle(CountIn(GCS, 4), 0.0)
    svc.handle(ItemIn(GCS, raw[0]), 0.0)
    out = svc.handle(ItemIn(GCS, raw[2]), 0.0)
    assert acks(out)[0].result == it.MISSION_INVALID_SEQUENCE
    assert not svc.protocol.uploading
    assert svc.mission.count == 0


def test_a_repeated_item_is_answered_by_requesting_the_expected_one(tmp_path: Path) -> None:
    svc = service(tmp_path)
    raw = square_items()
    svc.handle(CountIn(GCS, 4), 0.0)
    svc.handle(ItemIn(GCS, raw[0]), 0.0)
    svc.handle(ItemIn(GCS, raw[1]), 0.0)
    assert svc.handle(ItemIn(GCS, raw[1]), 0.1) == [RequestOut(GCS, 2)]


def test_a_silent_peer_gets_retries_then_a_cancelled_upload(tmp_path: Path) -> None:
    svc = service(tmp_path, item_timeout_s=1.5, max_retries=2)
    svc.handle(CountIn(GCS, 4), 0.0)
    assert [o for o in svc.poll(1.4) if isinstance(o, RequestOut)] == []
    assert [o for o in svc.poll(1.5) if isinstance(o, RequestOut)] == [RequestOut(GCS, 0)]
    assert [o for o in svc.poll(3.0) if isinstance(o, RequestOut)] == [RequestOut(GCS, 0)]
    out = svc.poll(4.5)
    assert acks(out)[0].result == it.MISSION_OPERATION_CANCELLED
    assert not svc.protocol.uploading


def test_another_peer_is_denied_during_an_upload(tmp_path: Path) -> None:
    svc = service(tmp_path)
    svc.handle(CountIn(GCS, 4), 0.0)
    (ack,) = svc.handle(CountIn(OTHER, 2), 0.0)
    assert isinstance(ack, AckOut)
    assert ack.result == it.MISSION_DENIED
    assert ack.target == OTHER
    assert svc.protocol.uploading


def test_a_lost_final_ack_is_repeated(tmp_path: Path) -> None:
    svc = service(tmp_path)
    raw = square_items()
    upload(svc, raw)
    (ack,) = svc.handle(ItemIn(GCS, raw[-1]), 2.0)
    assert isinstance(ack, AckOut)
    assert ack.result == it.MISSION_ACCEPTED


def test_fence_and_rally_uploads_and_clears_are_unsupported(tmp_path: Path) -> None:
    svc = service(tmp_path)
    for kind in (mavlink2.MAV_MISSION_TYPE_FENCE, mavlink2.MAV_MISSION_TYPE_RALLY, 7):
        for message in (CountIn(GCS, 3, kind), ClearAllIn(GCS, kind)):
            (ack,) = svc.handle(message, 0.0)
            assert isinstance(ack, AckOut)
            assert ack.result == it.MISSION_UNSUPPORTED
            assert ack.mission_type == kind
    (ack,) = svc.handle(RequestListIn(GCS, 7), 0.0)  # an unknown type: nothing to download
    assert isinstance(ack, AckOut)
    assert ack.result == it.MISSION_UNSUPPORTED


def test_fence_and_rally_downloads_are_empty(tmp_path: Path) -> None:
    svc = service(tmp_path)
    upload(svc, square_items())  # a mission in force is not what a fence download returns
    for kind in (mavlink2.MAV_MISSION_TYPE_FENCE, mavlink2.MAV_MISSION_TYPE_RALLY):
        (count,) = svc.handle(RequestListIn(GCS, kind), 1.0)
        assert count == CountOut(GCS, 0, kind, 0)
        assert svc.handle(AckIn(GCS, it.MISSION_ACCEPTED, kind), 1.1) == []
    assert svc.mission.count == len(square_items())


def test_clear_and_count_zero_empty_the_mission(tmp_path: Path) -> None:
    svc = service(tmp_path)
    upload(svc, square_items())
    out = svc.handle(ClearAllIn(GCS), 1.0)
    assert acks(out)[0].result == it.MISSION_ACCEPTED
    assert svc.mission.count == 0
    upload(svc, square_items())
    out = svc.handle(CountIn(GCS, 0), 2.0)
    assert acks(out)[0].result == it.MISSION_ACCEPTED
    assert svc.mission.count == 0


def test_gcs_cancelling_an_upload_keeps_the_old_mission(tmp_path: Path) -> None:
    svc = service(tmp_path)
    upload(svc, square_items())
    before = svc.mission
    svc.handle(CountIn(GCS, 4), 1.0)
    svc.handle(AckIn(GCS, it.MISSION_OPERATION_CANCELLED), 1.1)
    assert not svc.protocol.uploading
    assert svc.mission is before


# ---------------------------------------------------------------------------- store
def test_store_round_trip_restores_an_identical_mission(tmp_path: Path) -> None:
    svc = service(tmp_path)
    raw = [*square_items(), it.raw_helix(4, (-2.0, 0.0, -10.0), 2.0, 0.2, 0.2, 31.4)]
    upload(svc, raw)
    again = service(tmp_path)
    assert again.restore_problem is None
    assert again.mission.opaque_id == svc.mission.opaque_id
    assert all(a.same_content(b) for a, b in zip(raw, again.mission.raw, strict=True))
    assert not list(tmp_path.glob(".*.tmp"))


def test_the_injected_store_is_what_the_service_keeps_and_restores() -> None:
    store = MemoryMissionStore()
    svc = MissionService(Config(), 0.0, store)
    upload(svc, square_items())
    assert store.raw == svc.mission.raw
    again = MissionService(Config(), 0.0, store)
    assert again.restore_problem is None
    assert again.mission.opaque_id == svc.mission.opaque_id
    tight = Config().replace(mission=replace(MissionConfig(), max_items=2))
    assert "no longer valid" in (MissionService(tight, 0.0, store).restore_problem or "")


def test_a_corrupt_store_is_reported_not_fatal(tmp_path: Path) -> None:
    (tmp_path / "m.json").write_text('{"version": 1, "items": [{"seq": ', encoding="utf-8")
    svc = service(tmp_path)
    assert svc.restore_problem is not None
    assert "unusable" in svc.restore_problem
    assert svc.mission.count == 0
    out = upload(svc, square_items())
    assert acks(out)[-1].result == it.MISSION_ACCEPTED


def test_an_unwritable_store_refuses_the_upload_and_keeps_the_mission(tmp_path: Path) -> None:
    config = Config().replace(
        mission=replace(MissionConfig(), storage_path=str(tmp_path / "dir" / "m.json"))
    )
    svc = MissionService(config, 0.0, MissionStore.for_config(config))
    upload(svc, square_items())
    before = svc.mission
    shutil.rmtree(tmp_path / "dir")
    (tmp_path / "dir").write_text("a file where the store's directory was", encoding="utf-8")
    out = upload(svc, square_items(altitude_m=11.0), 3.0)
    assert acks(out)[-1].result == it.MISSION_ERROR
    assert svc.mission is before


# ---------------------------------------------------------------------------- trajectory
MOTION = MotionLimits(2.0, 1.0, 0.7, 0.5, 0.5, math.radians(30.0))


def test_profile_respects_speed_and_acceleration_and_arrives() -> None:
    for distance in (0.3, 5.0, 40.0):
        profile = Profile.plan(distance, 2.0, 0.5)
        dt = 0.001
        t = np.arange(0.0, profile.duration_s + dt, dt)
        s = profile.fraction(t) * distance
        v = np.diff(s) / dt
        a = np.diff(v) / dt
        assert s[-1] == pytest.approx(distance)
        assert v.max() <= 2.0 * 1.001
        assert np.abs(a).max() <= 0.5 * 1.01
        assert abs(v[0]) < 1e-3
        assert abs(v[-1]) < 1e-3


def test_slanted_leg_keeps_vertical_speed_within_the_climb_limit() -> None:
    leg = Leg.between(0.0, Pose((0, 0, 10), 0.0), Pose((3, 0, 14), 0.0), MOTION)
    dt = 0.01
    rows = leg.sample(np.arange(0.0, leg.end_s + dt, dt))
    vz = np.diff(rows[:, 2]) / dt
    vx = np.diff(rows[:, 0]) / dt
    assert vz.max() <= MOTION.climb_speed_m_s * 1.01
    assert vx.max() <= MOTION.horizontal_speed_m_s * 1.01
    assert rows[-1, :3] == pytest.approx([3, 0, 14])


# ---------------------------------------------------------------------------- executor
def fly_perfectly(
    svc: MissionService, until_s: float, period_s: float = 0.05
) -> list[tuple[int, float]]:
    """Let the vehicle sit exactly on the reference; returns (seq, t) of every REACHED."""
    reached: list[tuple[int, float]] = []
    state = hover_state()
    t = 0.0
    while t < until_s:
        row = svc.preview(t, 70, period_s)
        assert row is not None
        state[0], state[2], state[4], state[10] = row[0, 0], row[0, 1], row[0, 2], row[0, 5]
        t += period_s
        reached += [(o.seq, t) for o in svc.update(t, state) if isinstance(o, ReachedOut)]
    return reached


def test_square_reaches_every_waypoint_in_order_with_its_hold(tmp_path: Path) -> None:
    svc = service(tmp_path)
    upload(svc, square_items(hold_s=2.0))
    outcome = svc.command(300, [0, 0], 0.0, hover_state(), GCS)
    assert outcome is not None
    assert outcome.result == 0
    reached = fly_perfectly(svc, 60.0)
    assert [seq for seq, _ in reached] == [0, 1, 2, 3]
    leg = Profile.plan(5.0, 2.0, 0.5).duration_s
    gaps = np.diff([0.0] + [t for _, t in reached])
    assert gaps == pytest.approx([leg + 2.0] * 4, abs=0.11)
    assert svc.executor.state == MissionState.COMPLETE


def test_preview_shows_the_next_leg_before_the_hold_ends(tmp_path: Path) -> None:
    svc = service(tmp_path)
    upload(svc, square_items(hold_s=1.0))
    svc.command(300, [0, 0], 0.0, hover_state(), GCS)
    leg = Profile.plan(5.0, 2.0, 0.5).duration_s
    fly_perfectly(svc, leg + 0.5)
    rows = svc.preview(leg + 0.5, 70, 0.05)
    assert rows is not None
    assert rows[0, :2] == pytest.approx([5.0, 0.0], abs=1e-6)
    assert rows[-1, 1] < -0.5  # heading east (model y negative) within 3.5 s


def test_helix_item_is_the_analytic_helix(tmp_path: Path) -> None:
    svc = service(tmp_path)
    upload(svc, [it.raw_helix(0, (-2.0, 0.0, -10.0), 2.0, 0.2, 0.2, 20.0)])
    svc.command(300, [0, 0], 0.0, hover_state(), GCS)
    rows = svc.preview(0.0, 200, 0.05)
    assert rows is not None
    times = 0.05 * np.arange(1, 201)
    expected = Helix(2.0, 0.2, 0.2, (-2.0, 0.0, 10.0), 0.0, 20.0).sample(times)
    assert rows[:, :3] == pytest.approx(expected[:, :3], abs=1e-9)


def test_pause_holds_and_resume_continues(tmp_path: Path) -> None:
    svc = service(tmp_path)
    upload(svc, square_items(hold_s=0.0))
    svc.command(300, [0, 0], 0.0, hover_state(), GCS)
    fly_perfectly(svc, 3.0)
    outcome = svc.command(193, [0], 3.0, hover_state(), GCS)
    assert outcome is not None
    assert outcome.result == 0
    held = svc.preview(3.0, 70, 0.05)
    assert held is not None
    assert np.ptp(held[:, 0]) == pytest.approx(0.0)
    assert svc.executor.state == MissionState.PAUSED
    outcome = svc.command(193, [1], 10.0, hover_state(), GCS)
    assert outcome is not None
    assert outcome.result == 0
    later = svc.preview(10.0, 70, 0.05)
    assert later is not None
    assert later[-1, 0] > held[0, 0]


def test_start_without_flight_time_is_temporarily_rejected(tmp_path: Path) -> None:
    svc = service(tmp_path)
    upload(svc, square_items())
    outcome = svc.command(300, [0, 0], None, None, GCS)
    assert outcome is not None
    assert outcome.result == 1


def test_arm_is_a_request_for_the_daemon(tmp_path: Path) -> None:
    svc = service(tmp_path)
    outcome = svc.command(400, [1, 0], None, None, GCS)
    assert outcome is not None
    assert outcome.result is None
    assert outcome.action is not None
    assert outcome.action.arm
    assert outcome.action.requester == GCS


def test_set_current_jumps_and_reports(tmp_path: Path) -> None:
    svc = service(tmp_path)
    upload(svc, square_items())
    svc.command(300, [0, 0], 0.0, hover_state(), GCS)
    events = svc.executor.set_current(2, 1.0)
    assert CurrentChanged(2) in events
    assert svc.executor.current_seq == 2
    assert not any(isinstance(e, ItemReached) for e in events)


# ---------------------------------------------------------------------------- global frames
HOME = it.Home(47.397742, 8.545594, 488.0)


def global_waypoint(seq: int, north_m: float, east_m: float, z: float, frame: int) -> it.RawItem:
    lat = HOME.latitude_deg + math.degrees(north_m / it.EARTH_RADIUS_M)
    lon = HOME.longitude_deg + math.degrees(
        east_m / (it.EARTH_RADIUS_M * math.cos(math.radians(HOME.latitude_deg)))
    )
    return replace(
        it.raw_waypoint(seq, 0, 0, 0), frame=frame, x=round(lat * 1e7), y=round(lon * 1e7), z=z
    )


def test_global_frames_map_to_local_ned_about_home() -> None:
    relative = global_waypoint(0, 10.0, -5.0, 12.0, it.FRAME_GLOBAL_RELATIVE_ALT)
    item = it.decode_item(relative, LIMITS, HOME)
    assert isinstance(item, it.Waypoint)
    assert item.position.north_m == pytest.approx(10.0, abs=0.02)
    assert item.position.east_m == pytest.approx(-5.0, abs=0.02)
    assert item.position.down_m == pytest.approx(-12.0)
    amsl = global_waypoint(1, 0.0, 0.0, 498.0, it.FRAME_GLOBAL_INT)
    item = it.decode_item(amsl, LIMITS, HOME)
    assert isinstance(item, it.Waypoint)
    assert item.position.down_m == pytest.approx(-10.0)
    with pytest.raises(MissionError) as err:
        it.decode_item(relative, LIMITS)  # no home configured
    assert err.value.result == it.MISSION_UNSUPPORTED_FRAME


def test_a_global_mission_is_flown_with_a_configured_home(tmp_path: Path) -> None:
    mission = replace(
        MissionConfig(),
        home_latitude_deg=HOME.latitude_deg,
        home_longitude_deg=HOME.longitude_deg,
        home_altitude_m=HOME.altitude_m,
    )
    svc = MissionService(Config().replace(mission=mission), 0.0, MemoryMissionStore())
    raw = [
        global_waypoint(0, 5.0, 0.0, 10.0, it.FRAME_GLOBAL_RELATIVE_ALT_INT),
        global_waypoint(1, 5.0, 5.0, HOME.altitude_m + 10.0, it.FRAME_GLOBAL),
    ]
    assert acks(upload(svc, raw))[-1].result == it.MISSION_ACCEPTED
    svc.command(300, [0, 0], 0.0, hover_state(), GCS)
    assert [seq for seq, _ in fly_perfectly(svc, 30.0)] == [0, 1]
    rows = svc.preview(30.0, 1, 0.05)
    assert rows is not None
    assert rows[0, :3] == pytest.approx([5.0, -5.0, 10.0], abs=0.02)  # model frame NWU
    far = [global_waypoint(0, 0.0, 400.0, 10.0, it.FRAME_GLOBAL_RELATIVE_ALT)]
    assert acks(upload(svc, far, 40.0))[-1].result == it.MISSION_INVALID_PARAM6_Y


def test_preview_of_a_long_mission_is_cheap_per_tick(tmp_path: Path) -> None:
    """The following items are planned once per item, not every tick (p50 printed, -s)."""
    svc = service(tmp_path)
    raw = [it.raw_waypoint(i, (i % 20) * 1.0, (i // 20) * 1.0, -10.0) for i in range(200)]
    upload(svc, raw)
    state = hover_state()
    svc.command(300, [0, 0], 0.0, state, GCS)
    costs = []
    for k in range(200):
        t = 0.05 * k
        start = time.perf_counter()
        svc.update(t, state)
        rows = svc.preview(t, 70, 0.05)
        costs.append(time.perf_counter() - start)
        assert rows is not None
        state[0], state[2] = rows[0, 0], rows[0, 1]
    p50_ms = float(np.median(costs)) * 1000
    print(f"\nmission update + preview (200 items, N = 70): p50 {p50_ms:.3f} ms")
    assert p50_ms < 1.0


def test_takeoff_change_speed_and_loiter_time_shape_the_timeline(tmp_path: Path) -> None:
    svc = service(tmp_path)
    nan = math.nan
    raw = [
        it.RawItem(0, it.FRAME_LOCAL_NED, it.CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, nan, 0, 0, -10.0),
        it.RawItem(1, it.FRAME_MISSION, it.CMD_DO_CHANGE_SPEED, 0, 1, 1, 1.0, -1, 0, 0, 0, 0),
        replace(it.raw_waypoint(2, 5.0, 0.0, -10.0), command=it.CMD_NAV_LOITER_TIME, param1=3.0),
    ]
    assert acks(upload(svc, raw))[-1].result == it.MISSION_ACCEPTED
    ground = hover_state(z=0.0)
    svc.command(300, [0, 0], 0.0, ground, GCS)
    reached = fly_perfectly_from(svc, ground, 40.0)
    climb = Profile.plan(10.0, 1.0, 0.5).duration_s  # climb_speed_m_s, vertical_accel_m_s2
    leg = Profile.plan(5.0, 1.0, 0.5).duration_s  # DO_CHANGE_SPEED 1 m/s
    assert [seq for seq, _ in reached] == [0, 2]  # no REACHED for the DO item
    assert reached[0][1] == pytest.approx(climb, abs=0.11)
    assert reached[1][1] - reached[0][1] == pytest.approx(leg + 3.0, abs=0.11)


def fly_perfectly_from(
    svc: MissionService, state: np.ndarray, until_s: float, period_s: float = 0.05
) -> list[tuple[int, float]]:
    reached: list[tuple[int, float]] = []
    t = 0.0
    while t < until_s:
        row = svc.preview(t, 70, period_s)
        assert row is not None
        state[0], state[2], state[4] = row[0, 0], row[0, 1], row[0, 2]
        t += period_s
        reached += [(o.seq, t) for o in svc.update(t, state) if isinstance(o, ReachedOut)]
    return reached
