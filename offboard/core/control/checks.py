"""Input checks shared by the controllers (MPC, PID, backstepping)."""

from __future__ import annotations

import math

import numpy as np

from offboard.core.control.base import ControlInputError
from offboard.core.model import N_OUTPUTS, N_STATES, FloatArray


def checked_state(state: FloatArray, n_states: int = N_STATES) -> FloatArray:
    """A private float copy of ``state`` as a finite ``n_states``-vector (12, or 16 with
    rotor states), or :class:`ControlInputError`.

    (A sum is finite exactly when every element is, short of overflow near 1e308.)
    """
    xi = np.array(state, dtype=float)
    if xi.shape != (n_states,) or not math.isfinite(xi.sum()):
        raise ControlInputError(f"state must be a finite {n_states}-vector")
    return xi


def checked_preview(preview: FloatArray, horizon: int) -> FloatArray:
    """``preview`` as a finite array of at least ``horizon`` x 6, or ControlInputError."""
    r = np.asarray(preview, dtype=float)
    if r.ndim != 2 or r.shape[0] < horizon or r.shape[1] != N_OUTPUTS:
        raise ControlInputError(f"preview must be a finite (>= {horizon}) x {N_OUTPUTS} array")
    if not np.all(np.isfinite(r)):
        raise ControlInputError("preview must be finite")
    return r


__all__ = ["checked_preview", "checked_state"]
