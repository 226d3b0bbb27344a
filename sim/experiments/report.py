"""The markdown report and the metrics document of an experiment run.

The report sets each claim of the paper beside our measured number with a computed verdict,
then gives per-experiment metric tables, the robustness table and the figures.
"""

from __future__ import annotations

import math
import platform
from typing import TYPE_CHECKING, Any

from sim.experiments.claims import ABOUT, ABOUT_PARTLY, DIFFERS, PARTLY, REPRODUCED
from sim.experiments.metrics import FlightMetrics
from sim.experiments.scenarios import CONTROLLER_LABELS, ROBUSTNESS_CASES

if TYPE_CHECKING:
    from sim.experiments.runner import ExperimentResult

ROBUSTNESS_CONTROLLERS = ("mpc", "pid", "backstepping")
VERDICT_MARK = {REPRODUCED: "reproduced", PARTLY: "partly", DIFFERS: "**differs**"}
FIGURE_CAPTIONS = {
    "fig3_horizons": "Fig. 3: 10 m x step, (a) N sweep at M = 5, (b) M sweep at N = 70",
    "fig4_constraints": "Fig. 4: section 5.3 schedule with and without the +-5 deg bands",
    "fig5_helix": "Fig. 5: the helix in 3-D (reference dashed) and the distance from it",
    "fig6_pid": "Fig. 6: MPC and PID, 10 m z step from roll = pitch = -4 deg, yaw = 10 deg",
    "fig7_backstepping": "Fig. 7: MPC and backstepping, 10 m x, y, z steps",
    "fig8_motors": "Fig. 8: rotor speeds of MPC and backstepping",
    "fig9_asymmetric": "Fig. 9: motor 3 limited to 2700 RPM",
    "robustness": "Robustness: helix RMS error and peak tilt per case",
}


def robustness_rows(metrics: dict[str, FlightMetrics]) -> list[dict[str, Any]]:
    """One row per (case, controller) that was flown: RMS, z RMS, peak tilt, lost."""
    rows = []
    for case, description in ROBUSTNESS_CASES:
        for kind in ROBUSTNESS_CONTROLLERS:
            m = metrics.get(f"robust-{kind}-{case}")
            if m is None:
                continue
            rows.append(
                {
                    "case": case,
                    "description": description,
                    "controller": kind,
                    "helix_rms_m": m.tracking_rms_m,
                    "z_rms_m": m.z_rms_m,
                    "peak_tilt_deg": max(m.peak_roll_deg, m.peak_pitch_deg),
                    "lost_at_s": m.lost_at_s,
                    "status_counts": m.status_counts,
                }
            )
    return rows


def finite_or_none(value: Any) -> Any:
    """The tree with every non-finite float replaced by None (strict JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_none(v) for v in value]
    return value


def metrics_document(result: ExperimentResult) -> dict[str, Any]:
    """The JSON document: run info, per-flight metrics, claims, robustness table.

    Non-finite numbers (a flight lost with a non-finite state) are written as null.
    """
    document: dict[str, Any] = finite_or_none(
        {
            "experiment": result.name,
            "experiments": list(result.experiments),
            "backend": result.backend,
            "wall_time_s": result.wall_time_s,
            "python": platform.python_version(),
            "flights": {key: m.to_json() for key, m in result.metrics.items()},
            "claims": [c.to_json() for c in result.claims],
            "robustness": robustness_rows(result.metrics),
            "skipped": result.skipped,
        }
    )
    return document


def format_number(value: float | None, digits: int = 2) -> str:
    """``value`` with ``digits`` decimals; ``-`` for None, ``inf`` for infinity."""
    if value is None:
        return "-"
    if math.isinf(value):
        return "inf"
    return f"{value:.{digits}f}"


def md_escape(text: str) -> str:
    """``text`` safe inside a markdown table cell."""
    return text.replace("|", "\\|").replace("\n", " ")


def claims_table(result: ExperimentResult) -> list[str]:
    """The claims as a markdown table."""
    lines = [
        "Each verdict follows from the checks beside it: reproduced when every check passes,"
        ' partly when every check after "partly if" does, else differs. "About" a number of'
        f" the paper allows +-{ABOUT:.0%} (+-{ABOUT_PARTLY:.0%} for partly).",
        "",
        "| # | Where | The paper says | Paper | Ours | Checks: measured, allowed, passed | "
        "Verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, c in enumerate(result.claims, start=1):
        lines.append(
            f"| {i} | {c.section} | {md_escape(c.paper)} | {md_escape(c.paper_value)} | "
            f"{md_escape(c.ours)} | {md_escape(c.rule_text())} | "
            f"{VERDICT_MARK.get(c.verdict, c.verdict)} |"
        )
    notes = [(i, c) for i, c in enumerate(result.claims, start=1) if c.note]
    if notes:
        lines.append("")
        lines.extend(f"- ({i}) {c.note}" for i, c in notes)
    return lines


REGULATED_OUTPUTS = ("roll", "pitch")
"""Outputs that return to zero while others step: an overshoot in % of their small initial
offset means nothing, so their peak and RMS are reported instead."""


def step_table(metrics: list[FlightMetrics]) -> list[str]:
    """Step metrics, one row per flight and axis (none: no rows, no table)."""
    rows = []
    for m in metrics:
        for s in m.steps:
            regulated = s.output in REGULATED_OUTPUTS
            overshoot = "-" if regulated else format_number(s.overshoot_pct, 1)
            peak = f"{s.peak_error:.2f} / {s.rms_error:.2f}" if regulated else "-"
            rows.append(
                f"| {m.label} | {s.output} @ {s.at_s:g} s | {format_number(s.rise_time_s)} | "
                f"{format_number(s.settling_time_s)} | {overshoot} | {peak} | "
                f"{s.steady_state_error:.3g} |"
            )
    if not rows:
        return []
    return [
        "| Flight | Axis | Rise (s) | Settling (s) | Overshoot (%) | "
        "Roll, pitch: peak / RMS (deg) | SS error (m/deg) |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]


def tracking_table(metrics: list[FlightMetrics]) -> list[str]:
    """Tracking of a moving reference (the helix): RMS errors, final error, attitude."""
    lines = [
        "| Flight | RMS 3-D error after 10 s (mm) | RMS z error (mm) | Final position error "
        "x, y, z (mm) | Peak roll / pitch (deg) | Band excess (deg) |",
        "|---|---|---|---|---|---|",
    ]
    for m in metrics:
        final = ", ".join(f"{e * 1e3:.3f}" for e in m.final_position_error_m)
        lines.append(
            f"| {m.label} | {m.tracking_rms_m * 1e3:.3f} | {m.z_rms_m * 1e3:.3f} | {final} | "
            f"{m.peak_roll_deg:.2f} / {m.peak_pitch_deg:.2f} | {m.band_violation_deg:.2f} |"
        )
    return [*lines, ""]


def rotor_table(metrics: list[FlightMetrics]) -> list[str]:
    """What the rotors did: speed range per rotor, speed-rate peak and RMS, limit excess."""
    lines = [
        "| Flight | Rotor max 1..4 (RPM) | Rotor min 1..4 (RPM) | "
        "Speed-rate peak / RMS (rad/s^2) | Beyond the limits (rad/s) |",
        "|---|---|---|---|---|",
    ]
    rpm = 60.0 / (2.0 * math.pi)
    for m in metrics:
        top = ", ".join(f"{w * rpm:.0f}" for w in m.motor_max_rad_s)
        low = ", ".join(f"{w * rpm:.0f}" for w in m.motor_min_rad_s)
        lines.append(
            f"| {m.label} | {top} | {low} | {m.motor_rate_peak_rad_s2:.0f} / "
            f"{m.motor_rate_rms_rad_s2:.0f} | {m.motor_limit_violation_rad_s:.2f} |"
        )
    return [*lines, ""]


def flights_table(metrics: list[FlightMetrics]) -> list[str]:
    """Step metrics (one row per flight and axis, if any) and flight-level metrics."""
    lines = [
        *step_table(metrics),
        "| Flight | Lost at (s) | Peak roll / pitch (deg) | Band excess (deg) | "
        "Motor max (rad/s) | Motor-rate peak / RMS (rad/s^2) | Statuses | "
        "Solve p50 / p99 (ms) | Step p50 / p99 (ms) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for m in metrics:
        statuses = ", ".join(f"{k} {v}" for k, v in m.status_counts.items())
        lines.append(
            f"| {m.label} | {format_number(m.lost_at_s)} | {m.peak_roll_deg:.1f} / "
            f"{m.peak_pitch_deg:.1f} | {m.band_violation_deg:.2f} | "
            f"{max(m.motor_max_rad_s):.0f} | {m.motor_rate_peak_rad_s2:.0f} / "
            f"{m.motor_rate_rms_rad_s2:.0f} | {statuses} | {m.solve_time_p50_ms:.3f} / "
            f"{m.solve_time_p99_ms:.3f} | {m.step_time_p50_ms:.3f} / {m.step_time_p99_ms:.3f} |"
        )
    return lines


def robustness_table(metrics: dict[str, FlightMetrics]) -> list[str]:
    """Helix RMS (3-D and z) and peak tilt per case and controller."""
    rows = robustness_rows(metrics)
    if not rows:
        return []
    header = "| Case | " + " | ".join(
        f"{CONTROLLER_LABELS[k]} RMS 3-D / z (m), peak tilt (deg)" for k in ROBUSTNESS_CONTROLLERS
    )
    lines = [header + " |", "|---|" + "---|" * len(ROBUSTNESS_CONTROLLERS)]
    for case, description in ROBUSTNESS_CASES:
        cells = []
        for kind in ROBUSTNESS_CONTROLLERS:
            row = next((r for r in rows if r["case"] == case and r["controller"] == kind), None)
            if row is None:
                cells.append("-")
                continue
            numbers = f"{row['helix_rms_m']:.4f} / {row['z_rms_m']:.4f}, {row['peak_tilt_deg']:.1f}"
            if row["lost_at_s"] is not None:  # its numbers are of the flight until the loss
                numbers = f"**LOST at {row['lost_at_s']:.1f} s** (until then: {numbers})"
            cells.append(numbers)
        lines.append(f"| {case} ({description}) | " + " | ".join(cells) + " |")
    return lines


def markdown(result: ExperimentResult, figure_note: str) -> str:
    """The whole report."""
    from sim.experiments.runner import EXPERIMENTS

    verdicts = [c.verdict for c in result.claims]
    lines = [
        f"# Reproducing the paper's section 5: `{result.name}`",
        "",
        f"Backend: {result.backend}. Experiments: {', '.join(result.experiments)}. "
        f"Flights: {len(result.metrics)}. Wall time: {result.wall_time_s:.1f} s.",
        "",
        f"Reproduce with `offboard-sim experiment {result.name} --out DIR"
        + (" --mavlink`" if result.backend == "mavlink" else "`")
        + " (or `python -m sim.experiments ...`); verdicts are computed from the numbers "
        "below (sim/experiments/claims.py).",
        "",
        "Our plant is the RK4 model of offboard/core/model.py at Ts/10 with the paper's Fig. 1 "
        "parameters; "
        "the MPC predicts with the model linearised from those dynamics (its B differs from "
        "the paper's printed B, which no choice of the Fig. 1 parameters reproduces), so "
        "numbers are expected to differ from the paper's figures in detail.",
        "",
    ]
    if result.claims:
        lines += [
            "## The paper's claims beside our numbers",
            "",
            f"{verdicts.count(REPRODUCED)} reproduced, {verdicts.count(PARTLY)} partly, "
            f"{verdicts.count(DIFFERS)} differ.",
            "",
            *claims_table(result),
            "",
        ]
    for name in result.experiments:
        experiment = EXPERIMENTS[name]
        lines += [f"## {name}: {experiment.title}", ""]
        if name == "robustness":
            lines += [
                "Helix of section 5.1 for 40 s, RMS over t >= 10 s. The PID does not "
                "control x and y (by design), so its 3-D RMS is its drift; its z RMS is "
                "the comparable number.",
                "",
                *robustness_table(result.metrics),
                "",
                *robustness_findings(result.metrics),
                "",
                *robustness_explanations(result.metrics),
            ]
        else:
            flights = [result.metrics[k] for k in result.flight_keys.get(name, ())]
            lines += experiment_tables(name, flights, result.experiments)
        for figure in experiment.figures:
            path = f"{figure}.png"
            if any(f.name == path for f in result.files):
                lines += [f"![{FIGURE_CAPTIONS.get(figure, figure)}]({path})", ""]
    if result.skipped:
        lines += [
            f"## Not flown by the {result.backend} backend",
            "",
            *(f"- `{key}`: {reason}" for key, reason in result.skipped.items()),
            "",
        ]
    if figure_note:
        lines += [f"_Figures: {figure_note}_", ""]
    return "\n".join(lines) + "\n"


def experiment_tables(
    name: str, flights: list[FlightMetrics], experiments: tuple[str, ...]
) -> list[str]:
    """The tables of experiment ``name``'s section: what that experiment is about, and
    nothing another section of the same report already shows."""
    if name == "motors" and "backstepping" in experiments:
        return [
            "Same flights as backstepping above (step responses and flight metrics there); "
            "here what the rotors did.",
            "",
            *rotor_table(flights),
        ]
    if name == "motors":
        return [*rotor_table(flights), *flights_table(flights), ""]
    if all(not m.steps for m in flights):
        return [*tracking_table(flights), *flights_table(flights), ""]
    return [*flights_table(flights), ""]


def robustness_explanations(metrics: dict[str, FlightMetrics]) -> list[str]:
    """Our reading of the robustness numbers, each said only when the numbers show it."""
    lines = []
    fragile = [
        case
        for case in ("1-tick delay", "motor lag 30 ms")
        if (m := metrics.get(f"robust-mpc-{case}")) is not None and m.lost_at_s is not None
    ]
    if fragile:
        lines += [
            f"The MPC with the paper's tuning was lost under {' and '.join(fragile)}: with "
            "rho = 0.01 and no weight on roll, pitch or their rates it acts almost dead-beat "
            "on the attitude, and its prediction model has neither the delay nor the rotor "
            "lag, so it has no margin for them.",
            "",
        ]
    heavy = metrics.get("robust-backstepping-mass+20%")
    if heavy is not None and heavy.z_rms_m > 0.1:
        lines += [
            f"Backstepping's altitude RMS with a 20 % heavier vehicle is {heavy.z_rms_m:.2f} m: "
            "the law cancels the nominal mass and has no integral action.",
            "",
        ]
    return lines


def robustness_findings(metrics: dict[str, FlightMetrics]) -> list[str]:
    """One sentence per controller naming the cases in which it lost the vehicle."""
    lines = []
    for kind in ROBUSTNESS_CONTROLLERS:
        lost = [
            f"{case} (at {m.lost_at_s:.2f} s)"
            for case, _ in ROBUSTNESS_CASES
            if (m := metrics.get(f"robust-{kind}-{case}")) is not None and m.lost_at_s is not None
        ]
        flown = any(f"robust-{kind}-{case}" in metrics for case, _ in ROBUSTNESS_CASES)
        if flown:
            verdict = "lost the vehicle under " + ", ".join(lost) if lost else "never lost it"
            lines.append(f"- {CONTROLLER_LABELS[kind]} {verdict}.")
    return lines


__all__ = [
    "experiment_tables",
    "finite_or_none",
    "format_number",
    "markdown",
    "md_escape",
    "metrics_document",
    "robustness_explanations",
    "robustness_findings",
    "robustness_rows",
    "robustness_table",
    "rotor_table",
    "step_table",
    "tracking_table",
]
