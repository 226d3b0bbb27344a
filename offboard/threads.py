"""One BLAS thread per process.

The controller's and the plant's matrices are small (tens of rows). BLAS worker threads gain
nothing on them, and OpenBLAS's workers busy-wait after each call: on a 2-core companion
computer they take a core from the 20 Hz loop and show up as latency spikes (measured with
``offboard bench mpc``: step p99 2.2-2.8x the bare solve with workers, about 2.0x without).
The limit must be in the environment before numpy loads, so the console scripts set it
first thing (``offboard.entry``, ``sim.entry``) and process launchers pass it to children.
An explicit setting in the environment always wins.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded_environment(env: Mapping[str, str]) -> dict[str, str]:
    """A copy of ``env`` with every BLAS thread count set to 1 where ``env`` leaves it unset."""
    return {**dict.fromkeys(BLAS_THREAD_VARIABLES, "1"), **env}


def limit_blas_threads() -> None:
    """Set the BLAS thread counts of this process to 1 where unset (before numpy loads)."""
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
