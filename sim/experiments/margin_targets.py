"""The robustness study's numbers and the issue's targets judged from them.

From the metrics of the flights of :mod:`sim.experiments.margins`:

* :func:`robustness_rows`: per case, for the flight profile (the worst of its estimates at
  0.7, 1.0 and 1.3 x the truth, and its fixed defaults), the paper profile, PID and
  backstepping: survival, RMS after 10 s, 2 % settling, overshoot and peak tilt, on the step
  and on the helix;
* :func:`margins`: the largest delay and lag each controller survives on the step;
* :func:`steady_errors`: the steady-state position error under a mass error;
* :func:`target_checks`: each target of the issue with its rule, our number and pass/fail.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from sim.experiments.margins import (
    BASELINES,
    COMBINATION_EXAMPLE,
    COMBINATIONS,
    DEFAULTS,
    ESTIMATE_FACTORS,
    MARGIN_AXES,
    MARGIN_GRID_MS,
    PERTURBATIONS,
    REFERENCES,
    SINGLE_PERTURBATIONS,
    estimate_name,
    flight_key,
    margin_key,
)
from sim.experiments.metrics import FlightMetrics

FLIGHT_ESTIMATED = "flight-0.7..1.3x"
"""Column of the flight profile with its estimates within +-30 % of the truth (worst case)."""
COLUMNS = (FLIGHT_ESTIMATED, DEFAULTS, *BASELINES)
"""The robustness table's controller columns."""
COLUMN_LABELS = {
    FLIGHT_ESTIMATED: "Flight (est. 0.7-1.3x)",
    DEFAULTS: "Flight (fixed defaults)",
    "paper": "Paper MPC",
    "pid": "PID",
    "backstepping": "Backstepping",
}
ESTIMATED = tuple(estimate_name(k) for k in ESTIMATE_FACTORS)

NOMINAL_OVERSHOOT_PCT = 8.0
NOMINAL_SETTLING_S = 9.0
NOMINAL_PEAK_TILT_DEG = 5.5
NOMINAL_HELIX_RMS_M = 0.005
COMBINATION_HELIX_RMS_M = 0.05
COMBINATION_SETTLING_S = 12.0
COMBINATION_OVERSHOOT_PCT = 15.0
BACKSTEPPING_DELAY_MARGIN_MS = 45.0
"""The issue's measured backstepping margins (the floor of the target), ms."""
BACKSTEPPING_LAG_MARGIN_MS = 100.0
STEADY_ERROR_RATIO = 0.1
"""The MPC's steady-state error under mass error must be <= this x backstepping's."""
MASS_CASES = ("mass x0.7", "mass x1.5")


@dataclass(frozen=True)
class Cell:
    """One controller flying one case on one reference (worst case if aggregated).

    Attributes:
        survived: the flight (every flight aggregated) survived its 40 s.
        rms_m: 3-D position RMS error over t >= 10 s, m.
        settling_s: 2 % settling time of the x step, s (None: never settled, or not a step).
        overshoot_pct: overshoot of the x step, % (0 for the helix).
        peak_tilt_deg: largest |roll| or |pitch|, deg.
        steady_error_m: mean 3-D position error over the last second, m.
        flights: how many flights the cell aggregates.
    """

    survived: bool
    rms_m: float
    settling_s: float | None
    overshoot_pct: float
    peak_tilt_deg: float
    steady_error_m: float
    flights: int = 1


def cell(m: FlightMetrics) -> Cell:
    """The cell of one flight."""
    step = m.steps[0] if m.steps else None
    return Cell(
        survived=m.lost_at_s is None,
        rms_m=m.tracking_rms_m,
        settling_s=step.settling_time_s if step else None,
        overshoot_pct=step.overshoot_pct if step else 0.0,
        peak_tilt_deg=m.peak_tilt_deg,
        steady_error_m=m.steady_position_error_m,
    )


def worst(cells: Sequence[Cell]) -> Cell:
    """The worst of several flights: any loss, the largest errors, the slowest settling."""
    settling = [c.settling_s for c in cells]
    slowest = None if None in settling else max(s for s in settling if s is not None)
    return Cell(
        survived=all(c.survived for c in cells),
        rms_m=max(c.rms_m for c in cells),
        settling_s=slowest,
        overshoot_pct=max(c.overshoot_pct for c in cells),
        peak_tilt_deg=max(c.peak_tilt_deg for c in cells),
        steady_error_m=max(c.steady_error_m for c in cells),
        flights=sum(c.flights for c in cells),
    )


Metrics = Mapping[str, FlightMetrics]


def column_cell(metrics: Metrics, reference: str, column: str, case: str) -> Cell | None:
    """The cell of ``column`` (a :data:`COLUMNS` name) for ``case`` on ``reference``."""
    names = ESTIMATED if column == FLIGHT_ESTIMATED else (column,)
    cells = [cell(m) for n in names if (m := metrics.get(flight_key(reference, n, case)))]
    return worst(cells) if cells else None


@dataclass(frozen=True)
class Row:
    """One case of the robustness table.

    Attributes:
        case: the perturbation's name.
        description: what it is.
        combination: several perturbations at once.
        cells: by reference (``step``, ``helix``), then by column.
    """

    case: str
    description: str
    combination: bool
    cells: dict[str, dict[str, Cell]]


def robustness_rows(metrics: Metrics) -> list[Row]:
    """One row per case flown (every column that was flown)."""
    rows = []
    for case in PERTURBATIONS:
        cells = {
            reference: {
                column: c
                for column in COLUMNS
                if (c := column_cell(metrics, reference, column, case.name)) is not None
            }
            for reference in REFERENCES
        }
        if any(cells.values()):
            rows.append(Row(case.name, case.description, case.combination, cells))
    return rows


@dataclass(frozen=True)
class Margin:
    """How far one controller flies the step as one delay or lag grows.

    Attributes:
        survived_ms: largest grid value up to which every grid value survived, ms (None:
            not even the first).
        first_lost_ms: smallest grid value lost, ms (None: none lost up to the grid's end).
        grid_end_ms: the grid's last value, ms.
    """

    survived_ms: float | None
    first_lost_ms: float | None
    grid_end_ms: float


def _margin(metrics: Metrics, axis: str, names: Sequence[str]) -> Margin | None:
    survived: float | None = None
    flown = False
    for value in MARGIN_GRID_MS:
        found = [m for n in names if (m := metrics.get(margin_key(axis, n, value)))]
        if not found:
            continue
        flown = True
        if not all(m.lost_at_s is None for m in found):
            return Margin(survived, float(value), float(MARGIN_GRID_MS[-1]))
        survived = float(value)
    return Margin(survived, None, float(MARGIN_GRID_MS[-1])) if flown else None


def margins(metrics: Metrics) -> dict[str, dict[str, Margin]]:
    """Per column then per axis (``delay``, ``lag``) the margin on the step (flown ones)."""
    out: dict[str, dict[str, Margin]] = {}
    for column in (*ESTIMATED, FLIGHT_ESTIMATED, DEFAULTS, *BASELINES):
        names = ESTIMATED if column == FLIGHT_ESTIMATED else (column,)
        found = {a: m for a in MARGIN_AXES if (m := _margin(metrics, a, names)) is not None}
        if found:
            out[column] = found
    return out


def steady_errors(metrics: Metrics) -> dict[str, dict[str, float]]:
    """Per column, the steady-state position error (m) of the step under each mass case."""
    out: dict[str, dict[str, float]] = {}
    for column in COLUMNS:
        for case in MASS_CASES:
            c = column_cell(metrics, "step", column, case)
            if c is not None:
                out.setdefault(column, {})[case] = c.steady_error_m
    return out


@dataclass(frozen=True)
class TargetCheck:
    """One target of the issue judged from the numbers.

    Attributes:
        name: short name.
        rule: the target, in words with its bound.
        measured: our number(s).
        passed: whether the numbers meet the rule.
        safety: a survival target (picked first when targets conflict).
    """

    name: str
    rule: str
    measured: str
    passed: bool
    safety: bool = False


def _losses(metrics: Metrics, cases: Sequence[str], names: Sequence[str]) -> tuple[int, list[str]]:
    keys = [flight_key(r, n, c) for c in cases for n in names for r in REFERENCES]
    flown = [metrics[k] for k in keys if k in metrics]
    return len(flown), [m.key for m in flown if m.lost_at_s is not None]


def _survival_check(
    name: str, rule: str, metrics: Metrics, cases: Sequence[str], names: Sequence[str]
) -> TargetCheck:
    flown, lost = _losses(metrics, cases, names)
    shown = ", ".join(lost[:6]) + (", ..." if len(lost) > 6 else "")
    measured = f"{flown - len(lost)}/{flown} flights survived" + (
        f"; lost: {shown}" if lost else ""
    )
    return TargetCheck(name, rule, measured, flown > 0 and not lost, safety=True)


def _fmt(value: float | None, unit: str, digits: int = 2) -> str:
    return "never" if value is None else f"{value:.{digits}f} {unit}"


def _at_most(value: float | None, bound: float) -> bool:
    return value is not None and math.isfinite(value) and value <= bound


def target_checks(metrics: Metrics) -> list[TargetCheck]:
    """The issue's targets for the flight profile, each with pass/fail from the numbers.

    A target whose flights were not flown is left out.
    """
    checks = []
    singles = [c.name for c in SINGLE_PERTURBATIONS]
    combos = [c.name for c in COMBINATIONS]
    checks.append(_survival_check(
        "single perturbations survive",
        "every single perturbation, step and helix, estimates 0.7/1.0/1.3 x the truth",
        metrics, singles, ESTIMATED,
    ))  # fmt: skip
    checks.append(_survival_check(
        "combinations survive",
        "every combination, step and helix, estimates 0.7/1.0/1.3 x the truth",
        metrics, combos, ESTIMATED,
    ))  # fmt: skip
    step = column_cell(metrics, "step", FLIGHT_ESTIMATED, COMBINATION_EXAMPLE)
    helix = column_cell(metrics, "helix", FLIGHT_ESTIMATED, COMBINATION_EXAMPLE)
    if step is not None and helix is not None:
        checks += [
            TargetCheck(
                "combination example: helix RMS",
                f"{COMBINATION_EXAMPLE}: helix RMS <= {COMBINATION_HELIX_RMS_M * 100:g} cm "
                "(worst of the estimates)",
                _fmt(helix.rms_m * 100, "cm"),
                helix.survived and _at_most(helix.rms_m, COMBINATION_HELIX_RMS_M),
            ),
            TargetCheck(
                "combination example: step settling",
                f"{COMBINATION_EXAMPLE}: 2 % settling <= {COMBINATION_SETTLING_S:g} s",
                _fmt(step.settling_s, "s"),
                step.survived and _at_most(step.settling_s, COMBINATION_SETTLING_S),
            ),
            TargetCheck(
                "combination example: step overshoot",
                f"{COMBINATION_EXAMPLE}: overshoot <= {COMBINATION_OVERSHOOT_PCT:g} %",
                _fmt(step.overshoot_pct, "%", 1),
                step.survived and _at_most(step.overshoot_pct, COMBINATION_OVERSHOOT_PCT),
            ),
        ]
    nominal_step = column_cell(metrics, "step", estimate_name(1.0), "nominal")
    nominal_helix = column_cell(metrics, "helix", estimate_name(1.0), "nominal")
    if nominal_step is not None and nominal_helix is not None:
        checks += [
            TargetCheck(
                "nominal overshoot",
                f"nominal step overshoot <= {NOMINAL_OVERSHOOT_PCT:g} %",
                _fmt(nominal_step.overshoot_pct, "%", 1),
                _at_most(nominal_step.overshoot_pct, NOMINAL_OVERSHOOT_PCT),
            ),
            TargetCheck(
                "nominal settling",
                f"nominal step 2 % settling <= {NOMINAL_SETTLING_S:g} s",
                _fmt(nominal_step.settling_s, "s"),
                _at_most(nominal_step.settling_s, NOMINAL_SETTLING_S),
            ),
            TargetCheck(
                "nominal peak tilt",
                f"nominal step peak tilt <= {NOMINAL_PEAK_TILT_DEG:g} deg",
                _fmt(nominal_step.peak_tilt_deg, "deg"),
                _at_most(nominal_step.peak_tilt_deg, NOMINAL_PEAK_TILT_DEG),
            ),
            TargetCheck(
                "nominal helix RMS",
                f"nominal helix RMS <= {NOMINAL_HELIX_RMS_M * 1000:g} mm",
                _fmt(nominal_helix.rms_m * 1000, "mm"),
                _at_most(nominal_helix.rms_m, NOMINAL_HELIX_RMS_M),
            ),
        ]
    found = margins(metrics)
    flight, backstepping = found.get(FLIGHT_ESTIMATED), found.get("backstepping")
    if flight is not None and backstepping is not None:
        for axis, floor in (
            ("delay", BACKSTEPPING_DELAY_MARGIN_MS),
            ("lag", BACKSTEPPING_LAG_MARGIN_MS),
        ):
            ours, theirs = flight.get(axis), backstepping.get(axis)
            if ours is None or theirs is None:
                continue
            bound = max(floor, theirs.survived_ms or 0.0)
            checks.append(TargetCheck(
                f"{axis} margin",
                f"step survives every {axis} up to >= backstepping's ({floor:g} ms in the "
                f"issue, {_fmt(theirs.survived_ms, 'ms', 0)} here), estimates 0.7-1.3 x",
                _fmt(ours.survived_ms, "ms", 0),
                ours.survived_ms is not None and ours.survived_ms >= bound,
                safety=True,
            ))  # fmt: skip
    errors = steady_errors(metrics)
    mpc, bc = errors.get(FLIGHT_ESTIMATED, {}), errors.get("backstepping", {})
    for case in MASS_CASES:
        if case in mpc and case in bc:
            checks.append(TargetCheck(
                f"steady-state error, {case}",
                f"step steady-state position error <= {STEADY_ERROR_RATIO:g} x backstepping's",
                f"{mpc[case]:.4f} m against {bc[case]:.3f} m",
                mpc[case] <= STEADY_ERROR_RATIO * bc[case],
            ))  # fmt: skip
    return checks


def defaults_check(metrics: Metrics) -> TargetCheck:
    """How the profile's fixed estimates fare on every case (reported, not an issue target)."""
    return _survival_check(
        "fixed defaults survive",
        "every case with the profile's fixed delay and lag estimates (no identification)",
        metrics,
        [c.name for c in PERTURBATIONS],
        (DEFAULTS,),
    )


def to_json(value: Any) -> Any:
    """Rows, margins and checks as JSON-ready trees (dataclasses become dicts)."""
    if isinstance(value, list):
        return [to_json(v) for v in value]
    if isinstance(value, dict):
        return {k: to_json(v) for k, v in value.items()}
    if hasattr(value, "__dataclass_fields__"):
        return asdict(value)
    return value


__all__ = [
    "COLUMNS",
    "COLUMN_LABELS",
    "FLIGHT_ESTIMATED",
    "Cell",
    "Margin",
    "Row",
    "TargetCheck",
    "cell",
    "column_cell",
    "defaults_check",
    "margins",
    "robustness_rows",
    "steady_errors",
    "target_checks",
    "to_json",
    "worst",
]
