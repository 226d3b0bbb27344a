"""``offboard identify LOG.csv``: the actuator delay and rotor time constant of a flight.

Reads a daemon flight log (``offboard.io.flightlog``: NED/FRD columns, turned back into the
model frame the rotor model is written in), takes its longest run of consecutive
commanded ticks, fits the timing with :func:`offboard.core.identify.identify_timing`, and
prints JSON: the estimates, their rough ranges, how much of the rate changes the fit explains,
and the ``mpc:`` keys to put in the vehicle's config. The delay found is from the state's time
to the rotors; the daemon compensates the state's age itself, so the suggested
``actuator_delay_s`` is the delay less the median age it compensated (``state_age_ms``: 0 in
lockstep).
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from offboard.config import load_config
from offboard.core.identify import IdentificationError, identify_timing
from offboard.core.model import FloatArray, VehicleParams
from offboard.io.flightlog import (
    FlightLogError,
    model_state,
    motor_speeds,
    read_flight_log,
)

SPACING_TOLERANCE = 0.2
"""Ticks whose spacing differs from Ts by more than this fraction end a run."""


def commanded_run(
    rows: list[dict[str, str]], period_s: float
) -> tuple[FloatArray, FloatArray, list[float]]:
    """The longest run of consecutive commanded ticks: model-frame states, commands (rad/s),
    state ages (s).

    Args:
        rows: the rows of a flight log (:func:`offboard.io.flightlog.read_flight_log`).
        period_s: the control period Ts, s.

    Raises:
        IdentificationError: the log has no commanded tick, or a cell is not a number.
    """
    runs: list[list[tuple[float, FloatArray, FloatArray, float | None]]] = []
    current: list[tuple[float, FloatArray, FloatArray, float | None]] = []
    try:
        for row in rows:
            command = motor_speeds(row)
            if row["rung"] in ("", "none") or command is None:
                current = []
                continue
            t_s = float(row["t_s"])
            if current:
                spacing = t_s - current[-1][0]
                if abs(spacing - period_s) > SPACING_TOLERANCE * period_s:
                    current = []
            if not current:
                runs.append(current)
            age_ms = row["state_age_ms"]
            age_s = float(age_ms) * 1e-3 if age_ms else None
            current.append((t_s, model_state(row), command, age_s))
    except KeyError as err:
        raise IdentificationError(f"not a flight log: no column {err.args[0]}") from err
    except (FlightLogError, ValueError) as err:
        raise IdentificationError(f"not a flight log: {err}") from err
    if not runs:
        raise IdentificationError("the log has no commanded ticks")
    best = max(runs, key=len)
    states = np.array([state for _, state, _, _ in best])
    commands = np.array([command for _, _, command, _ in best])
    ages = [age for _, _, _, age in best if age is not None]
    return states, commands, ages


def identify_log(path: Path, config_path: Path | None) -> dict[str, Any]:
    """The JSON document ``offboard identify`` prints for the log at ``path``.

    Raises:
        IdentificationError: the log cannot be read or identified.
        ConfigError: the config file is bad.
    """
    config = load_config(config_path)
    try:
        rows = read_flight_log(path)
    except FlightLogError as err:
        raise IdentificationError(str(err)) from err
    period_s = config.mpc.period_s
    states, commands, ages = commanded_run(rows, period_s)
    estimate = identify_timing(
        states, commands, period_s, VehicleParams.from_config(config.vehicle)
    )
    age_s = statistics.median(ages) if ages else 0.0
    actuator_delay_s = max(estimate.delay_s - age_s, 0.0)
    return {
        "log": str(path),
        "ticks": estimate.ticks,
        "delay_s": round(estimate.delay_s, 4),
        "delay_range_s": [round(v, 4) for v in estimate.delay_range_s],
        "median_state_age_s": round(age_s, 4),
        "motor_time_constant_s": round(estimate.motor_time_constant_s, 4),
        "motor_time_constant_range_s": [round(v, 4) for v in estimate.time_constant_range_s],
        "explained_fraction": round(1.0 - estimate.residual_fraction, 3),
        "roll_pitch_gains": [round(g, 3) for g in estimate.gains],
        "suggested_config": {
            "mpc": {
                "actuator_delay_s": round(actuator_delay_s, 4),
                "motor_time_constant_s": round(estimate.motor_time_constant_s, 4),
            }
        },
    }


def run_identify(args: argparse.Namespace) -> int:
    """``offboard identify``: print the estimates as JSON; exit 0."""
    print(json.dumps(identify_log(args.log, args.config), indent=1))
    return 0


def register(subparsers: Any) -> None:
    """Add ``identify`` to the ``offboard`` CLI."""
    parser = subparsers.add_parser(
        "identify",
        help="estimate the actuator delay and the rotor time constant from a flight log",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    parser.add_argument("log", type=Path, help="a daemon flight log (CSV)")
    parser.add_argument(
        "--config", type=Path, default=None, help="the vehicle's config (default: built-in)"
    )
    parser.set_defaults(func=run_identify)


__all__ = ["commanded_run", "identify_log", "register"]
