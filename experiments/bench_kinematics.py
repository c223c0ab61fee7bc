"""Benchmark FK, Jacobian, manipulability and IK against the peer libraries (``jaxkin bench``).

    python experiments/bench_kinematics.py            # N = 301, 10 000, 1 000 000; float32/64
    python experiments/bench_kinematics.py --quick    # a small smoke run (writes to results/)

Writes ``benchmarks/bench_kinematics.json`` and ``benchmarks/bench_ik.json`` and prints the
tables (see :mod:`jaxkin.studies.bench` and ``docs/benchmarks.md``).
"""

import sys
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from jaxkin.studies.bench import main

    raise SystemExit(main(sys.argv[1:]))
