"""The LM-alone benchmark's rules: one criterion (the NumPy FK) for every library, the same
targets and first seeds, restarts of the failing targets only, unreachable targets never solved.

Timings are not asserted (timing is not a test); what makes a row comparable is.
"""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

import jaxkin as jk
from jaxkin.studies import bench_lm, tables


@pytest.fixture(scope="module")
def tiny_record(tmp_path_factory):
    """A tiny run through the command line (pinned child): the UR5e, jaxkin and optik-py."""
    pytest.importorskip("optik", reason="the peers come with the bench extra")
    out = tmp_path_factory.mktemp("bench_lm")
    argv = ["--quick", "--n", "40", "--far", "6", "--arms", "ur5e", "--peers", "optik"]
    assert bench_lm.main([*argv, "--out", str(out)]) == 0
    return json.loads((out / "bench_lm.json").read_text())


def test_every_row_is_judged_by_the_same_criterion(tiny_record):
    rows = tiny_record["rows"]
    got = {(r["arm"], r["library"], r["targets"]) for r in rows}
    want = {
        ("ur5e", lib, kind) for lib in ("jaxkin", "optik") for kind in ("reachable", "unreachable")
    }
    assert got == want, got
    for r in rows:
        assert r["status"] == "timed" and r["threshold"] == bench_lm.THRESHOLD, r
        assert r["n"] == (40 if r["targets"] == "reachable" else 6), r
        assert 1 <= r["mean_attempts"] <= r["max_attempts"] <= 1 + bench_lm.RESTARTS, r
        assert r["solved_pct"] <= r["solved_loose_pct"], r
        if r["targets"] == "unreachable":  # never solved, every attempt spent
            budget = 1 + bench_lm.RESTARTS
            assert r["solved"] == 0 and r["max_attempts"] == r["mean_attempts"] == budget, r
    for r in (r for r in rows if r["library"] == "jaxkin"):
        # jaxkin's converged flag: never on a target the independent FK does not accept
        assert r["flagged_but_not_solved"] == 0 and "compile_s" in r, r
    mine = next(r for r in rows if (r["library"], r["targets"]) == ("jaxkin", "reachable"))
    assert mine["solved_pct"] >= 95.0, mine  # LM alone with restarts solves nearly all
    targets = {t["target"]: t for t in tiny_record["targets"]}
    assert targets["UR5e: unreachable, 0 converged"]["met"] is True
    assert targets["UR5e: solved ≥ 99.9 %"]["met"] is None  # not full size: not judged
    text = tables.render("bench-lm", {"bench_lm": tiny_record})
    assert "| UR5e | optik-py | unreachable | 6 | 0.00 |" in text, text
    assert "(quick)" in text and "1-min load" in text


def test_the_criterion_fk_is_the_chain_law_and_rejects_2_nm():
    """The NumPy FK equals jk.fk_reference on the URDF arms; a pose 2e-9 m or rad off fails."""
    for robot in (jk.ur5e(dtype="float64"), jk.panda(dtype="float64")):
        data = bench_lm.targets(robot, 16, 4)
        q = data["q0"]
        ref = np.asarray(jax.vmap(lambda x, r=robot: jk.fk_reference(r, x))(q))
        assert np.max(np.abs(bench_lm.chain_fk_np(robot, q) - ref)) <= 1e-12
        T = bench_lm.chain_fk_np(robot, q)
        assert bench_lm.solved(robot, q, T).all()
        off = T.copy()
        off[:, 2, 3] += 2e-9
        assert not bench_lm.solved(robot, q, off).any()
        c, s = np.cos(2e-9), np.sin(2e-9)
        turned = T @ np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
        assert not bench_lm.solved(robot, q, turned).any()
        nan = q.copy()
        nan[0, 0] = np.nan
        assert not bench_lm.solved(robot, nan, T)[0]
        # targets come from in-limit configurations; unreachable ones lie beyond the reach
        lo, hi = bench_lm.seed_box(robot)
        assert np.all((q >= lo) & (q <= hi))
        assert np.all(np.linalg.norm(data["T_far"][:, :3, 3], axis=-1) > 2.0)


def test_peer_restarts_reseed_only_the_failing_targets():
    robot = jk.ur5e(dtype="float64")
    rng = np.random.default_rng(0)
    lo, hi = bench_lm.seed_box(robot)
    truth = rng.uniform(lo, hi, (12, 6))
    T = bench_lm.chain_fk_np(robot, truth)
    calls = []

    def attempt(T_sub, q_seed):
        """Solves the first 8 targets at once; the last 4 on a seed's third try."""
        calls.append(len(T_sub))
        q = np.full(q_seed.shape, np.nan)
        for k, Tk in enumerate(T_sub):
            idx = int(np.argmin(np.abs(T[:, :3, 3] - Tk[:3, 3]).sum(-1)))
            if idx < 8 or len(calls) >= 3:
                q[k] = truth[idx]
        return q

    q0 = rng.uniform(lo, hi, (12, 6))
    q, ok, tries = bench_lm.restart_rounds(robot, attempt, T, q0, restarts=5)
    assert calls == [12, 4, 4] and ok.all()
    assert np.max(np.abs(q - truth)) == 0.0
    assert tries.tolist() == [1] * 8 + [3] * 4
