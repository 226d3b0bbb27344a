"""The mission protocol over real UDP loopback: MissionServer (the endpoint the daemon
embeds) on an ephemeral port, driven by our client in-process and by the CLI as a process."""

from __future__ import annotations

import math
import select
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from offboard.config import Config, MissionConfig
from offboard.core.mission import items as it
from offboard.core.mission.persistence import MemoryMissionStore
from offboard.core.mission.service import MissionService
from offboard.daemon.mission_endpoint import MissionServer
from offboard.io.mission_store import MissionStore
from offboard.mission.client import MissionClient, MissionRejectedError, TransferTimeoutError
from offboard.mission.files import load_items

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "config" / "missions"


def make_config(store: Path, **mission: object) -> Config:
    fields = {"storage_path": str(store), "item_timeout_s": 0.25, "max_retries": 5, **mission}
    return Config().replace(mission=replace(MissionConfig(), **fields))


class Host:
    """A MissionServer with a service over ``store``; the vehicle hovers at 10 m."""

    def __init__(self, store: Path, **mission: object) -> None:
        config = make_config(store, **mission)
        self.service = MissionService(config, time.monotonic(), MissionStore.for_config(config))
        t0 = time.monotonic()
        state = np.zeros(12)
        state[4] = 10.0
        self.server = MissionServer(
            self.service,
            "udpin:127.0.0.1:0",
            flight=lambda: (time.monotonic() - t0, state),
        ).start()
        self.url = f"udpout:127.0.0.1:{self.server.port}"

    def stop(self) -> None:
        self.server.stop()


@pytest.fixture
def host(tmp_path: Path) -> Iterator[Host]:
    h = Host(tmp_path / "mission.json")
    yield h
    h.stop()


def client(url: str) -> MissionClient:
    return MissionClient(url, timeout_s=0.3, retries=5)


def mixed_mission() -> list[it.RawItem]:
    items = [
        it.RawItem(0, it.FRAME_LOCAL_NED, it.CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, math.nan, 0, 0, -10),
        it.raw_waypoint(1, 5.0, 0.0, -10.0, hold_s=1.0, acceptance_radius_m=0.3, yaw_deg=90),
        it.RawItem(2, it.FRAME_MISSION, it.CMD_DO_CHANGE_SPEED, 0, 1, 1, 1.5, -1, 0, 0, 0, 0),
        it.raw_waypoint(3, 1.25, -2.5, -2.0, frame=it.FRAME_LOCAL_OFFSET_NED),
        it.raw_helix(4, (-2.0, 0.0, -10.0), 2.0, 0.2, 0.2, 31.4),
        it.RawItem(5, it.FRAME_LOCAL_NED, it.CMD_NAV_LAND, 0, 1, 0, 0, 0, math.nan, 0, 0, 0.0),
    ]
    return items


def same(a: list[it.RawItem], b: list[it.RawItem] | tuple[it.RawItem, ...]) -> bool:
    return len(a) == len(b) and all(x.same_content(y) for x, y in zip(a, b, strict=True))


def test_upload_then_download_returns_identical_items(host: Host) -> None:
    raw = mixed_mission()
    with client(host.url) as gcs:
        report = gcs.upload(raw)
        got = gcs.download()
    assert report.count == len(raw)
    assert report.resent == 0
    assert same(raw, got)
    with host.server.lock:
        assert host.service.mission.count == len(raw)


class DroppingRelay:
    """UDP relay client <-> server that drops the first datagram carrying a message of type
    ``drop_type`` (with ``seq`` == ``drop_seq`` unless None), going ``up`` (to the server)
    or ``down`` (to the client)."""

    def __init__(
        self,
        server_port: int,
        drop_seq: int | None,
        drop_type: str = "MISSION_ITEM_INT",
        direction: str = "up",
    ) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.connect(("127.0.0.1", server_port))
        self.drop_seq = drop_seq
        self.drop_type = drop_type
        self.direction = direction
        self.dropped = 0
        self._client: tuple[str, int] | None = None
        self._parsers = {"up": mavlink2.MAVLink(None), "down": mavlink2.MAVLink(None)}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.front.getsockname()[1]}"

    def _run(self) -> None:
        while not self._stop.is_set():
            readable, _, _ = select.select([self.front, self.back], [], [], 0.05)
            if self.front in readable:
                data, self._client = self.front.recvfrom(65535)
                if not self._drop("up", data):
                    self.back.send(data)
            if self.back in readable:
                data = self.back.recv(65535)
                if self._client is not None and not self._drop("down", data):
                    self.front.sendto(data, self._client)

    def _drop(self, direction: str, data: bytes) -> bool:
        msgs = self._parsers[direction].parse_buffer(data) or []
        if self.dropped or direction != self.direction:
            return False
        for m in msgs:
            if m.get_type() == self.drop_type and self.drop_seq in (None, getattr(m, "seq", None)):
                self.dropped += 1
                return True
        return False

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.front.close()
        self.back.close()


@pytest.mark.parametrize(
    ("drop_type", "drop_seq", "direction"),
    [
        ("MISSION_ITEM_INT", 2, "up"),  # the daemon re-requests item 2 after its timeout
        ("MISSION_REQUEST_INT", 2, "down"),  # the GCS re-sends item 1; item 2 re-requested
        ("MISSION_ACK", None, "down"),  # the GCS re-sends the last item; the ACK is repeated
    ],
)
def test_a_dropped_datagram_forces_a_retry_and_the_upload_completes(
    host: Host, drop_type: str, drop_seq: int | None, direction: str
) -> None:
    relay = DroppingRelay(host.server.port, drop_seq, drop_type, direction)
    try:
        raw = load_items(MISSIONS / "square.yaml")
        with client(relay.url) as gcs:
            report = gcs.upload(raw)
            got = gcs.download()
    finally:
        relay.close()
    print(f"\nupload, one {drop_type} dropped: {report.duration_s * 1000:.0f} ms")
    assert relay.dropped == 1
    with host.server.lock:
        server_retries = host.service.protocol.retries_sent
    assert report.resent + server_retries >= 1  # somebody re-sent, as the spec wants
    if drop_type == "MISSION_ACK":
        assert report.resent >= 1  # only the GCS can notice a lost final ACK
    assert same(raw, got)
    assert report.duration_s < 3.0


@pytest.mark.parametrize(
    ("seq", "change", "code"),
    [
        (1, {"param1": math.nan}, it.MISSION_INVALID_PARAM1),
        (2, {"x": it.local_xy(300.0)}, it.MISSION_INVALID_PARAM5_X),
        (0, {"command": mavlink2.MAV_CMD_NAV_LOITER_UNLIM}, it.MISSION_UNSUPPORTED),
        (3, {"frame": mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT}, it.MISSION_UNSUPPORTED_FRAME),
        (2, {"seq": 3}, it.MISSION_INVALID_SEQUENCE),
    ],
)
def test_bad_missions_are_rejected_with_their_code_and_the_old_one_is_kept(
    host: Host, seq: int, change: dict[str, object], code: int
) -> None:
    good = load_items(MISSIONS / "square.yaml")
    bad = load_items(MISSIONS / "square.waypoints")
    bad[seq] = replace(bad[seq], **change)  # type: ignore[arg-type]
    with client(host.url) as gcs:
        gcs.upload(good)
        with pytest.raises(MissionRejectedError) as err:
            gcs.upload(bad)
        assert err.value.result == code
        assert err.value.seq == seq
        assert same(good, gcs.download())


def test_too_many_items_are_no_space(tmp_path: Path) -> None:
    h = Host(tmp_path / "m.json", max_items=3)
    try:
        with client(h.url) as gcs, pytest.raises(MissionRejectedError) as err:
            gcs.upload(load_items(MISSIONS / "square.yaml"))
        assert err.value.result == it.MISSION_NO_SPACE
    finally:
        h.stop()


def test_a_restart_restores_the_mission_from_disk(tmp_path: Path) -> None:
    store = tmp_path / "mission.json"
    raw = mixed_mission()
    first = Host(store)
    try:
        with client(first.url) as gcs:
            gcs.upload(raw)
    finally:
        first.stop()
    second = Host(store)
    try:
        assert second.service.restore_problem is None
        with client(second.url) as gcs:
            assert same(raw, gcs.download())
            status = gcs.status()
        assert status.total == len(raw)
        assert status.mission_state == 2  # MISSION_STATE_NOT_STARTED
    finally:
        second.stop()


def test_start_and_the_mission_current_stream(host: Host) -> None:
    with client(host.url) as gcs:
        gcs.upload(load_items(MISSIONS / "square.yaml"))
        assert gcs.command(300, [0, 0]) == 0
        status = gcs.status()
    assert status.mission_state == 3  # ACTIVE
    assert status.total == 4


def run_cli(*args: str, timeout_s: float = 20.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "offboard.mission.cli", "mission", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=ROOT,
        check=False,
    )


def test_cli_uploads_yaml_and_wpl_and_reports_refusals_with_exit_codes(
    host: Host, tmp_path: Path
) -> None:
    ok = run_cli("upload", str(MISSIONS / "square.waypoints"), "--connect", host.url)
    assert ok.returncode == 0, ok.stderr
    assert "uploaded 4 items" in ok.stdout
    assert "upload 4/4 items" in ok.stderr
    helix = run_cli(
        "helix", "--radius", "2", "--omega", "0.2", "--climb-rate", "0.2", "--duration", "31.4",
        "--connect", host.url,
    )  # fmt: skip
    assert helix.returncode == 0, helix.stderr
    out = tmp_path / "down.waypoints"
    down = run_cli("download", "--connect", host.url, "--output", str(out))
    assert down.returncode == 0, down.stderr
    (helix_item,) = load_items(out)
    assert helix_item.command == it.CMD_HELIX
    assert helix_item.param1 == pytest.approx(2.0)
    far = run_cli(
        "helix", "--radius", "500", "--omega", "0.2", "--climb-rate", "0", "--duration", "5",
        "--connect", host.url,
    )  # fmt: skip
    assert far.returncode == 3
    assert "item 0" in far.stderr
    assert "MAV_MISSION_INVALID_PARAM5_X" in far.stderr
    broken = tmp_path / "broken.yaml"
    broken.write_text("items:\n  - waypoint: {north_m: 1, altitude_m: 10}\n", encoding="utf-8")
    bad_file = run_cli("upload", str(broken), "--connect", host.url)
    assert bad_file.returncode == 5
    assert "item 0" in bad_file.stderr
    assert "east_m" in bad_file.stderr


def test_cli_times_out_with_its_own_exit_code() -> None:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    try:  # a bound socket that never answers
        silent = run_cli("status", "--connect", f"udpout:127.0.0.1:{port}", "--timeout", "0.2")
        clear = run_cli(
            "clear", "--connect", f"udpout:127.0.0.1:{port}", "--timeout", "0.2", "--retries", "1"
        )
    finally:
        probe.close()
    assert silent.returncode == 4
    assert clear.returncode == 4
    assert "timeout" in clear.stderr


def test_deprecated_float_messages_are_answered_in_kind(host: Host) -> None:
    """MISSION_ITEM (float x/y, local metres) uploads and MISSION_REQUEST downloads."""
    with client(host.url) as gcs:
        mav, t = gcs.mav, (1, 191)
        gcs.heartbeat()
        gcs.send(mav.mission_count_encode(*t, 2, 0))
        for seq in range(2):
            request = gcs.receive(("MISSION_REQUEST_INT",), time.monotonic() + 2.0)
            assert request is not None
            assert request.seq == seq
            fields = (seq, it.FRAME_LOCAL_NED, it.CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0)
            position = (math.nan, 2.5 * (seq + 1), -1.25, -10.0, 0)
            gcs.send(mav.mission_item_encode(*t, *fields, *position))
        ack = gcs.receive(("MISSION_ACK",), time.monotonic() + 2.0)
        assert ack is not None
        assert ack.type == it.MISSION_ACCEPTED
        gcs.send(mav.mission_request_encode(*t, 1, 0))
        item = gcs.receive(("MISSION_ITEM",), time.monotonic() + 2.0)
        assert item is not None
        assert (item.x, item.y, item.z) == pytest.approx((5.0, -1.25, -10.0))
        as_int = gcs.download()[1]
    assert (as_int.x, as_int.y) == (50000, -12500)


def test_transfer_times_of_a_long_mission(host: Host) -> None:
    """200 waypoints up and down over loopback (figures printed with ``-s``)."""
    raw = [it.raw_waypoint(i, (i % 20) * 1.0, (i // 20) * 1.0, -10.0) for i in range(200)]
    with client(host.url) as gcs:
        t0 = time.monotonic()
        report = gcs.upload(raw)
        t1 = time.monotonic()
        got = gcs.download()
        t2 = time.monotonic()
    print(
        f"\n200-item mission: upload {(t1 - t0) * 1000:.0f} ms, download {(t2 - t1) * 1000:.0f} ms"
    )
    assert report.resent == 0
    assert same(raw, got)
    assert t2 - t0 < 10.0


def test_cli_watch_follows_a_mission_to_completion(tmp_path: Path) -> None:
    """A service whose vehicle follows the reference exactly; ``watch`` prints the events."""
    service = MissionService(
        make_config(tmp_path / "m.json"), time.monotonic(), MemoryMissionStore()
    )
    t0 = time.monotonic()
    state = np.zeros(12)
    state[4] = 10.0

    def flight() -> tuple[float, np.ndarray]:
        t = time.monotonic() - t0
        rows = service.preview(t - 0.05, 1, 0.05)
        if rows is not None:
            state[0], state[2], state[4] = rows[0, 0], rows[0, 1], rows[0, 2]
        return t, state

    server = MissionServer(service, "udpin:127.0.0.1:0", flight=flight).start()
    url = f"udpout:127.0.0.1:{server.port}"
    try:
        short = [it.raw_waypoint(0, 0.0, 0.0, -10.0), it.raw_waypoint(1, 0.2, 0.0, -10.0)]
        with client(url) as gcs:
            gcs.upload(short)
        # The mission takes ~1.7 s: start it once the watch is listening (its first line).
        watch = subprocess.Popen(
            [sys.executable, "-m", "offboard.mission.cli", "mission", "watch", "--connect", url],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        try:
            assert watch.stdout is not None
            first = watch.stdout.readline()  # bounded: watch gives up after 10 s of silence
            with client(url) as gcs:
                gcs.command(300, [0, 0])
            rest, err = watch.communicate(timeout=20.0)
        finally:
            watch.kill()
            watch.wait()
    finally:
        server.stop()
    assert watch.returncode == 0, err
    assert first == "item 0/2, not started\n"
    lines = rest.splitlines()
    assert "item 1 reached" in lines
    assert lines[-1] == "mission complete"
    assert lines[-2] == "item 1/2, complete"


class WrongSeqDaemon:
    """A misbehaving daemon: answers every item request with item 5 of a 1-item mission."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.mav = mavlink2.MAVLink(None, 1, 191)
        self.parser = mavlink2.MAVLink(None, 1, 191)
        self.stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.sock.getsockname()[1]}"

    def _run(self) -> None:
        while not self.stop:
            try:
                data, peer = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() == "MISSION_REQUEST_LIST":
                    reply = mavlink2.MAVLink_mission_count_message(255, 190, 1, 0)
                elif msg.get_type() == "MISSION_REQUEST_INT":
                    reply = mavlink2.MAVLink_mission_item_int_message(
                        255, 190, 5, 1, 16, 0, 1, 0, 0, 0, 0, 0, 0, -100000, 0
                    )
                else:
                    continue
                self.sock.sendto(reply.pack(self.mav), peer)

    def close(self) -> None:
        self.stop = True
        self.thread.join(2.0)
        self.sock.close()


def test_a_download_answered_with_the_wrong_items_gives_up() -> None:
    daemon = WrongSeqDaemon()
    try:
        with client(daemon.url) as c:
            started = time.monotonic()
            with pytest.raises(TransferTimeoutError, match="other than 0"):
                c.download()
            assert time.monotonic() - started < 5.0
    finally:
        daemon.close()


def test_plan_ids_travel_as_mavlink2_extensions_old_parsers_still_read(host: Host) -> None:
    raw = mixed_mission()
    with client(host.url) as gcs:
        first = gcs.upload(raw)
        again = gcs.upload(raw[:3])
    with host.server.lock:
        stored_id = host.service.mission.opaque_id
    assert first.opaque_id is not None
    assert first.opaque_id != 0
    assert again.opaque_id == stored_id  # the ACK names the plan now in force
    assert again.opaque_id != first.opaque_id  # and it changes with the plan
    # On the wire: a raw MISSION_REQUEST_LIST, then the daemon's MISSION_COUNT, parsed by a
    # plain pymavlink that knows no opaque_id: the frame still decodes, the id rides behind.
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(2.0)
    mav = mavlink2.MAVLink(None, 255, 190)
    try:
        request = mavlink2.MAVLink_mission_request_list_message(1, 191, 0)
        sock.sendto(request.pack(mav), ("127.0.0.1", host.server.port))
        for _ in range(20):
            msgs = mav.parse_buffer(sock.recv(65535)) or []
            count = next((m for m in msgs if m.get_type() == "MISSION_COUNT"), None)
            if count is not None:
                break
        assert count is not None
        assert count.count == 3
        frame = bytes(count.get_msgbuf())
        payload = frame[10 : 10 + frame[1]]
        assert len(payload) > count.unpacker.size  # the extension bytes are there
        tail = payload[count.unpacker.size :].ljust(4, b"\0")
        assert int.from_bytes(tail[:4], "little") == stored_id
    finally:
        sock.close()
