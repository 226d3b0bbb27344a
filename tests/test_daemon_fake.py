"""The daemon in-process against a scripted pymavlink vehicle (lockstep), message by message."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import socket
import struct
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from offboard.config import Config, ReferenceConfig, StepConfig
from offboard.core.control.base import ControlInputError, ControlResult, ControlStatus
from offboard.core.frames import AttitudeFRD, LocalPositionNED
from offboard.core.state import StateAssembler
from offboard.daemon.loop import Daemon, RunSummary
from offboard.daemon.run import build_daemon
from offboard.daemon.seams import BasicGcsHandler, StaticReference, reference_from_config
from offboard.mavlink.messages import StampedAttitude, StampedPosition

HOVER_RAD_S = 192.77


class FakeVehicle:
    """sysid 1 / compid 1 on a bound socket; scripted by the test."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(3.0)
        self.port: int = self.sock.getsockname()[1]
        self.mav = mavlink2.MAVLink(None, 1, 1)
        self.parser = mavlink2.MAVLink(None, 1, 1)
        self.daemon: tuple[str, int] | None = None
        self.seen: list[Any] = []

    def recv(self) -> Any:
        data, self.daemon = self.sock.recvfrom(65535)
        msgs = self.parser.parse_buffer(data) or []
        self.seen.extend(msgs)
        return msgs

    def expect(self, kind: str, where: Any = None) -> Any:
        """The next message of type ``kind`` (matching ``where``) from the daemon."""
        for _ in range(500):
            for msg in self.recv():
                if msg.get_type() == kind and (where is None or where(msg)):
                    return msg
        raise AssertionError(f"no {kind}")

    def send(self, msg: Any) -> None:
        assert self.daemon is not None
        self.sock.sendto(msg.pack(self.mav), self.daemon)

    def expect_all_within(self, timeout_s: float) -> list[Any]:
        """Every motor command within ``timeout_s`` (bounded; for negative checks too)."""
        return commands_within(self, timeout_s)

    def heartbeat(self, armed: bool) -> None:
        mode = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        self.send(
            mavlink2.MAVLink_heartbeat_message(
                # custom_mode 1: the generic autopilot's OFFBOARD mode
                mavlink2.MAV_TYPE_QUADROTOR,
                mavlink2.MAV_AUTOPILOT_GENERIC,
                mode,
                1,
                4,
                3,
            )
        )

    def ack(self, command: int) -> None:
        self.send(mavlink2.MAVLink_command_ack_message(command, 0, 0, 0, 1, 191))

    def state(self, t_ms: int, roll_rad: float = 0.0, z_ned_m: float = -10.0) -> None:
        self.send(mavlink2.MAVLink_attitude_message(t_ms, roll_rad, 0.0, 0.0, 0.0, 0.0, 0.0))
        self.send(mavlink2.MAVLink_local_position_ned_message(t_ms, 0, 0, z_ned_m, 0, 0, 0))

    def close(self) -> None:
        self.sock.close()


class Running:
    """A daemon running in a thread."""

    def __init__(self, daemon: Daemon) -> None:
        self.daemon = daemon
        self.stop = False
        self.summary: RunSummary | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        self.summary = self.daemon.run(lambda: self.stop, max_wall_s=30.0)
        self.daemon.close()

    def finish(self) -> RunSummary:
        self.stop = True
        self.thread.join(5.0)
        assert self.summary is not None
        return self.summary


def commands_within(vehicle: FakeVehicle, timeout_s: float) -> list[Any]:
    """Motor commands the daemon sends within ``timeout_s`` (a bounded negative check)."""
    got: list[Any] = []
    vehicle.sock.settimeout(timeout_s)
    try:
        with contextlib.suppress(TimeoutError):
            while True:
                got += [m for m in vehicle.recv() if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
    finally:
        vehicle.sock.settimeout(3.0)
    return got


def make_config(tmp_path: Path, **daemon: Any) -> Config:
    c = Config()
    daemon.setdefault("arm_on_start", True)
    return c.replace(
        daemon=dataclasses.replace(c.daemon, clock="lockstep", log_dir=str(tmp_path), **daemon),
        link=dataclasses.replace(c.link, gcs_url="none"),
    )


@pytest.fixture
def vehicle() -> Iterator[FakeVehicle]:
    v = FakeVehicle()
    yield v
    v.close()


def stream_until_arm(vehicle: FakeVehicle, first_ms: int = 0) -> tuple[Any, int, int]:
    """Send states 50 ms apart from ``first_ms`` until the daemon asks to arm; returns the
    arm request, the idle commands seen meanwhile and the next free stamp (ms)."""
    arm = None
    idle = 0
    t_ms = first_ms
    for _ in range(40):
        vehicle.state(t_ms)
        t_ms += 50
        for msg in vehicle.recv():
            if msg.get_type() == "SET_ACTUATOR_CONTROL_TARGET":
                assert list(msg.controls[:4]) == [0.0, 0.0, 0.0, 0.0]
                idle += 1
            elif msg.get_type() == "COMMAND_LONG" and msg.command == 400:
                arm = msg
        if arm is not None:
            break
    assert arm is not None, "no arm request"
    return arm, idle, t_ms


def arm_fake(vehicle: FakeVehicle, first_ms: int = 0) -> int:
    """Stream until the daemon arms (arm_on_start), accept it; returns the next stamp, ms."""
    arm, _, t_ms = stream_until_arm(vehicle, first_ms)
    assert arm.param1 == 1.0
    vehicle.ack(400)
    vehicle.heartbeat(armed=True)
    return t_ms


def start(vehicle: FakeVehicle, config: Config) -> Running:
    cfg = config.replace(
        link=dataclasses.replace(config.link, vehicle_url=f"udpout:127.0.0.1:{vehicle.port}")
    )
    running = Running(build_daemon(cfg, environ={}, handler_factory=BasicGcsHandler))
    hb = vehicle.expect("HEARTBEAT")  # the daemon talks first
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 191)
    assert hb.system_status == mavlink2.MAV_STATE_BOOT
    vehicle.heartbeat(armed=False)
    intervals = {
        int(vehicle.expect("COMMAND_LONG", lambda m: m.command == 511).param1) for _ in range(2)
    }
    assert intervals == {30, 32}
    # Idle commands answer each state until the stream has run session.arm_stream_s; then
    # (arm_on_start) the arm request goes out.
    arm, idle, _ = stream_until_arm(vehicle)
    assert idle >= round(config.session.arm_stream_s / 0.05) - 2  # datagrams read so far
    assert (arm.target_system, arm.target_component, arm.param1) == (1, 1, 1.0)
    vehicle.ack(400)
    vehicle.heartbeat(armed=True)
    return running


def test_lockstep_commands_are_stamped_and_mapped(tmp_path: Path, vehicle: FakeVehicle) -> None:
    config = make_config(tmp_path, motor_channels=(3, 2, 1, 0), tlog=True)
    running = start(vehicle, config)
    try:
        for k in range(1, 6):
            vehicle.state(1000 + 50 * k)
            cmd = vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
            assert cmd.time_usec == (1000 + 50 * k) * 1000
            assert cmd.group_mlx == 0
            assert (cmd.target_system, cmd.target_component) == (1, 1)
            # Motors 1..4 on channels 3, 2, 1, 0, normalised to the 471 rad/s maximum.
            for channel in (0, 1, 2, 3):
                assert cmd.controls[channel] == pytest.approx(HOVER_RAD_S / 471.24, abs=0.02)
            assert list(cmd.controls[4:]) == [0.0] * 4
        # A re-sent state (same stamp) gets the same command again, no new tick.
        vehicle.state(1250)
        again = vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
        assert again.time_usec == 1_250_000
    finally:
        summary = running.finish()
    assert summary.commanded_ticks == 5
    assert summary.resent_commands == 1
    tlogs = list(tmp_path.glob("*.tlog"))
    assert len(tlogs) == 1
    data = tlogs[0].read_bytes()
    assert data[8] == mavlink2.PROTOCOL_MARKER_V2
    assert struct.unpack(">Q", data[:8])[0] > 1_600_000_000 * 10**6
    # pymavlink's own tlog reader replays it: both directions, with their ids.
    from pymavlink import mavutil

    replay = mavutil.mavlink_connection(str(tlogs[0]), dialect="common")
    kinds: set[tuple[str, int]] = set()
    while (msg := replay.recv_match(blocking=False)) is not None:
        kinds.add((msg.get_type(), msg.get_srcComponent()))
    replay.close()
    assert ("SET_ACTUATOR_CONTROL_TARGET", 191) in kinds
    assert ("ATTITUDE", 1) in kinds


def test_motor_speed_mode(tmp_path: Path, vehicle: FakeVehicle) -> None:
    running = start(vehicle, make_config(tmp_path, output_mode="motor_speed"))
    try:
        vehicle.state(2000)
        cmd = vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
        assert cmd.group_mlx == 2
        assert list(cmd.controls[:4]) == pytest.approx([HOVER_RAD_S] * 4, abs=5.0)
    finally:
        running.finish()


def test_out_of_envelope_and_bad_fields_are_never_commanded(
    tmp_path: Path, vehicle: FakeVehicle
) -> None:
    running = start(vehicle, make_config(tmp_path))
    try:
        vehicle.state(3000)
        vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
        vehicle.state(3050, roll_rad=math.radians(50.0))  # beyond the 45 deg envelope
        assert not commands_within(vehicle, 0.1)
        vehicle.state(3100, roll_rad=math.nan)  # rejected at the boundary
        assert not commands_within(vehicle, 0.1)
        vehicle.state(3150)  # back in the envelope
        cmd = vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
        assert cmd.time_usec == 3_150_000  # 3050 and 3100 were never answered
        stamps = [
            m.time_usec for m in vehicle.seen if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"
        ]
        assert 3_050_000 not in stamps
        assert 3_100_000 not in stamps
    finally:
        summary = running.finish()
    assert summary.rx_rejected == 1
    assert summary.counters["fault_tilt"] == 1
    assert summary.counters["verdict_command"] == 2
    assert running.daemon.events[1].reason == "tilt"


def test_heartbeat_status_reflects_health(tmp_path: Path, vehicle: FakeVehicle) -> None:
    running = start(vehicle, make_config(tmp_path))
    try:
        # Keep flying (20 Hz, as a real-time vehicle would) until our next heartbeat.
        def beats() -> list[Any]:
            return [m for m in vehicle.seen if m.get_type() == "HEARTBEAT"]

        before = len(beats())
        for k in range(60):
            vehicle.state(4000 + 50 * k)
            vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
            if len(beats()) > before:
                break
            vehicle.sock.settimeout(0.05)
            with contextlib.suppress(TimeoutError):
                vehicle.recv()
            vehicle.sock.settimeout(3.0)
        hb = beats()[-1]
        assert hb.system_status == mavlink2.MAV_STATE_ACTIVE
        assert hb.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
        assert hb.autopilot == mavlink2.MAV_AUTOPILOT_INVALID
        # Stop sending states: stale within 3 periods, then the heartbeat says critical.
        hb = vehicle.expect("HEARTBEAT")
        assert hb.system_status == mavlink2.MAV_STATE_CRITICAL
    finally:
        summary = running.finish()
    assert summary.counters["fault_stale_state"] == 1


def test_state_assembler_pairs_equal_stamps() -> None:
    asm = StateAssembler()
    att = StampedAttitude(100, AttitudeFRD(0.1, 0.0, 0.0, 0.0, 0.0, 0.0))
    pos = StampedPosition(100, LocalPositionNED(1.0, 2.0, -10.0, 0.0, 0.0, 0.0))
    old = StampedPosition(50, LocalPositionNED(0.0, 0.0, -10.0, 0.0, 0.0, 0.0))
    assert not asm.half
    assert asm.add(att, 1, 0.0) is None
    assert asm.half  # (the loop reads the other half before anything else)
    assert asm.add(old, 2, 0.0) is None
    state = asm.add(pos, 3, 0.5)
    assert state is not None
    assert not asm.half
    assert state.time_boot_ms == 100
    assert state.arrival_ns == 3
    assert list(state.state[[0, 2, 4, 6]]) == pytest.approx([1.0, -2.0, 10.0, 0.1])
    assert asm.add(pos, 4, 0.6) is None  # consumed: a pair is needed again


def test_state_assembler_in_real_time_pairs_close_stamps() -> None:
    asm = StateAssembler(max_skew_ms=25)
    att = StampedAttitude(100, AttitudeFRD(0.1, 0.0, 0.0, 0.0, 0.0, 0.0))
    pos = StampedPosition(110, LocalPositionNED(1.0, 2.0, -10.0, 0.0, 0.0, 0.0))
    assert asm.add(att, 1, 0.0) is None
    state = asm.add(pos, 2, 0.0)
    assert state is not None
    assert state.time_boot_ms == 110
    # Every new message makes a state with the latest of the other ...
    later = asm.add(StampedAttitude(120, att.attitude), 3, 0.0)
    assert later is not None
    assert later.time_boot_ms == 120
    # ... unless they drifted apart.
    assert asm.add(StampedAttitude(140, att.attitude), 4, 0.0) is None


def test_reference_from_config() -> None:
    steps = ReferenceConfig(
        kind="steps",
        position_m=(0.0, 0.0, 10.0),
        steps=(StepConfig(1.0, "x", 10.0), StepConfig(2.0, "yaw", 90.0)),
    )
    ref = StaticReference(reference_from_config(steps))
    assert list(ref.reference_at(0.5)[[0, 2, 5]]) == [0.0, 10.0, 0.0]
    assert ref.reference_at(1.5)[0] == 10.0
    assert ref.reference_at(2.5)[5] == pytest.approx(math.pi / 2)
    helix = StaticReference(reference_from_config(ReferenceConfig(kind="helix")))
    assert list(helix.reference_at(0.0)[:3]) == pytest.approx([0.0, 0.0, 10.0])
    assert helix.preview(0.0, 0.05, 70).shape == (70, 6)
    assert helix.reference_at(10.0)[2] == pytest.approx(12.0)


class Ground:
    """A ground station (sysid 255 / compid 190) talking to the daemon's GCS port."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # a test that does not read for seconds must not lose the answer it waits for next
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(3.0)
        self.to = ("127.0.0.1", port)
        self.mav = mavlink2.MAVLink(None, 255, 190)
        self.parser = mavlink2.MAVLink(None, 255, 190)
        self.seen: list[Any] = []

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.to)

    def drain(self) -> int:
        """Read and forget every datagram waiting (the telemetry of a long wait); how many."""
        self.sock.setblocking(False)
        count = 0
        try:
            while True:
                self.sock.recv(65535)
                count += 1
        except BlockingIOError:
            return count
        finally:
            self.sock.settimeout(3.0)

    def expect(self, kind: str, where: Any = None) -> Any:
        for _ in range(500):
            data = self.sock.recv(65535)
            for msg in self.parser.parse_buffer(data) or []:
                self.seen.append(msg)
                if msg.get_type() == kind and (where is None or where(msg)):
                    return msg
        raise AssertionError(f"no {kind}")


def start_with_ground(tmp_path: Path, vehicle: FakeVehicle) -> tuple[Running, Ground]:
    """A running daemon with its GCS link on an ephemeral port and a ground station on it."""
    config = make_config(tmp_path)
    config = config.replace(
        link=dataclasses.replace(
            config.link,
            gcs_url="udpin:127.0.0.1:0",
            gcs_targets=(),
            vehicle_url=f"udpout:127.0.0.1:{vehicle.port}",
        )
    )
    daemon = build_daemon(config, environ={}, handler_factory=BasicGcsHandler)
    assert daemon.gcs is not None
    ground = Ground(daemon.gcs.endpoint.local_port)
    ground.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    return Running(daemon), ground


def test_gcs_sees_vehicle_telemetry_transitions_and_solver(
    tmp_path: Path, vehicle: FakeVehicle
) -> None:
    running, ground = start_with_ground(tmp_path, vehicle)
    try:
        vehicle.expect("HEARTBEAT")
        vehicle.heartbeat(armed=False)
        relayed = ground.expect("HEARTBEAT", lambda m: m.get_srcComponent() == 1)
        assert relayed.type == mavlink2.MAV_TYPE_QUADROTOR
        ours = ground.expect("HEARTBEAT", lambda m: m.get_srcComponent() == 191)
        assert ours.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
        # The daemon (arm_on_start) streams idle commands and arms; then it flies.
        arm_fake(vehicle)
        # Unsupported commands are refused, not ignored.
        ground.send(mavlink2.MAVLink_command_long_message(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0))
        ack = ground.expect("COMMAND_ACK", lambda m: m.command == 31000)
        assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
        vehicle.state(5000)
        vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
        att = ground.expect("ATTITUDE")
        assert att.time_boot_ms == 5000
        pos = ground.expect("LOCAL_POSITION_NED")
        assert pos.z == pytest.approx(-10.0)
        texts = [m.text for m in ground.seen if m.get_type() == "STATUSTEXT"]
        if not any(t.startswith("arming") for t in texts):
            ground.expect("STATUSTEXT", lambda m: m.text.startswith("arming"))
        debug = [m for m in ground.seen if m.get_type() == "DEBUG_VECT"]
        dbg = debug[0] if debug else ground.expect("DEBUG_VECT")
        assert dbg.name == "mpc"
        assert 0.0 < dbg.x < 25.0  # solve time, ms
        assert dbg.z == 0  # optimal
    finally:
        running.finish()
        ground.sock.close()


def test_vehicle_heartbeat_loss_hands_over(tmp_path: Path, vehicle: FakeVehicle) -> None:
    config = make_config(tmp_path)
    config = config.replace(link=dataclasses.replace(config.link, heartbeat_timeout_s=0.3))
    running = start(vehicle, config)
    try:
        # States keep coming, heartbeats do not: after 0.3 s the vehicle counts as lost.
        sent = 0
        for k in range(40):
            vehicle.state(6000 + 50 * k)
            if not commands_within(vehicle, 0.05):
                break
            sent += 1
        assert 4 <= sent < 40
    finally:
        summary = running.finish()
    # the state still streams (the link is alive), but no HEARTBEAT: the watchdog hands over
    assert summary.counters["fault_heartbeat_lost"] == 1
    assert running.daemon.transitions[-1].current.value == "handover"


class ScriptedController:
    """Hover speeds, with the ladder rung (or an error) the test scripts per tick."""

    horizon = 70

    def __init__(self, script: list[str], stall_s: dict[int, float] | None = None) -> None:
        self.script = script
        self.stall_s = stall_s or {}
        self.calls = 0

    def reset(self, state: Any, u_prev: Any) -> None:
        pass

    def step(self, state: Any, preview: Any) -> ControlResult:
        k = self.calls
        self.calls += 1
        if k in self.stall_s:
            time.sleep(self.stall_s[k])  # a stuck control tick
        what = self.script[min(k, len(self.script) - 1)]
        if what == "error":
            raise ControlInputError("preview must be finite")
        return ControlResult(u=np.full(4, HOVER_RAD_S), status=ControlStatus(what))


def start_scripted(
    vehicle: FakeVehicle, config: Config, controller: ScriptedController, env: dict[str, str]
) -> Running:
    cfg = config.replace(
        link=dataclasses.replace(config.link, vehicle_url=f"udpout:127.0.0.1:{vehicle.port}")
    )
    daemon = build_daemon(cfg, environ=env, handler_factory=BasicGcsHandler, controller=controller)
    running = Running(daemon)
    vehicle.expect("HEARTBEAT")
    vehicle.heartbeat(armed=False)
    arm_fake(vehicle)
    return running


def test_persistent_fallback_hands_over_and_stays_handed_over(
    tmp_path: Path, vehicle: FakeVehicle
) -> None:
    config = make_config(tmp_path)
    config = config.replace(safety=dataclasses.replace(config.safety, max_fallback_ticks=3))
    script = ["optimal", "shifted", "fallback", "fallback", "fallback", "optimal"]
    running = start_scripted(vehicle, config, ScriptedController(script), {})
    try:
        stamps = []
        for k in range(5):
            vehicle.state(7000 + 50 * k)
            stamps += [m.time_usec for m in vehicle.expect_all_within(0.1)]
        assert stamps == [7_000_000, 7_050_000, 7_100_000, 7_150_000, 7_200_000]
        # Three fallback ticks in a row: latched, no more commands even for good states.
        vehicle.state(7250)
        vehicle.state(7300)
        assert vehicle.expect_all_within(0.1) == []
    finally:
        summary = running.finish()
    rungs = [(e.previous, e.current) for e in running.daemon.events if e.kind == "rung"]
    assert rungs == [("optimal", "shifted"), ("shifted", "fallback")]
    assert summary.counters["latched_controller_fallback"] == 1
    assert summary.counters["ticks_fallback"] == 3
    assert "controller_fallback" in running.daemon.events[-1].reason


def test_controller_error_is_never_sent(tmp_path: Path, vehicle: FakeVehicle) -> None:
    controller = ScriptedController(["optimal", "error", "optimal"])
    running = start_scripted(vehicle, make_config(tmp_path), controller, {})
    try:
        vehicle.state(8000)
        assert len(vehicle.expect_all_within(0.1)) == 1
        vehicle.state(8050)
        vehicle.state(8100)
        assert vehicle.expect_all_within(0.1) == []
    finally:
        summary = running.finish()
    assert summary.counters["controller_errors"] == 1


def test_a_stuck_tick_stops_the_watchdog_pings(tmp_path: Path, vehicle: FakeVehicle) -> None:
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify.sock"))
    notify.settimeout(3.0)
    env = {"NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": "100000"}
    controller = ScriptedController(["optimal"], stall_s={4: 0.6})
    running = start_scripted(vehicle, make_config(tmp_path), controller, env)
    pings: list[float] = []
    try:
        for k in range(30):
            vehicle.state(9000 + 50 * k)
            vehicle.expect_all_within(0.05)
            notify.settimeout(0.0)
            with contextlib.suppress(BlockingIOError):
                while True:
                    if b"WATCHDOG=1" in notify.recv(4096):
                        pings.append(time.monotonic())
    finally:
        running.finish()
        notify.close()
    gaps = np.diff(pings)
    assert gaps.max() >= 0.5  # no ping while the tick was stuck for 0.6 s
    assert len(pings) >= 10  # before and after it, the tick pinged


def test_an_arm_request_without_a_vehicle_clears_nothing(
    tmp_path: Path, vehicle: FakeVehicle
) -> None:
    cfg = make_config(tmp_path)
    cfg = cfg.replace(
        link=dataclasses.replace(cfg.link, vehicle_url=f"udpout:127.0.0.1:{vehicle.port}")
    )
    daemon = build_daemon(cfg, environ={}, handler_factory=BasicGcsHandler)
    try:
        daemon.safety.record_controller_error(0.0, "boom")
        assert daemon.safety.latched
        daemon.request_arm(True)  # no vehicle yet: refused, and nothing is cleared
        assert daemon.safety.latched
        assert daemon.session.state.value == "disconnected"
    finally:
        daemon.close()


def test_a_disarm_the_vehicle_refuses_in_flight_keeps_the_commands_flowing(
    tmp_path: Path, vehicle: FakeVehicle
) -> None:
    running, ground = start_with_ground(tmp_path, vehicle)
    try:
        vehicle.expect("HEARTBEAT")
        vehicle.heartbeat(armed=False)
        arm_fake(vehicle)
        vehicle.state(7000)
        vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
        # The GCS asks for a disarm in flight without the force value: refused, with why.
        ground.send(mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0))
        ack = ground.expect("COMMAND_ACK", lambda m: m.command == 400)
        assert ack.result == mavlink2.MAV_RESULT_DENIED
        text = ground.expect("STATUSTEXT", lambda m: "refused" in m.text)
        assert "disarm" in text.text
        vehicle.state(7050)
        assert vehicle.expect("SET_ACTUATOR_CONTROL_TARGET").time_usec == 7_050_000
        for k in range(2, 5):
            vehicle.state(7000 + 50 * k)
            assert vehicle.expect("SET_ACTUATOR_CONTROL_TARGET").time_usec == (7000 + 50 * k) * 1000
    finally:
        running.finish()
        ground.sock.close()
    assert running.daemon.armed
    disarms = [m for m in vehicle.seen if m.get_type() == "COMMAND_LONG" and m.param1 == 0.0]
    assert not disarms  # never asked of the vehicle


def test_a_vehicle_of_an_unknown_autopilot_is_never_armed_or_commanded(
    tmp_path: Path, vehicle: FakeVehicle
) -> None:
    running, ground = start_with_ground(tmp_path, vehicle)
    try:
        vehicle.expect("HEARTBEAT")
        for _ in range(3):  # SLUGS (no adapter) says hello, disarmed, and streams its state
            vehicle.send(
                mavlink2.MAVLink_heartbeat_message(
                    mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_SLUGS, 0, 0, 3, 3
                )
            )
            vehicle.state(8000)
            vehicle.sock.settimeout(0.4)
            with contextlib.suppress(TimeoutError):
                while True:
                    vehicle.recv()
            vehicle.sock.settimeout(3.0)
        text = ground.expect("STATUSTEXT", lambda m: "takes no motor commands" in m.text)
        assert text.severity == mavlink2.MAV_SEVERITY_CRITICAL
        kinds = {m.get_type() for m in vehicle.seen}
        commands = [m for m in vehicle.seen if m.get_type() == "COMMAND_LONG"]
        assert "SET_ACTUATOR_CONTROL_TARGET" not in kinds
        assert "SET_ATTITUDE_TARGET" not in kinds
        assert "PARAM_REQUEST_READ" not in kinds
        assert not [m for m in commands if m.command == 400]  # never asked to arm
        assert text.text == "SLUGS takes no motor commands: not flying it"
    finally:
        summary = running.finish()
        ground.sock.close()
    assert summary.counters["vehicle_autopilot_refused"] == 1
    assert summary.commanded_ticks == 0
