"""Placement: the path vs ik_analytic, invariances, smooth bounds, implicit gradients vs central
differences, the optimiser against a small exhaustive grid, sharded == unsharded sweeps."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import run_on_four_cpu_devices, slow

from jaxkin.angles import wrap
from jaxkin.inverse import ik_analytic
from jaxkin.painting import optimiser as po
from jaxkin.painting import placement as pl
from jaxkin.painting import scene as sc
from jaxkin.painting import task

BRANCH = pl.DEFAULT_BRANCH
#: the scene of these tests: the shipped one with the compact 0.03 m spray valve, at its manual
#: placement (the placements below were found for it; with the 0.15 m gun the seed is infeasible)
VALVE = "[tool]\nnozzle_offset_m = [0.0, 0.0, 0.03]\n"
# a feasible placement of the valve scene (from a random screen), near the optimum's region
Z_GOOD = np.array([0.016, -0.582, -0.222, -1.835, -0.15, 0.10, 0.0])


@pytest.fixture(scope="module")
def setup():
    scene = sc.load_scene(VALVE)
    assert scene.placement_file is None
    robot = sc.robot_for(scene)
    return scene, robot


N_EVAL = 48  # every evaluator call is padded to this batch: one compilation for the module


@pytest.fixture(scope="module")
def evaluator(setup):
    scene, robot = setup
    jitted = jax.jit(po.make_evaluator(robot, scene, BRANCH))

    def evaluate(Z):
        Z = np.asarray(Z)
        n = len(Z)
        assert n <= N_EVAL
        padded = np.concatenate([Z, np.repeat(Z[-1:], N_EVAL - n, axis=0)])
        return {k: np.asarray(v)[:n] for k, v in jitted(padded).items()}

    return evaluate


# a feasible placement of the Panda (from a short optimiser run; no joint at a limit)
Z_PANDA = np.array([0.0, 0.013, -0.295, 2.134, -0.521, 0.0985, 0.0])

# a placement far from the door (base y at the lower bound): most via-points out of reach
Z_FAR = np.array([0.0, -0.8, 0.0, 0.0, -0.15, 0.10, 0.0])


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_path_equals_ik_analytic_per_via_point(setup, dtype):
    """The placement's path is ik_analytic's branch at every via-point (mod 2π), continuous,
    with reach arguments inside [−1, 1] exactly where that branch exists."""
    scene, robot = setup
    robot = robot.astype(dtype)
    Z = np.stack([Z_GOOD, pl.seed_variables(scene), Z_FAR]).astype(dtype)
    solve = jax.jit(jax.vmap(lambda z: pl.solve_path(robot, scene, z, BRANCH, implicit=False)))
    q, reach = (np.asarray(a) for a in solve(jnp.asarray(Z)))
    T = jax.vmap(lambda z: task.tool_targets(scene, x0=z[4], standoff=z[5], spin=z[6]))(Z)
    Tb = jax.vmap(lambda z: task.base_pose(scene, z[:3], z[3]))(Z)
    q_all, valid = ik_analytic(robot, T.astype(dtype), Tb[:, None].astype(dtype))
    ok = np.asarray(valid[..., BRANCH])  # (3, N)
    assert ok[0].all() and ok[1].all(), ok[:2].mean(axis=-1)
    assert ok[2].mean() < 0.5, ok[2].mean()  # the far placement: mostly out of reach
    tol = 1e-12 if dtype == jnp.float64 else 2e-5
    d = np.abs(np.asarray(wrap(q - q_all[..., BRANCH, :])))[ok]
    assert d.max() < tol, d.max()
    inside = np.all(np.abs(reach) <= 1.0, axis=-1)
    np.testing.assert_array_equal(inside, ok)
    # the far placement's reach margin is negative; the reachable ones' positive
    margin = 1.0 - np.abs(reach).max(axis=(-2, -1))
    assert margin[0] > 0 and margin[1] > 0 and margin[2] < 0, margin
    # unwrapped: no joint jumps by more than π between via-points
    assert np.abs(np.diff(q[:2], axis=1)).max() < np.pi


def test_input_validation(setup):
    scene, robot = setup
    run = po.make_optimiser(robot, scene, BRANCH, steps=1)  # validates before compiling
    with pytest.raises(ValueError, match=r"z_starts must have shape \(\.\.\., 7\)"):
        run(np.zeros(6))
    with pytest.raises(ValueError, match="z_starts must be finite"):
        run(np.full((2, 7), np.nan))
    with pytest.raises(ValueError, match="branch must be"):
        pl.solve_path(robot, scene, jnp.asarray(Z_GOOD), 8)
    with pytest.raises(ValueError, match="Z must have shape"):
        po.sweep(lambda z: z, np.zeros((3, 5)))
    with pytest.raises(ValueError, match="free must be"):
        po.make_optimiser(robot, scene, BRANCH, free=np.ones(3, bool))


def test_metrics_feasible_point_and_invariances(setup, evaluator):
    """At a feasible placement: IK residual ~ 0, and base yaw / tool spin only offset joints 1
    and 6, so every metric except the joint-limit margin is unchanged."""
    scene, robot = setup
    z = Z_GOOD.copy()
    z_turned = z + np.array([0, 0, 0, 0.7, 0, 0, 0.5])
    out = evaluator(np.stack([z, z_turned]))
    m = {k: np.asarray(v) for k, v in out.items()}
    assert m["feasible"][0] and m["feasible"][1], m["margins"][:2]
    for key in ("manipulability", "peak_velocity"):
        assert abs(m[key][0] - m[key][1]) < 1e-9, (key, m[key][:2])
    keep = [i for i, name in enumerate(pl.MARGINS) if name != "joint_limits"]
    np.testing.assert_allclose(m["margins"][0, keep], m["margins"][1, keep], atol=1e-9)
    # ik residual of the exact metrics; the smooth surrogates are conservative and within
    # τ·log n of the exact values (n = 301 via-points × 3 factors, × 6 joints, × 14 capsules)
    full = pl.metrics(robot, scene, jnp.asarray(z), BRANCH)
    assert float(full["ik_residual"]) < 1e-9
    t = pl.TEMPERATURES
    gap = float(full["manipulability"]) - float(full["manipulability_smooth"])
    assert -1e-12 <= gap <= t["manipulability"] * np.log(301 * 3) + 1e-12, gap
    gap = float(full["peak_velocity_smooth"]) - float(full["peak_velocity"])
    assert -1e-12 <= gap <= t["velocity"] * np.log(301 * 6) + 1e-12, gap
    gaps = np.asarray(full["margins"]) - np.asarray(full["margins_smooth"])
    n = np.array([301 * 3, 301 * 6, 301 * 6, 301 * 6, 301 * 14, 2])
    taus = np.array([t["reach"], t["joint_limits"], t["velocity"], t["torque"], t["clearance"], 0])
    assert np.all(gaps >= -1e-12) and np.all(gaps <= taus * np.log(n) + 1e-12), gaps


def test_objective_gradient_matches_central_differences(setup):
    """Gradient by the implicit function theorem vs central differences, float64, rel ≤ 1e-5."""
    scene, robot = setup
    z = jnp.asarray(Z_GOOD)
    h = 1e-5
    pts = jnp.concatenate([z[None], z + h * jnp.eye(7), z - h * jnp.eye(7)])
    vg = jax.jit(jax.vmap(jax.value_and_grad(lambda z: pl.objective(robot, scene, z, BRANCH))))
    f, g = vg(pts)
    fd = (f[1:8] - f[8:]) / (2 * h)
    grad = np.asarray(g[0])
    rel = np.abs(np.asarray(fd) - grad).max() / np.abs(grad).max()
    assert rel <= 1e-5, rel
    # yaw and spin are pure joint-1 / joint-6 offsets: zero gradient; x and x0 cancel
    assert abs(grad[3]) < 1e-9 and abs(grad[6]) < 1e-9, grad
    assert abs(grad[0] + grad[4]) < 1e-9 * max(1.0, abs(grad[0])), grad
    # the gradient is not trivially zero
    assert np.abs(grad[[0, 1, 2, 5]]).max() > 1e-3, grad


#: the optimiser runs of the tests below: the effective variables, 30 Adam steps
OPTIMISER = dict(free=pl.EFFECTIVE, steps=30, learning_rate=0.05)


def _grid_starts(scene, evaluator):
    """Four starts (the seed, a feasible placement, the best cell of a small grid around the
    feasible region, the bounds' centre) and that cell's objective."""
    lo, hi = pl.bounds(scene)
    # a small grid over x, y, z (stand-off at its band's centre) around the feasible region
    g_lo, g_hi = lo.copy(), hi.copy()
    g_lo[:3], g_hi[:3] = (-0.3, -0.6, -0.3), (0.3, -0.35, -0.1)
    Z = po.grid(scene, (4, 4, 3, 1), lo=g_lo, hi=g_hi)
    out = evaluator(Z)
    obj = np.where(np.asarray(out["feasible"]), np.asarray(out["objective"]), np.inf)
    k = int(np.argmin(obj))
    assert np.isfinite(obj[k]), "no feasible grid cell"
    starts = np.stack([pl.seed_variables(scene), Z_GOOD, Z[k], 0.5 * (lo + hi)])
    starts[3, 3:] = Z_GOOD[3:]
    return starts, obj[k]


def test_optimiser_decreases_objective_and_beats_the_small_grid(setup, evaluator):
    scene, robot = setup
    lo, hi = pl.bounds(scene)
    starts, grid_best = _grid_starts(scene, evaluator)
    # the pipeline's optimiser (LM warm-started every step)
    res = po.make_optimiser(robot, scene, BRANCH, solver="lm", **OPTIMISER)(starts)
    assert np.asarray(res["converged"]).all() and np.asarray(res["step_converged"]).all()
    hist = np.asarray(res["history"])  # (steps, S)
    assert np.all(np.asarray(res["objective"]) < hist[0] - 1e-6), (res["objective"], hist[0])
    best = np.asarray(res["z"])
    m = {k2: np.asarray(v) for k2, v in evaluator(best).items()}
    assert m["feasible"].any(), m["margins"]
    i = int(np.argmin(np.where(m["feasible"], m["objective"], np.inf)))
    assert m["objective"][i] <= grid_best + 1e-9, (m["objective"][i], grid_best)
    # the free variables stay inside the bounds, the others keep their start values
    assert np.all(best >= lo - 1e-12) and np.all(best <= hi + 1e-12)
    np.testing.assert_array_equal(best[:, ~pl.EFFECTIVE], starts[:, ~pl.EFFECTIVE])
    # vs the seed's manual placement (base at the origin, door 0.40 m away)
    seed = {k2: np.asarray(v)[0] for k2, v in evaluator(starts[:1]).items()}
    # fewer steps than the study: the objective must improve on the seed's; that the study's
    # optimum beats the seed on both metrics is asserted on its record (tests/test_records.py)
    assert m["objective"][i] < seed["objective"], (m["objective"][i], seed["objective"])


@slow(
    "two more optimiser compilations (~50 s); LM's path, metrics and gradient equal the closed "
    "form's in test_lm_path_and_metrics_equal_the_closed_forms"
)
def test_closed_form_optimiser_reaches_the_lm_optimum(setup, evaluator):
    """The optimiser on the UR closed form and the pipeline's (LM) from the same starts: the
    same optimum, LM's path equal to the closed form's to its 1e-12 tolerances."""
    scene, robot = setup
    starts, _ = _grid_starts(scene, evaluator)
    res = po.make_optimiser(robot, scene, BRANCH, solver="lm", **OPTIMISER)(starts)
    cf = po.make_optimiser(robot, scene, BRANCH, solver="closed_form", **OPTIMISER)(starts)
    # at the starts the two objectives are one (LM's path is the closed form's to 1e-12);
    # after 30 Adam steps only to 1e-4: Adam's normalised steps (m/√v) turn rounding-level
    # differences of the two paths into moves of up to the learning rate along the flat
    # directions of the valley (the best objectives differ by < 1e-6 compiled with XLA's
    # defaults, by 4.6e-5 at the suite's level 0 without fused multiply-adds)
    h_lm, h_cf = np.asarray(res["history"]), np.asarray(cf["history"])
    assert np.abs(h_lm[0] - h_cf[0]).max() < 1e-9, (h_lm[0], h_cf[0])
    assert abs(res["objective"].min() - cf["objective"].min()) < 1e-4, (res, cf)


_SHARDED_SWEEP = """
import json
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
from jaxkin.painting import optimiser as po, placement as pl, scene as sc
scene = sc.load_scene(VALVE)
robot = sc.robot_for(scene)
Z = po.grid(scene, (3, 3, 1, 1))
out = dict(devices=len(jax.devices()))
if "sweep" in MODE:
    ev = po.make_evaluator(robot, scene, pl.DEFAULT_BRANCH)
    sharded = po.sweep(ev, Z, chunk_size=1)
    plain = jax.jit(ev)(Z)

    def rel_diff(k):  # relative to max(1, |value|): an infeasible cell's objective is ~1e9
        a, b = np.asarray(plain[k], float), np.asarray(sharded[k], float)
        return float((np.abs(a - b) / np.maximum(1.0, np.abs(a))).max())

    out["diff"] = max(rel_diff(k) for k in po.SWEEP_FIELDS)
    out["n"] = len(sharded["objective"])
if "optimiser" in MODE:  # 5 starts over 4 devices (padded) vs one device
    # a tiny learning rate: Adam's first steps are ±lr per component (m/√v), so a near-zero
    # gradient component's rounding would otherwise move z by up to 2·lr·steps
    run = po.make_optimiser(
        robot, scene, pl.DEFAULT_BRANCH, free=pl.EFFECTIVE, steps=3, learning_rate=1e-6
    )
    a = run(Z[:5])
    b = run(Z[:5], devices=jax.devices()[:1])

    def rel(k):  # relative to max(1, |value|): an unconverged step's objective is ~1e5 (penalties)
        x, y = np.asarray(a[k], float), np.asarray(b[k], float)
        assert np.array_equal(np.isinf(x), np.isinf(y)), k  # a start with no converged step: inf
        x, y = np.where(np.isinf(x), 0.0, x), np.where(np.isinf(y), 0.0, y)
        return float((np.abs(x - y) / np.maximum(1.0, np.abs(x))).max())

    out["diff_opt"] = max(rel(k) for k in ("z", "objective", "history"))
    out["same_converged"] = bool(np.array_equal(a["step_converged"], b["step_converged"]))
    out["n_opt"] = len(a["z"])
print(json.dumps(out))
"""


def _run_on_4_devices(mode: str) -> dict:
    stdout = run_on_four_cpu_devices(f"MODE = {mode!r}\nVALVE = {VALVE!r}\n" + _SHARDED_SWEEP)
    res = json.loads(stdout.strip().splitlines()[-1])
    assert res["devices"] == 4, res
    return res


def test_sharded_sweep_equals_unsharded_on_4_cpu_devices():
    res = _run_on_4_devices("sweep")
    assert res["n"] == 9 and res["diff"] <= 1e-12, res


@slow("two more optimiser compilations (~40 s)")
def test_sharded_optimiser_equals_unsharded_on_4_cpu_devices():
    res = _run_on_4_devices("optimiser")
    # equal up to floating-point reassociation (other batch shapes vectorise differently) and
    # the LM path's stopping point (its 1e-12 tolerances), which Adam's normalised steps (m/√v)
    # carry into z as up to 2·lr·steps, hence lr 1e-6 here. Relative to max(1, |value|): two of
    # the five starts never converge, and their penalised objectives (~7e5) come from LM
    # iterates that stopped short, where rounding is amplified (measured 1.2e-8 relative, 8e-3
    # absolute). A start paired with another start's result differs by ~1e-1.
    assert res["n_opt"] == 5 and res["same_converged"] and res["diff_opt"] <= 1e-6, res


# --------------------------------------------------------------------------------------------
# the path by LM: any arm
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def panda_setup():
    scene = sc.load_scene(VALVE, robot="panda")
    return scene, sc.robot_for(scene)


def test_lm_path_and_metrics_equal_the_closed_forms(setup):
    """UR5e: LM from the closed form's path at a moved placement converges back onto the closed
    form's branch (to its 1e-12 tolerances), with the same metrics and the same implicit
    gradient; an unreachable placement converges nowhere and is infeasible."""
    scene, robot = setup
    z = jnp.asarray(Z_GOOD)
    z_moved = z + jnp.asarray([0.01, -0.01, 0.01, 0.05, -0.01, 0.005, 0.02])

    @jax.jit
    def both(z_moved, z_far):  # one compilation for every quantity of the test
        q_warm = pl.initial_path(robot, scene, z)
        q_cf = pl.solve_path(robot, scene, z_moved, BRANCH)[0]
        q_lm, conv = pl.solve_path_lm(robot, scene, z_moved, q_warm)
        m_cf = pl.metrics(robot, scene, z_moved, BRANCH)
        m_lm = pl.metrics_lm(robot, scene, z_moved, q_warm)
        g_cf = jax.grad(lambda z: pl.objective(robot, scene, z, BRANCH))(z_moved)
        g_lm = jax.grad(lambda z: pl.objective_lm(robot, scene, z, q_warm)[0])(z_moved)
        m_far = pl.metrics_lm(robot, scene, z_far, q_warm)
        return q_cf, q_lm, conv, m_cf, m_lm, g_cf, g_lm, m_far

    q_cf, q_lm, conv, m_cf, m_lm, g_cf, g_lm, m_far = jax.tree_util.tree_map(
        np.asarray, both(z_moved, jnp.asarray(Z_FAR))
    )
    assert conv.all()
    assert np.abs(q_lm - q_cf).max() < 1e-10
    for key in ("manipulability", "peak_velocity", "yoshikawa", "ik_residual"):
        assert abs(float(m_cf[key]) - float(m_lm[key])) < 1e-9, key
    keep = [i for i, name in enumerate(pl.MARGINS) if name != "reach"]  # LM: +1 / −1
    np.testing.assert_allclose(m_cf["margins"][keep], m_lm["margins"][keep], atol=1e-9)
    assert m_lm["margins"][0] == 1.0 and m_lm["feasible"] and m_cf["feasible"]
    rel = np.abs(g_lm - g_cf).max() / np.abs(g_cf).max()
    assert rel < 1e-8, (rel, g_cf, g_lm)
    # out of reach: the via-points do not converge from the good path; reach margin −1
    assert not m_far["converged"] and not m_far["feasible"] and m_far["margins"][0] == -1.0


@slow(
    "the Panda's LM objective and its gradient compile for ~60 s; the LM objective's "
    "implicit gradient equals the closed form's on the UR5e "
    "(test_lm_path_and_metrics_equal_the_closed_forms)"
)
def test_lm_objective_gradient_of_a_7_joint_arm(panda_setup):
    """Panda (7 joints, axis mode: two free motions): the warm-started objective's implicit
    gradient (reverse mode, what the optimiser uses) against central differences of the
    re-solved path, at a placement where no joint is near a limit."""
    scene, robot = panda_setup
    z = jnp.asarray(Z_PANDA)
    q_star = jax.jit(lambda z: pl.initial_path(robot, scene, z))(z)  # converged at z
    # each via-point nearest its warm start: at z the solution is q_star itself, so the
    # derivative of the re-solved objective there is the implicit one
    f = lambda z: pl.objective_lm(robot, scene, z, q_star)  # noqa: E731
    # z and the central-difference points z ± h·e_i in one batch: one compilation, one call
    h = 1e-6
    idx = np.flatnonzero(pl.PLACEMENT)
    steps = h * np.eye(7)[idx]
    pts = jnp.concatenate([z[None], z + steps, z - steps])
    vg = jax.jit(jax.vmap(jax.value_and_grad(f, has_aux=True)))
    (fs, (qs, convs)), gs = vg(pts)
    q0, g = np.asarray(qs[0]), np.asarray(gs[0])
    assert bool(convs[0]) and np.abs(q0 - np.asarray(q_star)).max() < 1e-9
    lim = np.minimum(q0 - np.asarray(robot.q_min), np.asarray(robot.q_max) - q0).min()
    assert lim > 0.05, lim  # no joint at a limit (the held-joint rule would kink the objective)
    assert np.asarray(convs).all()
    fs = np.asarray(fs)
    fd = (fs[1 : 1 + len(idx)] - fs[1 + len(idx) :]) / (2 * h)
    for i, d in zip(idx, fd, strict=True):
        assert abs(d - g[i]) <= 1e-4 * max(1.0, abs(g[i])), (pl.VARIABLES[i], d, g[i])
    assert np.abs(g[pl.PLACEMENT]).max() > 1e-3, g  # not trivially zero
    assert abs(g[6]) < 1e-6, g  # axis mode: the spin of the targets does not matter


def test_solver_choice_and_placement_application(setup, panda_setup):
    scene, robot = setup
    p_scene, panda = panda_setup
    with pytest.raises(ValueError, match="solver must be one of"):
        po.make_optimiser(robot, scene, BRANCH, solver="newton")
    with pytest.raises(ValueError, match="needs a UR-family arm"):
        po.make_optimiser(panda, p_scene, BRANCH, solver="closed_form")
    with pytest.raises(ValueError, match="needs a UR-family arm"):
        po.make_evaluator(panda, p_scene, BRANCH, solver="closed_form")
    # apply: the placement's values land in the scene, and read back as the same variables
    z = Z_GOOD.copy()
    moved = pl.apply(scene, z)
    np.testing.assert_array_equal(pl.seed_variables(moved)[:6], z[:6])
    np.testing.assert_array_equal(moved.base_xyz, z[:3])
    with pytest.raises(ValueError, match="outside the scene's band"):
        pl.apply(scene, np.r_[z[:5], 0.3, 0.0])
    with pytest.raises(ValueError, match="7 finite numbers"):
        pl.apply(scene, np.r_[z[:6], np.nan])


def test_screen_candidates_and_best_starts(setup):
    """The random screen stays inside the bounds in the free variables and at the seed's values
    in the others; the starts are the seed, then the best feasible candidates in order."""
    scene, _ = setup
    lo, hi = pl.bounds(scene)
    Z = po.screen_candidates(scene, 50, pl.PLACEMENT)
    assert Z.shape == (50, 7) and np.all(Z >= lo) and np.all(Z <= hi)
    np.testing.assert_array_equal(
        Z[:, ~pl.PLACEMENT],
        np.broadcast_to(pl.seed_variables(scene)[~pl.PLACEMENT], (50, int((~pl.PLACEMENT).sum()))),
    )
    assert np.ptp(Z[:, pl.PLACEMENT], axis=0).min() > 0  # the free variables do vary
    feasible = np.arange(50) % 2 == 0
    objective = -np.arange(50, dtype=float)  # the best feasible: the last even index
    starts = po.best_starts(scene, Z, dict(feasible=feasible, objective=objective), 4)
    np.testing.assert_array_equal(starts[0], pl.seed_variables(scene))
    np.testing.assert_array_equal(starts[1:], Z[[48, 46, 44]])
