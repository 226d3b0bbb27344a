"""Ground stations find the daemon and learn who it is: real processes over UDP.

One emulator (real time) and one daemon (``offboard run``) for the module, the daemon's GCS
link on an ephemeral ``udpin`` port and its ``link.gcs_targets`` pointing at two ephemeral
ports where a "QGroundControl" (a pymavlink replay) and MAVSDK-Python listen, as QGC does on
14550 and MAVSDK with ``udpin://``: neither speaks first.

* the QGC replay: the daemon's and the vehicle's HEARTBEATs arrive unasked; then, each sent
  once and answered with no retry, HEARTBEAT as GCS 255/190, MAV_CMD_REQUEST_MESSAGE for
  AUTOPILOT_VERSION and PROTOCOL_VERSION (COMMAND_ACK ACCEPTED, then the message, from
  compid 1), PARAM_REQUEST_LIST only if AUTOPILOT_VERSION claims PARAM_FLOAT (the daemon says
  it has parameters), MISSION_REQUEST_LIST for mission, fence and rally (MISSION_COUNT each),
  all within 2 s (the timings are printed: ``pytest -s``);
* another ground station on the same link sees the HEARTBEATs but none of those answers;
* a MAVLink 1 ground station is answered in MAVLink 1 frames;
* MAVSDK ``info.get_version`` and the ``mission_raw`` geofence / rally downloads.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from offboard import __version__
from offboard.daemon.identity import PARAM_PROTOCOL
from offboard.mavlink.messages.identity import (
    CAP_COMMAND_INT,
    CAP_MAVLINK2,
    CAP_MISSION_FENCE,
    CAP_MISSION_INT,
    CAP_MISSION_RALLY,
    CAP_PARAM_FLOAT,
    MSG_ID_PROTOCOL_VERSION,
)
from tests.loop_harness import Proc, start_daemon, start_emulator, write_config

CONNECT_BUDGET_S = 2.0
"""The whole QGC connect sequence, s (the issue's target)."""
ANSWER_WAIT_S = 1.0
"""How long one answer may take before the replay fails (it never re-sends), s."""


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
    return port


@dataclass(frozen=True)
class Rig:
    gcs_port: int
    """The daemon's GCS link (udpin)."""
    qgc_port: int
    """Where the daemon sends unasked (a gcs_target): the QGC replay binds it."""
    mavsdk_port: int
    """Another gcs_target: MAVSDK's udpin port."""


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    tmp = tmp_path_factory.mktemp("gcs_connect")
    emulator, vehicle_port = start_emulator(lockstep=False)
    gcs_port, qgc_port, mavsdk_port = free_port(), free_port(), free_port()
    config = write_config(
        tmp / "offboard.yaml",
        {
            "link": {
                "gcs_url": f"udpin:127.0.0.1:{gcs_port}",
                "gcs_targets": [f"127.0.0.1:{qgc_port}", f"127.0.0.1:{mavsdk_port}"],
            },
            "reference": {"kind": "hold", "position_m": [0.0, 0.0, 10.0]},
            "mission": {"storage_path": str(tmp / "mission.json")},
        },
    )
    daemon: Proc = start_daemon(
        config, vehicle_port, tmp / "logs", extra=("--no-arm", "--max-wall", "90")
    )
    try:
        yield Rig(gcs_port, qgc_port, mavsdk_port)
    finally:
        daemon.stop(10.0)
        emulator.stop(10.0)


class Station:
    """A pymavlink ground station on its own socket (bound to ``port``; 0: ephemeral)."""

    def __init__(self, daemon_port: int, port: int = 0, system_id: int = 255, v1: bool = False):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.daemon = ("127.0.0.1", daemon_port)
        dialect: Any = mavlink1 if v1 else mavlink2
        self.mav = dialect.MAVLink(None, srcSystem=system_id, srcComponent=190)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.frames: list[tuple[float, Any]] = []
        """Every message heard (arrival monotonic s), in order."""

    def close(self) -> None:
        self.sock.close()

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.daemon)

    def heartbeat(self) -> None:
        self.send(self.mav.heartbeat_encode(6, 8, 0, 0, 4))  # MAV_TYPE_GCS, AUTOPILOT_INVALID

    def wait(self, match: Callable[[Any], bool], timeout_s: float) -> Any | None:
        """The first message (heard from now on) that ``match``es, or None after timeout_s."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                return None
            now = time.monotonic()
            for msg in self.parser.parse_buffer(data) or []:
                self.frames.append((now, msg))
                if match(msg):
                    return msg


def of(kind: str, component: int | None = None) -> Callable[[Any], bool]:
    def match(msg: Any) -> bool:
        return bool(
            msg.get_type() == kind and (component is None or msg.get_srcComponent() == component)
        )

    return match


def protocol_version(msg: Any) -> bool:
    """PROTOCOL_VERSION (#300): pymavlink 2.4.50 has no class for it (``MAVLink_unknown``)."""
    buf = bytes(msg.get_msgbuf())
    return (
        msg.get_type().startswith("UNKNOWN")
        and buf[:1] == b"\xfd"
        and (buf[7] | buf[8] << 8 | buf[9] << 16) == MSG_ID_PROTOCOL_VERSION
    )


def ack_of(command: int) -> Callable[[Any], bool]:
    return lambda m: m.get_type() == "COMMAND_ACK" and m.command == command


def test_a_qgc_connect_replay_gets_every_answer_at_once(rig: Rig) -> None:
    qgc = Station(rig.gcs_port, rig.qgc_port)
    other = Station(rig.gcs_port, system_id=254)
    steps: list[tuple[str, float]] = []
    try:
        # Autoconnect: nobody has spoken, the daemon sends to the port QGC listens on.
        assert qgc.wait(of("HEARTBEAT", 191), 5.0) is not None, "no daemon HEARTBEAT unasked"
        vehicle = qgc.wait(of("HEARTBEAT", 1), 5.0)
        assert vehicle is not None
        assert vehicle.autopilot != mavlink2.MAV_AUTOPILOT_INVALID
        other.heartbeat()
        assert other.wait(of("HEARTBEAT"), 3.0) is not None  # the other GCS is a peer now
        t0 = time.monotonic()

        def step(name: str, send: Callable[[], None], done: Callable[[Any], bool]) -> Any:
            start = time.monotonic()
            send()
            got = qgc.wait(done, ANSWER_WAIT_S)
            assert got is not None, f"{name}: no answer within {ANSWER_WAIT_S} s (no retry)"
            steps.append((name, time.monotonic() - start))
            return got

        qgc.heartbeat()
        ask = mavlink2.MAV_CMD_REQUEST_MESSAGE
        ack = step(
            "REQUEST_MESSAGE AUTOPILOT_VERSION ack",
            lambda: qgc.send(qgc.mav.command_long_encode(1, 1, ask, 0, 148, 0, 0, 0, 0, 0, 0)),
            ack_of(ask),
        )
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        assert ack.get_srcComponent() == 1
        assert (ack.target_system, ack.target_component) == (255, 190)
        version = step("AUTOPILOT_VERSION", lambda: None, of("AUTOPILOT_VERSION", 1))
        bits = int(version.capabilities)
        for bit in (CAP_MISSION_INT, CAP_COMMAND_INT, CAP_MAVLINK2):
            assert bits & bit
        assert not bits & (CAP_MISSION_FENCE | CAP_MISSION_RALLY)
        assert bool(bits & CAP_PARAM_FLOAT) == PARAM_PROTOCOL
        major, minor, patch = (int(p) for p in __version__.split(".")[:3])
        assert version.flight_sw_version >> 8 == major << 16 | minor << 8 | patch
        assert version.uid != 0  # /etc/machine-id (the same on every run)
        ack = step(
            "REQUEST_MESSAGE PROTOCOL_VERSION ack",
            lambda: qgc.send(qgc.mav.command_long_encode(1, 1, ask, 0, 300, 0, 0, 0, 0, 0, 0)),
            ack_of(ask),
        )
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        step("PROTOCOL_VERSION", lambda: None, protocol_version)
        if bits & CAP_PARAM_FLOAT:  # the daemon says it has parameters: read them all
            first = step(
                "PARAM_REQUEST_LIST first PARAM_VALUE",
                lambda: qgc.send(qgc.mav.param_request_list_encode(1, 1)),
                of("PARAM_VALUE"),
            )
            seen = {first.param_index}
            while len(seen) < first.param_count:
                value = qgc.wait(of("PARAM_VALUE"), ANSWER_WAIT_S)
                assert value is not None, f"parameters: {len(seen)} of {first.param_count}"
                seen.add(value.param_index)
            steps.append(("PARAM_VALUE all", time.monotonic() - t0))
        for kind, name in ((0, "mission"), (1, "fence"), (2, "rally")):
            count = step(
                f"MISSION_REQUEST_LIST {name}",
                lambda kind=kind: qgc.send(qgc.mav.mission_request_list_encode(1, 1, kind)),
                lambda m, kind=kind: m.get_type() == "MISSION_COUNT" and m.mission_type == kind,
            )
            assert count.count == 0
            assert count.get_srcComponent() == 1
            qgc.send(qgc.mav.mission_ack_encode(1, 1, 0, kind))  # QGC closes the transfer
        total_s = time.monotonic() - t0
        for name, took in steps:
            print(f"qgc replay: {name}: {took * 1e3:.1f} ms")
        print(f"qgc replay: whole connect sequence: {total_s * 1e3:.1f} ms")
        assert total_s < CONNECT_BUDGET_S
        # The other ground station heard the broadcasts, and none of QGC's answers.
        other.wait(lambda m: False, 0.3)
        kinds = {m.get_type() for _, m in other.frames}
        assert "HEARTBEAT" in kinds
        answers = {"COMMAND_ACK", "AUTOPILOT_VERSION", "MISSION_COUNT", "UNKNOWN_300"}
        assert not kinds & answers, f"answers for QGC reached another GCS: {kinds & answers}"
    finally:
        qgc.close()
        other.close()


def test_a_mavlink1_ground_station_is_answered_in_mavlink1(rig: Rig) -> None:
    old = Station(rig.gcs_port, system_id=253, v1=True)
    try:
        old.heartbeat()
        old.send(old.mav.mission_request_list_encode(1, 1))
        count = old.wait(of("MISSION_COUNT", 1), 2.0)
        assert count is not None
        assert count.count == 0
        assert bytes(count.get_msgbuf())[0] == 0xFE  # a MAVLink 1 frame
        beat = old.wait(of("HEARTBEAT", 191), 2.0)
        assert beat is not None
        assert bytes(beat.get_msgbuf())[0] == 0xFE
        old.send(old.mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
        version = old.wait(of("AUTOPILOT_VERSION", 1), 2.0)
        assert version is not None
        assert bytes(version.get_msgbuf())[0] == 0xFE
    finally:
        old.close()


def test_set_message_interval_thins_a_relayed_stream(rig: Rig) -> None:
    # stream rates are the link's: only an authorised sysid (245: MAVSDK's) sets them
    stranger = Station(rig.gcs_port, system_id=252)
    gcs = Station(rig.gcs_port, system_id=245)
    interval = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    try:
        deadline = time.monotonic() + 20.0
        while stranger.wait(of("HEARTBEAT", 191), 0.3) is None:  # the daemon is up
            assert time.monotonic() < deadline, "no daemon"
            stranger.heartbeat()
        stranger.send(
            stranger.mav.command_long_encode(1, 1, interval, 0, 30, 200_000, 0, 0, 0, 0, 0)
        )
        refused = stranger.wait(ack_of(interval), 2.0)
        assert refused is not None
        assert refused.result == mavlink2.MAV_RESULT_DENIED
        gcs.heartbeat()
        gcs.send(gcs.mav.command_long_encode(1, 1, interval, 0, 30, 200_000, 0, 0, 0, 0, 0))
        ack = gcs.wait(ack_of(interval), 2.0)
        assert ack is not None
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        start = time.monotonic()
        gcs.wait(lambda m: False, 1.0)
        attitudes = [t for t, m in gcs.frames if t >= start and m.get_type() == "ATTITUDE"]
        assert 3 <= len(attitudes) <= 6, f"{len(attitudes)} ATTITUDE in 1 s at 5 Hz"
        gcs.send(gcs.mav.command_long_encode(1, 1, interval, 0, 30, 0, 0, 0, 0, 0, 0))
        ack = gcs.wait(ack_of(interval), 2.0)
        assert ack is not None
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        start = time.monotonic()
        gcs.wait(lambda m: False, 0.5)
        attitudes = [t for t, m in gcs.frames if t >= start and m.get_type() == "ATTITUDE"]
        assert len(attitudes) >= 10, "the default (the vehicle's 50 Hz) is back"
        gcs.send(gcs.mav.command_long_encode(1, 1, interval, 0, 9999, 1e5, 0, 0, 0, 0, 0))
        ack = gcs.wait(ack_of(interval), 2.0)
        assert ack is not None
        assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
    finally:
        gcs.close()
        stranger.close()


def test_mavsdk_reads_the_version_and_empty_fence_and_rally(rig: Rig) -> None:
    mavsdk = pytest.importorskip("mavsdk")
    mission_raw = pytest.importorskip("mavsdk.plugins.mission_raw")
    info = pytest.importorskip("mavsdk.plugins.info")
    sdk = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    )
    try:
        t0 = time.monotonic()
        # udpin, as a ground station listens: the daemon sends there (its gcs_targets)
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{rig.mavsdk_port}") == 0
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK found no autopilot listening on udpin"
        found_s = time.monotonic() - t0
        t1 = time.monotonic()
        version = info.Info(system).get_version()
        version_s = time.monotonic() - t1
        major, minor, patch = (int(p) for p in __version__.split(".")[:3])
        assert (
            version.flight_sw_major,
            version.flight_sw_minor,
            version.flight_sw_patch,
        ) == (major, minor, patch)
        plugin = mission_raw.MissionRaw(system)
        t2 = time.monotonic()
        assert list(plugin.download_geofence()) == []
        fence_s = time.monotonic() - t2
        t3 = time.monotonic()
        assert list(plugin.download_rallypoints()) == []
        rally_s = time.monotonic() - t3
        print(
            f"mavsdk: autopilot found {found_s * 1e3:.0f} ms, get_version {version_s * 1e3:.0f}"
            f" ms, download_geofence {fence_s * 1e3:.0f} ms, download_rallypoints"
            f" {rally_s * 1e3:.0f} ms"
        )
        assert max(version_s, fence_s, rally_s) < 3.0
        assert math.isfinite(found_s)
    finally:
        del sdk
