"""Estimate the actuator delay and the rotor time constant from a flight's commands and states.

The rotors follow the commanded speeds u(t) late and slowly: W(t) is u delayed by d and passed
through a first-order lag tau. The body's roll and pitch rates then change by the torque the
rotors make (the paper's dynamics, :func:`~offboard.core.model.dynamics`)::

    phid'   = L b (W4^2 - W2^2) / Ixx + thetad psid (Iyy - Izz) / Ixx
    thetad' = L b (W3^2 - W1^2) / Iyy + phid psid (Izz - Ixx) / Iyy

For each candidate (d, tau) on a grid, the rotor speeds are rebuilt from the commands on a
fine time grid (the lag solved exactly per sub-step), the rate change each tick predicts is
integrated, and compared with the measured rate change from tick to tick. A gain per axis is
fitted in closed form (it absorbs an inertia or thrust-coefficient error), so only the timing
is searched. The candidate with the least squared residual wins; the residual surface's
neighbourhood gives a rough uncertainty.

Pure: arrays in, numbers out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from offboard.core.model import PHID, PSID, THETAD, FloatArray, VehicleParams
from offboard.errors import OffboardError

SUBSTEPS = 20
"""Fine-grid sub-steps per control period for rebuilding the rotor speeds (2.5 ms at 20 Hz)."""
MIN_TICKS = 40
"""Fewer commanded ticks than this cannot pin the timing down (2 s at 20 Hz)."""
MIN_EXPLAINED = 0.3
"""A best fit explaining less of the rate changes than this is refused, not reported."""


class IdentificationError(OffboardError):
    """The flight cannot be identified (too short, no excitation, uneven ticks)."""


@dataclass(frozen=True)
class TimingEstimate:
    """What the fit found.

    Attributes:
        delay_s: time from a command's tick to its effect on the rotors, s (includes the
            state's age when the log is from a real-time run).
        motor_time_constant_s: the rotors' first-order lag, s.
        residual_fraction: residual variance over the measured rate-change variance at the
            best fit (0: the model explains everything; 1: nothing), past the warm-up ticks.
        gains: the fitted roll and pitch gains (1 when the configured inertia and thrust
            coefficient are right).
        delay_range_s, time_constant_range_s: the candidates whose residual is within 5 % of
            the best: a rough uncertainty, s.
        ticks: commanded ticks in the run (the first ones, within the longest delay and
            three time constants of the search, only warm the rotor estimate up).
    """

    delay_s: float
    motor_time_constant_s: float
    residual_fraction: float
    gains: tuple[float, float]
    delay_range_s: tuple[float, float]
    time_constant_range_s: tuple[float, float]
    ticks: int


def _grid(start_s: float, stop_s: float, step_s: float) -> list[float]:
    """``start_s``, ``start_s + step_s``, ... up to ``stop_s`` (inclusive), s."""
    count = math.floor((stop_s - start_s) / step_s + 1e-9) + 1
    return [start_s + i * step_s for i in range(max(count, 1))]


def identify_timing(
    states: FloatArray,
    commands_rad_s: FloatArray,
    period_s: float,
    params: VehicleParams,
    max_delay_s: float = 0.2,
    max_time_constant_s: float = 0.2,
    step_s: float = 0.0025,
    coarse_step_s: float = 0.01,
) -> TimingEstimate:
    """Fit (delay, time constant) to a run of consecutive commanded ticks.

    Args:
        states: K x 12 model-frame states, the state each tick answered (t_k = k Ts).
        commands_rad_s: K x 4 rotor-speed commands sent at each tick, rad/s.
        period_s: the control period Ts, s.
        params: the configured vehicle (arm length, thrust coefficient, inertias).
        max_delay_s, max_time_constant_s: the search ranges, s.
        step_s: the final grid spacing, s (a coarse pass at ``coarse_step_s`` finds the
            neighbourhood first).

    Raises:
        IdentificationError: too few ticks, non-finite data, or no roll/pitch excitation.
    """
    x = np.asarray(states, dtype=float)
    u = np.asarray(commands_rad_s, dtype=float)
    ticks = len(u)
    if x.shape != (ticks, 12) or u.shape != (ticks, 4):
        raise IdentificationError("states must be K x 12 and commands K x 4")
    if ticks < MIN_TICKS:
        raise IdentificationError(f"{ticks} commanded ticks: at least {MIN_TICKS} are needed")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
        raise IdentificationError("the log has non-finite states or commands")
    measured = np.stack([np.diff(x[:, PHID]), np.diff(x[:, THETAD])], axis=1)  # (K-1) x 2

    h = period_s / SUBSTEPS
    fine_t = np.arange(ticks * SUBSTEPS) * h  # sub-step starts over [0, K Ts)
    gyro = _gyroscopic_change(x, params, period_s)

    # What the rotors did before the log began is unknown: the first ticks, within the
    # longest delay plus three time constants, are not fitted.
    warmup = math.ceil((max_delay_s + 3.0 * max_time_constant_s) / period_s)
    if ticks - warmup < MIN_TICKS:
        raise IdentificationError(
            f"{ticks} commanded ticks: at least {MIN_TICKS + warmup} are needed"
        )
    fitted = measured[warmup:]
    spread = float(np.sum((fitted - fitted.mean(axis=0)) ** 2))
    if spread <= 1e-12:
        raise IdentificationError("no roll or pitch motion: nothing to identify")

    def cost_of(delay: float, tau: float) -> tuple[float, tuple[float, float]]:
        index = np.floor((fine_t + 0.5 * h - delay) / period_s).astype(int)
        delayed = u[np.clip(index, 0, ticks - 1)]
        rotor = _lag(delayed, tau, h, u[0])
        predicted = _rate_change(rotor, params, h, ticks) + gyro
        return _fit(fitted, predicted[warmup:-1])

    coarse = [
        (cost_of(d, tau)[0], d, tau)
        for d in _grid(0.0, max_delay_s, coarse_step_s)
        for tau in _grid(0.0, max_time_constant_s, coarse_step_s)
    ]
    _, d0, tau0 = min(coarse)
    fine = []
    for d in _grid(max(d0 - coarse_step_s, 0.0), min(d0 + coarse_step_s, max_delay_s), step_s):
        for tau in _grid(
            max(tau0 - coarse_step_s, 0.0), min(tau0 + coarse_step_s, max_time_constant_s), step_s
        ):
            cost, gains = cost_of(d, tau)
            fine.append((cost, d, tau, gains))
    best_cost, best_delay, best_tau, best_gains = min(fine, key=lambda row: row[0])
    if 1.0 - best_cost / spread < MIN_EXPLAINED or min(best_gains) <= 0.0:
        raise IdentificationError(
            f"the rotor model explains only {100.0 * (1.0 - best_cost / spread):.0f} % of the "
            "roll and pitch rate changes: the log does not show a vehicle flying on its "
            "commands (lost, on the ground, or too noisy)"
        )
    near = [(d, tau) for cost, d, tau, _ in fine if cost <= best_cost * 1.05]
    return TimingEstimate(
        delay_s=best_delay,
        motor_time_constant_s=best_tau,
        residual_fraction=best_cost / spread,
        gains=best_gains,
        delay_range_s=(min(d for d, _ in near), max(d for d, _ in near)),
        time_constant_range_s=(min(tau for _, tau in near), max(tau for _, tau in near)),
        ticks=ticks,
    )


def _lag(command: FloatArray, tau_s: float, h_s: float, start: FloatArray) -> FloatArray:
    """Rotor speeds after a first-order lag, exact for a command held over each sub-step."""
    if tau_s <= 0.0:
        return command
    a = math.exp(-h_s / tau_s)
    out, _ = lfilter([1.0 - a], [1.0, -a], command, axis=0, zi=(a * start)[None, :])
    result: FloatArray = np.asarray(out)
    return result


def _rate_change(rotor: FloatArray, p: VehicleParams, h_s: float, ticks: int) -> FloatArray:
    """Per tick, the roll- and pitch-rate change the rotor torques make, rad/s (K x 2)."""
    w2 = np.square(rotor)
    lb = p.arm_length_m * p.thrust_coefficient_n_s2
    roll = lb * (w2[:, 3] - w2[:, 1]) / p.ixx_kg_m2
    pitch = lb * (w2[:, 2] - w2[:, 0]) / p.iyy_kg_m2
    per_tick = np.stack([roll, pitch], axis=1).reshape(ticks, SUBSTEPS, 2).sum(axis=1)
    result: FloatArray = per_tick * h_s
    return result


def _gyroscopic_change(x: FloatArray, p: VehicleParams, period_s: float) -> FloatArray:
    """Per tick, the rate change of the gyroscopic terms at the tick's state (K x 2)."""
    ixx, iyy, izz = p.ixx_kg_m2, p.iyy_kg_m2, p.izz_kg_m2
    roll = x[:, THETAD] * x[:, PSID] * (iyy - izz) / ixx
    pitch = x[:, PHID] * x[:, PSID] * (izz - ixx) / iyy
    result: FloatArray = np.stack([roll, pitch], axis=1) * period_s
    return result


def _fit(measured: FloatArray, predicted: FloatArray) -> tuple[float, tuple[float, float]]:
    """Least-squares gain per axis and the residual sum of squares."""
    gains = []
    cost = 0.0
    for axis in range(2):
        p, m = predicted[:, axis], measured[:, axis]
        norm = float(p @ p)
        g = float(p @ m) / norm if norm > 0.0 else 0.0
        gains.append(g)
        cost += float(np.sum((m - g * p) ** 2))
    return cost, (gains[0], gains[1])


__all__ = ["IdentificationError", "TimingEstimate", "identify_timing"]
