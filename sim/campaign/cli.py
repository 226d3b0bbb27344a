"""``offboard-sim campaign``: Monte Carlo campaigns.

* ``offboard-sim campaign SPEC.yaml --out DIR``: fly the campaign (an embedded LocalCluster
  of one worker per core, or ``--scheduler tcp://HOST:8786``), streaming results to
  ``DIR/results/*.parquet``; a rerun with the same ``--out`` flies only what is missing;
  then write the report;
* ``offboard-sim campaign report DIR``: redraw the report from the Parquet files;
* ``offboard-sim campaign bench``: throughput and scaling figures as JSON.

Exit codes: 0 done, 1 error (a spec error names its key), 130 interrupted (the finished
chunks are kept: rerun the same command to finish).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from offboard.cliutil import EXIT_OK, EXIT_USAGE

REPORT = "report"
BENCH = "bench"


def _map_axes(text: str | None) -> tuple[str, str] | None:
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise argparse.ArgumentTypeError(f"--map needs two parameter names A,B, got {text!r}")
    return parts[0], parts[1]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The campaign command's arguments."""
    parser.add_argument("what", help=f"the spec file (YAML), or '{REPORT} DIR', or '{BENCH}'")
    parser.add_argument("dir", nargs="?", type=Path, help=f"results directory of '{REPORT}'")
    parser.add_argument("--out", type=Path, help="results directory of a campaign")
    parser.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:8786")
    parser.add_argument(
        "--workers", type=int, default=None, help="LocalCluster workers (default: one per core)"
    )
    parser.add_argument(
        "--map", dest="map_axes", default=None, help="survival map axes A,B (parameter names)"
    )
    parser.add_argument("--no-report", action="store_true", help="do not write the report")
    parser.add_argument("--no-plots", action="store_true", help="report without figures")
    parser.add_argument(
        "--flights",
        type=int,
        default=500,
        help="bench: flights of the throughput figure (one chunk)",
    )
    parser.add_argument("--duration", type=float, default=40.0, help="bench: flight length, s")
    parser.add_argument(
        "--scaling-flights", type=int, default=800,
        help="bench: flights of the 1- vs 2-worker figure (0: skip it)",
    )  # fmt: skip
    parser.add_argument(
        "--campaign-flights", type=int, default=0,
        help="bench: also time a whole campaign of this many flights (e.g. 10000)",
    )  # fmt: skip


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    """Dispatch on ``what``; returns the exit code."""
    try:
        axes = _map_axes(args.map_axes)
    except argparse.ArgumentTypeError as err:
        _say(f"offboard-sim campaign: {err}")
        return EXIT_USAGE
    if args.what == REPORT:
        if args.dir is None:
            _say("offboard-sim campaign report: needs the results directory")
            return EXIT_USAGE
        return _report(args.dir, axes, not args.no_plots)
    if args.what == BENCH:
        from sim.campaign.bench import run_bench

        figures = run_bench(
            args.flights, args.duration, args.scaling_flights, _say, args.campaign_flights
        )
        print(json.dumps(figures, indent=2))
        return EXIT_OK
    if args.out is None:
        _say("offboard-sim campaign: needs --out DIR")
        return EXIT_USAGE
    return _campaign(Path(args.what), args, axes)


def _report(out: Path, axes: tuple[str, str] | None, plots: bool) -> int:
    from sim.campaign.report import write_report

    summary = write_report(out, axes, plots)
    for g in summary["groups"]:
        _say(
            f"{g['controller']:>16s} / {g['reference']:<14s} {g['flights']:6d} flights, "
            f"survival {100 * g['survival']:5.1f} %, RMS median {g['rms_median_m']}"
        )
    _say(f"report: {out / 'report.md'}")
    return EXIT_OK


def _campaign(path: Path, args: argparse.Namespace, axes: tuple[str, str] | None) -> int:
    from sim.campaign.engine import progress_bar, run_campaign
    from sim.campaign.spec import load_spec

    spec = load_spec(path)
    _say(
        f"campaign {spec.name}: {spec.flights} flights ({spec.samples} samples x "
        f"{len(spec.references)} references x {len(spec.controllers)} controllers), "
        f"{spec.duration_s:g} s each, chunks of {spec.chunk_flights}"
    )
    summary = run_campaign(
        spec,
        args.out,
        spec_text=path.read_text(),
        base_dir=path.resolve().parent,
        scheduler=args.scheduler,
        workers=args.workers,
        progress=progress_bar(),
    )
    rate = summary.flights_flown / summary.fly_time_s if summary.fly_time_s > 0 else 0.0
    _say(
        f"flew {summary.flights_flown} flights in {summary.wall_time_s:.1f} s "
        f"({rate:.1f} flights/s on {summary.workers} workers, peak worker RSS "
        f"{summary.peak_worker_rss_bytes / 1e6:.0f} MB); "
        + ("all flights done" if summary.complete else "some flights still to fly")
    )
    if not args.no_report:
        return _report(args.out, axes, not args.no_plots)
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add the ``campaign`` subcommand to an ``argparse`` subparsers object."""
    parser = subparsers.add_parser(
        "campaign",
        help="Monte Carlo campaigns on Dask (SPEC.yaml --out DIR, report DIR, bench)",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    add_arguments(parser)
    parser.set_defaults(func=run)


__all__ = ["add_arguments", "register", "run"]
