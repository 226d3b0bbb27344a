"""Section 5 reproduced: one test per claim of the paper, with numbers, plus the runner.

The whole ``paper`` experiment is flown once (module fixture, in-process, no figures) and
every test reads its metrics; figures and the CLI are exercised on the small ``helix``
experiment.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from offboard.config import Config, config_from_mapping, profile_config
from offboard_tools.sitl import SitlError, config_to_mapping, sitl_processes
from sim.config import emulator_config_from_mapping
from sim.experiments.backend import InProcessBackend, UnsupportedFlightError
from sim.experiments.claims import (
    ABOUT,
    ABOUT_PARTLY,
    DIFFERS,
    PARTLY,
    REPRODUCED,
    Check,
    Claim,
    about,
    flag,
    judge,
    ratio,
)
from sim.experiments.cli import main
from sim.experiments.flights import RecordBuilder, StepAxis
from sim.experiments.mavlink_backend import MavlinkBackend, config_mapping, loop_config
from sim.experiments.metrics import FlightMetrics, step_metrics
from sim.experiments.runner import ExperimentResult, UnknownExperimentError, run_experiment
from sim.experiments.scenarios import (
    ROBUSTNESS_CASES,
    horizon_flights,
    pid_flights,
    robustness_flights,
)

RPM_2700_RAD_S = 2700.0 * 2.0 * math.pi / 60.0


@pytest.fixture(scope="module")
def paper(tmp_path_factory: pytest.TempPathFactory) -> ExperimentResult:
    out = tmp_path_factory.mktemp("paper")
    return run_experiment("paper", out, progress=lambda _line: None, plots=False)


def _m(paper: ExperimentResult, key: str) -> FlightMetrics:
    return paper.metrics[key]


def _claim(paper: ExperimentResult, key: str) -> Claim:
    return next(c for c in paper.claims if c.key == key)


def _check(claim: Claim, quantity: str, partly: bool = False) -> Check:
    return next(c for c in (claim.partly_rule if partly else claim.rule) if c.quantity == quantity)


def _follows_its_rule(claim: Claim) -> bool:
    """The verdict the claim's checks give, recomputed here from their values and bounds."""
    if all(c.low <= c.value <= c.high for c in claim.rule):
        return claim.verdict == REPRODUCED
    if claim.partly_rule and all(c.low <= c.value <= c.high for c in claim.partly_rule):
        return claim.verdict == PARTLY
    return claim.verdict == DIFFERS


# --- 5.2: horizons ---------------------------------------------------------------------------


def test_n30_overshoots_more_than_n70_and_n70_is_close_to_n90(paper: ExperimentResult) -> None:
    ov = {n: _m(paper, f"mpc-x-step-N{n}-M5").step("x").overshoot_pct for n in (30, 70, 90)}
    assert ov[30] > 20.0
    assert ov[30] > 3.0 * ov[70]
    assert abs(ov[70] - ov[90]) < 3.0
    settle = {n: _m(paper, f"mpc-x-step-N{n}-M5").step("x").settling_time_s for n in (70, 90)}
    assert settle[70] is not None
    assert settle[90] is not None
    assert abs(settle[70] - settle[90]) < 1.0


def test_n20_is_stable_but_least_damped_unlike_the_paper(paper: ExperimentResult) -> None:
    n20, n30 = _m(paper, "mpc-x-step-N20-M5"), _m(paper, "mpc-x-step-N30-M5")
    assert n20.lost_at_s is None
    assert n20.step("x").overshoot_pct > n30.step("x").overshoot_pct
    lost = _check(_claim(paper, "5.2-N20"), "N=20 lost")
    assert lost.value == float(n20.lost_at_s is not None)
    assert (lost.low, lost.high) == (1.0, 1.0)  # the paper: unstable


# --- 5.3: constraints and helix --------------------------------------------------------------


def test_unconstrained_is_lost_near_40_s_constrained_stays_in_band(
    paper: ExperimentResult,
) -> None:
    unc, con = _m(paper, "mpc-5.3-unconstrained"), _m(paper, "mpc-5.3-constrained")
    assert unc.lost_at_s is not None
    assert 36.0 <= unc.lost_at_s <= 45.0
    assert con.lost_at_s is None
    assert con.band_violation_deg < 0.05
    assert max(con.peak_roll_deg, con.peak_pitch_deg) > 4.9  # it does use the band
    for axis in ("x", "y", "z"):
        final = con.step(axis, 40.0)
        assert final.settling_time_s is not None
        assert final.steady_state_error < 1e-3


def test_helix_is_tracked_to_well_under_a_millimetre_inside_the_band(
    paper: ExperimentResult,
) -> None:
    helix = _m(paper, "mpc-helix")
    assert helix.lost_at_s is None
    assert helix.tracking_rms_m < 1e-3
    assert helix.band_violation_deg < 0.05
    assert helix.status_counts == {"optimal": 1200}


# --- 5.4: PID ----------------------------------------------------------------------------------


def test_pid_lets_x_y_drift_while_the_mpc_holds_them(paper: ExperimentResult) -> None:
    pid, mpc = _m(paper, "pid-z-step"), _m(paper, "mpc-z-step")
    assert math.hypot(*pid.final_position_error_m[:2]) > 1.0
    assert math.hypot(*mpc.final_position_error_m[:2]) < 0.01
    assert abs(pid.final_position_error_m[2]) < 0.05  # but it does hold z


def test_mpc_rises_faster_than_pid_in_z_with_similar_overshoot(paper: ExperimentResult) -> None:
    mpc, pid = _m(paper, "mpc-z-step").step("z"), _m(paper, "pid-z-step").step("z")
    assert mpc.rise_time_s is not None
    assert pid.rise_time_s is not None
    assert mpc.rise_time_s < pid.rise_time_s
    assert abs(mpc.overshoot_pct - pid.overshoot_pct) < 5.0


# --- 5.5: backstepping and motors -------------------------------------------------------------


def test_backstepping_settles_faster_than_mpc(paper: ExperimentResult) -> None:
    bs, mpc = _m(paper, "backstepping-xyz-step"), _m(paper, "mpc-xyz-step")
    for axis in ("x", "y"):
        t_bs, t_mpc = bs.step(axis).settling_time_s, mpc.step(axis).settling_time_s
        assert t_bs is not None
        assert t_mpc is not None
        assert t_bs < t_mpc
    assert max(bs.peak_roll_deg, bs.peak_pitch_deg) > max(mpc.peak_roll_deg, mpc.peak_pitch_deg)


def test_motor_rate_peak_is_the_mpcs_in_the_first_second_the_bcs_after(
    paper: ExperimentResult,
) -> None:
    """The paper: BC stresses the motors more. Ours: the MPC's first second is near bang-bang
    (it rides the 5 deg band, relaxed QP ticks), so over the whole flight its rate peak and
    RMS are the larger; after that first second the BC's peak is the larger."""
    bs, mpc = _m(paper, "backstepping-xyz-step"), _m(paper, "mpc-xyz-step")
    assert mpc.motor_rate_peak_rad_s2 > bs.motor_rate_peak_rad_s2
    assert mpc.status_counts.get("relaxed", 0) > 0
    late = {}
    for key in ("backstepping-xyz-step", "mpc-xyz-step"):
        rec = paper.records[key]
        rate = np.abs(np.diff(rec.command_rad_s, axis=0)) / rec.spec.period_s
        late[key] = float(np.max(rate[rec.time_s[1:] >= 1.0]))
    assert late["backstepping-xyz-step"] > late["mpc-xyz-step"]


def test_the_motor_stress_verdict_follows_the_whole_flight_ratios(paper: ExperimentResult) -> None:
    """The paper: BC stresses the motors more. The rule: the BC's rate peak and RMS are both
    at least the MPC's (reproduced), one of them is (partly)."""
    bs, mpc = _m(paper, "backstepping-xyz-step"), _m(paper, "mpc-xyz-step")
    claim = _claim(paper, "5.5-motor-stress")
    peak = bs.motor_rate_peak_rad_s2 / mpc.motor_rate_peak_rad_s2
    rms = bs.motor_rate_rms_rad_s2 / mpc.motor_rate_rms_rad_s2
    assert _check(claim, "rate peak BC / MPC").value == pytest.approx(peak)
    assert _check(claim, "rate RMS BC / MPC").value == pytest.approx(rms)
    higher = (peak >= 1.0) + (rms >= 1.0)
    expected = {2: REPRODUCED, 1: PARTLY, 0: DIFFERS}[higher]
    assert claim.verdict == expected


def test_the_unconstrained_angles_verdict_is_about_60_deg(paper: ExperimentResult) -> None:
    rec = paper.records["mpc-5.3-unconstrained"]
    before = rec.outputs[rec.time_s < 36.0]
    tilt = float(np.degrees(np.max(np.abs(before[:, 3:5]))))
    claim = _claim(paper, "5.3-unconstrained-angles")
    (check,) = claim.rule
    assert check.value == pytest.approx(tilt)
    assert (check.low, check.high) == pytest.approx((60.0 * (1 - ABOUT), 60.0 * (1 + ABOUT)))
    (partly,) = claim.partly_rule
    assert (partly.low, partly.high) == pytest.approx(
        (60.0 * (1 - ABOUT_PARTLY), 60.0 * (1 + ABOUT_PARTLY))
    )
    if abs(tilt - 60.0) <= 6.0:
        assert claim.verdict == REPRODUCED
    elif abs(tilt - 60.0) <= 15.0:
        assert claim.verdict == PARTLY
    else:
        assert claim.verdict == DIFFERS


def test_every_verdict_follows_its_stated_checks(paper: ExperimentResult) -> None:
    for claim in paper.claims:
        assert claim.rule, claim.key
        assert _follows_its_rule(claim), claim.key
    out = paper.files[0].parent
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    for claim in doc["claims"]:
        rule = all(c["passed"] for c in claim["rule"])
        partly = bool(claim["partly_rule"]) and all(c["passed"] for c in claim["partly_rule"])
        assert claim["verdict"] == (REPRODUCED if rule else PARTLY if partly else DIFFERS)
    report = (out / "report.md").read_text(encoding="utf-8")
    for claim in paper.claims:  # the checks printed beside each verdict
        assert claim.rule_text().replace("|", "\\|") in report


def test_the_rule_helpers() -> None:
    inside, outside = Check("lost at", 38.6, 35.0, 45.0, "s"), Check("lost at", 50.0, 35.0, 45.0)
    assert inside.passed
    assert not outside.passed
    assert not Check("n", math.nan, low=0.0).passed
    assert inside.text() == "lost at 38.6 s, allowed 35 .. 45 s: pass"
    assert judge((inside,)) == REPRODUCED
    assert judge((outside,), (inside,)) == PARTLY
    assert judge((outside,)) == DIFFERS
    assert judge((outside,), (outside,)) == DIFFERS
    near = about("peak", 49.7, 60.0, 0.10)
    assert (near.low, near.high, near.passed) == (54.0, 66.0, False)
    assert ratio("a / b", 3.0, 2.0).value == 1.5
    assert ratio("a / b", 1.0, 0.0).value == math.inf
    yes = flag("lost", True)
    assert yes.passed
    assert not flag("lost", True, wanted=False).passed
    assert yes.text() == "lost: yes, needs yes: pass"


def test_the_helix_section_has_its_tracking_table(paper: ExperimentResult) -> None:
    report = (paper.files[0].parent / "report.md").read_text(encoding="utf-8")
    section = report.split("## helix:")[1].split("\n## ")[0]
    helix = _m(paper, "mpc-helix")
    assert "RMS 3-D error after 10 s (mm)" in section
    assert f"| MPC | {helix.tracking_rms_m * 1e3:.3f} | {helix.z_rms_m * 1e3:.3f} |" in section
    assert "| Flight | Axis |" not in section  # no empty step table


def test_the_motors_section_shows_the_rotors_not_the_backstepping_tables(
    paper: ExperimentResult,
) -> None:
    report = (paper.files[0].parent / "report.md").read_text(encoding="utf-8")
    sections = {s.split(":")[0]: s for s in report.split("\n## ")[1:]}
    motors, backstepping = sections["motors"], sections["backstepping"]
    assert "| Flight | Axis |" not in motors
    assert "Rotor max 1..4 (RPM)" in motors
    table_rows = [line for line in motors.splitlines() if line.startswith("| MPC")]
    assert table_rows
    assert not any(row in backstepping for row in table_rows)


def test_roll_and_pitch_are_reported_as_peak_and_rms(paper: ExperimentResult) -> None:
    mpc = _m(paper, "mpc-xyz-step")
    rec = paper.records["mpc-xyz-step"]
    roll = mpc.step("roll")
    assert roll.peak_error == pytest.approx(float(np.degrees(np.max(np.abs(rec.outputs[:, 3])))))
    rms = float(np.degrees(np.sqrt(np.mean(rec.outputs[:, 3] ** 2))))
    assert roll.rms_error == pytest.approx(rms)
    report = (paper.files[0].parent / "report.md").read_text(encoding="utf-8")
    section = report.split("## backstepping:")[1].split("\n## ")[0]
    row = next(line for line in section.splitlines() if line.startswith("| MPC | roll @ 0 s | "))
    assert f"| - | {roll.peak_error:.2f} / {roll.rms_error:.2f} |" in row


def test_motor_3_at_2700_rpm_mpc_converges_within_limit_backstepping_is_lost(
    paper: ExperimentResult,
) -> None:
    mpc = _m(paper, "mpc-xyz-step-m3-2700rpm")
    assert mpc.lost_at_s is None
    assert mpc.motor_max_rad_s[2] <= RPM_2700_RAD_S + 1e-6
    assert mpc.motor_max_rad_s[2] > 0.99 * RPM_2700_RAD_S  # the limit is active
    for axis in ("x", "y", "z"):
        step = mpc.step(axis)
        assert step.settling_time_s is not None
        assert step.steady_state_error < 1e-3
    bs = _m(paper, "backstepping-xyz-step-m3-2700rpm")
    assert bs.lost_at_s is not None  # what backstepping does: it flips within a second
    assert bs.lost_at_s < 2.0


# --- beyond the paper --------------------------------------------------------------------------


def test_robustness_table_covers_every_case_and_controller(paper: ExperimentResult) -> None:
    for case, _ in ROBUSTNESS_CASES:
        for kind in ("mpc", "pid", "backstepping"):
            assert f"robust-{kind}-{case}" in paper.metrics
    assert _m(paper, "robust-mpc-nominal").tracking_rms_m < 1e-3
    assert _m(paper, "robust-mpc-mass+20%").lost_at_s is None
    assert _m(paper, "robust-pid-nominal").z_rms_m < 0.05


# --- runner, outputs, metrics definitions ------------------------------------------------------


def test_paper_run_writes_metrics_and_report_with_every_claim(paper: ExperimentResult) -> None:
    out = paper.files[0].parent
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert set(doc["flights"]) == set(paper.metrics)
    flight = doc["flights"]["mpc-helix"]
    for key in (
        "steps",
        "peak_roll_deg",
        "band_violation_deg",
        "motor_rate_peak_rad_s2",
        "motor_rate_rms_rad_s2",
        "status_counts",
        "solve_time_p50_ms",
        "solve_time_p99_ms",
    ):
        assert key in flight
    assert len(doc["claims"]) == len(paper.claims) >= 15
    assert len(doc["robustness"]) == 3 * len(ROBUSTNESS_CASES)
    report = (out / "report.md").read_text(encoding="utf-8")
    for claim in paper.claims:
        assert claim.paper.replace("|", "\\|") in report
    assert sum(c.verdict == REPRODUCED for c in paper.claims) >= 10
    assert paper.wall_time_s < 120.0


def test_step_metrics_of_a_known_second_order_response() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    zeta, wn = 0.5, 2.0
    wd = wn * math.sqrt(1 - zeta**2)
    phase = math.acos(zeta)
    y = 1 - np.exp(-zeta * wn * t) * np.sin(wd * t + phase) / math.sqrt(1 - zeta**2)
    m = step_metrics(t, 10.0 * y, StepAxis(0, 0.0, 0.0, 10.0))
    assert m.overshoot_pct == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(0.75)), 0.01)
    assert m.settling_time_s == pytest.approx(3.9, abs=0.3)  # about 4 / (zeta wn)
    assert m.rise_time_s is not None
    assert 0.5 < m.rise_time_s < 1.0
    assert m.steady_state_error < 1e-6


def test_unknown_experiment_is_refused(tmp_path: Path) -> None:
    with pytest.raises(UnknownExperimentError, match="known:"):
        run_experiment("nope", tmp_path, progress=lambda _line: None)


def test_cli_runs_helix_and_draws_its_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["helix", "--out", str(tmp_path)])
    assert code == 0
    err = capsys.readouterr().err
    assert "mpc-helix" in err
    assert "report:" in err
    assert (tmp_path / "metrics.json").is_file()
    assert (tmp_path / "report.md").is_file()
    if importlib.util.find_spec("matplotlib") is not None:
        assert (tmp_path / "fig5_helix.png").stat().st_size > 10_000
    else:
        assert "matplotlib is not installed" in err


# --- the --mavlink backend: emulator and daemon processes over UDP ----------------------------


def test_loop_config_round_trips_through_the_yaml_loader(tmp_path: Path) -> None:
    spec = next(s for s in robustness_flights(Config()) if s.key.endswith("wind 3 m/s + gusts"))
    config, emulator, offset = loop_config(spec, tmp_path)
    assert config_from_mapping(config_mapping(config)) == config
    assert emulator_config_from_mapping(config_to_mapping(emulator)) == emulator
    assert offset.tolist() == [-2.0, 0.0, 10.0]  # the helix start moved to the emulator's hover
    assert emulator.wind_ned_m_s == (3.0, -0.0, -0.0)


def test_mavlink_backend_flies_the_same_flight_as_in_process() -> None:
    spec = dataclasses.replace(horizon_flights(profile_config("paper"))[3], duration_s=4.0)
    local = InProcessBackend().fly(spec)
    remote = MavlinkBackend(timeout_s=60.0).fly(spec)
    assert remote.backend == "mavlink"
    assert len(remote.time_s) == len(local.time_s) == 80
    np.testing.assert_allclose(remote.time_s, local.time_s, atol=1e-9)
    # MAVLink carries float32 states; the CSV logs round to 6 significant digits.
    assert float(np.max(np.abs(remote.state - local.state))) < 1e-3
    assert set(remote.status) == {"optimal"}


def test_mavlink_backend_flies_a_tilted_start_like_in_process() -> None:
    # The paper's -4/-4/10 deg start (section 5.4) reaches the emulator as its initial
    # attitude; the first state the daemon sees is that attitude.
    spec = dataclasses.replace(pid_flights(Config())[0], duration_s=2.0)
    assert abs(spec.initial_state[6]) > 0.05  # really tilted
    local = InProcessBackend().fly(spec)
    remote = MavlinkBackend(timeout_s=60.0).fly(spec)
    np.testing.assert_allclose(remote.state[0], local.state[0], atol=1e-5)
    assert float(np.max(np.abs(remote.state - local.state))) < 1e-3


def test_mavlink_backend_refuses_a_moving_start() -> None:
    spec = pid_flights(Config())[0]
    moving = np.array(spec.initial_state, dtype=float)
    moving[1] = 1.0  # 1 m/s forward
    spec = dataclasses.replace(spec, initial_state=tuple(moving))
    with pytest.raises(UnsupportedFlightError, match="at rest"):
        MavlinkBackend().fly(spec)


def test_sitl_processes_reports_an_emulator_that_does_not_start(tmp_path: Path) -> None:
    missing = tmp_path / "missing.yaml"
    with (
        pytest.raises(SitlError, match="the emulator exited"),
        sitl_processes(missing, tmp_path, duration_s=1.0, max_wall_s=5.0),
    ):
        pass
    assert (tmp_path / "emulator.err").read_text(encoding="utf-8")  # its complaint is kept


def test_record_builder_keeps_one_row_per_tick() -> None:
    spec = horizon_flights(Config())[0]
    builder = RecordBuilder(spec, "test")
    for k in range(3):
        builder.add(
            0.05 * k, np.zeros(12), np.zeros(6), np.ones(4), np.ones(4), "optimal", 0.0, 0.0
        )
    record = builder.record(None, np.full(4, 900.0), wall_time_s=1.5)
    assert record.state.shape == (3, 12)
    assert record.command_rad_s.shape == (3, 4)
    assert record.status == ("optimal",) * 3
    assert record.backend == "test"
    assert record.wall_time_s == 1.5
    assert record.lost_at_s is None


# --- the README quotes this run ------------------------------------------------------------------


README = Path(__file__).resolve().parents[1] / "README.md"


def _readme_row(start: str) -> str:
    text = README.read_text(encoding="utf-8")
    return next(line for line in text.splitlines() if line.startswith(start))


def test_the_readmes_paper_figures_are_this_runs(paper: ExperimentResult) -> None:
    n70, n30 = _m(paper, "mpc-x-step-N70-M5"), _m(paper, "mpc-x-step-N30-M5")
    row = _readme_row("| 10 m x step, paper profile, N = 70 / N = 30 |")
    x70, x30 = n70.step("x"), n30.step("x")
    assert f"overshoot {x70.overshoot_pct:.1f} % / {x30.overshoot_pct:.1f} %" in row
    assert f"2 % settling {x70.settling_time_s:.1f} s" in row
    assert f"roll/pitch ≤ {n70.peak_tilt_deg:.2f}°" in row
    unc, con = _m(paper, "mpc-5.3-unconstrained"), _m(paper, "mpc-5.3-constrained")
    row = _readme_row("| section 5.3 schedule, paper profile |")
    assert unc.lost_at_s is not None
    assert f"unconstrained lost at {unc.lost_at_s:.1f} s (peaks {unc.peak_tilt_deg:.0f}°)" in row
    assert f"constrained peak {con.peak_tilt_deg:.2f}°" in row


def test_the_readmes_claim_count_is_this_runs(paper: ExperimentResult) -> None:
    verdicts = [c.verdict for c in paper.claims]
    sentence = (
        f"Of {len(verdicts)} claims, {verdicts.count(REPRODUCED)} reproduce, "
        f"{verdicts.count(PARTLY)} partly and {verdicts.count(DIFFERS)} differ"
    )
    assert sentence in " ".join(README.read_text(encoding="utf-8").split())
