"""``offboard demo``: fly the paper's helix (section 5.1) and print tracking metrics.

By default the full loop flies over UDP loopback: ``offboard-sim`` (the vehicle stand-in)
and ``offboard run`` (the daemon) start as separate processes, in lockstep, and the daemon
flies the helix from the emulator's hover at 10 m. ``--realtime`` flies the same on the
wall clock; ``--in-process`` flies the MPC against the RK4 plant without sockets.
``--link-loss`` / ``--link-jitter-ms`` / ``--link-seed`` pass through to ``offboard-sim
serve`` (faults on the datagrams the emulator sends; jitter in real time only).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any

from offboard.config import Config, load_config
from offboard.core.model import VehicleParams, hover_trim
from offboard.core.reference import Helix
from offboard.errors import OffboardError

HELIX = "helix r = 2 m, w = 0.2 rad/s, climb 0.2 m/s (paper section 5.1)"


def _in_process(config: Config, duration_s: float) -> dict[str, Any]:
    from sim.experiments.backend import InProcessBackend
    from sim.experiments.flights import FlightSpec
    from sim.experiments.metrics import flight_metrics
    from sim.plant import PlantOptions

    params = VehicleParams.from_config(config.vehicle)
    helix = Helix()
    xi, _ = hover_trim(params, 0.0)
    xi[0] = helix.radius_m
    spec = FlightSpec(
        key="demo-helix",
        label="MPC helix",
        config=config.replace(controller="mpc"),
        initial_state=tuple(float(v) for v in xi),
        reference=helix,
        duration_s=duration_s,
        plant_options=PlantOptions(),
        rms_after_s=10.0,
    )
    record = InProcessBackend().fly(spec)
    metrics = flight_metrics(record)
    return {
        "mode": "in-process",
        "position_rms_after_10s_m": metrics.tracking_rms_m,
        "max_tilt_deg": max(metrics.peak_roll_deg, metrics.peak_pitch_deg),
        "statuses": dict(Counter(record.status)),
        "solve_time_p99_ms": metrics.solve_time_p99_ms,
        "real_time_factor": duration_s / record.wall_time_s,
    }


def _link_fault_args(args: argparse.Namespace) -> tuple[str, ...]:
    """The ``offboard-sim serve`` link-fault options the demo was given."""
    out: list[str] = []
    for option, value in (
        ("--link-loss", args.link_loss),
        ("--link-jitter-ms", args.link_jitter_ms),
        ("--link-seed", args.link_seed),
    ):
        if value is not None:
            out += [option, str(value)]
    return tuple(out)


def _over_mavlink(
    config: Config,
    duration_s: float,
    lockstep: bool,
    emulator_args: tuple[str, ...] = (),
    autopilot: str = "generic",
    link: str = "udp",
    keep_logs: bool = False,
) -> dict[str, Any]:
    from offboard_tools.sitl import AUTOPILOT_ARGS, LINKS, fly_sitl, temporary_workdir

    helix_config = config.replace(reference=dataclasses.replace(config.reference, kind="helix"))
    print(
        f"demo: starting offboard-sim ({autopilot}) and offboard run over {link} loopback "
        f"({'lockstep' if lockstep else 'real time'}), flying {duration_s:g} s ...",
        file=sys.stderr,
    )
    with temporary_workdir(keep=keep_logs) as work:
        result = fly_sitl(
            helix_config,
            duration_s,
            lockstep=lockstep,
            emulator_args=(*AUTOPILOT_ARGS[autopilot], *emulator_args),
            workdir=work,
            timeout_s=duration_s * 3 + 60,
            link=LINKS[link],
        )
    summary = result.summary
    metrics = result.metrics
    return {
        "mode": "mavlink-lockstep" if lockstep else "mavlink-realtime",
        "autopilot": autopilot,
        "link": link,
        "emulator_args": list(emulator_args),
        "position_rms_after_10s_m": metrics.get("tracking_rms_m"),
        "max_tilt_deg": metrics.get("max_tilt_deg"),
        "statuses": {k[6:]: v for k, v in metrics.items() if k.startswith("ticks_")},
        "final_position_m": metrics.get("final_position_m"),
        "daemon": {k: summary[k] for k in sorted(summary) if not isinstance(summary[k], dict)},
        "flight_log": str(result.flight_log) if keep_logs else None,
        "logs": str(Path(result.workdir)) if keep_logs else None,
    }


def run_demo(args: argparse.Namespace) -> int:
    """Fly the helix and print JSON metrics on stdout."""
    config = load_config(args.config)
    faults = _link_fault_args(args)
    if args.in_process and (faults or args.autopilot != "generic" or args.link != "udp"):
        raise OffboardError(
            "--link-loss / --link-jitter-ms / --autopilot / --link need a flight over MAVLink"
        )
    if args.link_jitter_ms and not args.realtime:
        raise OffboardError("--link-jitter-ms needs --realtime (lockstep has no wall clock)")
    if args.in_process:
        metrics = _in_process(config, args.duration)
    else:
        metrics = _over_mavlink(
            config,
            args.duration,
            not args.realtime,
            faults,
            args.autopilot,
            args.link,
            keep_logs=args.keep_logs,
        )
    print(json.dumps({"reference": HELIX, "duration_s": args.duration, **metrics}, indent=1))
    return 0


def register(subparsers: Any) -> None:
    """Add ``demo`` to the ``offboard`` CLI."""
    demo = subparsers.add_parser("demo", help="fly the paper's helix and print tracking metrics")
    demo.add_argument("--config", default=None, help="YAML config (default: built-in paper tuning)")
    demo.add_argument("--duration", type=float, default=60.0, help="flight time, s")
    mode = demo.add_mutually_exclusive_group()
    mode.add_argument("--realtime", action="store_true", help="over MAVLink on the wall clock")
    mode.add_argument("--in-process", action="store_true", help="no sockets: MPC + RK4 plant")
    demo.add_argument(
        "--link-loss",
        type=float,
        metavar="FRACTION",
        help="emulator drops this share of its datagrams",
    )
    demo.add_argument(
        "--link-jitter-ms", type=float, metavar="MAX", help="and delays the rest 0..MAX ms"
    )
    demo.add_argument("--link-seed", type=int, help="seed of the link faults")
    demo.add_argument(
        "--autopilot",
        choices=("generic", "px4", "ardupilot"),
        default="generic",
        help="the autopilot offboard-sim plays (default generic: per-motor commands; px4 and "
        "ardupilot take body rates and thrust through their own rate loop)",
    )
    demo.add_argument(
        "--link",
        choices=("udp", "tcp", "pty"),
        default="udp",
        help="the daemon's link to the emulator (default udp; pty: a pty pair at 921600 baud)",
    )
    demo.add_argument(
        "--keep-logs",
        action="store_true",
        help=(
            "keep the flight's temporary directory (offboard-sim and daemon logs, flight CSV)"
            " and print its path; without it the directory is removed after a good flight"
        ),
    )
    demo.set_defaults(func=run_demo)
