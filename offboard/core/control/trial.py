"""A controller's trial on the ground before it may fly: hover and a 1 m step, from the trim.

A configuration can pass every bound and still give an MPC that cannot fly: at N = 1000 the
flight profile's condensed QP holds a hover but fails a 1 m step (infeasible, then the LQR
rung on every tick, the first solve 140 ms). :func:`trial` flies a few ticks of each from
the model's hover trim, with no time passing for the vehicle (the same state every tick),
and says why the controller is unfit, so that a parameter or a configuration that would
give such a controller is refused before it is swapped in (the values in force kept).

Pure: the controller, the trim and the period in; a reason or None out.
"""

from __future__ import annotations

import numpy as np

from offboard.core.control.base import ControlStatus
from offboard.core.control.flight import FlightController
from offboard.core.model import N_OUTPUTS, FloatArray, VehicleParams, X, Z, hover_trim

TRIAL_TICKS = 5
"""Ticks of each trial manoeuvre."""
TRIAL_STEP_M = 1.0
"""The step's size along x, m."""
_FIT = (ControlStatus.OPTIMAL, ControlStatus.DIRECT)
"""The MPC's first rung; a baseline's (PID, backstepping) only one."""
_OVERRUN = "deadline overrun"
"""How the MPC's reason for a solve slower than ``solver.deadline_s`` starts."""


def trial(
    controller: FlightController,
    params: VehicleParams,
    period_s: float,
    altitude_m: float = 10.0,
    ticks: int = TRIAL_TICKS,
) -> str | None:
    """None if ``controller`` answers every tick of a hover and of a ``TRIAL_STEP_M`` step
    along x with an ``optimal`` solution (``direct`` for a baseline); else why not (the
    manoeuvre, the tick, the rung and its reason). A tick that missed only the solver's
    deadline counts against it only if every tick of the manoeuvre did (the machine may
    be busy for a moment; a controller too slow for it is so on every tick).

    Args:
        controller: the controller on trial (reset before each manoeuvre; reset again
            before it flies, as every flight starts).
        params: the vehicle its model was built for (the hover trim).
        period_s: the tick period, s.
        altitude_m: the trim's altitude, m.
        ticks: ticks per manoeuvre.
    """
    xi, u = hover_trim(params, altitude_m)
    for name, offset_m in (("hover", 0.0), (f"{TRIAL_STEP_M:g} m step", TRIAL_STEP_M)):
        rows: FloatArray = np.zeros((controller.horizon, N_OUTPUTS))
        rows[:, 0] = xi[X] + offset_m
        rows[:, 2] = xi[Z]
        controller.reset(xi, u, 0.0)
        slow = 0
        for k in range(ticks):
            result = controller.step(xi, rows, 0.0, k * period_s)
            if result.status in _FIT:
                continue
            if result.reason.startswith(_OVERRUN):
                slow += 1  # (a busy machine's moment is no verdict: only every tick is)
                continue
            reason = f": {result.reason}" if result.reason else ""
            return f"{name} trial, tick {k + 1}: {result.status.value}{reason}"
        if slow == ticks:
            return f"{name} trial: every tick over the solver's deadline"
    return None


__all__ = ["TRIAL_STEP_M", "TRIAL_TICKS", "trial"]
