"""The robustness study's markdown report and metrics document.

The report opens with the targets (pass/fail from the numbers), then the robustness tables
(step and helix: survival, RMS, settling, overshoot and peak tilt per case and controller),
the margins, the steady-state errors under mass error and the figures.
"""

from __future__ import annotations

import platform
from typing import TYPE_CHECKING, Any

from sim.experiments.margin_targets import (
    COLUMN_LABELS,
    COLUMNS,
    FLIGHT_ESTIMATED,
    Cell,
    Margin,
    TargetCheck,
    to_json,
)
from sim.experiments.margins import DURATION_S, MARGIN_GRID_MS, SURVIVAL_TILT_DEG
from sim.experiments.report import finite_or_none, format_number, md_escape

if TYPE_CHECKING:
    from sim.experiments.margins_run import StudyResult

MARGIN_COLUMNS_LABELS = {
    "flight-0.7x": "Flight (est. 0.7x)",
    "flight-1.0x": "Flight (est. 1.0x)",
    "flight-1.3x": "Flight (est. 1.3x)",
    **COLUMN_LABELS,
}
FIGURE_CAPTIONS = {
    "margins_survival": "Survival per case and controller (green: survived; red: lost)",
    "margins_rms": "Helix RMS after 10 s per case and controller (log; lost flights omitted)",
    "margins_bars": "Largest input delay and motor time constant survived on the step",
}


def metrics_document(result: StudyResult) -> dict[str, Any]:
    """The JSON document (non-finite numbers as null): run info, the flight profile, per-flight
    metrics, the table rows, margins, steady-state errors and target checks."""
    document: dict[str, Any] = finite_or_none(
        {
            "experiment": result.name,
            "backend": "in-process",
            "flights_flown": len(result.metrics),
            "processes": result.processes,
            "wall_time_s": result.wall_time_s,
            "python": platform.python_version(),
            "flight_profile_mpc": result.profile,
            "targets": to_json(list(result.checks)),
            "fixed_defaults": to_json(result.defaults),
            "robustness": to_json(list(result.rows)),
            "margins_ms": to_json(result.margins),
            "steady_error_m": result.steady,
            "flights": {key: m.to_json() for key, m in result.metrics.items()},
        }
    )
    return document


def _cell_text(c: Cell | None, step: bool) -> str:
    if c is None:
        return "-"
    if not c.survived:
        return "**LOST**"
    if step:
        return (
            f"ok, {format_number(c.settling_s, 1)} s, {c.overshoot_pct:.1f} %, "
            f"{c.peak_tilt_deg:.1f} deg"
        )
    return f"ok, {c.rms_m * 1000:.1f} mm, {c.peak_tilt_deg:.1f} deg"


def robustness_table(result: StudyResult, reference: str) -> list[str]:
    """One reference's table: per case and column survival and its figures."""
    step = reference == "step"
    what = "settling (s), overshoot, peak tilt" if step else "RMS after 10 s, peak tilt"
    lines = [
        "| Case | " + " | ".join(COLUMN_LABELS[c] for c in COLUMNS) + " |",
        "|---|" + "---|" * len(COLUMNS),
    ]
    for row in result.rows:
        cells = row.cells.get(reference, {})
        name = f"**{md_escape(row.case)}**" if row.combination else md_escape(row.case)
        lines.append(
            f"| {name} | " + " | ".join(_cell_text(cells.get(c), step) for c in COLUMNS) + " |"
        )
    return [f"Cells: survival, {what}.", "", *lines]


def _margin_text(m: Margin | None) -> str:
    if m is None:
        return "-"
    survived = format_number(m.survived_ms, 0)
    if m.first_lost_ms is None:
        return f">= {survived} ms (none lost)"
    return f"{survived} ms (lost at {m.first_lost_ms:g})"


def margins_table(result: StudyResult) -> list[str]:
    """Largest delay and lag survived per column, and the steady-state errors."""
    lines = [
        "| Controller | Delay margin | Lag margin | SS error, mass 0.7x (m) | "
        "SS error, mass 1.5x (m) |",
        "|---|---|---|---|---|",
    ]
    for column, by_axis in result.margins.items():
        errors = result.steady.get(column, {})
        lines.append(
            f"| {MARGIN_COLUMNS_LABELS.get(column, column)} | "
            f"{_margin_text(by_axis.get('delay'))} | {_margin_text(by_axis.get('lag'))} | "
            f"{format_number(errors.get('mass x0.7'), 4)} | "
            f"{format_number(errors.get('mass x1.5'), 4)} |"
        )
    return lines


def targets_table(checks: tuple[TargetCheck, ...]) -> list[str]:
    """The target checks as a table."""
    lines = ["| Target | Rule | Ours | Verdict |", "|---|---|---|---|"]
    for c in checks:
        verdict = "pass" if c.passed else "**FAIL**"
        kind = " (safety)" if c.safety else ""
        lines.append(
            f"| {md_escape(c.name)}{kind} | {md_escape(c.rule)} | {md_escape(c.measured)} | "
            f"{verdict} |"
        )
    return lines


def markdown(result: StudyResult, figure_note: str) -> str:
    """The whole report."""
    passed = sum(c.passed for c in result.checks)
    profile = ", ".join(f"{k} {v}" for k, v in result.profile.items())
    lines = [
        f"# Robustness of the flight profile: `{result.name}`",
        "",
        f"Backend: in-process. Flights: {len(result.metrics)} ({result.processes} processes). "
        f"Wall time: {result.wall_time_s:.1f} s. Reproduce with "
        f"`offboard-sim experiment {result.name} --out DIR`.",
        "",
        f"Flight profile MPC: {profile}.",
        "",
        f"Every flight lasts {DURATION_S:g} s: the 10 m x step from a hover at (0, 0, 10) m and "
        "the paper's helix (RMS over t >= 10 s). Survived: finite, roll and pitch under "
        f"{SURVIVAL_TILT_DEG:g} deg, altitude within 50 m, the whole flight. "
        f"'{COLUMN_LABELS[FLIGHT_ESTIMATED]}' is the worst of the flight profile with its delay "
        "and lag estimates at 0.7, 1.0 and 1.3 x the case's truth (0 when the case has none); "
        f"'{COLUMN_LABELS['flight-defaults']}' flies the profile's own estimates whatever the "
        "truth. The paper MPC, PID and backstepping fly the measured state. The PID does not "
        "control x and y (by design): its step never settles and its RMS is its drift.",
        "",
        f"## Targets: {passed} of {len(result.checks)} pass",
        "",
        *targets_table(result.checks),
        "",
        f"Not an issue target: {result.defaults.name}: {result.defaults.measured}.",
        "",
        "## Robustness table: the 10 m x step",
        "",
        *robustness_table(result, "step"),
        "",
        "## Robustness table: the helix",
        "",
        *robustness_table(result, "helix"),
        "",
        "## Margins and steady-state error under mass error",
        "",
        f"Step with one input delay or one motor time constant, grid {MARGIN_GRID_MS[0]}.."
        f"{MARGIN_GRID_MS[-1]} ms (5 ms steps to 100, then 10): the largest value up to which "
        "every grid value survived. Steady-state error: mean 3-D position error over the last "
        "second of the step under a true mass of 0.7 and 1.5 x the model's.",
        "",
        *margins_table(result),
        "",
    ]
    for path in result.files:
        stem = path.stem
        if stem in FIGURE_CAPTIONS:
            lines += [f"![{FIGURE_CAPTIONS[stem]}]({path.name})", ""]
    if figure_note:
        lines += [f"_Figures: {figure_note}_", ""]
    return "\n".join(lines) + "\n"


__all__ = ["margins_table", "markdown", "metrics_document", "robustness_table", "targets_table"]
