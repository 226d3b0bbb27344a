"""The GCS link's identity and routing, in process: fixed targets, replies to the asker only,
MAVLink 1 peers, AUTOPILOT_VERSION / PROTOCOL_VERSION, stream intervals, the uid, the mission
stream's component."""

from __future__ import annotations

import dataclasses
import math
import socket
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from offboard.config import Config, load_config
from offboard.core.mission.persistence import MemoryMissionStore
from offboard.core.mission.service import MissionService
from offboard.daemon.identity import GcsIdentity, capabilities, installation_uid
from offboard.daemon.links import GcsLink
from offboard.daemon.mission_endpoint import MissionEndpoint
from offboard.daemon.stream_rates import StreamRates
from offboard.errors import ConfigError, LinkError
from offboard.io.peer_book import PeerBook
from offboard.io.udp import UdpEndpoint
from offboard.mavlink.codec import Encoder, frame_as_v1, parse_datagram
from offboard.mavlink.messages import (
    CommandAck,
    CommandLong,
    EscStatus,
    Heartbeat,
    Peer,
    ProtocolVersion,
    RawFrame,
)
from offboard.mavlink.messages.enums import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
)
from offboard.mavlink.messages.identity import (
    CAP_COMMAND_INT,
    CAP_MAVLINK2,
    CAP_MISSION_INT,
    CAP_PARAM_ENCODE_C_CAST,
    CAP_PARAM_FLOAT,
    CAP_SET_ATTITUDE_TARGET,
    AutopilotVersion,
    software_version,
)
from offboard.mavlink.messages.mission import CountOut, CurrentOut

QGC = Peer(255, 190)
OTHER = Peer(254, 190)


class Station:
    """A raw UDP socket speaking pymavlink (v1 or v2) as ``ids``."""

    def __init__(self, ids: Peer, v1: bool = False) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.3)
        dialect: Any = mavlink1 if v1 else mavlink2
        self.mav = dialect.MAVLink(None, srcSystem=ids.system_id, srcComponent=ids.component_id)

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.sock.getsockname()[1]}"

    def send_to(self, port: int, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), ("127.0.0.1", port))

    def frames(self) -> list[bytes]:
        out: list[bytes] = []
        while True:
            try:
                out.append(self.sock.recv(65535))
            except TimeoutError:
                return out

    def close(self) -> None:
        self.sock.close()


def heartbeat(mav: Any) -> Any:
    return mav.heartbeat_encode(6, 8, 0, 0, 4)


def test_a_fixed_target_hears_the_link_before_it_speaks() -> None:
    qgc = Station(QGC)
    link = UdpEndpoint("udpin:127.0.0.1:0", 1, 191, targets=[qgc.address])
    try:
        assert link.peers == (("127.0.0.1", int(qgc.address.split(":")[1])),)
        assert link.send(Heartbeat(Peer(1, 191), 18, 8, 0, 0, 4))
        (frame,) = qgc.frames()
        (msg,) = parse_datagram(frame).messages
        assert msg.get_type() == "HEARTBEAT"
        assert msg.get_srcComponent() == 191
    finally:
        link.close()
        qgc.close()


def test_a_reply_goes_only_to_the_ground_station_that_asked() -> None:
    a, b = Station(QGC), Station(OTHER)
    link = UdpEndpoint("udpin:127.0.0.1:0", 1, 191)
    try:
        for station in (a, b):
            station.send_to(link.local_port, heartbeat(station.mav))
        assert len(link.receive()) == 2
        assert link.send(CommandAck(Peer(1, 1), QGC, 512, MAV_RESULT_ACCEPTED))
        assert link.send(CountOut(OTHER, 0, 1, 0))
        assert link.send(Heartbeat(Peer(1, 191), 18, 8, 0, 0, 4))  # no target: both
        got_a = [parse_datagram(f).messages[0].get_type() for f in a.frames()]
        got_b = [parse_datagram(f).messages[0].get_type() for f in b.frames()]
        assert got_a == ["COMMAND_ACK", "HEARTBEAT"]
        assert got_b == ["MISSION_COUNT", "HEARTBEAT"]
    finally:
        link.close()
        a.close()
        b.close()


def test_a_mavlink1_peer_gets_mavlink1_frames_and_protocol_version_as_mavlink2() -> None:
    old, new = Station(QGC, v1=True), Station(OTHER)
    link = UdpEndpoint("udpin:127.0.0.1:0", 1, 191)
    try:
        old.send_to(link.local_port, heartbeat(old.mav))
        new.send_to(link.local_port, heartbeat(new.mav))
        link.receive()
        link.send(Heartbeat(Peer(1, 191), 18, 8, 0, 0, 4))
        link.send(CountOut(QGC, 3, 0, 1234))
        link.send(ProtocolVersion(200, 100, 200, QGC))
        frames = old.frames()
        assert [f[0] for f in frames] == [0xFE, 0xFE, 0xFD]
        parser = mavlink1.MAVLink(None)
        beat, count = (parser.parse_buffer(f)[0] for f in frames[:2])
        assert beat.get_type() == "HEARTBEAT"
        assert count.count == 3
        assert [f[0] for f in new.frames()] == [0xFD]  # the broadcast heartbeat only
    finally:
        link.close()
        old.close()
        new.close()


def test_frame_as_v1_keeps_sender_and_sequence_and_refuses_what_v1_cannot_carry() -> None:
    encoder = Encoder(1, 191)
    frame = encoder.pack(CurrentOut(2, 5, 3, 0, 99))
    v1 = frame_as_v1(frame)
    assert v1 is not None
    assert v1[0] == 0xFE
    (msg,) = mavlink1.MAVLink(None).parse_buffer(v1)
    assert (msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq()) == (1, 191, frame[4])
    assert msg.seq == 2
    assert v1[1] == 2
    assert frame_as_v1(v1) == v1
    assert frame_as_v1(encoder.pack(EscStatus(1, (1, 2, 3, 4), 0))) is None  # id 291
    assert frame_as_v1(encoder.pack(ProtocolVersion(200, 100, 200))) is None  # id 300
    assert frame_as_v1(b"\xfd\x01") is None


def test_peer_book_routes_by_component_then_system() -> None:
    book = PeerBook()
    book.learn(("10.0.0.1", 1), 255, 190, False)
    book.learn(("10.0.0.2", 2), 255, 191, True)
    assert book.route(Peer(255, 190)) == (("10.0.0.1", 1),)
    assert book.route(Peer(255, 0)) == (("10.0.0.1", 1), ("10.0.0.2", 2))
    assert book.route(Peer(0, 0)) is None
    assert book.route(Peer(7, 1)) is None
    assert book.speaks_v1(("10.0.0.2", 2))
    assert not book.speaks_v1(("10.0.0.1", 1))


def test_bad_targets_are_refused() -> None:
    with pytest.raises(LinkError):
        UdpEndpoint("udpin:127.0.0.1:0", 1, 191, targets=["127.0.0.1"])
    with pytest.raises(ConfigError):
        dataclasses.replace(Config().link, gcs_targets=("localhost:0",))
    with pytest.raises(ConfigError):
        dataclasses.replace(Config().link, gcs_broadcast="255.255.255.255")
    assert load_config(None).link.gcs_targets == ("127.0.0.1:14550",)


def test_broadcast_sets_so_broadcast() -> None:
    link = UdpEndpoint("udpin:0.0.0.0:0", 1, 191, broadcast="255.255.255.255:14550")
    try:
        assert link._sock.getsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST) == 1
        assert ("255.255.255.255", 14550) in link.peers
    finally:
        link.close()


# ---------------------------------------------------------------- identity service
class FakeGcs:
    """What :class:`GcsIdentity` uses of a :class:`GcsLink`: records what it sends."""

    def __init__(self) -> None:
        self.rates = StreamRates(clock=lambda: 0.0)
        self.latest_relayed: dict[int, RawFrame] = {}
        self.sent: list[tuple[Any, Peer | None]] = []
        self.endpoint = self
        self.raw: list[bytes] = []

    def send(self, value: Any, sender: Peer | None = None) -> bool:
        self.sent.append((value, sender))
        return True

    def send_bytes(self, data: bytes) -> bool:
        self.raw.append(data)
        return True


def identity(attitude: bool = False) -> tuple[GcsIdentity, FakeGcs]:
    gcs = FakeGcs()
    service = GcsIdentity(Config(), gcs, lambda: attitude, uid=42)  # type: ignore[arg-type]
    return service, gcs


def command(number: int, *params: float, component: int = 1) -> CommandLong:
    p = [*params, *[0.0] * (7 - len(params))]
    return CommandLong(QGC, Peer(1, component), number, (p[0], p[1], p[2], p[3], p[4], p[5], p[6]))


def test_request_message_answers_ack_then_autopilot_version_as_the_addressed_component() -> None:
    service, gcs = identity()
    for component in (1, 191):
        gcs.sent.clear()
        assert service.handle(command(512, 148, component=component))
        (ack, as1), (version, as2) = gcs.sent
        assert ack == CommandAck(Peer(1, component), QGC, 512, MAV_RESULT_ACCEPTED)
        assert isinstance(version, AutopilotVersion)
        assert version.target == QGC
        assert as1 == as2 == Peer(1, component)
        assert version.uid == 42
        assert version.flight_sw_version >> 8 == 0x000100
    assert not service.handle(command(512, 148, component=50))  # not ours
    assert not service.handle(command(400, 1))  # arm: the session's


def test_legacy_commands_and_protocol_version() -> None:
    service, gcs = identity()
    assert service.handle(command(520, 1))
    assert isinstance(gcs.sent[1][0], AutopilotVersion)
    gcs.sent.clear()
    assert service.handle(command(519))
    assert gcs.sent[1][0] == ProtocolVersion(200, 100, 200, QGC)
    gcs.sent.clear()
    assert service.handle(command(512, 300, component=0))  # 0: answered as the autopilot
    assert gcs.sent[0][1] == Peer(1, 1)


@pytest.mark.parametrize(
    ("param1", "result"),
    [
        (9999.0, MAV_RESULT_UNSUPPORTED),
        (math.nan, MAV_RESULT_DENIED),
        (148.5, MAV_RESULT_DENIED),
        (-1.0, MAV_RESULT_DENIED),
        (30.0, MAV_RESULT_TEMPORARILY_REJECTED),  # relayed, none heard yet
    ],
)
def test_request_message_refusals(param1: float, result: int) -> None:
    service, gcs = identity()
    assert service.handle(command(512, param1))
    ((ack, _),) = gcs.sent
    assert ack.result == result


def test_request_message_of_a_relayed_stream_resends_its_latest_frame() -> None:
    service, gcs = identity()
    gcs.latest_relayed[30] = RawFrame(30, b"frame")
    assert service.handle(command(512, 30))
    assert gcs.sent[0][0].result == MAV_RESULT_ACCEPTED
    assert gcs.raw == [b"frame"]


def test_capabilities_say_what_is_true() -> None:
    bits = capabilities(attitude_target=False, param_protocol=False)
    assert bits & CAP_MISSION_INT
    assert bits & CAP_COMMAND_INT
    assert bits & CAP_MAVLINK2
    assert not bits & (CAP_SET_ATTITUDE_TARGET | CAP_PARAM_FLOAT | CAP_PARAM_ENCODE_C_CAST)
    # The daemon sends SET_ATTITUDE_TARGET to its vehicle but takes none from a GCS.
    assert not capabilities(True, False) & CAP_SET_ATTITUDE_TARGET
    both = CAP_PARAM_FLOAT | CAP_PARAM_ENCODE_C_CAST
    assert capabilities(False, True) & both == both
    service, _gcs = identity(attitude=True)
    served = service.autopilot_version(QGC).capabilities
    assert not served & CAP_SET_ATTITUDE_TARGET
    assert served & both == both  # the parameter protocol is served


def test_software_version() -> None:
    assert software_version("0.1.0") == 0x00010000
    assert software_version("1.22.3rc1", 255) == 0x011603FF
    assert software_version("garbage") == 0


def test_uid_is_stable_configured_or_zero(tmp_path: Path) -> None:
    machine = tmp_path / "machine-id"
    machine.write_text("0123456789abcdef0123456789abcdef\n", encoding="ascii")
    first = installation_uid(0, machine)
    assert first == installation_uid(0, machine)
    assert 0 < first < 2**64
    machine.write_text("fedcba9876543210fedcba9876543210\n", encoding="ascii")
    assert installation_uid(0, machine) != first
    assert installation_uid(77, machine) == 77
    assert installation_uid(0, tmp_path / "absent") == 0


# ---------------------------------------------------------------- stream intervals
def test_set_message_interval_stops_thins_and_restores() -> None:
    now = [0.0]
    rates = StreamRates(clock=lambda: now[0])
    assert rates.set_interval(30, -1) == MAV_RESULT_ACCEPTED
    assert not rates.allow(30)
    assert rates.interval_us(30) == -1
    assert rates.set_interval(30, 100_000) == MAV_RESULT_ACCEPTED
    passed = 0
    for tick in range(50):  # 1 s at 50 Hz
        now[0] = tick * 0.02
        passed += rates.allow(30)
    assert passed == 10
    assert rates.set_interval(30, 0) == MAV_RESULT_ACCEPTED
    assert rates.allow(30)
    assert rates.allow(30)
    assert rates.interval_us(30) is None
    assert rates.set_interval(30, math.nan) == MAV_RESULT_DENIED
    assert rates.set_interval(30, -5) == MAV_RESULT_DENIED
    assert rates.set_interval(30, 1e12) == MAV_RESULT_DENIED
    assert rates.set_interval(0, 1e6) == MAV_RESULT_UNSUPPORTED  # HEARTBEAT stays 1 Hz
    assert rates.set_interval(math.inf, 1e6) == MAV_RESULT_DENIED
    rates.add_stream(33)
    assert rates.set_interval(33, 1e6) == MAV_RESULT_ACCEPTED


def test_the_gcs_link_rate_limits_relayed_frames_and_keeps_the_latest() -> None:
    qgc = Station(QGC)
    link = GcsLink(UdpEndpoint("udpin:127.0.0.1:0", 1, 191, targets=[qgc.address]), 1)
    try:
        link.rates.set_interval(30, -1)
        frame = RawFrame(30, Encoder(1, 1).pack(Heartbeat(Peer(1, 1), 2, 0, 0, 0, 4)))
        assert not link.relay(frame)
        assert link.latest_relayed[30] == frame
        assert qgc.frames() == []
    finally:
        link.endpoint.close()
        qgc.close()


# ---------------------------------------------------------------- the mission stream
def test_the_mission_stream_comes_from_the_presented_autopilot(tmp_path: Path) -> None:
    sent: list[tuple[Any, Peer]] = []
    service = MissionService(Config(), 0.0, MemoryMissionStore())
    endpoint = MissionEndpoint(
        service,
        lambda value, sender: sent.append((value, sender)),
        Peer(1, 191),
        (191, 1),
        stream_component_id=1,
    )
    endpoint.poll(10.0)
    assert sent
    assert all(sender == Peer(1, 1) for _, sender in sent)
    assert any(isinstance(v, CurrentOut) for v, _ in sent)
    sent.clear()
    from offboard.mavlink.messages.mission import RequestListIn

    endpoint.handle_message(RequestListIn(QGC, 0, Peer(1, 191)), 10.0)  # our CLI: from 191
    endpoint.handle_message(RequestListIn(QGC, 0, Peer(1, 0)), 10.0)  # broadcast: from 1
    assert [sender for _, sender in sent] == [Peer(1, 191), Peer(1, 1)]


def test_udpout_never_sends_anywhere_but_its_configured_address() -> None:
    vehicle, stranger = Station(Peer(1, 1)), Station(Peer(1, 1))
    link = UdpEndpoint(f"udpout:{vehicle.address}", 1, 191)
    try:
        stranger.send_to(link.local_port, heartbeat(stranger.mav))  # the vehicle's ids, elsewhere
        link.receive()
        assert link.send(CommandAck(Peer(1, 191), Peer(1, 1), 400, MAV_RESULT_ACCEPTED))
        assert len(vehicle.frames()) == 1
        assert stranger.frames() == []
    finally:
        link.close()
        vehicle.close()
        stranger.close()
