"""The benchmark's rules: one core, peers checked before they are timed, one IK criterion.

Timings are not asserted (timing is not a test); what makes a row comparable is.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import fk_numpy

import jaxkin as jk
from jaxkin.studies import _common, bench, bench_ik

DH = bench.dh_table(jk.ur5e())


@pytest.fixture(scope="module")
def pinned_record(tmp_path_factory):
    """A small ``jaxkin bench`` run through the command line (pinned child process)."""
    out = tmp_path_factory.mktemp("bench")
    argv = ["--quick", "--sizes", "301", "--ops", "fk", "manipulability"]
    argv += ["--peers", "numpy", "pinocchio", "--no-ik", "--out", str(out)]
    assert bench.main(argv) == 0
    return json.loads((out / "bench_kinematics.json").read_text())


def test_the_run_is_pinned_to_one_core_with_xla_single_threaded(pinned_record):
    threads = pinned_record["environment"]["threads"]
    assert len(threads["pinned_cpus"]) == 1, threads
    assert "--xla_cpu_multi_thread_eigen=false" in threads["xla_flags"], threads
    assert threads["omp_num_threads"] == "1"
    assert threads["policy"] == "every library on one CPU core"
    env = pinned_record["environment"]
    for key in ("cpu", "cpu_count", "timestamp_utc", "load_average_start", "load_average_end"):
        assert env[key] is not None, key
    assert {"numpy", "jax", "pin"} <= set(env["versions"]), env["versions"]


def test_every_timed_peer_agreed_with_jaxkin_first(pinned_record):
    rows = pinned_record["rows"]
    peers = [r for r in rows if r["library"] != "jaxkin"]
    assert {r["library"] for r in peers} == {"numpy", "pinocchio"}
    for r in peers:
        assert r["status"] == "timed", r
        assert r["max_abs_diff"] <= r["check_tol"] == bench.CHECK_TOL[r["dtype"]], r
        assert r["ns"] > 0 and r["timed_n"] <= r["n"]
    # float64-only peers never appear in a float32 row
    assert not [r for r in peers if r["library"] == "pinocchio" and r["dtype"] == "float32"]


def test_manipulability_closed_form_is_its_own_group(pinned_record):
    rows = [r for r in pinned_record["rows"] if r["op"] == "manipulability"]
    closed = [r for r in rows if r["group"] == "closed form"]
    from_j = [r for r in rows if r["group"] == "from the Jacobian"]
    assert {r["library"] for r in closed} == {"jaxkin"} and len(closed) == 2
    assert {r["library"] for r in from_j} == {"jaxkin", "numpy", "pinocchio"}
    assert "det(jk.jacobian" in next(r["method"] for r in from_j if r["library"] == "jaxkin")


def test_a_peer_that_disagrees_is_not_timed():
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, (80, 6))
    ref = bench.numpy_fk(DH, q)[: bench.CHECK_N]
    wrong = dict(DH, d=DH["d"] + np.array([0, 0, 0, 1e-6, 0, 0]))  # d4 off by 1 µm
    base = dict(op="fk", group="fk", n=80, dtype="float64")
    row = bench._peer_row(base, "numpy", (lambda x: bench.numpy_fk(wrong, x), ""), {}, q, ref, True)
    assert row["status"] == "disagrees" and "ns" not in row, row
    assert 5e-7 < row["max_abs_diff"] < 2e-6
    good = bench._peer_row(base, "numpy", (lambda x: bench.numpy_fk(DH, x), ""), {}, q, ref, True)
    assert good["status"] == "timed" and good["max_abs_diff"] <= 1e-15


def test_numpy_reference_fk_and_jacobian_are_right():
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, (20, 6))
    robot = jk.ur5e()
    T = bench.numpy_fk(DH, q)
    for k in range(len(q)):
        np.testing.assert_allclose(T[k], fk_numpy(robot, q[k])[0], atol=1e-14)
    # the Jacobian against central differences of the NumPy FK (position rows)
    J = bench.numpy_jacobian(DH, q)
    h = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        dp = (bench.numpy_fk(DH, q + dq) - bench.numpy_fk(DH, q - dq))[:, :3, 3] / (2 * h)
        np.testing.assert_allclose(J[:, :3, i], dp, atol=1e-8)
    np.testing.assert_allclose(
        bench.numpy_manipulability(DH, q), np.abs(np.linalg.det(J)), rtol=1e-12
    )


def _rot_z(a):
    T = np.eye(4)
    T[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return T


def test_pose_errors_measure_position_and_angle():
    T = np.stack([np.eye(4), _rot_z(0.3), _rot_z(math.pi - 1e-9)])
    T[0, :3, 3] = [3e-3, 4e-3, 0]
    pos, rot = bench.pose_errors(T, np.broadcast_to(np.eye(4), T.shape))
    np.testing.assert_allclose(pos, [5e-3, 0, 0], atol=1e-18)
    np.testing.assert_allclose(rot, [0, 0.3, math.pi - 1e-9], atol=1e-12)


def test_ik_criterion_uses_the_numpy_fk_position_and_rotation():
    q = np.random.default_rng(2).uniform(-2, 2, (6, 6))
    T = bench.numpy_fk(DH, q)
    bad = q.copy()
    bad[1, 5] += 1e-8  # joint 6 alone: the position barely moves, the rotation by 1e-8 rad
    bad[2] = np.nan  # no solution
    c = bench_ik.criterion(DH, bad, T, 1e-9)
    assert c["converged_pct"] == pytest.approx(100 * 4 / 6)
    assert c["max_pos_err_m"] <= 1e-15 and c["max_rot_err_rad"] <= 1e-14
    # all-solution sets: one wrong member fails its target; an empty set fails too
    sets = np.full((6, 8, 6), np.nan)
    sets[:, 0], sets[:, 1] = q, q
    sets[3, 1, 0] += 0.1
    sets[4] = np.nan
    c = bench_ik.criterion(DH, sets, T, 1e-9)
    assert c["converged_pct"] == pytest.approx(100 * 4 / 6)


def test_solution_sets_compare_modulo_two_pi_and_count_members():
    a = np.full((3, 8, 6), np.nan)
    a[:, 0], a[:, 1] = 0.5, -1.0
    b = a.copy()
    b[0, 0] += 2 * math.pi  # the same angle
    b[1, 1] += 1e-3  # a different solution
    b[2, 2] = 0.7  # one solution more
    np.testing.assert_array_equal(bench_ik.same_solutions(a, b), [True, False, False])


def test_an_ik_peer_that_disagrees_with_jaxkin_is_not_timed():
    q = np.random.default_rng(3).uniform(-2, 2, (5, 6))
    T = bench.numpy_fk(DH, q)
    ref = np.full((5, 8, 6), np.nan)
    ref[:, 0] = q
    b = bench_ik._Bench(DH, quick=True, log=lambda _: None)
    other = ref.copy()
    other[2, 0, 3] += 0.5
    b.add("closed form, all solutions", "peer", "", "t", T, lambda: other, seeds="—", ref=ref)
    b.add("closed form, all solutions", "peer", "", "t", T, lambda: ref, seeds="—", ref=ref)
    bad, good = b.rows
    assert bad["status"] == "disagrees" and "run_ms" not in bad and bad["agree_pct"] == 80.0
    assert good["status"] == "timed" and good["agree_pct"] == 100.0 and good["run_ms"] > 0
    # a one-solution row must be one of jaxkin's solutions; its choice is only reported
    b.add("closed form + selection", "peer", "", "t", T, lambda: q, seeds="1", ref=(ref, q + 1))
    row = b.rows[-1]
    assert row["status"] == "timed" and row["same_choice_pct"] == 0.0, row
    off = q.copy()
    off[4, 1] += 1e-3  # not a closed-form solution of target 4
    b.add("closed form + selection", "peer", "", "t", T, lambda: off, seeds="1", ref=(ref, q))
    row = b.rows[-1]
    assert row["status"] == "disagrees" and row["agree_pct"] == 80.0 and "run_ms" not in row


def test_seeds_are_the_same_for_everyone_and_not_solutions():
    np.testing.assert_array_equal(bench_ik.random_seeds(), bench_ik.random_seeds())
    q0 = np.array([0.123, -1.26, 2.04, -0.71, 1.5701, 0.049])
    np.testing.assert_array_equal(bench_ik.seed_for_path(q0), [0.1, -1.3, 2.0, -0.7, 1.6, 0.0])


def test_a_peer_that_does_not_import_is_skipped_loudly(monkeypatch):
    def missing(dh, dtype):
        raise ImportError("No module named 'roboticstoolbox'")

    monkeypatch.setattr(bench, "rtb_ops", missing)
    said = []
    loaded, versions, skipped = bench._load_peers(["numpy", "rtb"], DH, said.append)
    assert set(skipped) == {"rtb"} and "roboticstoolbox" in skipped["rtb"]
    assert any("SKIPPING rtb" in line for line in said), said
    assert {p for p, _ in loaded} == {"numpy"} and "numpy" in versions


def test_best_of_times_warm_calls_apart_from_the_first():
    calls = []

    def fn():
        calls.append(None)
        return np.zeros(3)

    t = _common.best_of(fn, repeats=3)
    assert len(calls) == 4 and t.calls == 3  # one warm-up, three timed
    assert t.run_s >= 0 and t.run_cpu_s >= 0 and t.compile_s == max(t.first_s - t.run_s, 0.0)
    _, first = _common.call_timed(fn)
    calls.clear()
    t = _common.best_of(fn, budget_s=60.0, max_calls=5, first=first)
    assert len(calls) == t.calls == 5  # the caller's first call counts as the warm-up
    calls.clear()  # a first call longer than the budget: one timed call is enough
    assert _common.best_of(fn, budget_s=0.0, first=first).calls == len(calls) == 1
    with pytest.raises(ValueError, match="exactly one of repeats and budget_s"):
        _common.best_of(fn)


def test_reports_write_non_finite_numbers_as_null(tmp_path):
    path = _common.write_json(tmp_path / "sub" / "r.json", {"a": math.nan, "b": np.float32(2)})
    assert json.loads(path.read_text()) == {"a": None, "b": 2.0}


def test_speed_rows_check_the_peers_and_render(monkeypatch):
    """The speed benchmark's single-call rows: jaxkin's closed-form solution sets agree with
    ur-analytic-ik's (checked before a peer is timed), NumPy's FK with jaxkin's; a peer that is
    missing is recorded as skipped; the targets and the generated table follow the data."""
    from jaxkin.studies import bench_speed, tables_bench

    cf = bench_speed.closed_form_rows(calls=10, log=lambda *_: None)
    by = {r["library"]: r for r in cf}
    assert by["jaxkin"]["median_us"] > 0 and by["jaxkin"]["calls"] == 10
    ur = by["ur-analytic-ik"]
    assert ur.get("check") == "agrees" or "skipped" in ur, ur
    assert "check" in by["jaik"] or "skipped" in by["jaik"]
    fk = bench_speed.fk_rows(calls=10, log=lambda *_: None)
    numpy_row = {r["library"]: r for r in fk}["NumPy"]
    assert numpy_row["check_max_abs"] <= 1e-12 and numpy_row["median_us"] > 0
    sync = bench_speed.sync_rows(calls=10, rows=("fk",))  # a child with synchronous dispatch
    assert sync["async_dispatch"] is False and set(sync) == {"fk", "async_dispatch"}
    sync_numpy = {r["library"]: r for r in sync["fk"]}["NumPy"]
    assert sync_numpy["check_max_abs"] <= 1e-12 and sync["fk"][0]["median_us"] > 0
    dyn = bench_speed.dynamics_rows(n=500, log=lambda *_: None)
    assert dyn[1]["max_abs_diff_nm"] <= 1e-10 and dyn[0]["ns_per_config"] > 0
    sweep = dict(candidates=100_000, via_points=301, chunk=1000, devices=1, first_chunk_s=2.0,
                 seconds=29.0, cpu_seconds=50.0, feasible=7)  # fmt: skip
    data = dict(closed_form=cf, fk=fk, sync=sync, dynamics=dyn, sweep=sweep)
    data["targets"] = bench_speed.targets(data)
    sweep_target = data["targets"][-1]
    assert sweep_target["met"] and sweep_target["measured"] == 29.0
    record = dict(record="bench_speed", command="python -m jaxkin.studies.bench_speed ",
                  written_utc="2026-01-01T00:00:00Z", wall_s=1.0, data=data,
                  environment=_common.environment())  # fmt: skip
    md = tables_bench.bench_speed({"bench_speed": record})
    assert "100 000 candidates × 301 via-points" in md and "| 29.0 |" in md
    assert md.count("\n|") >= 11 and "inverse dynamics, 500 UR5e configurations" in md
    assert "FK, one call on 301 configurations [µs], median (min), synchronous CPU dispatch" in md
    assert "(median), synchronous CPU dispatch: ≤ 30 µs" in md


def test_suite_processes_report_their_compile_seconds(tmp_path):
    """``JAXKIN_TEST_COMPILE_LOG`` (the speed benchmark's suite row): a test process writes the
    seconds JAX spent tracing, lowering and compiling (here one small test, no cache)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, JAXKIN_TEST_COMPILE_LOG=str(tmp_path), JAXKIN_TEST_CACHE="off")
    test = "tests/test_fastmath.py::test_exact_values_and_signs"
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "0", "-p",
                           "no:cacheprovider", test], cwd=root, env=env, capture_output=True,
                          text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:]
    (part,) = [json.loads(p.read_text()) for p in tmp_path.glob("*.json")]
    assert set(part) == {"trace_s", "lower_s", "xla_compile_s"}
    assert part["xla_compile_s"] > 0 and part["trace_s"] > 0 and part["lower_s"] > 0
