"""``offboard identify LOG.csv``: the actuator delay and rotor time constant of a flight.

Reads a daemon flight log (``offboard.io.flightlog``), takes its longest run of consecutive
commanded ticks, fits the timing with :func:`offboard.core.identify.identify_timing`, and
prints JSON: the estimates, their rough ranges, how much of the rate changes the fit explains,
and the ``mpc:`` keys to put in the vehicle's config. The delay found is from the state's time
to the rotors; the daemon compensates the state's age itself, so the suggested
``actuator_delay_s`` is the delay less the median age it compensated (``state_age_ms``: 0 in
lockstep).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from offboard.config import load_config
from offboard.core.identify import IdentificationError, identify_timing
from offboard.core.model import FloatArray, VehicleParams
from offboard.io.flightlog import STATE_COLUMNS

COMMAND_COLUMNS = ("u1_rad_s", "u2_rad_s", "u3_rad_s", "u4_rad_s")
SPACING_TOLERANCE = 0.2
"""Ticks whose spacing differs from Ts by more than this fraction end a run."""


def commanded_run(
    rows: list[dict[str, str]], period_s: float
) -> tuple[FloatArray, FloatArray, list[float]]:
    """The longest run of consecutive commanded ticks: states, commands, state ages (s).

    Raises:
        IdentificationError: the log has no commanded tick or misses columns.
    """
    missing = [
        c for c in (*STATE_COLUMNS, *COMMAND_COLUMNS, "t_s", "status") if rows and c not in rows[0]
    ]
    if missing:
        raise IdentificationError(f"not a flight log: no column {missing[0]}")
    runs: list[list[dict[str, str]]] = []
    current: list[dict[str, str]] = []
    for row in rows:
        if row["status"] in ("", "none") or row[COMMAND_COLUMNS[0]] == "":
            current = []
            continue
        if current:
            spacing = float(row["t_s"]) - float(current[-1]["t_s"])
            if abs(spacing - period_s) > SPACING_TOLERANCE * period_s:
                current = []
        if not current:
            runs.append(current)
        current.append(row)
    if not runs:
        raise IdentificationError("the log has no commanded ticks")
    best = max(runs, key=len)
    states = np.array([[float(r[c]) for c in STATE_COLUMNS] for r in best])
    commands = np.array([[float(r[c]) for c in COMMAND_COLUMNS] for r in best])
    ages = [float(r["state_age_ms"]) * 1e-3 for r in best if r.get("state_age_ms")]
    return states, commands, ages


def identify_log(path: Path, config_path: Path | None) -> dict[str, Any]:
    """The JSON document ``offboard identify`` prints for the log at ``path``.

    Raises:
        IdentificationError: the log cannot be read or identified.
        ConfigError: the config file is bad.
    """
    config = load_config(config_path)
    try:
        with path.open(encoding="utf-8", newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as err:
        raise IdentificationError(f"{path}: cannot read: {err.strerror}") from err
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
