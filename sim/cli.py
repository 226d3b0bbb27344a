"""``offboard-sim``: the MAVLink quadrotor emulator and its tools.

``offboard-sim [serve] [options]`` serves the emulator (``serve`` is the default subcommand);
``offboard-sim bench`` prints benchmark figures as JSON. Each subcommand lives in the module
that owns its idea and registers itself through ``register(subparsers)``, setting ``func`` on
its parser; ``func(args) -> int`` is the exit code.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from offboard.cliutil import EXIT_ERROR, EXIT_OK, finish_parser, run_cli

DEFAULT_COMMAND = "serve"


def build_parser() -> tuple[argparse.ArgumentParser, list[str]]:
    """The parser with every subcommand registered, and the subcommand names."""
    from sim import bench, experiments, serve, trials
    from sim.campaign import cli as campaign

    parser = argparse.ArgumentParser(prog="offboard-sim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in (serve, bench, experiments, trials, campaign):
        module.register(sub)
    return finish_parser(parser), list(sub.choices)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``offboard-sim`` console script."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    parser, commands = build_parser()
    if not args_in or (args_in[0] not in commands and args_in[0] not in ("-h", "--help")):
        args_in.insert(0, DEFAULT_COMMAND)
    return run_cli(parser, args_in, "offboard-sim")


__all__ = ["DEFAULT_COMMAND", "EXIT_ERROR", "EXIT_OK", "build_parser", "main"]


if __name__ == "__main__":
    sys.exit(main())
