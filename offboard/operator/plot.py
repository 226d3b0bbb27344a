"""``offboard plot LOG.csv``: draw a daemon flight log as one PNG.

Panels, all over the log's flight time ``t_s`` (it stands still while the daemon waits or
has handed over, so those ticks pile up at one instant):

1. north, east and down (NED, m), each against its reference (dashed); the down axis is
   inverted, so a climb goes up the page;
2. roll and pitch (deg, MAVLink's signs: pitch nose up > 0); with ``--config``, the MPC's
   roll and pitch bands (``mpc.output_constraints``) and, once the flight reaches half of
   it, the envelope ``safety.max_tilt_deg``; without a config, no limit line;
3. the commanded rotor speeds of motors 1-4 (rad/s; motor 1 front, 2 right, 3 rear,
   4 left); with ``--config``, a motor's maximum speed once its command reaches half of it;
4. the fallback-ladder rung (optimal, relaxed, shifted, fallback, handover: rungs 1-5), as
   a step plot;
5. the vehicle session state, as a step plot (empty in logs of daemons that gave none).

matplotlib is the optional ``plots`` extra (``pip install 'offboard[plots]'``), drawn with
the non-interactive Agg backend; without it the command says so and exits 1, as it does for
a missing, empty or foreign file.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from offboard.config import Config, load_config
from offboard.core.model import VehicleParams
from offboard.core.session.modes import SessionState
from offboard.errors import OffboardError
from offboard.io.flightlog import (
    MOTOR_COLUMNS,
    POSITION_COLUMNS,
    REFERENCE_COLUMNS,
    column,
    read_flight_log,
)

LADDER = ("optimal", "relaxed", "shifted", "fallback", "handover")
"""Rungs 1-5 of the fallback ladder, bottom to top of the rung panel."""
LIMIT_SHOWN_FROM = 0.5
"""The tilt envelope and the motor maximum are drawn once the flight reaches this fraction
of them (below, their line would only squash the flight into a corner of its panel)."""
INSTALL_HINT = "pip install 'offboard[plots]'"


class PlotError(OffboardError):
    """The figure cannot be drawn (matplotlib missing) or written."""


@dataclass(frozen=True)
class Limits:
    """What a config says the flight should stay within (log frames and units).

    Attributes:
        roll_band_deg, pitch_band_deg: the MPC's (min, max) band, deg (MAVLink signs: the
            model's theta band [lo, hi] is the pitch band [-hi, -lo]), or None.
        max_tilt_deg: the safety envelope on roll and pitch, deg.
        motor_max_rad_s: each motor's maximum speed, rad/s.
    """

    roll_band_deg: tuple[float, float] | None
    pitch_band_deg: tuple[float, float] | None
    max_tilt_deg: float
    motor_max_rad_s: tuple[float, float, float, float]


def limits_from_config(config: Config) -> Limits:
    """The limits a flight config sets, in the log's frames."""
    bands = {c.output: (c.min, c.max) for c in config.mpc.output_constraints}
    theta = bands.get("pitch")
    u_max = VehicleParams.from_config(config.vehicle).u_max_rad_s
    return Limits(
        roll_band_deg=bands.get("roll"),
        pitch_band_deg=None if theta is None else (-theta[1], -theta[0]),
        max_tilt_deg=config.safety.max_tilt_deg,
        motor_max_rad_s=(float(u_max[0]), float(u_max[1]), float(u_max[2]), float(u_max[3])),
    )


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend.

    Raises:
        PlotError: matplotlib is not installed.
    """
    try:
        matplotlib = importlib.import_module("matplotlib")
    except ImportError as err:
        raise PlotError(f"matplotlib is not installed: {INSTALL_HINT}") from err
    matplotlib.use("Agg")
    return importlib.import_module("matplotlib.pyplot")


def rung_labels(rows: Sequence[dict[str, str]]) -> list[str]:
    """Per row, the rung it flew on: its ``rung``, or its verdict when it computed none."""
    return [r["rung"] if r["rung"] not in ("", "none") else r["verdict"] or "none" for r in rows]


def _reaches(values: np.ndarray, limit: float) -> bool:
    """Whether ``values`` come within :data:`LIMIT_SHOWN_FROM` of ``limit`` (> 0)."""
    finite = values[np.isfinite(values)]
    return finite.size > 0 and float(np.max(finite)) >= LIMIT_SHOWN_FROM * limit


def _categories(values: Sequence[str], fixed: Sequence[str]) -> list[str]:
    """``fixed`` in order, then any other value in order of appearance."""
    extra = [v for v in dict.fromkeys(values) if v not in fixed]
    return [*fixed, *extra]


def _step_panel(ax: Any, t_s: np.ndarray, values: Sequence[str], order: Sequence[str]) -> None:
    """``values`` as a step plot over ``t_s`` on a categorical axis in ``order``."""
    levels = {name: i for i, name in enumerate(order)}
    ax.step(t_s, [levels[v] for v in values], where="post", color="C0", lw=1.2)
    ax.set_yticks(range(len(order)))
    ax.set_yticklabels(order, fontsize=8)
    ax.set_ylim(-0.5, len(order) - 0.5)
    ax.grid(True, alpha=0.3)


def draw_flight(plt: Any, rows: Sequence[dict[str, str]], limits: Limits | None, title: str) -> Any:
    """The figure of a flight log's rows (``plt``: :func:`pyplot`).

    Raises:
        FlightLogError: a numeric cell is not a number.
        PlotError: there are no rows.
    """
    data = list(rows)
    if not data:
        raise PlotError("no rows to draw")
    t_s = column(data, "t_s")
    fig, axes = plt.subplots(
        7,
        1,
        figsize=(11, 15),
        sharex=True,
        gridspec_kw={"height_ratios": [1, 1, 1, 1.2, 1.2, 0.9, 1.1]},
    )
    for ax, name, ref in zip(axes[0:3], POSITION_COLUMNS, REFERENCE_COLUMNS[0:3], strict=True):
        ax.plot(t_s, column(data, name), color="C0", lw=1.2, label=name)
        ax.plot(t_s, column(data, ref), "k--", lw=0.9, label="reference")
        ax.set_ylabel(f"{name.removesuffix('_m')} (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[2].invert_yaxis()
    for ax in axes[0:3]:
        ax.ticklabel_format(axis="y", useOffset=False)
    axes[2].set_ylabel("down (m, NED;\naxis: up is up)")

    tilt = axes[3]
    roll, pitch = column(data, "roll_deg"), column(data, "pitch_deg")
    tilt.plot(t_s, roll, color="C0", lw=1.2, label="roll")
    tilt.plot(t_s, pitch, color="C1", lw=1.2, label="pitch")
    if limits is not None:
        for band, color, name in (
            (limits.roll_band_deg, "C0", "roll band"),
            (limits.pitch_band_deg, "C1", "pitch band"),
        ):
            if band is not None:
                for level, label in ((band[0], f"MPC {name}"), (band[1], None)):
                    tilt.axhline(level, color=color, ls="--", lw=0.8, label=label)
        if _reaches(np.abs(np.concatenate([roll, pitch])), limits.max_tilt_deg):
            for level, label in ((limits.max_tilt_deg, "envelope"), (-limits.max_tilt_deg, None)):
                tilt.axhline(level, color="r", ls=":", lw=1.0, label=label)
    tilt.set_ylabel("tilt (deg)")
    tilt.grid(True, alpha=0.3)
    tilt.legend(fontsize=8, loc="upper right", ncol=2)

    motors = axes[4]
    commands = [column(data, name) for name in MOTOR_COLUMNS]
    for i, command in enumerate(commands):
        motors.plot(t_s, command, color=f"C{i}", lw=1.0, label=f"motor {i + 1}")
    if limits is not None:
        for i, (command, top) in enumerate(zip(commands, limits.motor_max_rad_s, strict=True)):
            if _reaches(command, top):
                motors.axhline(top, color=f"C{i}", ls=":", lw=1.0)
    motors.set_ylabel("rotor speed\ncommand (rad/s)")
    motors.grid(True, alpha=0.3)
    motors.legend(fontsize=8, loc="upper right", ncol=4)

    rungs = rung_labels(data)
    _step_panel(axes[5], t_s, rungs, _categories(rungs, LADDER))
    axes[5].set_ylabel("ladder rung")

    sessions = [r["session"] or "(none)" for r in data]
    known = [s.value for s in SessionState if s.value in sessions]
    _step_panel(axes[6], t_s, sessions, _categories(sessions, known))
    axes[6].set_ylabel("session")
    axes[6].set_xlabel("flight time t_s (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_log(path: Path, out: Path | None = None, config_path: Path | None = None) -> Path:
    """Draw the flight log at ``path`` into ``out`` (default: beside it, ``.png``).

    Raises:
        FlightLogError: the file is missing, empty or not a flight log.
        ConfigError: the config file is bad.
        PlotError: matplotlib is missing, or the PNG cannot be written.
    """
    rows = read_flight_log(path)
    limits = None if config_path is None else limits_from_config(load_config(config_path))
    plt = pyplot()
    target = out if out is not None else path.with_suffix(".png")
    commanded = sum(r["verdict"] == "command" and r["rung"] != "none" for r in rows)
    fig = draw_flight(plt, rows, limits, f"{path.name}: {len(rows)} ticks, {commanded} commanded")
    try:
        fig.savefig(target, dpi=100)
    except OSError as err:
        raise PlotError(f"{target}: cannot write: {err.strerror or err}") from err
    finally:
        plt.close(fig)
    return target


def run_plot(args: argparse.Namespace) -> int:
    """``offboard plot``: write the PNG and print its path; exit 0."""
    print(plot_log(args.log, args.out, args.config))
    return 0


def register(subparsers: Any) -> None:
    """Add ``plot`` to the ``offboard`` CLI."""
    parser = subparsers.add_parser(
        "plot",
        help="draw a flight log (position, tilt, motors, rung, session) as a PNG",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    parser.add_argument("log", type=Path, help="a daemon flight log (CSV)")
    parser.add_argument(
        "--out", type=Path, default=None, help="the PNG to write (default: LOG with .png)"
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        help="the vehicle's config: draws its tilt bands, envelope and motor limits",
    )
    parser.set_defaults(func=run_plot)


__all__ = [
    "LADDER",
    "Limits",
    "PlotError",
    "draw_flight",
    "limits_from_config",
    "plot_log",
    "pyplot",
    "register",
    "rung_labels",
]
