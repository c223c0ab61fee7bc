"""Benchmark inverse kinematics against the peer solvers.

Usage: ``python experiments/bench_ik.py [--quick]``; writes ``benchmarks/bench_ik.json``
(``results/`` with ``--quick``) and prints the tables (see :mod:`jaxkin.studies.bench_ik`).
"""

from __future__ import annotations

import sys
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from jaxkin.studies.bench_ik import main

    raise SystemExit(main(sys.argv[1:]))
