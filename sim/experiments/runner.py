"""Experiments by name: fly their flights once each, measure, judge the claims, write outputs.

``paper`` is every experiment of the paper's section 5 (:data:`EXPERIMENTS`). Studies beyond
the paper, with their own flights, report and figures, are in :data:`STUDIES` (``margins``:
the flight profile's robustness, :mod:`sim.experiments.margins_run`). Flights shared by
several experiments (the MPC x, y, z step of ``backstepping`` and ``motors``) are flown once.
Outputs in ``out_dir``:

* ``metrics.json``: per-flight metrics, the claims with verdicts, the robustness table;
* ``fig3_horizons.png`` .. ``fig9_asymmetric.png`` (if matplotlib is installed);
* ``report.md``: the paper's claims beside our numbers.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from offboard.config import Config, profile_config
from offboard.errors import OffboardError
from sim.experiments import margins_run, scenarios
from sim.experiments.backend import FlightBackend, InProcessBackend, UnsupportedFlightError
from sim.experiments.claims import (
    Claim,
    ClaimFunction,
    asymmetric_claims,
    backstepping_claims,
    constraint_claims,
    helix_claims,
    horizon_claims,
    motor_claims,
    pid_claims,
)
from sim.experiments.flights import FlightRecord, FlightSpec
from sim.experiments.metrics import FlightMetrics, flight_metrics


class UnknownExperimentError(OffboardError):
    """No experiment has this name."""


@dataclass(frozen=True)
class Experiment:
    """One named experiment.

    Attributes:
        name: what the command line calls it.
        title: one line for the terminal and the report.
        flights: its flights, from the base configuration.
        claims: the paper claims it checks (None: beyond the paper).
        figures: names of the figures it draws (see :mod:`sim.experiments.plots`).
    """

    name: str
    title: str
    flights: Callable[[Config], list[FlightSpec]]
    claims: ClaimFunction | None
    figures: tuple[str, ...]


EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (
        Experiment(
            "horizons",
            "5.2: prediction and control horizons (10 m x step)",
            scenarios.horizon_flights,
            horizon_claims,
            ("fig3_horizons",),
        ),
        Experiment(
            "constraints",
            "5.3: with and without the +-5 deg roll/pitch bands",
            scenarios.constraint_flights,
            constraint_claims,
            ("fig4_constraints",),
        ),
        Experiment(
            "helix",
            "5.1/5.3: the helix in 3-D",
            lambda base: [scenarios.helix_flight(base)],
            helix_claims,
            ("fig5_helix",),
        ),
        Experiment(
            "pid",
            "5.4: MPC against the PID stabiliser (10 m z step)",
            scenarios.pid_flights,
            pid_claims,
            ("fig6_pid",),
        ),
        Experiment(
            "backstepping",
            "5.5: MPC against backstepping (10 m x, y, z steps)",
            scenarios.xyz_step_flights,
            backstepping_claims,
            ("fig7_backstepping",),
        ),
        Experiment(
            "motors",
            "5.5: rotor speeds of MPC and backstepping",
            scenarios.xyz_step_flights,
            motor_claims,
            ("fig8_motors",),
        ),
        Experiment(
            "asymmetric",
            "Fig. 9: motor 3 limited to 2700 RPM",
            scenarios.asymmetric_flights,
            asymmetric_claims,
            ("fig9_asymmetric",),
        ),
        Experiment(
            "robustness",
            "Beyond the paper: the helix under model errors and disturbances",
            scenarios.robustness_flights,
            None,
            ("robustness",),
        ),
    )
}
ALL = "paper"


@dataclass(frozen=True)
class Study:
    """A named study beyond the paper: its own flights, targets, report and figures.

    Attributes:
        name: what the command line calls it.
        title: one line for the terminal and the report.
    """

    name: str
    title: str


STUDIES: dict[str, Study] = {margins_run.NAME: Study(margins_run.NAME, margins_run.TITLE)}
"""Studies by name (run by :func:`sim.experiments.margins_run.run_margins`)."""


def experiment_names(name: str) -> tuple[str, ...]:
    """The experiments ``name`` stands for (``paper``: all of them).

    Raises:
        UnknownExperimentError: no such experiment.
    """
    if name == ALL:
        return tuple(EXPERIMENTS)
    if name not in EXPERIMENTS:
        known = ", ".join([*EXPERIMENTS, ALL])
        raise UnknownExperimentError(f"unknown experiment {name!r} (known: {known})")
    return (name,)


@dataclass(frozen=True)
class ExperimentResult:
    """What :func:`run_experiment` produced.

    Attributes:
        name: the experiment asked for.
        experiments: the experiments it ran.
        backend: name of the flight backend.
        flight_keys: keys of each experiment's flights, by experiment name (flown ones).
        skipped: why the backend could not fly a flight, by key.
        records: every flight flown, by key.
        metrics: metrics of every flight, by key.
        claims: the paper's claims with our numbers.
        files: files written.
        wall_time_s: total wall time, s.
    """

    name: str
    experiments: tuple[str, ...]
    backend: str
    flight_keys: dict[str, tuple[str, ...]]
    skipped: dict[str, str]
    records: dict[str, FlightRecord]
    metrics: dict[str, FlightMetrics]
    claims: tuple[Claim, ...]
    files: tuple[Path, ...]
    wall_time_s: float


def _progress_line(index: int, total: int, record: FlightRecord) -> str:
    lost = f", LOST at {record.lost_at_s:.2f} s" if record.lost_at_s is not None else ""
    return (
        f"[{index:2d}/{total}] {record.spec.key:<40s} {record.wall_time_s:5.2f} s "
        f"({len(record.time_s)} ticks{lost})"
    )


def fly_all(
    specs: Sequence[FlightSpec],
    backend: FlightBackend,
    progress: Callable[[str], None],
) -> tuple[dict[str, FlightRecord], dict[str, str]]:
    """Fly each distinct spec once (by key), reporting progress per flight.

    Returns:
        (records by key, reasons by key of the flights the backend could not fly).
    """
    unique: dict[str, FlightSpec] = {}
    for spec in specs:
        unique.setdefault(spec.key, spec)
    records: dict[str, FlightRecord] = {}
    skipped: dict[str, str] = {}
    for i, spec in enumerate(unique.values(), start=1):
        try:
            records[spec.key] = backend.fly(spec)
        except UnsupportedFlightError as err:
            skipped[spec.key] = str(err)
            progress(f"[{i:2d}/{len(unique)}] {spec.key:<40s} skipped: {err}")
            continue
        progress(_progress_line(i, len(unique), records[spec.key]))
    return records, skipped


def run_experiment(
    name: str,
    out_dir: Path,
    backend: FlightBackend | None = None,
    base_config: Config | None = None,
    progress: Callable[[str], None] = print,
    plots: bool = True,
    clock: Callable[[], float] = time.perf_counter,
) -> ExperimentResult:
    """Run experiment ``name`` and write its metrics, figures and report into ``out_dir``.

    Args:
        name: an experiment name or ``paper``.
        out_dir: output directory (created).
        backend: who flies (default: in-process).
        base_config: the configuration every flight starts from (default: the paper's).
        progress: called with one line per step.
        plots: draw the figures (skipped with a message if matplotlib is missing).
        clock: monotonic seconds for the wall-time report.

    Raises:
        UnknownExperimentError: no such experiment.
    """
    from sim.experiments import plots as plotting
    from sim.experiments import report

    started = clock()
    names = experiment_names(name)
    backend = backend or InProcessBackend()
    base = base_config or profile_config("paper")
    out_dir.mkdir(parents=True, exist_ok=True)
    progress(f"experiment {name}: {', '.join(names)} ({backend.name})")
    per_experiment = {n: EXPERIMENTS[n].flights(base) for n in names}
    flight_keys = {n: tuple(s.key for s in specs) for n, specs in per_experiment.items()}
    specs = [spec for n in names for spec in per_experiment[n]]
    records, skipped = fly_all(specs, backend, progress)
    metrics = {key: flight_metrics(rec) for key, rec in records.items()}
    flight_keys = {n: tuple(k for k in keys if k in metrics) for n, keys in flight_keys.items()}
    claims: dict[str, Claim] = {}
    for n in names:
        judge = EXPERIMENTS[n].claims
        if judge is not None:
            for claim in judge(metrics, records):
                claims.setdefault(claim.key, claim)
    files: list[Path] = []
    figure_note = ""
    if plots:
        figures = [f for n in names for f in EXPERIMENTS[n].figures]
        drawn, figure_note = plotting.draw(figures, records, out_dir)
        files.extend(drawn)
        progress(figure_note)
    wall = clock() - started
    result = ExperimentResult(
        name=name,
        experiments=names,
        backend=backend.name,
        flight_keys=flight_keys,
        skipped=skipped,
        records=records,
        metrics=metrics,
        claims=tuple(claims.values()),
        files=tuple(files),
        wall_time_s=wall,
    )
    metrics_path = out_dir / "metrics.json"
    metrics_path.write_text(
        json.dumps(report.metrics_document(result), indent=2, allow_nan=False) + "\n",
        encoding="utf-8",
    )
    report_path = out_dir / "report.md"
    report_path.write_text(report.markdown(result, figure_note), encoding="utf-8")
    files = [metrics_path, report_path, *files]
    wall = clock() - started
    progress(f"wrote {len(files)} files to {out_dir} in {wall:.1f} s")
    return dataclasses.replace(result, files=tuple(files), wall_time_s=wall)


__all__ = [
    "ALL",
    "EXPERIMENTS",
    "STUDIES",
    "Experiment",
    "ExperimentResult",
    "Study",
    "UnknownExperimentError",
    "UnsupportedFlightError",
    "experiment_names",
    "fly_all",
    "run_experiment",
]
