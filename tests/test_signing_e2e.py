"""MAVLink 2 signing end to end: ``offboard run`` and ``offboard-sim serve`` as processes over
loopback UDP, both links signed.

* a signed lockstep flight flies;
* with signing on, unsigned, wrongly signed and replayed packets of every kind (vehicle state,
  COMMAND_LONG arm / land, a mission upload, PARAM_SET, SETUP_SIGNING) are all refused: each
  is counted once by the daemon's signing counters and none takes effect (no ACK, no reply,
  no mission or parameter file, the vehicle stays disarmed); the signed ground station gets
  its answers;
* a signed frame recorded before a restart and replayed after it is refused, and our
  signing timestamp goes on from where it was;
* ``offboard mission upload --signing-key`` works, without the key it is refused;
* a key readable by others is refused at start, naming the key and the path;
* SETUP_SIGNING: refused unsigned, from an unauthorised sysid, with an all-zero key and while
  armed; accepted from a signed, authorised GCS: the new key is stored (0600) and in force.
"""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import struct
import subprocess
import sys
import time
from collections import deque
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from offboard.config import Config
from offboard.config.schema import StepConfig
from offboard.errors import ConfigError
from offboard.io.signing_store import read_key, write_key
from offboard.io.udp import UdpEndpoint
from offboard.mavlink.codec import Encoder, MavlinkMessage, frame_of, is_signed
from offboard.mavlink.signing import LinkSigning, timestamp_of_unix_ns
from offboard.mission.client import MissionClient, TransferTimeoutError
from offboard.mission.files import load_items
from offboard_tools.sitl import fly_sitl
from sim.serve import emulator_signing
from tests.loop_harness import Proc, json_event, start_emulator, summary_of, write_config

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable
GCS_KEY = bytes(range(32))
VEHICLE_KEY = bytes(range(100, 132))
WRONG_KEY = bytes(32 * [7])
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_NAV_LAND = 21
MAV_RESULT_ACCEPTED = 0
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_PARAM_TYPE_REAL32 = 9


def _key(path: Path, key: bytes) -> Path:
    write_key(path, key)
    return path


def _now() -> int:
    return timestamp_of_unix_ns(time.time_ns())


class Ground:
    """A signed ground station (sysid 255) on the daemon's GCS link, plus a raw socket that
    sends crafted bytes (unsigned, wrongly signed, replayed) from another port."""

    def __init__(self, port: int, key: bytes, link_id: int = 7) -> None:
        self.signing = LinkSigning(key, link_id)
        self.link = UdpEndpoint(f"udpout:127.0.0.1:{port}", 255, 190, signing=self.signing)
        self.encoder = Encoder(255, 190)
        self.raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.raw.bind(("127.0.0.1", 0))
        self.raw.setblocking(False)
        self.replayer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        """Sends genuine signed frames (a recording) from a port of its own."""
        self.to = ("127.0.0.1", port)
        self.texts: list[str] = []
        self.inbox: deque[MavlinkMessage] = deque()

    def close(self) -> None:
        self.link.close()
        self.raw.close()
        self.replayer.close()

    def frame(self, msg: MavlinkMessage) -> bytes:
        """``msg`` packed, unsigned."""
        return self.encoder.pack_mavlink(msg)

    def signed(self, msg: MavlinkMessage, key: bytes | None = None, stamp: int = 0) -> bytes:
        """``msg`` signed: with our stream's state (a recording of what we send), or with
        ``key`` at ``stamp`` (a forgery or an old frame)."""
        if key is None:
            out = self.signing.sign(self.frame(msg), _now())
        else:
            out = LinkSigning(key, self.signing.link_id).sign(self.frame(msg), stamp)
        assert out is not None
        return out

    def inject(self, data: bytes) -> None:
        self.raw.sendto(data, self.to)

    def replay(self, data: bytes) -> None:
        self.replayer.sendto(data, self.to)

    def raw_heard(self) -> int:
        """Datagrams the raw socket got (the daemon answers nobody it did not admit)."""
        count = 0
        while True:
            try:
                self.raw.recv(65535)
            except BlockingIOError:
                return count
            count += 1

    def wait(self, kind: str, timeout_s: float, send_heartbeat: bool = True) -> MavlinkMessage:
        """The next message of ``kind`` (every one received was verified signed)."""
        deadline = time.monotonic() + timeout_s
        next_beat = 0.0
        while time.monotonic() < deadline:
            if send_heartbeat and time.monotonic() >= next_beat:
                self.link.send_mavlink(self.link.mav.heartbeat_encode(6, 8, 0, 0, 4))
                next_beat = time.monotonic() + 0.5
            for msg, _, _ in self.link.receive_timed():
                assert is_signed(msg), msg.get_type()
                if msg.get_type() == "STATUSTEXT":
                    self.texts.append(str(msg.text))
                self.inbox.append(msg)
            while self.inbox:
                msg = self.inbox.popleft()
                if msg.get_type() == kind:
                    return msg
            time.sleep(0.01)
        raise TimeoutError(f"no {kind} (texts: {self.texts})")

    def text(self, needle: str, timeout_s: float = 5.0) -> str:
        deadline = time.monotonic() + timeout_s
        while not any(needle in t for t in self.texts):
            self.wait("STATUSTEXT", max(0.05, deadline - time.monotonic()))
        return next(t for t in self.texts if needle in t)


def _attacks(g: Ground, messages: list[MavlinkMessage]) -> tuple[int, int, int]:
    """Every message unsigned, signed with a wrong key, and replayed (signed with the right
    key at a timestamp not newer than the stream's last, and more than a minute old from a
    new link id); returns how many of each were sent."""
    last = g.signed(g.link.mav.heartbeat_encode(6, 8, 0, 0, 4))
    g.replay(last)  # genuine: the stream's last timestamp is now this one
    old = int.from_bytes(last[-12:-6], "little")
    stale = LinkSigning(GCS_KEY, 99)
    for msg in messages:
        g.inject(g.frame(msg))
        g.inject(g.signed(msg, WRONG_KEY, _now()))
        g.inject(g.signed(msg, GCS_KEY, old))
        frame = stale.sign(g.frame(msg), _now() - 61 * 100_000)
        assert frame is not None
        g.inject(frame)
    return len(messages), len(messages), 2 * len(messages)


def _daemon(config: Path, log_dir: Path, vehicle_port: int, *extra: str) -> Proc:
    argv = [PYTHON, "-m", "offboard.daemon.run", "--config", str(config), "--log-dir"]
    argv += [str(log_dir), "--vehicle-url", f"udpout:127.0.0.1:{vehicle_port}", *extra]
    env = dict(os.environ)
    env.pop("NOTIFY_SOCKET", None)
    return Proc(argv, env=env)


def _ports(daemon: Proc) -> tuple[int, int]:
    line = daemon.stderr.wait_for(lambda s: (json_event(s) or {}).get("msg") == "starting", 20)
    event = json_event(line) or {}
    return int(event["vehicle_port"]), int(event["gcs_port"])


def _config(tmp: Path, **link: Any) -> Path:
    sections = {
        "link": {"gcs_url": "udpin:127.0.0.1:0", **link},
        "mission": {"storage_path": str(tmp / "store" / "mission.json")},
    }
    return write_config(tmp / "offboard.yaml", sections)


def _signing(key_file: Path) -> dict[str, Any]:
    return {"key_file": str(key_file)}


@pytest.fixture
def procs() -> Iterator[list[Proc]]:
    started: list[Proc] = []
    yield started
    for proc in reversed(started):
        proc.stop(5.0)


def test_a_signed_lockstep_flight_flies(tmp_path: Path) -> None:
    key = _key(tmp_path / "vehicle.key", VEHICLE_KEY)
    base = Config()
    config = base.replace(
        reference=dataclasses.replace(
            base.reference,
            kind="steps",
            position_m=(0.0, 0.0, 10.0),
            steps=(StepConfig(1.0, "x", 2.0),),
        )
    )
    started = time.monotonic()
    result = fly_sitl(config, 6.0, workdir=tmp_path, after_s=0.0, timeout_s=60, signing_key=key)
    wall_s = time.monotonic() - started
    s = result.summary
    print(
        f"\nsigned lockstep flight: {wall_s:.2f} s wall for 6 s, latency p50"
        f" {s['latency_p50_ms']} p99 {s['latency_p99_ms']} ms"
    )
    assert s["commanded_ticks"] >= 0.95 * 6.0 / 0.05
    assert abs(result.metrics["final_position_m"][0] - 2.0) < 0.2  # it flew the step
    refused = ("rx_unsigned", "rx_bad_signature", "rx_replayed")
    assert all(s["counters"][f"vehicle_{name}"] == 0 for name in refused)
    emulator_err = (tmp_path / "emulator.err").read_text(encoding="utf-8")
    assert "signing refused unsigned 0 / bad signature 0 / replayed 0" in emulator_err
    saved = json.loads((tmp_path / "signing-vehicle.json").read_text(encoding="utf-8"))
    assert saved["timestamp"] > 0
    assert saved["streams"]  # the emulator's stream, persisted


def _record_vehicle(port: int, seconds: float) -> list[bytes]:
    """Signed ATTITUDE / LOCAL_POSITION_NED frames of the emulator, as anyone on its network
    could record them (we ask it for telemetry with a signed HEARTBEAT)."""
    listener = UdpEndpoint(
        f"udpout:127.0.0.1:{port}", 255, 195, signing=LinkSigning(VEHICLE_KEY, 3)
    )
    frames: list[bytes] = []
    try:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            listener.send_mavlink(listener.mav.heartbeat_encode(6, 8, 0, 0, 4))
            time.sleep(0.05)
            for msg, _, _ in listener.receive_timed():
                if msg.get_type() in ("ATTITUDE", "LOCAL_POSITION_NED") and is_signed(msg):
                    frames.append(frame_of(msg))
    finally:
        listener.close()
    return frames


def test_unsigned_wrongly_signed_and_replayed_packets_of_every_kind_are_refused(
    tmp_path: Path, procs: list[Proc]
) -> None:
    vkey = _key(tmp_path / "vehicle.key", VEHICLE_KEY)
    gkey = _key(tmp_path / "gcs.key", GCS_KEY)
    emulator, emulator_port = start_emulator(
        lockstep=False, extra=("--signing-key", str(vkey), "--initial", "ground")
    )
    procs.append(emulator)
    config = _config(tmp_path, gcs_signing=_signing(gkey), vehicle_signing=_signing(vkey))
    daemon = _daemon(config, tmp_path / "logs", emulator_port, "--no-arm", "--max-wall", "60")
    procs.append(daemon)
    vehicle_port, gcs_port = _ports(daemon)
    g = Ground(gcs_port, GCS_KEY)
    try:
        g.wait("HEARTBEAT", 15.0)  # signed both ways
        mav = g.link.mav
        kinds = [
            mav.command_long_encode(1, 191, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
            mav.command_long_encode(1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
            mav.command_long_encode(1, 191, MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0),
            mav.mission_count_encode(1, 191, 1, 0),
            mav.mission_item_int_encode(1, 191, 0, 1, 16, 0, 1, 0, 0, 0, 0, 0, 0, -10.0, 0),
            mav.mission_clear_all_encode(1, 191, 0),
            mav.param_set_encode(1, 191, b"SAF_FENCE_R", 42.0, MAV_PARAM_TYPE_REAL32),
            mav.setup_signing_encode(1, 191, list(WRONG_KEY), 0),
        ]
        unsigned, bad, replayed = _attacks(g, kinds)
        # a real recording replayed: a signed PARAM_SET, accepted, then a newer one, then the
        # first again (refused: the value stays the newer one)
        first = g.signed(mav.param_set_encode(1, 191, b"SAF_FENCE_R", 60.0, 9))
        g.replay(first)
        g.link.send_mavlink(mav.param_set_encode(1, 191, b"SAF_FENCE_R", 70.0, 9))
        deadline = time.monotonic() + 5.0
        while g.wait("PARAM_VALUE", 5.0).param_value != 70.0 and time.monotonic() < deadline:
            pass
        g.replay(first)
        replayed += 1

        # the vehicle link: spoofed state from another port, unsigned, wrongly signed, and
        # the emulator's own signed ATTITUDE / LOCAL_POSITION_NED replayed from the tlog
        spoof = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        vehicle = Encoder(1, 1)
        states = [
            vehicle.mav.attitude_encode(10_000, 1.0, 0.5, 0.0, 0.0, 0.0, 0.0),
            vehicle.mav.local_position_ned_encode(10_000, 5.0, 5.0, -50.0, 0.0, 0.0, 0.0),
        ]
        v_signing = LinkSigning(WRONG_KEY)
        for msg in states:
            frame = vehicle.pack_mavlink(msg)
            spoof.sendto(frame, ("127.0.0.1", vehicle_port))
            forged = v_signing.sign(frame, _now())
            assert forged is not None
            spoof.sendto(forged, ("127.0.0.1", vehicle_port))
        recorded = _record_vehicle(emulator_port, 0.5)[:40]
        assert len(recorded) >= 10
        time.sleep(0.2)  # the daemon has had newer ones since
        for frame in recorded:
            spoof.sendto(frame, ("127.0.0.1", vehicle_port))
        spoof.close()

        # the signed GCS is still answered, and may arm; then SETUP_SIGNING is refused armed
        g.link.send_mavlink(mav.param_request_read_encode(1, 191, b"SAF_FENCE_R", -1))
        assert g.wait("PARAM_VALUE", 5.0).param_value == 70.0
        time.sleep(0.5)
        assert g.raw_heard() == 0  # nothing it sent was admitted: nothing went back to it
        g.link.send_mavlink(
            mav.command_long_encode(1, 191, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        )
        ack = g.wait("COMMAND_ACK", 10.0)
        assert ack.command == MAV_CMD_COMPONENT_ARM_DISARM
        assert ack.result == MAV_RESULT_ACCEPTED
        deadline = time.monotonic() + 10.0
        while not g.wait("HEARTBEAT", 10.0).base_mode & MAV_MODE_FLAG_SAFETY_ARMED:
            assert time.monotonic() < deadline, "the vehicle never reported armed"
        g.link.send_mavlink(mav.setup_signing_encode(1, 191, list(WRONG_KEY), 0))
        assert "vehicle armed" in g.text("SETUP_SIGNING refused")
    finally:
        g.close()
    daemon.stop(10.0)
    summary = summary_of(daemon, 10.0)
    emulator.stop(5.0)
    c = summary["counters"]
    print(
        f"\nrefused on the GCS link: unsigned {c['gcs_rx_unsigned']}, bad signature"
        f" {c['gcs_rx_bad_signature']}, replayed {c['gcs_rx_replayed']}; on the vehicle link:"
        f" unsigned {c['vehicle_rx_unsigned']}, bad signature {c['vehicle_rx_bad_signature']},"
        f" replayed {c['vehicle_rx_replayed']}, from another address {c['vehicle_rx_foreign']}"
    )
    assert c["gcs_rx_unsigned"] == unsigned
    assert c["gcs_rx_bad_signature"] == bad
    assert c["gcs_rx_replayed"] == replayed
    # The vehicle link is pinned to the emulator's address: a spoof from another port is
    # dropped unread (rx_foreign) before its signature is even looked at; the signature
    # checks themselves are tested over loopback endpoints in test_signing.py.
    assert c["vehicle_rx_foreign"] == 2 * len(states) + len(recorded)
    assert c["vehicle_rx_unsigned"] == 0
    assert c["vehicle_rx_bad_signature"] == 0
    assert c["vehicle_rx_replayed"] == 0
    assert c["vehicle_arms"] == 1  # only the signed GCS's arm
    assert c["signing_setup_refused"] == 1
    assert c.get("signing_keys_replaced", 0) == 0
    assert not (tmp_path / "store" / "mission.json").exists()  # no upload got through
    assert read_key(gkey, "gcs") == GCS_KEY
    stored = json.loads((tmp_path / "store" / "params.json").read_text(encoding="utf-8"))
    assert "70" in json.dumps(stored)
    assert "42" not in json.dumps(stored)


def test_a_frame_recorded_before_a_restart_is_refused_after_it(
    tmp_path: Path, procs: list[Proc]
) -> None:
    gkey = _key(tmp_path / "gcs.key", GCS_KEY)
    config = _config(tmp_path, gcs_signing=_signing(gkey))
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # no vehicle: the GCS link only
    silent.bind(("127.0.0.1", 0))
    dead_port = silent.getsockname()[1]
    daemon = _daemon(config, tmp_path / "logs", dead_port, "--max-wall", "30")
    procs.append(daemon)
    _, gcs_port = _ports(daemon)
    g = Ground(gcs_port, GCS_KEY)
    mav = g.link.mav
    try:
        g.wait("HEARTBEAT", 10.0)
        recorded = g.signed(mav.param_set_encode(1, 191, b"SAF_FENCE_R", 60.0, 9))
        g.replay(recorded)
        assert g.wait("PARAM_VALUE", 5.0).param_value == 60.0
        g.link.send_mavlink(mav.param_set_encode(1, 191, b"SAF_FENCE_R", 70.0, 9))
        while g.wait("PARAM_VALUE", 5.0).param_value != 70.0:
            pass
        before = g.wait("HEARTBEAT", 5.0)
        stamp_before = int.from_bytes(bytes(before.get_msgbuf())[-12:-6], "little")
    finally:
        g.close()
    daemon.stop(10.0)
    saved = json.loads((tmp_path / "store" / "signing-gcs.json").read_text(encoding="utf-8"))
    assert saved["timestamp"] >= stamp_before
    assert [7, 255, 190] in [s[:3] for s in saved["streams"]]

    daemon = _daemon(config, tmp_path / "logs", dead_port, "--max-wall", "30")
    procs.append(daemon)
    _, gcs_port = _ports(daemon)
    g = Ground(gcs_port, GCS_KEY, link_id=8)  # a new stream: our old one is the recording's
    try:
        g.replay(recorded)
        g.wait("HEARTBEAT", 10.0)
        after = g.wait("HEARTBEAT", 5.0)
        stamp_after = int.from_bytes(bytes(after.get_msgbuf())[-12:-6], "little")
        g.link.send_mavlink(mav.param_request_read_encode(1, 191, b"SAF_FENCE_R", -1))
        assert g.wait("PARAM_VALUE", 5.0).param_value == 70.0
    finally:
        g.close()
        silent.close()
    daemon.stop(10.0)
    c = summary_of(daemon, 10.0)["counters"]
    assert c["gcs_rx_replayed"] == 1
    assert c["gcs_rx_unsigned"] == 0
    assert stamp_after > stamp_before  # our timestamp never goes backwards


def test_mission_upload_signs_with_the_key_and_without_it_is_refused(
    tmp_path: Path, procs: list[Proc]
) -> None:
    gkey = _key(tmp_path / "gcs.key", GCS_KEY)
    config = _config(tmp_path, gcs_signing=_signing(gkey))
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    daemon = _daemon(config, tmp_path / "logs", silent.getsockname()[1], "--max-wall", "30")
    procs.append(daemon)
    _, gcs_port = _ports(daemon)
    mission = ROOT / "config" / "missions" / "square.yaml"

    def upload(*extra: str) -> subprocess.CompletedProcess[str]:
        argv = [PYTHON, "-m", "offboard.cli", "mission", "upload", str(mission)]
        argv += ["--url", f"udpout:127.0.0.1:{gcs_port}", "--timeout", "0.2", "--retries", "1"]
        return subprocess.run([*argv, *extra], capture_output=True, text=True, timeout=30)

    url = f"udpout:127.0.0.1:{gcs_port}"
    with (
        MissionClient(url, timeout_s=0.2, retries=1) as unsigned,
        pytest.raises(TransferTimeoutError, match="no answer"),
    ):
        unsigned.upload(load_items(mission))
    assert not (tmp_path / "store" / "mission.json").exists()
    done = upload("--signing-key", str(gkey))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "store" / "mission.json").exists()
    silent.close()
    daemon.stop(10.0)
    c = summary_of(daemon, 10.0)["counters"]
    assert c["gcs_rx_unsigned"] > 0
    assert c["gcs_rx_bad_signature"] == 0


def test_a_key_readable_by_others_is_refused_at_start(tmp_path: Path) -> None:
    gkey = _key(tmp_path / "gcs.key", GCS_KEY)
    gkey.chmod(0o644)
    config = _config(tmp_path, gcs_signing=_signing(gkey))
    run = [PYTHON, "-m", "offboard.daemon.run", "--config", str(config), "--max-wall", "5"]
    done = subprocess.run(run, capture_output=True, text=True, timeout=30)
    assert done.returncode == 1
    assert "link.gcs_signing.key_file" in done.stderr
    assert str(gkey) in done.stderr
    assert "0644" in done.stderr
    with pytest.raises(ConfigError, match="0644") as refused:
        emulator_signing(gkey)  # what offboard-sim serve --signing-key does first
    assert str(gkey) in str(refused.value)
    assert "--signing-key" in str(refused.value)


def test_setup_signing_only_from_a_signed_authorised_gcs_and_then_in_force(
    tmp_path: Path, procs: list[Proc]
) -> None:
    gkey = _key(tmp_path / "gcs.key", GCS_KEY)
    config = _config(tmp_path, gcs_signing=_signing(gkey))
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    daemon = _daemon(config, tmp_path / "logs", silent.getsockname()[1], "--max-wall", "30")
    procs.append(daemon)
    _, gcs_port = _ports(daemon)
    new_key = bytes(range(200, 232))
    g = Ground(gcs_port, GCS_KEY)
    intruder = Ground(gcs_port, GCS_KEY, link_id=9)
    intruder.encoder = Encoder(1, 1)  # signed with the key, but not an authorised sysid
    try:
        g.wait("HEARTBEAT", 10.0)
        mav = g.link.mav
        g.inject(g.frame(mav.setup_signing_encode(1, 191, list(new_key), 0)))  # unsigned
        intruder.inject(intruder.signed(mav.setup_signing_encode(1, 191, list(new_key), 0)))
        assert "not authorised" in g.text("not authorised")
        g.link.send_mavlink(mav.setup_signing_encode(1, 191, [0] * 32, 0))
        assert "cannot disable" in g.text("cannot disable")
        assert read_key(gkey, "gcs") == GCS_KEY
        later = _now() + 10 * 100_000
        g.link.send_mavlink(mav.setup_signing_encode(1, 191, list(new_key), later))
        deadline = time.monotonic() + 5.0
        while read_key(gkey, "gcs") != new_key:  # the daemon answers with the new key
            assert time.monotonic() < deadline, "the key file was not replaced"
            time.sleep(0.02)
    finally:
        g.close()
        intruder.close()
    assert read_key(gkey, "gcs") == new_key
    assert (gkey.stat().st_mode & 0o777) == 0o600
    fresh = Ground(gcs_port, new_key, link_id=10)
    old = Ground(gcs_port, GCS_KEY, link_id=11)
    try:
        beat = fresh.wait("HEARTBEAT", 5.0)
        fresh.text("Signing key replaced")  # told to every peer, heard again on connecting
        assert int.from_bytes(bytes(beat.get_msgbuf())[-12:-6], "little") > later
        old.link.send_mavlink(old.link.mav.heartbeat_encode(6, 8, 0, 0, 4))
        time.sleep(0.3)
        assert not old.link.receive_timed()  # refused: it is no peer, nothing goes to it
        assert old.link.counters.rx_datagrams == 0
    finally:
        fresh.close()
        old.close()
        silent.close()
    daemon.stop(10.0)
    c = summary_of(daemon, 10.0)["counters"]
    assert c["gcs_rx_unsigned"] == 1  # the unsigned SETUP_SIGNING never reached the rules
    assert c["gcs_rx_bad_signature"] >= 1  # the old key's HEARTBEAT
    assert c["signing_setup_refused"] == 2
    assert c["signing_keys_replaced"] == 1


def test_the_signature_covers_the_header_too() -> None:
    """A signed frame with one header byte changed (its sysid, CRC fixed) is refused."""
    signing = LinkSigning(GCS_KEY)
    frame = Encoder(255, 190).pack_mavlink(
        Encoder(255, 190).mav.command_long_encode(1, 191, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    )
    signed = signing.sign(frame, _now())
    assert signed is not None
    tampered = bytearray(signed)
    tampered[5] = 254
    verifier = LinkSigning(GCS_KEY)
    assert verifier.check(bytes(tampered), _now()).value == "bad_signature"
    assert verifier.check(signed, _now()).value == "signed"
    assert struct.unpack_from("<H", signed, len(signed) - 15) != struct.unpack_from(
        "<H", frame, len(frame) - 2
    )  # the CRC was corrected for the signed flag
