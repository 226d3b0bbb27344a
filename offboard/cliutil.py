"""What every command line of the project shares: exit codes, and turning errors into them.

``offboard``, ``offboard run``, ``offboard mission``, ``offboard-sim`` and
``python -m sim.experiments`` all parse their arguments into a namespace whose ``func(args)``
returns the exit code; :func:`run_cli` runs it the same way for all of them: an
:class:`~offboard.errors.OffboardError` is printed as ``PROG: error: MESSAGE`` on stderr and
exits 1, Ctrl-C exits 130 without a traceback. A command with its own exit codes for some
errors (``offboard mission``) lists them as :class:`Failure` values for :func:`run_command`.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from offboard.errors import OffboardError

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2
"""Bad arguments (what ``argparse`` exits with)."""
EXIT_NO_ANSWER = 4
"""The daemon did not answer in time (``offboard mission``, the operator commands, ``offboard
status``)."""
EXIT_INTERRUPTED = 130
"""Ctrl-C (128 + SIGINT, as a shell reports it)."""

Command = Callable[[argparse.Namespace], int]
"""A subcommand: parsed arguments in, exit code out."""


@dataclass(frozen=True)
class Failure:
    """How a command reports one kind of error.

    Attributes:
        kinds: the error classes it covers.
        label: printed as ``PROG: LABEL: MESSAGE``.
        exit_code: the process exit code.
        new_line: start on a fresh line (after a progress line).
    """

    kinds: tuple[type[OffboardError], ...]
    label: str
    exit_code: int
    new_line: bool = False


GENERIC_FAILURE = Failure((OffboardError,), "error", EXIT_ERROR)
"""Any other :class:`OffboardError`: ``PROG: error: MESSAGE``, exit 1."""


def positive_number(text: str) -> float:
    """An ``argparse`` type: a finite number > 0.

    Raises:
        argparse.ArgumentTypeError: anything else (argparse prints it and exits 2).
    """
    value = finite_number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def finite_number(text: str) -> float:
    """An ``argparse`` type: a finite number.

    Raises:
        argparse.ArgumentTypeError: anything else (argparse prints it and exits 2).
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


_ROLE = re.compile(r":[a-z]+:`(~?)([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")


def plain_text(text: str) -> str:
    """``text`` (a docstring) without its reStructuredText markup, for a terminal.

    Double-backquoted literals lose their backquotes; a role keeps its target, and a target
    written with ``~`` only its last dotted name (``:class:`~a.b.C``` reads ``C``).
    """

    def role(match: re.Match[str]) -> str:
        tilde, target = match.groups()
        return target.rsplit(".", 1)[-1] if tilde else target

    return _LITERAL.sub(r"\1", _ROLE.sub(role, text))


def _states_default(action: argparse.Action) -> bool:
    """Whether ``--help`` should say ``action``'s default (a value that is not "nothing")."""
    if action.default in (None, "", argparse.SUPPRESS) or isinstance(action.default, bool):
        return False
    return bool(action.option_strings) or action.nargs in ("?", "*")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions as written (their line breaks kept); every option's default shown.

    An option whose help does not mention its default gets ``(default: VALUE)`` appended.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if _states_default(action) and "default" not in text:
            text = f"{text} (default: %(default)s)".lstrip()
        return text


def finish_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``parser`` and each of its subcommands' parsers with :class:`HelpFormatter` and
    their descriptions, epilogs and help texts as :func:`plain_text`; returns ``parser``."""
    parser.formatter_class = HelpFormatter
    if parser.description:
        parser.description = plain_text(parser.description)
    if parser.epilog:
        parser.epilog = plain_text(parser.epilog)
    for action in parser._actions:
        if isinstance(action.help, str):
            action.help = plain_text(action.help)
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                if isinstance(choice.help, str):
                    choice.help = plain_text(choice.help)
            for sub in dict.fromkeys(action.choices.values()):
                finish_parser(sub)
    return parser


def run_command(
    func: Command, args: argparse.Namespace, prog: str, failures: Sequence[Failure] = ()
) -> int:
    """``func(args)``'s exit code, or the exit code of the error it raised.

    Args:
        prog: the name errors are printed under.
        failures: command-specific errors, tried in order before :data:`GENERIC_FAILURE`.
    """
    try:
        return func(args)
    except OffboardError as err:
        failure = next(f for f in (*failures, GENERIC_FAILURE) if isinstance(err, f.kinds))
        start = "\n" if failure.new_line else ""
        print(f"{start}{prog}: {failure.label}: {err}", file=sys.stderr)
        return failure.exit_code
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


def run_cli(parser: argparse.ArgumentParser, argv: Sequence[str] | None, prog: str) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) and run the ``func`` it selects.

    Args:
        parser: sets ``func`` (a :data:`Command`) on the namespace, through
            ``set_defaults`` on it or on its subcommands.
        prog: the name errors are printed under.
    """
    args = parser.parse_args(argv)
    func: Command = args.func
    return run_command(func, args, prog)


__all__ = [
    "EXIT_ERROR",
    "EXIT_INTERRUPTED",
    "EXIT_NO_ANSWER",
    "EXIT_OK",
    "EXIT_USAGE",
    "GENERIC_FAILURE",
    "Command",
    "Failure",
    "HelpFormatter",
    "finish_parser",
    "finite_number",
    "plain_text",
    "positive_number",
    "run_cli",
    "run_command",
]
