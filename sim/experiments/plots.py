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
from sim.experiments.scenarios import HORIZONS_M, HORIZONS_N, ROBUSTNESS_CASES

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


def _six_panels(plt: Any, records: Sequence[FlightRecord], title: str, band: bool) -> Any:
    """x, y, z, roll, pitch, yaw of several flights, reference dashed."""
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for ax, (name, index, scale) in zip(axes.ravel(), PANELS + ANGLE_PANELS, strict=True):
        for rec in records:
            ax.plot(rec.time_s, rec.outputs[:, index] * scale, label=rec.spec.label)
        if records:
            ref = records[0]
            ax.plot(ref.time_s, ref.reference[:, index] * scale, "k--", lw=0.8, label="reference")
        if band and index in (3, 4):
            for level in (-PAPER_BAND_DEG, PAPER_BAND_DEG):
                ax.axhline(level, color="r", lw=0.8)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _fig3(plt: Any, records: Records) -> Any | None:
    n_sweep = [records.get(f"mpc-x-step-N{n}-M5") for n in HORIZONS_N]
    m_sweep = [records.get(f"mpc-x-step-N70-M{m}") for m in HORIZONS_M]
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for ax, sweep, title in ((a, n_sweep, "(a) M = 5"), (b, m_sweep, "(b) N = 70")):
        for rec in sweep:
            if rec is not None:
                ax.plot(rec.time_s, rec.outputs[:, 0], label=rec.spec.label)
        ax.axhline(10.0, color="k", ls="--", lw=0.8)
        ax.set_title(title)
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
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
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    y = rec.outputs
    ax.plot(rec.reference[:, 0], rec.reference[:, 1], rec.reference[:, 2], "k--", label="ref")
    ax.plot(y[:, 0], y[:, 1], y[:, 2], label="MPC")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend()
    ax.set_title("Fig. 5: helix tracking")
    return fig


def _motor_panels(plt: Any, recs: Sequence[FlightRecord], title: str) -> Any:
    fig, axes = plt.subplots(2, 2, figsize=(12, 6.5), sharex=True)
    for i, ax in enumerate(axes.ravel()):
        for rec in recs:
            ax.step(
                rec.time_s,
                rec.command_rad_s[:, i] * RAD_S_TO_RPM,
                where="post",
                lw=0.8,
                label=rec.spec.label,
            )
            ax.axhline(rec.u_max_rad_s[i] * RAD_S_TO_RPM, color="r", lw=0.6)
        ax.set_ylabel(f"motor {i + 1} (RPM)")
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _fig8(plt: Any, records: Records) -> Any | None:
    recs = [records[k] for k in ("mpc-xyz-step", "backstepping-xyz-step") if k in records]
    return _motor_panels(plt, recs, "Fig. 8: rotor speed commands") if recs else None


def _fig9(plt: Any, records: Records) -> Any | None:
    keys = ("mpc-xyz-step-m3-2700rpm", "backstepping-xyz-step-m3-2700rpm")
    recs = [records[k] for k in keys if k in records]
    if not recs:
        return None
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5))
    panels = (*PANELS, ("roll (deg)", 3, math.degrees(1.0)), ("pitch (deg)", 4, math.degrees(1.0)))
    for ax, (name, index, scale) in zip(axes.ravel()[:5], panels, strict=True):
        for rec in recs:
            ax.plot(rec.time_s, rec.outputs[:, index] * scale, label=rec.spec.label)
        ax.plot(recs[0].time_s, recs[0].reference[:, index] * scale, "k--", lw=0.8)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    ax = axes[1, 2]
    for rec in recs:
        ax.step(
            rec.time_s,
            rec.command_rad_s[:, 2] * RAD_S_TO_RPM,
            where="post",
            lw=0.8,
            label=rec.spec.label,
        )
    ax.axhline(recs[0].u_max_rad_s[2] * RAD_S_TO_RPM, color="r", lw=0.8, label="limit")
    ax.set_ylabel("motor 3 (RPM)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Fig. 9: motor 3 limited to 2700 RPM (x, y, z steps)")
    fig.tight_layout()
    return fig


def _robustness(plt: Any, records: Records) -> Any | None:
    kinds = ("mpc", "pid", "backstepping")
    cases = [c for c, _ in ROBUSTNESS_CASES]
    if not any(f"robust-{k}-{c}" in records for k in kinds for c in cases):
        return None
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 4.5))
    width = 0.27
    x = np.arange(len(cases))
    for i, kind in enumerate(kinds):
        rms, tilt = [], []
        for case in cases:
            rec = records.get(f"robust-{kind}-{case}")
            if rec is None:
                rms.append(np.nan)
                tilt.append(np.nan)
                continue
            sel = rec.time_s >= rec.spec.rms_after_s
            err = (
                rec.outputs[sel, 2] - rec.reference[sel, 2]
                if kind == "pid"
                else np.linalg.norm(rec.outputs[sel, 0:3] - rec.reference[sel, 0:3], axis=1)
            )
            rms.append(float(np.sqrt(np.mean(err**2))) if len(err) else np.nan)
            tilt.append(float(np.degrees(np.max(np.abs(rec.outputs[:, 3:5])))))
        label = "PID (z only)" if kind == "pid" else kind
        a.bar(x + (i - 1) * width, rms, width, label=label)
        b.bar(x + (i - 1) * width, tilt, width, label=kind)
    for ax, name in ((a, "helix RMS error (m, log)"), (b, "peak tilt (deg)")):
        ax.set_xticks(x, cases, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3, axis="y")
        ax.legend(fontsize=8)
    a.set_yscale("log")
    fig.suptitle("Robustness on the helix (40 s, RMS over t >= 10 s)")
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
