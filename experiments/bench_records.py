"""Rerun every benchmark and study behind the README's numbers, then regenerate its tables.

    python experiments/bench_records.py            # everything (benchmarks + studies)
    python experiments/bench_records.py --no-studies

1. ``jaxkin bench`` writes ``benchmarks/bench_kinematics.json`` and ``benchmarks/bench_ik.json``;
2. the studies write their reports to ``results/`` (``jaxkin paint``, ``jaxkin place`` with
   its speed and time studies, ``jaxkin singularities --bench``; figures to ``figures/``);
3. ``python -m jaxkin.studies.tables --import-results results/`` copies those reports into
   ``benchmarks/`` and rewrites every generated block of ``README.md`` and ``docs/*.md``.
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-bench", action="store_true", help="keep the benchmark records")
    parser.add_argument("--no-studies", action="store_true", help="keep the study records")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from jaxkin.studies.tables import STUDIES

    steps = [] if args.no_bench else ["jaxkin bench"]
    steps += [] if args.no_studies else [command for _, command in STUDIES.values()]
    for command in steps:
        print(f"$ {command}", flush=True)
        argv_ = shlex.split(command)
        code = subprocess.call([sys.executable, "-m", "jaxkin.cli", *argv_[1:]], cwd=ROOT)
        if code not in (0, 1):  # jaxkin paint exits 1 for an infeasible plan: still a result
            print(f"{command} failed with exit code {code}", file=sys.stderr)
            return code
    tables = [sys.executable, "-m", "jaxkin.studies.tables"]
    if not args.no_studies:
        tables += ["--import-results", "results"]
    return subprocess.call(tables, cwd=ROOT)


if __name__ == "__main__":
    raise SystemExit(main())
