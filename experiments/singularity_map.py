"""Singularity maps of the UR5e: joint-space and Cartesian grids, the door-plane map.

Same program as ``jaxkin singularities`` (see ``jaxkin/studies/singularities.py``); run
``python experiments/singularity_map.py --help`` for the options. Writes
``figures/singularity_*.png`` and ``results/singularities.json``.
"""

import sys
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from jaxkin.studies.singularities import main

    raise SystemExit(main(sys.argv[1:]))
