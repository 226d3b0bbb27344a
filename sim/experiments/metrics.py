"""Metrics of one flight: step responses per axis, angles, constraints, motors, solver.

Definitions (all computed from the recorded true state and the commands):

* rise time: 10 % to 90 % of the step, s;
* settling time: from the step to the last time the output is outside a band of 2 % of the
  step size (at least 1 cm or 0.1 deg) around the target, s (None if it never settles);
* overshoot: largest excursion beyond the target, in % of the step size (not reported for
  roll and pitch, which return to zero while x and y move: their peak and RMS are);
* peak and RMS error: largest |output - target| and its RMS over the window (m or deg);
* steady-state error: mean |output - target| over the last second of the window (m or deg);
* motor-speed rate: |W_i(k+1) - W_i(k)| / Ts of the commanded rotor speeds, rad/s^2;
* band violation: how far roll or pitch went beyond the paper's +-5 deg band, deg;
* motor-limit violation: how far a command went beyond the true motor limits, rad/s.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sim.experiments.flights import FlightRecord, StepAxis

OUTPUT_LABELS = ("x", "y", "z", "roll", "pitch", "yaw")
PAPER_BAND_DEG = 5.0
SETTLING_FRACTION = 0.02
MIN_BAND = (0.01, 0.01, 0.01, math.radians(0.1), math.radians(0.1), math.radians(0.1))
"""Smallest settling band per output (m, m, m, rad, rad, rad)."""


@dataclass(frozen=True)
class StepMetrics:
    """Step response of one output (times in s; errors in m, or deg for angles).

    Attributes:
        output: name of the output (``x`` .. ``yaw``).
        at_s: step time, s.
        initial, target: the step (m, or deg for angles).
        rise_time_s: 10-90 % rise time, or None if 90 % is never reached.
        settling_time_s: 2 % settling time after the step, or None if it never settles.
        overshoot_pct: overshoot in % of the step size.
        steady_state_error: mean absolute error over the last second of the window.
        peak_error: largest |output - target| over the window.
        rms_error: RMS of output - target over the window.
    """

    output: str
    at_s: float
    initial: float
    target: float
    rise_time_s: float | None
    settling_time_s: float | None
    overshoot_pct: float
    steady_state_error: float
    peak_error: float = 0.0
    rms_error: float = 0.0


@dataclass(frozen=True)
class FlightMetrics:
    """Everything we measure of one flight.

    Attributes:
        key, label, controller, backend: which flight, flown by what.
        duration_s: flown time, s (shorter than planned when lost).
        lost_at_s: when the vehicle was lost, or None.
        steps: step responses (see :class:`StepMetrics`).
        final_position_error_m: |position - reference| at the end, per axis x, y, z, m.
        tracking_rms_m: RMS 3-D position error for t >= spec.rms_after_s, m.
        steady_position_error_m: mean 3-D position error over the last second flown, m.
        z_rms_m: RMS altitude error over the same window, m.
        peak_roll_deg, peak_pitch_deg: largest |roll| and |pitch|, deg.
        band_violation_deg: largest excess of |roll| or |pitch| over 5 deg, deg.
        motor_limit_violation_rad_s: largest command beyond the true motor limits, rad/s.
        motor_max_rad_s: largest command per motor, rad/s.
        motor_min_rad_s: smallest command per motor, rad/s.
        motor_rate_peak_rad_s2, motor_rate_rms_rad_s2: motor-speed rate peak and RMS.
        status_counts: ticks per controller status.
        solve_time_p50_ms, solve_time_p99_ms: QP solve time percentiles, ms.
        step_time_p50_ms, step_time_p99_ms: whole controller step percentiles, ms.
        wall_time_s: how long the flight took to fly, s.
    """

    key: str
    label: str
    controller: str
    backend: str
    duration_s: float
    lost_at_s: float | None
    steps: tuple[StepMetrics, ...]
    final_position_error_m: tuple[float, float, float]
    tracking_rms_m: float
    steady_position_error_m: float
    z_rms_m: float
    peak_roll_deg: float
    peak_pitch_deg: float
    band_violation_deg: float
    motor_limit_violation_rad_s: float
    motor_max_rad_s: tuple[float, ...]
    motor_min_rad_s: tuple[float, ...]
    motor_rate_peak_rad_s2: float
    motor_rate_rms_rad_s2: float
    status_counts: dict[str, int]
    solve_time_p50_ms: float
    solve_time_p99_ms: float
    step_time_p50_ms: float
    step_time_p99_ms: float
    wall_time_s: float

    def step(self, output: str, at_s: float = 0.0) -> StepMetrics:
        """The step metrics of ``output`` at ``at_s``.

        Raises:
            KeyError: no such step was evaluated.
        """
        for s in self.steps:
            if s.output == output and math.isclose(s.at_s, at_s, abs_tol=1e-9):
                return s
        raise KeyError(f"{self.key}: no {output} step at {at_s} s")

    @property
    def peak_tilt_deg(self) -> float:
        """Largest |roll| or |pitch| of the flight, deg."""
        return max(self.peak_roll_deg, self.peak_pitch_deg)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (None stays null)."""
        return asdict(self)


def step_metrics(time_s: np.ndarray, values: np.ndarray, axis: StepAxis) -> StepMetrics:
    """Rise, settling, overshoot and steady-state error of one step response."""
    angle = axis.output >= 3
    scale = math.degrees(1.0) if angle else 1.0
    window = (time_s >= axis.at_s) & (time_s < axis.until_s)
    t = time_s[window] - axis.at_s
    y = values[window]
    step = axis.target - axis.initial
    size = abs(step)
    if len(t) == 0 or size == 0.0:
        return StepMetrics(
            OUTPUT_LABELS[axis.output],
            axis.at_s,
            axis.initial * scale,
            axis.target * scale,
            None,
            None,
            0.0,
            0.0,
        )
    progress = (y - axis.initial) / step
    rise: float | None = None
    above10 = np.nonzero(progress >= 0.1)[0]
    above90 = np.nonzero(progress >= 0.9)[0]
    if len(above10) and len(above90):
        rise = float(t[above90[0]] - t[above10[0]])
    band = max(SETTLING_FRACTION * size, MIN_BAND[axis.output])
    outside = np.nonzero(np.abs(y - axis.target) > band)[0]
    settling: float | None
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(y) - 1:
        settling = None
    else:
        settling = float(t[outside[-1] + 1])
    overshoot = max(0.0, float(np.max(progress)) - 1.0) * 100.0
    last = t >= t[-1] - 1.0
    sse = float(np.mean(np.abs(y[last] - axis.target))) * scale
    error = y - axis.target
    return StepMetrics(
        output=OUTPUT_LABELS[axis.output],
        at_s=axis.at_s,
        initial=axis.initial * scale,
        target=axis.target * scale,
        rise_time_s=rise,
        settling_time_s=settling,
        overshoot_pct=overshoot,
        steady_state_error=sse,
        peak_error=float(np.max(np.abs(error))) * scale,
        rms_error=float(np.sqrt(np.mean(error**2))) * scale,
    )


def _percentile_ms(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q) * 1e3) if len(values) else 0.0


def flight_metrics(record: FlightRecord) -> FlightMetrics:
    """All metrics of one recorded flight."""
    spec = record.spec
    t = record.time_s
    y = record.outputs
    ref = record.reference
    period = spec.period_s
    steps = tuple(step_metrics(t, y[:, a.output], a) for a in spec.step_axes)
    err = y[:, 0:3] - ref[:, 0:3]
    window = t >= spec.rms_after_s
    if not np.any(window):
        window = np.ones_like(t, dtype=bool)
    rms = float(np.sqrt(np.mean(np.sum(err[window] ** 2, axis=1))))
    z_rms = float(np.sqrt(np.mean(err[window, 2] ** 2)))
    last_second = t >= t[-1] - 1.0 if len(t) else np.ones_like(t, dtype=bool)
    steady = float(np.mean(np.linalg.norm(err[last_second], axis=1))) if len(t) else 0.0
    roll_deg = np.degrees(np.abs(y[:, 3]))
    pitch_deg = np.degrees(np.abs(y[:, 4]))
    peak_roll = float(np.max(roll_deg))
    peak_pitch = float(np.max(pitch_deg))
    cmd = record.command_rad_s
    rates = np.abs(np.diff(cmd, axis=0)) / period if len(cmd) > 1 else np.zeros((1, 4))
    over = float(np.max(cmd - record.u_max_rad_s, initial=0.0))
    under = float(np.max(-cmd, initial=0.0))
    counts = Counter(record.status)
    return FlightMetrics(
        key=spec.key,
        label=spec.label,
        controller=spec.config.controller,
        backend=record.backend,
        duration_s=float(t[-1] + period) if len(t) else 0.0,
        lost_at_s=record.lost_at_s,
        steps=steps,
        final_position_error_m=(float(err[-1, 0]), float(err[-1, 1]), float(err[-1, 2])),
        tracking_rms_m=rms,
        steady_position_error_m=steady,
        z_rms_m=z_rms,
        peak_roll_deg=peak_roll,
        peak_pitch_deg=peak_pitch,
        band_violation_deg=max(0.0, max(peak_roll, peak_pitch) - PAPER_BAND_DEG),
        motor_limit_violation_rad_s=max(over, under),
        motor_max_rad_s=tuple(float(v) for v in np.max(cmd, axis=0)),
        motor_min_rad_s=tuple(float(v) for v in np.min(cmd, axis=0)),
        motor_rate_peak_rad_s2=float(np.max(rates)),
        motor_rate_rms_rad_s2=float(np.sqrt(np.mean(rates**2))),
        status_counts=dict(sorted(counts.items())),
        solve_time_p50_ms=_percentile_ms(record.solve_time_s, 50),
        solve_time_p99_ms=_percentile_ms(record.solve_time_s, 99),
        step_time_p50_ms=_percentile_ms(record.step_time_s, 50),
        step_time_p99_ms=_percentile_ms(record.step_time_s, 99),
        wall_time_s=record.wall_time_s,
    )


__all__ = ["OUTPUT_LABELS", "FlightMetrics", "StepMetrics", "flight_metrics", "step_metrics"]
