"""Optimise the UR5e base placement and the door offset (same program as ``jaxkin place``).

    python experiments/optimise_placement.py            # optimiser, sweep, Pareto front
    python experiments/optimise_placement.py --quick    # a small smoke run

Writes ``results/placement.{json,md}`` and ``figures/placement_*.png``.
"""

import sys

from jaxkin.studies.place import main

if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
