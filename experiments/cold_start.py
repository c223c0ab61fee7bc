"""The cold start of ``jaxkin paint``: the whole command with an empty and with a filled cache.

    python experiments/cold_start.py                 # one cold and one warm run
    python experiments/cold_start.py --repeats 3     # the minimum of 3 of each
    python experiments/cold_start.py -- --no-gif     # options after -- go to jaxkin paint

Runs ``jaxkin paint`` (the shipped default scene, figures and GIF included) in a subprocess:
first with a new, empty JAX compilation cache folder (what a fresh install sees), then again
with the cache that run filled; each run writes into a temporary folder. Prints the wall and
CPU time of the whole command and the steps the report records (``timing.phases_s``, the
figure process's ``timing.figures_s``) for both, and writes ``benchmarks/cold_start.json``
(the wall times, the load average around each run, the JAX version and the CPU).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import tempfile
import time
from pathlib import Path

import _repo

from jaxkin.studies import _common
from jaxkin.studies.bench_speed import run_paint


def best(runs: list[dict]) -> dict:
    """The run with the least wall time."""
    return min(runs, key=lambda r: r["wall_s"])


def table(cold: dict, warm: dict) -> str:
    """The text table: the whole command, then each recorded step, cold beside warm [s]."""
    rows = [
        ("whole command (wall, measured outside)", cold["wall_s"], warm["wall_s"]),
        ("whole command (CPU, all processes)", cold["cpu_s"], warm["cpu_s"]),
        ("report total_s (process start → report)", cold["timing"]["total_s"],
         warm["timing"]["total_s"]),
    ]  # fmt: skip
    for group in ("phases_s", "figures_s"):
        for key in cold["timing"].get(group, {}):
            label = ("  step " if group == "phases_s" else "  figure process: ") + key
            rows.append((label, cold["timing"][group][key], warm["timing"][group].get(key)))
    lines = [f"{'':48s} {'cold':>8s} {'warm':>8s}"]
    for label, c, w in rows:
        w_text = f"{w:8.2f}" if w is not None else f"{'—':>8s}"
        lines.append(f"{label:48s} {c:8.2f} {w_text}")
    lines.append(
        f"load average (1 min) before: cold {cold['load_before'][0]}, warm "
        f"{warm['load_before'][0]} on {os.cpu_count()} cores"
    )
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    extra = argv[argv.index("--") + 1 :] if "--" in argv else []
    own = argv[: argv.index("--")] if "--" in argv else argv
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1, help="runs of each kind (min taken)")
    parser.add_argument("--json", type=Path, default=_repo.ROOT / "benchmarks" / "cold_start.json")
    parser.add_argument(
        "--root", type=Path, default=_repo.ROOT, help="the jaxkin checkout to run (default this)"
    )
    args = parser.parse_args(own)
    env = _common.environment()
    cold_runs, warm_runs = [], []
    with tempfile.TemporaryDirectory(prefix="jaxkin-cold-") as tmp:
        for k in range(args.repeats):
            cache = Path(tmp) / f"cache-{k}"
            cache.mkdir()
            cold_runs.append(run_paint(cache, Path(tmp) / f"cold-{k}", extra, args.root))
            warm_runs.append(run_paint(cache, Path(tmp) / f"warm-{k}", extra, args.root))
    cold, warm = best(cold_runs), best(warm_runs)
    print(table(cold, warm))
    record = dict(
        record="cold_start",
        command="python experiments/cold_start.py " + shlex.join(argv),
        source="experiments/cold_start.py",
        written_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        data=dict(
            paint_options=extra,
            root=str(args.root),
            repeats=args.repeats,
            cold=cold,
            warm=warm,
            cold_wall_s=[r["wall_s"] for r in cold_runs],
            warm_wall_s=[r["wall_s"] for r in warm_runs],
            environment=_common.finish_environment(env),
        ),
    )
    _common.write_json(args.json, record)
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
