"""``offboard-sim serve``: run the emulator until SIGINT or SIGTERM.

The flight config (``--config``) says what the vehicle is; the emulator config
(``--emulator-config``, :mod:`sim.config`) how the simulated one behaves and differs from
it. Command-line options override the emulator config; vectors are NED
(world) and FRD (body), as on the wire. Prints one summary line on stdout (with the actual
port, also written to ``--port-file`` if given; on a pty, ``device /dev/pts/N`` and the
telemetry's share of the baud rate), logs true state and commands to ``--log``.
On stderr: every STATUSTEXT the vehicle sends, as it sends it
(``offboard-sim: t 12.340 s INFO: armed``), and at exit one line of counters (commands,
arms accepted and refused, failsafes, crashes, mode changes, touchdown speeds, link faults).
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import Any

from offboard.config import load_config
from offboard.config.declare import message_of
from offboard.errors import ConfigError, OffboardError
from offboard.io.signing_store import read_key
from offboard.mavlink.messages import StatusText
from offboard.mavlink.messages.enums import (
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_ERROR,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
)
from offboard.mavlink.signing import ALLOWABLE_UNSIGNED, DEFAULT_ALLOW_UNSIGNED, LinkSigning
from sim.autopilots import AUTOPILOTS
from sim.config import EmulatorConfig, load_emulator_config
from sim.csvlog import CsvLog
from sim.emulator import Emulator
from sim.stream_links import PacedTx

SEVERITY_NAMES = {
    MAV_SEVERITY_CRITICAL: "CRITICAL",
    MAV_SEVERITY_ERROR: "ERROR",
    MAV_SEVERITY_WARNING: "WARNING",
    MAV_SEVERITY_NOTICE: "NOTICE",
    MAV_SEVERITY_INFO: "INFO",
}
"""MAV_SEVERITY names in the stderr event lines."""


def _floats(count: int) -> Any:
    """An argparse type: ``count`` comma-separated numbers."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError as err:
            raise argparse.ArgumentTypeError(f"expected numbers, got {text!r}") from err
        if len(values) != count:
            raise argparse.ArgumentTypeError(f"expected {count} values, got {len(values)}")
        return values

    return parse


def _gust(text: str) -> tuple[float, ...]:
    """``AT_S:DURATION_S[:FN,FE,FD[:TROLL,TPITCH,TYAW]]`` as a config gust row."""
    parts = text.split(":")
    if not 2 <= len(parts) <= 4:
        raise argparse.ArgumentTypeError(f"expected AT_S:DURATION_S[:F,F,F[:T,T,T]], got {text!r}")
    try:
        row = [float(parts[0]), float(parts[1])]
        for vector in parts[2:]:
            values = [float(v) for v in vector.split(",")]
            if len(values) != 3:
                raise argparse.ArgumentTypeError(f"expected 3 values in {vector!r}")
            row += values
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"bad number in {text!r}") from err
    return tuple(row)


def _motor_failure(text: str) -> tuple[int, float]:
    """``MOTOR@T_S`` (motor 1..4, sim time s) as a config motor-failure row (the motor's
    range is the config's to check)."""
    motor, sep, at = text.partition("@")
    try:
        row = (int(motor), float(at)) if sep else None
    except ValueError:
        row = None
    if row is None:
        raise argparse.ArgumentTypeError(f"expected MOTOR@T_S (e.g. 3@2.5), got {text!r}")
    return row


def register(subparsers: Any) -> None:
    """Add the ``serve`` subcommand."""
    p = subparsers.add_parser("serve", help="serve the MAVLink vehicle (default)")
    p.add_argument(
        "--config", type=Path, help="flight YAML config (default: built-in paper values)"
    )
    p.add_argument(
        "--emulator-config",
        type=Path,
        help="emulator YAML config (default: built-in values, sim/emulator.yaml)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--listen",
        "--url",
        metavar="URL",
        dest="listen",
        help="udpin:HOST:PORT (port 0: any free), tcpin:HOST:PORT (one TCP client at a time;"
        " port 0: any free), pty:[BAUD] (a new pty pair; default 921600 baud),"
        " serial:DEVICE:BAUD",
    )
    where.add_argument("--connect", metavar="URL", help="udpout:HOST:PORT")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", action="store_true", help="lockstep with the controller")
    clock.add_argument("--realtime", action="store_true", help="wall-clock time (default)")
    p.add_argument("--initial", choices=("hover", "ground"), help="start state")
    p.add_argument("--altitude-m", type=float, help="altitude of the hover start, m")
    p.add_argument(
        "--attitude-deg",
        type=_floats(3),
        metavar="ROLL,PITCH,YAW",
        help="attitude of the start (FRD in NED, as ATTITUDE reports it), deg",
    )
    p.add_argument(
        "--motor-max-rpm",
        type=_floats(4),
        metavar="R1,R2,R3,R4",
        help="each rotor's speed limit, RPM (default: the emulator config's, the same for all)",
    )
    p.add_argument("--mass-scale", type=float, help="true mass / config mass")
    p.add_argument("--inertia-scale", type=float, help="true inertia / config inertia")
    p.add_argument("--motor-lag-s", type=float, help="motor time constant, s")
    p.add_argument("--input-delay-s", type=float, help="command delay, s")
    p.add_argument("--wind", type=_floats(3), metavar="N,E,D", help="steady wind NED, m/s")
    p.add_argument("--gust-std", type=float, metavar="M_S", help="random gusts std, m/s")
    p.add_argument(
        "--gust",
        type=_gust,
        action="append",
        metavar="AT_S:DUR_S[:FN,FE,FD[:TR,TP,TY]]",
        help="scheduled pulse: force NED (N), torque FRD (N m); repeatable",
    )
    p.add_argument("--noise", action="store_true", help="sensor noise 2 cm, 0.2 deg ...")
    p.add_argument("--seed", type=int, help="seed of gusts and noise")
    p.add_argument("--command-timeout-s", type=float, help="command-loss failsafe delay, s")
    p.add_argument(
        "--arm-stream-s",
        type=float,
        help="arming needs a live motor-command stream for this long (sim time), s",
    )
    p.add_argument("--land-descent-m-s", type=float, help="MAV_CMD_NAV_LAND descent speed, m/s")
    p.add_argument(
        "--motor-failure",
        type=_motor_failure,
        action="append",
        metavar="MOTOR@T_S",
        help="from sim time T_S motor MOTOR (1..4) gives no thrust; repeatable",
    )
    p.add_argument("--lockstep-timeout-s", type=float, help="lockstep: advance alone after, s")
    p.add_argument("--telemetry-rate-hz", type=float, help="ATTITUDE/LOCAL_POSITION_NED rate")
    p.add_argument(
        "--link-loss",
        type=float,
        metavar="FRACTION",
        help="drop each datagram sent to the daemon with this probability (0..0.9)",
    )
    p.add_argument(
        "--link-jitter-ms",
        type=float,
        metavar="MAX",
        help="delay each datagram sent by a uniform 0..MAX ms, order kept (real time only)",
    )
    p.add_argument("--uplink-loss", type=float, metavar="FRACTION", help="the same, commands in")
    p.add_argument("--uplink-jitter-ms", type=float, metavar="MAX", help="the same, commands in")
    p.add_argument("--link-seed", type=int, help="seed of the link-fault draws")
    p.add_argument(
        "--autopilot",
        choices=AUTOPILOTS,
        help="personality: generic (motor commands, default), px4, ardupilot",
    )
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="initial value of one of the personality's parameters; repeatable",
    )
    p.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help="sign the link with the MAVLink 2 key in FILE (64 hex characters, mode 0600;"
        " `offboard signing keygen`): everything sent is signed, only signed frames accepted"
        " (RADIO_STATUS also unsigned)",
    )
    p.add_argument("--log", type=Path, help="CSV log of true state and commands")
    p.add_argument("--port-file", type=Path, help="write the actual UDP / TCP port here")
    p.add_argument(
        "--pty-link",
        type=Path,
        metavar="PATH",
        help="with --listen pty:, a symlink to the pty's slave at PATH (replaced atomically)",
    )
    p.set_defaults(func=run)


def emulator_config(args: argparse.Namespace) -> EmulatorConfig:
    """The emulator config file with the command-line overrides applied.

    Raises:
        ConfigError: the file or an override is invalid (naming the key).
    """
    base = load_emulator_config(args.emulator_config)
    changes: dict[str, Any] = {}
    if args.listen or args.connect:
        changes["listen_url"] = args.listen or args.connect
    if args.lockstep:
        changes["clock"] = "lockstep"
    elif args.realtime:
        changes["clock"] = "realtime"
    simple = {
        "initial": "initial",
        "altitude_m": "initial_altitude_m",
        "attitude_deg": "initial_attitude_deg",
        "motor_max_rpm": "motor_max_rpm",
        "mass_scale": "mass_scale",
        "inertia_scale": "inertia_scale",
        "motor_lag_s": "motor_lag_s",
        "input_delay_s": "input_delay_s",
        "wind": "wind_ned_m_s",
        "gust_std": "gust_std_m_s",
        "seed": "seed",
        "command_timeout_s": "command_timeout_s",
        "arm_stream_s": "arm_stream_s",
        "land_descent_m_s": "land_descent_m_s",
        "lockstep_timeout_s": "lockstep_timeout_s",
        "telemetry_rate_hz": "telemetry_rate_hz",
        "link_loss": "link_loss",
        "uplink_loss": "uplink_loss",
        "link_seed": "link_seed",
    }
    for arg, key in simple.items():
        value = getattr(args, arg)
        if value is not None:
            changes[key] = value
    for arg, key in (
        ("link_jitter_ms", "link_jitter_max_s"),
        ("uplink_jitter_ms", "uplink_jitter_max_s"),
    ):
        value = getattr(args, arg)
        if value is not None:
            changes[key] = value / 1000.0
    if args.autopilot is not None:
        changes["autopilot"] = args.autopilot
    if args.param:
        changes["params"] = (*base.params, *args.param)
    if args.gust:
        changes["gusts"] = tuple(args.gust)
    if args.motor_failure:
        changes["motor_failures"] = tuple(args.motor_failure)
    if args.noise:
        changes.update(
            noise_position_m=0.02,
            noise_velocity_m_s=0.02,
            noise_angle_deg=0.2,
            noise_rate_deg_s=0.5,
        )
    try:
        return dataclasses.replace(base, **changes)
    except ConfigError as err:
        raise ConfigError(message_of(err), path="command-line options", key=err.key) from None


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT / SIGTERM; returns the exit code."""
    config = load_config(args.config)
    emu = emulator_config(args)
    signing = emulator_signing(args.signing_key)
    log = CsvLog(args.log) if args.log else None
    try:
        emulator = Emulator(
            config,
            emu,
            recorder=log,
            on_text=log_text,
            pty_link=args.pty_link,
            signing=signing,
        )
        try:
            return _serve(emulator, args.port_file)
        finally:
            emulator.close()
    finally:
        if log is not None:
            log.close()


def emulator_signing(key_file: Path | None) -> LinkSigning | None:
    """The emulator's signing with the key in ``key_file`` (None: off). Its timestamps start
    from the wall clock (none are kept across runs: the emulator is a stand-in).

    Raises:
        ConfigError: the key file is refused (permissions, owner, content).
    """
    if key_file is None:
        return None
    key = read_key(key_file, "--signing-key")
    return LinkSigning(key, 0, [ALLOWABLE_UNSIGNED[name] for name in DEFAULT_ALLOW_UNSIGNED])


def log_text(time_s: float, message: StatusText) -> None:
    """One vehicle STATUSTEXT on stderr: ``offboard-sim: t 12.340 s INFO: armed``."""
    severity = SEVERITY_NAMES.get(message.severity, f"SEVERITY_{message.severity}")
    print(f"offboard-sim: t {time_s:.3f} s {severity}: {message.text}", file=sys.stderr, flush=True)


def exit_summary(emulator: Emulator) -> str:
    """The line printed on stderr at exit: what the vehicle received and did."""
    vehicle = emulator.vehicle
    c = vehicle.counters
    touchdowns = ", ".join(f"{v:.2f}" for v in vehicle.touchdown_speeds_m_s) or "none"
    return (
        f"offboard-sim: stopped at sim time {vehicle.time_us / 1e6:.2f} s; commands accepted "
        f"{c.accepted}, refused invalid {c.refused_invalid} / disarmed {c.refused_disarmed} / "
        f"failsafe {c.refused_failsafe} / own mode {c.refused_mode}, idle disarmed "
        f"{c.idle_disarmed}; not addressed {c.not_addressed}, stale {c.stale}, "
        f"bad frames {c.bad_frames}; arms accepted {c.arms_accepted} / refused "
        f"{c.arms_refused}, failsafes {c.failsafes}, crashes {c.crashes}, mode changes "
        f"{c.mode_changes}; touchdowns (m/s) {touchdowns}; link faults dropped "
        f"{emulator.downlink.dropped} of {emulator.downlink.offered} sent, "
        f"{emulator.uplink.dropped} of {emulator.uplink.offered} received{_paced(emulator)}"
        f"{_signing(emulator)}"
    )


def _signing(emulator: Emulator) -> str:
    """With signing on: what it refused."""
    if emulator.signing is None:
        return ""
    c = emulator.counters
    return (
        f"; signing refused unsigned {c.rx_unsigned} / bad signature {c.rx_bad_signature} /"
        f" replayed {c.rx_replayed}"
    )


def _paced(emulator: Emulator) -> str:
    """On a paced serial line: what the baud rate let through."""
    paced = getattr(emulator.link, "paced", None)
    if not isinstance(paced, PacedTx):
        return ""
    return f"; serial line dropped {paced.dropped} of {paced.offered} frames (buffer full)"


def _serve(emulator: Emulator, port_file: Path | None) -> int:
    if port_file is not None:
        try:
            port_file.write_text(f"{emulator.port}\n", encoding="utf-8")
        except OSError as err:
            raise OffboardError(f"cannot write {port_file}: {err.strerror}") from err

    def on_signal(signum: int, frame: FrameType | None) -> None:
        emulator.stop()

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
    print(emulator.summary(), flush=True)
    emulator.run()
    print(exit_summary(emulator), file=sys.stderr, flush=True)
    return 0
