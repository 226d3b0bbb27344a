"""The daemon in process against scripted PX4 and ArduPilot vehicles (lockstep, real UDP).

Each fake speaks the wire contract of the emulated autopilots: its HEARTBEAT autopilot, its
mode numbers in custom_mode, PARAM_VALUE answers to PARAM_REQUEST_READ (or none), COMMAND_ACK
to DO_SET_MODE and the arm. The tests check what the daemon sends, in which order.
"""

from __future__ import annotations

import dataclasses
import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from offboard.config import Config
from offboard.daemon.run import build_daemon
from offboard.daemon.seams import BasicGcsHandler
from offboard.mavlink.px4_modes import OFFBOARD_MODE, POSCTL_MODE
from tests.test_daemon_fake import FakeVehicle, Ground, Running

REAL32, INT8, INT32 = 9, 2, 6
CUSTOM, ARMED = 1, 128
STANDBY, ACTIVE = 3, 4
COMMANDS = ("SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET")


def bytewise(value: int) -> float:
    """PX4's encoding of an integer parameter in PARAM_VALUE's float."""
    return float(struct.unpack("<f", struct.pack("<i", value))[0])


class Autopilot(FakeVehicle):
    """A fake PX4 / ArduPilot: HEARTBEATs of its autopilot, answers parameter reads."""

    def __init__(self, autopilot: int, params: dict[str, tuple[float, int]]) -> None:
        super().__init__()
        self.autopilot = autopilot
        self.params = params
        self.ignore_first = set(params)  # the first request of each is "lost"
        self.requests: list[str] = []

    def beat(self, mode: int, armed: bool = False) -> None:
        base = CUSTOM | (ARMED if armed else 0)
        status = ACTIVE if armed else STANDBY
        self.send(
            mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_QUADROTOR, self.autopilot, base, mode, status, 3
            )
        )

    def answer(self, msgs: list[Any]) -> None:
        for msg in msgs:
            if msg.get_type() != "PARAM_REQUEST_READ":
                continue
            name = msg.param_id
            self.requests.append(name)
            if name in self.ignore_first:
                self.ignore_first.discard(name)
                continue
            if name in self.params:
                value, kind = self.params[name]
                self.send(
                    mavlink2.MAVLink_param_value_message(
                        name.encode(), value, kind, len(self.params), 0
                    )
                )

    def step(self, t_ms: int) -> list[Any]:
        """One state; every message the daemon sends until its answer (or 0.3 s)."""
        self.state(t_ms)
        got: list[Any] = []
        self.sock.settimeout(0.3)
        try:
            for _ in range(50):
                msgs = self.recv()
                self.answer(msgs)
                got += msgs
                if any(m.get_type() in COMMANDS for m in msgs):
                    break
        except TimeoutError:
            pass
        finally:
            self.sock.settimeout(3.0)
        return got


def config_for(tmp_path: Path, vehicle: FakeVehicle, **daemon: Any) -> Config:
    c = Config()
    return c.replace(
        daemon=dataclasses.replace(c.daemon, clock="lockstep", log_dir=str(tmp_path), **daemon),
        link=dataclasses.replace(
            c.link,
            gcs_url="udpin:127.0.0.1:0",
            gcs_targets=(),
            vehicle_url=f"udpout:127.0.0.1:{vehicle.port}",
        ),
    )


def run(config: Config) -> tuple[Running, Ground]:
    daemon = build_daemon(config, environ={}, handler_factory=BasicGcsHandler)
    assert daemon.gcs is not None
    ground = Ground(daemon.gcs.endpoint.local_port)
    ground.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    return Running(daemon), ground


PX4_PARAMS = {"MPC_THR_HOVER": (0.4, REAL32), "COM_OF_LOSS_T": (1.0, REAL32)}


@pytest.fixture
def px4() -> Iterator[Autopilot]:
    v = Autopilot(mavlink2.MAV_AUTOPILOT_PX4, dict(PX4_PARAMS))
    yield v
    v.close()


def test_px4_is_flown_with_rates_after_stream_offboard_then_arm(
    tmp_path: Path, px4: Autopilot
) -> None:
    running, ground = run(config_for(tmp_path, px4, arm_on_start=True))
    try:
        px4.expect("HEARTBEAT")
        px4.beat(POSCTL_MODE)
        told = ground.expect("STATUSTEXT", lambda m: m.text.startswith("vehicle:"))
        assert told.text == "vehicle: PX4, output attitude_rate"
        log: list[Any] = []
        t_ms = 0
        deadline = time.monotonic() + 8.0  # the parameter retries run on the wall clock
        while time.monotonic() < deadline:
            t_ms += 50
            got = px4.step(t_ms)
            log += [(t_ms, m) for m in got]
            cmds = [m for m in got if m.get_type() == "COMMAND_LONG" and m.command in (176, 400)]
            for cmd in cmds:
                px4.send(mavlink2.MAVLink_command_ack_message(cmd.command, 0, 0, 0, 1, 191))
                if cmd.command == 400:
                    px4.beat(OFFBOARD_MODE, armed=True)
            if any(m.get_type() == "SET_ATTITUDE_TARGET" and m.thrust > 0.1 for m in got):
                break
        kinds = [m.get_type() for _, m in log]
        assert "SET_ACTUATOR_CONTROL_TARGET" not in kinds  # PX4 ignores them: never sent
        # PARAM reads retried (the first of each was dropped) and used
        assert px4.requests.count("MPC_THR_HOVER") == 2
        assert running.daemon.profile.hover_throttle == pytest.approx(0.4)
        # the order: the idle setpoint stream for >= 1.2 s, DO_SET_MODE OFFBOARD, the arm
        setpoints = [(t, m) for t, m in log if m.get_type() == "SET_ATTITUDE_TARGET"]
        mode_t = next(t for t, m in log if m.get_type() == "COMMAND_LONG" and m.command == 176)
        arm_t = next(t for t, m in log if m.get_type() == "COMMAND_LONG" and m.command == 400)
        mode = next(m for _, m in log if m.get_type() == "COMMAND_LONG" and m.command == 176)
        assert (mode.param1, mode.param2, mode.param3) == (1.0, 6.0, 0.0)
        before = [m for t, m in setpoints if t < mode_t]
        assert len(before) * 0.05 >= 1.2 - 0.1
        assert all(m.thrust == 0.0 and m.type_mask == 128 for m in before)
        assert mode_t <= arm_t
        # flying: body rates and the hover throttle's thrust, stamped with the state's time
        t_last, last = setpoints[-1]
        assert last.time_boot_ms == t_last
        assert last.type_mask == 128
        assert last.thrust == pytest.approx(0.4, abs=0.1)
        assert max(abs(last.body_roll_rate), abs(last.body_pitch_rate)) < 1.0
    finally:
        summary = running.finish()
        ground.sock.close()
    assert summary.commanded_ticks >= 1
    assert summary.counters.get("vehicle_autopilot_refused", 0) == 0


def test_a_lost_setpoint_is_resent_as_a_setpoint(tmp_path: Path, px4: Autopilot) -> None:
    running, ground = run(config_for(tmp_path, px4))
    try:
        px4.expect("HEARTBEAT")
        px4.beat(POSCTL_MODE)
        first = [m for m in px4.step(1000) if m.get_type() == "SET_ATTITUDE_TARGET"]
        again = [m for m in px4.step(1000) if m.get_type() == "SET_ATTITUDE_TARGET"]
        assert first
        assert again
        assert again[0].time_boot_ms == 1000
        assert again[0].thrust == first[0].thrust == 0.0
    finally:
        summary = running.finish()
        ground.sock.close()
    assert summary.resent_commands == 1


ARDU_DEFAULTS = {
    "MOT_THST_HOVER": (0.35, REAL32),
    "GUID_OPTIONS": (0.0, INT32),
    "ATC_ANGLE_BOOST": (1.0, INT8),
    "GUID_TIMEOUT": (3.0, REAL32),
}


def test_ardupilot_with_its_defaults_is_refused_naming_atc_angle_boost(tmp_path: Path) -> None:
    vehicle = Autopilot(mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, dict(ARDU_DEFAULTS))
    running, ground = run(config_for(tmp_path, vehicle))
    try:
        vehicle.expect("HEARTBEAT")
        vehicle.beat(0)  # STABILIZE
        deadline, t_ms = time.monotonic() + 5.0, 0
        session = running.daemon.session
        while time.monotonic() < deadline and len(session.params.values) < len(ARDU_DEFAULTS):
            t_ms += 50
            vehicle.step(t_ms)  # answers the retries (the first request of each is lost)
        assert dict(session.params.values) == pytest.approx(
            {k: v for k, (v, _) in ARDU_DEFAULTS.items()}
        )
        ground.drain()  # five seconds of relayed telemetry, unread
        ground.send(mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        ack = ground.expect("COMMAND_ACK", lambda m: m.command == 400)
        assert ack.result == mavlink2.MAV_RESULT_DENIED
        text = ground.expect("STATUSTEXT", lambda m: "refused" in m.text)
        assert text.text == "arm refused: ATC_ANGLE_BOOST is 1, set 0"
        sent = [m for m in vehicle.seen if m.get_type() == "COMMAND_LONG"]
        assert not [m for m in sent if m.command in (176, 400)]  # neither mode nor arm
    finally:
        running.finish()
        ground.sock.close()
        vehicle.close()


def test_a_configured_output_mode_the_autopilot_cannot_take_is_refused(
    tmp_path: Path, px4: Autopilot
) -> None:
    running, ground = run(config_for(tmp_path, px4, output_mode="actuator", arm_on_start=True))
    try:
        px4.expect("HEARTBEAT")
        for k in range(1, 30):
            if k % 10 == 1:
                px4.beat(POSCTL_MODE)
            px4.step(50 * k)
        text = ground.expect("STATUSTEXT", lambda m: "output_mode" in m.text)
        assert text.text == "daemon.output_mode: PX4 takes no actuator"
        assert text.severity == mavlink2.MAV_SEVERITY_CRITICAL
        kinds = {m.get_type() for m in px4.seen}
        assert not kinds & {"SET_ACTUATOR_CONTROL_TARGET", "SET_ATTITUDE_TARGET"}
        assert not [m for m in px4.seen if m.get_type() == "COMMAND_LONG" and m.command == 400]
    finally:
        summary = running.finish()
        ground.sock.close()
    assert summary.counters["vehicle_autopilot_refused"] == 1


def test_a_vehicle_restart_reads_the_parameters_again(tmp_path: Path, px4: Autopilot) -> None:
    px4.ignore_first.clear()
    running, ground = run(config_for(tmp_path, px4))
    try:
        px4.expect("HEARTBEAT")
        px4.beat(POSCTL_MODE)
        t_ms = 60_000
        deadline = time.monotonic() + 5.0
        session = running.daemon.session
        while time.monotonic() < deadline and "MPC_THR_HOVER" not in session.params.values:
            t_ms += 50
            px4.step(t_ms)
        assert px4.requests.count("MPC_THR_HOVER") == 1
        px4.step(1000)  # its clock went back a minute: it restarted
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and px4.requests.count("MPC_THR_HOVER") < 2:
            px4.step(1050)
        assert px4.requests.count("MPC_THR_HOVER") == 2
    finally:
        summary = running.finish()
        ground.sock.close()
    assert summary.counters["vehicle_restarts"] == 1
