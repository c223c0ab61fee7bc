"""Which arm paints the door best: the ``jaxkin arms`` study (UR3e, UR5e, UR10e, Panda, xArm7).

    python experiments/compare_arms.py            # 8 starts × 150 steps per arm
    python experiments/compare_arms.py --quick    # 4 starts × 40 steps (a smoke run)

This one stays a door to the command (``jaxkin.studies.arms``): it optimises each arm's
placement with Levenberg–Marquardt inside the optimiser, then plans the job there, and compiling
that takes minutes per arm on a small machine. Writes ``benchmarks/arms.json`` (``--quick``:
``results/arms_quick.json``) and ``figures/arms.png``.
"""

import sys
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from jaxkin.studies.arms import main

    raise SystemExit(main(sys.argv[1:]))
