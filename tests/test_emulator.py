"""The emulator over real UDP loopback, driven by a plain pymavlink client (in-process thread).

Every wait is bounded (timeouts) and event-driven (recv_match blocks in select).
"""

from __future__ import annotations

import itertools
import math
import random
import re
import time
from typing import Any

import pytest

from offboard.config import VehicleConfig
from offboard.core.model import VehicleParams
from offboard.mavlink.codec import decode_esc_status
from offboard.mavlink.generic_autopilot import GenericMode
from tests.emulator_client import Client, Lockstep, config_with, mavlink, mavutil, running

P = VehicleParams.from_config(VehicleConfig())
HOVER = P.hover_speed_rad_s
MAX = P.motor_max_rad_s[0]
SET_INTERVAL = 511


def test_heartbeat_and_telemetry_rates_and_message_interval() -> None:
    with running(config_with()) as emu:
        client = Client(emu.port)
        hb = client.connect()
        assert hb.type == mavlink.MAV_TYPE_QUADROTOR
        assert hb.get_srcSystem() == 1
        assert hb.get_srcComponent() == 1
        assert hb.system_status == mavlink.MAV_STATE_STANDBY
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        # ATTITUDE and LOCAL_POSITION_NED at 50 Hz: count over one second of wall time,
        # and check the sim-time spacing of the stamps.
        client.recv("ATTITUDE")
        start = time.monotonic()
        counts = {"ATTITUDE": 0, "LOCAL_POSITION_NED": 0}
        stamps: list[int] = []
        while time.monotonic() - start < 1.0:
            msg = client.recv(["ATTITUDE", "LOCAL_POSITION_NED"])
            counts[msg.get_type()] += 1
            if msg.get_type() == "ATTITUDE":
                stamps.append(msg.time_boot_ms)
        assert 40 <= counts["ATTITUDE"] <= 60, counts
        assert 40 <= counts["LOCAL_POSITION_NED"] <= 60, counts
        spacing = {b - a for a, b in itertools.pairwise(stamps)}
        assert spacing == {20}
        # HEARTBEAT at 1 Hz.
        first = client.recv("HEARTBEAT", timeout_s=1.5)
        t_first = time.monotonic()
        client.recv("HEARTBEAT", timeout_s=1.5)
        assert first is not None
        assert time.monotonic() - t_first == pytest.approx(1.0, abs=0.2)
        # SYS_STATUS and ESC_STATUS (rpm) come too.
        client.recv("SYS_STATUS", timeout_s=1.5)
        esc = decode_esc_status(bytes(client.recv("UNKNOWN_291").get_msgbuf()))
        assert esc is not None
        assert esc.rpm == (0, 0, 0, 0)  # disarmed
        # MAV_CMD_SET_MESSAGE_INTERVAL: ATTITUDE at 10 Hz.
        ack = client.command(SET_INTERVAL, 30, 100_000)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        client.recv("ATTITUDE")
        previous = client.recv("ATTITUDE")
        later = client.recv("ATTITUDE")
        assert later.time_boot_ms - previous.time_boot_ms == 100
        assert client.command(SET_INTERVAL, 12345, 100_000).result == (
            mavlink.MAV_RESULT_UNSUPPORTED
        )
        client.close()


def test_hover_at_trim_holds_altitude_actuator_convention() -> None:
    with running(config_with(clock="lockstep")) as emu:
        client = Client(emu.port)
        client.connect()
        loop = Lockstep(client)
        loop.idle()
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
        trim = [HOVER / MAX] * 4
        for _ in range(100):  # 5 s of sim time
            attitude, position = loop.step(None)
            client.motors(trim, attitude.time_boot_ms * 1000, mode="actuator")
        assert position.z == pytest.approx(-10.0, abs=1e-3)
        assert abs(position.vz) < 1e-3
        assert abs(attitude.roll) < 1e-6
        assert abs(attitude.pitch) < 1e-6
        esc = decode_esc_status(bytes(client.recv("UNKNOWN_291").get_msgbuf()))
        assert esc is not None
        assert all(abs(r - HOVER * 60 / (2 * math.pi)) <= 1 for r in esc.rpm)
        assert emu.vehicle.counters.accepted >= 99  # the last one may still be in flight
        client.close()


def fly_differential(omega: list[float], steps: int = 20) -> tuple[list[Any], list[Any]]:
    """Lockstep: arm, hold ``omega`` for ``steps`` steps; the states seen."""
    with running(config_with(clock="lockstep")) as emu:
        client = Client(emu.port)
        client.connect()
        loop = Lockstep(client)
        loop.idle()
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
        attitudes, positions = [], []
        for _ in range(steps):
            attitude, position = loop.step(omega)
            attitudes.append(attitude)
            positions.append(position)
        client.close()
    return attitudes, positions


def test_rear_motor_faster_pitches_nose_down_and_x_grows() -> None:
    attitudes, positions = fly_differential([HOVER - 10, HOVER, HOVER + 10, HOVER], steps=30)
    assert attitudes[-1].pitch < -math.radians(2)  # FRD: negative pitch is nose down
    assert positions[-1].x > positions[10].x > positions[0].x
    assert positions[-1].x > 0.05


def test_left_motor_faster_rolls_right_and_y_grows() -> None:
    attitudes, positions = fly_differential([HOVER, HOVER - 10, HOVER, HOVER + 10], steps=30)
    assert attitudes[-1].roll > math.radians(2)  # FRD: positive roll is right wing down
    assert positions[-1].y > positions[10].y > positions[0].y
    assert positions[-1].y > 0.05


def test_clockwise_pair_faster_yaws_left() -> None:
    attitudes, _ = fly_differential([HOVER + 20, HOVER - 20, HOVER + 20, HOVER - 20])
    assert attitudes[-1].yawspeed < -0.05  # FRD yaw rate: negative is counter-clockwise
    assert attitudes[-1].yaw < attitudes[5].yaw < 0.0


@pytest.mark.parametrize("initial", ["hover", "ground"])
def test_motor_commands_while_disarmed_are_ignored(initial: str) -> None:
    with running(config_with(clock="lockstep", initial=initial)) as emu:
        client = Client(emu.port)
        client.connect()
        loop = Lockstep(client)
        _, first_pos = loop.step([MAX] * 4)
        for _ in range(20):
            _, position = loop.step([MAX] * 4)
        assert position.time_boot_ms > first_pos.time_boot_ms  # commands advanced time
        assert (position.x, position.y, position.z) == (first_pos.x, first_pos.y, first_pos.z)
        assert position.z == (-10.0 if initial == "hover" else 0.0)
        assert position.vz == 0.0
        text = client.text("disarmed")
        assert text.severity == mavlink.MAV_SEVERITY_NOTICE
        status = client.recv("SYS_STATUS", timeout_s=1.5)
        assert status.errors_count2 >= 20
        esc = decode_esc_status(bytes(client.recv("UNKNOWN_291").get_msgbuf()))
        assert esc is not None
        assert esc.rpm == (0, 0, 0, 0)
        client.close()


def test_invalid_commands_refused_counted_and_not_applied() -> None:
    with running(config_with(clock="lockstep")) as emu:
        client = Client(emu.port)
        client.connect()
        loop = Lockstep(client)
        loop.idle()
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
        for _ in range(3):
            loop.step([HOVER] * 4)
        bad = [
            ([math.nan, HOVER, HOVER, HOVER], "motor_speed"),
            ([1.5, 0.4, 0.4, 0.4], "actuator"),
            ([-1.0, HOVER, HOVER, HOVER], "motor_speed"),
        ]
        for controls, mode in bad:
            attitude, _ = loop.step(None)
            client.motors(controls, attitude.time_boot_ms * 1000, mode=mode)
        attitude, _ = loop.step(None)
        client.mav.set_actuator_control_target_send(
            attitude.time_boot_ms * 1000, 7, 1, 1, [0.5] * 8
        )  # unknown group
        _, position = loop.step(None)
        # The held trim command stayed in force: still hovering level at 10 m.
        assert position.z == pytest.approx(-10.0, abs=1e-6)
        assert emu.vehicle.counters.refused_invalid == 4
        status = client.recv("SYS_STATUS", timeout_s=1.5)
        assert status.errors_count1 == 4
        client.text("refused")
        client.close()


def test_command_loss_failsafe_levels_and_lands_softly() -> None:
    # A roll torque pulse at 3 s (after the failsafe engaged: armed after the 0.55 s idle
    # stream, 0.5 s of hover commands, 0.5 s of silence) tilts the vehicle; the failsafe must
    # level it and land at its descent speed.
    config = config_with(
        clock="lockstep", lockstep_timeout_s=0.01, gusts=((3.0, 0.2, 0, 0, 0, 0.3, 0, 0),)
    )
    with running(config) as emu:
        client = Client(emu.port)
        client.connect()
        client.command(SET_INTERVAL, 0, 50_000)  # heartbeats at 20 Hz to see the mode change
        loop = Lockstep(client)
        loop.idle()
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
        for _ in range(10):  # hover commands for 0.5 s, then silence
            last, _ = loop.step([HOVER] * 4)
        assert last.time_boot_ms < 2000  # the failsafe engages before the pulse
        engaged = client.text("FAILSAFE", 5.0)
        assert engaged.severity == mavlink.MAV_SEVERITY_CRITICAL
        hb = client.recv("HEARTBEAT", 5.0, lambda m: m.custom_mode == 2)
        assert hb.system_status == mavlink.MAV_STATE_CRITICAL
        rolls: list[tuple[float, float]] = []  # (sim time s, roll rad)
        descent: list[tuple[float, float]] = []  # (altitude m, vz m/s down)
        while not any("failsafe landed" in m.text for m in client.texts):
            msg = client.recv(["ATTITUDE", "LOCAL_POSITION_NED", "STATUSTEXT"], 10.0)
            if msg.get_type() == "ATTITUDE":
                rolls.append((msg.time_boot_ms / 1000.0, msg.roll))
            elif msg.get_type() == "LOCAL_POSITION_NED":
                descent.append((-msg.z, msg.vz))
        landed = client.text("failsafe landed")
        match = re.search(r"at ([0-9.]+) m/s", landed.text)
        assert match is not None
        touchdown_m_s = float(match.group(1))
        assert 0.5 < touchdown_m_s <= 0.9  # about the 0.7 m/s failsafe descent
        assert max(abs(r) for t, r in rolls if t > 3.0) > math.radians(3)  # the pulse hit
        assert all(abs(r) < math.radians(1) for t, r in rolls if t > 5.5)  # levelled
        assert all(0.6 < vz < 0.8 for z, vz in descent if 0.05 < z < 5.0)
        hb = client.recv("HEARTBEAT", 5.0, lambda m: m.custom_mode == 1)
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == mavlink.MAV_STATE_STANDBY
        _, position = client.state()
        assert position.z == pytest.approx(0.0, abs=1e-9)
        vehicle = emu.vehicle
        assert vehicle.failsafe_touchdown_m_s == pytest.approx(touchdown_m_s, abs=0.01)
        limit = config.max_touchdown_speed_m_s
        assert all(s <= limit for s in vehicle.touchdown_speeds_m_s)
        print(
            f"failsafe touchdown {touchdown_m_s:.2f} m/s at sim time {vehicle.time_us / 1e6:.2f} s"
        )
        client.close()


def test_command_loss_failsafe_in_real_time() -> None:
    config = config_with(initial_altitude_m=1.0)
    with running(config) as emu:
        client = Client(emu.port)
        client.connect()
        stamp = client.stream_idle()
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
        for _ in range(10):  # 20 Hz for half a second, stamped with the latest state
            attitude = client.recv("ATTITUDE")
            stamp = max(stamp, attitude.time_boot_ms * 1000)
            client.motors([HOVER] * 4, stamp)
            client.recv("ATTITUDE")
        last_command = time.monotonic()
        client.text("FAILSAFE", 3.0)
        silence_s = time.monotonic() - last_command
        assert 0.45 <= silence_s <= 1.5
        landed = client.text("failsafe landed", 8.0)
        assert emu.vehicle.failsafe_touchdown_m_s is not None
        assert emu.vehicle.failsafe_touchdown_m_s <= 1.0
        assert "landed" in landed.text
        client.close()


def _frame(client: Client, build: Any) -> bytes:
    return bytes(build(client.mav).pack(client.mav))


def test_garbage_truncated_and_foreign_traffic_change_nothing() -> None:
    with running(config_with(clock="lockstep")) as emu:
        client = Client(emu.port)
        client.connect()
        loop = Lockstep(client)
        _, before = loop.step(None)
        sock, address = client.conn.port, ("127.0.0.1", emu.port)
        rng = random.Random(3)
        arm = _frame(client, lambda m: m.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        datagrams = [
            bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))) for _ in range(30)
        ]
        datagrams += [arm[:n] for n in (1, 5, 10, len(arm) - 1)]  # truncated
        datagrams += [arm[:-1] + bytes([arm[-1] ^ 0xFF])]  # bad CRC
        datagrams += [b"\xfd" + bytes(300), b"", b"\xfe\x00"]
        for data in datagrams:
            sock.sendto(data, address)
        # Well-formed messages for others: another system, another component.
        client.mav.command_long_send(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        client.mav.command_long_send(1, 7, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        client.mav.set_actuator_control_target_send(0, 2, 2, 1, [MAX] * 8)
        # Still alive and unchanged: disarmed, same state, no ACK for the foreign arms.
        hb = client.recv("HEARTBEAT", timeout_s=1.5)
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert emu.vehicle.armed is False
        _, after = client.state()
        assert (after.x, after.y, after.z, after.vz) == (before.x, before.y, before.z, before.vz)
        counters = emu.vehicle.counters
        assert counters.bad_frames >= 30
        assert counters.not_addressed == 3
        # ... and it still answers a proper request (after the stream arming needs).
        loop.idle()
        ack = client.arm()
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert ack.target_system == 1
        assert ack.target_component == 191
        # Armed: a full-throttle command for another system at the right stamp is not used.
        attitude, _ = loop.step(None)
        stamp = attitude.time_boot_ms * 1000
        client.mav.set_actuator_control_target_send(stamp, 2, 2, 1, [MAX] * 8)
        client.motors([HOVER] * 4, stamp)
        _, position = loop.step(None)
        assert position.z == pytest.approx(-10.0, abs=1e-6)
        client.close()


def test_arm_and_disarm_acks() -> None:
    with running(config_with(clock="lockstep", lockstep_timeout_s=0.05)) as emu:
        client = Client(emu.port)
        client.connect()
        assert client.arm().result == mavlink.MAV_RESULT_DENIED  # no command stream yet
        client.text("Arming denied: no offboard command stream")
        Lockstep(client).idle()
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED  # already armed
        assert client.arm(False).result == mavlink.MAV_RESULT_DENIED  # in flight
        client.text("disarm refused")
        assert client.arm(False, force=True).result == mavlink.MAV_RESULT_ACCEPTED
        hb = client.recv("HEARTBEAT", timeout_s=1.5)
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert client.command(400, 3.0).result == mavlink.MAV_RESULT_DENIED
        assert client.command(31010).result == mavlink.MAV_RESULT_UNSUPPORTED
        # forced disarm in flight: it falls and the crash is reported
        crash = client.text("CRASH", 10.0)
        assert crash.severity == mavlink.MAV_SEVERITY_CRITICAL
        assert emu.vehicle.plant.landed
        hb = client.recv("HEARTBEAT", 3.0, lambda m: m.custom_mode == GenericMode.CRASHED)
        assert hb.system_status == mavlink.MAV_STATE_EMERGENCY
        client.close()


def test_lockstep_resends_state_then_advances_alone() -> None:
    with running(config_with(clock="lockstep")) as emu:
        client = Client(emu.port)
        client.connect()
        first = client.recv("ATTITUDE")
        again = client.recv("ATTITUDE", timeout_s=0.6)
        assert again.time_boot_ms == first.time_boot_ms  # re-sent while waiting
        later = client.recv("ATTITUDE", 2.5, lambda m: m.time_boot_ms > first.time_boot_ms)
        assert later.time_boot_ms == first.time_boot_ms + 50  # one step on its own
        assert emu.vehicle.counters.lockstep_timeouts >= 1
        client.close()


def test_connect_mode_sends_to_a_listening_peer() -> None:
    peer: Any = mavutil.mavlink_connection(
        "udpin:127.0.0.1:0", source_system=1, source_component=191, dialect="common"
    )
    port = peer.port.getsockname()[1]
    try:
        with running(config_with(), url=f"udpout:127.0.0.1:{port}") as emu:
            assert emu.url.startswith("udpout:127.0.0.1:")
            hb = peer.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
            assert hb is not None
            assert hb.get_srcSystem() == 1
            peer.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            ack = peer.recv_match(type="COMMAND_ACK", blocking=True, timeout=3.0)
            assert ack is not None
            assert ack.result == mavlink.MAV_RESULT_DENIED  # answered; no command stream
    finally:
        peer.close()


def test_lockstep_idle_stream_while_disarmed_steps_once_per_answer_then_arms() -> None:
    with running(config_with(clock="lockstep", initial="ground")) as emu:
        client = Client(emu.port)
        client.connect()
        assert client.arm().result == mavlink.MAV_RESULT_DENIED  # nothing streamed yet
        loop = Lockstep(client)
        stamps = [loop.step([0.0] * 4)[0].time_boot_ms for _ in range(6)]
        assert client.arm().result == mavlink.MAV_RESULT_DENIED  # 0.3 s of stream: too short
        stamps += [loop.step([0.0] * 4)[0].time_boot_ms for _ in range(5)]
        assert [b - a for a, b in itertools.pairwise(stamps)] == [50] * 10  # one step each
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
        hb = client.recv("HEARTBEAT", 1.5, lambda m: m.base_mode & 128)
        assert (hb.custom_mode, hb.system_status) == (1, mavlink.MAV_STATE_ACTIVE)
        counters = emu.vehicle.counters
        assert counters.lockstep_timeouts == 0
        assert counters.idle_disarmed == 11
        assert counters.refused_disarmed == 0
        assert (counters.arms_refused, counters.arms_accepted) == (2, 1)
        assert not any("disarmed" in m.text for m in client.texts)  # idle: quiet
        denied = [m for m in client.texts if m.text == "Arming denied: no offboard command stream"]
        assert len(denied) == 2  # each sent before its ACK
        client.close()


def test_modes_on_request_over_udp() -> None:
    with running(config_with(clock="lockstep", initial_altitude_m=2.0)) as emu:
        client = Client(emu.port)
        client.connect()
        client.command(SET_INTERVAL, 0, 50_000)  # heartbeats at 20 Hz (wall)
        loop = Lockstep(client)
        loop.idle()
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
        loop.step([HOVER] * 4)
        assert client.command(17).result == mavlink.MAV_RESULT_ACCEPTED  # NAV_LOITER_UNLIM
        client.text("mode hold")
        hb = client.recv("HEARTBEAT", 2.0, lambda m: m.custom_mode == GenericMode.HOLD)
        assert hb.system_status == mavlink.MAV_STATE_ACTIVE
        for _ in range(5):
            loop.step([MAX] * 4)  # ignored in HOLD, but the stream stays live
        client.text("cmd ignored, hold")
        ack = client.command(176, 1, GenericMode.OFFBOARD)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        client.text("mode offboard")
        assert client.command(176, 1, GenericMode.LAND).result == mavlink.MAV_RESULT_DENIED
        loop.step([HOVER] * 4)
        assert client.command(21).result == mavlink.MAV_RESULT_ACCEPTED  # NAV_LAND
        client.recv("HEARTBEAT", 2.0, lambda m: m.custom_mode == GenericMode.LAND)
        while not any("landed, disarmed" in m.text for m in client.texts):
            loop.step([0.0] * 4, timeout_s=3.0)
        hb = client.recv("HEARTBEAT", 2.0, lambda m: not m.base_mode & 128)
        assert (hb.custom_mode, hb.system_status) == (1, mavlink.MAV_STATE_STANDBY)
        assert emu.vehicle.touchdown_speeds_m_s[-1] == pytest.approx(0.7, abs=0.1)
        assert emu.vehicle.counters.mode_changes == 4  # hold, offboard, land, offboard
        client.close()
