"""``offboard demo``: fly the paper's helix (section 5.1) and print tracking metrics.

For now the flight is in-process (the MPC and the RK4 plant at Ts/10); it becomes the full
MAVLink loop (emulator and daemon over UDP) once both exist.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter
from typing import Any

import numpy as np

from offboard.config import load_config
from offboard.control.mpc import MPC
from offboard.model import VehicleParams, hover_trim
from offboard.reference import Helix


def run_demo(args: argparse.Namespace) -> int:
    """Fly the helix and print JSON metrics."""
    from sim.closed_loop import fly, tracking_rms_m
    from sim.plant import Plant

    config = load_config(args.config)
    params = VehicleParams.from_config(config.vehicle)
    helix = Helix()
    xi, u = hover_trim(params, 0.0)
    xi[0] = helix.radius_m
    start = time.perf_counter()
    log = fly(MPC(config), Plant(params, xi), helix, args.duration, config.mpc.period_s, u)
    wall_s = time.perf_counter() - start
    y = log.outputs()
    metrics: dict[str, Any] = {
        "mode": "in-process",
        "reference": "helix r=2 m, w=0.2 rad/s, climb 0.2 m/s (paper 5.1)",
        "duration_s": args.duration,
        "position_rms_after_10s_m": tracking_rms_m(log, after_s=10.0),
        "peak_roll_deg": float(np.degrees(np.abs(y[:, 3]).max())),
        "peak_pitch_deg": float(np.degrees(np.abs(y[:, 4]).max())),
        "peak_yaw_deg": float(np.degrees(np.abs(y[:, 5]).max())),
        "statuses": dict(Counter(log.status)),
        "solve_time_p99_ms": float(np.percentile(log.solve_time_s, 99) * 1e3),
        "real_time_factor": args.duration / wall_s if wall_s > 0 else math.inf,
    }
    print(json.dumps(metrics, indent=1))
    return 0


def register(subparsers: Any) -> None:
    """Add ``demo`` to the ``offboard`` CLI."""
    demo = subparsers.add_parser("demo", help="fly the paper's helix and print tracking metrics")
    demo.add_argument("--config", default=None, help="YAML config (default: built-in paper tuning)")
    demo.add_argument("--duration", type=float, default=60.0, help="flight time, s")
    demo.set_defaults(func=run_demo)
