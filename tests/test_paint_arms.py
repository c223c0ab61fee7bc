"""The painting study on an arm without the UR closed form: ``jaxkin paint --robot panda``.

One run (no figures) is shared by the tests, with the compact spray valve (0.03 m nozzle): the
shipped placement file is the UR5e's, and at its manual placement the Panda reaches every
via-point with the valve but not with the 0.15 m spray gun. The via-points come from
Levenberg–Marquardt alone; the report must say so (no closed-form gap, branch "none"), use the
generic singularity check instead of the UR det-J factors, and write no URScript. From the
exported CSV the nozzle
is recomputed with Pinocchio on the shipped Panda URDF (independent of jaxkin's chain model)
and compared with the moving triangle; the least singular value of the nozzle Jacobian is
recomputed from Pinocchio's Jacobian.
"""

import csv
import json
import math

import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest
from test_paint import _ideal_nozzle

import jaxkin as jk
from jaxkin.models import ARMS, urdf_path
from jaxkin.painting.checks import CHECKS, GENERIC_CHECKS, GENERIC_GATING
from jaxkin.painting.scene import load_scene
from jaxkin.studies import _io
from jaxkin.studies import paint as study

UR_FACTORS = {"wrist", "elbow", "shoulder"}
#: the Panda with the compact spray valve, at its manual placement
PANDA_TOML = '[robot]\npreset = "panda"\n[tool]\nnozzle_offset_m = [0.0, 0.0, 0.03]\n'
PANDA_SCENE = load_scene(PANDA_TOML)


def _ik_handles_seven_joints() -> bool:
    robot = jk.panda(dtype=jnp.float64)
    try:
        jk.ik(robot, np.eye(4), np.zeros(7), config=jk.IKConfig(max_iters=1))
    except ValueError:
        return False
    return True


@pytest.fixture(scope="module")
def panda_run(tmp_path_factory, cache_dir):
    if not _ik_handles_seven_joints():
        pytest.skip("jaxkin.ik in this build solves only 6-joint arms")
    out = tmp_path_factory.mktemp("paint_panda")
    config = out / "panda.toml"
    config.write_text(PANDA_TOML)
    argv = [
        "--config",
        str(config),
        "--out",
        str(out),
        "--no-figures",
        "--cache-dir",
        str(cache_dir),
    ]
    rc = study.main(argv + ["--repeats", "1", "--quiet"])
    run = out / study.RUN_NAME
    manifest = _io.read_run(run)
    with open(run / "paint_trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    return dict(
        rc=rc,
        run=run,
        manifest=manifest,
        report=json.loads((run / "paint_report.json").read_text()),
        markdown=(run / "paint_report.md").read_text(),
        header=rows[0],
        data=np.array(rows[1:], dtype=float),
    )


def test_bad_robot_name_exits_2_before_computing(tmp_path, capsys):
    rc = study.main(["--robot", "kuka", "--out", str(tmp_path), "--no-figures", "--quiet"])
    assert rc == _io.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "robot override must be one of" in err and "'panda'" in err and "kuka" in err
    assert not (tmp_path / study.RUN_NAME).exists()


def test_generic_check_list_has_no_ur_factors():
    names = [c[0] for c in GENERIC_CHECKS]
    assert not UR_FACTORS & set(names) and "singularity" in names
    assert "singularity" in GENERIC_GATING and not UR_FACTORS & set(GENERIC_GATING)
    assert [c[0] for c in CHECKS if c[0] not in UR_FACTORS] == [
        n for n in names if n != "singularity"
    ]


def test_report_names_the_robot_and_lm_alone(panda_run):
    r = panda_run["report"]
    assert r["robot"]["name"] == "panda" and r["robot"]["n_joints"] == 7
    assert r["robot"]["closed_form"] is False and r["robot"]["family"] != "ur"
    assert "panda.urdf" in r["robot"]["source"] and r["scene"]["robot"] == "panda"
    for key in ("plan", "baseline"):
        ik = r[key]["ik"]
        assert ik["converged"] == ik["via_points"] == 301, (key, ik)
        assert ik["pos_err_max_m"] <= 1e-10 and ik["rot_err_max_rad"] <= 1e-10
        assert ik["closed_form_gap_rad"] is None and r[key]["branch_label"] == "none"
        assert 0.0 < r[key]["max_joint_step_rad"] < 0.1
    md = panda_run["markdown"]
    assert "no closed form" in md and "agree to" not in md and "Robot: panda (7 joints)" in md


def test_checks_are_the_generic_ones(panda_run):
    r = panda_run["report"]
    names = [c["name"] for c in r["plan"]["checks"]]
    assert names == [c[0] for c in GENERIC_CHECKS]
    rows = {c["name"]: c for c in r["plan"]["checks"]}
    sing = rows["singularity"]
    assert sing["gating"] and sing["limit"] == PANDA_SCENE.sigma_min
    assert sing["value"] == pytest.approx(r["plan"]["singularity_min"]["sigma_min"], abs=1e-9)
    assert r["plan"]["singularity_joint_distance_rad"] is None
    assert r["feasible"] == (not r["failing"]) and panda_run["rc"] == (0 if r["feasible"] else 1)
    assert set(r["failing"]) == {n for n in GENERIC_GATING if not rows[n]["passed"]}


def test_no_urscript_for_a_non_ur_arm(panda_run):
    assert not (panda_run["run"] / "paint.script").exists()
    assert "paint.script" not in panda_run["manifest"]["files"]
    assert panda_run["report"]["robot"]["program"] is None
    n = 7
    assert panda_run["header"] == (
        ["t"]
        + [f"q{i}" for i in range(1, n + 1)]
        + [f"qd{i}" for i in range(1, n + 1)]
        + [f"qdd{i}" for i in range(1, n + 1)]
        + ["spray"]
    )


def _pinocchio_panda():
    """Pinocchio model of the shipped Panda URDF, the fingers locked at 0 (closed)."""
    full = pin.buildModelFromUrdf(urdf_path("panda"))
    chain = [f"panda_joint{i}" for i in range(1, 8)]
    lock = [j for j in range(1, full.njoints) if full.names[j] not in chain]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    assert model.nq == 7
    return model, model.createData(), model.getFrameId(ARMS["panda"].tip_link)


def test_nozzle_by_pinocchio_follows_the_triangle(panda_run):
    """At every via-point (the CSV's spray rows) the nozzle, by Pinocchio FK of the URDF, is on
    the moving triangle (1e-9 m) with its axis on the door normal; joint steps as reported."""
    r, data = panda_run["report"], panda_run["data"]
    scene = PANDA_SCENE
    spray = data[:, -1] == 1
    t, q = data[spray, 0], data[spray, 1:8]
    assert len(t) == 301
    model, pdata, tip = _pinocchio_panda()
    yaw = r["scene"]["base_yaw"]
    R_wb = np.array(
        [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
    )
    p_wb = np.array(r["scene"]["base_xyz"])
    offset = np.array(r["scene"]["nozzle_offset_m"])
    nozzle, axis, sigma = [], [], []
    for qk in q:
        pin.computeJointJacobians(model, pdata, qk)
        pin.updateFramePlacements(model, pdata)
        F = pdata.oMf[tip]
        nozzle.append(p_wb + R_wb @ (F.translation + F.rotation @ offset))
        axis.append(R_wb @ F.rotation[:, 2])
        J = pin.getFrameJacobian(model, pdata, tip, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        rr = F.rotation @ offset  # flange → nozzle: v_nozzle = v_flange + ω × r
        skew = np.array([[0, -rr[2], rr[1]], [rr[2], 0, -rr[0]], [-rr[1], rr[0], 0]])
        J_noz = np.vstack([J[:3] - skew @ J[3:], J[3:]])
        sigma.append(np.linalg.svd(J_noz, compute_uv=False)[-1])
    err = np.linalg.norm(np.array(nozzle) - _ideal_nozzle(scene, t), axis=-1)
    assert err.max() < 2e-9, err.max()
    inward = np.array([0.0, 1.0, 0.0])  # door normal −y: the nozzle points along +y
    sin = np.linalg.norm(np.cross(np.array(axis), inward), axis=-1)
    assert np.all(np.array(axis) @ inward > 0) and sin.max() < 1e-8, sin.max()
    step = np.abs(np.diff(q, axis=0)).max()
    assert step == pytest.approx(r["plan"]["max_joint_step_rad"], abs=1e-9)
    # the fine grid holds these times: its minimum is at most theirs, and close (smooth path)
    s_min = r["plan"]["singularity_min"]["sigma_min"]
    assert s_min <= min(sigma) + 1e-9 and min(sigma) - s_min < 0.01
