"""The batched MPC (offboard/core/control/batch.py) flies the same flights as the per-flight
path: one chunk flown by ``fly_chunk`` batched and one by one, compared tick by tick.

Batched products sum in another order than the per-flight ones (a few ulps a tick), and a
closed loop carries such differences on: flights that settle keep them below 1e-9 rad/s; a
flight that oscillates (a large unmodelled delay) amplifies them as it amplifies any
rounding. There the per-flight path differs from itself as much when its measured states are
moved by two ulps, and that is the yardstick the degraded spec is held to.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
import pytest
import yaml

from offboard.config import profile_config
from offboard.core.control.base import ControlStatus
from offboard.core.control.batch import BatchError, BatchMPC
from offboard.core.control.flight import FlightController, make_flight_controller
from offboard.core.control.mpc import MPC
from offboard.core.model import PSI, FloatArray, Z
from offboard.errors import ConfigError
from sim.campaign.batch_plant import BatchPlant
from sim.campaign.runner import ChunkResult, ControllerPool, _zero_clock, fly_chunk
from sim.campaign.spec import CampaignSpec, ControllerSpec, spec_from_text

Trace = list[tuple[FloatArray, list[ControlStatus | None]]]

STABLE = {
    "name": "batch-stable",
    "seed": 5,
    "samples": 8,
    "duration_s": 6.0,
    "references": [{"step": {"axis": "x", "size_m": 10.0}}, {"helix": {}}],
    "controllers": [
        {"name": "flight", "profile": "flight"},
        {"name": "pid", "controller": "pid"},
        {"name": "backstepping", "controller": "backstepping"},
    ],
    "parameters": {
        "input_delay_s": {"uniform": [0.0, 0.01]},
        "motor_time_constant_s": {"uniform": [0.0, 0.01]},
        "mass_scale": {"uniform": [0.95, 1.05]},
    },
}

PAPER = {
    "name": "batch-paper",
    "seed": 7,
    "samples": 8,
    "duration_s": 3.0,
    "references": [{"step": {"axis": "x", "size_m": 10.0}}, {"helix": {}}],
    "controllers": [{"name": "paper", "profile": "paper"}],
    "parameters": {
        "mass_scale": {"uniform": [0.95, 1.05]},
        "yaw_deg": {"uniform": [-180.0, 180.0]},
    },
}

DEGRADED = {
    "name": "batch-degraded",
    "seed": 3,
    "samples": 6,
    "duration_s": 5.0,
    "survival_tilt_deg": 35.0,
    "references": [{"step": {"axis": "x", "size_m": 10.0}}, {"helix": {}}],
    "controllers": [
        {"name": "flight", "profile": "flight"},
        {"name": "pid", "controller": "pid"},
        {"name": "backstepping", "controller": "backstepping"},
    ],
    "parameters": {
        "input_delay_s": {"uniform": [0.0, 0.12]},
        "motor_time_constant_s": {"uniform": [0.0, 0.06]},
        "mass_scale": {"uniform": [0.9, 1.1]},
        "yaw_deg": {"uniform": [-180.0, 180.0]},
    },
}


def _degraded_spec() -> CampaignSpec:
    """Large delays (relaxed QPs, lost flights), a solver starved of iterations (shifted
    plans, the LQR) and a watchdog with tight bounds (divergence trips)."""
    spec = spec_from_text(yaml.safe_dump(DEGRADED))
    base = spec.controllers[0].config
    starved = base.replace(solver=dataclasses.replace(base.solver, iteration_limit=3))
    safety = dataclasses.replace(
        base.safety,
        divergence_enabled=True,
        divergence_position_m=0.05,
        divergence_attitude_deg=1.0,
    )
    watched = base.replace(safety=safety)
    extra = (ControllerSpec("starved", starved), ControllerSpec("watched", watched))
    return dataclasses.replace(spec, controllers=spec.controllers + extra)


def _fly(spec: CampaignSpec, batched: bool) -> tuple[ChunkResult, Trace]:
    trace: Trace = []

    def record(_k: int, commands: FloatArray, statuses: list[ControlStatus | None]) -> None:
        trace.append((commands, list(statuses)))

    result = fly_chunk(
        spec, list(range(spec.flights)), ControllerPool(), batched=batched, trace=record
    )
    return result, trace


def _deviation(a: Trace, b: Trace) -> float:
    """Largest command difference over every tick and flight, rad/s."""
    assert len(a) == len(b)
    return max(float(np.max(np.abs(x - y))) for (x, _), (y, _) in zip(a, b, strict=True))


def _same_statuses(a: Trace, b: Trace) -> None:
    for k, ((_, x), (_, y)) in enumerate(zip(a, b, strict=True)):
        assert x == y, f"tick {k}"


def _same_results(a: ChunkResult, b: ChunkResult, tolerance: float) -> None:
    assert a.ticks == b.ticks
    for name, values in a.columns.items():
        for u, v in zip(values, b.columns[name], strict=True):
            if isinstance(u, float) and isinstance(v, float):
                assert (math.isnan(u) and math.isnan(v)) or u == pytest.approx(v, abs=tolerance)
            else:
                assert u == v, name


@pytest.fixture
def per_flight_mpc_ticks(monkeypatch: pytest.MonkeyPatch) -> Counter[str]:
    """Counts the ticks the per-flight FlightController.step flies, MPC or not."""
    counts: Counter[str] = Counter()
    step = FlightController.step

    def counted(self: FlightController, *args: object, **kwargs: object) -> object:
        counts[type(self.controller).__name__] += 1
        return step(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(FlightController, "step", counted)
    return counts


def test_settling_flights_batched_equal_the_per_flight_ones_to_1e9(
    per_flight_mpc_ticks: Counter[str],
) -> None:
    spec = spec_from_text(yaml.safe_dump(STABLE))
    alone, alone_trace = _fly(spec, batched=False)
    mpc_ticks = per_flight_mpc_ticks["MPC"]
    per_flight_mpc_ticks.clear()
    batched, batched_trace = _fly(spec, batched=True)
    assert _deviation(alone_trace, batched_trace) <= 1e-9
    _same_statuses(alone_trace, batched_trace)
    _same_results(alone, batched, 1e-9)
    # The batch flew the MPC ticks (none went per flight); PID and backstepping did not.
    assert mpc_ticks > 0
    assert per_flight_mpc_ticks["MPC"] == 0
    assert per_flight_mpc_ticks["PIDStabiliser"] > 0
    assert per_flight_mpc_ticks["Backstepping"] > 0


def _as_rounding_allows(
    spec: CampaignSpec, monkeypatch: pytest.MonkeyPatch, counts: Counter[str]
) -> tuple[ChunkResult, Trace, int, int]:
    """Fly ``spec`` per flight and batched: statuses and survival equal, commands as close
    as the per-flight path is to itself with its measured states moved by two ulps (x30).

    Returns:
        The per-flight results and trace, its MPC ticks, and the batch's per-flight ones.
    """
    alone, alone_trace = _fly(spec, batched=False)
    mpc_ticks = counts["MPC"]
    counts.clear()
    batched, batched_trace = _fly(spec, batched=True)
    batch_per_flight = counts["MPC"]
    measure = BatchPlant.measure
    with monkeypatch.context() as m:
        m.setattr(BatchPlant, "measure", lambda p: measure(p) * (1.0 + 4.4e-16))
        _, nudged_trace = _fly(spec, batched=False)
    rounding = _deviation(alone_trace, nudged_trace)
    assert rounding > 0.0
    _same_statuses(alone_trace, batched_trace)
    assert alone.columns["survived"] == batched.columns["survived"]
    assert alone.columns["lost_at_s"] == pytest.approx(batched.columns["lost_at_s"], nan_ok=True)
    assert alone.columns["degraded_ticks"] == batched.columns["degraded_ticks"]
    assert _deviation(alone_trace, batched_trace) <= max(1e-9, 30.0 * rounding)
    return alone, alone_trace, mpc_ticks, batch_per_flight


def test_the_paper_profile_batched_flies_as_per_flight_as_rounding_allows(
    monkeypatch: pytest.MonkeyPatch, per_flight_mpc_ticks: Counter[str]
) -> None:
    """The 12-state model without rotor states, whole turns of the yaw reference, and an
    ill-conditioned Hessian (rho = 0.01): DAQP's own answer is only as exact as that."""
    spec = spec_from_text(yaml.safe_dump(PAPER))
    _, trace, mpc_ticks, batch_per_flight = _as_rounding_allows(
        spec, monkeypatch, per_flight_mpc_ticks
    )
    assert mpc_ticks > len(trace)
    assert batch_per_flight < mpc_ticks / 10


def test_degraded_and_lost_flights_batched_fly_as_per_flight(
    monkeypatch: pytest.MonkeyPatch, per_flight_mpc_ticks: Counter[str]
) -> None:
    spec = _degraded_spec()
    alone, alone_trace, mpc_ticks, batch_per_flight = _as_rounding_allows(
        spec, monkeypatch, per_flight_mpc_ticks
    )
    # The spec provoked every rung and lost flights, and the batch flew most MPC ticks.
    statuses = Counter(s for _, tick in alone_trace for s in tick)
    for rung in ControlStatus.RELAXED, ControlStatus.SHIFTED, ControlStatus.FALLBACK:
        assert statuses[rung] > 0, rung
    mpc_names = {"flight", "starved", "watched"}
    lost = [
        c for c, s in zip(alone.columns["controller"], alone.columns["survived"], strict=True)
        if not s and c in mpc_names
    ]  # fmt: skip
    assert len(set(lost)) >= 2
    assert 0 < batch_per_flight < mpc_ticks / 4


def test_a_batch_refuses_flights_it_cannot_step_together() -> None:
    spec = _degraded_spec()
    pool = ControllerPool()
    configs = {c.name: c.config for c in spec.controllers}
    flight, starved, pid = (pool.take(configs[n]) for n in ("flight", "starved", "pid"))
    hover = np.full(4, 600.0)
    state = np.zeros(12)
    state[4] = 10.0
    for c in (flight, starved, pid):
        c.reset(state, hover, 0.0)
    with pytest.raises(BatchError, match="one configuration"):
        BatchMPC([flight, starved])
    with pytest.raises(BatchError, match="MPC"):
        BatchMPC([pid])
    with pytest.raises(BatchError, match="at least one"):
        BatchMPC([])
    later = pool.take(configs["flight"])
    later.reset(state, hover, 1.0)
    with pytest.raises(BatchError, match="in step"):
        BatchMPC([flight, later])


@pytest.mark.parametrize("profile", ["flight", "paper", "rates"])
def test_a_batch_tick_equals_the_per_flight_ticks_across_the_yaw_seam(profile: str) -> None:
    """Open loop (no closed loop to carry rounding on): states whose yaw sits just past -pi
    against a yaw reference just below +pi (the reference is moved by a whole turn), with
    a non-finite state among them (that flight's controller refuses it, as per flight).
    ``rates``: the flight profile with roll and pitch rates as outputs (8, preview padded)."""
    config = profile_config("flight" if profile == "rates" else profile)
    if profile == "rates":
        config = config.replace(mpc=dataclasses.replace(config.mpc, rate_weights=(10.0, 10.0)))
    rng = np.random.default_rng(11)
    alone = [make_flight_controller(config, _zero_clock) for _ in range(4)]
    together = [make_flight_controller(config, _zero_clock) for _ in range(4)]
    states = np.zeros((4, 12))
    states[:, Z] = 10.0
    states[:, PSI] = -3.1 + 0.01 * rng.standard_normal(4)
    hover = np.full(4, 620.0)
    for a, b, s in zip(alone, together, states, strict=True):
        a.reset(s, hover, 0.0)
        b.reset(s, hover, 0.0)
    batch = BatchMPC(together)
    horizon = together[0].horizon
    preview = np.zeros((horizon, 6))
    preview[:, 0] = 1.0
    preview[:, 5] = 3.1
    for k in range(12):
        now = 0.05 * k
        states = states + 0.002 * rng.standard_normal(states.shape)
        if k == 6:
            states[2, 0] = math.nan
        tick = batch.step(states, preview, now)
        for i, a in enumerate(alone):
            if i == 2 and k == 6:
                assert tick.failed[i]
                assert tick.status[i] is None
                continue
            result = a.step(states[i], preview, 0.0, now)
            assert np.max(np.abs(result.u - tick.u[i])) <= 1e-9
            assert tick.status[i] == result.status
        if k == 6:
            batch.keep(~tick.failed)
            states = np.delete(states, 2, axis=0)
            alone = [a for i, a in enumerate(alone) if i != 2]


@pytest.mark.parametrize("profile", ["flight", "paper"])
def test_an_mpc_built_from_shared_parts_flies_as_one_built_whole(profile: str) -> None:
    """The pool builds a configuration's later MPCs from the first one's read-only parts
    (model, condensed prediction, LQR): they are the ones a whole build makes, and per
    flight, through the QP's constrained ticks (a 10 m step), the commands and statuses
    are the same bits."""
    config = profile_config(profile)
    whole = make_flight_controller(config, _zero_clock)
    first = make_flight_controller(config, _zero_clock)
    if not isinstance(first.controller, MPC) or not isinstance(whole.controller, MPC):
        raise TypeError("the profile flies an MPC")
    parts = first.controller.shared_parts()
    law = MPC(config, clock=_zero_clock, parts=parts)
    shared = make_flight_controller(config, _zero_clock, law)
    built = whole.controller
    assert np.array_equal(built.lqr.gain, parts.lqr.gain)
    assert np.array_equal(built.prediction.g, parts.prediction.g)
    assert np.array_equal(built.prediction.s_dx, parts.prediction.s_dx)
    assert np.array_equal(built.model.a, parts.model.a)
    assert np.array_equal(built.hessian, law.hessian)
    with pytest.raises(ValueError, match="read-only"):
        parts.prediction.g[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        parts.lqr.gain[0, 0] = 1.0
    other = profile_config("paper" if profile == "flight" else "flight")
    with pytest.raises(ConfigError, match="same config"):
        MPC(other, clock=_zero_clock, parts=parts)
    rng = np.random.default_rng(3)
    state = np.zeros(12)
    state[Z] = 10.0
    hover = np.full(4, 620.0)
    whole.reset(state, hover, 0.0)
    shared.reset(state, hover, 0.0)
    preview = np.zeros((whole.horizon, 6))
    preview[:, 0] = 10.0
    preview[:, 2] = 10.0
    constrained = 0
    for k in range(40):
        state = state + 0.01 * rng.standard_normal(12)
        a = whole.step(state, preview, 0.0, 0.05 * k)
        b = shared.step(state, preview, 0.0, 0.05 * k)
        assert np.array_equal(a.u, b.u)
        assert a.status == b.status
        constrained += built._solver.active_rows > 0
    assert constrained > 0
