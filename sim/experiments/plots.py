"""PNG figures that mirror the paper's Figs. 3-9 (and a robustness chart).

matplotlib is an optional extra (``pip install offboard[plots]``): it is imported only when
figures are drawn, with the non-interactive Agg backend; without it :func:`draw` draws
nothing and says so.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim.experiments.flights import FlightRecord
from sim.experiments.metrics import PAPER_BAND_DEG
from sim.experiments.scenarios import (
    CONTROLLER_LABELS,
    HORIZONS_M,
    HORIZONS_N,
    ROBUSTNESS_CASES,
)

RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
PANELS = (("x (m)", 0, 1.0), ("y (m)", 1, 1.0), ("z (m)", 2, 1.0))
ANGLE_PANELS = (
    ("roll (deg)", 3, math.degrees(1.0)),
    ("pitch (deg)", 4, math.degrees(1.0)),
    ("yaw (deg)", 5, math.degrees(1.0)),
)
Records = dict[str, FlightRecord]


def pyplot() -> Any | None:
    """matplotlib.pyplot with the Agg backend, or None if matplotlib is not installed."""
    try:
        matplotlib = importlib.import_module("matplotlib")
    except ImportError:
        return None
    matplotlib.use("Agg")
    return importlib.import_module("matplotlib.pyplot")


BAND_LABEL = f"+-{PAPER_BAND_DEG:g} deg band"
LIMIT_LABEL = "motor limit"
REFERENCE_LABEL = "reference"


def _figure_legend(fig: Any, axes: Any) -> None:
    """One legend for the whole figure, above the panels: every line of every panel, once."""
    seen: dict[str, Any] = {}
    for ax in np.ravel(axes):
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if not label.startswith("_"):
                seen.setdefault(label, handle)
    fig.legend(
        list(seen.values()),
        list(seen),
        loc="upper center",
        bbox_to_anchor=(0.5, 0.955),
        ncol=min(len(seen), 6),
        fontsize=8,
        frameon=False,
    )


def _finish(fig: Any, axes: Any, title: str) -> Any:
    """Title, one figure legend, layout below both."""
    _figure_legend(fig, axes)
    fig.suptitle(title)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.92))
    return fig


def _mark_lost(ax: Any, rec: FlightRecord, values: np.ndarray, line: Any) -> None:
    """Where a lost flight ends: a cross and ``lost at t = ... s`` in the line's colour."""
    if rec.lost_at_s is None or len(values) == 0:
        return
    colour = line.get_color()
    ax.plot(rec.time_s[-1], values[-1], "x", color=colour, ms=9, mew=2)
    ax.annotate(
        f"lost at t = {rec.lost_at_s:.2f} s",
        (rec.time_s[-1], values[-1]),
        textcoords="offset points",
        xytext=(6, -4),
        fontsize=7,
        color=colour,
        clip_on=True,
    )


def _plot_output(ax: Any, rec: FlightRecord, index: int, scale: float) -> None:
    values = rec.outputs[:, index] * scale
    (line,) = ax.plot(rec.time_s, values, label=rec.spec.label)
    _mark_lost(ax, rec, values, line)


def _plot_reference(ax: Any, rec: FlightRecord, index: int, scale: float) -> None:
    ax.plot(
        rec.time_s, rec.reference[:, index] * scale, "k--", lw=0.8, label=REFERENCE_LABEL, zorder=3
    )


def _band(ax: Any) -> None:
    for i, level in enumerate((-PAPER_BAND_DEG, PAPER_BAND_DEG)):
        ax.axhline(level, color="r", lw=0.8, label=BAND_LABEL if i == 0 else "_band")


def _six_panels(plt: Any, records: Sequence[FlightRecord], title: str, band: bool) -> Any:
    """x, y, z, roll, pitch, yaw of several flights, reference dashed."""
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    for ax, (name, index, scale) in zip(axes.ravel(), PANELS + ANGLE_PANELS, strict=True):
        for rec in records:
            _plot_output(ax, rec, index, scale)
        if records:
            _plot_reference(ax, max(records, key=lambda r: len(r.time_s)), index, scale)
        if band and index in (3, 4):
            _band(ax)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    return _finish(fig, axes, title)


def _fig3(plt: Any, records: Records) -> Any | None:
    n_sweep = [records.get(f"mpc-x-step-N{n}-M5") for n in HORIZONS_N]
    m_sweep = [records.get(f"mpc-x-step-N70-M{m}") for m in HORIZONS_M]
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for ax, sweep, title in ((a, n_sweep, "(a) M = 5"), (b, m_sweep, "(b) N = 70")):
        for rec in sweep:
            if rec is not None:
                _plot_output(ax, rec, 0, 1.0)
        ax.axhline(10.0, color="k", ls="--", lw=0.8, label=REFERENCE_LABEL)
        ax.set_title(title)
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)  # each panel its own sweep
    a.set_ylabel("x (m)")
    fig.suptitle("Fig. 3: prediction and control horizons, 10 m x step")
    fig.tight_layout()
    return fig


def _pair(keys: Sequence[str], title: str, band: bool) -> Callable[[Any, Records], Any | None]:
    def draw(plt: Any, records: Records) -> Any | None:
        found = [records[k] for k in keys if k in records]
        return _six_panels(plt, found, title, band) if found else None

    return draw


def _fig5(plt: Any, records: Records) -> Any | None:
    rec = records.get("mpc-helix")
    if rec is None:
        return None
    fig = plt.figure(figsize=(13, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    y, ref = rec.outputs, rec.reference
    ax.plot(y[:, 0], y[:, 1], y[:, 2], color="C0", lw=3.0, alpha=0.6, label=rec.spec.label)
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.0, label=REFERENCE_LABEL, zorder=3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(fontsize=8)
    ax.set_title("the helix in 3-D")
    err = fig.add_subplot(1, 2, 2)
    error_mm = np.linalg.norm(y[:, 0:3] - ref[:, 0:3], axis=1) * 1e3
    (line,) = err.plot(rec.time_s, error_mm, color="C0", label=rec.spec.label)
    _mark_lost(err, rec, error_mm, line)
    err.axvline(rec.spec.rms_after_s, color="0.5", ls=":", lw=0.8, label="RMS taken after")
    err.set_yscale("log")
    err.set_xlabel("t (s)")
    err.set_ylabel("3-D position error (mm, log)")
    err.set_title("distance from the reference")
    err.grid(True, alpha=0.3)
    err.legend(fontsize=8)
    fig.suptitle("Fig. 5: helix tracking")
    fig.tight_layout()
    return fig


def _motor_line(ax: Any, rec: FlightRecord, motor: int) -> None:
    values = rec.command_rad_s[:, motor] * RAD_S_TO_RPM
    (line,) = ax.step(rec.time_s, values, where="post", lw=0.8, label=rec.spec.label)
    _mark_lost(ax, rec, values, line)


def _motor_panels(plt: Any, recs: Sequence[FlightRecord], title: str) -> Any:
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for i, ax in enumerate(axes.ravel()):
        for rec in recs:
            _motor_line(ax, rec, i)
        if recs:
            ax.axhline(recs[0].u_max_rad_s[i] * RAD_S_TO_RPM, color="r", lw=0.6, label=LIMIT_LABEL)
        ax.set_ylabel(f"motor {i + 1} (RPM)")
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    return _finish(fig, axes, title)


FIG8_WINDOW_S = 10.0
"""Fig. 8 shows the first seconds, where the rotors move (they hold hover speed after)."""


def _fig8(plt: Any, records: Records) -> Any | None:
    recs = [records[k] for k in ("mpc-xyz-step", "backstepping-xyz-step") if k in records]
    if not recs:
        return None
    title = f"Fig. 8: rotor speed commands, the first {FIG8_WINDOW_S:g} s"
    fig = _motor_panels(plt, recs, title)
    fig.axes[0].set_xlim(0.0, FIG8_WINDOW_S)
    return fig


def _fig9(plt: Any, records: Records) -> Any | None:
    keys = ("mpc-xyz-step-m3-2700rpm", "backstepping-xyz-step-m3-2700rpm")
    recs = [records[k] for k in keys if k in records]
    if not recs:
        return None
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    panels = (*PANELS, ("roll (deg)", 3, math.degrees(1.0)), ("pitch (deg)", 4, math.degrees(1.0)))
    longest = max(recs, key=lambda r: len(r.time_s))
    for ax, (name, index, scale) in zip(axes.ravel()[:5], panels, strict=True):
        for rec in recs:
            _plot_output(ax, rec, index, scale)
        _plot_reference(ax, longest, index, scale)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    ax = axes[1, 2]
    for rec in recs:
        _motor_line(ax, rec, 2)
    ax.axhline(recs[0].u_max_rad_s[2] * RAD_S_TO_RPM, color="r", lw=0.8, label=LIMIT_LABEL)
    ax.set_ylabel("motor 3 (RPM)")
    ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    return _finish(fig, axes, "Fig. 9: motor 3 limited to 2700 RPM (x, y, z steps)")


def _robustness(plt: Any, records: Records) -> Any | None:
    kinds = ("mpc", "pid", "backstepping")
    cases = [c for c, _ in ROBUSTNESS_CASES]
    if not any(f"robust-{k}-{c}" in records for k in kinds for c in cases):
        return None
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 5))
    width = 0.27
    x = np.arange(len(cases))
    values: dict[str, tuple[list[float], list[float], list[float | None]]] = {}
    for kind in kinds:
        rms: list[float] = []
        tilt: list[float] = []
        lost: list[float | None] = []
        for case in cases:
            rec = records.get(f"robust-{kind}-{case}")
            if rec is None:
                rms.append(np.nan)
                tilt.append(np.nan)
                lost.append(None)
                continue
            sel = rec.time_s >= rec.spec.rms_after_s
            err = (
                rec.outputs[sel, 2] - rec.reference[sel, 2]
                if kind == "pid"
                else np.linalg.norm(rec.outputs[sel, 0:3] - rec.reference[sel, 0:3], axis=1)
            )
            lost.append(rec.lost_at_s)
            rms.append(
                float(np.sqrt(np.mean(err**2))) if len(err) and rec.lost_at_s is None else np.nan
            )
            tilt.append(float(np.degrees(np.max(np.abs(rec.outputs[:, 3:5])))))
        values[kind] = (rms, tilt, lost)
    finite = [v for kind in kinds for v in values[kind][0] if np.isfinite(v)]
    top = 10.0 * max(finite) if finite else 1.0
    bottom = 0.3 * min(finite) if finite else 1e-6
    for i, kind in enumerate(kinds):
        rms, tilt, lost = values[kind]
        label = CONTROLLER_LABELS[kind] + (" (z error)" if kind == "pid" else "")
        colour = f"C{i}"
        offset = x + (i - 1) * width
        a.bar(offset, rms, width, label=label, color=colour)
        b.bar(offset, tilt, width, label=CONTROLLER_LABELS[kind], color=colour)
        for position, lost_at, peak in zip(offset, lost, tilt, strict=True):
            if lost_at is None:
                continue
            a.bar(position, top - bottom, width, bottom=bottom, color="none", edgecolor=colour,
                  hatch="//", lw=1.0)  # fmt: skip
            a.text(position, math.sqrt(top * bottom), f"lost at {lost_at:.1f} s", rotation=90,
                   ha="center", va="center", fontsize=7, color="k")  # fmt: skip
            b.text(position, peak + 1.0, "lost", ha="center", va="bottom", fontsize=7)
    a.set_ylim(bottom, top)
    for ax, name in (
        (a, "helix RMS error after 10 s (m, log)"),
        (b, "peak tilt (deg)"),
    ):
        ax.set_xticks(x, cases, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3, axis="y")
        ax.legend(fontsize=8)
    a.set_yscale("log")
    fig.suptitle("Robustness on the helix (40 s, RMS over t >= 10 s; hatched: lost, no RMS)")
    fig.tight_layout()
    return fig


FIGURES: dict[str, Callable[[Any, Records], Any | None]] = {
    "fig3_horizons": _fig3,
    "fig4_constraints": _pair(
        ("mpc-5.3-constrained", "mpc-5.3-unconstrained"),
        "Fig. 4: with (constrained) and without the +-5 deg bands",
        band=True,
    ),
    "fig5_helix": _fig5,
    "fig6_pid": _pair(("mpc-z-step", "pid-z-step"), "Fig. 6: MPC and PID", band=True),
    "fig7_backstepping": _pair(
        ("mpc-xyz-step", "backstepping-xyz-step"), "Fig. 7: MPC and backstepping", band=True
    ),
    "fig8_motors": _fig8,
    "fig9_asymmetric": _fig9,
    "robustness": _robustness,
}


def draw(names: Sequence[str], records: Records, out_dir: Path) -> tuple[list[Path], str]:
    """Draw the named figures into ``out_dir`` as PNG.

    Returns:
        (files written, a one-line note for the terminal and the report).
    """
    plt = pyplot()
    if plt is None:
        return [], "matplotlib is not installed: figures skipped (pip install 'offboard[plots]')"
    written: list[Path] = []
    for name in dict.fromkeys(names):
        fig = FIGURES[name](plt, records)
        if fig is None:
            continue
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written, f"{len(written)} figures drawn"


__all__ = ["FIGURES", "draw", "pyplot"]
