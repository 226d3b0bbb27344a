"""The kernel's transmit stamps of the vehicle link's commands (offboard.io.departure)."""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Iterator

import pytest

from offboard.io import departure
from offboard.io.udp import UdpEndpoint
from offboard.mavlink.codec import ActuatorTarget
from offboard.mavlink.messages import Peer


@pytest.fixture
def pair() -> Iterator[tuple[UdpEndpoint, UdpEndpoint]]:
    vehicle = UdpEndpoint("udpin:127.0.0.1:0", 1, 1)
    daemon = UdpEndpoint(f"udpout:127.0.0.1:{vehicle.local_port}", 1, 191, departure_stamps=True)
    yield vehicle, daemon
    daemon.close()
    vehicle.close()


def _command(daemon: UdpEndpoint) -> ActuatorTarget:
    return ActuatorTarget(daemon.identity, Peer(1, 1), 1_000, 0, (0.5,) * 8)


def _readable(sock_owner: UdpEndpoint) -> bool:
    return bool(select.select([sock_owner.fileno()], [], [], 0.0)[0])


def test_a_command_departs_before_the_send_returns_and_before_it_arrives(
    pair: tuple[UdpEndpoint, UdpEndpoint],
) -> None:
    vehicle, daemon = pair
    assert daemon.departure_stamps  # (Linux: the kernel stamps loopback datagrams)
    for _ in range(20):
        before_ns = time.time_ns()
        departed_ns = daemon.send_timed(_command(daemon))
        returned_ns = time.time_ns()
        assert departed_ns is not None
        assert before_ns <= departed_ns <= returned_ns
        assert select.select([vehicle.fileno()], [], [], 1.0)[0]
        [(msg, arrival_ns, _)] = vehicle.receive_timed()
        assert msg.get_type() == "SET_ACTUATOR_CONTROL_TARGET"
        assert departed_ns <= arrival_ns  # the vehicle's kernel stamp of the same datagram


def test_no_stamp_is_left_to_wake_select(pair: tuple[UdpEndpoint, UdpEndpoint]) -> None:
    vehicle, daemon = pair
    daemon.send_timed(_command(daemon))
    daemon.send(_command(daemon))  # (an unstamped send asks for nothing)
    assert not _readable(daemon)
    with pytest.raises(BlockingIOError):
        daemon._sock.recvmsg(1, 512, socket.MSG_ERRQUEUE)
    # A stamp left over (as a late driver stamp would be) is drained by the next receive:
    daemon._sock.sendmsg([b"\xfd"], departure.STAMP_REQUEST, 0, ("127.0.0.1", vehicle.local_port))
    assert _readable(daemon)
    assert daemon.receive_timed() == []
    assert not _readable(daemon)


def test_received_states_keep_their_kernel_arrival_stamp(
    pair: tuple[UdpEndpoint, UdpEndpoint],
) -> None:
    vehicle, daemon = pair
    daemon.send_timed(_command(daemon))  # (the vehicle learns where the daemon is)
    vehicle.receive_timed()
    vehicle.send(ActuatorTarget(vehicle.identity, Peer(1, 191), 2_000, 0, (0.1,) * 8))
    time.sleep(0.01)  # (arrival 10 ms before the read, measured by the kernel)
    [(_, arrival_ns, read_ns)] = daemon.receive_timed()
    assert read_ns - arrival_ns >= 5_000_000


def test_without_stamps_the_departure_is_when_the_send_returned() -> None:
    vehicle = UdpEndpoint("udpin:127.0.0.1:0", 1, 1)
    daemon = UdpEndpoint(f"udpout:127.0.0.1:{vehicle.local_port}", 1, 191)
    try:
        assert not daemon.departure_stamps
        before_ns = time.time_ns()
        departed_ns = daemon.send_timed(_command(daemon))
        assert departed_ns is not None
        assert before_ns <= departed_ns <= time.time_ns()
        assert not _readable(daemon)
    finally:
        daemon.close()
        vehicle.close()


def test_a_stamp_left_over_is_not_taken_for_the_next_commands_departure(
    pair: tuple[UdpEndpoint, UdpEndpoint],
) -> None:
    """The queue is not drained before a command goes (one system call less on the latency
    path): an earlier frame's stamp still there is read past, never returned."""
    vehicle, daemon = pair
    daemon._sock.sendmsg([b"\xfd"], departure.STAMP_REQUEST, 0, ("127.0.0.1", vehicle.local_port))
    time.sleep(0.002)
    before_ns = time.time_ns()
    departed_ns = daemon.send_timed(_command(daemon))
    assert departed_ns is not None
    assert before_ns <= departed_ns <= time.time_ns()
    assert not _readable(daemon)  # (both stamps read)
