"""The ``offboard-sim`` console script: one BLAS thread (``offboard.threads``), then the CLI.

Imports nothing numeric before the limit is set.
"""

from __future__ import annotations


def main() -> int:
    """Run ``offboard-sim`` with the process's BLAS limited to one thread."""
    from offboard.threads import limit_blas_threads

    limit_blas_threads()
    from sim.cli import main as cli_main

    return cli_main()
