"""Who flies a :class:`~sim.experiments.flights.FlightSpec`: the swappable flight backend.

:class:`InProcessBackend` runs controller and plant in this process, tick by tick (fast,
deterministic); it is the one in-process closed loop (controller + RK4 plant), flown by the
experiments, ``offboard demo --in-process``, ``offboard bench`` and the tests. A MAVLink
backend (emulator + daemon over UDP) implements the same :class:`FlightBackend` protocol, so
every experiment, metric and figure is the same whichever backend flew it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from offboard.core.control.flight import make_flight_controller
from offboard.core.model import FloatArray, VehicleParams
from offboard.core.reference import preview
from offboard.errors import OffboardError
from sim.experiments.flights import FlightRecord, FlightSpec, RecordBuilder, is_lost
from sim.plant import Plant, true_params

LostPredicate = Callable[[FloatArray, FloatArray], bool]
"""Whether a flight is lost, from the true state (12, model frame) and the reference row (6)."""


class UnsupportedFlightError(OffboardError):
    """A backend cannot fly this flight (the runner skips it and says so)."""


class FlightBackend(Protocol):
    """Flies a spec and returns what happened."""

    name: str

    def fly(self, spec: FlightSpec) -> FlightRecord:
        """Fly ``spec`` to its end (or until the vehicle is lost).

        Raises:
            UnsupportedFlightError: this backend cannot fly the spec.
        """
        ...


class InProcessBackend:
    """Controller and RK4 plant in this process; the controller sees ``plant.measure()``.

    Args:
        clock: monotonic seconds, used only to time the controller's steps.
        lost: when the flight stops early (default :func:`~sim.experiments.flights.is_lost`);
            the tick that is lost is recorded, then the flight ends.
    """

    name = "in-process"

    def __init__(
        self, clock: Callable[[], float] = time.perf_counter, lost: LostPredicate = is_lost
    ):
        self._clock = clock
        self._lost = lost

    def fly(self, spec: FlightSpec) -> FlightRecord:
        """Fly ``spec``: each tick the controller gets the measured state and the preview, its
        command is held for one period Ts (zero-order hold)."""
        started = self._clock()
        config = spec.config
        period = spec.period_s
        nominal = VehicleParams.from_config(config.vehicle)
        true = true_params(nominal, spec.scales)
        hover = np.full(4, nominal.hover_speed_rad_s)
        plant = Plant(
            true,
            np.asarray(spec.initial_state, dtype=float),
            spec.plant_options,
            omega_rad_s=hover,
        )
        controller = make_flight_controller(config, time.perf_counter)
        controller.reset(plant.measure(), hover, 0.0)
        ticks = round(spec.duration_s / period)
        recorder = RecordBuilder(spec, self.name)
        lost_at: float | None = None
        for k in range(ticks):
            t = k * period
            true_state = plant.state.copy()
            ref_now = spec.reference.sample(np.array([t]))[0]
            rotor = plant.omega_rad_s.copy()
            measured = plant.measure()
            # The plant's state is current (age 0); the command acts after the delay estimate.
            r = preview(spec.reference, t + controller.lead_s(0.0), period, controller.horizon)
            t0 = self._clock()
            result = controller.step(measured, r, 0.0, t)
            step_s = self._clock() - t0
            recorder.add(
                t,
                true_state,
                ref_now,
                np.asarray(result.u, dtype=float),
                rotor,
                result.status.value,
                result.solve_time_s,
                step_s,
            )
            if self._lost(true_state, ref_now):
                lost_at = t
                break
            plant.advance(result.u, period)
        return recorder.record(lost_at, true.u_max_rad_s, self._clock() - started)


__all__ = ["FlightBackend", "InProcessBackend", "LostPredicate", "UnsupportedFlightError"]
