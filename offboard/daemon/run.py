"""``offboard run``: the daemon as a service runs it (and as the tests and the demo start it).

Options override the config file for the vehicle URL, the clock and the log directory, so a
test can point a daemon at an emulator on an ephemeral port. Logs are structured (one JSON
object per line on stderr by default); the flight log is a CSV per run in ``--log-dir``. At
exit the run summary (ticks, latency, jitter, counters) is printed as one JSON line on
stdout and, with ``--summary-file``, written there.

While no vehicle is heard the daemon logs what it waits for every few seconds; with
``--vehicle-timeout S`` it gives up after S seconds with exit code 3.

Signals: SIGTERM and SIGINT stop the daemon: in flight it asks the vehicle for
``session.stop_action`` (land or hold by itself, or hand over), waits at most
``session.stop_ack_timeout_s`` for its answer, tells the GCS, and exits (within 2 s) with 0.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import signal
import socket
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import Any, BinaryIO

from offboard.cliutil import run_cli
from offboard.config import Config, load_config
from offboard.core.authority import GcsAuthority
from offboard.core.control.base import Controller
from offboard.core.control.flight import FlightController, make_flight_controller
from offboard.core.control.trial import trial
from offboard.core.model import VehicleParams
from offboard.daemon.gcs import MissionGcsHandler
from offboard.daemon.links import GcsLink, VehicleLink
from offboard.daemon.logs import RunLogs
from offboard.daemon.loop import Daemon
from offboard.daemon.params import restore_parameters
from offboard.daemon.seams import DaemonPort, GcsHandler, GcsHandlerFactory
from offboard.daemon.signing import DaemonSigning
from offboard.errors import ConfigError, LinkError
from offboard.io.endpoint import Endpoint, open_endpoint, takes_targets
from offboard.io.logsetup import setup_logging
from offboard.io.mission_store import MissionStore
from offboard.io.notify import Notifier
from offboard.io.param_store import ParamStore
from offboard.io.udp import UdpEndpoint
from offboard.io.write_faults import WriteFaults
from offboard.mavlink.signing import LinkSigning

_LOG = logging.getLogger("offboard.daemon.run")

EXIT_NO_VEHICLE = 3
"""Exit code: no vehicle was heard within ``--vehicle-timeout``."""


def default_handler_factory(config: Config, faults: WriteFaults | None = None) -> GcsHandlerFactory:
    """The GCS handler of the daemon: the mission microservice (``offboard.daemon.gcs``),
    its store reporting its write faults (and a mission file kept aside) to ``faults``."""

    def factory(port: DaemonPort) -> GcsHandler:
        return MissionGcsHandler(port, config, MissionStore.for_config(config, faults=faults))

    return factory


def apply_overrides(config: Config, args: argparse.Namespace) -> Config:
    """The config with the command-line overrides applied (validated like the file)."""
    link = config.link
    if args.vehicle_url:
        link = dataclasses.replace(link, vehicle_url=args.vehicle_url)
    if args.gcs_url:
        link = dataclasses.replace(link, gcs_url=args.gcs_url)
    if args.gcs_target:
        targets = tuple(t for t in args.gcs_target if t != "none")
        link = dataclasses.replace(link, gcs_targets=targets)
    daemon = config.daemon
    if args.clock:
        daemon = dataclasses.replace(daemon, clock=args.clock)
    if args.log_dir:
        daemon = dataclasses.replace(daemon, log_dir=args.log_dir)
    if args.no_arm:
        daemon = dataclasses.replace(daemon, arm_on_start=False)
    if args.arm:
        daemon = dataclasses.replace(daemon, arm_on_start=True)
    reference = config.reference
    if args.reference:
        reference = dataclasses.replace(reference, kind=args.reference)
    return config.replace(link=link, daemon=daemon, reference=reference)


def build_daemon(
    config: Config,
    environ: dict[str, str] | None = None,
    wakeup_fd: int | None = None,
    handler_factory: GcsHandlerFactory | None = None,
    log_path: Path | None = None,
    controller: Controller | None = None,
) -> Daemon:
    """Open the links and the flight log and build the daemon (does not run it).

    ``controller`` replaces the configured one (tests inject scripted controllers).

    The parameters set from a ground station (``params.json`` beside the mission file) are
    laid over ``config`` first: they win over the config file (:mod:`offboard.daemon.params`).

    Raises:
        LinkError: an endpoint cannot be opened.
        ConfigError: a signing key file or timestamp file is refused (its path named).
    """
    link = config.link
    allowed = () if link.gcs_anyone_may_command else link.gcs_allowed_sysids
    authority = GcsAuthority.of(allowed, signing_on=link.gcs_signing is not None)
    # keys checked before anything is opened; SETUP_SIGNING only from who may command
    signing = DaemonSigning.from_config(
        config, authorised=lambda sender: authority.trusts(sender.system_id, signed=True)
    )
    # a scripted controller is not rebuilt: MPC parameters then apply at the next start
    build = None if controller is not None else build_checked_controller
    config, params = restore_parameters(config, ParamStore.for_config(config), build)
    cfg = config.link
    logs = RunLogs.open(config, log_path=log_path)  # a log that cannot be written is reported
    tlog = logs.tlog
    try:
        endpoint = _open_vehicle(config, tlog, signing.for_link("vehicle"))
    except LinkError:
        if tlog is not None:
            tlog.close()
        logs.close()
        raise
    vehicle = VehicleLink(endpoint, cfg.vehicle_system_id, cfg.vehicle_component_id)
    gcs = None
    if cfg.gcs_url and cfg.gcs_url != "none":
        try:
            gcs_endpoint = _open_gcs(config, signing.for_link("gcs"))
        except LinkError:
            endpoint.close()
            logs.close()
            raise
        gcs = GcsLink(gcs_endpoint, cfg.system_id, authority=authority)
    notifier = Notifier.from_environ(dict(os.environ) if environ is None else environ, os.getpid())
    return Daemon(
        config,
        vehicle,
        gcs,
        make_flight_controller(config, time.perf_counter, controller)
        if controller is not None
        else build_checked_controller(config),
        notifier,
        flight_log=logs.flight_log,
        handler_factory=handler_factory or default_handler_factory(config, logs.faults),
        wakeup_fd=wakeup_fd,
        param_setup=params,
        logs=logs,
        signing=signing,
    )


def build_checked_controller(config: Config) -> FlightController:
    """The configured flight controller (timed on ``time.perf_counter``), at start and for a
    rebuild, after its trial (:mod:`offboard.core.control.trial`: a hover and a 1 m step
    from the trim, every tick on the first rung).

    Raises:
        ConfigError: the controller fails its trial (a parameter set that would give it is
            refused, the values in force kept; at start the daemon does not start).
    """
    controller = make_flight_controller(config, time.perf_counter)
    unfit = trial(controller, VehicleParams.from_config(config.vehicle), config.mpc.period_s)
    if unfit is not None:
        raise ConfigError(f"the controller cannot fly: {unfit}", key="mpc")
    return controller


def _open_vehicle(config: Config, tlog: BinaryIO | None, signing: LinkSigning | None) -> Endpoint:
    """The vehicle link's endpoint: a UDP one pinned to its one peer (the ``udpout`` target,
    bound to ``link.vehicle_bind``; the ``link.vehicle_peer`` of a ``udpin`` one), signing with
    ``signing`` (None: off), the commands stamped as they leave."""
    cfg = config.link
    bind = None if cfg.vehicle_bind == "auto" else cfg.vehicle_bind
    endpoint = open_endpoint(
        cfg.vehicle_url,
        cfg.system_id,
        cfg.component_id,
        tlog,
        signing=signing,
        departure_stamps=True,
        bind=bind,
        peer=cfg.vehicle_peer,
    )
    if isinstance(endpoint, UdpEndpoint) and endpoint.pinned_peer is None:
        _LOG.warning(
            "vehicle link not pinned: any address may speak as the vehicle (set link.vehicle_peer)",
            extra={"fields": {"url": cfg.vehicle_url}},
        )
    return endpoint


def _open_gcs(config: Config, signing: LinkSigning | None) -> Endpoint:
    """The GCS link's endpoint: ``link.gcs_url``, also sending to ``link.gcs_targets`` and
    ``link.gcs_broadcast`` when it is a UDP one (a stream link has its one peer); signing
    with ``signing`` (None: off)."""
    cfg = config.link
    if not takes_targets(cfg.gcs_url):
        if cfg.gcs_targets or cfg.gcs_broadcast:
            _LOG.warning(
                "gcs targets ignored on a stream link", extra={"fields": {"url": cfg.gcs_url}}
            )
        return open_endpoint(cfg.gcs_url, cfg.system_id, cfg.component_id, signing=signing)
    return open_endpoint(
        cfg.gcs_url,
        cfg.system_id,
        cfg.component_id,
        targets=cfg.gcs_targets,
        broadcast=cfg.gcs_broadcast,
        signing=signing,
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``offboard run``."""
    parser.add_argument("--config", type=Path, help="YAML config (default: built-in defaults)")
    parser.add_argument(
        "--vehicle-url",
        help="override link.vehicle_url (udpout:HOST:PORT, tcp:HOST:PORT, serial:DEVICE:BAUD)",
    )
    parser.add_argument("--gcs-url", help="override link.gcs_url (udpin:HOST:PORT, or 'none')")
    parser.add_argument(
        "--gcs-target",
        action="append",
        metavar="HOST:PORT",
        help="override link.gcs_targets (repeat for several; 'none': no fixed target)",
    )
    parser.add_argument("--clock", choices=("realtime", "lockstep"), help="override daemon.clock")
    parser.add_argument("--log-dir", help="override daemon.log_dir")
    parser.add_argument(
        "--reference", choices=("hold", "steps", "helix"), help="override reference.kind"
    )
    arming = parser.add_mutually_exclusive_group()
    arming.add_argument(
        "--arm",
        action="store_true",
        help="arm once the vehicle link is up (daemon.arm_on_start; SITL convenience)",
    )
    arming.add_argument("--no-arm", action="store_true", help="do not arm on start (default)")
    parser.add_argument(
        "--vehicle-timeout",
        type=float,
        metavar="S",
        help="give up (exit code 3) if no vehicle HEARTBEAT is heard in this long, s",
    )
    parser.add_argument("--duration", type=float, help="stop after this much flight time, s")
    parser.add_argument("--max-wall", type=float, help="stop after this much wall time, s")
    parser.add_argument("--summary-file", type=Path, help="write the run summary JSON here")
    parser.add_argument("--log-level", default="info", help="logging level (default info)")
    parser.add_argument(
        "--log-format",
        choices=("json", "text"),
        default="json",
        help="log lines on stderr: one JSON object each (for journald and tools) or text",
    )


def command(args: argparse.Namespace) -> int:
    """Run the daemon until a signal or the time limits."""
    setup_logging(args.log_level, args.log_format)
    config = apply_overrides(load_config(args.config), args)
    stop_requested = False

    wake_r, wake_w = socket.socketpair()
    wake_r.setblocking(False)
    wake_w.setblocking(False)

    def on_signal(signum: int, frame: FrameType | None) -> None:
        nonlocal stop_requested
        stop_requested = True

    previous = signal.set_wakeup_fd(wake_w.fileno())
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        daemon = build_daemon(config, wakeup_fd=wake_r.fileno())
        try:
            summary = daemon.run(
                lambda: stop_requested, args.duration, args.max_wall, args.vehicle_timeout
            )
        finally:
            daemon.close()  # flushes and closes the flight log and the tlog
    finally:
        signal.set_wakeup_fd(previous)
        wake_r.close()
        wake_w.close()
    text = summary.to_json()
    print(text, flush=True)
    if args.summary_file:
        args.summary_file.write_text(text + "\n", encoding="utf-8")
    _LOG.info(
        "stopped",
        extra={"fields": {"ticks": summary.ticks, "reason": summary.exit_reason}},
    )
    return EXIT_NO_VEHICLE if summary.exit_reason == "no_vehicle" else 0


def register(subparsers: Any) -> None:
    """Add ``run`` to the ``offboard`` command line."""
    parser = subparsers.add_parser(
        "run",
        help="run the offboard daemon",
        description=(
            "Run the offboard daemon: fly the vehicle at --vehicle-url, serve ground stations"
            " at --gcs-url. The options override the config file."
        ),
    )
    add_arguments(parser)
    parser.set_defaults(func=command)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m offboard.daemon.run``: the same as ``offboard run``."""
    parser = argparse.ArgumentParser(prog="offboard run", description=__doc__.splitlines()[0])
    add_arguments(parser)
    parser.set_defaults(func=command)
    return run_cli(parser, argv, "offboard run")


if __name__ == "__main__":
    sys.exit(main())
