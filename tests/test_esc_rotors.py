"""Measured rotor speeds: ESC_STATUS -> the vehicle link -> the daemon -> the compensator."""

from __future__ import annotations

import dataclasses
import math
import select
import socket
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from offboard.config import Config
from offboard.core.control.flight import FlightController, make_flight_controller
from offboard.io.udp import UdpEndpoint
from offboard.mavlink.codec import Encoder
from offboard.mavlink.messages import EscStatus
from tests.test_daemon_fake import FakeVehicle, make_config, start

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def _rotor_config(config: Config) -> Config:
    """The MPC with rotor speeds as states (the only case measured rotors are used), and no
    actuator delay (so a command recorded at t acts from t)."""
    mpc = dataclasses.replace(config.mpc, motor_time_constant_s=0.03, actuator_delay_s=0.0)
    return config.replace(mpc=mpc)


def test_measured_rotors_replace_the_open_loop_estimate() -> None:
    """A measurement changes the carried rotor states; without rotor states it is ignored."""
    flight = make_flight_controller(_rotor_config(Config()), clock=lambda: 0.0)
    comp = flight.compensator
    assert comp.rotor_states
    u_hover = comp.model.u_bar
    comp.reset(u_hover, 0.0)
    comp.record(u_hover + 40.0, 0.0)  # a command 40 rad/s above hover from t = 0
    state = comp.model.x_bar[:12]
    open_loop = comp.carry(state, 0.05, 0.05)[12:]
    # tau 30 ms: after 50 ms the estimate is most of the way to the command.
    assert open_loop == pytest.approx(u_hover + 40.0 * (1 - math.exp(-0.05 / 0.03)), abs=1e-6)
    measured = u_hover + 5.0  # the rotors really lag more
    comp.measured_rotors(measured, 0.05)
    assert comp.carry(state, 0.05, 0.05)[12:] == pytest.approx(measured, abs=1e-9)
    # Through FlightController.step: the measurement enters at now - rotor_age_s.
    fresh = make_flight_controller(_rotor_config(Config()), clock=lambda: 0.0)
    fresh.reset(state, u_hover, 0.0)
    fresh.step(state, np.zeros((fresh.horizon, 6)), 0.0, 0.1, measured, rotor_age_s=0.02)
    # measured at 0.08, then through the lag towards the hover command in force until 0.1
    decayed = u_hover + 5.0 * math.exp(-0.02 / 0.03)
    assert fresh.compensator._rotor_time_s == pytest.approx(0.1)
    assert fresh.compensator._rotor_rad_s == pytest.approx(decayed, abs=1e-6)
    no_rotor_states = Config().replace(
        mpc=dataclasses.replace(Config().mpc, motor_time_constant_s=0.0)
    )
    plain = make_flight_controller(no_rotor_states, clock=lambda: 0.0).compensator
    plain.measured_rotors(measured, 1.0)  # no rotor states: nothing to replace
    assert plain.carry(state, 1.0, 1.0).shape == (12,)


def _esc_frame(rpm: tuple[int, int, int, int], time_usec: int, index: int = 0) -> bytes:
    return Encoder(1, 1).pack(EscStatus(time_usec, rpm, index))


def test_vehicle_link_types_and_validates_esc_status() -> None:
    from offboard.daemon.links import MeasuredRotors, VehicleLink

    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sender.bind(("127.0.0.1", 0))
    link = VehicleLink(UdpEndpoint(f"udpout:127.0.0.1:{sender.getsockname()[1]}", 1, 191), 1, 1)
    try:
        assert link.measure_rotors((3, 2, 1, 0), (471.0, 471.0, 471.0, 471.0))
        port = link.endpoint.local_port
        sender.sendto(_esc_frame((1000, 2000, 3000, 4000), 5_000), ("127.0.0.1", port))
        sender.sendto(_esc_frame((1000, 2000, 3000, 10_000), 6_000), ("127.0.0.1", port))
        sender.sendto(_esc_frame((1000, 2000, 3000, 4000), 7_000, index=4), ("127.0.0.1", port))
        got: list[Any] = []
        for _ in range(50):
            select.select([link.fileno()], [], [], 0.1)
            got += [v for _, v, _, _ in link.receive()]
            if len(got) + link.rejected >= 3:
                break
        typed = [v for v in got if isinstance(v, MeasuredRotors)]
        assert len(typed) == 1
        # channels (3, 2, 1, 0): motor 1 is in slot 3.
        expected = [r / RPM_PER_RAD_S for r in (4000, 3000, 2000, 1000)]
        assert typed[0].rad_s == pytest.approx(expected)
        assert typed[0].time_usec == 5_000
        assert link.rejected == 1  # 10 000 rpm = 1047 rad/s > 2 x 471
        assert "ESC_STATUS motor 1" in link.last_rejection
        assert got.count(None) == 1  # another ESC block: relayed, not typed
        assert not link.measure_rotors((0, 1, 2, 5), (471.0,) * 4)  # two blocks: not typed
    finally:
        link.endpoint.close()
        sender.close()


def test_esc_status_reaches_the_controller(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Lockstep daemon against a scripted vehicle: the ESC stamped before the state is used."""
    seen: list[tuple[Any, float]] = []
    original = FlightController.step

    def spy(self: FlightController, *args: Any, **kwargs: Any) -> Any:
        rotor = args[4] if len(args) > 4 else kwargs.get("rotor_rad_s")
        age = args[5] if len(args) > 5 else kwargs.get("rotor_age_s", 0.0)
        seen.append((None if rotor is None else np.array(rotor), float(age)))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(FlightController, "step", spy)
    config = _rotor_config(make_config(tmp_path, motor_channels=(3, 2, 1, 0)))
    vehicle = FakeVehicle()
    running = start(vehicle, config)
    seen.clear()  # (the controller's trial flew its ticks while the daemon was built)
    try:
        vehicle.state(1000)  # no ESC yet: open loop
        vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
        esc = _esc_frame((1800, 1810, 1820, 1830), 1_000_000)
        assert vehicle.daemon is not None
        vehicle.sock.sendto(esc, vehicle.daemon)
        vehicle.state(1050)  # the ESC stamped 50 ms before it: used, 50 ms old
        vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
        vehicle.state(1300)  # the newest ESC is 300 ms old: not used
        vehicle.expect("SET_ACTUATOR_CONTROL_TARGET")
    finally:
        summary = running.finish()
        vehicle.close()
    assert [rotor is None for rotor, _ in seen] == [True, False, True]
    rotor, age = seen[1]
    assert rotor == pytest.approx([r / RPM_PER_RAD_S for r in (1830, 1820, 1810, 1800)])
    assert age == pytest.approx(0.05)
    assert summary.rotor_measurements_used == 1
