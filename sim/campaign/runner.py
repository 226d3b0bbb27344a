"""Fly a chunk of campaign flights: one batched plant, the MPCs batched, one controller each.

Each flight of the chunk has its own controller behind today's interface
(:func:`offboard.core.control.flight.make_flight_controller`: the MPC, PID or backstepping);
the plants of the whole chunk advance together in one :class:`~sim.campaign.batch_plant.BatchPlant`,
and the MPC flights of one configuration (``estimates: config``) and one reference step
together in a :class:`~offboard.core.control.batch.BatchMPC`, which flies each tick that is
not the common one (relaxed, shifted, LQR, a refused state) through the flight's own
controller.
The closed loop is :class:`sim.experiments.backend.InProcessBackend`'s: each tick the
controller gets the measured state and the preview from ``t + lead``, its command is held
for one period; a flight is lost (and stops) once the true state is not finite, roll or
pitch exceed the spec's tilt or the altitude is too far from the reference.

What costs per tick is kept out of the per-flight loop: previews are rows of a table sampled
once per chunk, the loss test and the metrics are numpy over the batch. Controllers are
built once per configuration and worker and reused (:class:`ControllerPool`; a reset
controller flies as a new one, which the tests check); their clock reads 0, so no solve is
ever cut by the wall-clock deadline and a flight is the same however loaded the machine is.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from offboard.config import Config
from offboard.core.control.base import ControlInputError, ControlStatus
from offboard.core.control.batch import BatchMPC, batchable
from offboard.core.control.flight import FlightController, make_flight_controller
from offboard.core.control.mpc import MPC, MPCParts
from offboard.core.model import N_INPUTS, PHI, THETA, FloatArray, X, Y, Z
from sim.campaign.batch_plant import BatchPlant
from sim.campaign.flights import CampaignFlight, References, campaign_flight
from sim.campaign.spec import PARAMETER_NAMES, CampaignSpec

POOL_CAPACITY = 500
"""Idle controllers a pool keeps (each MPC holds about 0.9 MB): one default chunk's, which
the next chunk of the same spec takes again, so a worker holds about one chunk's."""
PARTS_CAPACITY = 16
"""Configurations whose shared MPC parts a pool keeps (the most recently built)."""
Tracer = Callable[[int, FloatArray, list[ControlStatus | None]], None]
"""What :func:`fly_chunk` reports each tick to a tracer: tick, commands, statuses."""
_RESULT_FLOATS = (
    "lost_at_s",
    "tracking_rms_m",
    "z_rms_m",
    "peak_tilt_deg",
    "final_error_m",
)


def _zero_clock() -> float:
    """The controllers' clock in campaigns: solve times read 0 (no wall-clock deadline)."""
    return 0.0


class ControllerPool:
    """Controllers by configuration, built once and reused after a reset (thread-safe).

    The MPCs of one configuration share its model, condensed prediction and LQR
    (:class:`~offboard.core.control.mpc.MPCParts`, read-only): the first is built whole,
    the others from its parts (a third of the time; the same controller bit for bit).

    Args:
        capacity: idle controllers kept at most; past it a returned one is dropped.
    """

    def __init__(self, capacity: int = POOL_CAPACITY):
        self._capacity = capacity
        self._idle: dict[Config, list[FlightController]] = {}
        self._count = 0
        self._parts: dict[Config, MPCParts] = {}
        self._lock = threading.Lock()
        self.built = 0
        """Controllers built so far."""

    def take(self, config: Config) -> FlightController:
        """An idle controller of ``config``, or a new one."""
        with self._lock:
            idle = self._idle.get(config)
            if idle:
                self._count -= 1
                return idle.pop()
            self.built += 1
            parts = self._parts.get(config)
        if parts is None:
            controller = make_flight_controller(config, _zero_clock)
            if isinstance(controller.controller, MPC):
                self._keep_parts(controller.controller.shared_parts())
            return controller
        return make_flight_controller(
            config, _zero_clock, MPC(config, clock=_zero_clock, parts=parts)
        )

    def _keep_parts(self, parts: MPCParts) -> None:
        with self._lock:
            self._parts.pop(parts.config, None)
            self._parts[parts.config] = parts
            while len(self._parts) > PARTS_CAPACITY:
                del self._parts[next(iter(self._parts))]

    def give(self, config: Config, controller: FlightController) -> None:
        """Return a controller for reuse."""
        with self._lock:
            if self._count >= self._capacity:
                return
            self._idle.setdefault(config, []).append(controller)
            self._count += 1


@dataclass(frozen=True)
class ChunkResult:
    """What a chunk of flights gave, one entry per flight, in the order flown.

    Attributes:
        columns: result columns (see :func:`result_columns`), each a list of B values.
        ticks: controller ticks flown in all.
    """

    columns: dict[str, list[float | int | str | bool]]
    ticks: int


def result_columns() -> tuple[str, ...]:
    """The columns of a chunk's results, in order."""
    return (
        "index",
        "sample",
        "reference",
        "controller",
        "survived",
        *_RESULT_FLOATS,
        "degraded_ticks",
        *(f"p_{n}" for n in PARAMETER_NAMES),
    )


class _Previews:
    """Reference tables per (reference, lead, horizon): preview at tick k = rows k+1..k+N."""

    def __init__(self, spec: CampaignSpec, references: References):
        self._spec = spec
        self._refs = references.references
        self._tables: dict[tuple[int, float, int], FloatArray] = {}
        times = spec.period_s * np.arange(spec.ticks, dtype=float)
        self.now = [np.ascontiguousarray(r.sample(times)) for r in self._refs]
        """Reference rows at each tick, per reference (K x 6)."""

    def table(self, reference: int, lead_s: float, horizon: int) -> FloatArray:
        key = (reference, lead_s, horizon)
        table = self._tables.get(key)
        if table is None:
            n = self._spec.ticks + horizon + 1
            times = lead_s + self._spec.period_s * np.arange(n, dtype=float)
            table = np.ascontiguousarray(self._refs[reference].sample(times))
            self._tables[key] = table
        return table


def fly_chunk(
    spec: CampaignSpec,
    indices: Sequence[int],
    pool: ControllerPool,
    references: References | None = None,
    *,
    batched: bool = True,
    trace: Tracer | None = None,
) -> ChunkResult:
    """Fly the flights ``indices`` of ``spec`` together; their results in that order.

    ``batched``: step the MPC flights of one configuration and reference together
    (:class:`~offboard.core.control.batch.BatchMPC`; False: every flight by itself, the
    same flights). ``trace`` is called after every tick's controllers with the tick number,
    the commands ``(B, 4)`` and each flight's status (None: not flown that tick).
    """
    refs = references if references is not None else References(spec)
    flights = [campaign_flight(spec, i, refs) for i in indices]
    n = len(flights)
    period, ticks = spec.period_s, spec.ticks
    hover = np.array([np.full(N_INPUTS, f.nominal.hover_speed_rad_s) for f in flights])
    plant = BatchPlant(
        [f.true for f in flights],
        np.array([f.initial_state for f in flights]),
        [f.options for f in flights],
        omega_rad_s=hover,
    )
    controllers = [pool.take(f.config) for f in flights]
    measured = plant.measure()
    previews = _Previews(spec, refs)
    tables = []
    for i, (f, c) in enumerate(zip(flights, controllers, strict=True)):
        c.reset(measured[i], hover[i], 0.0)
        tables.append(previews.table(f.reference_index, c.lead_s(0.0), c.horizon))
    now_rows = np.stack([previews.now[f.reference_index] for f in flights], axis=1)  # K, B, 6
    horizons = [c.horizon for c in controllers]
    steps = [c.step for c in controllers]
    batches = _batches(spec, flights, controllers, tables) if batched else []
    in_batch = {int(i) for b in batches for i in b.members}
    commands = hover.copy()
    active = [i for i in range(n) if i not in in_batch]
    alive = np.ones(n, dtype=bool)
    lost_at = np.full(n, math.nan)
    degraded = np.zeros(n, dtype=np.int64)
    sq_window, z_window, n_window = np.zeros(n), np.zeros(n), np.zeros(n)
    sq_all, z_all = np.zeros(n), np.zeros(n)
    peak_tilt, final_error = np.zeros(n), np.zeros(n)
    flown = np.zeros(n)
    tilt_limit = math.radians(spec.survival_tilt_deg)
    good = (ControlStatus.OPTIMAL, ControlStatus.DIRECT)
    total_ticks = 0
    for k in range(ticks):
        t = k * period
        state = plant.state
        ref_now = now_rows[k]
        err = state[:, [X, Y, Z]] - ref_now[:, 0:3]
        sq = np.sum(err**2, axis=1)
        tilt = np.maximum(np.abs(state[:, PHI]), np.abs(state[:, THETA]))
        finite = np.all(np.isfinite(state), axis=1)
        # Lost flights stop; the tick they are lost on is still counted (as the backend does).
        lost_now = alive & ~(
            finite & (tilt <= tilt_limit) & (np.abs(err[:, 2]) <= spec.lost_altitude_error_m)
        )
        record = alive
        sq_all += np.where(record, sq, 0.0)
        z_all += np.where(record, err[:, 2] ** 2, 0.0)
        if t >= spec.rms_after_s:
            sq_window += np.where(record, sq, 0.0)
            z_window += np.where(record, err[:, 2] ** 2, 0.0)
            n_window += record
        flown += record
        peak_tilt = np.where(record, np.maximum(peak_tilt, tilt), peak_tilt)
        final_error = np.where(record, np.sqrt(sq), final_error)
        if np.any(lost_now):
            lost_at[lost_now] = t
            alive &= ~lost_now
            active = [i for i in active if alive[i]]
            batches = _still_flying(batches, alive)
        if not active and not batches:
            break
        measured = plant.measure()
        statuses: list[ControlStatus | None] = [None] * n
        for b in batches:
            tick = b.mpc.step(measured[b.members], b.table[k + 1 : k + 1 + b.horizon], t)
            commands[b.members] = tick.u
            degraded[b.members] += tick.degraded
            if trace is not None:
                for i, status in zip(b.members, tick.status, strict=True):
                    statuses[i] = status
            if np.any(tick.failed):
                lost_at[b.members[tick.failed]] = t
                alive[b.members[tick.failed]] = False
        if batches:
            batches = _still_flying(batches, alive)
        for i in active:
            try:
                result = steps[i](measured[i], tables[i][k + 1 : k + 1 + horizons[i]], 0.0, t)
            except ControlInputError:
                lost_at[i], alive[i] = t, False
                continue
            commands[i] = result.u
            statuses[i] = result.status
            if result.status not in good:
                degraded[i] += 1
        if trace is not None:
            trace(k, commands.copy(), statuses)
        active = [i for i in active if alive[i]]
        total_ticks += len(active) + sum(len(b.members) for b in batches)
        plant.advance(commands, period)
    for f, c in zip(flights, controllers, strict=True):
        if spec.controllers[f.controller_index].estimates == "config":  # else one per flight
            pool.give(f.config, c)
    return ChunkResult(
        _columns(spec, flights, lost_at, sq_window, z_window, n_window, sq_all, z_all, flown,
                 peak_tilt, final_error, degraded),
        total_ticks,
    )  # fmt: skip


class _Batch:
    """Flights of one configuration and one reference stepped together (same preview table).

    Attributes:
        members: their positions in the chunk.
        mpc: their controllers, batched.
        table: their reference table; horizon: its rows per preview.
    """

    def __init__(self, members: list[int], mpc: BatchMPC, table: FloatArray, horizon: int):
        self.members = np.array(members, dtype=np.intp)
        self.mpc = mpc
        self.table = table
        self.horizon = horizon


def _batches(
    spec: CampaignSpec,
    flights: Sequence[CampaignFlight],
    controllers: Sequence[FlightController],
    tables: Sequence[FloatArray],
) -> list[_Batch]:
    """The chunk's MPC flights that keep their config's estimates, grouped by configuration
    and reference; the other flights step one by one (``estimates: truth`` gives each flight
    its own configuration: a batch of one costs more than the flight alone).

    Whether a flight is batched depends on the flight alone, never on the chunk: batched
    arithmetic rounds otherwise, and a flight's result must not depend on the chunk that
    flies it (so a batchable flight is batched even when it is its batch's only one)."""
    groups: dict[tuple[Config, int], list[int]] = {}
    for i, f in enumerate(flights):
        own = spec.controllers[f.controller_index].estimates == "config"
        if own and batchable(f.config):
            groups.setdefault((f.config, f.reference_index), []).append(i)
    return [
        _Batch(m, BatchMPC([controllers[i] for i in m]), tables[m[0]], controllers[m[0]].horizon)
        for m in groups.values()
    ]


def _still_flying(batches: list[_Batch], alive: np.ndarray) -> list[_Batch]:
    """The batches without their lost flights (and without batches left empty)."""
    out = []
    for b in batches:
        kept = alive[b.members]
        if not np.all(kept):
            b.mpc.keep(kept)
            b.members = b.members[kept]
        if len(b.members):
            out.append(b)
    return out


def _columns(
    spec: CampaignSpec,
    flights: Sequence[CampaignFlight],
    lost_at: FloatArray,
    sq_window: FloatArray,
    z_window: FloatArray,
    n_window: FloatArray,
    sq_all: FloatArray,
    z_all: FloatArray,
    flown: FloatArray,
    peak_tilt: FloatArray,
    final_error: FloatArray,
    degraded: np.ndarray,
) -> dict[str, list[float | int | str | bool]]:
    """The result columns (RMS over the window, or over the whole flight when it was lost
    before the window began, as :func:`sim.experiments.metrics.flight_metrics`)."""
    has_window = n_window > 0
    count = np.where(has_window, n_window, np.maximum(flown, 1.0))
    rms = np.sqrt(np.where(has_window, sq_window, sq_all) / count)
    z_rms = np.sqrt(np.where(has_window, z_window, z_all) / count)
    cols: dict[str, list[float | int | str | bool]] = {
        "index": [f.index for f in flights],
        "sample": [f.sample for f in flights],
        "reference": [spec.references[f.reference_index].name for f in flights],
        "controller": [spec.controllers[f.controller_index].name for f in flights],
        "survived": [bool(v) for v in np.isnan(lost_at)],
        "lost_at_s": [float(v) for v in lost_at],
        "tracking_rms_m": [float(v) for v in rms],
        "z_rms_m": [float(v) for v in z_rms],
        "peak_tilt_deg": [math.degrees(float(v)) for v in peak_tilt],
        "final_error_m": [float(v) for v in final_error],
        "degraded_ticks": [int(v) for v in degraded],
    }
    for name in PARAMETER_NAMES:
        cols[f"p_{name}"] = [float(dict(f.values)[name]) for f in flights]
    return cols


__all__ = ["ChunkResult", "ControllerPool", "fly_chunk", "result_columns"]
