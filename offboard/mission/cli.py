"""``offboard mission ...``: upload, helix, download, clear, start, pause, resume, land,
status, watch, and ``serve`` (the mission service alone, without a vehicle, for trying clients).

Exit codes: 0 done; 1 other error; 2 usage; 3 refused by the daemon (MISSION_ACK or
COMMAND_ACK error, with the item and reason); 4 no answer (timeout); 5 bad mission file.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from typing import Any

from offboard.cliutil import (
    EXIT_NO_ANSWER,
    EXIT_OK,
    Command,
    Failure,
    finish_parser,
    finite_number,
    positive_number,
    run_cli,
    run_command,
)
from offboard.config import load_config
from offboard.core.mission.executor import MissionState
from offboard.core.mission.items import RawItem, raw_helix
from offboard.mavlink.motors import DAEMON_COMPONENT_ID
from offboard.mission.client import (
    CommandFailedError,
    MissionClient,
    MissionRejectedError,
    TransferTimeoutError,
)
from offboard.mission.files import MissionFileError, load_items, wpl_text
from offboard.operator.link import DEFAULT_URL
from offboard.operator.signing import add_signing_option, signing_option
from offboard.operator.telemetry import BURST_S, STREAM_WAIT_S, Telemetry

PROG = "offboard mission"
EXIT_REJECTED = 3
EXIT_TIMEOUT = EXIT_NO_ANSWER
EXIT_BAD_FILE = 5

CMD_NAV_LAND = 21
CMD_DO_PAUSE_CONTINUE = 193
CMD_MISSION_START = 300


def _progress(verb: str) -> Any:
    def report(done: int, total: int) -> None:
        if sys.stderr.isatty():  # one line, rewritten in place
            end = "\n" if done >= total else ""
            print(f"\r{verb} {done}/{total} items", end=end, file=sys.stderr, flush=True)
        elif done >= total or done % max(1, total // 10) == 0:  # logs and pipes: whole lines
            print(f"{verb} {done}/{total} items", file=sys.stderr, flush=True)

    return report


def _client(args: argparse.Namespace) -> MissionClient:
    return MissionClient(
        args.connect,
        target_system=args.target_system,
        target_component=args.target_component,
        timeout_s=args.timeout,
        retries=args.retries,
        signing=signing_option(args.signing_key),
    )


def _upload(args: argparse.Namespace, items: list[RawItem]) -> int:
    with _client(args) as client:
        report = client.upload(items, _progress("upload"))
        print(
            f"uploaded {report.count} item{'s' if report.count != 1 else ''}"
            f" in {report.duration_s * 1000:.0f} ms"
            f" ({report.resent} re-sent)"
        )
        if args.start:
            client.command(CMD_MISSION_START, [0, 0])
            print("mission started")
    return EXIT_OK


def _cmd_upload(args: argparse.Namespace) -> int:
    return _upload(args, load_items(args.file))


def _cmd_helix(args: argparse.Namespace) -> int:
    item = raw_helix(
        0,
        (args.centre_north, args.centre_east, -args.altitude),
        args.radius,
        args.omega,
        args.climb_rate,
        args.duration,
    )
    return _upload(args, [item])


def _cmd_download(args: argparse.Namespace) -> int:
    with _client(args) as client:
        items = client.download(_progress("download"))
    text = wpl_text(items)
    if args.output:
        with open(args.output, "w", encoding="utf-8") as handle:
            handle.write(text)
        print(f"wrote {len(items)} items to {args.output}")
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _cmd_clear(args: argparse.Namespace) -> int:
    with _client(args) as client:
        client.clear()
    print("mission cleared")
    return EXIT_OK


def _simple_command(command: int, params: list[float], done: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        with _client(args) as client:
            client.command(command, params if command != CMD_MISSION_START else [args.first, 0])
        print(done)
        return EXIT_OK

    return run


def _cmd_status(args: argparse.Namespace) -> int:
    """Print the mission item, its state, the items, the mode and (while the mission flies)
    the distance to the item and the ETA."""
    with _client(args) as client:
        status = client.status()
        link = client.link
        if status.mission_state == MissionState.ACTIVE:  # wp_dist / wp_eta stream then
            link.wait_for(lambda t: _distance_known(t, link.now()), link.now() + STREAM_WAIT_S)
        progress = client.telemetry.mission_progress(link.now())
    if progress is None:  # client.status() returned: a MISSION_CURRENT was recorded
        raise TransferTimeoutError("status: no MISSION_CURRENT from the daemon")
    mode = {1: "in mission mode", 2: "suspended"}.get(status.mission_mode, "mode unknown")
    print(f"{progress.describe()} ({mode})")
    return EXIT_OK


def _distance_known(telemetry: Telemetry, now_s: float) -> bool:
    progress = telemetry.mission_progress(now_s)
    return progress is not None and None not in (progress.distance_m, progress.eta_s)


def _cmd_watch(args: argparse.Namespace) -> int:
    """Print mission progress (item, state, distance and ETA when known), items reached and
    STATUSTEXT until the mission completes.

    Raises:
        TransferTimeoutError: nothing from the daemon for ``--timeout`` s, or the mission not
            complete after ``--max-wait`` s.
    """
    with _client(args) as client:
        link = client.link
        t = link.telemetry
        start_s = link.now()
        give_up_s = start_s + args.max_wait
        link.heartbeat()
        texts_seen = reached_seen = 0
        handled_s: float | None = None  # arrival of the last MISSION_CURRENT printed
        last_line = ""
        while True:
            heard_s = t.daemon_last_s if t.daemon_last_s is not None else start_s
            silent_until_s = heard_s + args.timeout
            mission = t.mission
            fresh = mission is not None and (handled_s is None or mission.at_s > handled_s)
            print_at_s = mission.at_s + BURST_S if mission is not None and fresh else math.inf
            now = link.now()
            if now >= silent_until_s:
                raise TransferTimeoutError(
                    f"no message from the daemon at {args.connect} in {args.timeout:g} s"
                )
            if now >= give_up_s:
                raise TransferTimeoutError(f"mission not complete after {args.max_wait:g} s")
            if now < print_at_s:
                link.poll(min(silent_until_s, give_up_s, print_at_s))
            for text in t.texts[texts_seen:]:
                print(text.describe(), flush=True)
            for seq in t.reached[reached_seen:]:
                print(f"item {seq} reached", flush=True)
            texts_seen, reached_seen = len(t.texts), len(t.reached)
            if mission is None or link.now() < print_at_s:
                continue
            handled_s = mission.at_s
            progress = t.mission_progress(link.now())
            line = progress.describe() if progress is not None else ""
            if line != last_line:
                print(line, flush=True)
                last_line = line
            if mission.value.mission_state == MissionState.COMPLETE:
                print("mission complete")
                return EXIT_OK


def _cmd_serve(args: argparse.Namespace) -> int:
    from offboard.core.mission.service import MissionService
    from offboard.daemon.mission_endpoint import MissionServer
    from offboard.io.mission_store import MissionStore

    config = load_config(args.config)
    service = MissionService(config, time.monotonic(), MissionStore.for_config(config, args.store))
    if service.restore_problem:
        print(f"warning: {service.restore_problem}", file=sys.stderr)
    component = config.link.component_id
    autopilot = 8  # MAV_AUTOPILOT_INVALID, as the daemon
    if args.as_autopilot:  # present as the vehicle's autopilot, for QGC / MAVSDK without SITL
        component, autopilot = config.link.vehicle_component_id, 0  # MAV_AUTOPILOT_GENERIC
    server = MissionServer(
        service, args.listen, config.link.system_id, component, heartbeat_autopilot=autopilot
    )
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    server.start()
    print(
        f"mission service on {args.listen} (port {server.port}),"
        f" {service.mission.count} items restored",
        flush=True,
    )
    stop.wait()
    server.stop()
    return EXIT_OK


FAILURES = (
    Failure((MissionFileError,), "bad file", EXIT_BAD_FILE),
    Failure((MissionRejectedError, CommandFailedError), "refused", EXIT_REJECTED, new_line=True),
    Failure((TransferTimeoutError,), "timeout", EXIT_TIMEOUT, new_line=True),
)
"""The mission commands' own exit codes (any other OffboardError: ``error``, exit 1)."""


def _run(func: Command) -> Command:
    """``func`` with the mission commands' errors turned into their exit codes."""

    def wrapped(args: argparse.Namespace) -> int:
        return run_command(func, args, PROG, FAILURES)

    return wrapped


def register(subparsers: Any) -> None:
    """Add ``offboard mission`` and its subcommands."""
    parser = subparsers.add_parser(
        "mission",
        help="upload, download and fly missions (waypoints, helix)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="mission_command", required=True, metavar="ACTION")

    def client_parser(
        name: str, help_text: str, timeout_s: float = 1.5, timeout_help: str = "per request, s"
    ) -> argparse.ArgumentParser:
        p: argparse.ArgumentParser = sub.add_parser(name, help=help_text)
        p.add_argument(
            "--connect", "--url", default=DEFAULT_URL, help="the daemon's GCS link (a link URL)"
        )
        p.add_argument(
            "--target-system", type=int, default=1, help="system id of the vehicle's mission"
        )
        p.add_argument(
            "--target-component",
            type=int,
            default=DAEMON_COMPONENT_ID,
            help="component id that serves the mission (the daemon's)",
        )
        p.add_argument("--timeout", type=positive_number, default=timeout_s, help=timeout_help)
        p.add_argument("--retries", type=int, default=5, help="re-sends of an unanswered request")
        add_signing_option(p)
        return p

    p = client_parser("upload", "upload a YAML or QGC WPL 110 mission file")
    p.add_argument("file", help="mission file: YAML (items: [...]) or QGC WPL 110 (.waypoints)")
    p.add_argument("--start", action="store_true", help="start the mission once accepted")
    p.set_defaults(func=_run(_cmd_upload))

    p = client_parser("helix", "upload a one-item helix mission (MAV_CMD_USER_1)")
    p.add_argument("--radius", type=positive_number, required=True, help="radius, m")
    p.add_argument(
        "--omega", type=finite_number, required=True, help="angular rate, rad/s (>0 CCW)"
    )
    p.add_argument("--climb-rate", type=finite_number, required=True, help="climb rate, m/s (up)")
    p.add_argument("--duration", type=positive_number, required=True, help="duration, s")
    p.add_argument(
        "--centre-north",
        type=finite_number,
        default=-2.0,
        help=(
            "centre north, m (default %(default)s; the helix starts --radius north of its"
            " centre, so at north R - 2: the origin for --radius 2)"
        ),
    )
    p.add_argument("--centre-east", type=finite_number, default=0.0, help="centre east, m")
    p.add_argument("--altitude", type=finite_number, default=10.0, help="start altitude, m (up)")
    p.add_argument("--start", action="store_true", help="start the mission once accepted")
    p.set_defaults(func=_run(_cmd_helix))

    p = client_parser("download", "download the mission (QGC WPL 110 to stdout or --output)")
    p.add_argument("--output", "-o", help="file to write")
    p.set_defaults(func=_run(_cmd_download))

    client_parser("clear", "clear the mission").set_defaults(func=_run(_cmd_clear))
    p = client_parser("start", "start the mission (MAV_CMD_MISSION_START)")
    p.add_argument("--first", type=int, default=0, help="first item")
    p.set_defaults(func=_run(_simple_command(CMD_MISSION_START, [], "mission started")))
    client_parser("pause", "hold (DO_PAUSE_CONTINUE 0)").set_defaults(
        func=_run(_simple_command(CMD_DO_PAUSE_CONTINUE, [0.0], "mission paused"))
    )
    client_parser("resume", "continue (DO_PAUSE_CONTINUE 1)").set_defaults(
        func=_run(_simple_command(CMD_DO_PAUSE_CONTINUE, [1.0], "mission resumed"))
    )
    client_parser("land", "land where the vehicle is (NAV_LAND)").set_defaults(
        func=_run(_simple_command(CMD_NAV_LAND, [], "landing"))
    )
    client_parser("status", "print the mission item, state, items, distance and ETA").set_defaults(
        func=_run(_cmd_status)
    )
    p = client_parser(
        "watch",
        "print mission progress and events until the mission completes",
        timeout_s=10.0,
        timeout_help="give up after this long without a message from the daemon, s",
    )
    p.add_argument(
        "--max-wait", type=positive_number, default=600.0, help="give up after this long in all, s"
    )
    p.set_defaults(func=_run(_cmd_watch))

    p = sub.add_parser("serve", help="the mission service alone (no vehicle), for clients")
    p.add_argument("--config", help="config YAML (default: built-in)")
    p.add_argument("--listen", default="udpin:127.0.0.1:14551", help="link URL the clients reach")
    p.add_argument("--store", help="mission file (default: config mission.storage_path)")
    p.add_argument(
        "--as-autopilot",
        action="store_true",
        help="answer as compid 1 with an autopilot HEARTBEAT (for QGC / MAVSDK)",
    )
    p.set_defaults(func=_run(_cmd_serve))


def main(argv: list[str] | None = None) -> int:
    """``python -m offboard.mission.cli ...`` (same as ``offboard mission ...``)."""
    parser = argparse.ArgumentParser(prog="offboard")
    register(parser.add_subparsers(dest="command", required=True))
    return run_cli(finish_parser(parser), argv, PROG)


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["register"]
