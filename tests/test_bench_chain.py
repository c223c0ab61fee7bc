"""The general-chain benchmark's rules: every row checked against the float64 reference before
it is timed, the peers on the same URDF, per joint over the UR5e DH fast path.

Timings are not asserted (timing is not a test); what makes a row comparable is.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import jaxkin as jk
from jaxkin.studies import bench_chain, tables


@pytest.fixture(scope="module")
def tiny_record(tmp_path_factory):
    """A tiny run through the command line (pinned child): the fast path and the Panda."""
    pytest.importorskip("pytorch_kinematics", reason="the peers come with the bench extra")
    out = tmp_path_factory.mktemp("bench_chain")
    argv = ["--quick", "--n", "80", "--arms", "ur5e_dh", "panda", "--out", str(out)]
    assert bench_chain.main(argv) == 0
    return json.loads((out / "fk_chain.json").read_text())


def test_every_row_agreed_with_the_reference_before_it_was_timed(tiny_record):
    rows = tiny_record["rows"]
    got = {(r["op"], r["arm"], r["library"], r["dtype"]) for r in rows}
    want = {(op, "ur5e_dh", "jaxkin", "float32") for op in bench_chain.OPS}
    for op in bench_chain.OPS:
        want |= {(op, "panda", "jaxkin", "float32"), (op, "panda", "pinocchio", "float64")}
        want |= {(op, "panda", "pytorch_kinematics", "float32")}
    assert got == want, got
    for r in rows:
        assert r["status"] == "timed", r
        assert r["max_abs_diff"] <= r["check_tol"] == bench_chain.CHECK_TOL[r["dtype"]], r
        assert r["ns"] > 0 and r["ns_per_joint"] == pytest.approx(r["ns"] / r["joints"])
        assert r["joints"] == (6 if r["arm"] == "ur5e_dh" else 7)
        limit = {"pinocchio": bench_chain.LOOP_N[True], "pytorch_kinematics": bench_chain.TORCH_N}
        assert r["timed_n"] == min(limit.get(r["library"], 80), 80)
        assert ("compile_s" in r) == (r["library"] == "jaxkin")
    # Pinocchio (its own URDF parser and algorithms) agrees with the reference to 1e-12:
    # the reference itself is right, FK and Jacobian
    pin_rows = [r for r in rows if r["library"] == "pinocchio"]
    assert len(pin_rows) == 2 and max(r["max_abs_diff"] for r in pin_rows) <= 1e-12


def test_ratios_are_per_joint_over_the_fast_path_and_the_table_renders(tiny_record):
    rows = tiny_record["rows"]
    for op in bench_chain.OPS:
        fast = next(r for r in rows if (r["op"], r["arm"]) == (op, "ur5e_dh"))
        assert fast["per_joint_vs_fast_path"] == fast["cpu_per_joint_vs_fast_path"] == 1.0
        for r in (r for r in rows if r["op"] == op):
            wall = r["ns_per_joint"] / fast["ns_per_joint"]
            cpu = (r["cpu_ns"] / r["joints"]) / (fast["cpu_ns"] / 6)
            assert r["per_joint_vs_fast_path"] == pytest.approx(wall, rel=1e-12)
            assert r["cpu_per_joint_vs_fast_path"] == pytest.approx(cpu, rel=1e-12)
    targets = tiny_record["targets"]
    assert [(t["op"], t["arm"]) for t in targets] == [("fk", "panda"), ("jacobian", "panda")]
    for t in targets:
        for clock in ("cpu", "wall"):
            c = t[clock]
            assert sorted(c["ahead_of"] + c["behind"]) == ["pinocchio", "pytorch_kinematics"]
            assert c["met"] == (c["per_joint_vs_fast_path"] <= 2 and not c["behind"])
        assert t["met"] == (t["cpu"]["met"] and t["wall"]["met"])
    text = tables.render("bench-chain", {"fk_chain": tiny_record})
    assert text.count("| Franka Panda | 7 | pytorch_kinematics | float32 | 80 |") == 2, text
    assert "1-min load" in text and "(quick)" in text


def test_a_row_that_disagrees_with_the_reference_is_not_timed():
    robot = jk.ur5e(dtype="float64")
    q = bench_chain.configurations(robot, bench_chain.CHECK_N)
    assert np.all((q >= np.asarray(robot.q_min)) & (q <= np.asarray(robot.q_max)))
    ref = bench_chain.reference(robot, q)["fk"]
    base = dict(op="fk", arm="ur5e_dh", joints=6, library="peer", dtype="float64", n=len(q))
    off = ref.copy()
    off[:, 0, 3] += 2e-9  # 2 nm: over the float64 tolerance
    row = bench_chain.check_and_time(base, lambda x: off, q, ref, 0.0, np.asarray)
    assert row["status"] == "disagrees" and "ns" not in row, row
    assert row["max_abs_diff"] == pytest.approx(2e-9, rel=1e-3)
    row = bench_chain.check_and_time(base, lambda x: ref, q, ref, 0.0, np.asarray)
    assert row["status"] == "timed" and row["max_abs_diff"] == 0.0 and row["ns"] >= 0
