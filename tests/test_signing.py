"""MAVLink 2 signing, the pure parts and the files: signing as pymavlink signs, verification
verdicts, timestamps that never go backwards, the key file and its permissions, the saved
timestamps, the config section, the SETUP_SIGNING rules, two endpoints over loopback."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from offboard.config import Config, load_config
from offboard.config.declare import parse
from offboard.config.schema import LinkConfig, SigningConfig
from offboard.core.setup_signing import default_authorised, refusal
from offboard.daemon.signing import DaemonSigning, state_path
from offboard.errors import ConfigError
from offboard.io.atomic import write_bytes_atomically
from offboard.io.signing_store import (
    SavedSigning,
    parse_key,
    read_key,
    read_state,
    write_key,
    write_state,
)
from offboard.io.udp import UdpEndpoint
from offboard.mavlink.codec import (
    Encoder,
    decode_setup_signing,
    is_signed,
    parse_datagram,
)
from offboard.mavlink.messages import EscStatus, Peer
from offboard.mavlink.messages.signing import SetupSigning
from offboard.mavlink.signing import (
    REPLAY_WINDOW,
    UNITS_PER_S,
    LinkSigning,
    SigningState,
    Verdict,
    key_from_passphrase,
    timestamp_of_unix_ns,
)

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))
NOW = timestamp_of_unix_ns(time.time_ns())


def _pymavlink(key: bytes, link_id: int, stamp: int) -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.timestamp = stamp
    mav.signing.sign_outgoing = True
    return mav


def _messages() -> list[mavlink2.MAVLink_message]:
    return [
        mavlink2.MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3),
        mavlink2.MAVLink_attitude_message(1234, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0),
        mavlink2.MAVLink_statustext_message(6, b"signed"),
        mavlink2.MAVLink_command_long_message(1, 191, 400, 0, 1, 0, 0, 0, 0, 0, 0),
    ]


@pytest.mark.parametrize("index", range(4))
def test_a_frame_is_signed_byte_for_byte_as_pymavlink_signs_it(index: int) -> None:
    msg = _messages()[index]
    reference = msg.pack(_pymavlink(KEY, 3, 5000))
    unsigned = msg.pack(mavlink2.MAVLink(None, srcSystem=1, srcComponent=1))
    ours = LinkSigning(KEY, 3, state=SigningState(4999, {}), restart_margin=0)
    assert ours.sign(unsigned, 0) == reference
    assert ours.timestamp == 5000


def test_hand_built_and_relayed_frames_are_signed_and_pymavlink_verifies_them() -> None:
    esc = Encoder(1, 1).pack(EscStatus(1, (100, 200, 300, 400)))  # not in pymavlink's dialect
    other = _messages()[1].pack(_pymavlink(OTHER, 9, NOW))  # signed with another key
    ours = LinkSigning(KEY, 2)
    checker = mavlink2.MAVLink(None)
    checker.signing.secret_key = KEY
    for frame in (esc, other):
        signed = ours.sign(frame, NOW)
        assert signed is not None
        assert LinkSigning(KEY).check(signed, NOW) is Verdict.SIGNED
    relayed = ours.sign(other, NOW)
    assert relayed is not None
    assert len(relayed) == len(other)  # the old signature replaced, not appended to
    assert checker.parse_buffer(relayed)[0].get_signed()


def test_a_mavlink1_frame_cannot_be_signed() -> None:
    v1 = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    frame = _messages()[0].pack(v1, force_mavlink1=True)
    assert LinkSigning(KEY).sign(frame, NOW) is None


def test_verdicts() -> None:
    sender = LinkSigning(KEY, 1)
    first = sender.sign(_messages()[1].pack(mavlink2.MAVLink(None, 1, 1)), NOW)
    second = sender.sign(_messages()[2].pack(mavlink2.MAVLink(None, 1, 1)), NOW)
    forged = LinkSigning(OTHER, 1).sign(_messages()[3].pack(mavlink2.MAVLink(None, 1, 1)), NOW)
    assert first is not None
    assert second is not None
    assert forged is not None
    receiver = LinkSigning(KEY, allow_unsigned={109})
    unsigned = _messages()[0].pack(mavlink2.MAVLink(None, 1, 1))
    radio = mavlink2.MAVLink_radio_status_message(1, 2, 3, 4, 5, 6, 7).pack(
        mavlink2.MAVLink(None, 51, 68)
    )
    assert receiver.check(unsigned, NOW) is Verdict.UNSIGNED
    assert receiver.check(radio, NOW) is Verdict.ALLOWED_UNSIGNED
    assert receiver.check(forged, NOW) is Verdict.BAD_SIGNATURE
    tampered = bytearray(first)
    tampered[12] ^= 0x40  # a payload bit
    assert receiver.check(bytes(tampered), NOW) is Verdict.BAD_SIGNATURE
    assert receiver.check(second, NOW) is Verdict.SIGNED
    assert receiver.check(first, NOW) is Verdict.REPLAYED  # older than the stream's last
    assert receiver.check(second, NOW) is Verdict.REPLAYED  # the same one again
    assert receiver.check(forged, NOW) is Verdict.BAD_SIGNATURE


def test_a_forged_frame_does_not_move_a_streams_timestamp() -> None:
    """pymavlink records the timestamp before it checks the signature; we do not."""
    receiver = LinkSigning(KEY)
    late = LinkSigning(OTHER, 1).sign(
        _messages()[1].pack(mavlink2.MAVLink(None, 1, 1)), NOW + 10**9
    )
    assert late is not None
    assert receiver.check(late, NOW) is Verdict.BAD_SIGNATURE
    good = LinkSigning(KEY, 1).sign(_messages()[1].pack(mavlink2.MAVLink(None, 1, 1)), NOW)
    assert good is not None
    assert receiver.check(good, NOW) is Verdict.SIGNED


def test_a_new_stream_more_than_a_minute_old_is_a_replay() -> None:
    receiver = LinkSigning(KEY)
    frame = _messages()[1].pack(mavlink2.MAVLink(None, 1, 1))
    old = LinkSigning(KEY, 4).sign(frame, NOW - REPLAY_WINDOW - 1)
    recent = LinkSigning(KEY, 5).sign(frame, NOW - REPLAY_WINDOW + UNITS_PER_S)
    assert old is not None
    assert recent is not None
    assert receiver.check(old, NOW) is Verdict.REPLAYED
    assert receiver.check(recent, NOW) is Verdict.SIGNED


def test_our_timestamp_never_goes_backwards() -> None:
    signing = LinkSigning(KEY)
    frame = _messages()[0].pack(mavlink2.MAVLink(None, 1, 1))

    def stamp(now: int) -> int:
        signed = signing.sign(frame, now)
        assert signed is not None
        return int.from_bytes(signed[-12:-6], "little")

    a = stamp(NOW)
    b = stamp(NOW - 10 * UNITS_PER_S)  # the clock stepped back
    c = stamp(0)  # a computer without a real-time clock
    assert a < b < c
    resumed = LinkSigning(KEY, state=signing.state())
    assert resumed.timestamp >= c + UNITS_PER_S  # the margin for what followed the last save
    assert stamp(NOW + UNITS_PER_S) > c


def test_new_key_and_initial_timestamp() -> None:
    signing = LinkSigning(KEY)
    signing.set_key(OTHER, NOW + 1000)
    assert signing.key == OTHER
    assert signing.timestamp == NOW + 1000
    with pytest.raises(ValueError, match="32 bytes"):
        signing.set_key(b"short")


def test_passphrase_key_is_sha256_as_mavproxy_derives_it() -> None:
    assert key_from_passphrase("correct horse") == hashlib.sha256(b"correct horse").digest()


def test_the_key_file(tmp_path: Path) -> None:
    path = tmp_path / "k.key"
    write_key(path, KEY)
    assert path.stat().st_mode & 0o777 == 0o600
    assert path.read_text(encoding="ascii") == KEY.hex() + "\n"
    assert read_key(path, "link.gcs_signing.key_file") == KEY
    path.chmod(0o640)
    with pytest.raises(ConfigError, match="mode 0640") as err:
        read_key(path, "link.gcs_signing.key_file")
    assert "link.gcs_signing.key_file" in str(err.value)
    assert str(path) in str(err.value)
    with pytest.raises(ConfigError, match="cannot read"):
        read_key(tmp_path / "missing.key", "k")
    with pytest.raises(ConfigError, match="not a regular file"):
        read_key(tmp_path, "k")
    raw = tmp_path / "raw.key"
    write_bytes_atomically(raw, KEY, mode=0o600)
    assert read_key(raw, "k") == KEY
    assert parse_key(b"not a key") is None
    assert parse_key(b"zz" * 32) is None
    assert parse_key(f"  {KEY.hex().upper()}\n".encode()) == KEY


def test_a_key_written_over_one_readable_by_others_is_0600(tmp_path: Path) -> None:
    path = tmp_path / "k.key"
    path.write_text("old")
    path.chmod(0o644)
    (tmp_path / ".k.key.tmp").write_text("left over")
    (tmp_path / ".k.key.tmp").chmod(0o666)
    write_key(path, OTHER)
    assert path.stat().st_mode & 0o777 == 0o600
    assert read_key(path, "k") == OTHER


def test_the_saved_timestamps(tmp_path: Path) -> None:
    path = tmp_path / "signing.json"
    assert read_state(path) is None
    state = SigningState(NOW, {(0, 1, 1): NOW - 5, (3, 255, 190): NOW - 9})
    write_state(path, state, durable=True)
    assert read_state(path) == state
    assert path.stat().st_mode & 0o777 == 0o600
    for bad in (
        '{"timestamp": -1, "streams": []}',
        '{"timestamp": 1}',
        "[]",
        "{",
        ('{"timestamp": 1, "streams": [[0, 300, 1, 5]]}'),
    ):
        path.write_text(bad)
        with pytest.raises(ConfigError, match="not valid"):
            read_state(path)


def test_a_changed_state_is_saved_at_most_every_period(tmp_path: Path) -> None:
    key = tmp_path / "k.key"
    write_key(key, KEY)
    saved = SavedSigning.open("gcs", str(key), ("RADIO_STATUS",), 0, tmp_path / "s.json", "k")
    saved.poll(0.0)
    assert (tmp_path / "s.json").exists()
    (tmp_path / "s.json").unlink()
    saved.signing.sign(_messages()[0].pack(mavlink2.MAVLink(None, 1, 1)), NOW)
    saved.poll(1.0)  # within the period
    assert not (tmp_path / "s.json").exists()
    saved.poll(2.5)
    assert json.loads((tmp_path / "s.json").read_text())["timestamp"] == saved.signing.timestamp
    (tmp_path / "file").write_text("")
    saved.state_path = tmp_path / "file" / "s.json"  # its directory is a file
    assert not saved.save()
    assert saved.save_errors == 1


def test_the_config_section() -> None:
    link = parse(LinkConfig, {"gcs_signing": {"key_file": "/etc/offboard/gcs.key"}})
    assert link.gcs_signing == SigningConfig("/etc/offboard/gcs.key")
    assert link.gcs_signing.allow_unsigned == ("RADIO_STATUS",)
    assert link.vehicle_signing is None
    assert load_config(None).link.gcs_signing is None  # default.yaml: off
    bad = [
        ({"allow_unsigned": ["HEARTBEAT"]}, "may not be accepted unsigned"),
        ({"allow_unsigned": ["RADIO_STATUS", "RADIO_STATUS"]}, "twice"),
        ({"key_file": ""}, "name the key file"),
        ({"link_id": 256}, "must be in"),
        ({"timestamp_file": ""}, "empty"),
        ({"secret": "x"}, "unknown key"),
    ]
    for fields, message in bad:
        data = {"key_file": "/k", **fields}
        with pytest.raises(ConfigError, match=message):
            parse(LinkConfig, {"gcs_signing": data})


def test_the_timestamp_file_is_beside_the_mission_by_default() -> None:
    config = Config()
    signing = SigningConfig("/k")
    assert state_path(config, "gcs", signing) == Path("/var/lib/offboard/signing-gcs.json")
    assert state_path(config, "vehicle", SigningConfig("/k", timestamp_file="/t.json")) == Path(
        "/t.json"
    )


def _request(signed: bool = True, key: bytes = OTHER, sysid: int = 255) -> SetupSigning:
    return SetupSigning(Peer(sysid, 190), Peer(1, 191), key, NOW, signed)


def test_the_setup_signing_rules() -> None:
    assert refusal(_request(), True, True, False) is None
    assert "signing is off" in str(refusal(_request(), False, True, False))
    assert "not signed" in str(refusal(_request(signed=False), True, True, False))
    assert "not authorised" in str(refusal(_request(), True, False, False))
    assert "vehicle armed" in str(refusal(_request(), True, True, True))
    assert "cannot disable" in str(refusal(_request(key=bytes(32)), True, True, False))
    assert all(len(str(refusal(r, *a))) <= 50 for r, a in [(_request(), (False, True, False))])
    assert default_authorised(Peer(255, 190))
    assert default_authorised(Peer(245, 1))
    assert not default_authorised(Peer(1, 1))
    assert "hidden" in repr(_request())
    assert OTHER.hex() not in repr(_request())


def test_setup_signing_stores_the_key_and_puts_it_in_force(tmp_path: Path) -> None:
    key = tmp_path / "gcs.key"
    write_key(key, KEY)
    saved = SavedSigning.open("gcs", str(key), (), 0, tmp_path / "s.json", "k")
    signing = DaemonSigning({"gcs": saved})
    told: list[str] = []
    signing.on_setup([_request()], True, lambda _, text: told.append(text))
    assert told == ["SETUP_SIGNING refused: vehicle armed"]
    assert read_key(key, "k") == KEY
    signing.on_setup([_request()], False, lambda _, text: told.append(text))
    assert told[-1] == "Signing key replaced"
    assert read_key(key, "k") == OTHER
    assert saved.signing.key == OTHER
    assert saved.signing.timestamp >= NOW
    assert signing.counters([])["signing_keys_replaced"] == 1
    off = DaemonSigning()
    off.on_setup([_request()], False, lambda _, text: told.append(text))
    assert told[-1] == "SETUP_SIGNING refused: signing is off"


def test_decode_setup_signing_says_whether_it_was_signed() -> None:
    mav = Encoder(255, 190)
    frame = mav.pack_mavlink(mav.mav.setup_signing_encode(1, 191, list(OTHER), 77))
    msg = parse_datagram(frame).messages[0]
    request = decode_setup_signing(msg)
    assert request.secret_key == OTHER
    assert request.initial_timestamp == 77
    assert not request.signed


def test_two_signed_endpoints_over_loopback_and_an_unsigned_one_refused() -> None:
    server = UdpEndpoint("udpin:127.0.0.1:0", 1, 191, signing=LinkSigning(KEY))
    url = f"udpout:127.0.0.1:{server.local_port}"
    client = UdpEndpoint(url, 255, 190, signing=LinkSigning(KEY, 1))
    stranger = UdpEndpoint(url, 255, 190)
    try:
        client.send_mavlink(client.mav.heartbeat_encode(6, 8, 0, 0, 4))
        stranger.send_mavlink(stranger.mav.heartbeat_encode(6, 8, 0, 0, 4))
        got = _receive(server, 2, 0.3)  # the signed one only
        assert len(got) == 1
        assert is_signed(got[0])
        assert server.counters.rx_unsigned == 1
        assert len(server.peers) == 1  # the stranger taught it no peer
        server.send_mavlink(server.mav.statustext_encode(6, b"hello"))
        reply = _receive(client, 1)
        assert reply[0].get_type() == "STATUSTEXT"
        assert is_signed(reply[0])
        assert not _receive(stranger, 1, 0.1)
    finally:
        for endpoint in (server, client, stranger):
            endpoint.close()


def _receive(endpoint: UdpEndpoint, count: int, timeout_s: float = 2.0) -> list[object]:
    deadline = time.monotonic() + timeout_s
    out: list[object] = []
    while time.monotonic() < deadline and len(out) < count:
        out.extend(msg for msg, _ in endpoint.receive())
        time.sleep(0.005)
    return out


def test_checking_a_signed_frame_costs_microseconds() -> None:
    signing = LinkSigning(KEY)
    frames = []
    sender = LinkSigning(KEY, 1)
    for i in range(2000):
        msg = mavlink2.MAVLink_attitude_message(i, 0.1, 0.2, 0.3, 0, 0, 0)
        signed = sender.sign(msg.pack(mavlink2.MAVLink(None, 1, 1)), NOW + i)
        assert signed is not None
        frames.append(signed)
    started = time.perf_counter()
    for frame in frames:
        assert signing.check(frame, NOW) is Verdict.SIGNED
    per_frame_us = (time.perf_counter() - started) / len(frames) * 1e6
    print(f"\nsignature check: {per_frame_us:.2f} us per frame")
    assert per_frame_us < 50.0  # a few us; generous for a loaded CI machine
