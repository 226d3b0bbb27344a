"""Each claim of the paper's section 5, set beside our measured number.

A claim function reads the metrics (and, where it needs a time window, the records) of the
flights its experiment flew and returns :class:`Claim` values. Each claim states its rule as
:class:`Check` values, a measured quantity and the bounds the claim allows it (the paper's
number with a stated tolerance, or the direction of a comparison); the verdict follows from
them alone: ``reproduced`` when every check of :attr:`Claim.rule` passes, ``partly`` when
every check of :attr:`Claim.partly_rule` does (if it has one), else ``differs``. The report
prints the checks beside the verdict. Nothing here is a stored result.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sim.experiments.flights import FlightRecord
from sim.experiments.metrics import FlightMetrics
from sim.experiments.scenarios import HORIZONS_M

REPRODUCED = "reproduced"
PARTLY = "partly"
DIFFERS = "differs"
BAND_TOLERANCE_DEG = 0.05
"""A measured angle this far beyond the 5 deg band still counts as inside (inter-sample)."""
ABOUT = 0.10
"""The tolerance of "about" a number of the paper for ``reproduced``: +-10 %."""
ABOUT_PARTLY = 0.25
"""... and for ``partly``: +-25 %."""
SIMILAR_OVERSHOOT_PCT = 5.0
""""Almost the same overshoot": within this many percentage points."""


@dataclass(frozen=True)
class Check:
    """One measured quantity and the closed interval a claim allows it.

    Attributes:
        quantity: what is measured (``lost at``); a yes/no quantity (:func:`flag`) is 1 for
            yes, 0 for no.
        value: the measured value (NaN: not measurable, never passes).
        low: smallest value allowed (-inf: no bound).
        high: largest value allowed (+inf: no bound).
        unit: the unit of ``value`` and the bounds (``s``; empty: a ratio or a count).
        is_flag: ``value`` is yes (1) / no (0).
    """

    quantity: str
    value: float
    low: float = -math.inf
    high: float = math.inf
    unit: str = ""
    is_flag: bool = False

    @property
    def passed(self) -> bool:
        """Whether ``low <= value <= high``."""
        return self.low <= self.value <= self.high

    def text(self) -> str:
        """The check as the report prints it: ``lost at 38.6 s, allowed 35 .. 45 s: pass``."""
        mark = "pass" if self.passed else "FAIL"
        if self.is_flag:
            wanted = "yes" if self.low >= 1.0 else "no"
            return (
                f"{self.quantity}: {'yes' if self.value >= 1.0 else 'no'}, needs {wanted}: {mark}"
            )
        unit = f" {self.unit}" if self.unit else ""
        if math.isinf(self.high):
            bounds = f">= {_number(self.low)}{unit}"
        elif math.isinf(self.low):
            bounds = f"<= {_number(self.high)}{unit}"
        else:
            bounds = f"{_number(self.low)} .. {_number(self.high)}{unit}"
        return f"{self.quantity} {_number(self.value)}{unit}, allowed {bounds}: {mark}"


def _number(value: float) -> str:
    """A measured value or bound, short: 41, 0.55, 2700, 2.9e-05, n/a, inf."""
    if math.isnan(value):
        return "n/a"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value == 0.0 or 0.01 <= abs(value) < 1000.0:
        return f"{value:.3g}"
    if abs(value) >= 1000.0 and abs(value) < 1e6:
        return f"{value:.0f}"
    return f"{value:.2g}"


def flag(quantity: str, value: bool, wanted: bool = True) -> Check:
    """A yes/no check: ``value`` must be ``wanted``."""
    return Check(quantity, float(value), float(wanted), float(wanted), is_flag=True)


def about(quantity: str, value: float, paper: float, tolerance: float, unit: str = "") -> Check:
    """``value`` within ``tolerance`` (a fraction) of the paper's ``paper``."""
    spread = abs(paper) * tolerance
    return Check(quantity, value, paper - spread, paper + spread, unit)


def ratio(quantity: str, numerator: float, denominator: float, low: float = 1.0) -> Check:
    """``numerator / denominator >= low`` (inf when only the denominator is 0)."""
    if denominator == 0.0:
        value = math.inf if numerator > 0.0 else math.nan
    else:
        value = numerator / denominator
    return Check(quantity, value, low=low)


def judge(rule: tuple[Check, ...], partly_rule: tuple[Check, ...] = ()) -> str:
    """The verdict the checks give: every ``rule`` check passes: reproduced; else every
    ``partly_rule`` check (if any): partly; else differs."""
    if all(c.passed for c in rule):
        return REPRODUCED
    if partly_rule and all(c.passed for c in partly_rule):
        return PARTLY
    return DIFFERS


@dataclass(frozen=True)
class Claim:
    """One claim of the paper, what we measured, and the rule that judges it.

    Attributes:
        key: short identifier (``5.2-N20`` ...).
        section: where the paper says it (section / figure).
        paper: the paper's claim, in its words or close to them.
        paper_value: the paper's number or qualitative value.
        ours: our measured number(s).
        rule: the checks that must all pass for ``reproduced``.
        partly_rule: the checks that must all pass for ``partly`` (empty: no partly).
        note: why we differ, or what the number means.
    """

    key: str
    section: str
    paper: str
    paper_value: str
    ours: str
    rule: tuple[Check, ...]
    partly_rule: tuple[Check, ...] = ()
    note: str = ""

    @property
    def verdict(self) -> str:
        """``reproduced``, ``partly`` or ``differs``, from the checks alone (:func:`judge`)."""
        return judge(self.rule, self.partly_rule)

    def rule_text(self) -> str:
        """The checks as the report prints them, ``partly`` ones after a ``partly if``."""
        text = "; ".join(c.text() for c in self.rule)
        if self.partly_rule:
            text += "; partly if " + "; ".join(c.text() for c in self.partly_rule)
        return text

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (with the verdict and the checks' outcomes)."""
        doc = asdict(self)
        doc["verdict"] = self.verdict
        for name in ("rule", "partly_rule"):
            for check, c in zip(doc[name], getattr(self, name), strict=True):
                check["passed"] = c.passed
        return doc


Metrics = Mapping[str, FlightMetrics]
Records = Mapping[str, FlightRecord]
ClaimFunction = Callable[[Metrics, Records], list[Claim]]


def _fmt(value: float | None, unit: str = "", digits: int = 2) -> str:
    if value is None:
        return "never"
    return f"{value:.{digits}f}{unit}"


def _settle(m: FlightMetrics, output: str, at_s: float = 0.0) -> float:
    """Settling time, +inf when the output never settles (so comparisons stay honest)."""
    value = m.step(output, at_s).settling_time_s
    return math.inf if value is None or m.lost_at_s is not None else value


def _lost_at(m: FlightMetrics) -> float:
    """When the flight was lost, s (+inf: never)."""
    return math.inf if m.lost_at_s is None else m.lost_at_s


def horizon_claims(metrics: Metrics, records: Records) -> list[Claim]:
    """Section 5.2: the N sweep at M = 5 and the M sweep at N = 70."""
    claims: list[Claim] = []
    get = {k: metrics.get(f"mpc-x-step-N{k[0]}-M{k[1]}") for k in [(20, 5), (30, 5), (70, 5)]}
    n20, n30, n70 = get[(20, 5)], get[(30, 5)], get[(70, 5)]
    n90 = metrics.get("mpc-x-step-N90-M5")
    if n20 is not None:
        x = n20.step("x")
        unstable = n20.lost_at_s is not None
        claims.append(
            Claim(
                "5.2-N20",
                "5.2",
                "Setting N = 20 (or smaller) rendered the control loop unstable.",
                "unstable",
                f"{'lost at ' + _fmt(n20.lost_at_s, ' s') if unstable else 'stable'}; "
                f"overshoot {_fmt(x.overshoot_pct, ' %', 1)}, "
                f"settling {_fmt(x.settling_time_s, ' s', 1)}",
                rule=(flag("N=20 lost", unstable),),
                note=""
                if unstable
                else "With the model derived from the dynamics (B differs from "
                "the printed one; README, 'Configuration') N = 20 is poorly damped but stable.",
            )
        )
    if n30 is not None and n70 is not None:
        ov30, ov70 = n30.step("x").overshoot_pct, n70.step("x").overshoot_pct
        claims.append(
            Claim(
                "5.2-N30",
                "5.2, Fig. 3a",
                "A small prediction horizon (N = 30) gives a closed-loop response with low "
                "damping.",
                "low damping at N = 30 (Fig. 3a)",
                f"overshoot N=30 {ov30:.1f} % vs N=70 {ov70:.1f} %",
                rule=(
                    Check("overshoot N=30", ov30, low=10.0, unit="%"),
                    ratio("overshoot N=30 / N=70", ov30, ov70, low=2.0),
                ),
            )
        )
    if n70 is not None and n90 is not None:
        a, b = n70.step("x"), n90.step("x")
        d_ov = abs(a.overshoot_pct - b.overshoot_pct)
        d_ts = abs(_settle(n70, "x") - _settle(n90, "x"))
        claims.append(
            Claim(
                "5.2-N70-N90",
                "5.2, Fig. 3a",
                "The differences between N = 70 and N = 90 are minor.",
                "minor differences",
                f"overshoot {a.overshoot_pct:.1f} % vs {b.overshoot_pct:.1f} %, settling "
                f"{_fmt(a.settling_time_s, ' s', 1)} vs {_fmt(b.settling_time_s, ' s', 1)}",
                rule=(
                    Check(
                        "|overshoot difference|", d_ov, high=SIMILAR_OVERSHOOT_PCT, unit="% points"
                    ),
                    Check("|settling difference|", d_ts, high=1.5, unit="s"),
                ),
            )
        )
    m_runs = {m: metrics.get(f"mpc-x-step-N70-M{m}") for m in HORIZONS_M}
    if all(v is not None for v in m_runs.values()) and 5 in m_runs:
        scores = {
            m: (_settle(v, "x"), v.step("x").overshoot_pct)
            for m, v in m_runs.items()
            if v is not None
        }
        best = min(scores, key=lambda m: scores[m])
        others = min(scores[m][0] for m in scores if m != 5)
        ours = ", ".join(
            f"M={m}: settling {_fmt(s, ' s', 1)}, overshoot {o:.1f} %"
            for m, (s, o) in scores.items()
        )
        settling_ratio = scores[5][0] / others if others > 0 else math.inf
        claims.append(
            Claim(
                "5.2-M",
                "5.2, Fig. 3b",
                "With N = 70, the best result is obtained with M = 5 (of 3, 5, 10).",
                "M = 5 best",
                f"{ours}; best (shortest settling): M={best}",
                rule=(Check("settling M=5 / best other M", settling_ratio, high=1.0),),
                partly_rule=(
                    Check("settling M=5 / best other M", settling_ratio, high=1.0 + ABOUT),
                ),
                note=""
                if best == 5
                else "The paper judges 'best' from the plot; we rank by 2 % "
                "settling time, then overshoot.",
            )
        )
    return claims


def _peak_tilt_before(record: FlightRecord, until_s: float) -> float:
    sel = record.time_s < until_s
    y = record.outputs[sel]
    return float(np.degrees(np.max(np.abs(y[:, 3:5])))) if len(y) else 0.0


UNCONSTRAINED_LOSS_S = (35.0, 45.0)
""""Unstable at about t = 40 s": lost within this window, s (the preview sees the change
N Ts = 3.5 s early)."""
PAPER_UNCONSTRAINED_TILT_DEG = 60.0


def constraint_claims(metrics: Metrics, records: Records) -> list[Claim]:
    """Section 5.3: with and without the +-5 deg roll and pitch bands."""
    con = metrics.get("mpc-5.3-constrained")
    unc = metrics.get("mpc-5.3-unconstrained")
    claims: list[Claim] = []
    if unc is not None:
        lost = unc.lost_at_s
        recovered = all(unc.step(a, 40.0).settling_time_s is not None for a in ("x", "y", "z"))
        ours = (
            f"lost at {_fmt(lost, ' s', 1)}"
            if lost is not None
            else f"not lost (peak tilt {max(unc.peak_roll_deg, unc.peak_pitch_deg):.1f} deg), "
            + ("recovered" if recovered else "never settles after 40 s")
        )
        claims.append(
            Claim(
                "5.3-unconstrained",
                "5.3, Fig. 4",
                "Without output constraints the loop is stable for the first 40 s, then the "
                "simultaneous change of all three references at t = 40 s makes it unstable.",
                "unstable at about t = 40 s",
                ours,
                rule=(Check("lost at", _lost_at(unc), *UNCONSTRAINED_LOSS_S, unit="s"),),
                partly_rule=(
                    flag("lost or never settles after 40 s", lost is not None or not recovered),
                ),
                note="The preview sees the 40 s change N Ts = 3.5 s early, so the manoeuvre "
                "(and the loss) starts before 40 s.",
            )
        )
        rec = records.get("mpc-5.3-unconstrained")
        if rec is not None:
            tilt = _peak_tilt_before(rec, 36.0)
            quantity = "peak |roll|, |pitch| before 36 s"
            claims.append(
                Claim(
                    "5.3-unconstrained-angles",
                    "5.3, Fig. 4",
                    "Before t = 40 s the unconstrained roll and pitch reach large amplitudes "
                    "(close to 60 and -60 deg), but not simultaneously.",
                    "about +-60 deg",
                    f"peak |roll|, |pitch| before 36 s: {tilt:.1f} deg",
                    rule=(about(quantity, tilt, PAPER_UNCONSTRAINED_TILT_DEG, ABOUT, "deg"),),
                    partly_rule=(
                        about(quantity, tilt, PAPER_UNCONSTRAINED_TILT_DEG, ABOUT_PARTLY, "deg"),
                    ),
                )
            )
    if con is not None:
        claims.append(
            Claim(
                "5.3-constrained",
                "5.3, Fig. 4",
                "With the +-5 deg bounds the loop is stable and roll and pitch stay in the band.",
                "stable, inside +-5 deg",
                f"{'lost' if con.lost_at_s is not None else 'stable'}; peak roll "
                f"{con.peak_roll_deg:.2f} deg, pitch {con.peak_pitch_deg:.2f} deg; "
                f"statuses {con.status_counts}",
                rule=(
                    flag("lost", con.lost_at_s is not None, wanted=False),
                    Check(
                        "band excess", con.band_violation_deg, high=BAND_TOLERANCE_DEG, unit="deg"
                    ),
                ),
            )
        )
    if con is not None and unc is not None:
        # Settling of the first step only: a loss after 36 s does not undo it.
        raw = (con.step("x", 5.0).settling_time_s, unc.step("x", 5.0).settling_time_s)
        t_con, t_unc = (math.inf if v is None else v for v in raw)
        claims.append(
            Claim(
                "5.3-slower",
                "5.3, Fig. 4",
                "The price paid for stability is a slower response.",
                "constrained slower",
                f"x step at 5 s settles in {_fmt(t_con, ' s', 1)} (constrained) vs "
                f"{_fmt(t_unc, ' s', 1)} (unconstrained)",
                rule=(ratio("settling constrained / unconstrained", t_con, t_unc, low=1.0),),
            )
        )
    return claims


HELIX_RMS_M = 0.05
""""Tracks well" (the paper gives no number): RMS 3-D error after 10 s at most this, m."""
HELIX_YAW_DEG = 0.5
""""Takes yaw to zero": peak |yaw| at most this, deg."""


def helix_claims(metrics: Metrics, records: Records) -> list[Claim]:
    """Section 5.3, Fig. 5: the helix."""
    m = metrics.get("mpc-helix")
    if m is None:
        return []
    rec = records.get("mpc-helix")
    yaw_deg = float(np.degrees(np.max(np.abs(rec.outputs[:, 5])))) if rec is not None else math.nan
    return [
        Claim(
            "5.3-helix",
            "5.3, Fig. 5",
            "The MPC follows the helix offset-free without violating the angle bounds, and "
            "takes yaw to zero.",
            "tracks well (no number given)",
            f"RMS 3-D error after 10 s {m.tracking_rms_m * 1e3:.3f} mm; peak roll "
            f"{m.peak_roll_deg:.2f} deg, pitch {m.peak_pitch_deg:.2f} deg; peak |yaw| "
            f"{yaw_deg:.3f} deg",
            rule=(
                flag("lost", m.lost_at_s is not None, wanted=False),
                Check("RMS 3-D error after 10 s", m.tracking_rms_m, high=HELIX_RMS_M, unit="m"),
                Check("band excess", m.band_violation_deg, high=BAND_TOLERANCE_DEG, unit="deg"),
                Check("peak |yaw|", yaw_deg, high=HELIX_YAW_DEG, unit="deg"),
            ),
        )
    ]


PID_DRIFT_M = 0.5
""""Could not keep the helicopter stationary": the PID's horizontal offset at least this, m."""
MPC_HOLD_M = 0.05
"""... "the MPC does": the MPC's at most this, m."""
NULL_ERROR_M = 1e-3
""""Null steady-state error" in z: at most this, m."""


def pid_claims(metrics: Metrics, records: Records) -> list[Claim]:
    """Section 5.4, Fig. 6: MPC against the PID stabiliser on the 10 m z step."""
    mpc, pid = metrics.get("mpc-z-step"), metrics.get("pid-z-step")
    if mpc is None or pid is None:
        return []
    drift_pid = math.hypot(*pid.final_position_error_m[0:2])
    drift_mpc = math.hypot(*mpc.final_position_error_m[0:2])
    zm, zp = mpc.step("z"), pid.step("z")
    sse = {
        out: (mpc.step(out).steady_state_error, pid.step(out).steady_state_error)
        for out in ("z", "roll", "pitch", "yaw")
    }
    rise_m = math.inf if zm.rise_time_s is None else zm.rise_time_s
    rise_p = math.inf if zp.rise_time_s is None else zp.rise_time_s
    faster = ratio("rise time PID / MPC", rise_p, rise_m, low=1.0)
    roll_m, roll_p = _settle(mpc, "roll"), _settle(pid, "roll")
    neither_lost = flag(
        "either lost", mpc.lost_at_s is not None or pid.lost_at_s is not None, False
    )
    larger = sum(b > a for a, b in sse.values())
    null_z = Check("MPC z steady-state error", sse["z"][0], high=NULL_ERROR_M, unit="m")
    return [
        Claim(
            "5.4-xy-drift",
            "5.4, Fig. 6",
            "PID control could not keep the helicopter stationary in the xy plane; the MPC does.",
            "PID drifts, MPC holds x, y",
            f"horizontal offset after 30 s: PID {drift_pid:.2f} m, MPC {drift_mpc * 1e3:.2f} mm",
            rule=(
                Check("PID horizontal offset", drift_pid, low=PID_DRIFT_M, unit="m"),
                Check("MPC horizontal offset", drift_mpc, high=MPC_HOLD_M, unit="m"),
            ),
        ),
        Claim(
            "5.4-z-rise",
            "5.4, Fig. 6",
            "In elevation (z) the MPC has a lower response time than the PID and almost the "
            "same overshoot.",
            "MPC faster in z, similar overshoot",
            f"rise time MPC {_fmt(zm.rise_time_s, ' s')} vs PID {_fmt(zp.rise_time_s, ' s')}; "
            f"overshoot {zm.overshoot_pct:.1f} % vs {zp.overshoot_pct:.1f} %",
            rule=(
                faster,
                Check(
                    "|overshoot difference|",
                    abs(zm.overshoot_pct - zp.overshoot_pct),
                    high=SIMILAR_OVERSHOOT_PCT,
                    unit="% points",
                ),
            ),
            partly_rule=(faster,),
            note=f"Peak rotor speed on this step: PID {max(pid.motor_max_rad_s):.0f}, MPC "
            f"{max(mpc.motor_max_rad_s):.0f} rad/s (the PID is tuned not to saturate, "
            "offboard/core/control/pid.py); a stiffer PID would rise faster.",
        ),
        Claim(
            "5.4-sse",
            "5.4, Fig. 6",
            "The MPC has null steady-state error; the PID a small error in z, roll, pitch and yaw.",
            "MPC 0, PID small",
            "; ".join(
                f"{out} MPC {a:.2g} vs PID {b:.2g} {'m' if out == 'z' else 'deg'}"
                for out, (a, b) in sse.items()
            ),
            rule=(null_z, Check("outputs with PID error > MPC error (of 4)", larger, low=4)),
            partly_rule=(null_z,),
            note="Our PID has integral action with conditional integration, so its errors "
            "decay too (slowly).",
        ),
        Claim(
            "5.4-stabilisation",
            "5.4, Fig. 6",
            "Both stabilise the vehicle, but the MPC is slower and less damped (roll, pitch).",
            "MPC slower, less damped",
            f"roll settles in {_fmt(roll_m, ' s')} (MPC) vs {_fmt(roll_p, ' s')} (PID)",
            rule=(neither_lost, ratio("roll settling MPC / PID", roll_m, roll_p, low=1.0)),
            partly_rule=(neither_lost,),
        ),
    ]


def _rate_after(record: FlightRecord | None, after_s: float) -> tuple[float, float] | None:
    """(peak, RMS) of the motor-speed rate (rad/s^2) over ticks at or after ``after_s``."""
    if record is None or len(record.time_s) < 2:
        return None
    rate = np.abs(np.diff(record.command_rad_s, axis=0)) / record.spec.period_s
    late = rate[record.time_s[1:] >= after_s]
    if len(late) == 0:
        return None
    return float(np.max(late)), float(np.sqrt(np.mean(late**2)))


def backstepping_claims(metrics: Metrics, records: Records) -> list[Claim]:
    """Section 5.5, Figs. 7-8: MPC against backstepping on the x, y, z step."""
    mpc, bs = metrics.get("mpc-xyz-step"), metrics.get("backstepping-xyz-step")
    if mpc is None or bs is None:
        return []
    axes = ("x", "y", "z")
    faster = sum(_settle(bs, a) < _settle(mpc, a) for a in axes)
    settle = ", ".join(
        f"{a} {_fmt(bs.step(a).settling_time_s, ' s', 1)} vs "
        f"{_fmt(mpc.step(a).settling_time_s, ' s', 1)}"
        for a in axes
    )
    overshoot = ", ".join(
        f"{a} {bs.step(a).overshoot_pct:.1f} % vs {mpc.step(a).overshoot_pct:.1f} %" for a in axes
    )
    overshoot_gap = max(abs(bs.step(a).overshoot_pct - mpc.step(a).overshoot_pct) for a in axes)
    late = {k: _rate_after(records.get(f"{k}-xyz-step"), 1.0) for k in ("backstepping", "mpc")}
    late_bs, late_mpc = late["backstepping"], late["mpc"]
    late_text = (
        f"; after the first second: peak {late_bs[0]:.0f} vs {late_mpc[0]:.0f}, RMS "
        f"{late_bs[1]:.0f} vs {late_mpc[1]:.0f} rad/s^2"
        if late_bs is not None and late_mpc is not None
        else ""
    )
    peak = ratio("rate peak BC / MPC", bs.motor_rate_peak_rad_s2, mpc.motor_rate_peak_rad_s2)
    rms = ratio("rate RMS BC / MPC", bs.motor_rate_rms_rad_s2, mpc.motor_rate_rms_rad_s2)
    either = Check("of peak and RMS, BC higher in", float(peak.passed + rms.passed), low=1.0)
    tilt_bs = max(bs.peak_roll_deg, bs.peak_pitch_deg)
    tilt_mpc = max(mpc.peak_roll_deg, mpc.peak_pitch_deg)
    relaxed = mpc.status_counts.get("relaxed", 0)
    return [
        Claim(
            "5.5-settling",
            "5.5, Fig. 7",
            "The backstepping controller (BC) brings x, y and z to rest faster than the MPC, "
            "with almost the same overshoot.",
            "BC faster, similar overshoot",
            f"2 % settling BC vs MPC: {settle}; overshoot {overshoot}",
            rule=(
                Check("axes where BC settles first (of 3)", faster, low=3),
                Check(
                    "largest |overshoot difference|",
                    overshoot_gap,
                    high=SIMILAR_OVERSHOOT_PCT,
                    unit="% points",
                ),
            ),
            partly_rule=(Check("axes where BC settles first (of 3)", faster, low=1),),
        ),
        Claim(
            "5.5-motor-stress",
            "5.5, Fig. 8",
            "The BC's performance is achieved by greater stress on the actuators (fast "
            "varying rotor speeds).",
            "BC higher motor-rate",
            f"motor-speed rate peak BC {bs.motor_rate_peak_rad_s2:.0f} vs MPC "
            f"{mpc.motor_rate_peak_rad_s2:.0f} rad/s^2, RMS {bs.motor_rate_rms_rad_s2:.0f} vs "
            f"{mpc.motor_rate_rms_rad_s2:.0f} rad/s^2{late_text}",
            rule=(peak, rms),
            partly_rule=(either,),
            note=""
            if peak.passed and rms.passed
            else "Our MPC rides the 5 deg bands at the start of "
            f"this manoeuvre ({relaxed} relaxed ticks) with near bang-bang rotor commands; "
            "the BC here has a tilt clip and a vertical-acceleration clip and stays smooth.",
        ),
        Claim(
            "5.5-steep",
            "5.5, Fig. 7",
            "The BC takes the quadrotor to very steep orientations.",
            "BC steeper",
            f"peak tilt BC {tilt_bs:.1f} deg vs MPC {tilt_mpc:.1f} deg",
            rule=(ratio("peak tilt BC / MPC", tilt_bs, tilt_mpc, low=1.0),),
        ),
    ]


def motor_claims(metrics: Metrics, records: Records) -> list[Claim]:
    """Fig. 8 alone: the motor-stress claim of :func:`backstepping_claims`."""
    return [c for c in backstepping_claims(metrics, records) if c.key == "5.5-motor-stress"]


MOTOR_3_LIMIT_RPM = 2700.0


def asymmetric_claims(metrics: Metrics, records: Records) -> list[Claim]:
    """Fig. 9: motor 3 limited to 2700 RPM."""
    mpc = metrics.get("mpc-xyz-step-m3-2700rpm")
    bs = metrics.get("backstepping-xyz-step-m3-2700rpm")
    claims: list[Claim] = []
    if mpc is not None:
        settled = sum(math.isfinite(_settle(mpc, a)) for a in ("x", "y", "z"))
        motor_3_rpm = mpc.motor_max_rad_s[2] * 60 / (2 * math.pi)
        claims.append(
            Claim(
                "fig9-mpc",
                "5.5, Fig. 9",
                "With motor 3 limited to 2700 RPM the MPC, which knows the limit, circumvents "
                "it and still reaches the target.",
                "converges",
                f"{'lost' if mpc.lost_at_s is not None else 'converges'}; settling x, y, z "
                + ", ".join(_fmt(mpc.step(a).settling_time_s, " s", 1) for a in ("x", "y", "z"))
                + f"; motor 3 peak {motor_3_rpm:.0f} RPM",
                rule=(
                    flag("lost", mpc.lost_at_s is not None, wanted=False),
                    Check("axes settled (of 3)", settled, low=3),
                    Check("motor 3 peak", motor_3_rpm, high=MOTOR_3_LIMIT_RPM + 1e-3, unit="RPM"),
                ),
            )
        )
    if bs is not None:
        failed = bs.lost_at_s is not None or not all(
            math.isfinite(_settle(bs, a)) for a in ("x", "y", "z")
        )
        claims.append(
            Claim(
                "fig9-bc",
                "5.5, Fig. 9",
                "The BC is unable to recover from the saturation of motor 3.",
                "BC fails",
                f"lost at {_fmt(bs.lost_at_s, ' s')}"
                if bs.lost_at_s is not None
                else "BC " + ("does not settle" if failed else "converges"),
                rule=(flag("BC lost or unsettled", failed),),
            )
        )
    return claims


__all__ = [
    "ABOUT",
    "ABOUT_PARTLY",
    "DIFFERS",
    "PARTLY",
    "REPRODUCED",
    "Check",
    "Claim",
    "ClaimFunction",
    "about",
    "asymmetric_claims",
    "backstepping_claims",
    "constraint_claims",
    "flag",
    "helix_claims",
    "horizon_claims",
    "judge",
    "motor_claims",
    "pid_claims",
    "ratio",
]
