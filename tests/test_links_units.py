"""Links, piece by piece: the URL parser, the stream parser, the reconnecting stream endpoints
(TCP against a local server, serial against a pty pair) and the emulator's serial pacing.

Every wait is bounded and sleeps in ``select`` on the endpoint's current descriptor (which is
its retry timer while the link is down), never in a blind sleep.
"""

from __future__ import annotations

import os
import random
import select
import socket
import time
import tty
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from offboard.errors import LinkError
from offboard.io.endpoint import Endpoint, open_endpoint
from offboard.io.link_url import (
    CLIENT_FORMS,
    SERVER_FORMS,
    PtyUrl,
    SerialUrl,
    TcpUrl,
    parse_link_url,
)
from offboard.io.stream import RETRY_S, StreamEndpoint
from offboard.io.udp import UdpEndpoint, UdpUrl
from offboard.mavlink.codec import StreamParser, new_mavlink
from sim.stream_links import PacedTx, TcpServerLink, telemetry_budget, telemetry_bytes_per_s


# ---------------------------------------------------------------------------- URLs
@pytest.mark.parametrize(
    ("url", "parsed"),
    [
        ("udpin:0.0.0.0:14550", UdpUrl("udpin", "0.0.0.0", 14550)),
        ("udp:127.0.0.1:0", UdpUrl("udpin", "127.0.0.1", 0)),
        ("udpout:10.0.0.2:14560", UdpUrl("udpout", "10.0.0.2", 14560)),
        ("tcp:127.0.0.1:5760", TcpUrl("tcp", "127.0.0.1", 5760)),
        ("serial:/dev/ttyAMA0:921600", SerialUrl("/dev/ttyAMA0", 921600)),
        (
            "serial:/dev/serial/by-path/pci-0000:00:14.0-usb-0:1:1.0-port0:57600",
            SerialUrl("/dev/serial/by-path/pci-0000:00:14.0-usb-0:1:1.0-port0", 57600),
        ),
    ],
)
def test_client_urls_parse(url: str, parsed: object) -> None:
    assert parse_link_url(url) == parsed


def test_server_urls_parse() -> None:
    assert parse_link_url("tcpin:127.0.0.1:0", SERVER_FORMS) == TcpUrl("tcpin", "127.0.0.1", 0)
    assert parse_link_url("pty:", SERVER_FORMS) == PtyUrl(921600)
    assert parse_link_url("pty:57600", SERVER_FORMS) == PtyUrl(57600)


@pytest.mark.parametrize(
    "url",
    [
        "x",
        "ftp:host:21",
        "tcp:127.0.0.1",
        "tcp:127.0.0.1:0",
        "tcp:127.0.0.1:http",
        "tcp::5760",
        "tcp:127.0.0.1:70000",
        "udpout:127.0.0.1:0",
        "serial:/dev/ttyUSB0",
        "serial:/dev/ttyUSB0:fast",
        "serial:/dev/ttyUSB0:0",
        "serial::57600",
        "tcpin:127.0.0.1:5760",  # a server form: the emulator's, not a client's
        "pty:",
    ],
)
def test_bad_client_urls_name_the_url_and_list_the_forms(url: str) -> None:
    with pytest.raises(LinkError) as caught:
        open_endpoint(url, 1, 191)
    text = str(caught.value)
    assert repr(url) in text
    for form in CLIENT_FORMS:
        assert form in text


def test_the_emulator_refuses_a_client_form() -> None:
    with pytest.raises(LinkError, match="tcpin:HOST:PORT"):
        parse_link_url("tcp:127.0.0.1:5760", SERVER_FORMS)


def test_open_endpoint_picks_the_endpoint_by_scheme() -> None:
    udp = open_endpoint("udpin:127.0.0.1:0", 1, 191)
    tcp = open_endpoint(f"tcp:127.0.0.1:{_free_port()}", 1, 191)  # nobody there: retrying
    try:
        assert isinstance(udp, UdpEndpoint)
        assert isinstance(tcp, StreamEndpoint)
        assert not tcp.peers
        assert tcp.send_bytes(b"\xfd") is False
        assert tcp.counters.tx_errors == 1
    finally:
        udp.close()
        tcp.close()


# ---------------------------------------------------------------------------- stream parser
def _frames(count: int, start_ms: int = 0) -> list[bytes]:
    mav = new_mavlink(1, 1)
    return [
        mav.attitude_encode(start_ms + i, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03).pack(mav)
        for i in range(count)
    ]


def _stamps(parsed_messages: Any) -> list[int]:
    return [int(m.time_boot_ms) for m in parsed_messages]


def test_stream_parser_frames_split_at_every_byte_boundary() -> None:
    stream = b"".join(_frames(3))
    for cut in range(len(stream) + 1):
        parser = StreamParser()
        first, second = parser.parse(stream[:cut]), parser.parse(stream[cut:])
        assert _stamps(first.messages + second.messages) == [0, 1, 2], cut
        assert not first.bad
        assert not second.bad
        assert parser.pending == 0


def test_stream_parser_byte_by_byte_and_many_per_read() -> None:
    stream = b"".join(_frames(20))
    parser = StreamParser()
    got: list[int] = []
    for i in range(len(stream)):
        got += _stamps(parser.parse(stream[i : i + 1]).messages)
    assert got == list(range(20))
    assert _stamps(StreamParser().parse(stream).messages) == list(range(20))


def test_stream_parser_counts_garbage_between_frames_once_per_stretch() -> None:
    a, b, c = _frames(3)
    parser = StreamParser()
    # a false start byte (0xfd, declaring 16 bytes) inside the garbage costs one byte
    parsed = parser.parse(b"\x00\x01noise" + a + b"\xfd\x10junk" + b + c + b"tail")
    assert _stamps(parsed.messages) == [0, 1, 2]
    assert len(parsed.bad) == 3  # before a, between a and b, the tail (no start byte in it)
    dropped = parser.bad_bytes
    more = parser.parse(b"\xfd" + _frames(1, 7)[0])  # a lone start byte, then a frame
    assert _stamps(more.messages) == [7]
    assert not more.bad  # the same stretch as the tail: no good frame came between them
    assert parser.bad_bytes == dropped + 1


def test_stream_parser_recovers_the_frame_after_a_truncated_one() -> None:
    a, b, c = _frames(3)
    parser = StreamParser()
    parsed = parser.parse(a[:17] + b + c)  # a lost its last bytes: its length swallows b's head
    assert _stamps(parsed.messages) == [1, 2]
    assert len(parsed.bad) == 1


def test_stream_parser_never_raises_on_random_bytes() -> None:
    rng = random.Random(1)
    good = b"".join(_frames(5))
    parser = StreamParser()
    seen = 0
    for _ in range(200):
        noise = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 80)))
        for chunk in (noise, good):
            parsed = parser.parse(chunk)
            seen += len(parsed.messages)
    assert seen >= 5 * 190  # at most a few frames swallowed by a false start in the noise


# ---------------------------------------------------------------------------- TCP endpoint
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for(endpoint: Endpoint, predicate: Any, timeout_s: float = 5.0) -> list[Any]:
    """Select on the endpoint's current descriptor and receive until ``predicate(received)``."""
    deadline = time.monotonic() + timeout_s
    received: list[Any] = []
    while time.monotonic() < deadline:
        select.select([endpoint.fileno()], [], [], min(0.2, deadline - time.monotonic()))
        received += endpoint.receive_timed()
        endpoint.send_bytes(b"")  # what the daemon's 1 Hz heartbeat does: notices a connect
        if predicate(received):
            return received
    raise TimeoutError(f"condition not met in {timeout_s} s; got {len(received)} messages")


def _readable(sock: socket.socket) -> bool:
    return bool(select.select([sock], [], [], 0.0)[0])


class Server:
    """A one-client TCP server on 127.0.0.1 (the emulator's tcpin, in miniature)."""

    def __init__(self, port: int = 0) -> None:
        self.listener = socket.socket()
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind(("127.0.0.1", port))
        self.listener.listen(1)
        self.port = int(self.listener.getsockname()[1])
        self.client: socket.socket | None = None

    def accept(self, timeout_s: float = 5.0) -> socket.socket:
        self.listener.settimeout(timeout_s)
        self.client, _ = self.listener.accept()
        return self.client

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        self.listener.close()


@pytest.fixture
def server() -> Iterator[Server]:
    s = Server()
    yield s
    s.close()


def test_tcp_endpoint_reassembles_frames_cut_across_writes(server: Server) -> None:
    endpoint = open_endpoint(f"tcp:127.0.0.1:{server.port}", 1, 191)
    try:
        client = server.accept()
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        stream = b"".join(_frames(10))
        for i in range(0, len(stream), 7):
            client.sendall(stream[i : i + 7])
        got = _wait_for(endpoint, lambda r: len(r) >= 10)
        assert [int(m.time_boot_ms) for m, _, _ in got] == list(range(10))
        assert all(arrival == read for _, arrival, read in got)  # a stream: arrival = read
        assert endpoint.counters.rx_bad == 0
        assert endpoint.send_bytes(_frames(1)[0])
        assert client.recv(100) == _frames(1)[0]
    finally:
        endpoint.close()


def test_tcp_endpoint_reconnects_after_the_server_goes_away(server: Server) -> None:
    endpoint = open_endpoint(f"tcp:127.0.0.1:{server.port}", 1, 191)
    try:
        client = server.accept()
        client.sendall(_frames(1)[0])
        _wait_for(endpoint, lambda r: len(r) >= 1)
        port = server.port
        server.close()  # the peer goes away (a crashed SITL)
        _wait_for(endpoint, lambda _: endpoint.counters.link_drops == 1)
        assert not endpoint.peers
        assert endpoint.send_bytes(_frames(1)[0]) is False  # dropped while down, counted
        errors = endpoint.counters.tx_errors
        assert errors >= 1
        down_at = time.monotonic()
        again = Server(port)  # it comes back on the same port
        again.listener.setblocking(False)
        try:
            _wait_for(endpoint, lambda _: _readable(again.listener), timeout_s=3 * RETRY_S + 1)
            client = again.accept()
            client.sendall(_frames(1, 100)[0])
            got = _wait_for(endpoint, lambda r: len(r) >= 1)
            assert int(got[0][0].time_boot_ms) == 100
            assert time.monotonic() - down_at < 3 * RETRY_S + 1
            assert endpoint.counters.link_reconnects == 1
            assert endpoint.counters.link_drops == 1
        finally:
            again.close()
    finally:
        endpoint.close()


def test_tcp_endpoint_while_nobody_listens_waits_on_its_retry_timer() -> None:
    endpoint = open_endpoint(f"tcp:127.0.0.1:{_free_port()}", 1, 191)
    try:
        start = time.monotonic()
        wakeups = 0
        while time.monotonic() - start < 2.5:
            readable, _, _ = select.select([endpoint.fileno()], [], [], 2.5)
            wakeups += bool(readable)
            endpoint.receive_timed()
        # per retry: the timer, then the connecting socket's refusal; not a busy loop
        assert 2 <= wakeups <= 2 * (2.5 / RETRY_S) + 2
        assert endpoint.counters.link_drops == 0
    finally:
        endpoint.close()


# ---------------------------------------------------------------------------- serial endpoint
class Pty:
    """A pty pair; the slave's path behind a symlink (as ``offboard-sim --pty-link`` does)."""

    def __init__(self, link: Path) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        temporary = link.with_name(link.name + ".new")
        temporary.symlink_to(os.ttyname(self.slave))
        temporary.replace(link)

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


def test_serial_endpoint_over_a_pty_and_its_return(tmp_path: Path) -> None:
    link = tmp_path / "vehicle.pty"
    pty = Pty(link)
    endpoint = open_endpoint(f"serial:{link}:921600", 1, 191)
    try:
        assert endpoint.peers == ((str(link), 921600),)
        stream = b"".join(_frames(4))
        os.write(pty.master, stream[:30])
        os.write(pty.master, stream[30:])
        got = _wait_for(endpoint, lambda r: len(r) >= 4)
        assert [int(m.time_boot_ms) for m, _, _ in got] == [0, 1, 2, 3]
        assert endpoint.send_bytes(_frames(1)[0])
        readable, _, _ = select.select([pty.master], [], [], 2.0)
        assert readable
        assert os.read(pty.master, 100) == _frames(1)[0]
        pty.close()  # the master closes: the slave hangs up
        _wait_for(endpoint, lambda _: endpoint.counters.link_drops == 1)
        assert endpoint.send_bytes(_frames(1)[0]) is False
        pty = Pty(link)  # a new pair behind the same path
        os.write(pty.master, _frames(1, 50)[0])  # waits in the slave until it is opened...
        got = _wait_for(endpoint, lambda _: endpoint.counters.link_reconnects == 1)
        os.write(pty.master, _frames(1, 60)[0])  # ... where the open flushes it
        got = _wait_for(endpoint, lambda r: len(r) >= 1)
        assert int(got[0][0].time_boot_ms) == 60
    finally:
        endpoint.close()
        pty.close()


def test_serial_device_missing_at_start_is_retried(tmp_path: Path) -> None:
    link = tmp_path / "later.pty"
    endpoint = open_endpoint(f"serial:{link}:57600", 1, 191)
    pty = None
    try:
        assert not endpoint.peers
        pty = Pty(link)
        _wait_for(endpoint, lambda _: bool(endpoint.peers), timeout_s=3 * RETRY_S + 1)
        assert endpoint.counters.link_drops == 0  # never up before: nothing was lost
    finally:
        endpoint.close()
        if pty is not None:
            pty.close()


# ---------------------------------------------------------------------------- pacing
def test_paced_line_releases_frames_at_the_baud_rate_and_drops_what_overflows() -> None:
    paced = PacedTx(57600, capacity_bytes=200)
    frame = b"x" * 40  # 40 bytes = 400 bits = 6.94 ms at 57600 baud
    assert all(paced.offer(frame, 0.0) for _ in range(5))
    assert not paced.offer(frame, 0.0)  # 240 > 200 bytes queued
    assert (paced.offered, paced.dropped) == (6, 1)
    byte_s = 10 / 57600
    assert paced.next_due_s() == pytest.approx(40 * byte_s)
    assert len(paced.due(40 * byte_s * 2.5)) == 2
    assert len(paced.due(40 * byte_s * 5)) == 3
    assert paced.next_due_s() is None
    assert paced.offer(frame, 1.0)  # an idle line starts afresh


def test_telemetry_fits_921600_with_a_wide_margin_and_not_57600_at_full_rates() -> None:
    need = telemetry_bytes_per_s(50.0, 50.0)  # ATTITUDE + LOCAL_POSITION_NED + ESC at 50 Hz
    assert need / (921600 / 10) < 0.1
    assert need / (57600 / 10) > 1.0
    assert telemetry_bytes_per_s(50.0, 0.0) / (57600 / 10) < 1.0  # without ESC_STATUS, barely
    line = telemetry_budget(57600, 50.0, 50.0)
    print(f"\n{telemetry_budget(921600, 50.0, 50.0)}\n{line}")
    assert "does NOT fit" in line


# ---------------------------------------------------------------------------- send backlog
class SlowTransport:
    """A transport whose kernel takes at most ``take`` bytes a write (0: a full buffer)."""

    def __init__(self) -> None:
        self.take = 1 << 20
        self.wire = bytearray()

    def open(self) -> bool:
        return True

    def connected(self) -> bool:
        return True

    def fileno(self) -> int:
        return 0

    def read(self, size: int) -> bytes:
        raise BlockingIOError

    def write(self, data: bytes) -> int:
        if self.take == 0:
            raise BlockingIOError
        n = min(self.take, len(data))
        self.wire += data[:n]
        return n

    def close(self) -> None:
        pass

    def peer(self) -> tuple[str, int]:
        return ("slow", 0)

    def local_port(self) -> int:
        return 0


def test_a_slow_stream_keeps_frames_whole_and_drops_what_does_not_fit() -> None:
    transport = SlowTransport()
    endpoint = StreamEndpoint(SerialUrl("/dev/slow", 57600), transport, 1, 191)
    try:
        frames = _frames(200)
        transport.take = 13  # partial writes: the rest waits, in order
        assert all(endpoint.send_bytes(f) for f in frames[:5])
        transport.take = 0  # the line stops taking bytes: the backlog fills, then drops
        sent = [endpoint.send_bytes(f) for f in frames[5:]]
        assert not all(sent)
        assert endpoint.counters.tx_errors == sent.count(False)
        transport.take = 1 << 20
        assert endpoint.send_bytes(frames[0])  # the backlog drains first
        parsed = StreamParser().parse(bytes(transport.wire))
        assert not parsed.bad  # never a frame cut by a drop
        kept = [0, 1, 2, 3, 4] + [5 + i for i, ok in enumerate(sent) if ok] + [0]
        assert _stamps(parsed.messages) == kept
    finally:
        endpoint.close()


def test_the_emulator_tcp_server_takes_a_new_client_in_place_of_the_old() -> None:
    link = TcpServerLink(TcpUrl("tcpin", "127.0.0.1", 0))
    first = socket.create_connection(("127.0.0.1", link.port), timeout=2)
    second = None
    try:
        select.select(link.filenos(), [], [], 2.0)
        assert link.receive() == []
        assert link.clients == 1
        second = socket.create_connection(("127.0.0.1", link.port), timeout=2)
        select.select(link.filenos()[:1], [], [], 2.0)
        link.receive()
        assert link.clients == 2
        assert first.recv(10) == b""  # the old client was closed
        link.send(_frames(1)[0])
        assert second.recv(100) == _frames(1)[0]
    finally:
        first.close()
        if second is not None:
            second.close()
        link.close()
