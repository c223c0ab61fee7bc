"""Tests of jaxkin.ik: the UR closed form, Levenberg–Marquardt, the free spin, paths, gradients."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from jaxkin import ik as jik
from jaxkin import lie

ur_ik = pytest.importorskip("ur_analytic_ik")

UR_MODULES = {"ur3e": ur_ik.ur3e, "ur5e": ur_ik.ur5e, "ur10e": ur_ik.ur10e, "ur16e": ur_ik.ur16e}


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


@pytest.mark.parametrize("name", ["ur5e", "ur10e"])
def test_analytic_matches_ur_analytic_ik(name):
    robot = jk.PRESETS[name]()
    rng = np.random.default_rng(1)
    q = random_q(rng, 300)
    T = np.asarray(jk.fk(robot, q))
    q_sol, valid = jik.ik_analytic(robot, T)
    q_sol, valid = np.asarray(q_sol), np.asarray(valid)
    ref = [ur_ik_mod_solutions(UR_MODULES[name], t) for t in T]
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
    generic = jk.make_robot(
        d=robot.d,
        a=robot.a,
        alpha=robot.alpha,
        q_min=robot.q_min,
        q_max=robot.q_max,
        qd_max=robot.qd_max,
        tau_max=robot.tau_max,
        link_mass=robot.link_mass,
        link_com=robot.link_com,
    )
    with pytest.raises(ValueError, match="family"):
        jik.ik_analytic(generic, np.eye(4))


def test_branch_labels():
    assert len(jik.BRANCH_LABELS) == 8 and len(set(jik.BRANCH_LABELS)) == 8
