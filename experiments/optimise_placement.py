"""Optimise the UR5e base placement and the door offset (same program as ``jaxkin place``).

    python experiments/optimise_placement.py            # optimiser, sweep, Pareto front
    python experiments/optimise_placement.py --quick    # a small smoke run

Writes ``results/placement.{json,md}`` and ``figures/placement_*.png``.
"""

import sys
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from jaxkin.studies.place import main

    raise SystemExit(main(sys.argv[1:]))
