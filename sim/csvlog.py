"""CSV log of the emulator: one row per physics step, true state and commands, flushed as it goes.

Columns: ``time_s, armed, failsafe, mode`` (mode: HEARTBEAT.custom_mode, a
:class:`~offboard.mavlink.generic_autopilot.GenericMode` number), the true model-frame state
(``x_m, xd_m_s, y_m, yd_m_s, z_m, zd_m_s, phi_rad, phid_rad_s, theta_rad, thetad_rad_s,
psi_rad, psid_rad_s``; world NWU, body FLU), the rotor speeds requested of the plant
``cmd1_rad_s .. cmd4_rad_s`` and the actual ones ``omega1_rad_s .. omega4_rad_s`` (motors 1
front, 2 right, 3 rear, 4 left).
"""

from __future__ import annotations

import csv
from pathlib import Path
from types import TracebackType

from offboard.errors import OffboardError
from sim.vehicle import StepRecord

MODEL_STATE_COLUMNS = (
    # The plant's 12 states in N_STATES order (world NWU m, m/s; body FLU rad, Euler rad/s):
    # the emulator's truth log stays in the plant's frame (the daemon's flight log,
    # offboard.io.flightlog, is in MAVLink's NED/FRD).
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
    "time_s",
    "armed",
    "failsafe",
    "mode",
    *MODEL_STATE_COLUMNS,
    *(f"cmd{i}_rad_s" for i in range(1, 5)),
    *(f"omega{i}_rad_s" for i in range(1, 5)),
)


class CsvLog:
    """Writes :class:`sim.vehicle.StepRecord` rows to ``path`` (a callable recorder).

    Raises:
        OffboardError: the file cannot be opened.
    """

    def __init__(self, path: str | Path):
        try:
            self._file = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115
        except OSError as err:
            raise OffboardError(f"cannot write log {path}: {err.strerror}") from err
        self._writer = csv.writer(self._file)
        self._writer.writerow(COLUMNS)
        self._file.flush()

    def __call__(self, record: StepRecord) -> None:
        """Append one row and flush it."""
        self._writer.writerow(
            [
                f"{record.time_s:.6f}",
                int(record.armed),
                int(record.failsafe),
                record.mode,
                *(f"{v:.6g}" for v in record.state),
                *(f"{v:.6g}" for v in record.command_rad_s),
                *(f"{v:.6g}" for v in record.omega_rad_s),
            ]
        )
        self._file.flush()

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def __enter__(self) -> CsvLog:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
