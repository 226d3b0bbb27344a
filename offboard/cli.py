"""``offboard``: the command line of the flight software.

Each subcommand lives in the module that owns its idea and registers itself here through a
``register(subparsers)`` function that sets ``func`` on its parser; ``func(args) -> int`` is
the exit code. The flight software's own commands (``run``, ``mission``, ``status``, the
operator commands ``arm`` .. ``clear``, ``identify``, ``service``, ``signing``) are imported here;
the development tools (``demo``, ``bench``, in ``offboard_tools``) join through the
``offboard.commands`` entry-point group, so the flight package never imports them and an
install without them simply lacks those subcommands.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points
from typing import Any

from offboard import __version__
from offboard.cliutil import EXIT_ERROR, EXIT_OK, EXIT_USAGE, finish_parser, run_cli

COMMAND_PLUGINS = "offboard.commands"
"""Entry-point group of the subcommands that live outside the flight package."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    from offboard.daemon import run
    from offboard.mission import cli as mission
    from offboard.operator import commands, identify, plot, signing, status
    from offboard.service import cli as service

    parser = argparse.ArgumentParser(prog="offboard", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"offboard {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    registrars = (
        *plugin_registrars(),
        run.register,
        mission.register,
        status.register,
        commands.register,
        identify.register,
        plot.register,
        service.register,
        signing.register,
    )
    for register in registrars:
        register(sub)
    return finish_parser(parser)


def plugin_registrars() -> list[Callable[[Any], None]]:
    """The ``register(subparsers)`` functions of the installed ``offboard.commands`` plugins."""
    found = sorted(entry_points(group=COMMAND_PLUGINS), key=lambda point: point.name)
    return [point.load() for point in found]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``offboard`` console script."""
    return run_cli(build_parser(), argv, "offboard")


__all__ = ["COMMAND_PLUGINS", "EXIT_ERROR", "EXIT_OK", "EXIT_USAGE", "build_parser", "main"]


if __name__ == "__main__":
    sys.exit(main())
