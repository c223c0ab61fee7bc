"""Benchmark inverse kinematics against the peer libraries.

Usage: ``python experiments/bench_ik.py [--quick]``; writes ``results/bench_ik.json`` and prints
the Markdown table (see :mod:`jaxkin.studies.bench_ik`).
"""

from __future__ import annotations

import sys

from jaxkin.studies.bench_ik import main

if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
