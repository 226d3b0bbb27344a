"""``offboard-sim bench``: plant real-time factor and lockstep round trip, as JSON.

* ``plant``: :meth:`sim.plant.Plant.advance` over Ts at hover (RK4 at Ts/10), sim seconds
  per wall second;
* ``vehicle``: the emulator core stepping Ts in physics steps (plant + failsafe logic);
* ``lockstep``: an ``offboard-sim serve --lockstep`` subprocess on an ephemeral port driven
  by a minimal pymavlink client: the round trip from sending the command for t_k to having
  ATTITUDE and LOCAL_POSITION_NED of t_k+1, and the resulting speed-up over real time.
"""

from __future__ import annotations

import argparse
import json
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from offboard.config import Config
from offboard.core.model import VehicleParams, hover_trim
from offboard.errors import OffboardError
from offboard.mavlink.messages import ActuatorTarget, CommandLong, Peer
from offboard.mavlink.motors import GROUP_MOTOR_SPEED
from sim.config import EmulatorConfig
from sim.plant import Plant
from sim.plant_setup import plant_setup
from sim.vehicle import Vehicle, VehicleSettings

STARTUP_TIMEOUT_S = 20.0
STEP_TIMEOUT_S = 2.0
IDLE_STEPS = 11
"""Idle commands answered before the arm request: the emulator arms only on a live command
stream (``arm_stream_s``, 0.5 s by default: 10 periods of 50 ms, plus the one it waits in)."""


def plant_rtf(steps: int) -> float:
    """Real-time factor of the bare plant over ``steps`` periods of Ts."""
    config = Config()
    period_s = config.mpc.period_s
    p = VehicleParams.from_config(config.vehicle)
    xi, u = hover_trim(p)
    plant = Plant(p, xi)
    start = time.perf_counter()
    for _ in range(steps):
        plant.advance(u, period_s)
    return steps * period_s / (time.perf_counter() - start)


def vehicle_rtf(steps: int) -> float:
    """Real-time factor of the emulator core: idle stream, arm, then per step one hover
    command + Ts.

    Raises:
        OffboardError: the vehicle refused to arm.
    """
    config, emu = Config(), EmulatorConfig()
    settings = VehicleSettings.from_config(config, emu, lockstep=True)
    vehicle = Vehicle(settings, plant_setup(config, emu, emu.physics_step_s))
    source, target = Peer(1, 191), Peer(1, 1)
    idle = (0.0,) * 8
    for _ in range(IDLE_STEPS):
        stamp = vehicle.expected_stamp_us
        vehicle.handle(ActuatorTarget(source, target, stamp, GROUP_MOTOR_SPEED, idle))
        vehicle.step(settings.period_us)
    vehicle.handle(CommandLong(source, target, 400, (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)))
    if not vehicle.armed:
        raise OffboardError("bench: the emulated vehicle refused to arm")
    hover = hover_trim(VehicleParams.from_config(config.vehicle))[1]
    controls = (*(float(w) for w in hover), 0.0, 0.0, 0.0, 0.0)
    start = time.perf_counter()
    for _ in range(steps):
        stamp = vehicle.expected_stamp_us
        vehicle.handle(ActuatorTarget(source, target, stamp, GROUP_MOTOR_SPEED, controls))
        vehicle.step(settings.period_us)
        vehicle.publish_state()
        vehicle.drain()
    return steps * config.mpc.period_s / (time.perf_counter() - start)


class _BenchClient:
    """A minimal MAVLink 2 client (sysid 1, compid 191) on a plain UDP socket."""

    def __init__(self, port: int):
        self.address = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        self.sock.sendto(bytes(msg.pack(self.mav)), self.address)
        self.mav.seq = (self.mav.seq + 1) % 256

    def recv(self, kinds: set[str], timeout_s: float) -> list[Any]:
        """Messages up to and including the first of one of ``kinds``."""
        deadline = time.monotonic() + timeout_s
        out: list[Any] = []
        while True:
            left = deadline - time.monotonic()
            readable, _, _ = select.select([self.sock], [], [], max(0.0, left))
            if not readable:
                raise OffboardError(f"bench: no {sorted(kinds)} within {timeout_s} s")
            data = self.sock.recv(65535)
            for msg in self.parser.parse_buffer(data) or []:
                out.append(msg)
                if msg.get_type() in kinds:
                    return out

    def state_ms(self, after_ms: int) -> int:
        """Wait for ATTITUDE and LOCAL_POSITION_NED newer than ``after_ms``; their time."""
        attitude_ms = -1
        while True:
            for msg in self.recv({"LOCAL_POSITION_NED", "ATTITUDE"}, STEP_TIMEOUT_S):
                kind = msg.get_type()
                if kind == "ATTITUDE" and msg.time_boot_ms > after_ms:
                    attitude_ms = msg.time_boot_ms
                elif kind == "LOCAL_POSITION_NED" and msg.time_boot_ms == attitude_ms:
                    return attitude_ms

    def close(self) -> None:
        self.sock.close()


def lockstep_round_trip(steps: int) -> dict[str, float]:
    """Drive a lockstep ``offboard-sim`` subprocess for ``steps`` steps; timing figures."""
    with tempfile.TemporaryDirectory() as tmp:
        port_file = Path(tmp) / "port"
        command = [
            sys.executable,
            "-m",
            "sim.cli",
            "serve",
            "--lockstep",
            "--listen",
            "udpin:127.0.0.1:0",
            "--port-file",
            str(port_file),
        ]
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        try:
            return _drive(proc, port_file, steps)
        finally:
            proc.terminate()
            proc.wait(timeout=10)
            if proc.stdout is not None:
                proc.stdout.close()


def _drive(proc: subprocess.Popen[bytes], port_file: Path, steps: int) -> dict[str, float]:
    if proc.stdout is None:
        raise OffboardError("bench: no stdout from offboard-sim")
    readable, _, _ = select.select([proc.stdout], [], [], STARTUP_TIMEOUT_S)
    if not readable or not proc.stdout.readline():
        raise OffboardError("bench: offboard-sim did not start")
    client = _BenchClient(int(port_file.read_text(encoding="utf-8")))
    try:
        client.send(client.mav.heartbeat_encode(18, 8, 0, 0, 0))
        last_ms = client.state_ms(-1)
        for _ in range(IDLE_STEPS):  # the live command stream arming needs
            client.send(
                client.mav.set_actuator_control_target_encode(
                    last_ms * 1000, GROUP_MOTOR_SPEED, 1, 1, [0.0] * 8
                )
            )
            last_ms = client.state_ms(last_ms)
        client.send(client.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        ack = client.recv({"COMMAND_ACK"}, STEP_TIMEOUT_S)[-1]
        if ack.result != 0:
            raise OffboardError(f"bench: offboard-sim refused to arm (MAV_RESULT {ack.result})")
        hover = hover_trim(VehicleParams.from_config(Config().vehicle))[1]
        controls = [float(w) for w in hover] + [0.0] * 4
        round_trips: list[float] = []
        start = time.perf_counter()
        first_ms = last_ms
        for _ in range(steps):
            sent = time.perf_counter()
            msg = client.mav.set_actuator_control_target_encode(
                last_ms * 1000, GROUP_MOTOR_SPEED, 1, 1, controls
            )
            client.send(msg)
            last_ms = client.state_ms(last_ms)
            round_trips.append(time.perf_counter() - sent)
        wall_s = time.perf_counter() - start
    finally:
        client.close()
    ordered = sorted(round_trips)
    return {
        "steps": float(steps),
        "round_trip_median_ms": 1e3 * statistics.median(ordered),
        "round_trip_p99_ms": 1e3 * ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))],
        "speedup_x_realtime": (last_ms - first_ms) / 1000.0 / wall_s,
    }


def register(subparsers: Any) -> None:
    """Add the ``bench`` subcommand."""
    p = subparsers.add_parser("bench", help="plant real-time factor and lockstep round trip")
    p.add_argument("--steps", type=int, default=400, help="periods of Ts per figure")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the figures as one JSON object."""
    steps = max(10, args.steps)
    figures = {
        "plant_rtf": plant_rtf(steps),
        "vehicle_rtf": vehicle_rtf(steps),
        "lockstep": lockstep_round_trip(steps),
    }
    print(json.dumps(figures, indent=2))
    return 0
