"""``offboard-sim experiment NAME --out DIR`` and ``python -m sim.experiments NAME --out DIR``.

Progress goes to the terminal (stderr), one line per flight; the exit code is 0 when the run
completed (whatever the verdicts or target checks), 2 for a bad experiment name or a study
asked of the MAVLink backend (``margins`` flies in process only).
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
    from sim.experiments.parallel import DEFAULT_PROCESSES
    from sim.experiments.runner import ALL, EXPERIMENTS, STUDIES

    parser.add_argument(
        "name", choices=[*EXPERIMENTS, ALL, *STUDIES], help="experiment to run (listed below)"
    )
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
    parser.add_argument(
        "--processes",
        type=int,
        default=DEFAULT_PROCESSES,
        help=f"worker processes of the margins study (default {DEFAULT_PROCESSES})",
    )


def names_epilog() -> str:
    """The experiment and study names with what each flies, for ``--help``."""
    from sim.experiments.runner import ALL, EXPERIMENTS, STUDIES

    rows = [(e.name, e.title) for e in EXPERIMENTS.values()]
    rows.append((ALL, f"all of the above ({', '.join(EXPERIMENTS)}), one report"))
    rows.extend((s.name, s.title) for s in STUDIES.values())
    width = max(len(name) for name, _ in rows)
    return "experiments:\n" + "\n".join(f"  {name:<{width}}  {title}" for name, title in rows)


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run_study(args: argparse.Namespace) -> int:
    """Run the ``margins`` study; prints the target checks; returns the exit code."""
    from sim.experiments.margins_run import run_margins

    if args.mavlink:
        _progress(f"{args.name} flies in process only (hundreds of flights); drop --mavlink")
        return EXIT_USAGE
    result = run_margins(
        args.out,
        flight=None if args.config is None else load_config(args.config),
        progress=_progress,
        plots=not args.no_plots,
        processes=max(1, args.processes),
    )
    for check in result.checks:
        verdict = "pass" if check.passed else "FAIL"
        _progress(f"{verdict:4s} {check.name}: {check.measured}")
    _progress(f"info {result.defaults.name}: {result.defaults.measured}")
    passed = sum(c.passed for c in result.checks)
    _progress(
        f"{passed} of {len(result.checks)} targets pass; {len(result.metrics)} flights in "
        f"{result.wall_time_s:.1f} s; report: {args.out / 'report.md'}"
    )
    return EXIT_OK


def run(args: argparse.Namespace) -> int:
    """Run the experiment the parsed ``args`` name; returns the exit code."""
    from sim.experiments.backend import FlightBackend, InProcessBackend
    from sim.experiments.runner import STUDIES, run_experiment

    if args.name in STUDIES:
        return run_study(args)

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
        description="Fly an experiment of the paper (or a study), measure it, write its report.",
        epilog=names_epilog(),
    )
    add_arguments(parser)
    parser.set_defaults(func=run)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sim.experiments NAME --out DIR``."""
    from offboard.cliutil import finish_parser, run_cli

    parser = argparse.ArgumentParser(prog="python -m sim.experiments", epilog=names_epilog())
    add_arguments(parser)
    parser.set_defaults(func=run)
    return run_cli(finish_parser(parser), argv, "experiment")


__all__ = ["add_arguments", "main", "register", "run", "run_study"]
