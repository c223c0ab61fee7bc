"""The exhaustive placement sweep (100 000 candidates x 301 via-points by default), checked
against the optimiser, with heatmaps of the margin and the peak velocity over base x-y.

    python experiments/sweep_placement.py                    # default 40 x 25 x 10 x 10 grid
    python experiments/sweep_placement.py --grid 20 20 5 5   # any grid over x, y, z, stand-off

The candidate axis is sharded over every local device (``jaxkin.sharding.sharded_map``); on a
CPU, ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` (set before the run) splits it over
N host devices, and on a multi-GPU/TPU host all accelerators are used with no change.
Same program as ``jaxkin place --no-pareto``.
"""

import sys
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from jaxkin.studies.place import main

    raise SystemExit(main(["--no-pareto", *sys.argv[1:]]))
