"""The flight profile's robustness study: a few representative flights against the issue's
rules, and the study's coverage of every perturbation the issue names.

The whole study is ``offboard-sim experiment margins``; here a handful of its flights are
flown (in process, a second or so each) and judged by the study's own rules.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from offboard.config import Config
from sim.experiments import margin_targets as targets
from sim.experiments import margins as study
from sim.experiments.margins_report import markdown, metrics_document
from sim.experiments.margins_run import NAME, StudyResult
from sim.experiments.metrics import FlightMetrics
from sim.experiments.parallel import fly_many
from sim.experiments.runner import EXPERIMENTS, STUDIES, experiment_names

FLIGHT = Config()


def _case(name: str) -> study.Perturbation:
    return next(c for c in study.PERTURBATIONS if c.name == name)


def _variant(name: str, case: study.Perturbation) -> study.Variant:
    return next(v for v in study.variants(FLIGHT, case) if v.name == name)


def _fly(jobs: list[tuple[str, str, str]]) -> dict[str, FlightMetrics]:
    """Fly (reference, variant, case) triples in this process; metrics by key."""
    specs = [study.case_spec(r, _variant(v, _case(c)), _case(c)) for r, v, c in jobs]
    return {m.key: m for m, _ in fly_many(specs, processes=1, lost=study.is_lost_60)}


@pytest.fixture(scope="module")
def flown() -> dict[str, FlightMetrics]:
    """The representative flights: nominal, the combination example at the estimates' ends,
    the range ends of delay and lag with wrong estimates, and the mass error."""
    combo = study.COMBINATION_EXAMPLE
    return _fly(
        [
            ("step", "flight-1.0x", "nominal"),
            ("helix", "flight-1.0x", "nominal"),
            ("step", "flight-0.7x", combo),
            ("step", "flight-1.3x", combo),
            ("helix", "flight-0.7x", combo),
            ("helix", "flight-1.3x", combo),
            ("step", "flight-1.3x", "delay 60 ms"),
            ("step", "flight-0.7x", "lag 60 ms"),
            ("step", "flight-1.0x", "mass x1.5"),
            ("step", "backstepping", "mass x1.5"),
            ("step", "flight-1.0x", "inertia x0.6"),
            ("step", "flight-defaults", "start attitude"),
        ]
    )


def _get(flown: dict[str, FlightMetrics], reference: str, variant: str, case: str) -> targets.Cell:
    return targets.cell(flown[study.flight_key(reference, variant, case)])


def test_every_representative_flight_survives(flown: dict[str, FlightMetrics]) -> None:
    lost = [key for key, m in flown.items() if m.lost_at_s is not None]
    assert lost == []


def test_nominal_step_and_helix_meet_the_nominal_rules(flown: dict[str, FlightMetrics]) -> None:
    step = _get(flown, "step", "flight-1.0x", "nominal")
    helix = _get(flown, "helix", "flight-1.0x", "nominal")
    assert step.overshoot_pct <= targets.NOMINAL_OVERSHOOT_PCT
    assert step.peak_tilt_deg <= targets.NOMINAL_PEAK_TILT_DEG
    assert step.settling_s is not None
    assert step.settling_s <= targets.NOMINAL_SETTLING_S
    assert helix.rms_m <= targets.NOMINAL_HELIX_RMS_M


def test_combination_example_meets_its_rules_at_both_ends_of_the_estimates(
    flown: dict[str, FlightMetrics],
) -> None:
    combo = study.COMBINATION_EXAMPLE
    for variant in ("flight-0.7x", "flight-1.3x"):
        step = _get(flown, "step", variant, combo)
        helix = _get(flown, "helix", variant, combo)
        assert step.survived
        assert helix.survived
        assert step.settling_s is not None
        assert step.settling_s <= targets.COMBINATION_SETTLING_S
        assert step.overshoot_pct <= targets.COMBINATION_OVERSHOOT_PCT
        assert helix.rms_m <= targets.COMBINATION_HELIX_RMS_M


def test_mpc_steady_error_under_mass_error_is_a_tenth_of_backsteppings(
    flown: dict[str, FlightMetrics],
) -> None:
    ours = _get(flown, "step", "flight-1.0x", "mass x1.5").steady_error_m
    theirs = _get(flown, "step", "backstepping", "mass x1.5").steady_error_m
    assert ours <= targets.STEADY_ERROR_RATIO * theirs


def test_margins_reach_backsteppings_on_the_step() -> None:
    """The step flies 45 ms of delay and 100 ms of lag (backstepping's margins), estimates at
    the truth and 30 % off."""
    specs = [
        spec
        for spec in study.margin_flights(FLIGHT, grid_ms=(45, 100))
        if spec.key.split("|")[2] in ("flight-0.7x", "flight-1.3x")
        and (
            (spec.key.startswith("margin|delay|") and spec.key.endswith("|45"))
            or (spec.key.startswith("margin|lag|") and spec.key.endswith("|100"))
        )
    ]
    assert len(specs) == 4
    lost = [m.key for m, _ in fly_many(specs, 1, study.is_lost_60) if m.lost_at_s is not None]
    assert lost == []


def test_the_study_covers_every_perturbation_the_issue_names() -> None:
    names = {c.name for c in study.PERTURBATIONS}
    for what, cases in study.ISSUE_PERTURBATIONS.items():
        assert set(cases) <= names, what
    singles = study.SINGLE_PERTURBATIONS
    assert max(c.delay_s for c in singles) == pytest.approx(0.06)
    assert max(c.lag_s for c in singles) == pytest.approx(0.06)
    masses = [c.scales.mass for c in singles]
    inertias = [c.scales.inertia for c in singles]
    assert min(masses) == pytest.approx(0.7)
    assert max(masses) == pytest.approx(1.5)
    assert min(inertias) == pytest.approx(0.6)
    assert max(inertias) == pytest.approx(1.8)
    assert any(c.noise and not c.combination for c in study.PERTURBATIONS)
    assert max(math.hypot(*(c.wind_m_s or (0.0, 0.0, 0.0))) for c in singles) >= 8.0
    assert max(c.gust_std_m_s for c in singles) >= 2.0
    assert any(c.scales.motor_max_rpm and c.scales.motor_max_rpm[2] == 2700 for c in singles)
    assert any(c.attitude_deg == (-4.0, -4.0, 10.0) for c in singles)
    example = _case(study.COMBINATION_EXAMPLE)
    assert (example.delay_s, example.lag_s, example.noise, example.scales.mass) == (
        0.02,
        0.03,
        True,
        1.1,
    )


def test_every_case_is_flown_by_every_controller_on_both_references() -> None:
    specs = study.study_flights(FLIGHT)
    keys = {s.key for s in specs}
    assert len(keys) == len(specs)
    for case in study.PERTURBATIONS:
        names = {v.name for v in study.variants(FLIGHT, case)}
        assert {"flight-1.0x", "flight-defaults", "paper", "pid", "backstepping"} <= names
        if case.timed:
            assert {"flight-0.7x", "flight-1.3x"} <= names
        for reference in study.REFERENCES:
            for name in names:
                assert study.flight_key(reference, name, case.name) in keys
    assert all(s.duration_s == study.DURATION_S for s in specs)


def test_estimates_scale_with_the_truth_and_the_baselines_fly_uncompensated() -> None:
    case = _case("delay 20 + lag 30 + noise + mass x1.1")
    by_name = {v.name: v.config for v in study.variants(FLIGHT, case)}
    low = by_name["flight-0.7x"].mpc
    assert (low.actuator_delay_s, low.motor_time_constant_s) == pytest.approx((0.014, 0.021))
    assert by_name["flight-defaults"].mpc == FLIGHT.mpc
    assert by_name["paper"].mpc.input_weights == (0.01, 0.01, 0.01, 0.01)
    assert by_name["pid"].controller == "pid"
    assert by_name["backstepping"].controller == "backstepping"


def test_margins_is_a_study_outside_the_paper_experiments() -> None:
    assert NAME in STUDIES
    assert NAME not in EXPERIMENTS
    assert NAME not in experiment_names("paper")
    assert "robustness" in experiment_names("paper")


def test_report_and_strict_json_from_a_few_flights(
    flown: dict[str, FlightMetrics], tmp_path: Path
) -> None:
    checks = tuple(targets.target_checks(flown))
    names = [c.name for c in checks]
    assert "combination example: helix RMS" in names
    assert "steady-state error, mass x1.5" in names
    result = StudyResult(
        name=NAME,
        profile={"input_weights": FLIGHT.mpc.input_weights},
        metrics=flown,
        rows=tuple(targets.robustness_rows(flown)),
        margins=targets.margins(flown),
        steady=targets.steady_errors(flown),
        checks=checks,
        defaults=targets.defaults_check(flown),
        processes=1,
        files=(),
        wall_time_s=1.0,
    )
    text = json.dumps(metrics_document(result), allow_nan=False)
    assert json.loads(text)["experiment"] == NAME
    report = markdown(result, "")
    assert "| combination example: helix RMS" in report
    assert "## Robustness table: the helix" in report
