"""The daemon's MAVLink endpoints against a plain pymavlink peer on UDP loopback."""

from __future__ import annotations

import math
import select
import socket
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from offboard.daemon.links import GcsLink, VehicleLink
from offboard.errors import LinkError, MessageError
from offboard.io.udp import UdpEndpoint, parse_url
from offboard.mavlink.codec import decode_attitude, decode_heartbeat, raw_frame
from offboard.mavlink.messages import Heartbeat, StampedAttitude, StampedPosition


class Peer:
    """A plain pymavlink peer on a bound UDP socket (the vehicle or a ground station)."""

    def __init__(self, system_id: int = 1, component_id: int = 1) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(2.0)
        self.port: int = self.sock.getsockname()[1]
        self.mav = mavlink2.MAVLink(None, system_id, component_id)
        self.parser = mavlink2.MAVLink(None, 255, 0)
        self.address: tuple[str, int] | None = None

    def recv(self) -> tuple[Any, bytes]:
        data, self.address = self.sock.recvfrom(65535)
        msgs = self.parser.parse_buffer(data)
        assert msgs, data
        return msgs[0], data

    def send(self, msg: Any, to: tuple[str, int] | None = None) -> None:
        target = to or self.address
        assert target is not None
        self.sock.sendto(msg.pack(self.mav), target)

    def send_raw(self, data: bytes, to: tuple[str, int] | None = None) -> None:
        target = to or self.address
        assert target is not None
        self.sock.sendto(data, target)


def wait_readable(fd: int, timeout_s: float = 2.0) -> None:
    ready, _, _ = select.select([fd], [], [], timeout_s)
    assert ready, "nothing arrived"


@pytest.fixture
def vehicle() -> Iterator[tuple[Peer, VehicleLink]]:
    peer = Peer(1, 1)
    link = VehicleLink(UdpEndpoint(f"udpout:127.0.0.1:{peer.port}", 1, 191), 1, 1)
    yield peer, link
    link.endpoint.close()
    peer.sock.close()


def attitude(mav: Any, t_ms: int = 1000, roll: float = 0.1) -> Any:
    return mavlink2.MAVLink_attitude_message(t_ms, roll, -0.05, 0.3, 0.01, 0.02, -0.03)


def receive_one(link: VehicleLink) -> list[Any]:
    wait_readable(link.fileno())
    return link.receive()


def test_parse_url() -> None:
    assert parse_url("udpout:127.0.0.1:14560").mode == "udpout"
    assert parse_url("udpin:0.0.0.0:0").port == 0
    assert parse_url("udp:127.0.0.1:14551").mode == "udpin"
    for bad in ("tcp:1.2.3.4:5", "udpout:127.0.0.1", "udpout:127.0.0.1:x", "udpout:h:0", "x"):
        with pytest.raises(LinkError, match="URL"):
            parse_url(bad)


def test_heartbeat_goes_out_with_our_ids_in_mavlink2(vehicle: tuple[Peer, VehicleLink]) -> None:
    peer, link = vehicle
    assert link.send_heartbeat(mavlink2.MAV_STATE_ACTIVE)
    msg, raw = peer.recv()
    assert raw[0] == mavlink2.PROTOCOL_MARKER_V2
    assert msg.get_type() == "HEARTBEAT"
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 191)
    assert msg.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
    assert msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID
    assert msg.system_status == mavlink2.MAV_STATE_ACTIVE


def test_state_messages_are_decoded(vehicle: tuple[Peer, VehicleLink]) -> None:
    peer, link = vehicle
    link.send_heartbeat(mavlink2.MAV_STATE_STANDBY)
    peer.recv()
    peer.send(attitude(peer.mav, 1234))
    peer.send(mavlink2.MAVLink_local_position_ned_message(1234, 1.0, 2.0, -10.0, 0.1, 0.2, 0.3))
    hb = mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_QUADROTOR,
        mavlink2.MAV_AUTOPILOT_GENERIC,
        mavlink2.MAV_MODE_FLAG_SAFETY_ARMED,
        0,
        mavlink2.MAV_STATE_ACTIVE,
        3,
    )
    peer.send(hb)
    values: list[Any] = []
    while len(values) < 3:
        values += [v for _, v, _, _ in receive_one(link)]
    att, pos, beat = values
    assert isinstance(att, StampedAttitude)
    assert att.time_boot_ms == 1234
    assert att.attitude.roll_rad == pytest.approx(0.1)
    assert att.attitude.yawspeed_rad_s == pytest.approx(-0.03)
    assert isinstance(pos, StampedPosition)
    assert pos.position.z_m == pytest.approx(-10.0)
    assert isinstance(beat, Heartbeat)
    assert beat.armed
    assert beat.mav_type == mavlink2.MAV_TYPE_QUADROTOR


def test_bad_fields_are_rejected_never_applied(vehicle: tuple[Peer, VehicleLink]) -> None:
    peer, link = vehicle
    link.send_heartbeat(mavlink2.MAV_STATE_STANDBY)
    peer.recv()
    peer.send(attitude(peer.mav, 1000, roll=math.nan))
    peer.send(mavlink2.MAVLink_attitude_message(1000, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0))
    peer.send(mavlink2.MAVLink_local_position_ned_message(1000, math.inf, 0, 0, 0, 0, 0))
    peer.send(attitude(peer.mav, 1050))
    got: list[Any] = []
    while not got:
        got = [v for _, v, _, _ in receive_one(link)]
    assert len(got) == 1
    assert got[0].time_boot_ms == 1050
    assert link.rejected == 3
    assert "not finite" in link.last_rejection


def test_decoders_name_the_bad_field() -> None:
    with pytest.raises(MessageError, match=r"ATTITUDE\.pitch"):
        decode_attitude(mavlink2.MAVLink_attitude_message(0, 0.0, 1.7, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(MessageError, match=r"ATTITUDE\.rollspeed"):
        decode_attitude(mavlink2.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 1e3, 0.0, 0.0))
    bad_state = mavlink2.MAVLink_heartbeat_message(2, 0, 0, 0, 99, 3)
    with pytest.raises(MessageError, match="MAV_STATE"):
        decode_heartbeat(bad_state)


def test_garbage_and_truncated_frames_are_dropped(vehicle: tuple[Peer, VehicleLink]) -> None:
    peer, link = vehicle
    link.send_heartbeat(mavlink2.MAV_STATE_STANDBY)
    peer.recv()
    good = attitude(peer.mav, 2000).pack(peer.mav)
    peer.send_raw(b"\x00\x01garbage\xfd\xfe")
    peer.send_raw(good[:-5])  # truncated
    corrupt = bytearray(good)
    corrupt[12] ^= 0xFF
    peer.send_raw(bytes(corrupt))  # bad CRC
    peer.send_raw(attitude(peer.mav, 2050).pack(peer.mav))
    got: list[Any] = []
    while not got:
        got = [v for _, v, _, _ in receive_one(link)]
    assert [v.time_boot_ms for v in got] == [2050]
    assert link.endpoint.counters.rx_bad >= 2


def test_messages_from_other_systems_are_ignored(vehicle: tuple[Peer, VehicleLink]) -> None:
    peer, link = vehicle
    link.send_heartbeat(mavlink2.MAV_STATE_STANDBY)
    peer.recv()
    other = mavlink2.MAVLink(None, 7, 1)
    peer.send_raw(attitude(other, 3000).pack(other))
    peer.send(attitude(peer.mav, 3050))
    got: list[Any] = []
    while not got:
        got = [v for _, v, _, _ in receive_one(link)]
    assert [v.time_boot_ms for v in got] == [3050]
    assert link.foreign == 1


def test_actuator_command_and_arming_encode(vehicle: tuple[Peer, VehicleLink]) -> None:
    peer, link = vehicle
    controls = [0.1, 0.2, 0.3, 0.4, 0.0, 0.0, 0.0, 0.0]
    assert link.send_actuator_controls(1_250_000, 2, controls)
    msg, _ = peer.recv()
    assert msg.get_type() == "SET_ACTUATOR_CONTROL_TARGET"
    assert msg.time_usec == 1_250_000
    assert msg.group_mlx == 2
    assert (msg.target_system, msg.target_component) == (1, 1)
    assert list(msg.controls) == pytest.approx(controls)
    link.send_arm(True)
    msg, _ = peer.recv()
    assert msg.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
    assert msg.param1 == 1.0
    link.request_message_interval(30, 50.0)
    msg, _ = peer.recv()
    assert msg.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    assert (msg.param1, msg.param2) == (30.0, 20000.0)


def test_gcs_link_relays_and_routes() -> None:
    gcs = GcsLink(UdpEndpoint("udpin:127.0.0.1:0", 1, 191), system_id=1)
    ground = Peer(255, 190)
    try:
        vehicle_mav = mavlink2.MAVLink(None, 1, 1)
        att = attitude(vehicle_mav, 4000)
        att.pack(vehicle_mav)
        frame = raw_frame(att)
        assert not gcs.relay(frame)  # nobody to relay to yet
        where = ("127.0.0.1", gcs.endpoint.local_port)
        ground.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), to=where)
        ground.send(
            mavlink2.MAVLink_command_long_message(1, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0), to=where
        )
        ground.send(
            mavlink2.MAVLink_command_long_message(9, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0), to=where
        )
        routed: list[Any] = []
        while gcs.endpoint.counters.rx_messages < 3:
            wait_readable(gcs.fileno())
            routed += gcs.receive()
        assert [m.target.system_id for m in routed] == [1]
        assert gcs.relay(frame)
        msg, _ = ground.recv()
        assert msg.get_type() == "ATTITUDE"
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 1)
        assert gcs.send_solver_telemetry(5000, 0.12, 0.0, 0)
        msg, _ = ground.recv()
        assert msg.get_type() == "DEBUG_VECT"
        assert msg.x == pytest.approx(0.12)
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 191)
    finally:
        gcs.endpoint.close()
        ground.sock.close()


def test_a_resent_command_counts_its_confirmations_until_acknowledged(
    vehicle: tuple[Peer, VehicleLink],
) -> None:
    peer, link = vehicle
    confirmations = []
    for _ in range(3):
        link.send_arm(True)
        msg, _ = peer.recv()
        confirmations.append(msg.confirmation)
    link.request_message_interval(32, 50.0)  # another command (and params): its own count
    msg, _ = peer.recv()
    assert msg.confirmation == 0
    assert confirmations == [0, 1, 2]
    peer.send(mavlink2.MAVLink_command_ack_message(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0))
    receive_one(link)
    link.send_arm(True)  # a new request after the ACK starts again at 0
    msg, _ = peer.recv()
    assert msg.confirmation == 0
