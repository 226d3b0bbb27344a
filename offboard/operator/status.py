"""``offboard status``: what the daemon and its vehicle are doing, from the daemon's GCS link.

Connects like the operator commands (``--url``, GCS HEARTBEAT at 1 Hz) and reports the link
(the daemon's HEARTBEAT heard? the vehicle's relayed? how long ago), the session state and
whether the vehicle is armed (the daemon's HEARTBEAT), the vehicle's own mode, the ladder rung
of the daemon's last tick (DEBUG_VECT ``mpc``), position (m) and velocity (m/s) NED, the tilt
and heading (deg, from ATTITUDE), the mission item, its state, the distance to it and the ETA
(MISSION_CURRENT, NAMED_VALUE_FLOAT ``wp_dist`` / ``wp_eta``), and the last STATUSTEXT.

Once (the default): listens until it has the daemon's HEARTBEAT, the position and the attitude
(and MISSION_CURRENT, or 1.2 s of the daemon's 1 Hz streams), or ``--timeout`` (3 s); prints
a block of lines, or one JSON object with ``--json``. ``--watch``: prints the first block
as soon as it is complete (at most ``--interval`` after the start), then reprints every
``--interval`` (1 s; a JSON object a line with ``--json``) until Ctrl-C or ``--duration``,
marking fields older than their stream's bound as stale.

Exit codes: 0 the daemon's HEARTBEAT was heard (at any time of a watch); 4 it was not (the URL
in the message); 1 another error (a bad URL); 2 usage. Ctrl-C ends a watch like
``--duration``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

from offboard.cliutil import EXIT_NO_ANSWER, EXIT_OK, positive_number
from offboard.operator.commands import add_link_options
from offboard.operator.link import GroundLink
from offboard.operator.signing import signing_option
from offboard.operator.telemetry import BURST_S, STREAM_WAIT_S, StatusReport, status_report

PROG = "offboard status"
DEFAULT_TIMEOUT_S = 3.0
LABEL_WIDTH = 11


def gather(link: GroundLink, deadline_s: float) -> None:
    """Listen until the telemetry holds the daemon's HEARTBEAT, the position, the attitude and
    MISSION_CURRENT (or :data:`STREAM_WAIT_S` has passed since the daemon was first heard
    with the first three in), or until ``deadline_s``."""
    t = link.telemetry
    while link.now() < deadline_s:
        basics = all(v is not None for v in (t.daemon_heartbeat, t.position, t.attitude))
        first_s = t.daemon_first_s
        if basics and first_s is not None:
            streams_due_s = first_s + STREAM_WAIT_S
            if t.mission is not None or link.now() >= streams_due_s:
                link.listen(min(deadline_s, link.now() + BURST_S))
                return
            link.poll(min(deadline_s, streams_due_s))
        else:
            link.poll(deadline_s)


def _age(report: StatusReport, group: str) -> str:
    """`` [stale, 4.2 s old]`` for a stale group, else nothing."""
    if group in report.stale:
        return f"  [stale, {report.ages_s[group]:.1f} s old]"
    return ""


def _fixed(value: float, digits: int) -> str:
    """``value`` with ``digits`` decimals, never ``-0.00``."""
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def _ned(values: tuple[float, float, float], unit: str) -> str:
    north, east, down = (_fixed(v, 2) for v in values)
    return f"north {north}, east {east}, down {down} {unit}"


def _yes(flag: bool | None, word: str) -> str:
    return word if flag else f"not {word}"


def format_report(report: StatusReport) -> str:
    """The report as a block of labelled lines (no trailing newline)."""
    lines: list[tuple[str, str]] = []
    ages = report.ages_s
    if report.daemon_heard:
        link = f"daemon heard {ages['daemon']:.1f} s ago{_age(report, 'daemon')}"
    else:
        link = f"daemon not heard at {report.url}"
    if report.vehicle_heard:
        link += f"; vehicle heartbeat relayed {ages['vehicle']:.1f} s ago{_age(report, 'vehicle')}"
    else:
        link += "; no vehicle heartbeat relayed"
    lines.append(("link", link))
    if report.daemon_heard:
        session = f"{report.session}, {_yes(report.armed, 'armed')} ({report.system_status})"
        lines.append(("session", session + _age(report, "daemon")))
    if report.vehicle_heard:
        vehicle = f"{report.vehicle_mode}, {_yes(report.vehicle_armed, 'armed')}"
        lines.append(("vehicle", vehicle + _age(report, "vehicle")))
    if report.rung is not None:
        solve = "?" if report.solve_ms is None else f"{report.solve_ms:.3f}"
        slack = "?" if report.slack is None else f"{report.slack:.3g}"
        controller = f"{report.rung} (solve {solve} ms, slack {slack})"
        lines.append(("controller", controller + _age(report, "controller")))
    else:
        lines.append(("controller", "no solver telemetry"))
    if report.position_ned_m is not None and report.velocity_ned_m_s is not None:
        stale = _age(report, "position")
        lines.append(("position", _ned(report.position_ned_m, "m") + stale))
        lines.append(("velocity", _ned(report.velocity_ned_m_s, "m/s") + stale))
    else:
        lines.append(("position", "not heard"))
    if report.tilt_deg is not None and report.heading_deg is not None:
        attitude = f"tilt {report.tilt_deg:.1f} deg, heading {report.heading_deg:.1f} deg"
        lines.append(("attitude", attitude + _age(report, "attitude")))
    else:
        lines.append(("attitude", "not heard"))
    if report.mission is not None:
        lines.append(("mission", report.mission.describe() + _age(report, "mission")))
    else:
        lines.append(("mission", "no MISSION_CURRENT"))
    if report.last_text is not None:
        text = f"{report.last_text.describe()} ({ages['last_text']:.1f} s ago)"
        lines.append(("last text", text))
    return "\n".join(f"{label:<{LABEL_WIDTH}}{value}" for label, value in lines)


def _emit(report: StatusReport, as_json: bool, header: str | None) -> None:
    if as_json:
        print(json.dumps(report.as_json()), flush=True)
        return
    if header is not None:
        print(header)
    print(format_report(report), flush=True)


def _not_heard(url: str, within: str) -> int:
    print(f"{PROG}: timeout: no HEARTBEAT from the daemon at {url} {within}", file=sys.stderr)
    return EXIT_NO_ANSWER


def run_status(args: argparse.Namespace) -> int:
    """``offboard status``: once, or ``--watch``."""
    with GroundLink(args.url, signing=signing_option(args.signing_key)) as link:
        start_s = link.now()
        end_s = start_s + args.duration if args.duration is not None else math.inf
        link.heartbeat()
        if not args.watch:
            gather(link, start_s + args.timeout)
            report = status_report(link.telemetry, link.now(), args.url)
            _emit(report, args.json, None)
            if not report.daemon_heard:
                return _not_heard(args.url, f"in {args.timeout:g} s")
            return EXIT_OK
        heard = False
        try:
            gather(link, min(end_s, start_s + args.timeout, start_s + args.interval))
            next_s = link.now()
            while True:
                report = status_report(link.telemetry, link.now(), args.url)
                heard = heard or report.daemon_heard
                header = f"-- {time.strftime('%H:%M:%S')} {args.url}"
                _emit(report, args.json, header)
                next_s += args.interval
                if next_s > end_s:
                    break
                link.listen(next_s)
        except KeyboardInterrupt:
            pass
        if not heard:
            return _not_heard(args.url, f"in {link.now() - start_s:.1f} s of watching")
        return EXIT_OK


def register(subparsers: Any) -> None:
    """Add ``offboard status``."""
    parser = subparsers.add_parser(
        "status",
        help="show what the daemon and the vehicle are doing",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_link_options(parser, DEFAULT_TIMEOUT_S, "wait this long for the daemon, s")
    parser.add_argument("--json", action="store_true", help="one JSON object (a line each)")
    parser.add_argument("--watch", action="store_true", help="reprint until Ctrl-C")
    parser.add_argument(
        "--interval", type=positive_number, default=1.0, help="--watch: reprint every, s"
    )
    parser.add_argument(
        "--duration", type=positive_number, default=None, help="--watch: stop after, s"
    )
    parser.set_defaults(func=run_status)


__all__ = ["DEFAULT_TIMEOUT_S", "format_report", "gather", "register", "run_status"]
