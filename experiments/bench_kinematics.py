"""Benchmark FK, Jacobian and manipulability against the peer libraries (``jaxkin bench``).

Usage: ``python experiments/bench_kinematics.py [--quick] [--sizes N ...] [--peers ...]``;
writes ``results/bench_kinematics.json`` and prints the Markdown table.
"""

from __future__ import annotations

import sys

from jaxkin.studies.bench import main

if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
