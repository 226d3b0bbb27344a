"""In-process closed loop: a controller flying the RK4 plant, tick by tick at Ts.

This is the fast path of the demo and the experiments: no sockets, deterministic. The
MAVLink loop (emulator + daemon) flies the same controller over UDP.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from offboard.core.control.base import Controller
from offboard.core.model import OUTPUT_STATE_INDEX, FloatArray
from offboard.core.reference import Reference, preview
from sim.plant import Plant


@dataclass
class FlightLog:
    """Per-tick record of a flight: time (s), state, reference, command (rad/s), status."""

    time_s: list[float] = field(default_factory=list)
    state: list[FloatArray] = field(default_factory=list)
    reference: list[FloatArray] = field(default_factory=list)
    command_rad_s: list[FloatArray] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    solve_time_s: list[float] = field(default_factory=list)

    def arrays(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(t, states, references, commands) as arrays."""
        return (
            np.asarray(self.time_s),
            np.asarray(self.state),
            np.asarray(self.reference),
            np.asarray(self.command_rad_s),
        )

    def outputs(self) -> FloatArray:
        """Measured outputs y = [x, y, z, phi, theta, psi] per tick."""
        return np.asarray(self.state)[:, list(OUTPUT_STATE_INDEX)]


def fly(
    controller: Controller,
    plant: Plant,
    reference: Reference,
    duration_s: float,
    period_s: float,
    u0_rad_s: FloatArray,
    lost: Callable[[FloatArray], bool] | None = None,
) -> FlightLog:
    """Fly ``duration_s`` seconds: each tick the controller sees the plant state and the
    preview, its command is held for one period.

    Args:
        lost: optional predicate on the state; the flight stops early when it is true.
    """
    log = FlightLog()
    controller.reset(plant.state, u0_rad_s)
    ticks = round(duration_s / period_s)
    for k in range(ticks):
        t = k * period_s
        state = plant.state.copy()
        r = preview(reference, t, period_s, controller.horizon)
        result = controller.step(state, r)
        log.time_s.append(t)
        log.state.append(state)
        log.reference.append(reference.sample(np.array([t]))[0])
        log.command_rad_s.append(np.asarray(result.u, dtype=float))
        log.status.append(result.status.value)
        log.solve_time_s.append(result.solve_time_s)
        if lost is not None and lost(state):
            break
        plant.advance(result.u, period_s)
    return log


def tracking_rms_m(log: FlightLog, after_s: float = 0.0) -> float:
    """RMS 3-D position error (m) over ticks at or after ``after_s``."""
    t, _, ref, _ = log.arrays()
    y = log.outputs()
    sel = t >= after_s
    err = y[sel, 0:3] - ref[sel, 0:3]
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


__all__ = ["FlightLog", "fly", "tracking_rms_m"]
