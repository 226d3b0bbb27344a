"""The daemon's state-in to command-out latency per output mode, in process (a bench, not a test).

``python -m tests.bench_outputs [--ticks N]`` runs the daemon (lockstep, real UDP loopback)
against a scripted vehicle - the generic one (``actuator``, ``motor_speed``) and a PX4
(``attitude_rate``: parameters answered, OFFBOARD and the arm acknowledged) - that streams a
hovering state and waits for each answer, and prints, per mode, the daemon's own latency
(arrival of the state datagram that completes a tick to the departure of its command),
p50 / p99 / max in ms, as JSON. The same harness for every mode, so the figures compare; the
emulator-backed ``offboard bench loop`` measures the per-motor modes in a real flight.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from offboard.config import Config
from offboard.daemon.run import build_daemon
from offboard.daemon.seams import BasicGcsHandler
from offboard.mavlink.px4_modes import OFFBOARD_MODE, POSCTL_MODE
from tests.test_daemon_autopilots import PX4_PARAMS, Autopilot
from tests.test_daemon_fake import Running


def bench(mode: str, ticks: int, workdir: Path) -> dict[str, Any]:
    px4 = mode == "attitude_rate"
    autopilot = mavlink2.MAV_AUTOPILOT_PX4 if px4 else mavlink2.MAV_AUTOPILOT_GENERIC
    vehicle = Autopilot(autopilot, dict(PX4_PARAMS) if px4 else {})
    vehicle.ignore_first.clear()
    c = Config()
    config = c.replace(
        daemon=dataclasses.replace(
            c.daemon, clock="lockstep", log_dir=str(workdir), output_mode=mode, arm_on_start=True
        ),
        link=dataclasses.replace(
            c.link, gcs_url="none", vehicle_url=f"udpout:127.0.0.1:{vehicle.port}"
        ),
    )
    running = Running(build_daemon(config, environ={}, handler_factory=BasicGcsHandler))
    try:
        vehicle.expect("HEARTBEAT")
        idle_mode, flying_mode = (POSCTL_MODE, OFFBOARD_MODE) if px4 else (1, 1)
        vehicle.beat(idle_mode)
        t_ms, armed = 0, False
        deadline = time.monotonic() + 20.0
        while not armed and time.monotonic() < deadline:
            t_ms += 50
            for msg in vehicle.step(t_ms):
                if msg.get_type() == "COMMAND_LONG" and msg.command in (176, 400):
                    vehicle.send(mavlink2.MAVLink_command_ack_message(msg.command, 0, 0, 0, 1, 191))
                    if msg.command == 400:
                        vehicle.beat(flying_mode, armed=True)
                        armed = True
        for k in range(ticks):
            t_ms += 50
            if k % 20 == 0:
                vehicle.beat(flying_mode, armed=True)
            vehicle.step(t_ms)
    finally:
        summary = running.finish()
        vehicle.close()
    return {
        "output_mode": mode,
        "commanded_ticks": summary.commanded_ticks,
        "latency_p50_ms": round(summary.latency_p50_ms, 3),
        "latency_p99_ms": round(summary.latency_p99_ms, 3),
        "latency_max_ms": round(summary.latency_max_ms, 3),
        "processing_p99_ms": round(summary.processing_p99_ms, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=2000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = [
            bench(m, args.ticks, Path(tmp)) for m in ("actuator", "motor_speed", "attitude_rate")
        ]
    print(json.dumps({"target_p99_ms": 1.0, "modes": out}, indent=2))


if __name__ == "__main__":
    main()
