"""``offboard-sim experiment NAME --out DIR`` and ``python -m sim.experiments NAME --out DIR``.

Progress goes to the terminal (stderr), one line per flight; the exit code is 0 when the run
completed (whatever the verdicts), 2 for a bad experiment name.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from offboard.config import load_config

EXIT_OK = 0
EXIT_USAGE = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The experiment command's arguments."""
    from sim.experiments.runner import ALL, EXPERIMENTS

    parser.add_argument("name", choices=[*EXPERIMENTS, ALL], help="experiment to run")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        help=(
            "base YAML config (default: the paper profile; a file starts from the flight"
            " profile unless it sets profile: paper)"
        ),
    )
    parser.add_argument("--no-plots", action="store_true", help="do not draw figures")
    parser.add_argument(
        "--mavlink",
        action="store_true",
        help="fly over the real loop (emulator + daemon over UDP) instead of in-process",
    )


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    """Run the experiment the parsed ``args`` name; returns the exit code."""
    from sim.experiments.backend import FlightBackend, InProcessBackend
    from sim.experiments.runner import run_experiment

    backend: FlightBackend = InProcessBackend()
    if args.mavlink:
        from sim.experiments.mavlink_backend import MavlinkBackend

        backend = MavlinkBackend()
    result = run_experiment(
        args.name,
        args.out,
        backend=backend,
        base_config=None if args.config is None else load_config(args.config),
        progress=_progress,
        plots=not args.no_plots,
    )
    verdicts = [c.verdict for c in result.claims]
    _progress(
        f"{len(result.claims)} claims: {verdicts.count('reproduced')} reproduced, "
        f"{verdicts.count('partly')} partly, {verdicts.count('differs')} differ; "
        f"report: {args.out / 'report.md'}"
    )
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add the ``experiment`` subcommand to an ``argparse`` subparsers object."""
    parser = subparsers.add_parser(
        "experiment",
        help="reproduce the paper's section 5 (metrics JSON, figures, report)",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    add_arguments(parser)
    parser.set_defaults(func=run)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sim.experiments NAME --out DIR``."""
    from offboard.cliutil import run_cli

    parser = argparse.ArgumentParser(prog="python -m sim.experiments")
    add_arguments(parser)
    parser.set_defaults(func=run)
    return run_cli(parser, argv, "experiment")


__all__ = ["add_arguments", "main", "register", "run"]
