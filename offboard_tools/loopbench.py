"""``offboard bench loop``: the full MAVLink loop's latency and real-time factor, as JSON.

Flies the helix in lockstep against ``offboard-sim`` over UDP loopback (two processes) and
reports, from the daemon's own measurements:

* latency from the arrival of the state datagram that completes a tick (the
  LOCAL_POSITION_NED of a stamp) to the departure of its command (SET_ACTUATOR_CONTROL_TARGET,
  or SET_ATTITUDE_TARGET against ``--autopilot px4|ardupilot``),
  p50 / p99 / max (target p99 <= 1 ms);
* of which processing: from the daemon reading that datagram to the command leaving
  (the rest is the kernel waking the daemon up), p50 / p99; in real time, from the tick's
  start to the command leaving;
* the real-time factor of the whole lockstep loop: flight time over the wall time from the
  first command to the end (target >= 50x); it includes the emulator's plant integration.

With ``--realtime`` it flies the same reference in real time and reports the tick jitter and
the state's age at the tick (from the vehicle's stamp: the link's delay included), p50 / p99.
``--link tcp`` / ``--link pty`` fly over TCP loopback or a pty pair at 921600 baud instead of
UDP: a stream has no kernel receive timestamp, so there the arrival is the read and the
latency is the processing.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
from pathlib import Path
from typing import Any

from offboard.config import Config, load_config
from offboard.config.schema import OutputModeSetting
from offboard_tools.sitl import (
    AUTOPILOT_ARGS,
    SitlAutopilot,
    SitlLink,
    fly_sitl,
    temporary_workdir,
)

OUTPUT_MODES: tuple[tuple[SitlAutopilot, OutputModeSetting], ...] = (
    ("generic", "actuator"),
    ("generic", "motor_speed"),
    ("px4", "attitude_rate"),
    ("ardupilot", "attitude_rate"),
)
"""``--every-output-mode``: each output mode against an autopilot that takes it."""


def _fly(
    config: Config,
    args: argparse.Namespace,
    autopilot: SitlAutopilot,
    output_mode: OutputModeSetting,
    link: SitlLink,
) -> dict[str, Any]:
    busy_poll_s = config.daemon.busy_poll_s if args.busy_poll_s is None else args.busy_poll_s
    config = config.replace(
        reference=dataclasses.replace(config.reference, kind="helix"),
        daemon=dataclasses.replace(config.daemon, output_mode=output_mode, busy_poll_s=busy_poll_s),
    )
    with contextlib.ExitStack() as scratch:
        if args.workdir:
            workdir = Path(args.workdir) / f"{autopilot}-{output_mode}"
        else:
            workdir = scratch.enter_context(temporary_workdir())
        result = fly_sitl(
            config,
            args.duration,
            lockstep=not args.realtime,
            emulator_args=AUTOPILOT_ARGS[autopilot],
            workdir=workdir,
            timeout_s=args.duration * (1.5 if args.realtime else 0.5) + 60.0,
            link=link,
        )
    s = result.summary
    return {
        "autopilot": autopilot,
        "output_mode": output_mode,
        "clock": s["clock"],
        "link": link,
        "busy_poll_s": config.daemon.busy_poll_s,
        "flight_time_s": s["flight_time_s"],
        "commanded_ticks": s["commanded_ticks"],
        "latency_p50_ms": s["latency_p50_ms"],
        "latency_p99_ms": s["latency_p99_ms"],
        "latency_max_ms": s["latency_max_ms"],
        "processing_p50_ms": s["processing_p50_ms"],
        "processing_p99_ms": s["processing_p99_ms"],
        "real_time_factor": s["real_time_factor"],
        "jitter_p50_ms": s["jitter_p50_ms"],
        "jitter_p99_ms": s["jitter_p99_ms"],
        "overruns": s["overruns"],
        "state_age_p50_ms": s["state_age_p50_ms"],
        "state_age_p99_ms": s["state_age_p99_ms"],
        "rx_bad": s["rx_bad"],
        "tracking_rms_m": result.metrics.get("tracking_rms_m"),
        "max_tilt_deg": result.metrics.get("max_tilt_deg"),
        "targets": {"latency_p99_ms": 1.0, "real_time_factor": 50.0},
        "log": str(result.flight_log),
    }


def run_loop_bench(args: argparse.Namespace) -> int:
    """Fly and print the JSON figures (a list with ``--every-output-mode``)."""
    config = load_config(args.config)
    if args.every_output_mode:
        runs = [_fly(config, args, ap, mode, args.link) for ap, mode in OUTPUT_MODES]
        print(json.dumps(runs, indent=2))
        return 0
    print(json.dumps(_fly(config, args, args.autopilot, args.output_mode, args.link), indent=2))
    return 0


def register(kinds: Any) -> None:
    """Add ``loop`` to the ``offboard bench`` kinds (or ``bench-loop`` to a top-level parser)."""
    loop = kinds.add_parser("loop", help="full MAVLink loop: latency p50/p99 and real-time factor")
    loop.add_argument("--config", default=None, help="YAML config (default: built-in)")
    loop.add_argument("--duration", type=float, default=60.0, help="flight time, s (default 60)")
    loop.add_argument("--realtime", action="store_true", help="real time (reports tick jitter)")
    loop.add_argument(
        "--workdir",
        default=None,
        help="keep logs here (default: a temporary directory, removed after)",
    )
    loop.add_argument(
        "--link",
        choices=("udp", "tcp", "pty"),
        default="udp",
        help="how the daemon reaches the emulator (default udp; pty: 921600 baud)",
    )
    loop.add_argument(
        "--autopilot",
        choices=tuple(AUTOPILOT_ARGS),
        default="generic",
        help="the autopilot the emulator plays (default generic; ardupilot with GUID_OPTIONS 8 "
        "and ATC_ANGLE_BOOST 0)",
    )
    loop.add_argument(
        "--output-mode",
        choices=("auto", "actuator", "motor_speed", "attitude_rate"),
        default="auto",
        help="daemon.output_mode (default auto: the autopilot's own)",
    )
    loop.add_argument(
        "--every-output-mode",
        action="store_true",
        help="fly actuator and motor_speed (generic), attitude_rate (px4, ardupilot) in turn",
    )
    loop.add_argument(
        "--busy-poll-s",
        type=float,
        default=None,
        help="daemon.busy_poll_s: the daemon polls this long before it sleeps, s (default: "
        "the config's, 0 built in; 0.05 keeps it polling between states)",
    )
    loop.set_defaults(func=run_loop_bench)


__all__ = ["register", "run_loop_bench"]
