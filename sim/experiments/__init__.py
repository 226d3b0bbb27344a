"""Section 5 of the paper, reproduced: experiments, metrics, figures and a report.

``offboard-sim experiment NAME --out DIR`` (or ``python -m sim.experiments NAME --out DIR``)
flies the experiment's flights through a swappable backend (in-process by default), writes
``metrics.json``, PNG figures that mirror the paper's Figs. 3-9 and ``report.md``, which sets
each claim of the paper beside our measured number.

Modules: :mod:`~sim.experiments.flights` (what a flight is and what it records),
:mod:`~sim.experiments.backend` (who flies it), :mod:`~sim.experiments.scenarios` (the
paper's flights), :mod:`~sim.experiments.metrics`, :mod:`~sim.experiments.claims`,
:mod:`~sim.experiments.plots`, :mod:`~sim.experiments.report` and
:mod:`~sim.experiments.runner` (experiments by name).
"""

from sim.experiments.cli import register

__all__ = ["register"]
