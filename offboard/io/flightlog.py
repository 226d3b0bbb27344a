"""The per-run flight log: one CSV row per control tick, flushed as it goes.

Columns: flight time (s), vehicle stamp (ms), monotonic time (s), verdict, ladder rung, the
12 model-frame states, the reference (x, y, z in m, yaw in rad), the four commanded rotor
speeds (rad/s; empty when not commanding), solve time (ms), slack, QP iterations, the
state-to-command latency (us: from the state's arrival to the command leaving) and the state's
age the delay compensation carried it over (ms: 0 in lockstep; in real time the wait since
arrival plus the link time beyond the quickest). Units are in the column names.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import TextIO

from offboard.core.model import FloatArray

STATE_COLUMNS = (
    # The 12 model-frame states, in N_STATES order (world NWU m, m/s; body FLU rad, rad/s).
    # The emulator's CSV log (sim.csvlog) uses the same names for the true state.
    "x_m",
    "xd_m_s",
    "y_m",
    "yd_m_s",
    "z_m",
    "zd_m_s",
    "phi_rad",
    "phid_rad_s",
    "theta_rad",
    "thetad_rad_s",
    "psi_rad",
    "psid_rad_s",
)
COLUMNS = (
    "t_s",
    "stamp_ms",
    "monotonic_s",
    "verdict",
    "status",
    *STATE_COLUMNS,
    "ref_x_m",
    "ref_y_m",
    "ref_z_m",
    "ref_yaw_rad",
    "u1_rad_s",
    "u2_rad_s",
    "u3_rad_s",
    "u4_rad_s",
    "solve_ms",
    "slack",
    "iterations",
    "latency_us",
    "state_age_ms",
)


def run_stem(now: dt.datetime | None = None) -> str:
    """A file-name stem for a run, e.g. ``flight-20261212T195500Z``."""
    stamp = (now or dt.datetime.now(dt.timezone.utc)).strftime("%Y%m%dT%H%M%SZ")
    return f"flight-{stamp}"


class FlightLog:
    """Writes the CSV; line-buffered, so each row is on disk when the tick ends.

    Args:
        path: the CSV file to create (parent directories are created).
    """

    def __init__(self, path: Path):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file: TextIO = path.open("w", encoding="utf-8", buffering=1)
        self._file.write(",".join(COLUMNS) + "\n")
        self.rows = 0

    def write(
        self,
        t_s: float,
        stamp_ms: int,
        monotonic_s: float,
        verdict: str,
        status: str,
        state: FloatArray,
        reference: FloatArray,
        u_rad_s: FloatArray | None,
        solve_time_s: float,
        slack: float,
        iterations: int,
        latency_us: float,
        state_age_s: float = 0.0,
    ) -> None:
        """Append one tick (``reference`` is the 6-vector y_ref; roll/pitch are not logged)."""
        u = ",".join(f"{v:.3f}" for v in u_rad_s) if u_rad_s is not None else ",,,"
        states = ",".join(f"{v:.6g}" for v in state)
        ref = f"{reference[0]:.6g},{reference[1]:.6g},{reference[2]:.6g},{reference[5]:.6g}"
        self._file.write(
            f"{t_s:.3f},{stamp_ms},{monotonic_s:.6f},{verdict},{status},{states},{ref},{u},"
            f"{solve_time_s * 1e3:.4f},{slack:.6g},{iterations},{latency_us:.1f},"
            f"{state_age_s * 1e3:.3f}\n"
        )
        self.rows += 1

    def close(self) -> None:
        """Close the file."""
        self._file.close()


__all__ = ["COLUMNS", "STATE_COLUMNS", "FlightLog", "run_stem"]
