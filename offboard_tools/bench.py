"""``offboard bench``: benchmarks that print JSON figures (never timed assertions).

``offboard bench mpc`` replays the QPs of a real closed-loop flight (a 10 m x step from
hover, then the helix) for each (N, M) and backend and reports the whole MPC step time
(p50/p99) next to the bare solve time of the same problems, measured in the same run.
It also times the step with the rotor-lag prediction (16 states, ``mpc.motor_time_constant_s``
> 0) behind the FlightController's delay compensation: the compensation alone, the MPC step
and the whole tick, each against the bare solve of that flight's QPs.

The (N, M) grid flies the configuration's 12-state MPC (its delay and rotor-lag estimates
set to 0: the states recorded are the plant's 12); the rotor-lag case flies the
configuration's own estimates where it has rotor states (the flight profile), else
:data:`ACTUATOR_DELAY_S` and :data:`ROTOR_LAG_S`.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import sys
import time
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np

from offboard.config import Config, MPCConfig, load_config, profile_config
from offboard.core.control.base import ControlResult
from offboard.core.control.flight import FlightController, make_flight_controller
from offboard.core.control.mpc import MPC
from offboard.core.control.qp import QPSolution, QPSolver, make_solver
from offboard.core.model import FloatArray, VehicleParams, hover_trim
from offboard.core.reference import Helix, Reference, Step, Steps, preview
from offboard.errors import ConfigError


class RecordingSolver(QPSolver):
    """Wraps a backend and keeps every (f, lower, upper) it is asked to solve."""

    def __init__(self, inner: QPSolver):
        super().__init__(inner.tolerance, inner.iteration_limit)
        self.inner = inner
        self.name = inner.name
        self.problems: list[tuple[FloatArray, FloatArray, FloatArray]] = []

    def _setup(self) -> None:
        self.inner.setup(self._h, self._a)

    def solve(self, f: FloatArray, lower: FloatArray, upper: FloatArray) -> QPSolution:
        self.problems.append((f.copy(), lower.copy(), upper.copy()))
        return self.inner.solve(f, lower, upper)

    def _solve(
        self, f: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[FloatArray | None, int, float, bool]:
        return self.inner._solve(f, lower, upper)


def _percentiles_us(samples_s: list[float]) -> dict[str, float]:
    arr = np.asarray(samples_s) * 1e6
    return {
        "p50_us": round(float(np.percentile(arr, 50)), 2),
        "p99_us": round(float(np.percentile(arr, 99)), 2),
        "max_us": round(float(arr.max()), 2),
    }


ROTOR_LAG_S = 0.03
"""Motor lag (plant and estimate) of the rotor-lag case, s."""
ACTUATOR_DELAY_S = 0.03
"""Input delay (plant and estimate) of the rotor-lag case, s."""


@dataclasses.dataclass(frozen=True)
class Tick:
    """One recorded tick: time t_k (s), measured 12-state, preview from the effect time."""

    time_s: float
    state: FloatArray
    preview: FloatArray


def _legs(config: Config, ticks: int) -> list[tuple[str, FloatArray, Reference, int]]:
    """The bench flight: a 10 m x step from hover, then the helix (half the ticks each)."""
    params = VehicleParams.from_config(config.vehicle)
    half = ticks // 2
    step_start, _ = hover_trim(params, 10.0)
    helix_start, _ = hover_trim(params, 0.0)
    helix_start[0] = 2.0
    return [
        ("x-step", step_start, Steps((0, 0, 10), (Step(0, 0, 10.0),)), half),
        ("helix", helix_start, Helix(), ticks - half),
    ]


def _flight_ticks(config: Config, ticks: int, plant_delay_s: float = 0.0) -> list[Tick]:
    """Ticks of a closed-loop flight (x step, then helix) under ``config``, on a plant with
    the input delay ``plant_delay_s`` and the motor lag ``config.mpc.motor_time_constant_s``;
    previews start at each tick's effect time (t_k + the actuator-delay estimate)."""
    from sim.experiments.backend import InProcessBackend
    from sim.experiments.flights import FlightSpec
    from sim.plant import PlantOptions

    ts = config.mpc.period_s
    mpc_config = config.replace(controller="mpc")
    options = PlantOptions(
        motor_time_constant_s=config.mpc.motor_time_constant_s, input_delay_s=plant_delay_s
    )
    lead_s = config.mpc.actuator_delay_s
    out: list[Tick] = []
    for key, start, ref, leg_ticks in _legs(config, ticks):
        spec = FlightSpec(
            key=key,
            label=key,
            config=mpc_config,
            initial_state=tuple(float(v) for v in start),
            reference=ref,
            duration_s=leg_ticks * ts,
            plant_options=options,
        )
        record = InProcessBackend().fly(spec)
        for t, state in zip(record.time_s, record.state, strict=True):
            r = preview(ref, float(t) + lead_s, ts, config.mpc.prediction_horizon)
            out.append(Tick(float(t), state, r))
    return out


def _flight_inputs(config: Config, ticks: int) -> list[tuple[FloatArray, FloatArray]]:
    """States and previews of a closed-loop flight (x step, then helix) under ``config``."""
    return [(tick.state, tick.preview) for tick in _flight_ticks(config, ticks)]


def bench_case(config: Config, backends: list[str], ticks: int, passes: int = 1) -> dict[str, Any]:
    """Step and bare-solve timings of one (N, M) for every backend.

    A first, untimed flight records the QP the MPC poses at every tick. Then ``passes``
    timed replays each fly the same inputs through a fresh MPC and, right after each step,
    solve that tick's recorded QP on a fresh bare solver: the step and the bare solve of the
    same problem are timed back to back, under the same machine conditions, and the
    percentiles rest on ``passes`` x ticks samples. Timed replays keep no results (a growing
    list would bring the cyclic garbage collector into the steps).
    """
    inputs = _flight_inputs(config, ticks)
    params = VehicleParams.from_config(config.vehicle)
    _, u0 = hover_trim(params, 10.0)
    tol, iters = config.solver.primal_tolerance, config.solver.iteration_limit
    results: dict[str, Any] = {}
    reference_commands: list[FloatArray] | None = None  # the first backend's, for accuracy
    resets = (0, ticks // 2)  # the x step, then the helix

    for backend in backends:
        recorder = RecordingSolver(make_solver(backend, time.perf_counter, tol, iters))
        mpc = MPC(
            config,
            clock=time.perf_counter,
            solver=recorder,
            relaxed_solver=make_solver(backend, time.perf_counter, tol, iters),
        )
        recorded: list[ControlResult] = []
        for i, (state, ref) in enumerate(inputs):
            if i in resets:
                mpc.reset(state, u0)
            recorded.append(mpc.step(state, ref))
        commands = [result.u for result in recorded]
        statuses: dict[str, int] = {}
        for result in recorded:
            statuses[result.status.value] = statuses.get(result.status.value, 0) + 1
        if reference_commands is None:
            reference_commands = commands
        step_times: list[float] = []
        solve_times: list[float] = []
        for _ in range(passes):
            mpc = MPC(
                config,
                clock=time.perf_counter,
                solver=make_solver(backend, time.perf_counter, tol, iters),
                relaxed_solver=make_solver(backend, time.perf_counter, tol, iters),
            )
            bare = make_solver(backend, time.perf_counter, tol, iters)
            bare.setup(mpc.hessian, mpc.constraint_matrix)
            for i, ((state, ref), (f, lower, upper)) in enumerate(
                zip(inputs, recorder.problems, strict=True)
            ):
                if i in resets:
                    mpc.reset(state, u0)
                start = time.perf_counter()
                mpc.step(state, ref)
                middle = time.perf_counter()
                bare._solve(f, lower, upper)
                end = time.perf_counter()
                step_times.append(middle - start)
                solve_times.append(end - middle)
        results[backend] = {
            "step": _percentiles_us(step_times),
            "bare_solve": _percentiles_us(solve_times),
            "statuses": statuses,
            "ticks": len(inputs),
            "samples": len(step_times),
            "max_command_difference_vs_first_rad_s": round(
                float(np.max(np.abs(np.asarray(commands) - np.asarray(reference_commands)))), 6
            ),
        }
    return results


def _flight_controller(
    config: Config, backend: str, solver: QPSolver | None = None
) -> tuple[FlightController, MPC]:
    """The MPC of ``config`` on ``backend`` behind its delay compensation (and that MPC)."""
    tol, iters = config.solver.primal_tolerance, config.solver.iteration_limit
    mpc = MPC(
        config,
        clock=time.perf_counter,
        solver=solver or make_solver(backend, time.perf_counter, tol, iters),
        relaxed_solver=make_solver(backend, time.perf_counter, tol, iters),
    )
    return make_flight_controller(config, time.perf_counter, mpc), mpc


def bench_rotor_lag_case(config: Config, backend: str, ticks: int, passes: int) -> dict[str, Any]:
    """Timings of the tick with rotor states (16-state prediction) and delay compensation.

    The flight is flown on a plant with the delay and lag the config estimates. A first,
    untimed replay through a FlightController records the QPs. Each timed pass then replays
    the ticks twice through fresh FlightControllers: once with the compensation (carry before
    the step, record after it) and the MPC step timed apart, then the bare solve of that
    tick's QP; once timing the whole :meth:`FlightController.step`. The ticks are lockstep
    (state age 0), so every carry spans the actuator delay.
    """
    flight = _flight_ticks(config, ticks, plant_delay_s=config.mpc.actuator_delay_s)
    params = VehicleParams.from_config(config.vehicle)
    _, u0 = hover_trim(params, 10.0)
    tol, iters = config.solver.primal_tolerance, config.solver.iteration_limit
    resets = (0, ticks // 2)
    recorder = RecordingSolver(make_solver(backend, time.perf_counter, tol, iters))
    controller, _ = _flight_controller(config, backend, recorder)
    statuses: dict[str, int] = {}
    for i, tick in enumerate(flight):
        if i in resets:
            controller.reset(tick.state, u0, tick.time_s)
        status = controller.step(tick.state, tick.preview, 0.0, tick.time_s).status.value
        statuses[status] = statuses.get(status, 0) + 1
    compensation_times: list[float] = []
    step_times: list[float] = []
    solve_times: list[float] = []
    tick_times: list[float] = []
    clock = time.perf_counter
    for _ in range(passes):
        parts, mpc = _flight_controller(config, backend)
        compensator = parts.compensator
        bare = make_solver(backend, clock, tol, iters)
        bare.setup(mpc.hessian, mpc.constraint_matrix)
        lead_s = compensator.lead_s(0.0)
        for i, (tick, (f, lower, upper)) in enumerate(zip(flight, recorder.problems, strict=True)):
            if i in resets:
                parts.reset(tick.state, u0, tick.time_s)
            now_s = tick.time_s
            start = clock()
            carried = compensator.carry(tick.state, now_s, now_s + lead_s)
            carried_at = clock()
            result = mpc.step(carried, tick.preview)
            stepped_at = clock()
            compensator.record(result.u, now_s)
            recorded_at = clock()
            bare._solve(f, lower, upper)
            end = clock()
            compensation_times.append((carried_at - start) + (recorded_at - stepped_at))
            step_times.append(stepped_at - carried_at)
            solve_times.append(end - recorded_at)
        whole, _ = _flight_controller(config, backend)
        for i, tick in enumerate(flight):
            if i in resets:
                whole.reset(tick.state, u0, tick.time_s)
            start = clock()
            whole.step(tick.state, tick.preview, 0.0, tick.time_s)
            tick_times.append(clock() - start)
    step, bare_solve = _percentiles_us(step_times), _percentiles_us(solve_times)
    compensation, whole_tick = _percentiles_us(compensation_times), _percentiles_us(tick_times)
    return {
        "backend": backend,
        "model_states": controller.compensator.n_states,
        "actuator_delay_s": config.mpc.actuator_delay_s,
        "motor_time_constant_s": config.mpc.motor_time_constant_s,
        "step": step,
        "compensation": compensation,
        "tick": whole_tick,
        "bare_solve": bare_solve,
        "statuses": statuses,
        "ticks": len(flight),
        "samples": len(step_times),
        "compensation_p50_us": compensation["p50_us"],
        "compensation_p99_us": compensation["p99_us"],
        "step_p50_over_bare_p50": round(step["p50_us"] / bare_solve["p50_us"], 2),
        "step_p99_over_bare_p99": round(step["p99_us"] / bare_solve["p99_us"], 2),
        "tick_p50_over_bare_p50": round(whole_tick["p50_us"] / bare_solve["p50_us"], 2),
        "tick_p99_over_bare_p99": round(whole_tick["p99_us"] / bare_solve["p99_us"], 2),
    }


def _with_horizons(mpc: MPCConfig, n: int, m: int) -> MPCConfig:
    """``mpc`` at N = ``n``, M = ``m``: its ``move_steps`` where the M moves fit in N,
    else moves one step apart (a blocked schedule that does not fit is refused)."""
    try:
        return dataclasses.replace(mpc, prediction_horizon=n, control_horizon=m)
    except ConfigError:
        return dataclasses.replace(mpc, prediction_horizon=n, control_horizon=m, move_steps=())


def run_mpc_bench(args: argparse.Namespace) -> int:
    """Print the MPC benchmark as JSON on stdout."""
    base = profile_config("paper") if args.config is None else load_config(args.config)
    import qpsolvers

    backends = (
        args.backends.split(",")
        if args.backends
        else (["daqp"] + [f"qpsolvers:{name}" for name in sorted(qpsolvers.available_solvers)])
    )
    slow = {"qpsolvers:osqp", "qpsolvers:clarabel", "qpsolvers:piqp", "qpsolvers:proxqp"}
    grid = [(n, m) for n in (20, 30, 50, 70, 90) for m in (3, 5, 10)]
    report: dict[str, Any] = {"cases": []}
    twelve_states = dataclasses.replace(base.mpc, actuator_delay_s=0.0, motor_time_constant_s=0.0)
    for n, m in grid:
        config = base.replace(mpc=_with_horizons(twelve_states, n, m))
        chosen = (
            backends
            if (n, m) == (70, 5) or args.all_backends_everywhere
            else [b for b in backends if b not in slow]
        )
        print(f"bench N={n} M={m}: {', '.join(chosen)}", file=sys.stderr)
        ticks = args.ticks if (n, m) == (70, 5) else max(100, args.ticks // 2)
        with _quiet_solvers():
            figures = bench_case(config, chosen, ticks, args.passes if (n, m) == (70, 5) else 1)
        report["cases"].append(
            {
                "N": n,
                "M": m,
                "move_steps": list(config.mpc.move_schedule),
                "ticks": ticks,
                "backends": figures,
            }
        )
    main = next(c for c in report["cases"] if (c["N"], c["M"]) == (70, 5))["backends"]
    fastest = min(main, key=lambda b: main[b]["bare_solve"]["p99_us"])
    ours = main.get("daqp", main[fastest])
    report["summary_N70_M5"] = {
        "step_p50_us": ours["step"]["p50_us"],
        "step_p99_us": ours["step"]["p99_us"],
        "fastest_bare_p50_us": main[fastest]["bare_solve"]["p50_us"],
        "fastest_bare_backend": fastest,
        "fastest_bare_p99_us": main[fastest]["bare_solve"]["p99_us"],
        "step_p99_over_fastest_bare_p99": round(
            ours["step"]["p99_us"] / main[fastest]["bare_solve"]["p99_us"], 2
        ),
        "step_p50_over_fastest_bare_p50": round(
            ours["step"]["p50_us"] / main[fastest]["bare_solve"]["p50_us"], 2
        ),
    }
    own = base.mpc.motor_time_constant_s > 0.0
    lag_config = base.replace(
        mpc=dataclasses.replace(
            _with_horizons(base.mpc, 70, 5),
            actuator_delay_s=base.mpc.actuator_delay_s if own else ACTUATOR_DELAY_S,
            motor_time_constant_s=base.mpc.motor_time_constant_s if own else ROTOR_LAG_S,
        )
    )
    lag_backend = "daqp" if "daqp" in backends else backends[0]
    print(f"bench N=70 M=5, 16 states + compensation: {lag_backend}", file=sys.stderr)
    with _quiet_solvers():
        report["rotor_lag_N70_M5"] = bench_rotor_lag_case(
            lag_config, lag_backend, args.ticks, args.passes
        )
    json.dump(report, sys.stdout, indent=1)
    print()
    return 0


@contextlib.contextmanager
def _quiet_solvers() -> Iterator[None]:
    """Silence file descriptor 1 and Python warnings while solvers run: some (OSQP) print
    from C on every solve, and the JSON owns stdout. Our progress goes to stderr."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def register(subparsers: Any) -> None:
    """Add ``bench`` and its subcommands to the ``offboard`` CLI."""
    bench = subparsers.add_parser("bench", help="benchmarks that print JSON figures")
    kinds = bench.add_subparsers(dest="bench", required=True, metavar="KIND")
    mpc = kinds.add_parser("mpc", help="MPC step and bare QP solve times over (N, M) and backends")
    mpc.add_argument("--config", default=None, help="YAML config (default: built-in paper tuning)")
    mpc.add_argument("--ticks", type=int, default=400, help="ticks replayed at N=70, M=5")
    mpc.add_argument(
        "--passes",
        type=int,
        default=5,
        help="timed replays of the flight at N=70, M=5 (samples = passes x ticks)",
    )
    mpc.add_argument(
        "--backends", default="", help="comma list (default: daqp + every qpsolvers one)"
    )
    mpc.add_argument(
        "--all-backends-everywhere",
        action="store_true",
        help="also run the slow backends on every (N, M), not only N=70, M=5",
    )
    mpc.set_defaults(func=run_mpc_bench)
    from offboard_tools import loopbench

    loopbench.register(kinds)
