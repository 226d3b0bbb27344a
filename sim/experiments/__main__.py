"""``python -m sim.experiments NAME --out DIR``."""

import sys

from sim.experiments.cli import main

sys.exit(main())
