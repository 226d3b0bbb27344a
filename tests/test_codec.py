"""The one codec: every message of the vocabulary round-trips typed -> frame -> typed, and the
decoders refuse what they must (non-finite, out of range, not an enum value)."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from offboard.core.frames import AttitudeFRD, LocalPositionNED
from offboard.core.mission.items import RawItem
from offboard.errors import LinkError, MessageError
from offboard.mavlink import codec
from offboard.mavlink.messages import (
    ActuatorTarget,
    BadFrame,
    CommandAck,
    CommandInt,
    CommandLong,
    DebugVect,
    EscStatus,
    Heartbeat,
    NamedValueFloat,
    OtherMessage,
    Peer,
    StampedAttitude,
    StampedPosition,
    StatusText,
    SysStatus,
    enums,
)
from offboard.mavlink.messages.mission import (
    AckIn,
    AckOut,
    ClearAllIn,
    CountIn,
    CountOut,
    CurrentOut,
    ItemIn,
    ItemOut,
    ReachedOut,
    RequestIn,
    RequestListIn,
    RequestOut,
    SetCurrentIn,
    StatusTextOut,
)
from offboard.mavlink.messages.setpoint import AttitudeTarget

ENCODER_IDS = (1, 191)

u8 = st.integers(0, 255)
u16 = st.integers(0, 65535)
u32 = st.integers(0, 2**32 - 1)
u64 = st.integers(0, 2**64 - 1)
i32 = st.integers(-(2**31), 2**31 - 1)
f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
peers = st.builds(Peer, u8, u8)
ascii_text = st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=50)
names = st.text(st.characters(min_codepoint=33, max_codepoint=126), max_size=10)
mav_states = st.sampled_from(sorted(mavlink2.enums["MAV_STATE"]))
mav_results = st.sampled_from(sorted(mavlink2.enums["MAV_RESULT"]))
params7 = st.tuples(f32, f32, f32, f32, f32, f32, f32)


def bounded(limit: float) -> st.SearchStrategy[float]:
    return st.floats(-limit, limit, width=32)


attitudes = st.builds(
    StampedAttitude,
    u32,
    st.builds(
        AttitudeFRD,
        bounded(3.125),
        bounded(1.5),
        bounded(3.125),
        bounded(100.0),
        bounded(100.0),
        bounded(100.0),
    ),
)
positions = st.builds(
    StampedPosition,
    u32,
    st.builds(
        LocalPositionNED,
        bounded(1e6),
        bounded(1e6),
        bounded(1e6),
        bounded(1e3),
        bounded(1e3),
        bounded(1e3),
    ),
)


def raw_items(local_small: bool = False) -> st.SearchStrategy[RawItem]:
    """MISSION_ITEM_INT fields; ``local_small``: what a float MISSION_ITEM carries exactly."""
    frames = st.sampled_from([1, 7]) if local_small else u8
    xy = st.integers(-(10**6), 10**6) if local_small else i32
    return st.builds(RawItem, u16, frames, u16, u8, u8, f32, f32, f32, f32, xy, xy, f32, u8)


MESSAGES: list[st.SearchStrategy[Any]] = [
    st.builds(Heartbeat, peers, u8, u8, u8, u32, mav_states),
    st.builds(CommandLong, peers, peers, u16, params7, u8),
    st.builds(CommandInt, peers, peers, u16, u8, st.tuples(f32, f32, f32, f32), i32, i32, f32),
    st.builds(CommandAck, peers, peers, u16, mav_results),
    st.builds(ActuatorTarget, peers, peers, u64, u8, st.tuples(*([f32] * 8))),
    attitudes,
    positions,
    st.builds(SysStatus, u16, u16, u16, u16, u16),
    st.builds(StatusText, st.integers(0, 7), ascii_text),
    st.builds(DebugVect, names, u64, f32, f32, f32),
    st.builds(NamedValueFloat, u32, names, f32),
    st.builds(CountIn, peers, u16, u8, peers),
    st.builds(ItemIn, peers, raw_items(), st.just(True), peers),
    st.builds(ItemIn, peers, raw_items(local_small=True), st.just(False), peers),
    st.builds(RequestIn, peers, u16, u8, st.booleans(), peers),
    st.builds(RequestListIn, peers, u8, peers),
    st.builds(AckIn, peers, u8, u8, peers),
    st.builds(ClearAllIn, peers, u8, peers),
    st.builds(SetCurrentIn, peers, u16, peers),
]
"""What a vehicle or the daemon receives (decoded by ``decode_message``)."""

REPLIES: list[st.SearchStrategy[Any]] = [
    st.builds(CountOut, peers, u16, u8, u32),
    st.builds(RequestOut, peers, u16, u8),
    st.builds(ItemOut, peers, raw_items(), st.just(True)),
    st.builds(ItemOut, peers, raw_items(local_small=True), st.just(False)),
    st.builds(AckOut, peers, u8, u8, u32),
    st.builds(CurrentOut, u16, u16, u8, u8, u32),
    st.builds(ReachedOut, u16),
    st.builds(StatusTextOut, st.integers(0, 7), ascii_text),
]
"""What a ground station receives from the daemon (decoded by ``decode_mission_reply``)."""


def parse_one(frame: bytes) -> Any:
    """The frame parsed by a plain pymavlink parser: exactly one message, CRC checked."""
    parsed = mavlink2.MAVLink(None).parse_buffer(frame)
    assert parsed is not None
    assert len(parsed) == 1
    assert not isinstance(parsed[0], mavlink2.MAVLink_bad_data)
    return parsed[0]


@settings(max_examples=60, deadline=None)
@given(st.one_of(MESSAGES))
def test_every_message_round_trips_through_pymavlink(value: Any) -> None:
    frame = codec.Encoder(*ENCODER_IDS).pack(value)
    assert frame[0] == mavlink2.PROTOCOL_MARKER_V2
    msg = parse_one(frame)
    assert codec.decode_message(msg) == value
    assert codec.decode_datagram(frame) == [value]


@settings(max_examples=60, deadline=None)
@given(st.one_of(REPLIES))
def test_every_mission_reply_round_trips_through_pymavlink(value: Any) -> None:
    msg = parse_one(codec.Encoder(*ENCODER_IDS).pack(value))
    assert codec.decode_mission_reply(msg) == value


@settings(max_examples=40, deadline=None)
@given(st.builds(EscStatus, u64, st.tuples(i32, i32, i32, i32)))
def test_esc_status_round_trips_through_its_hand_built_frame(value: EscStatus) -> None:
    frame = codec.Encoder(*ENCODER_IDS).pack(value)
    assert (frame[5], frame[6]) == ENCODER_IDS  # the header's sender
    msg = parse_one(frame)
    assert isinstance(msg, mavlink2.MAVLink_unknown)
    assert codec.decode_esc_status(bytes(msg.get_msgbuf())) == value


def test_the_header_carries_the_source_or_the_named_sender_or_our_ids() -> None:
    encoder = codec.Encoder(*ENCODER_IDS)
    beat = Heartbeat(Peer(7, 9), 2, 0, 0, 0, 3)
    assert codec.source_of(parse_one(encoder.pack(beat))) == Peer(7, 9)
    text = StatusText(6, "hello")
    assert codec.source_of(parse_one(encoder.pack(text))) == Peer(*ENCODER_IDS)
    assert codec.source_of(parse_one(encoder.pack(text, Peer(1, 1)))) == Peer(1, 1)
    assert codec.source_of(parse_one(encoder.pack(text))) == Peer(*ENCODER_IDS)  # restored


def test_the_sequence_number_advances_with_every_frame() -> None:
    encoder = codec.Encoder(*ENCODER_IDS)
    text = StatusText(6, "x")
    seqs = [encoder.pack(text)[4] for _ in range(3)]
    seqs.append(encoder.pack(EscStatus(0, (1, 2, 3, 4)))[4])
    assert seqs == [0, 1, 2, 3]


def test_hand_built_frames_match_pymavlink_bit_for_bit() -> None:
    ack = AckOut(Peer(255, 190), 0, 0, 0)  # no opaque id: nothing appended after truncation
    mine = codec.Encoder(*ENCODER_IDS).pack(ack)
    theirs = mavlink2.MAVLink(None, *ENCODER_IDS).mission_ack_encode(255, 190, 0, 0)
    assert mine == bytes(theirs.pack(mavlink2.MAVLink(None, *ENCODER_IDS)))


def test_hand_built_frames_refuse_to_go_out_unsigned_when_signing_is_on() -> None:
    encoder = codec.Encoder(*ENCODER_IDS)
    encoder.mav.signing.sign_outgoing = True
    with pytest.raises(LinkError, match="sign"):
        encoder.pack(EscStatus(0, (0, 0, 0, 0)))


def test_text_is_cut_to_what_the_wire_carries() -> None:
    msg = parse_one(codec.Encoder(*ENCODER_IDS).pack(StatusText(4, "x" * 80)))
    assert codec.decode_statustext(msg) == StatusText(4, "x" * 50)
    msg = parse_one(codec.Encoder(*ENCODER_IDS).pack(NamedValueFloat(5, "abcdefghijkl", 1.5)))
    assert codec.decode_message(msg) == NamedValueFloat(5, "abcdefghij", 1.5)


def test_command_params_pass_through_unvalidated() -> None:
    """NaN means something for some commands: the command's handler judges it."""
    value = CommandLong(Peer(1, 191), Peer(1, 1), 511, (30.0, math.nan, 0, 0, 0, 0, 0))
    decoded = codec.decode_message(parse_one(codec.Encoder(*ENCODER_IDS).pack(value)))
    assert isinstance(decoded, CommandLong)
    assert decoded.params[0] == 30.0
    assert math.isnan(decoded.params[1])


# ------------------------------------------------------------------------------ refusals
ATTITUDE_FIELDS = ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed")
POSITION_FIELDS = ("x", "y", "z", "vx", "vy", "vz")
ATTITUDE_LIMITS = (math.pi, math.pi / 2, math.pi, 100.0, 100.0, 100.0)
POSITION_LIMITS = (1e6, 1e6, 1e6, 1e3, 1e3, 1e3)
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 5), non_finite)
def test_attitude_refuses_non_finite_fields(index: int, bad: float) -> None:
    fields = [0.0] * 6
    fields[index] = bad
    with pytest.raises(MessageError, match=rf"ATTITUDE\.{ATTITUDE_FIELDS[index]} is not finite"):
        codec.decode_attitude(mavlink2.MAVLink_attitude_message(0, *fields))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 5), st.floats(1.01, 1e3), st.sampled_from([1.0, -1.0]))
def test_attitude_refuses_out_of_range_fields(index: int, factor: float, sign: float) -> None:
    fields = [0.0] * 6
    fields[index] = sign * ATTITUDE_LIMITS[index] * factor
    with pytest.raises(MessageError, match=rf"ATTITUDE\.{ATTITUDE_FIELDS[index]} = .* outside"):
        codec.decode_attitude(mavlink2.MAVLink_attitude_message(0, *fields))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 5), non_finite)
def test_local_position_refuses_non_finite_fields(index: int, bad: float) -> None:
    fields = [0.0] * 6
    fields[index] = bad
    name = POSITION_FIELDS[index]
    with pytest.raises(MessageError, match=rf"LOCAL_POSITION_NED\.{name} is not finite"):
        codec.decode_local_position(mavlink2.MAVLink_local_position_ned_message(0, *fields))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 5), st.floats(1.01, 1e3), st.sampled_from([1.0, -1.0]))
def test_local_position_refuses_out_of_range_fields(index: int, factor: float, sign: float) -> None:
    fields = [0.0] * 6
    fields[index] = sign * POSITION_LIMITS[index] * factor
    name = POSITION_FIELDS[index]
    with pytest.raises(MessageError, match=rf"LOCAL_POSITION_NED\.{name} = .* outside"):
        codec.decode_local_position(mavlink2.MAVLink_local_position_ned_message(0, *fields))


@given(st.integers(0, 255).filter(lambda v: v not in mavlink2.enums["MAV_STATE"]))
def test_heartbeat_refuses_a_status_that_is_no_mav_state(status: int) -> None:
    with pytest.raises(MessageError, match="MAV_STATE"):
        codec.decode_heartbeat(mavlink2.MAVLink_heartbeat_message(2, 0, 0, 0, status, 3))


@given(st.integers(0, 255).filter(lambda v: v not in mavlink2.enums["MAV_RESULT"]))
def test_command_ack_refuses_a_result_that_is_no_mav_result(result: int) -> None:
    with pytest.raises(MessageError, match="MAV_RESULT"):
        codec.decode_command_ack(mavlink2.MAVLink_command_ack_message(400, result))


def test_datagrams_turn_refusals_and_bad_bytes_into_bad_frames() -> None:
    mav = mavlink2.MAVLink(None, 1, 1)
    refused = mavlink2.MAVLink_attitude_message(0, math.nan, 0, 0, 0, 0, 0).pack(mav)
    good = mavlink2.MAVLink_attitude_message(5, 0.1, 0, 0, 0, 0, 0).pack(mav)
    corrupt = bytearray(good)
    corrupt[12] ^= 0xFF
    out = codec.decode_datagram(refused + bytes(corrupt) + good + good[:-4])
    assert isinstance(out[0], BadFrame)
    assert "not finite" in out[0].reason
    assert any(isinstance(v, StampedAttitude) and v.time_boot_ms == 5 for v in out)
    bad = [v.reason for v in out if isinstance(v, BadFrame)]
    assert any("truncated" in reason for reason in bad)
    assert len(bad) >= 3


def test_datagrams_keep_untyped_and_unwanted_messages_apart() -> None:
    mav = mavlink2.MAVLink(None, 3, 4)
    frame = mavlink2.MAVLink_attitude_message(5, 0.1, 0, 0, 0, 0, 0).pack(mav)
    assert codec.decode_datagram(frame, codec.VEHICLE_INPUTS) == [OtherMessage(Peer(3, 4), 30)]
    ping = mavlink2.MAVLink_system_time_message(1, 2).pack(mav)
    assert codec.decode_datagram(ping) == [OtherMessage(Peer(3, 4), 2)]
    esc = codec.Encoder(1, 1).pack(EscStatus(0, (1, 2, 3, 4)))
    (unknown,) = codec.decode_datagram(esc)
    assert isinstance(unknown, BadFrame)
    assert "unknown message id 291" in unknown.reason


NEWER_THAN_THE_DIALECT = {"MAV_RESULT_CANCELLED": 6}
"""Enum values of the current MAVLink common.xml that pymavlink 2.4's dialect lacks."""


def test_the_vocabulary_numbers_are_the_dialects() -> None:
    for name in dir(enums):
        value = getattr(enums, name)
        if not isinstance(value, int):
            continue
        if name.startswith("MSG_ID_") and name != "MSG_ID_ESC_STATUS":
            assert value == getattr(mavlink2, "MAVLINK_" + name), name
        elif name in NEWER_THAN_THE_DIALECT:
            assert value == NEWER_THAN_THE_DIALECT[name], name
        elif name.startswith(("MAV_", "MAVLINK_")):
            assert value == getattr(mavlink2, name), name
    assert enums.MSG_ID_ESC_STATUS == 291
    assert set(enums.MAV_RESULT_NAMES.values()) == {
        name for name in dir(enums) if name.startswith("MAV_RESULT_") and name != "MAV_RESULT_NAMES"
    }
    dialect = mavlink2.enums["MAV_SEVERITY"].items()
    severities = {value: e.name for value, e in dialect if not e.name.endswith("_ENUM_END")}
    assert severities == enums.MAV_SEVERITY_NAMES
    assert enums.severity_name(4) == "MAV_SEVERITY_WARNING"
    assert enums.severity_name(9) == "MAV_SEVERITY_9"


def test_no_parser_state_outlives_a_datagram() -> None:
    """A frame cut across two datagrams is reported, never completed by the second one."""
    mav = mavlink2.MAVLink(None, 1, 1)
    frame = mavlink2.MAVLink_attitude_message(5, 0.1, 0, 0, 0, 0, 0).pack(mav)
    parser = codec.DatagramParser()
    first = parser.parse(frame[:10])
    assert first.messages == ()
    assert "truncated" in first.bad[0]
    second = parser.parse(frame[10:])
    assert second.messages == ()
    whole = parser.parse(frame)
    assert [m.get_type() for m in whole.messages] == ["ATTITUDE"]
    assert whole.bad == ()
    assert [m.get_type() for m in parser.parse(frame + frame).messages] == ["ATTITUDE"] * 2


def test_the_name_helpers_spell_the_dialects_names() -> None:
    tables = {
        "MAV_CMD": enums.MAV_CMD_NAMES,
        "MAV_RESULT": enums.MAV_RESULT_NAMES,
        "MAV_STATE": enums.MAV_STATE_NAMES,
        "MAV_AUTOPILOT": enums.MAV_AUTOPILOT_NAMES,
        "MAV_TYPE": enums.MAV_TYPE_NAMES,
        "MAV_SEVERITY": enums.MAV_SEVERITY_NAMES,
    }
    for enum_name, table in tables.items():
        for value, name in table.items():
            if name in NEWER_THAN_THE_DIALECT:
                continue
            assert mavlink2.enums[enum_name][value].name == name, (enum_name, value)
    assert enums.autopilot_name(12) == "MAV_AUTOPILOT_PX4"
    assert enums.autopilot_name(99) == "MAV_AUTOPILOT_99"
    assert enums.mav_type_name(2) == "MAV_TYPE_QUADROTOR"
    assert enums.severity_name(3) == "MAV_SEVERITY_ERROR"
    assert enums.severity_name(9) == "MAV_SEVERITY_9"
    assert enums.command_name(300) == "MAV_CMD_MISSION_START"
    assert enums.command_result_name(4) == "MAV_RESULT_FAILED"


# ------------------------------------------------------------------------------ the lean paths
def _fields_of(msg: Any) -> dict[str, Any]:
    """Everything a pymavlink message carries (its header as a dict; NaN spelled out, so
    that equal messages compare equal)."""
    out: dict[str, Any] = {}
    for key, value in vars(msg).items():
        if key == "_header":
            value = vars(value)
        elif isinstance(value, float) and math.isnan(value):
            value = "nan"
        out[key] = value
    return out


state_float = st.one_of(
    st.just(0.0), f32, st.sampled_from([math.nan, math.inf, -math.inf, -0.0, 1e30])
)
state_frames = st.one_of(
    st.builds(
        lambda seq, ids, t, v: _packed(mavlink2.MAVLink_attitude_message(t, *v), seq, ids),
        u8, st.tuples(u8, u8), u32, st.lists(state_float, min_size=6, max_size=6),
    ),
    st.builds(
        lambda seq, ids, t, v: _packed(
            mavlink2.MAVLink_local_position_ned_message(t, *v), seq, ids
        ),
        u8, st.tuples(u8, u8), u32, st.lists(state_float, min_size=6, max_size=6),
    ),
    st.builds(
        lambda t, rpm, index: codec.Encoder(1, 1).pack(EscStatus(t, rpm, index)),
        u64, st.tuples(i32, i32, i32, i32), u8,
    ),
)  # fmt: skip


def _packed(msg: Any, seq: int, ids: tuple[int, int]) -> bytes:
    mav = mavlink2.MAVLink(None, ids[0], ids[1])
    mav.seq = seq
    return bytes(msg.pack(mav))


def _mutated(frame: bytes, how: int, where: int, byte: int) -> bytes:
    """A damaged copy: a flipped bit, cut short, a byte more, a changed length or flags
    byte, two frames in one datagram, or as MAVLink 1."""
    data = bytearray(frame)
    at = where % len(data)
    if how == 0:
        data[at] ^= 1 << (byte % 8)
    elif how == 1:
        del data[at:]
    elif how == 2:
        data.insert(at, byte)
    elif how == 3:
        data[1] = byte
    elif how == 4:
        data[2] = byte  # incompat flags (1: signed)
    elif how == 5:
        data += frame
    elif how == 6:
        return codec.frame_as_v1(frame) or frame
    elif how == 7:  # compat flags, the CRC made good again (pymavlink takes them)
        data[3] = byte
        msg_id = data[7] | data[8] << 8 | data[9] << 16
        kind = mavlink2.mavlink_map.get(msg_id)
        crc = mavlink2.x25crc(bytes(data[1:-2]))
        crc.accumulate(bytes([kind.crc_extra if kind else codec.ESC_STATUS_CRC_EXTRA]))
        data[-2:] = crc.crc.to_bytes(2, "little")
    return bytes(data)


def _check_lean_against_pymavlink(data: bytes) -> bool:
    """The lean parse of ``data`` (if it takes it) is what pymavlink's parse gives, and the
    daemon's parser (lean first) gives what pymavlink gives; True if the lean path took it."""
    reference = codec.parse_datagram(data)  # pymavlink's parser alone
    lean = codec.parse_lean(data)
    if lean is not None:
        assert reference.bad == ()
        assert len(reference.messages) == 1
        assert type(lean) is type(reference.messages[0])
        assert _fields_of(lean) == _fields_of(reference.messages[0])
    through = codec.DatagramParser().parse(data)
    assert through.bad == reference.bad
    assert [_fields_of(m) for m in through.messages] == [_fields_of(m) for m in reference.messages]
    return lean is not None


@settings(max_examples=150, deadline=None)
@given(state_frames)
def test_the_lean_parser_builds_the_state_messages_as_pymavlink_does(frame: bytes) -> None:
    """Valid (and MAVLink-2-trimmed) ATTITUDE, LOCAL_POSITION_NED and ESC_STATUS frames take
    the lean path, and come out as pymavlink's own parse makes them; so do the decoded
    values and the refusals of non-finite or out-of-range fields."""
    assert _check_lean_against_pymavlink(frame)
    msg = codec.parse_lean(frame)
    reference = codec.parse_datagram(frame).messages[0]
    outcome: list[Any] = []
    for m in (msg, reference):
        try:
            outcome.append(codec.decode_message(m, codec.VEHICLE_TELEMETRY))
        except MessageError as err:
            outcome.append(str(err))
    assert repr(outcome[0]) == repr(outcome[1])


@settings(max_examples=250, deadline=None)
@given(state_frames, st.integers(0, 7), st.integers(0, 10_000), u8)
def test_the_lean_parser_leaves_every_damaged_frame_to_pymavlink(
    frame: bytes, how: int, where: int, byte: int
) -> None:
    """Bad CRCs, truncations, wrong lengths, flags, two frames, MAVLink 1: whatever the lean
    parser takes is pymavlink's message, the rest is pymavlink's to refuse (same bad list)."""
    _check_lean_against_pymavlink(_mutated(frame, how, where, byte))


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=0, max_size=80))
def test_the_lean_parser_takes_no_random_bytes_pymavlink_would_not(data: bytes) -> None:
    _check_lean_against_pymavlink(data)
    _check_lean_against_pymavlink(bytes([0xFD, len(data) % 256, 0, 0]) + data)


def test_the_lean_parser_takes_nothing_but_the_state_messages() -> None:
    mav = mavlink2.MAVLink(None, 1, 1)
    heartbeat = mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(mav)
    assert codec.parse_lean(bytes(heartbeat)) is None
    assert codec.DatagramParser().parse(bytes(heartbeat)).messages[0].get_type() == "HEARTBEAT"


controls = st.one_of(st.just(0.0), f32, st.sampled_from([math.nan, math.inf, -0.0]))
setpoints = st.one_of(
    st.builds(
        ActuatorTarget,
        st.builds(Peer, u8, u8), st.builds(Peer, u8, u8), u64, u8,
        st.tuples(*[controls] * 8),
    ),
    st.builds(
        AttitudeTarget,
        st.builds(Peer, u8, u8), st.builds(Peer, u8, u8), u32, u8,
        st.tuples(*[controls] * 4), st.tuples(*[controls] * 3), controls,
    ),
)  # fmt: skip


@settings(max_examples=100, deadline=None)
@given(setpoints, u8, st.one_of(st.none(), st.builds(Peer, u8, u8)))
def test_commands_are_packed_bit_for_bit_as_pymavlink_packs_them(
    value: ActuatorTarget | AttitudeTarget, seq: int, sender: Peer | None
) -> None:
    """SET_ACTUATOR_CONTROL_TARGET and SET_ATTITUDE_TARGET, built without pymavlink's
    message: the same bytes as its encode and pack (trimmed zeros, CRC, header, sequence)."""
    encoder = codec.Encoder(*ENCODER_IDS)
    encoder.mav.seq = seq
    frame = encoder.pack(value, sender)
    who = sender or value.source
    mav = codec.new_mavlink(who.system_id, who.component_id)
    mav.seq = seq
    assert frame == bytes(codec.encode(mav, value).pack(mav))
    assert encoder.mav.seq == (seq + 1) % 256
    assert (encoder.mav.srcSystem, encoder.mav.srcComponent) == ENCODER_IDS


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=0, max_size=300))
def test_the_checksum_is_pymavlinks(data: bytes) -> None:
    assert codec.x25_crc(data) == mavlink2.x25crc(data).crc
