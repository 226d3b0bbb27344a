"""Run the robustness study: fly its flights, judge the targets, write its outputs.

Outputs in ``out_dir``: ``metrics.json`` (strict JSON), ``report.md`` and the PNG figures of
:mod:`sim.experiments.margins_plots`. The flights are flown in process over
``processes`` worker processes (deterministic: seeds are fixed in the specs).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from offboard.config import Config
from sim.experiments import margins_plots, margins_report
from sim.experiments.margin_targets import (
    Margin,
    Row,
    TargetCheck,
    defaults_check,
    margins,
    robustness_rows,
    steady_errors,
    target_checks,
)
from sim.experiments.margins import is_lost_60, margin_flights, study_flights
from sim.experiments.metrics import FlightMetrics
from sim.experiments.parallel import DEFAULT_PROCESSES, fly_many

NAME = "margins"
TITLE = "Robustness of the flight profile: perturbations, margins and the issue's targets"
PROFILE_FIELDS = (
    "input_weights",
    "output_weights",
    "rate_weights",
    "prediction_horizon",
    "control_horizon",
    "move_steps",
    "translation_increment_gain",
    "actuator_delay_s",
    "motor_time_constant_s",
)
"""The MPC fields the report quotes for the flight profile."""


@dataclass(frozen=True)
class StudyResult:
    """What :func:`run_margins` produced.

    Attributes:
        name: the experiment's name.
        profile: the flight profile's MPC values the report quotes.
        metrics: every flight's metrics, by key.
        rows: the robustness table.
        margins: per column, per axis, the delay and lag margins (ms).
        steady: per column, the steady-state error (m) under each mass case.
        checks: the issue's targets judged.
        defaults: how the profile's fixed estimates fare (not an issue target).
        processes: worker processes used.
        files: files written.
        wall_time_s: wall time of the run, s.
    """

    name: str
    profile: dict[str, Any]
    metrics: dict[str, FlightMetrics]
    rows: tuple[Row, ...]
    margins: dict[str, dict[str, Margin]]
    steady: dict[str, dict[str, float]]
    checks: tuple[TargetCheck, ...]
    defaults: TargetCheck
    processes: int
    files: tuple[Path, ...]
    wall_time_s: float


def run_margins(
    out_dir: Path,
    flight: Config | None = None,
    progress: Callable[[str], None] = print,
    plots: bool = True,
    processes: int = DEFAULT_PROCESSES,
    clock: Callable[[], float] = time.perf_counter,
) -> StudyResult:
    """Fly the study for the flight profile ``flight`` (default ``Config()``) and write it.

    Args:
        out_dir: output directory (created).
        flight: the flight profile under study.
        progress: called with one line per flight and per step.
        plots: draw the figures (skipped with a message if matplotlib is missing).
        processes: worker processes flying the flights.
        clock: monotonic seconds for the wall-time report.
    """
    started = clock()
    flight = flight or Config()
    out_dir.mkdir(parents=True, exist_ok=True)
    specs = [*study_flights(flight), *margin_flights(flight)]
    progress(f"experiment {NAME}: {len(specs)} flights in process over {processes} processes")
    metrics = {m.key: m for m, _ in fly_many(specs, processes, is_lost_60, progress=progress)}
    result = StudyResult(
        name=NAME,
        profile={f: getattr(flight.mpc, f) for f in PROFILE_FIELDS},
        metrics=metrics,
        rows=tuple(robustness_rows(metrics)),
        margins=margins(metrics),
        steady=steady_errors(metrics),
        checks=tuple(target_checks(metrics)),
        defaults=defaults_check(metrics),
        processes=processes,
        files=(),
        wall_time_s=clock() - started,
    )
    files: list[Path] = []
    figure_note = ""
    if plots:
        files, figure_note = margins_plots.draw(result, out_dir)
        progress(figure_note)
    result = dataclasses.replace(result, files=tuple(files), wall_time_s=clock() - started)
    metrics_path = out_dir / "metrics.json"
    metrics_path.write_text(
        json.dumps(margins_report.metrics_document(result), indent=2, allow_nan=False) + "\n",
        encoding="utf-8",
    )
    report_path = out_dir / "report.md"
    report_path.write_text(margins_report.markdown(result, figure_note), encoding="utf-8")
    wall = clock() - started
    progress(f"wrote {len(files) + 2} files to {out_dir} in {wall:.1f} s")
    return dataclasses.replace(result, files=(metrics_path, report_path, *files), wall_time_s=wall)


__all__ = ["NAME", "TITLE", "StudyResult", "run_margins"]
