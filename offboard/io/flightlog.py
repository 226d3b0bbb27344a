"""The per-run flight log: one CSV row per control tick, flushed as it goes, in MAVLink frames.

The daemon hands :meth:`FlightLog.write` its model-frame arrays (world NWU, body FLU, rad);
the log converts them once, with :mod:`offboard.core.frames`, to what the vehicle's own
messages say: world NED, body FRD, angles in degrees. Every column name ends with its unit.
The first line is the header; there is no comment line, so any CSV reader takes the file.

Columns, in order::

    t_s                 flight time of the state, s (from the first commanded state's
                        vehicle stamp; it stands still while the daemon waits or has handed
                        over)
    stamp_ms            the vehicle's time_boot_ms of the state, ms
    monotonic_s         the daemon's monotonic clock at the tick, s
    session             the vehicle session state's name (takeoff, hold, ...: the values of
                        offboard.core.session.modes.SessionState); empty when none was given
    verdict             the safety verdict: waiting, command or handover (rung 5)
    rung                how the command was obtained: optimal, relaxed, shifted, fallback
                        (rungs 1-4 of the fallback ladder), direct (a controller that solves
                        no QP), none (no command computed)
    north_m             position north of the origin, NED, m (LOCAL_POSITION_NED.x)
    east_m              position east, NED, m (.y; 5 m east reads 5.0)
    down_m              position down, NED, m (.z; 10 m up reads -10.0)
    vn_m_s              velocity north, NED, m/s (.vx)
    ve_m_s              velocity east, NED, m/s (.vy)
    vd_m_s              velocity down, NED, m/s (.vz; a climb reads < 0)
    roll_deg            roll of FRD in NED, ZYX Euler, deg (right side down > 0;
                        ATTITUDE.roll)
    pitch_deg           pitch, deg (nose up > 0: a nose-down pitch, which accelerates the
                        vehicle north at yaw 0, reads < 0; ATTITUDE.pitch)
    yaw_deg             yaw, deg in [-180, 180) (clockwise from north seen from above: a
                        heading east reads 90; ATTITUDE.yaw)
    p_frd_deg_s         body rate about the FRD x axis (forward), deg/s (ATTITUDE.rollspeed)
    q_frd_deg_s         body rate about the FRD y axis (right), deg/s (.pitchspeed)
    r_frd_deg_s         body rate about the FRD z axis (down), deg/s (.yawspeed). Body
                        rates, not Euler-angle rates: the model's Euler rates come back
                        through the ZYX kinematic matrix (model_state)
    ref_north_m         the reference position at t_s, NED, m
    ref_east_m          ditto, east
    ref_down_m          ditto, down
    ref_yaw_deg         the reference yaw, NED, deg (not wrapped: a turning reference keeps
                        its turns)
    motor1_rad_s        the commanded rotor speeds, rad/s, of motors 1 front, 2 right,
    ..motor4_rad_s      3 rear, 4 left (1 and 3 spin clockwise seen from above: the design
                        notes' numbering, not an autopilot's output channels); empty when
                        no command was computed
    solve_ms            the QP solve time, ms (0 without a solve)
    slack               the output-constraint slack of a relaxed solve (rung 2; else 0)
    iterations          the QP solver's iterations (0 without a solve)
    command_latency_ms  from the arrival of the state's last datagram to the send of the
                        command computed from it, ms; empty when no command went out
    state_age_ms        the state's age that the delay compensation carried it over, ms (0
                        in lockstep; in real time the wait since arrival plus the link time
                        beyond the quickest datagram, offboard.daemon.stamp_age)

Values have 6 significant digits (motor speeds 3 decimals, times in ms 3-4 decimals).

Readers: :func:`read_flight_log` checks the header (a log from before these columns, in the
model frame with ``x_m``, ``phi_rad``, ... is refused by name) and returns the rows;
:func:`model_state`, :func:`model_reference` and :func:`motor_speeds` turn a row back into
the model frame where the maths needs it.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as dt
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TextIO

import numpy as np

from offboard.core.frames import (
    AttitudeFRD,
    LocalPositionNED,
    mavlink_from_state,
    model_from_ned_position,
    model_yaw_from_ned,
    ned_from_model_position,
    ned_yaw_from_model,
    state_from_mavlink,
)
from offboard.core.model import FloatArray
from offboard.errors import OffboardError
from offboard.io.write_faults import WriteFaults, reason
from offboard.mavlink.messages.enums import MAV_SEVERITY_WARNING

POSITION_COLUMNS = ("north_m", "east_m", "down_m")
"""Position in NED, m."""
VELOCITY_COLUMNS = ("vn_m_s", "ve_m_s", "vd_m_s")
"""Velocity in NED, m/s."""
ATTITUDE_COLUMNS = ("roll_deg", "pitch_deg", "yaw_deg")
"""ZYX Euler angles of FRD in NED, deg."""
BODY_RATE_COLUMNS = ("p_frd_deg_s", "q_frd_deg_s", "r_frd_deg_s")
"""FRD body rates, deg/s (ATTITUDE's rollspeed, pitchspeed, yawspeed)."""
STATE_COLUMNS = (*POSITION_COLUMNS, *VELOCITY_COLUMNS, *ATTITUDE_COLUMNS, *BODY_RATE_COLUMNS)
"""The 12 state columns, in the log's frames (not the model's N_STATES order)."""
REFERENCE_COLUMNS = ("ref_north_m", "ref_east_m", "ref_down_m", "ref_yaw_deg")
"""The reference position (NED, m) and yaw (NED, deg)."""
MOTOR_COLUMNS = ("motor1_rad_s", "motor2_rad_s", "motor3_rad_s", "motor4_rad_s")
"""Commanded rotor speeds of motors 1 front, 2 right, 3 rear, 4 left, rad/s."""
COLUMNS = (
    "t_s",
    "stamp_ms",
    "monotonic_s",
    "session",
    "verdict",
    "rung",
    *STATE_COLUMNS,
    *REFERENCE_COLUMNS,
    *MOTOR_COLUMNS,
    "solve_ms",
    "slack",
    "iterations",
    "command_latency_ms",
    "state_age_ms",
)
"""The header, in order."""
MODEL_FRAME_COLUMNS = ("x_m", "y_m", "z_m", "phi_rad", "theta_rad", "psi_rad")
"""Columns of the model-frame logs written before this format (refused by the reader)."""
_QUOTED = frozenset(',"\r\n')
_PSI_OUTPUT = 5
"""Index of psi in the 6-vector y = [x, y, z, phi, theta, psi] (a reference row)."""
_DEG_PER_RAD = 180.0 / math.pi
_PHYSICAL = ",".join(["{:.6g}"] * (len(STATE_COLUMNS) + len(REFERENCE_COLUMNS)))
"""The state and reference cells: 6 significant digits."""
_MOTORS = ",".join(["{:.3f}"] * len(MOTOR_COLUMNS))


class FlightLogError(OffboardError):
    """A file is not a readable flight log of this format (missing, empty, other columns)."""


def run_stem(now: dt.datetime | None = None) -> str:
    """A file-name stem for a run, e.g. ``flight-20261212T195500Z``."""
    stamp = (now or dt.datetime.now(dt.timezone.utc)).strftime("%Y%m%dT%H%M%SZ")
    return f"flight-{stamp}"


def _cell(text: str) -> str:
    """``text`` as one CSV cell (quoted, as the csv module reads it, if it needs quoting)."""
    if _QUOTED.isdisjoint(text):
        return text
    return '"' + text.replace('"', '""') + '"'


class FlightLog:
    """Writes the CSV; line-buffered, so each row is on disk when the tick ends.

    With ``faults``, a write error (a full disk, a file-size limit, an I/O error) never
    raises: the log stops for the rest of the run (what was written stays on disk), the
    fault is reported once to ``faults`` (topic ``log``, counter
    ``flight_log_write_errors``) and the rows not written are counted in
    ``flight_log_rows_lost``. Without ``faults`` errors raise as before.

    Args:
        path: the CSV file to create (parent directories are created).
        faults: where write faults go (the daemon's), or None: they raise.
    """

    def __init__(self, path: Path, faults: WriteFaults | None = None):
        self.path = path
        self.rows = 0
        self._faults = faults
        self._file: TextIO | None = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = path.open("w", encoding="utf-8", buffering=1)
            self._file.write(",".join(COLUMNS) + "\n")
        except OSError as err:
            if faults is None:
                raise
            self._fail(err)

    @property
    def stopped(self) -> bool:
        """The log stopped after a write fault (or :meth:`stop`)."""
        return self._file is None

    def stop(self, why: OSError | str) -> None:
        """Stop writing for the rest of the run (``why``: the error, or a reason) and report
        it as a fault (or raise ``why`` if it is an error and there is no ``faults``)."""
        if self._file is None:
            return
        self._fail(why)

    def _fail(self, why: OSError | str) -> None:
        handle, self._file = self._file, None
        if handle is not None:
            with contextlib.suppress(OSError):  # the failed line may still be buffered
                handle.close()
        if self._faults is None:
            if isinstance(why, OSError):
                raise why
            return
        self._faults.fault(
            "log",
            "flight_log_write_errors",
            MAV_SEVERITY_WARNING,
            f"Flight log stopped: {reason(why)}",
            self.path,
            why,
        )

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
        latency_us: float | None = None,
        state_age_s: float = 0.0,
        session: str = "",
        command_latency_s: float | None = None,
    ) -> None:
        """Append one tick, converting the model-frame arrays to the log's NED/FRD columns.

        Args:
            t_s: flight time of the state, s.
            stamp_ms: the vehicle's ``time_boot_ms`` of the state, ms.
            monotonic_s: the daemon's monotonic clock at the tick, s.
            verdict: the safety verdict's name (``command``, ``handover``, ``waiting``).
            status: the rung's name (a ``ControlStatus`` value, or ``none``): column ``rung``.
            state: the 12-vector model-frame state (NWU m, m/s; FLU ZYX rad, Euler rad/s).
            reference: the 6-vector model-frame y_ref at ``t_s`` (x, y, z m; psi rad; its
                roll and pitch are not logged).
            u_rad_s: the commanded rotor speeds of motors 1-4, rad/s, or None (no command).
            solve_time_s: the QP solve time, s.
            slack: the relaxed solve's slack.
            iterations: the QP solver's iterations.
            latency_us: deprecated, what the daemon passed before ``command_latency_s``
                (us; the arrival-to-send latency when a command went out, the time since the
                state's arrival when none did). Used only when ``command_latency_s`` is None
                and ``u_rad_s`` is not (a command went out); otherwise ignored.
            state_age_s: the age the delay compensation carried the state over, s.
            session: the vehicle session state's name (``takeoff``, ...), or empty.
            command_latency_s: from the arrival of the state's last datagram to the send of
                the command computed from it, s; None when no command went out.
        """
        if self._file is None:
            if self._faults is not None:
                self._faults.count("flight_log_rows_lost")
            return
        if command_latency_s is None and latency_us is not None and u_rad_s is not None:
            command_latency_s = latency_us * 1e-6
        attitude, position = mavlink_from_state(state)
        ref_ned = ned_from_model_position(reference[0:3])
        deg = _DEG_PER_RAD
        # Python floats (numpy scalars format three times slower); + 0.0: no "-0" cells.
        physical = (
            position.x_m,
            position.y_m,
            position.z_m,
            position.vx_m_s,
            position.vy_m_s,
            position.vz_m_s,
            attitude.roll_rad * deg,
            attitude.pitch_rad * deg,
            attitude.yaw_rad * deg,
            attitude.rollspeed_rad_s * deg,
            attitude.pitchspeed_rad_s * deg,
            attitude.yawspeed_rad_s * deg,
            float(ref_ned[0]),
            float(ref_ned[1]),
            float(ref_ned[2]),
            ned_yaw_from_model(float(reference[_PSI_OUTPUT])) * deg,
        )
        motors = ",,," if u_rad_s is None else _MOTORS.format(*u_rad_s.tolist())
        latency = "" if command_latency_s is None else f"{command_latency_s * 1e3:.4f}"
        line = (
            f"{t_s:.3f},{stamp_ms},{monotonic_s:.6f},"
            f"{_cell(session)},{_cell(verdict)},{_cell(status)},"
            + _PHYSICAL.format(*(v + 0.0 for v in physical))
            + f",{motors},{solve_time_s * 1e3:.4f},{slack + 0.0:.6g},{iterations},{latency},"
            f"{state_age_s * 1e3:.3f}\n"
        )
        try:
            self._file.write(line)
        except OSError as err:
            self._fail(err)
            if self._faults is not None:
                self._faults.count("flight_log_rows_lost")
            return
        self.rows += 1

    def close(self) -> None:
        """Close the file (a fault at close is reported like one at a write)."""
        handle, self._file = self._file, None
        if handle is None:
            return
        try:
            handle.close()
        except OSError as err:
            self._file = None
            if self._faults is None:
                raise
            self._faults.fault(
                "log",
                "flight_log_write_errors",
                MAV_SEVERITY_WARNING,
                f"Flight log stopped: {reason(err)}",
                self.path,
                err,
            )


def read_flight_log(path: Path, allow_empty: bool = False) -> list[dict[str, str]]:
    """The rows of the flight log at ``path``, each a column-name -> cell mapping.

    Args:
        path: the CSV file.
        allow_empty: a log with a header and no rows gives ``[]`` instead of an error.

    Raises:
        FlightLogError: the file cannot be read, is empty, is not a flight log (its header
            lacks a column of :data:`COLUMNS`; a model-frame log of the earlier format is
            named as such) or has no rows (unless ``allow_empty``).
    """
    try:
        with path.open(encoding="utf-8", newline="") as handle:
            reader = csv.DictReader(handle)
            header = reader.fieldnames
            rows = list(reader)
    except OSError as err:
        raise FlightLogError(f"{path}: cannot read: {err.strerror or err}") from err
    except (UnicodeDecodeError, csv.Error) as err:
        raise FlightLogError(f"{path}: not a flight log (not a UTF-8 CSV file: {err})") from err
    if not header:
        raise FlightLogError(f"{path}: empty file, not a flight log")
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        if all(c in header for c in MODEL_FRAME_COLUMNS):
            raise FlightLogError(
                f"{path}: a model-frame flight log of the earlier format (x_m, phi_rad, ...); "
                "this version reads the NED/FRD columns (north_m, roll_deg, ...)"
            )
        raise FlightLogError(f"{path}: not a flight log: no column {missing[0]}")
    if not rows and not allow_empty:
        raise FlightLogError(f"{path}: the flight log has a header but no rows")
    return rows


def _float(row: Mapping[str, str], name: str) -> float:
    """The cell as a float (NaN when empty).

    Raises:
        FlightLogError: the cell is not a number.
    """
    text = row.get(name) or ""
    if text == "":
        return math.nan
    try:
        return float(text)
    except ValueError as err:
        raise FlightLogError(f"column {name}: {text!r} is not a number") from err


def column(rows: list[dict[str, str]], name: str) -> FloatArray:
    """One column of ``rows`` as floats (NaN where a cell is empty).

    Raises:
        FlightLogError: a cell is not a number.
    """
    return np.array([_float(row, name) for row in rows], dtype=float)


def model_state(row: Mapping[str, str]) -> FloatArray:
    """The model-frame 12-vector state of a row (NWU m, m/s; FLU ZYX rad, Euler rad/s).

    Raises:
        FlightLogError: a state cell is not a number.
    """
    values = [_float(row, name) for name in STATE_COLUMNS]
    north, east, down, vn, ve, vd = values[0:6]
    roll, pitch, yaw, p, q, r = (math.radians(v) for v in values[6:12])
    return state_from_mavlink(
        AttitudeFRD(roll, pitch, yaw, p, q, r), LocalPositionNED(north, east, down, vn, ve, vd)
    )


def model_reference(row: Mapping[str, str]) -> FloatArray:
    """The model-frame 6-vector y_ref of a row: x, y, z (m), 0, 0, psi (rad).

    Raises:
        FlightLogError: a reference cell is not a number.
    """
    ref = np.zeros(6)
    ned = np.array([_float(row, name) for name in REFERENCE_COLUMNS[0:3]])
    ref[0:3] = model_from_ned_position(ned)
    ref[_PSI_OUTPUT] = model_yaw_from_ned(math.radians(_float(row, "ref_yaw_deg")))
    return ref


def motor_speeds(row: Mapping[str, str]) -> FloatArray | None:
    """The commanded rotor speeds of motors 1-4 of a row, rad/s, or None (no command).

    Raises:
        FlightLogError: a motor cell is not a number.
    """
    if any((row.get(name) or "") == "" for name in MOTOR_COLUMNS):
        return None
    return np.array([_float(row, name) for name in MOTOR_COLUMNS])


__all__ = [
    "ATTITUDE_COLUMNS",
    "BODY_RATE_COLUMNS",
    "COLUMNS",
    "MOTOR_COLUMNS",
    "POSITION_COLUMNS",
    "REFERENCE_COLUMNS",
    "STATE_COLUMNS",
    "VELOCITY_COLUMNS",
    "FlightLog",
    "FlightLogError",
    "column",
    "model_reference",
    "model_state",
    "motor_speeds",
    "read_flight_log",
    "run_stem",
]
