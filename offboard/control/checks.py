"""Input checks and angle helpers shared by the direct control laws (PID, backstepping)."""

from __future__ import annotations

import numpy as np

from offboard.control.base import ControlInputError
from offboard.model import N_OUTPUTS, N_STATES, FloatArray


def wrap_to_pi(angle_rad: float) -> float:
    """The angle brought into (-pi, pi], rad."""
    return float(np.arctan2(np.sin(angle_rad), np.cos(angle_rad)))


def checked_state(state: FloatArray) -> FloatArray:
    """``state`` as a finite 12-vector, or :class:`ControlInputError`."""
    xi = np.asarray(state, dtype=float)
    if xi.shape != (N_STATES,) or not np.all(np.isfinite(xi)):
        raise ControlInputError(f"state must be a finite {N_STATES}-vector")
    return xi


def checked_preview(preview: FloatArray, horizon: int) -> FloatArray:
    """``preview`` as a finite array of at least ``horizon`` x 6, or ControlInputError."""
    r = np.asarray(preview, dtype=float)
    if r.ndim != 2 or r.shape[0] < horizon or r.shape[1] != N_OUTPUTS:
        raise ControlInputError(f"preview must be a finite (>= {horizon}) x {N_OUTPUTS} array")
    if not np.all(np.isfinite(r)):
        raise ControlInputError("preview must be finite")
    return r


__all__ = ["checked_preview", "checked_state", "wrap_to_pi"]
