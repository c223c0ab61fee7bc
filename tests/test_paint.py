"""The painting study end to end: every check of the verification recomputed independently.

One run of ``jaxkin paint`` on the default scene (no figures) is shared by the tests. From the
exported CSV alone the motion is rebuilt on the 1 kHz verification grid (a quintic Hermite per
interval from q, q̇, q̈ — exact for the cubic spline and the quintic leads); every check of
:func:`jaxkin.painting.planner.verify` is then recomputed here — a standard-DH forward
kinematics written
from UR's published table, the moving triangle from the task's formulas, capsule–plane
distances, finite differences, Pinocchio's RNEA — and compared with the report at a stated
tolerance. The robot program is parsed and range-checked, and must be refused for an unsafe
motion and absent for an infeasible plan.
"""

import csv
import errno
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from helpers import _leftovers, _one_line, _publish, _published, jtc_problems, urscript_problems
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxkin.painting import planner as paint
from jaxkin.painting.scene import default_scene, robot_for
from jaxkin.studies import _io, export
from jaxkin.studies import paint as study

# UR5e, standard DH (UR's published table): T_i = Rz(θ_i)·Tz(d_i)·Tx(a_i)·Rx(α_i)
UR5E_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
UR5E_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
UR5E_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])
Q_MAX = np.array([2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])  # elbow ±π
QD_MAX = np.pi  # rad/s, every joint
TAU_MAX = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])  # N·m
H = 1e-3  # the verification grid step [s] (1 kHz)


def _read_run(out):
    run = out / study.RUN_NAME
    manifest = _io.read_run(run)  # every listed file present, sizes and SHA-256 as recorded
    report = json.loads((run / "paint_report.json").read_text())
    with open(run / "paint_trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    script = run / "paint.script"
    return dict(
        manifest=manifest,
        report=report,
        header=rows[0],
        data=np.array(rows[1:], dtype=float),
        script=script.read_text() if script.exists() else None,
        run=run,
    )


@pytest.fixture(scope="module")
def default_run(tmp_path_factory, cache_dir):
    out = tmp_path_factory.mktemp("paint")
    argv = ["--out", str(out), "--no-figures", "--cache-dir", str(cache_dir), "--repeats", "1"]
    rc = study.main(argv + ["--quiet"])
    assert rc == 0, f"jaxkin paint on the default scene exited {rc}"
    return dict(rc=rc, out=out, **_read_run(out))


def _checks(report, key="plan"):
    return {c["name"]: c for c in report[key]["checks"]}


# ---------------------------------------------------------------------------------------
# independent references
# ---------------------------------------------------------------------------------------


def _dh(theta, d, a, alpha):
    """Batched Rz(θ)·Tz(d)·Tx(a)·Rx(α), ``theta (N,)`` → ``(N, 4, 4)``."""
    ct, st_, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    T = np.zeros(theta.shape + (4, 4))
    T[:, 0] = np.stack([ct, -st_ * ca, st_ * sa, a * ct], -1)
    T[:, 1] = np.stack([st_, ct * ca, -ct * sa, a * st_], -1)
    T[:, 2, 1], T[:, 2, 2], T[:, 2, 3], T[:, 3, 3] = sa, ca, d, 1.0
    return T


def _frames(q, base_xyz=(0.0, 0.0, 0.0), base_yaw=0.0):
    """World frames 0..6 ``(N, 7, 4, 4)`` of the UR5e with its base at ``base_xyz`` [m],
    turned ``base_yaw`` [rad] about world z."""
    c, s = math.cos(base_yaw), math.sin(base_yaw)
    T_wb = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    T_wb[:3, 3] = base_xyz
    T = np.broadcast_to(T_wb, (len(q), 4, 4))
    out = [T]
    for i in range(6):
        T = T @ _dh(q[:, i], UR5E_D[i], UR5E_A[i], UR5E_ALPHA[i])
        out.append(T)
    return np.stack(out, axis=1)


def _nozzle(frames, offset):
    """Nozzle position and axis ``(N, 3)`` each: ``offset`` along the flange frame."""
    F = frames[:, 6]
    return F[:, :3, 3] + F[:, :3, :3] @ offset, F[:, :3, 2]


def _ideal_nozzle(scene, t):
    """The moving triangle under the corner law, derived here in NumPy from the task's text:
    V1 (apex) → V2 (bottom right) → V3 (bottom left), T/3 per edge, a quintic smoothstep speed
    ramp of ``corner_blend`` into and out of each vertex, the door moving at ``v`` along +x."""
    L, Te, tb = scene.side, scene.T / 3, scene.corner_blend
    cx, cz = scene.bottom_centre
    V = np.array([[cx, cz + L * np.sqrt(3) / 2], [cx + L / 2, cz], [cx - L / 2, cz]])
    vc = L / (Te - tb)
    edge = np.minimum(np.floor(t / Te), 2).astype(int)
    tau = t - edge * Te

    def ramp(u):  # ∫ quintic smoothstep
        return u**4 * (2.5 - 3 * u + u**2)

    s = np.where(
        tau < tb,
        vc * tb * ramp(np.clip(tau / tb, 0, 1)),
        np.where(
            tau > Te - tb, L - vc * tb * ramp(np.clip((Te - tau) / tb, 0, 1)), vc * (tau - tb / 2)
        ),
    )
    d = (V[(edge + 1) % 3] - V[edge]) / L
    xz = V[edge] + s[:, None] * d
    x = scene.x0 + scene.conveyor_speed * t + xz[:, 0]
    return np.stack([x, np.full_like(x, scene.door_y - scene.standoff_nominal), xz[:, 1]], -1)


def _rebuild(t, q, qd, qdd, per):
    """The motion on a grid ``per`` times finer than the CSV, from the CSV alone.

    On each interval the quintic Hermite matching q, q̇, q̈ at both ends (exact for a cubic
    or quintic piece). Returns ``t (M,)`` and q, q̇, q̈, q⃛ ``(M, 6)``, ``M = per·(n−1) + 1``.
    """
    h = t[1] - t[0]
    assert np.allclose(np.diff(t), h, atol=1e-9)
    rows = []
    for x in (0.0, 1.0):  # p, p', p'' of Σ c_k u^k at u = 0 and u = 1
        rows.append([x**k for k in range(6)])
        rows.append([k * x ** (k - 1) if k >= 1 else 0.0 for k in range(6)])
        rows.append([k * (k - 1) * x ** (k - 2) if k >= 2 else 0.0 for k in range(6)])
    M = np.array(rows)
    b = np.stack([q[:-1], h * qd[:-1], h * h * qdd[:-1], q[1:], h * qd[1:], h * h * qdd[1:]], 1)
    c = np.linalg.solve(M, b.reshape(len(t) - 1, 6, -1))  # (n−1, 6 coefficients, 6 joints)
    u = np.arange(per) / per
    k = np.arange(6)

    def deriv(m, uu):  # d^m/du^m of the basis, (len(uu), 6)
        fall = np.prod([k - j for j in range(m)], axis=0) if m else np.ones(6)
        return fall * np.where(k >= m, uu[:, None] ** np.maximum(k - m, 0), 0.0)

    out = []
    for m in range(4):
        inner = np.einsum("uk,ikj->iuj", deriv(m, u), c).reshape(-1, 6)
        last = np.einsum("k,kj->j", deriv(m, np.ones(1))[0], c[-1])
        out.append(np.vstack([inner, last]) / h**m)
    t_f = t[0] + np.arange(per * (len(t) - 1) + 1) * (h / per)
    return (t_f, *out)


def _central(x, h, order):
    """Central finite differences of ``x (M, ...)`` at the interior samples (1st or 2nd)."""
    if order == 1:
        return (x[2:] - x[:-2]) / (2 * h)
    return (x[2:] - 2 * x[1:-1] + x[:-2]) / h**2


def _pinocchio_ur5e(robot):
    """The UR5e of the study in Pinocchio (inertias read from the robot; RNEA is Pinocchio's).

    Joint i sits at DH frame i−1; body i (its COM and inertia in DH frame i) hangs at the
    constant Tz(d)·Tx(a)·Rx(α); the payload is a point mass at the tool frame.
    """
    model = pin.Model()
    parent, placement = 0, pin.SE3.Identity()
    mass, com, inertia = (np.asarray(getattr(robot, k), float) for k in
                          ("link_mass", "link_com", "link_inertia"))  # fmt: skip
    for i in range(6):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        c, s = math.cos(UR5E_ALPHA[i]), math.sin(UR5E_ALPHA[i])
        X = pin.SE3(
            np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), np.array([UR5E_A[i], 0, UR5E_D[i]])
        )
        model.appendBodyToJoint(jid, pin.Inertia(float(mass[i]), com[i], inertia[i]), X)
        parent, placement = jid, X
    T = np.asarray(robot.T_flange_tool, float)
    c_payload = T[:3, :3] @ np.asarray(robot.payload_com, float) + T[:3, 3]
    payload = pin.Inertia(float(robot.payload_mass), c_payload, np.zeros((3, 3)))
    model.appendBodyToJoint(parent, payload, placement)
    model.gravity.linear = np.array([0.0, 0.0, -9.81])  # jaxkin.dynamics.GRAVITY
    return model


@pytest.fixture(scope="module")
def rebuilt(default_run):
    """The default run's motion rebuilt from its CSV at 1 kHz, with the NumPy FK of it."""
    scene = default_scene()
    data, header = default_run["data"], default_run["header"]
    assert header == ["t", *[f"{p}{i}" for p in ("q", "qd", "qdd") for i in range(1, 7)], "spray"]
    assert scene.base_yaw == 0.0  # the Pinocchio RNEA below takes gravity along base −z
    assert np.allclose(scene.nozzle_offset_m, [0.0, 0.0, 0.15])  # the shipped spray gun
    t, q, qd, qdd = data[:, 0], data[:, 1:7], data[:, 7:13], data[:, 13:19]
    per = int(round(scene.dt / H))
    t_f, q_f, qd_f, qdd_f, qddd_f = _rebuild(t, q, qd, qdd, per)
    frames = _frames(q_f, np.asarray(scene.base_xyz, float), float(scene.base_yaw))
    p, z = _nozzle(frames, np.asarray(scene.nozzle_offset_m))
    spray = (t_f >= -1e-9) & (t_f <= scene.T + 1e-9)
    return dict(
        scene=scene, t=t_f, q=q_f, qd=qd_f, qdd=qdd_f, qddd=qddd_f, frames=frames, p=p, z=z,
        spray=spray, csv=data,
    )  # fmt: skip


def _close(name, ours, report, atol, rtol=0.0):
    ours, report = np.asarray(ours, float), np.asarray(report, float)
    assert ours.shape == report.shape, (name, ours.shape, report.shape)
    err = np.max(np.abs(ours - report) - rtol * np.abs(report))
    assert err <= atol, f"{name}: independent {ours} vs report {report} (excess {err:.3g})"


# ---------------------------------------------------------------------------------------
# the run and its report
# ---------------------------------------------------------------------------------------


def test_default_scene_passes_every_check_including_torques(default_run):
    assert default_run["rc"] == 0
    report = default_run["report"]
    assert report["feasible"] and report["failing"] == []
    assert report["run_id"] == default_run["manifest"]["run_id"]  # the report names its run
    checks = _checks(report)
    for name in paint.GATING:
        assert checks[name]["passed"], (name, checks[name])
    assert report["plan"]["n_fine"] == 5001  # 1 kHz over the spray window and both leads


def test_report_puts_the_manual_and_the_optimised_placement_side_by_side(default_run):
    r = default_run["report"]
    pl, s = r["placement"], r["scene"]
    assert pl["source"] == "placement file" and pl["file"].endswith("placements/ur5e.json")
    chosen = [s["base_xyz"][0], s["base_xyz"][1], s["base_xyz"][2], s["base_yaw"], s["x0"]]
    assert [pl["chosen"]["z"][k] for k in ("x", "y", "z", "yaw", "x0")] == chosen
    assert pl["chosen"]["z"]["standoff"] == s["standoff_nominal"]
    assert list(pl["manual"]["z"].values()) == s["manual_placement"]
    assert pl["chosen"]["feasible"] is True and pl["manual"]["feasible"] is False
    assert pl["made_by"]["study"] == "jaxkin place"
    md = (default_run["run"] / "paint_report.md").read_text()
    assert "## Placement" in md and "| manual (seed) | chosen (placement file) |" in md
    assert "jaxkin/painting/placements/ur5e.json (shipped)" in md


def test_film_of_the_default_run_matches_the_straight_stroke_at_cruise_speed(default_run):
    """On the edges the nozzle cruises at L / (T/3 − blend) relative to the door, so the film
    there is the closed-form straight-stroke peak ``Q·TE / (√(2π) σ v)`` at that speed
    (derived here from the report's own scene and model numbers); paint builds up at the
    corners, where the nozzle rests; the map is in the NPZ."""
    f, s = default_run["report"]["film"], default_run["report"]["scene"]
    m = f["model"]
    sigma = m["sigma_ref_m"] * s["standoff_nominal"] / m["standoff_ref_m"]
    cruise = s["side"] / (s["T"] / 3 - s["corner_blend"])
    stripe = m["solids_flow_m3ps"] * m["transfer_efficiency"] / (math.sqrt(2 * math.pi) * sigma)
    assert f["mean_um"] == pytest.approx(1e6 * stripe / cruise, rel=5e-3)
    assert f["band_m"] == pytest.approx(sigma, rel=1e-12)
    assert len(f["corner_buildup"]) == 3 and min(f["corner_buildup"]) > 1.5
    assert 0 < f["band_cv"] < 1 and 0 < f["band_min_max"] < 1
    assert f["grid"]["cell_m"] == pytest.approx(study.FILM_CELL_M)
    assert "## Film thickness" in (default_run["run"] / "paint_report.md").read_text()
    with np.load(default_run["run"] / "paint_fine.npz") as npz:
        h, x, z = npz["film_thickness_um"], npz["film_x"], npz["film_z"]
    assert h.shape == (len(z), len(x)) and h.min() >= 0.0
    assert h.max() >= f["band_max_um"] * (1 - 1e-9)  # the stripe band is part of the map


def test_seed_timing_is_reported_failing_torques(default_run):
    report = default_run["report"]
    base = _checks(report, "baseline")
    assert not base["torque"]["passed"]
    assert max(base["torque"]["value"]) > 150.0, base["torque"]["value"]
    assert not base["qdd_limits"]["passed"]
    assert "torque" in report["baseline"]["failing"]
    # the seed's own check (static gravity torques) would have passed
    assert max(report["baseline"]["static_gravity_peak_Nm"]) < 150.0


def test_margins_passes_and_feasibility_follow_from_the_values(default_run):
    """margin = limit − value (or value − limit for lower bounds), pass ⇔ every margin ≥ 0,
    feasible ⇔ every gating check passes; the robot uses UR's published limits. (The report
    rounds values and margins to 1e-9.)"""
    report = default_run["report"]
    checks = _checks(report)
    upper = ("qd_limits", "qdd_limits", "qddd_limits", "torque", "torque_rated", "tracking")
    for name in upper + ("nozzle_angle",):
        c = checks[name]
        _close(name, c["margin"], np.asarray(c["limit"]) - np.asarray(c["value"]), 2e-9)
    for name in ("wrist", "elbow", "shoulder", "paint_speed"):
        c = checks[name]
        _close(name, c["margin"], np.asarray(c["value"]) - np.asarray(c["limit"]), 2e-9)
    for name in ("door_clearance", "floor_clearance"):
        c = checks[name]
        _close(name, c["margin"], np.asarray(c["value"]) - c["limit"], 2e-9)
    lo, hi = checks["standoff"]["value"]
    s_lo, s_hi = checks["standoff"]["limit"]
    _close("standoff", checks["standoff"]["margin"], min(lo - s_lo, s_hi - hi), 2e-9)
    for c in checks.values():
        assert c["passed"] == (np.min(c["margin"]) >= 0), c
        assert c["worst_margin"] == pytest.approx(np.min(c["margin"]), abs=1e-9)
    gating = [n for n in paint.GATING if not checks[n]["passed"]]
    assert report["failing"] == gating and report["feasible"] == (not gating)
    _close("q limit", checks["q_limits"]["limit"], Q_MAX, 1e-6)
    _close("q̇ limit", checks["qd_limits"]["limit"], np.full(6, QD_MAX), 1e-6)
    _close("torque limit", checks["torque"]["limit"], TAU_MAX, 1e-9)


# ---------------------------------------------------------------------------------------
# every check of the verification, recomputed from the CSV
# ---------------------------------------------------------------------------------------


def test_csv_rebuild_is_consistent(default_run, rebuilt):
    """The CSV's velocity column is the derivative of its position column (central finite
    differences at 100 Hz, error ≤ dt²/6·max|q⃛|), and the motion starts and ends at rest."""
    data, scene = rebuilt["csv"], rebuilt["scene"]
    t, q, qd = data[:, 0], data[:, 1:7], data[:, 7:13]
    assert np.allclose(np.diff(t), scene.dt) and t[0] == -scene.lead
    assert t[-1] == pytest.approx(scene.T + scene.lead)
    assert np.array_equal(data[:, 19].astype(bool), (t >= -1e-9) & (t <= scene.T + 1e-9))
    tol = scene.dt**2 / 6 * np.abs(rebuilt["qddd"]).max() + 1e-6
    err = np.abs(_central(q, scene.dt, 1) - qd[1:-1]).max()
    assert err <= tol, (err, tol)
    assert np.allclose(qd[[0, -1]], 0.0, atol=1e-9) and np.allclose(data[[0, -1], 13:19], 0.0)
    assert len(rebuilt["t"]) == default_run["report"]["plan"]["n_fine"]


def test_ik_tracking_standoff_and_nozzle_angle(default_run, rebuilt):
    """Nozzle by the NumPy FK vs the moving triangle over the spray window: tracking error
    (2e-9 m), stand-off band (1e-9 m), angle to the door normal (1e-9 rad), via-points hit."""
    scene, spray = rebuilt["scene"], rebuilt["spray"]
    checks = _checks(default_run["report"])
    t, p, z = rebuilt["t"][spray], rebuilt["p"][spray], rebuilt["z"][spray]
    err = np.linalg.norm(p - _ideal_nozzle(scene, t), axis=-1)
    _close("tracking", err.max(), checks["tracking"]["value"], 2e-9)
    _close("tracking_max_m", err.max(), default_run["report"]["plan"]["tracking_max_m"], 2e-9)
    assert err.max() <= scene.tracking_tol
    # every via-point (every 10th sample of the window) is reached: the IK found them all
    missed = int(np.sum(err[::10] > 1e-8))
    assert missed == checks["ik"]["value"] == 0, err[::10].max()
    standoff = scene.door_y - p[:, 1]  # the door is the plane y = door_y, normal −y
    _close("standoff", [standoff.min(), standoff.max()], checks["standoff"]["value"], 2e-9)
    into_door = np.array([0.0, 1.0, 0.0])
    angle = np.arctan2(np.linalg.norm(np.cross(z, into_door), axis=-1), z @ into_door)
    _close("nozzle_angle", angle.max(), checks["nozzle_angle"]["value"], 2e-9)


def test_via_points_are_solved_by_lm_and_agree_with_the_closed_form(default_run):
    """The report's IK is LM over all 301 via-points: every one converged to 1e-10 and within
    1e-10 rad of the closed form it was seeded with."""
    ik = default_run["report"]["plan"]["ik"]
    assert ik["converged"] == ik["via_points"] == 301
    assert ik["pos_err_max_m"] <= 1e-10 and ik["rot_err_max_rad"] <= 1e-10
    assert 0.0 <= ik["closed_form_gap_rad"] <= 1e-10


@pytest.mark.parametrize("hold_spin", [False, True])
def test_lm_refinement_pulls_a_perturbed_seed_back_onto_the_targets(hold_spin):
    """Seeded 1e-3 rad away from the closed form, LM returns to it (pose mode: the same
    configuration; axis mode: the same position and nozzle axis, every via-point converged)."""
    import jax.numpy as jnp

    from jaxkin.painting import task

    scene = default_scene()
    robot = robot_for(scene)
    targets = task.tool_targets(scene, task.via_times(scene))
    Tb = task.base_pose(scene)
    q_cf, valid, _ = paint.solve_via_points(scene, robot, targets, Tb, hold_spin)
    assert bool(jnp.all(valid))
    seed = q_cf + 1e-3 * np.sin(np.arange(q_cf.size)).reshape(q_cf.shape)
    res = paint.refine_via_points(robot, targets, Tb, seed, hold_spin)
    assert bool(jnp.all(res.converged))
    assert float(jnp.max(res.pos_err)) <= 1e-10 and float(jnp.max(res.rot_err)) <= 1e-10
    if not hold_spin:
        np.testing.assert_allclose(res.q, q_cf, atol=1e-8)


def test_joint_positions_velocities_accelerations_jerks(default_run, rebuilt):
    """Peaks over the whole motion: positions (1e-9 rad); velocities and accelerations by
    central finite differences of the rebuilt positions at 1 kHz (error ≤ h²/6·max|q⃛| and
    h/3·max|q⃛| across the spline's jerk steps) and by the rebuild's own derivatives (1e-7);
    jerks by the rebuild (1e-2 rad/s³)."""
    checks = _checks(default_run["report"])
    q, jerk = rebuilt["q"], np.abs(rebuilt["qddd"]).max()
    _close("q_limits value", np.abs(q).max(0), checks["q_limits"]["value"], 2e-9)
    margin = np.minimum(q + Q_MAX, Q_MAX - q).min(0)
    _close("q_limits margin", margin, checks["q_limits"]["margin"], 1e-6)
    fd_qd = np.abs(_central(q, H, 1)).max(0)
    _close("qd_limits (FD)", fd_qd, checks["qd_limits"]["value"], H**2 / 6 * jerk + 1e-6)
    _close("qd_limits", np.abs(rebuilt["qd"]).max(0), checks["qd_limits"]["value"], 1e-7)
    fd_qdd = np.abs(_central(q, H, 2)).max(0)
    _close("qdd_limits (FD)", fd_qdd, checks["qdd_limits"]["value"], H / 3 * jerk + 1e-3)
    _close("qdd_limits", np.abs(rebuilt["qdd"]).max(0), checks["qdd_limits"]["value"], 1e-6)
    peak_jerk = np.abs(rebuilt["qddd"]).max(0)
    # the CSV's 1e-10 rad rounding of q reaches the rebuilt jerk as ~60·5e-11/dt³ ≈ 3e-3
    _close("qddd_limits", peak_jerk, checks["qddd_limits"]["value"], 1e-2)
    assert fd_qd.max() < QD_MAX


def test_link_capsules_to_door_and_floor(default_run, rebuilt):
    """Each link a capsule (segment between consecutive DH frame origins, the sprayer body
    flange → nozzle) of the scene's radius: its distance to a plane is the nearer end's
    distance minus the radius. Minimum over the whole motion per link (1e-9 m)."""
    scene = rebuilt["scene"]
    checks = _checks(default_run["report"])
    pts = np.concatenate([rebuilt["frames"][:, :, :3, 3], rebuilt["p"][:, None]], axis=1)
    ends = np.stack([pts[:, :-1], pts[:, 1:]], axis=2)  # (M, 7 capsules, 2 ends, 3)
    radii = np.asarray(scene.link_radii)
    door = (scene.door_y - ends[..., 1]).min(-1) - radii  # the door: y = door_y, robot at y < 0
    floor = (ends[..., 2] - scene.floor_z).min(-1) - radii
    _close("door_clearance", door.min(0), checks["door_clearance"]["value"], 2e-9)
    _close("floor_clearance", floor.min(0), checks["floor_clearance"]["value"], 2e-9)
    assert door.min() >= scene.margin and floor.min() >= scene.margin


def test_singularity_factors(default_run, rebuilt):
    """|sin θ5|, |sin θ3|, |a2 cos θ2 + a3 cos θ23 + d5 sin θ234| minimum over the motion."""
    checks = _checks(default_run["report"])
    q = rebuilt["q"]
    a2, a3, d5 = UR5E_A[1], UR5E_A[2], UR5E_D[4]
    wrist, elbow = np.abs(np.sin(q[:, 4])), np.abs(np.sin(q[:, 2]))
    q23, q234 = q[:, 1] + q[:, 2], q[:, 1] + q[:, 2] + q[:, 3]
    shoulder = np.abs(a2 * np.cos(q[:, 1]) + a3 * np.cos(q23) + d5 * np.sin(q234))
    for name, x in (("wrist", wrist), ("elbow", elbow), ("shoulder", shoulder)):
        _close(name, x.min(), checks[name]["value"], 2e-9)


def test_workspace_margin_map_equals_the_plans_factors_along_the_path(default_run, rebuilt):
    """The workspace figure's map (closed-form IK on the nozzle plane) at the nozzle's own
    positions, on the plan's branch, equals the normalised factors of the plan's joints (LM,
    rebuilt from the CSV, factors in NumPy); margin 0 exactly where a branch has no solution."""
    import jax

    from jaxkin.painting.scene import robot_for
    from jaxkin.painting.workspace import singularity_margin

    scene = rebuilt["scene"]
    k = np.flatnonzero(rebuilt["spray"])[::400]  # 8 samples along the stroke
    p, q = rebuilt["p"][k], rebuilt["q"][k]
    np.testing.assert_allclose(p[:, 1], scene.door_y - scene.standoff_nominal, atol=1e-5)
    margin, valid = jax.device_get(
        jax.jit(singularity_margin)(scene, robot_for(scene), p[:, 0], p[:, 2])
    )
    branch = default_run["report"]["plan"]["branch"]
    assert valid[:, branch].all(), valid
    a2, a3, d5 = UR5E_A[1], UR5E_A[2], UR5E_D[4]
    q23, q234 = q[:, 1] + q[:, 2], q[:, 1] + q[:, 2] + q[:, 3]
    shoulder = np.abs(a2 * np.cos(q[:, 1]) + a3 * np.cos(q23) + d5 * np.sin(q234))
    expected = np.minimum.reduce([
        np.abs(np.sin(q[:, 4])) / scene.wrist_min,
        np.abs(np.sin(q[:, 2])) / scene.elbow_min,
        shoulder / scene.shoulder_min,
    ])  # fmt: skip
    _close("margin on the plan's branch", margin[:, branch], expected, 1e-3)
    assert np.all(margin[~valid] == 0.0) and np.all(margin[valid] > 0.0)
    assert np.all(margin.max(-1) >= margin[:, branch])


def test_torques_match_pinocchio_rnea(default_run, rebuilt):
    """Peak |τ| per joint over the motion, Pinocchio's RNEA on the rebuilt q, q̇, q̈, with the
    scene payload and the rated one (1e-6 relative)."""
    scene = rebuilt["scene"]
    checks = _checks(default_run["report"])
    q, qd, qdd = rebuilt["q"], rebuilt["qd"], rebuilt["qdd"]
    for name, payload in (("torque", None), ("torque_rated", scene.rated_payload_kg)):
        model = _pinocchio_ur5e(robot_for(scene, payload_kg=payload))
        data = model.createData()
        tau = np.stack([pin.rnea(model, data, *x).copy() for x in zip(q, qd, qdd, strict=True)])
        _close(name, np.abs(tau).max(0), checks[name]["value"], 1e-6, rtol=1e-6)


def test_paint_speed_share(default_run, rebuilt):
    """Door-relative nozzle speed by central differences of the NumPy-FK nozzle at 1 kHz; the
    share of the spray window within ±band of perimeter/T (a few of the 3001 samples near the
    band's edges may fall the other way: 5 samples)."""
    scene, spray = rebuilt["scene"], rebuilt["spray"]
    checks = _checks(default_run["report"])
    v = _central(rebuilt["p"], H, 1) - np.array([scene.conveyor_speed, 0.0, 0.0])
    speed = np.linalg.norm(v, axis=-1)
    nominal = 3 * scene.side / scene.T
    window = spray[1:-1]
    share = np.mean(np.abs(speed[window] - nominal) <= scene.speed_band * nominal)
    _close("paint_speed", share, checks["paint_speed"]["value"], 5 / window.sum())


# ---------------------------------------------------------------------------------------
# the robot program
# ---------------------------------------------------------------------------------------

_SERVOJ = re.compile(
    r"^  servoj\(\[([^\]]+)\], t=([0-9.e-]+), lookahead_time=([0-9.e-]+), gain=([0-9.e-]+)\)$"
)
_MOVEJ = re.compile(r"^  movej\(\[([^\]]+)\], a=([0-9.e-]+), v=([0-9.e-]+)\)$")


def test_urscript_parameters_are_in_range_and_match_the_plan(default_run):
    """servoj: t = dt, lookahead 0.03–0.2 s, gain 100–2000 (UR's ranges); one per CSV row,
    spanning T + 2·lead; every q inside the limits, |Δq|/dt ≤ π rad/s; the first movej goes to
    the first sample at a sane speed and acceleration; the valve follows the spray column."""
    scene, data = default_scene(), default_run["data"]
    lines = default_run["script"].splitlines()
    assert lines[0] == "def jaxkin_paint():"
    assert lines[-3:] == ["  stopj(2.0)", "end", "jaxkin_paint()"]
    servo = [(i, _SERVOJ.match(ln)) for i, ln in enumerate(lines) if "servoj(" in ln]
    assert all(m for _, m in servo), [lines[i] for i, m in servo if not m][:3]
    q = np.array([[float(v) for v in m.group(1).split(",")] for _, m in servo])
    t_arg, look, gain = (np.array([float(m.group(k)) for _, m in servo]) for k in (2, 3, 4))
    n = round((scene.T + 2 * scene.lead) / scene.dt) + 1
    assert len(servo) == data.shape[0] == n == 501
    assert np.all(t_arg == scene.dt) and (n - 1) * t_arg[0] == pytest.approx(
        data[-1, 0] - data[0, 0]
    )
    assert np.all((0.03 <= look) & (look <= 0.2)), look.min()
    assert np.all((100 <= gain) & (gain <= 2000)), gain.min()
    assert f"# {n} samples, dt = 0.01 s, t from -1.000 s to 4.000 s" in lines[2]
    assert np.allclose(q, data[:, 1:7], atol=1e-6)
    assert np.all(np.abs(q) <= Q_MAX), np.abs(q).max(0)
    assert np.all(np.abs(np.diff(q, axis=0)) / scene.dt <= QD_MAX)
    moves = [(i, _MOVEJ.match(ln)) for i, ln in enumerate(lines) if "movej(" in ln]
    assert len(moves) == 1 and moves[0][1] and moves[0][0] < servo[0][0]
    m = moves[0][1]
    assert np.allclose([float(v) for v in m.group(1).split(",")], q[0], atol=1e-12)
    a, v = float(m.group(2)), float(m.group(3))
    assert 0 < v <= QD_MAX and 0 < a <= scene.qdd_max, (a, v)
    assert np.allclose(data[0, 7:13], 0.0, atol=1e-9)  # the stream starts at rest there
    # the valve opens right before the first spray sample and closes after the last one
    spray = data[:, 19].astype(bool)
    opens = [i for i, ln in enumerate(lines) if ln == "  set_tool_digital_out(0, True)"]
    closes = [i for i, ln in enumerate(lines) if ln == "  set_tool_digital_out(0, False)"]
    first_on, last_on = np.flatnonzero(spray)[[0, -1]]
    assert opens == [servo[first_on][0] - 1]
    assert closes[1:] == [servo[last_on][0] + 1] and closes[0] < moves[0][0]


def test_joint_trajectory_files_are_what_the_controller_accepts(default_run):
    """paint_trajectory.yaml and .json (listed in the manifest) parse to the same
    JointTrajectory: UR joint names, one point per CSV row with q, q̇, q̈ equal to the CSV to
    1e-9, times 10 ms + t − t₀, every rule of joint_trajectory_controller and every limit."""
    run = default_run["run"]
    assert {"paint_trajectory.yaml", "paint_trajectory.json"} <= set(
        default_run["manifest"]["files"]
    )
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    msg = yaml.load((run / "paint_trajectory.yaml").read_text(), Loader=loader)
    text = (run / "paint_trajectory.json").read_text()
    assert msg == json.loads(text) == yaml.load(text, Loader=loader)
    scene, data = default_scene(), default_run["data"]
    names = export.UR_JOINT_NAMES
    assert jtc_problems(msg, names, -Q_MAX, Q_MAX, np.full(6, QD_MAX), scene.qdd_max) == []
    pts = msg["points"]
    assert len(pts) == data.shape[0] == 501
    for field, cols in (("positions", slice(1, 7)), ("velocities", slice(7, 13))):
        got = np.array([p[field] for p in pts])
        assert np.allclose(got, data[:, cols], atol=1e-9), np.abs(got - data[:, cols]).max()
    acc = np.array([p["accelerations"] for p in pts])
    assert np.allclose(acc, data[:, 13:19], atol=1e-8)
    ns = np.array(
        [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"] for p in pts]
    )
    assert np.array_equal(ns, np.round((data[:, 0] - data[0, 0] + scene.dt) * 1e9).astype(int))
    assert urscript_problems(default_run["script"]) == []
    report = default_run["report"]
    opts = report["robot"]["program_options"]
    assert opts["servo_hz"] == 100 and opts["conveyor"] == "trigger" and opts["valve_lead_s"] == 0
    assert "must move at 0.1 m/s" in default_run["script"]


def _stream(n=12):
    """A smooth, safe sample stream: |q̇| ≤ 0.95 rad/s, |q̈| ≤ 3 rad/s² (at 100 Hz)."""
    t = np.arange(n) * 0.01
    q = 0.3 * np.sin(np.pi * t[:, None] + np.arange(6)) + np.linspace(-1.0, 1.0, 6)
    return t, q, np.arange(n) % 5 > 1


@pytest.fixture(scope="module")
def robot():
    return robot_for(default_scene())


@pytest.mark.parametrize(
    "change, pattern",
    [
        (dict(lookahead_time=0.01), r"lookahead_time must be in \[0.03, 0.2\]"),
        (dict(lookahead_time=0.25), r"lookahead_time must be in \[0.03, 0.2\]"),
        (dict(gain=3000), r"gain must be in \[100, 2000\]"),
        (dict(gain=50), r"gain must be in \[100, 2000\]"),
        (dict(gain=float("nan")), r"gain must be in"),
        (dict(dt=0.003), r"dt must be a multiple of 0.002 s"),
        (dict(dt=0.0), r"dt must be in \[0.002, 1\]"),
        (dict(movej_v=5.0), r"movej_v must be in"),
        (dict(movej_a=0.0), r"movej_a must be in"),
        (dict(movej_a=100.0), r"movej_a must be in"),
        (dict(qdd_max=-1.0), r"qdd_max must be in"),
        (dict(name="1st program"), r"name must be an identifier"),
    ],
)
def test_urscript_rejects_parameters_out_of_range(robot, change, pattern):
    t, q, spray = _stream()
    with pytest.raises(ValueError, match=pattern):
        export.urscript(
            robot, t, q, spray, **(dict(dt=0.01, qdd_max=60.0, conveyor_speed=0.1) | change)
        )


def test_urscript_refuses_unsafe_motions(robot):
    t, q, spray = _stream()
    # the safe stream is accepted
    export.urscript(robot, t, q, spray, dt=0.01, qdd_max=60.0, conveyor_speed=0.1)
    bad = q.copy()
    bad[5:, 3] += 8.01 - bad[5, 3]  # the 0.10 m nozzle's plan: q4 = 8.01 rad, beyond ±2π
    with pytest.raises(ValueError, match=r"refusing .* q of joint 4 at sample 5 .* 8.01 rad"):
        export.urscript(robot, t, bad, spray, dt=0.01, qdd_max=1e9, conveyor_speed=0.1)
    bad = q.copy()
    bad[6:, 0] += 0.04  # a 4 rad/s step
    with pytest.raises(ValueError, match=r"commanded speed \|Δq\|/dt of joint 1 at sample 5"):
        export.urscript(robot, t, bad, spray, dt=0.01, qdd_max=1e9, conveyor_speed=0.1)
    bad = q.copy()
    bad[6:, 1] += np.arange(1, 7) * 0.02  # a velocity jump of 2 rad/s within one sample
    with pytest.raises(ValueError, match=r"commanded acceleration .* of joint 2 at sample 4"):
        export.urscript(robot, t, bad, spray, dt=0.01, qdd_max=60.0, conveyor_speed=0.1)
    for x, pattern in (
        (np.where(np.arange(12)[:, None] == 3, np.nan, q), "NaN"),
        (q[:, :5], "shapes"),
    ):
        with pytest.raises(ValueError, match=pattern):
            export.urscript(robot, t, x, spray, dt=0.01, qdd_max=60.0, conveyor_speed=0.1)
    with pytest.raises(ValueError, match="spaced dt"):
        export.urscript(robot, t * 1.5, q, spray, dt=0.01, qdd_max=60.0, conveyor_speed=0.1)
    with pytest.raises(ValueError, match="shapes"):
        export.urscript(robot, t, q, spray[:-1], dt=0.01, qdd_max=60.0, conveyor_speed=0.1)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 11),
            st.integers(0, 5),
            st.one_of(st.floats(-2e-3, 2e-3), st.floats(-0.05, 0.05), st.floats(-9.0, 9.0)),
        ),
        max_size=3,
    ),
    st.floats(0.5, 200.0),
)
def test_urscript_writes_exactly_the_motions_inside_every_limit(robot, edits, qdd_max):
    """Whatever the samples, a program is written iff every q lies in the joint limits and
    every |Δq|/dt ≤ q̇_max and |Δ²q|/dt² ≤ qdd_max (computed here); it then commands them."""
    t, q, spray = _stream()
    for k, j, dq in edits:
        q[k, j] += dq
    q = np.round(q, 6)  # the program commands q to 1e-6 rad, and its limits judge that
    dt = 0.01
    safe = (
        np.all(np.abs(q) <= Q_MAX)
        and np.all(np.abs(np.diff(q, axis=0)) / dt <= QD_MAX)
        and np.all(np.abs(np.diff(q, 2, axis=0)) / dt**2 <= qdd_max)
    )
    if not safe:
        with pytest.raises(ValueError, match="refusing to write a robot program"):
            export.urscript(robot, t, q, spray, dt=dt, qdd_max=qdd_max, conveyor_speed=0.1)
        return
    text = export.urscript(robot, t, q, spray, dt=dt, qdd_max=qdd_max, conveyor_speed=0.1)
    lines = text.splitlines()
    got = [[float(v) for v in m.group(1).split(",")] for m in map(_SERVOJ.match, lines) if m]
    assert np.allclose(got, q, atol=1e-6)


# ---------------------------------------------------------------------------------------
# infeasible and invalid scenes
# ---------------------------------------------------------------------------------------


def test_infeasible_scene_writes_its_report_and_no_robot_program(
    default_run, tmp_path, cache_dir, capsys
):
    """A door 2 m away (no IK solution) into a folder that holds a feasible run and a stale
    flat-layout paint.script: exit 1, the report names the failing checks, the new run has no
    paint.script, the earlier run and the stale program are gone."""
    out = tmp_path / "results"
    shutil.copytree(default_run["out"], out, symlinks=True)
    (out / "paint.script").write_text("def stale():\nend\nstale()\n")
    old_id = default_run["manifest"]["run_id"]
    assert (out / study.RUN_NAME / "paint.script").exists()
    cfg = tmp_path / "far.toml"
    cfg.write_text("[door]\nplane_y_m = 2.0\n")
    argv = ["--config", str(cfg), "--out", str(out), "--no-figures", "--repeats", "1"]
    rc = study.main(argv + ["--cache-dir", str(cache_dir)])
    assert rc == 1
    stdout = capsys.readouterr().out
    assert "INFEASIBLE" in stdout and "ik" in stdout and "no robot program written" in stdout
    run = _read_run(out)
    assert run["script"] is None and "paint.script" not in run["manifest"]["files"]
    for name in ("paint_trajectory.yaml", "paint_trajectory.json"):  # no robot program at all
        assert not (run["run"] / name).exists() and name not in run["manifest"]["files"]
    assert run["manifest"]["joint_trajectory"] is None
    assert run["manifest"]["run_id"] != old_id and run["manifest"]["robot_program"] is None
    assert run["manifest"]["exit_code"] == 1 and not run["manifest"]["feasible"]
    report = run["report"]
    assert not report["feasible"] and "ik" in report["failing"]
    assert report["run_id"] == run["manifest"]["run_id"]
    md = (run["run"] / "paint_report.md").read_text()
    assert "INFEASIBLE" in md and "No robot program was written" in md
    assert not (out / "paint.script").exists()  # the stale program of the old layout
    assert [p.name for p in (out / ".paint-runs").iterdir()] == [run["manifest"]["run_id"]]


def test_paint_failing_mid_write_keeps_the_previous_run(
    default_run, tmp_path, cache_dir, capsys, monkeypatch
):
    """The disk fills while the NPZ is written (after the CSV): exit 2, one line naming the
    error, and the folder still shows the previous run, whole (after the default run: its
    compiled program is reused)."""
    old_files = {"paint_report.json": b'{"feasible": true}', "paint.script": b"old program"}
    old = _publish(tmp_path, old_files)

    def disk_full(path, **arrays):
        Path(path).write_bytes(b"PK\x03\x04 truncated")
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(np, "savez_compressed", disk_full)
    argv = ["--out", str(tmp_path), "--no-figures", "--repeats", "1", "--quiet"]
    rc = study.main(argv + ["--cache-dir", str(cache_dir)])
    line = _one_line(capsys, "jaxkin paint")
    assert rc == 2 and "No space left on device" in line and "paint_fine.npz" in line, line
    assert _published(tmp_path) == (old, old_files) and not _leftovers(tmp_path)
    assert sorted(p.name for p in (tmp_path / ".paint-runs").iterdir()) == [old]


def test_invalid_config_gives_the_named_error_and_exit_2(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[conveyor]\nspeed_mps = -0.1\n")
    rc = study.main(["--config", str(cfg), "--out", str(tmp_path / "o"), "--no-figures"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "conveyor.speed_mps" in err and "[0, 2]" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()  # nothing is written for a bad input
