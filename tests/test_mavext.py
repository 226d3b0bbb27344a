"""Extension fields the dialect lacks: appended on send, read back on receive."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from offboard.mavlink.codec import read_extensions, with_extensions


def round_trip(msg: object) -> object:
    sender = mavlink2.MAVLink(None, 1, 191)
    receiver = mavlink2.MAVLink(None, 255, 190)
    frame = msg.pack(sender)  # type: ignore[attr-defined]
    parsed = receiver.parse_buffer(frame)
    assert parsed is not None
    assert len(parsed) == 1
    return parsed[0]


def test_mission_current_carries_the_plan_ids() -> None:
    mav = mavlink2.MAVLink(None, 1, 191)
    msg = with_extensions(mav.mission_current_encode(2, 4, 3, 1), mission_id=0xDEADBEEF)
    got = round_trip(msg)
    assert (got.seq, got.total, got.mission_state) == (2, 4, 3)  # type: ignore[attr-defined]
    assert read_extensions(got) == {"mission_id": 0xDEADBEEF, "fence_id": 0, "rally_points_id": 0}


def test_an_ack_without_the_extension_reads_as_zero() -> None:
    mav = mavlink2.MAVLink(None, 1, 191)
    plain = round_trip(mav.mission_ack_encode(255, 190, 0, 0))
    assert read_extensions(plain) == {"opaque_id": 0}
    extended = round_trip(with_extensions(mav.mission_ack_encode(255, 190, 0, 0), opaque_id=7))
    assert read_extensions(extended) == {"opaque_id": 7}


def test_messages_without_missing_extensions_pass_through() -> None:
    mav = mavlink2.MAVLink(None, 1, 191)
    msg = mav.mission_item_reached_encode(3)
    assert with_extensions(msg) is msg
    assert read_extensions(round_trip(msg)) == {}
