"""``offboard arm | disarm | takeoff | land | hold | clear``: the operator's commands.

Each sends one COMMAND_LONG to the daemon (sysid 1, compid 191) on its GCS link (``--url``,
default ``udpout:127.0.0.1:14551``), re-sends it every 1.5 s with ``confirmation`` counting up
(the MAVLink command protocol) and waits up to ``--timeout`` (6 s) for the daemon's
COMMAND_ACK, which comes once the outcome is known (ARM/DISARM: once the vehicle answered, up
to about 3 s). STATUSTEXTs from the daemon or the vehicle heard meanwhile are printed as they
come (a refusal's reason among them), then the result by name.

========  ====================================================================
arm       MAV_CMD_COMPONENT_ARM_DISARM (400), param1 1 (``--force``: param2 21196)
disarm    MAV_CMD_COMPONENT_ARM_DISARM (400), param1 0 (``--force``: param2 21196)
takeoff   MAV_CMD_NAV_TAKEOFF (22), param7 = ``--altitude`` above the ground, m
          (default NaN: the daemon's own)
land      MAV_CMD_NAV_LAND (21): land where the vehicle is
hold      MAV_CMD_NAV_LOITER_UNLIM (17): hold the current position (pauses a mission)
clear     MAV_CMD_USER_2 (31011): clear the daemon's crash latch
========  ====================================================================

Exit codes: 0 accepted; 1 refused (any other MAV_RESULT; the result and reason on stderr) or
another error (a bad URL); 2 usage; 4 no answer from the daemon within ``--timeout``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from offboard.cliutil import EXIT_ERROR, EXIT_NO_ANSWER, EXIT_OK, positive_number
from offboard.mavlink.messages.enums import (
    ARM_FORCE_MAGIC,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_USER_2,
    command_name,
    command_result_name,
)
from offboard.operator.link import DEFAULT_URL, CommandOutcome, GroundLink
from offboard.operator.signing import add_signing_option, signing_option
from offboard.operator.telemetry import Text

RESEND_S = 1.5
"""A command unanswered this long is sent again, s."""
DEFAULT_TIMEOUT_S = 6.0
"""How long a command waits for its answer by default, s (covers the daemon's ~3 s wait
for the vehicle's answer to ARM/DISARM and a lost datagram)."""
SETTLE_S = 0.3
"""Before sending, listen this long at most for the daemon (and the STATUSTEXT it replays to a
new peer, which is then not printed as this command's), s."""

Params = Callable[[argparse.Namespace], tuple[float, ...]]
"""A command's params from its parsed arguments."""


@dataclass(frozen=True)
class OperatorCommand:
    """One operator command: its name, help text, MAV_CMD and how its params are made."""

    name: str
    help: str
    command: int
    params: Params


def _force(args: argparse.Namespace) -> float:
    return ARM_FORCE_MAGIC if args.force else 0.0


COMMANDS = (
    OperatorCommand(
        "arm",
        "arm the vehicle (MAV_CMD_COMPONENT_ARM_DISARM 1)",
        MAV_CMD_COMPONENT_ARM_DISARM,
        lambda args: (1.0, _force(args)),
    ),
    OperatorCommand(
        "disarm",
        "disarm the vehicle (MAV_CMD_COMPONENT_ARM_DISARM 0)",
        MAV_CMD_COMPONENT_ARM_DISARM,
        lambda args: (0.0, _force(args)),
    ),
    OperatorCommand(
        "takeoff",
        "take off to --altitude (MAV_CMD_NAV_TAKEOFF)",
        MAV_CMD_NAV_TAKEOFF,
        lambda args: (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, args.altitude),
    ),
    OperatorCommand(
        "land",
        "land where the vehicle is (MAV_CMD_NAV_LAND)",
        MAV_CMD_NAV_LAND,
        lambda args: (),
    ),
    OperatorCommand(
        "hold",
        "hold the current position; pauses a mission (MAV_CMD_NAV_LOITER_UNLIM)",
        MAV_CMD_NAV_LOITER_UNLIM,
        lambda args: (),
    ),
    OperatorCommand(
        "clear",
        "clear the daemon's crash latch (MAV_CMD_USER_2)",
        MAV_CMD_USER_2,
        lambda args: (),
    ),
)
"""The operator commands, in the order ``offboard --help`` lists them."""


def _print_text(text: Text) -> None:
    print(text.describe(), flush=True)


def report(outcome: CommandOutcome, prog: str, url: str, timeout_s: float) -> int:
    """Print how a command ended (result on stdout, refusal or timeout on stderr); the exit
    code."""
    if outcome.result is None:
        sent = "once" if outcome.sends == 1 else f"{outcome.sends} times"
        print(
            f"{prog}: timeout: no answer from the daemon at {url} in {timeout_s:g} s"
            f" ({command_name(outcome.command)} sent {sent})",
            file=sys.stderr,
        )
        return EXIT_NO_ANSWER
    line = f"{command_name(outcome.command)}: {command_result_name(outcome.result)}"
    if outcome.accepted:
        print(line)
        return EXIT_OK
    reason = f" ({outcome.reason})" if outcome.reason else ""
    print(f"{prog}: refused: {line}{reason}", file=sys.stderr)
    return EXIT_ERROR


def run_operator_command(args: argparse.Namespace) -> int:
    """Send the command ``args.operator_command`` names and report its outcome."""
    spec: OperatorCommand = args.operator_command
    with GroundLink(args.url, signing=signing_option(args.signing_key)) as link:
        outcome = link.command(
            spec.command,
            spec.params(args),
            resend_s=RESEND_S,
            timeout_s=args.timeout,
            settle_s=SETTLE_S,
            on_text=_print_text,
        )
    return report(outcome, f"offboard {spec.name}", args.url, args.timeout)


def add_link_options(parser: argparse.ArgumentParser, timeout_s: float, timeout_help: str) -> None:
    """``--url``, ``--timeout`` and ``--signing-key``, as every operator command takes them."""
    parser.add_argument("--url", default=DEFAULT_URL, help="the daemon's GCS link (a link URL)")
    parser.add_argument("--timeout", type=positive_number, default=timeout_s, help=timeout_help)
    add_signing_option(parser)


def register(subparsers: Any) -> None:
    """Add ``arm``, ``disarm``, ``takeoff``, ``land``, ``hold`` and ``clear``."""
    epilog = "Exit codes: 0 accepted; 1 refused or error; 2 usage; 4 no answer (timeout)."
    for spec in COMMANDS:
        parser = subparsers.add_parser(
            spec.name,
            help=spec.help,
            description=f"offboard {spec.name}: {spec.help}.",
            epilog=epilog,
        )
        add_link_options(parser, DEFAULT_TIMEOUT_S, "give up after, s")
        if spec.command == MAV_CMD_COMPONENT_ARM_DISARM:
            parser.add_argument(
                "--force",
                action="store_true",
                help=f"param2 = {ARM_FORCE_MAGIC:g} (force, e.g. a disarm in flight)",
            )
        if spec.command == MAV_CMD_NAV_TAKEOFF:
            parser.add_argument(
                "--altitude",
                type=positive_number,
                default=math.nan,
                help="altitude above the ground, m (default: the daemon's)",
            )
        parser.set_defaults(func=run_operator_command, operator_command=spec)


__all__ = [
    "COMMANDS",
    "DEFAULT_TIMEOUT_S",
    "RESEND_S",
    "OperatorCommand",
    "add_link_options",
    "register",
    "report",
    "run_operator_command",
]
