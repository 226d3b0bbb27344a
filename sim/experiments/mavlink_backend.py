"""The ``--mavlink`` flight backend: the real loop, emulator and daemon as two processes.

Each flight writes its flight and emulator YAML configs, starts ``offboard-sim serve
--lockstep`` (the MAVLink vehicle emulator) on an ephemeral UDP port, runs ``offboard run
--clock lockstep`` (the daemon, with the controller the config selects) against it for the
flight's duration, stops
the emulator (both through :func:`offboard_tools.sitl.sitl_processes`, like ``offboard demo``),
and rebuilds a :class:`FlightRecord` from the daemon's flight log (per tick:
status, reference, command, solve time, latency) and the emulator's CSV log (true state and
actual rotor speeds). Metrics, claims and figures are then the same as in-process.

Limits (what the emulator can be asked to do): it starts at rest, hovering at x = y = 0 and
some altitude, with any attitude (the paper's -4/-4/10 deg start of sections 5.4-5.5 goes
through ``emulator.initial_attitude_deg``). A flight starting elsewhere is translated (the
dynamics do not depend on position; the record is translated back); a flight starting
with a velocity or an angular rate raises :class:`UnsupportedFlightError`, and the runner
skips it.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from offboard.config import Config, ReferenceConfig, StepConfig
from offboard.core.frames import mavlink_from_state
from offboard.core.model import (
    N_STATES,
    PHID,
    PSID,
    THETAD,
    XD,
    YD,
    ZD,
    FloatArray,
    VehicleParams,
    X,
    Y,
    Z,
)
from offboard.core.reference import Helix, Reference, Step, Steps
from offboard.errors import OffboardError
from offboard.io.flightlog import model_reference, model_state, motor_speeds, read_flight_log
from offboard_tools.sitl import SitlError, config_to_mapping, sitl_processes, write_config
from sim.config import EmulatorConfig
from sim.csvlog import MODEL_STATE_COLUMNS
from sim.experiments.backend import UnsupportedFlightError
from sim.experiments.flights import (
    LOST_TILT_DEG,
    FlightRecord,
    FlightSpec,
    RecordBuilder,
    is_lost,
)
from sim.plant import true_params

OUTPUT_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")
DEFAULT_ALTITUDE_M = 10.0
"""Hover altitude of the emulator's start for flights that start at z <= 0, m."""
PORT_WAIT_S = 20.0
"""How long the emulator may take to print its port, s (wall)."""
DAEMON_ARGS = ("--gcs-url", "none", "--clock", "lockstep", "--log-level", "warning")
"""Daemon options on top of the config file's (no ground station, lockstep, quiet)."""
WATCH_PERIOD_S = 0.05
"""How often the loss watcher reads the emulator's log, s (wall)."""
LOCKSTEP_TIMEOUT_S = 3.0
"""Emulator lockstep: advance without a command only after this long (wall). Long enough
for a daemon starting on a loaded machine (the emulator must not fly ahead of it); a lost
flight is stopped by the loss watcher rather than flown on tick by tick."""
EXPERIMENT_MAX_TILT_DEG = 89.0
"""The daemon's tilt envelope during experiments (the unconstrained case must be free to
reach the paper's 60 deg; the vehicle is declared lost at 85 deg by the runner)."""


class LoopError(OffboardError):
    """The emulator or the daemon failed; the message carries the tail of its stderr."""


def config_mapping(config: Config) -> dict[str, Any]:
    """``config`` as the mapping a YAML config file would hold (loads back equal)."""
    mapping: dict[str, Any] = config_to_mapping(config)
    return mapping


def _offset(spec: FlightSpec) -> FloatArray:
    """Translation that puts the start at (0, 0, h), h > 0; refuses moving starts."""
    xi = np.asarray(spec.initial_state, dtype=float)
    moving = xi[[XD, YD, ZD, PHID, THETAD, PSID]]
    if np.any(np.abs(moving) > 1e-12):
        raise UnsupportedFlightError(
            f"{spec.key}: the emulator starts at rest; this flight starts with a non-zero "
            "velocity or angular rate"
        )
    altitude = xi[Z] if xi[Z] > 0 else DEFAULT_ALTITUDE_M
    return np.array([-xi[X], -xi[Y], altitude - xi[Z]])


def _attitude_deg(state: FloatArray | tuple[float, ...]) -> tuple[float, float, float]:
    """Roll, pitch, yaw (FRD in NED, deg) of a model-frame state, as the emulator takes them."""
    attitude, _ = mavlink_from_state(np.asarray(state, dtype=float))
    return (
        math.degrees(attitude.roll_rad),
        math.degrees(attitude.pitch_rad),
        math.degrees(attitude.yaw_rad),
    )


def reference_config(reference: Reference, offset: FloatArray) -> ReferenceConfig:
    """The daemon's ``reference`` section for a translated Steps or Helix reference.

    Raises:
        UnsupportedFlightError: any other kind of reference.
    """
    if isinstance(reference, Steps):
        start = np.asarray(reference.start_m) + offset
        steps = []
        for s in reference.steps:
            value = s.value + (offset[s.output] if s.output < 3 else 0.0)
            if s.output >= 3:
                value = math.degrees(s.value)
            steps.append(StepConfig(at_s=s.at_s, output=_step_output(s), value=float(value)))
        return ReferenceConfig(
            kind="steps",
            position_m=(float(start[0]), float(start[1]), float(start[2])),
            yaw_deg=math.degrees(reference.start_yaw_rad),
            steps=tuple(steps),
        )
    if isinstance(reference, Helix):
        first = np.asarray(reference.centre_m) + offset + np.array([reference.radius_m, 0, 0])
        return ReferenceConfig(
            kind="helix",
            position_m=(float(first[0]), float(first[1]), float(first[2])),
            yaw_deg=math.degrees(reference.yaw_rad),
            helix_radius_m=reference.radius_m,
            helix_omega_rad_s=reference.omega_rad_s,
            helix_climb_rate_m_s=reference.climb_rate_m_s,
            helix_start_s=reference.start_s,
            helix_duration_s=None if math.isinf(reference.duration_s) else reference.duration_s,
        )
    raise UnsupportedFlightError(f"no daemon reference for {type(reference).__name__}")


def _step_output(step: Step) -> Any:
    name = OUTPUT_NAMES[step.output]
    if name in ("roll", "pitch"):
        raise UnsupportedFlightError("the daemon's steps cannot step roll or pitch")
    return name


def loop_config(spec: FlightSpec, log_dir: Path) -> tuple[Config, EmulatorConfig, FloatArray]:
    """The flight config (both processes read it), the emulator's, and the translation
    applied to the flight."""
    offset = _offset(spec)
    config = spec.config
    start_z = float(spec.initial_state[Z] + offset[2])
    options = spec.plant_options
    wind = options.wind
    noise = options.noise
    emulator = EmulatorConfig(
        clock="lockstep",
        lockstep_timeout_s=LOCKSTEP_TIMEOUT_S,
        initial="hover",
        initial_altitude_m=start_z,
        initial_attitude_deg=_attitude_deg(spec.initial_state),
        mass_scale=spec.scales.mass,
        inertia_scale=spec.scales.inertia,
        thrust_scale=spec.scales.thrust_coefficient,
        drag_scale=spec.scales.drag_coefficient,
        motor_max_rpm=spec.scales.motor_max_rpm,
        motor_lag_s=options.motor_time_constant_s,
        input_delay_s=options.input_delay_s,
        wind_ned_m_s=(
            (wind.steady_m_s[0], -wind.steady_m_s[1], -wind.steady_m_s[2])
            if wind
            else (0.0, 0.0, 0.0)
        ),
        gust_std_m_s=wind.gust_std_m_s if wind else 0.0,
        wind_drag_n_s_m=wind.drag_n_s_m if wind else EmulatorConfig().wind_drag_n_s_m,
        noise_position_m=noise.position_m if noise else 0.0,
        noise_velocity_m_s=noise.velocity_m_s if noise else 0.0,
        noise_angle_deg=math.degrees(noise.angle_rad) if noise else 0.0,
        noise_rate_deg_s=math.degrees(noise.rate_rad_s) if noise else 0.0,
        seed=wind.seed if wind else (noise.seed if noise else 0),
    )
    loop = config.replace(
        daemon=dataclasses.replace(config.daemon, clock="lockstep", log_dir=str(log_dir)),
        safety=dataclasses.replace(config.safety, max_tilt_deg=EXPERIMENT_MAX_TILT_DEG),
        reference=reference_config(spec.reference, offset),
    )
    return loop, emulator, offset


def _floats(row: dict[str, str], names: tuple[str, ...]) -> FloatArray:
    return np.array([float(row[n]) if row.get(n) not in (None, "") else math.nan for n in names])


def _one_row_per_stamp(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """One daemon row per vehicle state (by ``stamp_ms``), preferring a commanding row.

    The daemon logs a row per tick; while it waits or has handed the vehicle over it may log
    the same state several times, and its flight time ``t_s`` then stands still, so the
    vehicle stamp is the time axis.
    """
    chosen: dict[str, dict[str, str]] = {}
    for row in rows:
        stamp = row["stamp_ms"]
        if stamp not in chosen or (
            row["verdict"] == "command" and chosen[stamp]["verdict"] != "command"
        ):
            chosen[stamp] = row
    return sorted(chosen.values(), key=lambda r: float(r["stamp_ms"]))


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


class LossWatcher:
    """Follows the emulator's CSV log as it grows and tells when the vehicle is lost.

    Only the tilt criterion is watched here (roll or pitch beyond LOST_TILT_DEG); the
    record applies the full :func:`is_lost` afterwards.
    """

    def __init__(self, path: Path):
        self._path = path
        self._file: TextIO | None = None
        self._columns: tuple[int, int] | None = None
        self._partial = ""

    def lost(self) -> bool:
        """Whether a row logged since the last call shows a tilt beyond the limit."""
        if self._file is None:
            if not self._path.exists():
                return False
            self._file = self._path.open(encoding="utf-8")
        chunk = self._partial + self._file.read()
        lines = chunk.split("\n")
        self._partial = lines.pop()
        limit = math.radians(LOST_TILT_DEG)
        for line in lines:
            cells = line.split(",")
            if self._columns is None:
                self._columns = (cells.index("phi_rad"), cells.index("theta_rad"))
                continue
            phi, theta = (float(cells[i]) for i in self._columns)
            if not (abs(phi) <= limit and abs(theta) <= limit):
                return True
        return False

    def close(self) -> None:
        """Close the log."""
        if self._file is not None:
            self._file.close()


class MavlinkBackend:
    """Flies each spec over UDP with the emulator and the daemon as child processes.

    Args:
        python: interpreter used for both processes.
        timeout_s: wall-time limit of one flight, s.
        clock: monotonic seconds (wall-time report only).
    """

    name = "mavlink"

    def __init__(
        self,
        python: str = sys.executable,
        timeout_s: float = 300.0,
        clock: Callable[[], float] = time.perf_counter,
    ):
        self.python = python
        self.timeout_s = timeout_s
        self._clock = clock

    def fly(self, spec: FlightSpec) -> FlightRecord:
        """Fly ``spec`` over the real loop.

        Raises:
            UnsupportedFlightError: the emulator cannot start in the flight's initial state.
            LoopError: a process failed or timed out.
        """
        started = self._clock()
        with tempfile.TemporaryDirectory(prefix="offboard-exp-") as tmp:
            work = Path(tmp)
            config, emulator, offset = loop_config(spec, work / "logs")
            config_path = write_config(config, work / "config.yaml")
            emulator_path = write_config(emulator, work / "emulator.yaml")
            emu_csv = work / "emulator.csv"
            try:
                with sitl_processes(
                    config_path,
                    work,
                    emulator_config_path=emulator_path,
                    # Half a period short of the end: the last tick is t = duration - Ts.
                    duration_s=round(spec.duration_s - 0.5 * spec.period_s, 6),
                    max_wall_s=round(self.timeout_s, 1),
                    emulator_args=("--log", str(emu_csv)),
                    daemon_args=(*DAEMON_ARGS, "--log-dir", str(work / "logs")),
                    capture_daemon_stdout=False,
                    start_timeout_s=PORT_WAIT_S,
                    python=self.python,
                ) as sitl:
                    code = self._watch(sitl.daemon, emu_csv)
            except SitlError as err:
                raise LoopError(f"{spec.key}: {err}") from err
            if code != 0:
                tail = (work / "daemon.err").read_text(encoding="utf-8")[-800:]
                raise LoopError(f"{spec.key}: daemon exit {code}: {tail}")
            logs = sorted((work / "logs").glob("flight-*.csv"))
            if not logs:
                raise LoopError(f"{spec.key}: the daemon wrote no flight log")
            daemon_rows = read_flight_log(logs[-1], allow_empty=True)
            record = self._record(spec, daemon_rows, _read_csv(emu_csv), offset)
        return dataclasses.replace(record, wall_time_s=self._clock() - started)

    def _watch(self, daemon: subprocess.Popen[str], emulator_log: Path) -> int:
        """Wait for the daemon to end its flight; stop it early once the vehicle is lost
        (watching the emulator's true-state log, every WATCH_PERIOD_S), so a lost flight
        does not fly on. Returns the daemon's exit code."""
        watcher = LossWatcher(emulator_log)
        deadline = time.monotonic() + self.timeout_s + 30.0
        try:
            while True:
                try:
                    return daemon.wait(WATCH_PERIOD_S)
                except subprocess.TimeoutExpired:
                    pass
                if watcher.lost() or time.monotonic() > deadline:
                    daemon.terminate()
                    return daemon.wait(30.0)
        finally:
            watcher.close()

    def _record(
        self,
        spec: FlightSpec,
        daemon_rows: list[dict[str, str]],
        emulator_rows: list[dict[str, str]],
        offset: FloatArray,
    ) -> FlightRecord:
        """A FlightRecord in the spec's frame (translated back) from the two CSV logs."""
        shift = np.zeros(N_STATES)
        shift[[X, Y, Z]] = offset
        true_by_ms: dict[int, tuple[FloatArray, FloatArray]] = {}
        for row in emulator_rows:
            ms = round(float(row["time_s"]) * 1000.0)
            omega = _floats(row, tuple(f"omega{i}_rad_s" for i in range(1, 5)))
            true_by_ms[ms] = (_floats(row, MODEL_STATE_COLUMNS) - shift, omega)
        nominal = VehicleParams.from_config(spec.config.vehicle)
        hover = np.full(4, nominal.hover_speed_rad_s)
        initial = (np.asarray(spec.initial_state, dtype=float), hover)
        recorder = RecordBuilder(spec, self.name)
        lost_at: float | None = None
        last_command = hover
        rows = _one_row_per_stamp(daemon_rows)
        # The flight starts at the first commanded tick (the emulator's clock ran while the
        # daemon streamed idle commands and armed the frozen vehicle); its physics, gusts
        # included, start there too.
        first = next((i for i, r in enumerate(rows) if r["verdict"] == "command"), len(rows))
        origin_ms = int(rows[first]["stamp_ms"]) if first < len(rows) else 0
        for row in rows[first:]:
            stamp_ms = int(row["stamp_ms"])
            t = (stamp_ms - origin_ms) / 1000.0
            if t >= spec.duration_s - 1e-9:
                break
            found = true_by_ms.get(stamp_ms)
            if found is None:
                # t = 0 is not in the emulator's log (it logs after each physics step).
                found = initial if t == 0 else (model_state(row) - shift, last_command)
            state, omega = found
            ref = model_reference(row)
            ref[0:3] -= offset
            command = motor_speeds(row)
            if command is None or np.any(np.isnan(command)):
                command = last_command
            last_command = command
            recorder.add(
                t,
                state,
                ref,
                command,
                omega,
                row["rung"] if row["verdict"] == "command" else row["verdict"],
                float(row["solve_ms"] or 0.0) / 1000.0,
                float(row["command_latency_ms"] or 0.0) / 1000.0,
            )
            if is_lost(state, ref):
                lost_at = t
                break
        true = true_params(nominal, spec.scales)
        return recorder.record(lost_at, true.u_max_rad_s, wall_time_s=0.0)


__all__ = [
    "LoopError",
    "MavlinkBackend",
    "UnsupportedFlightError",
    "config_mapping",
    "loop_config",
    "reference_config",
]
