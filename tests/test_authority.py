"""Who may command (offboard/core/authority.py), which vehicle stamps to believe
(offboard/core/vehicle_clock.py), and the UDP endpoint's flood-proof, pinned peers."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from offboard.core.authority import GcsAuthority, Kind, kind_of
from offboard.core.vehicle_clock import Judgement, VehicleClock
from offboard.daemon.links import GcsLink, Refused, VehicleLink
from offboard.io.udp import MAX_TRUSTED, POOL_SIZE, UdpEndpoint, route_source
from offboard.mavlink.messages import CommandLong, Peer
from offboard.mavlink.messages.mission import AckIn, ClearAllIn, CountIn, RequestListIn
from offboard.mavlink.messages.param import ParamRequestList, ParamSet

US = Peer(1, 191)


QGC = Peer(255, 190)


def command(number: int, source: Peer = QGC) -> CommandLong:
    return CommandLong(source, US, number, (0.0,) * 7, 0)


# ----------------------------------------------------------------------------- policy
def test_reads_are_open_and_writes_need_an_allowed_sysid() -> None:
    policy = GcsAuthority.of((255, 245))
    writes = [
        command(400),  # arm / disarm
        command(21),  # land
        command(300),  # mission start
        command(176),  # DO_SET_MODE
        command(511),  # SET_MESSAGE_INTERVAL: the link's rates
        command(31999),  # an unknown command is a write
        CountIn(Peer(200, 1), 3),
        ClearAllIn(Peer(200, 1)),
        ParamSet(Peer(200, 1), US, "MPC_N", 10.0, 9),
    ]
    reads = [
        command(512),  # REQUEST_MESSAGE
        command(520),
        command(410),
        RequestListIn(Peer(200, 1)),
        AckIn(Peer(200, 1), 0),
        ParamRequestList(Peer(200, 1), US),
    ]
    assert {kind_of(v) for v in writes} == {Kind.COMMAND, Kind.MISSION_WRITE, Kind.PARAM_WRITE}
    assert {kind_of(v) for v in reads} == {Kind.READ}
    for value in writes:
        for sysid in (255, 245):
            assert policy.decide(sysid, False, kind_of(value)).allowed
        for sysid in (1, 200, 254):
            decision = policy.decide(sysid, False, kind_of(value))
            assert not decision.allowed
            assert f"sysid {sysid}" in decision.reason
    for value in reads:
        assert policy.decide(200, False, kind_of(value)).allowed


def test_with_signing_on_only_signed_allowed_senders_write() -> None:
    policy = GcsAuthority.of((255,), signing_on=True)
    assert policy.decide(255, True, Kind.COMMAND).allowed
    unsigned = policy.decide(255, False, Kind.COMMAND)
    assert not unsigned.allowed
    assert "unsigned" in unsigned.reason
    assert not policy.decide(200, True, Kind.COMMAND).allowed
    assert policy.decide(200, False, Kind.READ).allowed
    assert policy.trusts(255, True)
    assert not policy.trusts(255, False)


def test_anyone_is_an_explicit_empty_list() -> None:
    anyone = GcsAuthority.of(())
    assert anyone.decide(1, False, Kind.COMMAND).allowed
    assert not GcsAuthority.of((), signing_on=True).decide(1, False, Kind.COMMAND).allowed


# ----------------------------------------------------------------------------- time base
def test_in_order_and_reordered_stamps() -> None:
    clock = VehicleClock()
    assert [clock.judge(t) for t in (1000, 1020, 1020, 1010, 1040)] == [
        Judgement.IN_ORDER,
        Judgement.IN_ORDER,
        Judgement.IN_ORDER,
        Judgement.REORDERED,
        Judgement.IN_ORDER,
    ]


@pytest.mark.parametrize("outlier_ms", [2**31, 0, 5])
def test_a_lone_outlier_is_dropped_not_a_restart(outlier_ms: int) -> None:
    clock = VehicleClock()
    judged = [clock.judge(t) for t in (60_000, 60_020, outlier_ms, 60_040, 60_060)]
    assert judged == [
        Judgement.IN_ORDER,
        Judgement.IN_ORDER,
        Judgement.OUTLIER,
        Judgement.IN_ORDER,
        Judgement.IN_ORDER,
    ]
    assert clock.outliers == 1
    assert clock.heartbeat() is None  # nothing pending: the old base came back


def test_a_restart_needs_consecutive_stamps_on_the_new_base() -> None:
    clock = VehicleClock()
    for t in (60_000, 60_020):
        clock.judge(t)
    assert [clock.judge(t) for t in (10, 10, 30)] == [
        Judgement.OUTLIER,
        Judgement.OUTLIER,
        Judgement.RESTART,
    ]
    assert (clock.previous_ms, clock.last_ms) == (60_020, 30)
    assert clock.judge(50) is Judgement.IN_ORDER


def test_a_heartbeat_confirms_two_stamps_on_the_new_base_not_one() -> None:
    clock = VehicleClock()
    clock.judge(60_000)
    clock.judge(10)
    assert clock.heartbeat() is None
    clock.judge(10)  # attitude and position of one state
    assert clock.heartbeat() is Judgement.RESTART
    assert clock.judge(30) is Judgement.IN_ORDER


def test_a_pause_in_the_stream_is_believed_and_a_long_one_confirmed() -> None:
    clock = VehicleClock()
    clock.judge(1_000)
    assert clock.judge(9_000) is Judgement.IN_ORDER  # an 8 s pause: believed at once
    assert [clock.judge(t) for t in (99_000, 99_020, 99_040)] == [
        Judgement.OUTLIER,
        Judgement.OUTLIER,
        Judgement.JUMP,
    ]


def test_a_forward_outlier_within_a_minute_is_undone_by_the_old_base() -> None:
    clock = VehicleClock()
    for t in (60_000, 60_020):
        clock.judge(t)
    assert clock.judge(90_000) is Judgement.IN_ORDER  # provisionally
    # the old time base goes on: the jump was the outlier, not a restart
    assert [clock.judge(t) for t in (60_040, 60_040, 60_060, 60_080)] == [Judgement.IN_ORDER] * 4
    assert clock.outliers == 1


def test_inconsistent_candidates_never_confirm() -> None:
    clock = VehicleClock()
    clock.judge(60_000)
    # scattered stamps far from the base and from each other: each starts a new candidate
    assert {clock.judge(t) for t in (5, 2**31, 30_000, 7, 2**30)} == {Judgement.OUTLIER}


# ----------------------------------------------------------------------------- UDP peers
class Ground:
    """A pymavlink peer on its own UDP port."""

    def __init__(self, system_id: int, component_id: int = 190) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.address = self.sock.getsockname()
        self.mav = mavlink2.MAVLink(None, system_id, component_id)

    def send(self, msg: mavlink2.MAVLink_message, to: tuple[str, int]) -> None:
        self.sock.sendto(msg.pack(self.mav), to)

    def heartbeat(self, to: tuple[str, int]) -> None:
        self.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), to)

    def close(self) -> None:
        self.sock.close()


def drain(link: GcsLink, expected: int, timeout_s: float = 2.0) -> list[object]:
    got: list[object] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and link.endpoint.counters.rx_datagrams < expected:
        got.extend(link.receive())
        time.sleep(0.001)
    got.extend(link.receive())
    return got


@pytest.fixture
def gcs_link() -> Iterator[GcsLink]:
    link = GcsLink(UdpEndpoint("udpin:127.0.0.1:0", 1, 191), 1)
    yield link
    link.endpoint.close()


def test_a_flood_of_new_ports_cannot_evict_the_authorised_gcs(gcs_link: GcsLink) -> None:
    here = ("127.0.0.1", gcs_link.endpoint.local_port)
    qgc = Ground(255)
    qgc.heartbeat(here)
    drain(gcs_link, 1)
    flood = [Ground(200, 1) for _ in range(3 * POOL_SIZE)]
    for peer in flood:
        peer.heartbeat(here)
    drain(gcs_link, 1 + len(flood))
    peers = gcs_link.endpoint.peers
    assert peers[0] == qgc.address
    assert len(peers) == 1 + POOL_SIZE  # the pool is bounded, the trusted one kept
    assert set(peers[1:]) == {p.address for p in flood[-POOL_SIZE:]}
    for peer in [qgc, *flood]:
        peer.close()


def test_trusted_peers_are_bounded_too(gcs_link: GcsLink) -> None:
    here = ("127.0.0.1", gcs_link.endpoint.local_port)
    grounds = [Ground(255, c) for c in range(1, MAX_TRUSTED + 3)]
    for ground in grounds:
        ground.heartbeat(here)
    drain(gcs_link, len(grounds))
    assert (
        gcs_link.endpoint.trusted_peers == tuple(g.address for g in reversed(grounds))[:MAX_TRUSTED]
    )
    for ground in grounds:
        ground.close()


def test_an_unauthorised_write_comes_out_refused(gcs_link: GcsLink) -> None:
    here = ("127.0.0.1", gcs_link.endpoint.local_port)
    intruder, qgc = Ground(200, 1), Ground(255)
    arm = mavlink2.MAVLink_command_long_message(1, 191, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    intruder.send(arm, here)
    qgc.send(arm, here)
    got = drain(gcs_link, 2)
    refused = [g for g in got if isinstance(g, Refused)]
    assert len(got) == 2
    assert len(refused) == 1
    assert refused[0].value.source == Peer(200, 1)
    assert refused[0].kind is Kind.COMMAND
    assert gcs_link.refused == 1
    assert gcs_link.endpoint.trusted_peers == (qgc.address,)  # not the intruder
    intruder.close()
    qgc.close()


def test_the_vehicle_link_hears_only_its_peer() -> None:
    vehicle, spoofer = Ground(1, 1), Ground(1, 1)
    link = VehicleLink(UdpEndpoint(f"udpout:127.0.0.1:{vehicle.address[1]}", 1, 191), 1, 1)
    endpoint = link.endpoint
    assert isinstance(endpoint, UdpEndpoint)
    assert endpoint.local_address[0] == "127.0.0.1"  # bound to the route's address
    link.send_heartbeat(3)  # we talk first
    here = ("127.0.0.1", endpoint.local_port)
    attitude = mavlink2.MAVLink_attitude_message(1000, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    for _ in range(5):
        spoofer.send(attitude, here)
    vehicle.send(attitude, here)
    deadline = time.monotonic() + 2.0
    got: list[object] = []
    while time.monotonic() < deadline and endpoint.counters.rx_datagrams < 6:
        got.extend(link.receive())
        time.sleep(0.001)
    got.extend(link.receive())
    assert len(got) == 1
    assert endpoint.counters.rx_foreign == 5
    assert endpoint.counters.rx_messages == 1  # the spoofed ones were never parsed
    link.endpoint.close()
    vehicle.close()
    spoofer.close()


def test_bind_and_route_source() -> None:
    assert route_source(("127.0.0.1", 9)) == "127.0.0.1"
    endpoint = UdpEndpoint("udpout:127.0.0.1:9", 1, 191, bind="127.0.0.1:0")
    assert endpoint.local_address[0] == "127.0.0.1"
    endpoint.close()
    peer = UdpEndpoint("udpin:127.0.0.1:0", 1, 191, peer="127.0.0.1:9")
    assert peer.pinned_peer == ("127.0.0.1", 9)
    assert peer.peers == (("127.0.0.1", 9),)
    peer.close()


def test_a_frame_of_an_unknown_id_earns_no_place(gcs_link: GcsLink) -> None:
    # Bytes that look like the header of a message id pymavlink does not know parse as
    # MAVLink_unknown with no checksum checked: garbage, not a ground station.
    here = ("127.0.0.1", gcs_link.endpoint.local_port)
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk.bind(("127.0.0.1", 0))
    junk.sendto(bytes.fromhex("fd00000001ffbe00000f0000"), here)  # MAVLink 2, id 15
    junk.sendto(bytes.fromhex("fe030001bec80102030000"), here)  # MAVLink 1, id 200
    viewer = Ground(255)
    viewer.heartbeat(here)
    drain(gcs_link, 3)
    assert gcs_link.endpoint.peers == (viewer.address,)
    junk.close()
    viewer.close()
