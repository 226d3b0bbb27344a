"""The robustness study's PNG figures, drawn from its table rows and margins.

``margins_survival``: survived or lost per case and controller, step and helix;
``margins_rms``: helix RMS per case and controller (log scale);
``margins_bars``: the delay and lag margins per controller.
matplotlib is optional: without it nothing is drawn and the note says so.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.experiments.margin_targets import COLUMN_LABELS, COLUMNS
from sim.experiments.margins import MARGIN_AXES, REFERENCES
from sim.experiments.plots import pyplot

if TYPE_CHECKING:
    from sim.experiments.margins_run import StudyResult


def _survival(plt: Any, result: StudyResult) -> Any:
    cases = [r.case for r in result.rows]
    fig, axes = plt.subplots(1, 2, figsize=(13, 0.3 * len(cases) + 2.5), sharey=True)
    for ax, reference in zip(axes, REFERENCES, strict=True):
        grid = np.full((len(cases), len(COLUMNS)), np.nan)
        for i, row in enumerate(result.rows):
            for j, column in enumerate(COLUMNS):
                c = row.cells.get(reference, {}).get(column)
                if c is not None:
                    grid[i, j] = 1.0 if c.survived else 0.0
        ax.imshow(grid, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
        ax.set_xticks(range(len(COLUMNS)), [COLUMN_LABELS[c] for c in COLUMNS], rotation=30,
                      ha="right", fontsize=8)  # fmt: skip
        ax.set_yticks(range(len(cases)), cases, fontsize=7)
        ax.set_title(f"{reference}: survived (green) / lost (red)")
    fig.tight_layout()
    return fig


def _rms(plt: Any, result: StudyResult) -> Any:
    cases = [r.case for r in result.rows]
    fig, ax = plt.subplots(figsize=(14, 5))
    width = 0.8 / len(COLUMNS)
    x = np.arange(len(cases))
    for j, column in enumerate(COLUMNS):
        values = []
        for row in result.rows:
            c = row.cells.get("helix", {}).get(column)
            values.append(c.rms_m if c is not None and c.survived else np.nan)
        ax.bar(x + (j - (len(COLUMNS) - 1) / 2) * width, values, width, label=COLUMN_LABELS[column])
    ax.set_xticks(x, cases, rotation=45, ha="right", fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("helix RMS after 10 s (m, log)")
    ax.grid(True, alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _bars(plt: Any, result: StudyResult) -> Any:
    columns = list(result.margins)
    fig, ax = plt.subplots(figsize=(11, 4.5))
    width = 0.4
    x = np.arange(len(columns))
    for i, axis in enumerate(MARGIN_AXES):
        values = []
        for column in columns:
            m = result.margins[column].get(axis)
            values.append(m.survived_ms if m is not None and m.survived_ms is not None else 0.0)
        ax.bar(x + (i - 0.5) * width, values, width, label=f"{axis} margin (ms)")
    ax.set_xticks(x, columns, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("largest value survived on the step (ms)")
    ax.grid(True, alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


FIGURES: dict[str, Callable[[Any, StudyResult], Any]] = {
    "margins_survival": _survival,
    "margins_rms": _rms,
    "margins_bars": _bars,
}


def draw(result: StudyResult, out_dir: Path) -> tuple[list[Path], str]:
    """Draw every figure of the study into ``out_dir``; (files, a one-line note)."""
    plt = pyplot()
    if plt is None:
        return [], "matplotlib is not installed: figures skipped (pip install 'offboard[plots]')"
    written = []
    for name, figure in FIGURES.items():
        fig = figure(plt, result)
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written, f"{len(written)} figures drawn"


__all__ = ["FIGURES", "draw"]
