"""What a user looks at after a campaign, drawn from its Parquet results.

``offboard-sim campaign report DIR`` (and the end of every campaign) writes into ``DIR``:

* ``report.json``: per controller and reference, flights, survival rate, RMS quantiles; per
  varied parameter, survival rate and median RMS in bins of its values and the first failing
  value on each side of its default (the loss closest to the nominal vehicle); the survival map;
* ``survival_<parameter>.png``: survival rate against each varied parameter, per controller;
* ``survival_map.png``: survival rate over two parameters (the first two grid parameters, or
  the first two varied ones, or ``--map A,B``), one panel per controller;
* ``rms_histogram.png``: tracking RMS of the flights that survived, per controller;
* ``report.md``: the tables, linking the figures.

A flight survives when it stays finite, within the spec's tilt and the altitude band for
its whole duration; RMS is the 3-D position error over ``t >= rms_after_s``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sim.campaign.engine import MANIFEST, CampaignError, read_results
from sim.campaign.spec import PARAMETERS, CampaignSpec, spec_from_mapping

BINS = 8
"""Bins of a continuous parameter's values."""
_BY_NAME = {p.name: p for p in PARAMETERS}


@dataclass(frozen=True)
class Results:
    """The campaign's results as numpy columns (one entry per flight)."""

    columns: dict[str, np.ndarray]

    @property
    def flights(self) -> int:
        """Number of flights with results."""
        return len(self.columns["index"])

    def where(self, mask: np.ndarray) -> Results:
        """The flights where ``mask`` holds."""
        return Results({k: v[mask] for k, v in self.columns.items()})


def load_results(out: Path) -> Results:
    """The results in ``out`` (see :func:`sim.campaign.engine.read_results`)."""
    table = read_results(out)
    return Results(
        {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}
    )


def _spec(out: Path) -> CampaignSpec:
    """The spec kept in ``out`` (files it names relative to where it was read from).

    Raises:
        CampaignError: ``out`` is not a campaign's results directory.
    """
    if not (out / MANIFEST).is_file() or not (out / "spec.yaml").is_file():
        raise CampaignError(f"{out} is not a campaign results directory (no {MANIFEST})")
    manifest = json.loads((out / MANIFEST).read_text())
    raw = yaml.safe_load((out / "spec.yaml").read_text())
    return spec_from_mapping(raw, str(out / "spec.yaml"), Path(manifest.get("base_dir", out)))


def _bins(
    values: np.ndarray, grid: Sequence[float] | None
) -> list[tuple[float, float, np.ndarray]]:
    """(low, high, mask) per bin: one per grid value, else BINS equal bins over the range."""
    if grid is not None:
        return [(v, v, np.isclose(values, v)) for v in sorted(set(grid))]
    lo, hi = float(np.min(values)), float(np.max(values))
    if hi <= lo:
        return [(lo, hi, np.ones(len(values), dtype=bool))]
    edges = np.linspace(lo, hi, BINS + 1)
    out = []
    for i in range(BINS):
        last = i == BINS - 1
        mask = (values >= edges[i]) & (
            (values <= edges[i + 1]) if last else (values < edges[i + 1])
        )
        out.append((float(edges[i]), float(edges[i + 1]), mask))
    return out


def _rms_stats(r: Results) -> dict[str, float | None]:
    ok = r.columns["survived"]
    rms = r.columns["tracking_rms_m"][ok]
    if not len(rms):
        return {"rms_median_m": None, "rms_p95_m": None}
    return {
        "rms_median_m": float(np.median(rms)),
        "rms_p95_m": float(np.percentile(rms, 95)),
    }


def first_failing(
    values: np.ndarray, survived: np.ndarray, default: float
) -> dict[str, float | None]:
    """The lost flights' values closest to ``default`` above and below it (None: no loss)."""
    lost = values[~survived]
    above = lost[lost > default]
    below = lost[lost < default]
    at = bool(np.any(np.isclose(lost, default)))
    return {
        "above": float(np.min(above)) if len(above) else None,
        "below": float(np.max(below)) if len(below) else None,
        "at_default": at,
    }


def _first_failing_alone(g: Results, name: str, varied: Sequence[str]) -> dict[str, Any]:
    """The first failing value of ``name`` with every other varied parameter at its default
    (``alone``: a grid line through nominal), or, when the campaign has no such flights, over
    all flights whatever the others (``alone`` false)."""
    alone = np.ones(g.flights, dtype=bool)
    for other in varied:
        if other != name:
            v = g.columns[f"p_{other}"]
            alone &= np.isclose(v, _default(other, v))
    sub = g.where(alone) if len(set(g.columns[f"p_{name}"][alone].tolist())) > 1 else g
    values = sub.columns[f"p_{name}"]
    return {
        "first_failing": first_failing(values, sub.columns["survived"], _default(name, values)),
        "alone": sub is not g or len(varied) == 1,
    }


def _default(name: str, values: np.ndarray) -> float:
    d = _BY_NAME[name].default
    return float(np.nanmedian(values)) if math.isnan(d) else d


def summarise(
    spec: CampaignSpec, r: Results, map_axes: tuple[str, str] | None = None
) -> dict[str, Any]:
    """Everything ``report.json`` holds."""
    varied = list(spec.varied)
    grids = {n: d.values for n, d in spec.grid}
    groups: list[dict[str, Any]] = []
    for ref in spec.references:
        for ctrl in spec.controllers:
            g = r.where(
                (r.columns["reference"] == ref.name) & (r.columns["controller"] == ctrl.name)
            )
            if not g.flights:
                continue
            survived = g.columns["survived"]
            entry: dict[str, Any] = {
                "reference": ref.name,
                "controller": ctrl.name,
                "flights": g.flights,
                "survival": float(np.mean(survived)),
                **_rms_stats(g),
                "parameters": {},
            }
            for name in varied:
                values = g.columns[f"p_{name}"]
                bins = []
                for lo, hi, mask in _bins(values, grids.get(name)):
                    sub = g.where(mask)
                    bins.append(
                        {
                            "low": lo,
                            "high": hi,
                            "flights": sub.flights,
                            "survival": float(np.mean(sub.columns["survived"]))
                            if sub.flights
                            else None,
                            **_rms_stats(sub),
                        }
                    )
                entry["parameters"][name] = {
                    "bins": bins,
                    **_first_failing_alone(g, name, varied),
                }
            groups.append(entry)
    axes = map_axes or _map_axes(spec)
    return {
        "name": spec.name,
        "flights": r.flights,
        "flights_planned": spec.flights,
        "varied": varied,
        "groups": groups,
        "survival_map": _survival_map(spec, r, axes) if axes else None,
    }


def _map_axes(spec: CampaignSpec) -> tuple[str, str] | None:
    grid = [n for n, _ in spec.grid]
    names = grid if len(grid) >= 2 else list(spec.varied)
    return (names[0], names[1]) if len(names) >= 2 else None


def _survival_map(spec: CampaignSpec, r: Results, axes: tuple[str, str]) -> dict[str, Any]:
    grids = {n: d.values for n, d in spec.grid}
    a, b = axes
    bins_a = _bins(r.columns[f"p_{a}"], grids.get(a))
    bins_b = _bins(r.columns[f"p_{b}"], grids.get(b))
    panels = []
    for ref in spec.references:
        for ctrl in spec.controllers:
            sel = (r.columns["reference"] == ref.name) & (r.columns["controller"] == ctrl.name)
            rate = [
                [
                    float(np.mean(r.columns["survived"][sel & ma & mb]))
                    if np.any(sel & ma & mb)
                    else None
                    for _, _, mb in bins_b
                ]
                for _, _, ma in bins_a
            ]
            panels.append({"reference": ref.name, "controller": ctrl.name, "survival": rate})
    return {
        "x": a,
        "y": b,
        "x_bins": [[lo, hi] for lo, hi, _ in bins_a],
        "y_bins": [[lo, hi] for lo, hi, _ in bins_b],
        "panels": panels,
    }


def _fmt(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}g}"


def markdown(summary: dict[str, Any], figures: Sequence[str]) -> str:
    """``report.md`` from the summary."""
    lines = [
        f"# Campaign {summary['name']}",
        "",
        f"{summary['flights']} of {summary['flights_planned']} flights have results.",
        "",
        "| reference | controller | flights | survival | RMS median (m) | RMS p95 (m) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for g in summary["groups"]:
        lines.append(
            f"| {g['reference']} | {g['controller']} | {g['flights']} "
            f"| {100 * g['survival']:.1f} % | {_fmt(g['rms_median_m'])} | {_fmt(g['rms_p95_m'])} |"
        )
    if summary["varied"]:
        lines += [
            "",
            "## First failing value of each parameter",
            "",
            "The lost flight closest to the nominal value, above and below it (- : none lost);",
            "*alone*: with every other varied parameter at its default (a grid line through",
            "nominal), else whatever the others were.",
            "",
            "| reference | controller | parameter | below | above | alone |",
            "|---|---|---|---:|---:|---|",
        ]
        for g in summary["groups"]:
            for name, p in g["parameters"].items():
                f = p["first_failing"]
                lines.append(
                    f"| {g['reference']} | {g['controller']} | {name} | {_fmt(f['below'], 4)} "
                    f"| {_fmt(f['above'], 4)} | {'yes' if p['alone'] else 'no'} |"
                )
    if figures:
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def _draw(summary: dict[str, Any], r: Results, out: Path) -> list[str]:
    """The PNGs; [] without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    names: list[str] = []
    groups = summary["groups"]
    for name in summary["varied"]:
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for g in groups:
            bins = g["parameters"][name]["bins"]
            x = [(b["low"] + b["high"]) / 2 for b in bins]
            y = [np.nan if b["survival"] is None else 100 * b["survival"] for b in bins]
            ax.plot(x, y, marker="o", label=f"{g['controller']} / {g['reference']}")
        ax.set_xlabel(f"{name} ({_BY_NAME[name].description})")
        ax.set_ylabel("survival (%)")
        ax.set_ylim(-5, 105)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        file = f"survival_{name}.png"
        fig.savefig(out / file, dpi=100)
        plt.close(fig)
        names.append(file)
    smap = summary["survival_map"]
    if smap:
        panels = smap["panels"]
        cols = min(len(panels), 3)
        rows = math.ceil(len(panels) / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
        xb, yb = np.array(smap["x_bins"]), np.array(smap["y_bins"])
        for ax, panel in zip(axes.flat, panels, strict=False):
            grid = np.array(
                [[np.nan if v is None else 100 * v for v in row] for row in panel["survival"]]
            )
            image = ax.imshow(
                grid.T, origin="lower", aspect="auto", vmin=0, vmax=100, cmap="RdYlGn",
                extent=(0, len(xb), 0, len(yb)),
            )  # fmt: skip
            ax.set_xticks(
                np.arange(len(xb)) + 0.5,
                [f"{(lo + hi) / 2:.3g}" for lo, hi in xb],
                rotation=45,
                fontsize=7,
            )
            ax.set_yticks(
                np.arange(len(yb)) + 0.5, [f"{(lo + hi) / 2:.3g}" for lo, hi in yb], fontsize=7
            )
            ax.set_title(f"{panel['controller']} / {panel['reference']}", fontsize=9)
            ax.set_xlabel(smap["x"], fontsize=8)
            ax.set_ylabel(smap["y"], fontsize=8)
            fig.colorbar(image, ax=ax, label="survival (%)")
        for ax in list(axes.flat)[len(panels) :]:
            ax.axis("off")
        fig.tight_layout()
        fig.savefig(out / "survival_map.png", dpi=100)
        plt.close(fig)
        names.append("survival_map.png")
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ok = r.columns["survived"]
    rms_ok = r.columns["tracking_rms_m"][ok]
    if len(rms_ok):
        lo, hi = max(float(np.min(rms_ok)), 1e-4), max(float(np.max(rms_ok)), 1e-3)
        edges = np.geomspace(lo, hi * 1.0001, 30) if hi > lo else np.array([lo * 0.9, lo * 1.1])
        for g in groups:
            sel = (
                ok
                & (r.columns["controller"] == g["controller"])
                & (r.columns["reference"] == g["reference"])
            )
            label = f"{g['controller']} / {g['reference']}"
            bins = [float(e) for e in edges]
            ax.hist(r.columns["tracking_rms_m"][sel], bins=bins, histtype="step", label=label)
        ax.set_xscale("log")
    ax.set_xlabel("tracking RMS of the survivors (m)")
    ax.set_ylabel("flights")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "rms_histogram.png", dpi=100)
    plt.close(fig)
    names.append("rms_histogram.png")
    return names


def write_report(
    out: Path, map_axes: tuple[str, str] | None = None, plots: bool = True
) -> dict[str, Any]:
    """Write ``report.json``, the PNGs and ``report.md`` into ``out``; return the summary.

    Raises:
        CampaignError: ``out`` has no results.
        ConfigError: its ``spec.yaml`` is invalid, or a ``map_axes`` name is not a varied
            parameter.
    """
    from offboard.errors import ConfigError

    spec = _spec(out)
    if map_axes is not None:
        for name in map_axes:
            if f"p_{name}" not in {f"p_{p.name}" for p in PARAMETERS}:
                raise ConfigError("not a campaign parameter", key=name)
    results = load_results(out)
    summary = summarise(spec, results, map_axes)
    figures = _draw(summary, results, out) if plots else []
    (out / "report.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "report.md").write_text(markdown(summary, figures))
    return summary


__all__ = ["Results", "first_failing", "load_results", "markdown", "summarise", "write_report"]
