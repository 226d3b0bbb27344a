"""``offboard``: the command line of the flight software.

Each subcommand lives in the module that owns its idea and registers itself here through a
``register(subparsers)`` function that sets ``func`` on its parser; ``func(args) -> int`` is
the exit code.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from offboard import __version__
from offboard.errors import OffboardError

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    from offboard import bench, demo, run
    from offboard.mission import cli as mission

    parser = argparse.ArgumentParser(prog="offboard", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"offboard {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (demo, bench, run, mission):
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``offboard`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
    except OffboardError as err:
        print(f"offboard: error: {err}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
