"""The scripts in experiments/ run from a clone and write JSON whose numbers make sense.

Every non-benchmark script runs at its small size, in two Python processes side by side (each
runs its scripts one after the other, so JAX is imported and shared compilations are made once
per process); then each JSON is checked against what the script claims and, where a committed
record in benchmarks/ holds the same quantity, against that record.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "experiments"
#: (script, its small-size arguments), split over two processes
JOBS = (
    (("paint_triangle.py", []), ("ik_batch.py", ["--quick"])),
    (
        ("sweep_placement.py", ["--quick"]),
        ("compare_branches.py", []),
        ("singularity_map.py", ["--quick"]),
    ),
)
RUNNER = """
import runpy, sys
sys.path.insert(0, sys.argv[1])
out = sys.argv[2]
for script, args in {jobs!r}:
    sys.argv = [script, *args, "--out", out]
    try:
        runpy.run_path(sys.path[0] + "/" + script, run_name="__main__")
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise SystemExit(f"{{script}} exited {{exc.code}}")
"""


def _record(name: str) -> dict:
    return json.loads((ROOT / "benchmarks" / f"{name}.json").read_text())["data"]


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiments")
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT))
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", RUNNER.format(jobs=jobs), str(EXPERIMENTS), str(out)],
            cwd=out,  # nothing may depend on the working folder
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for jobs in JOBS
    ]
    for proc in procs:
        log, _ = proc.communicate(timeout=300)
        assert proc.returncode == 0, log[-4000:]
    return out


def _load(out: Path, name: str) -> dict:
    png = (out / f"{name}.png").read_bytes()
    assert png[:4] == b"\x89PNG" and len(png) > 10_000, f"{name}.png is not a drawn figure"
    return json.loads((out / f"{name}.json").read_text())


def test_every_script_is_tested():
    tested = {script for jobs in JOBS for script, _ in jobs}
    scripts = {p.name for p in EXPERIMENTS.glob("*.py") if not p.name.startswith("_")}
    thin = {
        "bench_gpu.py",
        "bench_ik.py",
        "bench_kinematics.py",
        "bench_records.py",
        "cold_start.py",  # two whole jaxkin paint runs; the command is tested by test_paint.py
        "compare_arms.py",
        "film_timing.py",
        "optimise_placement.py",
        "sweep_multihost.py",  # run in one and two processes by test_distributed.py
    }
    assert scripts - thin == tested, sorted(scripts - thin ^ tested)


def test_paint_triangle_passes_every_check_as_the_committed_report_does(out):
    d = _load(out, "paint_triangle")
    assert d["feasible"] and d["failing"] == [] and d["law"] == "corner", d["failing"]
    assert all(r["passed"] for r in d["checks"] if r["gating"])
    assert 0 <= d["tracking_max_m"] < 1e-4
    record = {r["name"]: r for r in _record("paint")["plan"]["checks"]}
    assert [r["name"] for r in d["checks"]] == list(record)
    for r in d["checks"]:
        want = record[r["name"]]["worst_margin"]
        assert r["worst_margin"] == pytest.approx(want, rel=1e-6, abs=1e-9), r["name"]
    assert d["branch"] == _record("paint")["plan"]["branch_label"]


def test_ik_batch_solves_every_target_by_the_independent_check(out):
    d = _load(out, "ik_batch")
    assert d["targets"] == 1_000 and d["tolerance"] == 1e-9
    assert d["success_rate"] >= 0.999, d
    assert d["converged_but_wrong"] == 0, "ik claimed convergence the NumPy FK does not confirm"
    assert d["converged_rate"] <= d["success_rate"] + 1e-12
    assert d["in_limits_rate"] == 1.0
    assert d["max_pos_err_m"] <= 1e-9 and d["max_rot_err_rad"] <= 1e-9
    assert 0 < d["same_solution_as_sampled_rate"] < 1  # another of the 8 branches is fine


def test_sweep_placement_finds_feasible_cells_and_reproduces_the_seed(out):
    d = _load(out, "sweep_placement")
    assert d["candidates"] == 30 and d["grid_shape"] == [6, 5]
    assert 0 < d["feasible_share"] < 1
    best = d["best"]
    assert best["feasible"] and min(best["margins"].values()) >= 0
    rec = _record("placement")
    seed, record = d["seed"], rec["seed"]
    assert seed["feasible"] == record["feasible"]
    if not record["feasible"]:  # the manual placement with the spray gun: out of reach for both
        assert seed["margins"]["reach"] < 0 and record["margins"]["reach"] < 0
        return
    for key in ("manipulability", "peak_velocity", "objective"):
        assert seed[key] == pytest.approx(record[key], rel=1e-9), key
    # the script's path is the closed form's; the study's is LM's, whose reach margin is +1
    # where every via-point converged (no existence arguments without the closed form)
    lm = rec["optimiser"].get("solver") == "lm"
    for key, value in record["margins"].items():
        if lm and key == "reach":
            assert value == 1.0 and seed["margins"][key] > 0, (value, seed["margins"][key])
            continue
        assert seed["margins"][key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_compare_branches_reports_each_branch_and_the_planners_choice(out):
    d = _load(out, "compare_branches")
    assert d["via_points"] == 301 and len(d["branches"]) == 8
    assert d["planner_branch"] in d["usable_branches"]
    assert d["farthest_from_singularities"] in d["usable_branches"]
    assert d["fk_round_trip_max_m"] <= 1e-9
    for r in d["branches"]:
        assert 0 <= r["valid_share"] <= 1 and r["valid_everywhere"] == (r["valid_share"] == 1)
        if r["valid_everywhere"]:
            assert r["travel_rad"] > 0 and 0 < r["peak_joint_speed_radps"] < 100
            assert all(0 < v < math.pi for v in r["min_distance_rad"].values()), r


def test_singularity_map_path_clears_the_thresholds(out):
    d = _load(out, "singularity_map")
    assert d["path_valid"] and d["path_branch"] == _record("paint")["plan"]["branch_label"]
    for family, limit in d["path_thresholds"].items():
        assert d["path_min_factor"][family] >= limit, family
    assert 0 < d["path_min_distance_rad"] < math.pi / 2
    # the share of the door-plane grid the nozzle reaches perpendicular (0.42 at the default
    # placement, the base 1.04 m from the door)
    assert d["grid_x_z"] == [36, 28] and 0.3 < d["plane_reachable_share"] <= 1
    assert d["path_min_distance_rad"] <= d["plane_max_distance_rad"] < math.pi
