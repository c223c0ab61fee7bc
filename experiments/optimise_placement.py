"""Optimise the UR5e base placement and the door offset: the ``jaxkin place`` study.

    python experiments/optimise_placement.py            # optimiser, sweep, Pareto front
    python experiments/optimise_placement.py --quick    # a small smoke run

This one stays a door to the command (``jaxkin.studies.place``): the multi-start optimiser
differentiates through the whole path's IK, and compiling it takes minutes on a small machine.
For a script that computes by itself, see ``sweep_placement.py``. Writes
``results/placement/`` and ``figures/placement_*.png``.
"""

import sys
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from jaxkin.studies.place import main

    raise SystemExit(main(sys.argv[1:]))
