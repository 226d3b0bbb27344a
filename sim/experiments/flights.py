"""What one experiment flight is (:class:`FlightSpec`) and what it records (:class:`FlightRecord`).

Both are frozen. A spec names everything a backend needs to fly it: the configuration (which
also selects the controller), how the true vehicle differs from the configured one, plant
options (wind, noise, lag, delay), the initial state, the reference and the duration. A
record holds per-tick arrays in the model frame (world NWU, body FLU, SI units).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from offboard.config import Config
from offboard.core.model import OUTPUT_STATE_INDEX, PHI, THETA, FloatArray, Z
from offboard.core.reference import Reference
from sim.plant import ParamScales, PlantOptions

LOST_TILT_DEG = 85.0
"""A flight is lost once roll or pitch exceed this (deg)."""
LOST_ALTITUDE_ERROR_M = 50.0
"""... or once its altitude is this far from the reference (m). Horizontal distance is not a
criterion: the PID stabiliser does not control x and y, and drifts by design."""


@dataclass(frozen=True)
class StepAxis:
    """A step response to evaluate on one output.

    Attributes:
        output: index in y = [x, y, z, phi, theta, psi].
        at_s: time of the step, s.
        initial: the output's value before the step (m or rad).
        target: the step's target (m or rad).
        until_s: end of the evaluation window, s (inf: end of the flight).
    """

    output: int
    at_s: float
    initial: float
    target: float
    until_s: float = math.inf


@dataclass(frozen=True)
class FlightSpec:
    """One flight of an experiment.

    Attributes:
        key: unique name, also the cache key (flights shared by experiments fly once).
        label: legend label (e.g. ``MPC N=30``).
        config: configuration; ``config.controller`` selects the controller, and its
            ``vehicle`` section is what the controller believes.
        initial_state: model-frame 12-vector at t = 0.
        reference: the output reference (a pure function of time).
        duration_s: flight length, s.
        scales: how the true vehicle differs from ``config.vehicle``.
        plant_options: wind, noise, motor lag, input delay, ground contact of the plant.
        step_axes: step responses to evaluate.
        rms_after_s: the tracking RMS is taken over t >= this, s.
    """

    key: str
    label: str
    config: Config
    initial_state: tuple[float, ...]
    reference: Reference
    duration_s: float
    scales: ParamScales = field(default_factory=ParamScales)
    plant_options: PlantOptions = field(default_factory=lambda: PlantOptions(ground=False))
    step_axes: tuple[StepAxis, ...] = ()
    rms_after_s: float = 0.0

    @property
    def period_s(self) -> float:
        """Control period Ts, s."""
        return self.config.mpc.period_s


@dataclass(frozen=True)
class FlightRecord:
    """What a backend recorded while flying a :class:`FlightSpec`.

    Attributes:
        spec: the flight.
        backend: name of the backend that flew it (``in-process``, ``mavlink``).
        time_s: tick times t_k, s (K).
        state: true state xi(t_k) (K x 12).
        reference: reference y_r(t_k) (K x 6).
        command_rad_s: commanded rotor speeds over [t_k, t_k + Ts] (K x 4), rad/s.
        rotor_rad_s: actual rotor speeds at t_k (after saturation and lag) (K x 4), rad/s.
        status: controller status per tick (K).
        solve_time_s: QP solve time per tick (K), s (0 for direct laws).
        step_time_s: wall time of the whole controller step per tick (K), s.
        lost_at_s: time at which the flight was declared lost, or None.
        u_max_rad_s: the true per-motor upper limits, rad/s.
        wall_time_s: wall time the flight took, s.
    """

    spec: FlightSpec
    backend: str
    time_s: FloatArray
    state: FloatArray
    reference: FloatArray
    command_rad_s: FloatArray
    rotor_rad_s: FloatArray
    status: tuple[str, ...]
    solve_time_s: FloatArray
    step_time_s: FloatArray
    lost_at_s: float | None
    u_max_rad_s: FloatArray
    wall_time_s: float

    @property
    def outputs(self) -> FloatArray:
        """Measured true outputs y = [x, y, z, phi, theta, psi] per tick (K x 6)."""
        return self.state[:, list(OUTPUT_STATE_INDEX)]


class RecordBuilder:
    """Collects a flight tick by tick, then freezes it into a :class:`FlightRecord`.

    What both backends share: each tick adds one row to every per-tick array, so the arrays
    always have the same length K.

    Args:
        spec: the flight being flown.
        backend: name of the backend flying it.
    """

    def __init__(self, spec: FlightSpec, backend: str):
        self.spec = spec
        self.backend = backend
        self._time_s: list[float] = []
        self._state: list[FloatArray] = []
        self._reference: list[FloatArray] = []
        self._command: list[FloatArray] = []
        self._rotor: list[FloatArray] = []
        self._status: list[str] = []
        self._solve_s: list[float] = []
        self._step_s: list[float] = []

    def add(
        self,
        time_s: float,
        state: FloatArray,
        reference: FloatArray,
        command_rad_s: FloatArray,
        rotor_rad_s: FloatArray,
        status: str,
        solve_time_s: float,
        step_time_s: float,
    ) -> None:
        """Append tick t_k (s): true state (12), reference (6), commanded and actual rotor
        speeds (4, rad/s), controller status, QP solve and controller step wall times (s)."""
        self._time_s.append(time_s)
        self._state.append(state)
        self._reference.append(reference)
        self._command.append(command_rad_s)
        self._rotor.append(rotor_rad_s)
        self._status.append(status)
        self._solve_s.append(solve_time_s)
        self._step_s.append(step_time_s)

    def record(
        self, lost_at_s: float | None, u_max_rad_s: FloatArray, wall_time_s: float
    ) -> FlightRecord:
        """The ticks so far as a record; ``lost_at_s`` (s) or None, the true per-motor upper
        limits (rad/s) and the flight's wall time (s)."""
        return FlightRecord(
            spec=self.spec,
            backend=self.backend,
            time_s=np.asarray(self._time_s),
            state=np.asarray(self._state),
            reference=np.asarray(self._reference),
            command_rad_s=np.asarray(self._command),
            rotor_rad_s=np.asarray(self._rotor),
            status=tuple(self._status),
            solve_time_s=np.asarray(self._solve_s),
            step_time_s=np.asarray(self._step_s),
            lost_at_s=lost_at_s,
            u_max_rad_s=u_max_rad_s,
            wall_time_s=wall_time_s,
        )


def is_lost(state: FloatArray, reference_row: FloatArray) -> bool:
    """Whether the vehicle is lost: non-finite, tilted past 85 deg, or 50 m off in altitude."""
    if not np.all(np.isfinite(state)):
        return True
    tilt = math.degrees(max(abs(float(state[PHI])), abs(float(state[THETA]))))
    return tilt > LOST_TILT_DEG or abs(float(state[Z] - reference_row[2])) > LOST_ALTITUDE_ERROR_M


__all__ = ["FlightRecord", "FlightSpec", "RecordBuilder", "StepAxis", "is_lost"]
