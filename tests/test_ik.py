"""Tests of jaxkin.inverse: the UR closed form, Levenberg–Marquardt, the free spin, paths."""

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import XLA_DEFAULTS, generic_copy

import jaxkin as jk
from jaxkin import inverse as jik
from jaxkin import lie

try:
    import ur_analytic_ik as ur_ik
except ImportError:  # only the comparison with it is skipped, loudly; every other test runs
    ur_ik = None
    warnings.warn(
        "ur-analytic-ik is not installed: the closed form is not compared with it",
        stacklevel=1,
    )
needs_ur_ik = pytest.mark.skipif(
    ur_ik is None, reason="ur-analytic-ik not installed: no comparison with an independent IK"
)


def random_q(rng, n, robot=None, span=math.pi):
    return rng.uniform(-span, span, (n, 6))


def angle_diff(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


def tool_and_base():
    T_flange_tool = np.asarray(
        lie.make_pose(lie.rot_x(0.3) @ lie.rot_z(-0.7), jnp.array([0.01, -0.02, 0.10]))
    )
    T_world_base = np.asarray(
        lie.make_pose(lie.rot_z(0.4) @ lie.rot_y(0.1), jnp.array([0.2, -0.1, 0.05]))
    )
    return T_flange_tool, T_world_base


# ---------------------------------------------------------------------------------------
# closed form
# ---------------------------------------------------------------------------------------


@needs_ur_ik
@pytest.mark.parametrize("name", ["ur5e", "ur10e"])
def test_analytic_matches_ur_analytic_ik(name):
    robot = jk.PRESETS[name]()
    rng = np.random.default_rng(1)
    q = random_q(rng, 300)
    T = np.asarray(jk.fk(robot, q))
    q_sol, valid = jik.ik_analytic(robot, T)
    q_sol, valid = np.asarray(q_sol), np.asarray(valid)
    ref = [ur_ik_mod_solutions(getattr(ur_ik, name), t) for t in T]
    counts = np.array([len(r) for r in ref])
    mismatch = np.flatnonzero(counts != valid.sum(-1))
    assert mismatch.size == 0, f"solution counts differ at {mismatch[:5]}: {counts[mismatch[:5]]}"
    # every reference solution is one of ours (mod 2π)
    for k in range(0, 300, 7):
        for r in ref[k]:
            d = angle_diff(q_sol[k][valid[k]], r).max(-1).min()
            assert d < 1e-8, f"pose {k}: reference solution {r} not found (closest {d:.2e})"
    # the original configuration is recovered and its branch index is consistent
    d = angle_diff(q_sol, q[:, None]).max(-1)
    k_best = d.argmin(-1)
    assert d.min(-1).max() < 1e-9
    np.testing.assert_array_equal(np.asarray(jik.branch_index(robot, q)), k_best)


def ur_ik_mod_solutions(module, T):
    return module.inverse_kinematics(np.ascontiguousarray(T, dtype=np.float64))


@pytest.mark.parametrize("with_tool_and_base", [False, True])
def test_analytic_round_trip_float64(with_tool_and_base):
    T_flange_tool, T_world_base = tool_and_base() if with_tool_and_base else (None, None)
    robot = jk.ur5e(T_flange_tool=T_flange_tool)
    rng = np.random.default_rng(2)
    q = random_q(rng, 300)
    T = jk.fk(robot, q, T_world_base)
    q_sol, valid = jik.ik_analytic(robot, T, T_world_base)
    assert q_sol.shape == (300, 8, 6) and valid.shape == (300, 8)
    assert bool(jnp.all(valid.sum(-1) >= 1)), "a reachable pose got no valid solution"
    T_back = jk.fk(robot, q_sol, T_world_base)
    err = np.abs(np.asarray(T_back) - np.asarray(T)[:, None]).max(axis=(-2, -1))
    worst = err[np.asarray(valid)].max()
    assert worst <= 1e-12, f"worst valid round-trip error {worst:.3e}"
    assert np.all(np.asarray(q_sol) >= np.asarray(robot.q_min)) and np.all(
        np.asarray(q_sol) <= np.asarray(robot.q_max)
    )
    # the invalid ones are genuinely not solutions (or outside the limits)
    if (~np.asarray(valid)).any():
        assert err[~np.asarray(valid)].min() > 1e-9


def test_analytic_float32():
    robot = jk.ur5e(dtype=jnp.float32)
    rng = np.random.default_rng(3)
    q = random_q(rng, 300).astype(np.float32)
    T = jk.fk(robot, q)
    q_sol, valid = jik.ik_analytic(robot, T)
    assert q_sol.dtype == jnp.float32
    T_back = jk.fk(robot, q_sol)
    err = np.abs(np.asarray(T_back) - np.asarray(T)[:, None]).max(axis=(-2, -1))
    assert float(np.mean(np.asarray(valid).sum(-1) >= 1)) >= 0.99
    assert err[np.asarray(valid)].max() <= 2e-4


def test_analytic_batch_shapes_and_jit():
    robot = jk.ur5e()
    rng = np.random.default_rng(4)
    for batch in [(), (3, 1, 2)]:
        q = rng.uniform(-2, 2, batch + (6,))
        T = jk.fk(robot, q)
        q_sol, valid = jik.ik_analytic(robot, T)
        assert q_sol.shape == batch + (8, 6) and valid.shape == batch + (8,)
        # one pose at a time (a loop) agrees with the batched call
        T_flat = np.asarray(T).reshape(-1, 4, 4)
        q_loop = np.stack([np.asarray(jik.ik_analytic(robot, t)[0]) for t in T_flat])
        np.testing.assert_allclose(q_loop, np.asarray(q_sol).reshape(-1, 8, 6), atol=1e-12)
    # vmap over a leading axis agrees with the batched call
    q_v, valid_v = jax.vmap(lambda T: jik.ik_analytic(robot, T))(T)
    np.testing.assert_allclose(np.asarray(q_v), np.asarray(q_sol), atol=1e-12)
    np.testing.assert_array_equal(np.asarray(valid_v), np.asarray(valid))


def test_analytic_unreachable_and_nan():
    robot = jk.ur5e()
    rng = np.random.default_rng(5)
    R = lie.so3_exp(jnp.asarray(rng.normal(size=(300, 3))))
    direction = rng.normal(size=(300, 3))
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    p = direction * rng.uniform(1.2, 3.0, (300, 1))  # beyond the 0.85 m reach (+ wrist offsets)
    T = lie.make_pose(R, jnp.asarray(p))
    q_sol, valid = jik.ik_analytic(robot, T)
    assert not bool(jnp.any(valid)), "an unreachable target was reported solvable"
    assert bool(jnp.all(jnp.isfinite(q_sol)))
    T_nan = T.at[3, 0, 3].set(jnp.nan)
    q_sol, valid = jik.ik_analytic(robot, T_nan)
    assert not bool(jnp.any(valid[3])) and bool(jnp.all(jnp.isfinite(q_sol)))


def test_analytic_bad_input():
    robot = jk.ur5e()
    T = np.eye(4)
    T[0, 0] = 1.5
    with pytest.raises(ValueError, match="rigid transform"):
        jik.ik_analytic(robot, T)
    with pytest.raises(ValueError, match=r"\(\.\.\., 4, 4\)"):
        jik.ik_analytic(robot, np.eye(3))
    generic = generic_copy(robot)
    with pytest.raises(ValueError, match="family"):
        jik.ik_analytic(generic, np.eye(4))


def test_branch_labels():
    assert len(jik.BRANCH_LABELS) == 8 and len(set(jik.BRANCH_LABELS)) == 8


def wrist_band_q(rng, n, lo, hi):
    """Configurations with |sin θ5| log-uniform in [lo, hi] (θ5 near 0 or π, either sign)."""
    q = rng.uniform(-math.pi, math.pi, (n, 6))
    s5 = 10 ** rng.uniform(math.log10(lo), math.log10(hi), n) * rng.choice([-1.0, 1.0], n)
    q[:, 4] = np.where(rng.random(n) < 0.5, np.arcsin(s5), math.pi - np.arcsin(s5))
    q[:, 4] = (q[:, 4] + math.pi) % (2 * math.pi) - math.pi
    return q


def test_wrist_singular_band_is_solved(random_targets):
    """Near and at the wrist singularity (|sin θ5| from 1e-9 to 4e-7, plus exactly 0 and
    below 100·eps), θ6 is nearly free: the closed form still finds an exact solution, and ik
    (closed-form seed + LM) converges on ≥ 99.9 % of the targets to 1e-9 (the same batch shape
    as the random targets, so no new compile)."""
    robot = random_targets[0]
    rng = np.random.default_rng(30)
    n = 10_000
    q = wrist_band_q(rng, n, 1e-9, 4e-7)
    q[: n // 10, 4] = rng.choice([0.0, math.pi, -math.pi, 1e-15, -3e-15, math.pi - 1e-15], n // 10)
    T = jk.fk(robot, q)
    res = jik.ik(robot, T)
    conv = np.asarray(res.converged)
    assert conv.mean() >= 0.999, f"converged {conv.mean():.4%} in the wrist band"
    assert float(res.pos_err[conv].max()) <= 1e-9 and float(res.rot_err[conv].max()) <= 1e-9
    T_back = np.asarray(jk.fk(robot, res.q))
    assert np.abs(T_back - np.asarray(T))[conv].max() <= 1e-9
    # the closed form compiled as users get it (XLA's defaults: with fused multiply-adds):
    # which near-threshold targets have a valid branch, and how exact it is, depends on the
    # rounding (at the suite's level 0 without them: 99.7 % valid, 1.5e-8 on a few targets)
    solve = jax.jit(lambda T: jik.ik_analytic(robot, T))
    q_all, valid = solve.lower(T).compile(compiler_options=XLA_DEFAULTS)(T)
    assert float(jnp.mean(jnp.any(valid, axis=-1))) >= 0.999
    err = np.abs(np.asarray(jk.fk(robot, q_all)) - np.asarray(T)[:, None]).max(axis=(-2, -1))
    assert err[np.asarray(valid)].max() <= 1e-12


def test_wrist_singular_band_float32():
    """float32: the same classes of targets (|sin θ5| from 1e-9 to 1e-3 and exactly 0)."""
    robot = jk.ur5e(dtype=jnp.float32)
    rng = np.random.default_rng(31)
    q = wrist_band_q(rng, 300, 1e-9, 1e-3)  # 300: the shape of test_analytic_float32
    q[:30, 4] = 0.0
    T = jk.fk(jk.ur5e(), q).astype(np.float32)
    q_all, valid = jik.ik_analytic(robot, T)
    assert float(jnp.mean(jnp.any(valid, axis=-1))) >= 0.999
    res = jik.ik(robot, T)
    assert float(jnp.mean(res.converged)) >= 0.99, float(jnp.mean(res.converged))


@pytest.mark.parametrize(
    "dtype, branches", [(jnp.float64, (0, 3, 5, 6)), (jnp.float32, (1, 2, 4, 7))]
)
def test_single_branch_equals_ik_analytic(dtype, branches):
    """ik_analytic_branch(k) is ik_analytic's k-th solution (same q to rounding, same
    validity), with a tool, a base pose, q_near, and targets at the wrist singularity;
    branch_index agrees."""
    T_flange_tool, T_world_base = tool_and_base()
    robot = jk.ur5e(T_flange_tool=T_flange_tool, dtype=dtype)
    rng = np.random.default_rng(32)
    q = random_q(rng, 200)
    q[:20, 4] = 0.0
    T = jk.fk(robot.astype(jnp.float64), q, T_world_base).astype(dtype)
    T_wb = T_world_base.astype(dtype)
    q_near = rng.uniform(-1, 1, (200, 6)).astype(dtype)
    q_all, valid = jik.ik_analytic(robot, T, T_wb, q_near=q_near)
    for k in branches:  # every branch once over the two dtypes (each is a compile)
        q_k, valid_k, reach = jik.ik_analytic_branch(
            robot, T, k, T_wb, q_near=q_near, return_reach=True
        )
        np.testing.assert_array_equal(np.asarray(valid_k), np.asarray(valid[:, k]))
        # the same arithmetic up to its fusion: the same poses, and in float64 away from the
        # wrist singularity (the first 20, where rounding picks a point of the free θ4/θ6
        # direction) the same angles
        v = np.asarray(valid_k)
        T_k, T_all = (np.asarray(jk.fk(robot, x, T_wb))[v] for x in (q_k, q_all[:, k]))
        assert np.abs(T_k - T_all).max() <= (1e-12 if dtype == jnp.float64 else 1e-5)
        if dtype == jnp.float64:
            d = angle_diff(q_k[20:], q_all[20:, k]).max()
            assert d <= 1e-12, f"branch {k}: {d:.2e} rad"
        if k == branches[0]:
            _, geometric = jik.ik_analytic_branch(robot, T, k, T_wb, q_near=q_near, verify=False)
            assert np.all(np.asarray(geometric) >= v)  # the round trip only removes solutions
            tol = 1.0 + 1e3 * float(jnp.finfo(dtype).eps)
            exists = np.all(np.abs(np.asarray(reach)) <= tol, -1)
            np.testing.assert_array_equal(np.asarray(geometric), exists)  # limits are ±2π
    if dtype == jnp.float64:
        k_true = np.asarray(jik.branch_index(robot, q[20:]))
        hit = np.asarray(valid)[np.arange(180) + 20, k_true]
        assert hit.all()


def test_single_branch_bad_input():
    robot = jk.ur5e()
    for k in (-1, 8, 2.0, True, None):
        with pytest.raises(ValueError, match="branch must be an int in 0..7"):
            jik.ik_analytic_branch(robot, np.eye(4), k)
    with pytest.raises(ValueError, match="family"):
        jik.ik_analytic_branch(generic_copy(robot), np.eye(4), 0)


# ---------------------------------------------------------------------------------------
# Levenberg–Marquardt: the painting path, random targets, bad input, limits, seeds
# ---------------------------------------------------------------------------------------

R_TOOL_AT_DOOR = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # tool z = +y, x = +x


def painting_targets(dtype=np.float64):
    """The seed's painting path (manual placement) as world tool poses (301, 4, 4), built here.

    Door plane y = 0.40 m, stand-off 0.10 m (tool point on y = 0.30 m), tool z = +y; triangle
    side 0.40 m, bottom-edge centre at door-local (0, −0.10), apex up, V1 → V2 → V3 → V1 at
    constant speed; door origin x0 + v·t with x0 = −0.15 m, v = 0.10 m/s, t_k = k·0.01 s."""
    side, h = 0.40, 0.40 * math.sqrt(3) / 2
    verts = np.array([[0.0, -0.10 + h], [0.20, -0.10], [-0.20, -0.10], [0.0, -0.10 + h]])
    t = np.arange(301) * 0.01
    s = 3 * side * np.arange(301) / 300
    seg = np.minimum((s / side).astype(int), 2)
    u = (s / side - seg)[:, None]
    xz = verts[seg] * (1 - u) + verts[seg + 1] * u
    T = np.tile(np.eye(4), (301, 1, 1))
    T[:, :3, :3] = R_TOOL_AT_DOOR
    T[:, 0, 3] = -0.15 + 0.10 * t + xz[:, 0]
    T[:, 1, 3] = 0.40 - 0.10
    T[:, 2, 3] = xz[:, 1]
    return T.astype(dtype)


def nozzle_robot(dtype=None):
    """UR5e with the tool point 0.10 m along the flange z-axis."""
    return jk.ur5e(
        T_flange_tool=np.asarray(lie.make_pose(jnp.eye(3), jnp.array([0, 0, 0.10]))), dtype=dtype
    )


def test_painting_path_full_pose_float64():
    robot = jk.ur5e()
    T = painting_targets()
    res = jik.ik_path(robot, T, mode="pose")
    q = np.asarray(res.q)
    assert bool(jnp.all(res.converged)), f"{int(jnp.sum(~res.converged))} via-points failed"
    # independent check of the errors with the core FK
    T_back = np.asarray(jk.fk(robot, q))
    pos = np.linalg.norm(T_back[:, :3, 3] - T[:, :3, 3], axis=-1).max()
    rot = np.asarray(
        lie.rotation_angle(jnp.asarray(T_back[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2)))
    ).max()
    assert pos <= 1e-10 and rot <= 1e-10, f"pos {pos:.2e} m, rot {rot:.2e} rad"
    assert np.all(q >= np.asarray(robot.q_min)) and np.all(q <= np.asarray(robot.q_max))
    steps = np.abs(np.diff(q, axis=0)).max()
    assert steps < 0.05 and abs(steps - float(res.max_step)) < 1e-15, f"max step {steps:.4f} rad"
    # one branch for the whole path
    branches = np.asarray(jik.branch_index(robot, q))
    assert np.all(branches == int(res.branch)), np.unique(branches)
    assert res.branch_label == jik.BRANCH_LABELS[int(res.branch)]


def test_painting_path_float32():
    robot = jk.ur5e(dtype=jnp.float32)
    T = painting_targets(dtype=np.float32)
    res = jik.ik_path(robot, T, mode="pose")
    assert res.q.dtype == jnp.float32
    assert bool(jnp.all(res.converged))
    T_back = np.asarray(jk.fk(robot.astype(jnp.float64), np.asarray(res.q, np.float64)))
    pos = np.linalg.norm(T_back[:, :3, 3] - T[:, :3, 3], axis=-1).max()
    assert pos <= 1e-5, f"float32 position error {pos:.2e} m"
    assert float(res.max_step) < 0.05


def test_painting_path_axis_mode_uses_the_free_spin():
    """With the tool on the flange axis, the spin about the nozzle is exactly joint 6: the
    configuration nearest to ``q_ref`` keeps joints 1–5 of the full-pose path and q6 = q_ref6."""
    robot = jk.ur5e()
    T = painting_targets()
    nominal = jik.ik_path(robot, T, mode="pose")
    q_ref = np.asarray(nominal.q[150]).copy()
    q_ref[5] = 1.0
    res = jik.ik_path(robot, T, mode="axis", q_ref=q_ref)
    assert bool(jnp.all(res.converged))
    T_back = np.asarray(jk.fk(robot, res.q))
    pos = np.linalg.norm(T_back[:, :3, 3] - T[:, :3, 3], axis=-1).max()
    axis_angle = np.arccos(np.clip(T_back[:, 1, 2], -1, 1)).max()  # tool z vs +y
    assert pos <= 1e-10 and axis_angle <= 1e-7, (pos, axis_angle)
    assert float(res.rot_err.max()) <= 1e-10
    np.testing.assert_allclose(np.asarray(res.q[:, :5]), np.asarray(nominal.q[:, :5]), atol=1e-9)
    np.testing.assert_allclose(np.asarray(res.q[:, 5]), 1.0, atol=1e-9)
    assert float(res.max_step) < 0.05


def test_axis_mode_nearest_point_on_the_manifold():
    """Off-axis tool (spin ≠ joint 6): the solution meets the 5 constraints and is stationary
    for |q − q_ref|² along the manifold (checked with the core Jacobian's null space)."""
    T_ft = np.asarray(lie.make_pose(lie.rot_y(0.4), jnp.array([0.06, 0.0, 0.12])))
    robot = jk.ur5e(T_flange_tool=T_ft)
    rng = np.random.default_rng(9)
    q_true = rng.uniform(-2.0, 2.0, (64, 6))
    T = jk.fk(robot, q_true)
    q_ref = q_true + rng.normal(scale=0.2, size=q_true.shape)
    q0 = q_true + rng.normal(scale=0.02, size=q_true.shape)  # not a solution: LM has to work
    res = jik.ik(robot, T, q0, mode="axis", q_ref=q_ref)
    assert np.all(np.asarray(res.iterations) > 0)
    assert float(jnp.mean(res.converged)) >= 0.95
    conv = np.asarray(res.converged)
    q = np.asarray(res.q)
    T_back = np.asarray(jk.fk(robot, q))
    T = np.asarray(T)
    assert np.abs(T_back[:, :3, 3] - T[:, :3, 3])[conv].max() <= 1e-10
    assert np.abs(T_back[:, :3, 2] - T[:, :3, 2])[conv].max() <= 1e-9
    J = np.asarray(jk.jacobian(robot, q))
    moved = 0
    for k in np.flatnonzero(conv):
        z = T_back[k, :3, 2]
        Jc = np.vstack(
            [J[k, :3], np.cross(z, T[k, :3, 0]) @ J[k, 3:], np.cross(z, T[k, :3, 1]) @ J[k, 3:]]
        )
        n = np.linalg.svd(Jc)[2][-1]
        assert abs(n @ (q[k] - q_ref[k])) <= 1e-8, f"not stationary at {k}"
        # at least as close to q_ref as the seed (which also satisfies the constraints)
        assert np.linalg.norm(q[k] - q_ref[k]) <= np.linalg.norm(q_true[k] - q_ref[k]) + 1e-12
        moved += np.abs(q[k] - q_true[k]).max() > 1e-3
    assert moved > len(np.flatnonzero(conv)) // 2  # the spin was actually used


@pytest.fixture(scope="module")
def random_targets():
    robot = jk.ur5e()
    rng = np.random.default_rng(10)
    q = rng.uniform(np.asarray(robot.q_min) / 2, np.asarray(robot.q_max) / 2, (10_000, 6))
    return robot, q, jk.fk(robot, q)


def test_random_targets_closed_form_seeds(random_targets):
    """q0=None: every target seeded with its closed-form solution (exact already; this checks
    the seeding and the verification, the LM tests below start from inexact seeds)."""
    robot, q, T = random_targets
    res = jik.ik(robot, T)
    rate = float(jnp.mean(res.converged))
    assert rate >= 0.999, f"converged {rate:.4%}"
    conv = np.asarray(res.converged)
    assert float(res.pos_err[conv].max()) <= 1e-10 and float(res.rot_err[conv].max()) <= 1e-10
    T_back = np.asarray(jk.fk(robot, res.q))
    assert np.abs(T_back - np.asarray(T))[conv].max() <= 1e-9


def test_random_targets_lm_perturbed_seeds(random_targets):
    """LM alone from one seed per target 0.2 rad (std) off the true configuration."""
    robot, q, T = random_targets
    rng = np.random.default_rng(16)
    q0 = q[:500] + rng.normal(scale=0.2, size=(500, 6))
    res = jik.ik(robot, T[:500], q0)
    rate = float(jnp.mean(res.converged))
    assert rate >= 0.99, f"converged {rate:.2%} from perturbed seeds"
    assert int(jnp.min(res.iterations)) >= 2  # it had to iterate
    conv = np.asarray(res.converged)
    T_back = np.asarray(jk.fk(robot, res.q))
    assert np.abs(T_back - np.asarray(T[:500]))[conv].max() <= 1e-9


def test_random_targets_lm_random_seeds(random_targets):
    """LM alone (no closed form): 8 random seeds per target."""
    robot, q, T = random_targets
    rng = np.random.default_rng(11)
    seeds = rng.uniform(-math.pi, math.pi, (500, 8, 6))
    res = jik.ik(robot, T[:500], seeds, config=jik.IKConfig(max_iters=60))
    rate = float(jnp.mean(res.converged))
    assert rate >= 0.98, f"converged {rate:.2%} with 8 random seeds"
    conv = np.asarray(res.converged)
    T_back = np.asarray(jk.fk(robot, res.q))
    assert np.abs(T_back - np.asarray(T[:500]))[conv].max() <= 1e-9


def test_unreachable_and_nan(random_targets):
    robot, q, T = random_targets
    rng = np.random.default_rng(12)
    n = 500
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    T_far = np.array(T[:n])
    T_far[:, :3, 3] = d * rng.uniform(1.2, 2.0, (n, 1))
    res = jik.ik(robot, T_far, q[:n] + 0.1)
    assert not bool(jnp.any(res.converged)), "an unreachable target was reported converged"
    assert bool(jnp.all(jnp.isfinite(res.q))) and float(res.pos_err.min()) > 0.1
    # NaN target and NaN seed: not converged, finite q, the others unaffected
    T_bad = np.array(T[:n])
    T_bad[3, 0, 3] = np.nan
    q0 = q[:n] + 0.1
    q0[7, 2] = np.nan
    res = jik.ik(robot, T_bad, q0)
    conv = np.asarray(res.converged)
    assert not conv[3] and not conv[7]
    assert bool(jnp.all(jnp.isfinite(res.q)))
    assert conv[[0, 1, 2, 4, 5, 6, 8]].all()


def test_bad_input_raises():
    robot = jk.ur5e()
    T = np.eye(4)
    T[:3, :3] = 2.0 * np.eye(3)
    with pytest.raises(ValueError, match="rigid transform"):
        jik.ik(robot, T, np.zeros(6))
    with pytest.raises(ValueError, match="mode"):
        jik.ik(robot, np.eye(4), np.zeros(6), mode="position")
    with pytest.raises(ValueError, match=r"q0 must have shape"):
        jik.ik(robot, np.eye(4), np.zeros(7))


def test_joint_limits_are_hard_and_converged_elements_stop():
    base = jk.ur5e()
    q_min = np.array([-1.0, -2.5, 0.2, -2.0, -2.0, -1.0])
    q_max = np.array([1.0, -0.5, 2.5, 0.5, 2.0, 1.0])
    robot = base.replace(q_min=q_min, q_max=q_max)
    rng = np.random.default_rng(13)
    q_true = rng.uniform(q_min + 0.1, q_max - 0.1, (500, 6))
    T = jk.fk(robot, q_true)
    # half the targets seeded exactly (must not move), half with 8 random seeds inside the
    # limits (must stay inside them and converge)
    exact = np.arange(500) % 2 == 0
    q0 = rng.uniform(q_min, q_max, (500, 8, 6))
    q0[exact] = q_true[exact, None, :]
    res = jik.ik(robot, T, q0)
    q = np.asarray(res.q)
    assert np.all(q >= q_min) and np.all(q <= q_max), "a configuration outside the limits"
    np.testing.assert_array_equal(q[exact], q_true[exact])
    assert np.all(np.asarray(res.iterations)[exact] == 0)
    conv = np.asarray(res.converged)
    assert conv[exact].all() and conv[~exact].mean() >= 0.98, conv[~exact].mean()
    T_back = np.asarray(jk.fk(robot, q))
    assert np.abs(T_back - np.asarray(T))[conv].max() <= 1e-9


def test_best_seed_is_closest_to_reference():
    robot = jk.ur5e()
    q_true = np.array([0.4, -1.1, 1.3, -0.7, 1.2, 0.3])
    T = jk.fk(robot, q_true)
    q_all, valid = jik.ik_analytic(robot, T)
    seeds = np.asarray(q_all)[np.asarray(valid)] + 0.01  # every branch, slightly off
    for k in range(len(seeds)):
        res = jik.ik(robot, T, seeds, q_ref=seeds[k])
        assert bool(res.converged)
        np.testing.assert_allclose(np.asarray(res.q), seeds[k] - 0.01, atol=1e-9)


def test_batch_shapes_jit_and_vmap():
    robot = jk.ur5e()
    rng = np.random.default_rng(14)
    # batch (): one target, one seed
    q_true = rng.uniform(-2, 2, (6,))
    res = jik.ik(robot, jk.fk(robot, q_true), q_true + 0.05)
    assert res.q.shape == (6,) and res.converged.shape == () and bool(res.converged)
    # batch (3, 1, 2), and vmap over its leading axis agrees with the batched call
    q_true = rng.uniform(-2, 2, (3, 1, 2, 6))
    T = jk.fk(robot, q_true)
    res = jik.ik(robot, T, q_true + 0.05)
    assert res.q.shape == (3, 1, 2, 6) and res.converged.shape == (3, 1, 2)
    assert bool(jnp.all(res.converged))
    res_v = jax.vmap(lambda t, q0: jik.ik(robot, t, q0).q)(T, q_true + 0.05)
    np.testing.assert_allclose(np.asarray(res_v), np.asarray(res.q), atol=1e-12)
