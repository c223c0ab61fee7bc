"""Forward kinematics, Jacobians and manipulability against independent references."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    BATCH_SHAPES,
    fk_numpy,
    generic_copy,
    pinocchio_model,
    random_pose,
    random_q,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads

import jaxkin as jk
from jaxkin import lie
from jaxkin.kinematics import _MEASURES

ROBOTS = [jk.ur3e, jk.ur5e, jk.ur10e, jk.ur16e]


def _tool():
    """A non-trivial tool: 0.12 m along z, 0.03 m along x, tilted 20° about y."""
    R = np.asarray(lie.rot_y(jnp.deg2rad(20.0)))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (0.03, 0.0, 0.12)
    return T


@pytest.fixture(scope="module")
def robot():
    return jk.ur5e(T_flange_tool=_tool())


# --------------------------------------------------------------------------- known values


def test_zero_configuration_matches_hand_computation():
    r = jk.ur5e()
    T = np.asarray(jk.fk(r, jnp.zeros(6)))
    # at q = 0 the arm is stretched along -x: x = a2 + a3, y = -(d4 + d6), z = d1 - d5,
    # tool x along base x, tool z along -y
    expected = np.array(
        [
            [1, 0, 0, -0.425 - 0.3922],
            [0, 0, -1, -(0.1333 + 0.0996)],
            [0, 1, 0, 0.1625 - 0.0997],
            [0, 0, 0, 1],
        ]
    )
    np.testing.assert_allclose(T, expected, atol=1e-15)


def test_hand_computed_pose_upright():
    """q = (0, -π/2, 0, -π/2, 0, 0): the arm points straight up, the wrist folded forward."""
    r = jk.ur5e()
    q = jnp.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    p = np.asarray(jk.fk(r, q))[:3, 3]
    # upper arm and forearm vertical: z = d1 + |a2| + |a3| + d5; y = -(d4 + d6); x = 0
    np.testing.assert_allclose(
        p, [0.0, -(0.1333 + 0.0996), 0.1625 + 0.425 + 0.3922 + 0.0997], atol=1e-12
    )


@pytest.mark.parametrize("make", ROBOTS)
def test_fk_matches_numpy_dh_products(make):
    rng = np.random.default_rng(1)
    r = make(T_flange_tool=_tool())
    T_world_base = random_pose(rng)
    q = random_q(rng, (20,), limit=2 * np.pi)
    T = np.asarray(jk.fk(r, q, T_world_base))
    frames = np.asarray(jk.fk_frames(r, q, T_world_base))
    for k in range(len(q)):
        T_ref, frames_ref = fk_numpy(r, q[k], T_world_base)
        np.testing.assert_allclose(T[k], T_ref, atol=1e-12)
        np.testing.assert_allclose(frames[k], np.stack(frames_ref), atol=1e-12)


# --------------------------------------------------------------------------- Pinocchio


def test_fk_and_jacobian_match_pinocchio(robot):
    pin = pytest.importorskip("pinocchio")
    model, flange_id, tool_id = pinocchio_model(robot)
    data = model.createData()
    rng = np.random.default_rng(2)
    q = random_q(rng, (50,), limit=2 * np.pi)
    T = np.asarray(jk.fk(robot, q))
    frames = np.asarray(jk.fk_frames(robot, q))
    J = np.asarray(jk.jacobian(robot, q))
    worst_T = worst_J = 0.0
    for k in range(len(q)):
        pin.forwardKinematics(model, data, q[k])
        pin.updateFramePlacements(model, data)
        T_pin = data.oMf[tool_id].homogeneous
        J_pin = pin.computeFrameJacobian(model, data, q[k], tool_id, pin.LOCAL_WORLD_ALIGNED)
        worst_T = max(worst_T, np.abs(T[k] - T_pin).max())
        worst_T = max(worst_T, np.abs(frames[k, 6] - data.oMf[flange_id].homogeneous).max())
        worst_J = max(worst_J, np.abs(J[k] - J_pin).max())
    assert worst_T < 1e-12, f"FK differs from Pinocchio by {worst_T:.3e}"
    assert worst_J < 1e-12, f"Jacobian differs from Pinocchio by {worst_J:.3e}"


def test_fk_matches_ur_analytic_ik_package():
    ur = pytest.importorskip("ur_analytic_ik")
    r = jk.ur5e()
    q = random_q(np.random.default_rng(3), (20,))
    T = np.asarray(jk.fk(r, q))
    worst = max(np.abs(T[k] - ur.ur5e.forward_kinematics(*q[k])).max() for k in range(len(q)))
    assert worst < 1e-12, f"FK differs from ur_analytic_ik by {worst:.3e}"


# --------------------------------------------------------------------------- Jacobians


def test_geometric_jacobian_matches_autodiff(robot):
    rng = np.random.default_rng(4)
    T_world_base = random_pose(rng)
    q = random_q(rng, (40,), limit=2 * np.pi)
    J = jk.jacobian(robot, q, T_world_base)
    Ja = jk.jacobian_autodiff(robot, q, T_world_base)
    err = float(jnp.abs(J - Ja).max())
    assert err < 1e-12, f"geometric vs jacfwd Jacobian: {err:.3e}"


def test_jacobian_matches_central_differences(robot):
    rng = np.random.default_rng(5)
    T_world_base = random_pose(rng)
    h = 1e-6
    for _ in range(5):
        q = random_q(rng)
        J = np.asarray(jk.jacobian(robot, q, T_world_base))
        T0 = jk.fk(robot, q, T_world_base)
        J_fd = np.zeros((6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            Tp, Tm = jk.fk(robot, q + dq, T_world_base), jk.fk(robot, q - dq, T_world_base)
            J_fd[:3, j] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            # angular: log(R(q+h) R(q-h)ᵀ) / 2h, world axes
            dR = Tp[:3, :3] @ Tm[:3, :3].T
            J_fd[3:, j] = np.asarray(lie.so3_log(dR)) / (2 * h)
        np.testing.assert_allclose(J, J_fd, atol=1e-8)
        assert np.asarray(T0).shape == (4, 4)


def test_jacobian_maps_joint_velocity_to_tool_twist(robot):
    """Integrate q(t) = q0 + t·qd for a small t: the tool moves by J·qd·t to first order."""
    rng = np.random.default_rng(6)
    q0, qd = random_q(rng), rng.normal(size=6)
    t = 1e-7
    v = np.asarray(jk.jacobian(robot, q0)) @ qd
    T0, T1 = jk.fk(robot, q0), jk.fk(robot, q0 + t * qd)
    np.testing.assert_allclose((T1[:3, 3] - T0[:3, 3]) / t, v[:3], atol=1e-6)


# --------------------------------------------------------------------------- batching / transforms


@pytest.mark.parametrize("shape", BATCH_SHAPES)
def test_batch_shapes(robot, shape):
    q = random_q(np.random.default_rng(7), shape)
    assert jk.fk(robot, q).shape == shape + (4, 4)
    assert jk.fk_frames(robot, q).shape == shape + (7, 4, 4)
    assert jk.jacobian(robot, q).shape == shape + (6, 6)
    assert jk.jacobian_autodiff(robot, q).shape == shape + (6, 6)
    for m in _MEASURES:
        assert jk.manipulability(robot, q, measure=m).shape == shape
    # batched base poses broadcast against batched q
    T_world_base = random_pose(np.random.default_rng(8), shape)
    assert jk.fk(robot, q, T_world_base).shape == shape + (4, 4)


def test_jit_matches_eager_and_vmap_matches_loop(robot):
    rng = np.random.default_rng(9)
    q = random_q(rng, (8,))
    T_world_base = random_pose(rng, (8,))
    eager = jk.fk(robot, q, T_world_base)
    jitted = jax.jit(jk.fk)(robot, q, T_world_base)
    vmapped = jax.vmap(jk.jacobian, in_axes=(None, 0, 0))(robot, q, T_world_base)
    looped = jnp.stack([jk.jacobian(robot, q[k], T_world_base[k]) for k in range(8)])
    np.testing.assert_allclose(eager, jitted, atol=1e-14)
    np.testing.assert_allclose(vmapped, looped, atol=1e-14)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_fk_points_are_the_frame_origins_and_the_tool_point(robot, dtype):
    """fk_points equals chain_points(fk_frames) (its definition) for a UR with a tool, a
    general URDF chain, batched base poses under vmap, and a batch large enough to run in
    cache-sized chunks."""
    from jaxkin.clearance import chain_points
    from jaxkin.models import load_arm

    rng = np.random.default_rng(12)
    tol = 1e-12 if dtype == np.float64 else 2e-6
    for arm in (robot, load_arm("panda", T_flange_tool=_tool())):
        arm = arm.astype(dtype)
        q = rng.uniform(-2.5, 2.5, (40_000, arm.n_joints)).astype(dtype)
        Tb = random_pose(rng).astype(dtype)
        got = jk.fk_points(arm, q, Tb)
        assert got.shape == (40_000, arm.n_joints + 2, 3) and got.dtype == dtype
        want = chain_points(jk.fk_frames(arm, q[:500], Tb), arm.T_flange_tool)
        np.testing.assert_allclose(got[:500], want, atol=tol)
        np.testing.assert_allclose(got[-500:, -1], jk.fk(arm, q[-500:], Tb)[:, :3, 3], atol=tol)
    Tbs = random_pose(rng, (3,))
    qs = random_q(rng, (3, 5))
    vm = jax.vmap(lambda q, T: jk.fk_points(robot, q, T))(qs, Tbs)
    ref = jnp.stack([chain_points(jk.fk_frames(robot, qs[k], Tbs[k]), robot.T_flange_tool)
                     for k in range(3)])  # fmt: skip
    np.testing.assert_allclose(vm, ref, atol=1e-12)


def test_vmap_over_robot_parameters():
    """Robots are pytrees: a stacked batch of link lengths vmaps through FK."""
    r = jk.ur5e()
    scales = jnp.array([0.9, 1.0, 1.1])
    robots = jax.vmap(lambda s: r.replace(a=r.a * s))(scales)  # T_links follow the table
    q = jnp.zeros(6)
    x = jax.vmap(lambda rb: jk.fk(rb, q)[0, 3])(robots)
    np.testing.assert_allclose(x, (-0.425 - 0.3922) * scales, atol=1e-14)


def test_float32_matches_float64(robot):
    q = random_q(np.random.default_rng(10), (100,))
    T64 = jk.fk(robot, q)
    T32 = jk.fk(robot.astype(jnp.float32), q.astype(np.float32))
    J32 = jk.jacobian(robot, q.astype(np.float32))  # robot is cast to q's dtype
    assert T32.dtype == jnp.float32 and J32.dtype == jnp.float32
    err = float(jnp.abs(T32 - T64).max())
    assert err < 5e-6, f"float32 FK error {err:.2e}"
    np.testing.assert_allclose(J32, jk.jacobian(robot, q), atol=5e-6)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False), min_size=6, max_size=6))
def test_fk_is_a_rigid_transform_within_reach(q):
    r = jk.ur5e()
    T = np.asarray(jk.fk(r, jnp.asarray(q)))
    R = T[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1) < 1e-12
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    # the flange can never be farther from the shoulder than the sum of the link lengths
    reach = 0.425 + 0.3922 + 0.1333 + 0.0997 + 0.0996
    assert np.linalg.norm(T[:3, 3] - [0, 0, 0.1625]) <= reach + 1e-12


# --------------------------------------------------------------------------- manipulability


def test_manipulability_measures_match_numpy_svd(robot):
    q = random_q(np.random.default_rng(11), (30,))
    J = np.asarray(jk.jacobian(robot, q))
    s = np.linalg.svd(J, compute_uv=False)
    sv = np.linalg.svd(J[:, :3, :], compute_uv=False)
    expected = {
        "yoshikawa": np.sqrt(np.linalg.det(J @ np.swapaxes(J, -1, -2))),
        "min_singular": s[:, -1],
        "inverse_condition": s[:, -1] / s[:, 0],
        "yoshikawa_translational": np.sqrt(np.linalg.det(J[:, :3] @ np.swapaxes(J[:, :3], -1, -2))),
        "min_singular_translational": sv[:, -1],
        "inverse_condition_translational": sv[:, -1] / sv[:, 0],
    }
    for m, ref in expected.items():
        np.testing.assert_allclose(
            jk.manipulability(robot, q, measure=m), ref, rtol=1e-9, atol=1e-14
        )


@pytest.mark.parametrize("make", ROBOTS)
def test_closed_form_det_matches_lu(make):
    r = make(T_flange_tool=_tool())
    q = random_q(np.random.default_rng(12), (50,), limit=2 * np.pi)
    lu = np.linalg.det(np.asarray(jk.jacobian(r, q)))
    np.testing.assert_allclose(jk.jacobian_det(r, q), lu, atol=1e-14)
    generic = generic_copy(r)
    np.testing.assert_allclose(jk.jacobian_det(generic, q), lu, atol=1e-14)


SINGULAR = {
    "wrist": [0.3, -1.2, 1.1, -0.7, 0.0, 0.4],  # θ5 = 0: joints 4 and 6 aligned
    "elbow": [0.3, -1.2, 0.0, -0.7, 0.9, 0.4],  # θ3 = 0: arm stretched
}


@pytest.mark.parametrize("kind", list(SINGULAR))
def test_measures_vanish_with_finite_gradients_at_singularities(robot, kind):
    q = jnp.asarray(SINGULAR[kind])
    for m in _MEASURES:
        value = jk.manipulability(robot, q, measure=m)
        grad = jax.grad(lambda x, m=m: jk.manipulability(robot, x, measure=m))(q)
        assert np.all(np.isfinite(grad)), f"{m} gradient at the {kind} singularity: {grad}"
        if not m.endswith("_translational"):
            assert float(value) < 1e-12, f"{m} at the {kind} singularity is {float(value):.3e}"


def test_gradients_finite_at_zero_configuration(robot):
    """q = 0 is doubly singular (elbow stretched and wrist aligned): repeated singular values."""
    for m in _MEASURES:
        g = jax.grad(lambda x, m=m: jk.manipulability(robot, x, measure=m))(jnp.zeros(6))
        assert np.all(np.isfinite(g)), f"{m}: {g}"


def test_check_grads_fk(robot):
    q = jnp.asarray(random_q(np.random.default_rng(13)))
    T_world_base = jnp.asarray(random_pose(np.random.default_rng(14)))
    check_grads(lambda x: jk.fk(robot, x, T_world_base), (q,), order=2, modes=("fwd", "rev"))
    # finite differences perturb the base pose off SE(3): jitted, the pose is not checked
    fk_of_base = jax.jit(lambda Tb: jk.fk(robot, q, Tb))
    check_grads(fk_of_base, (T_world_base,), order=1, modes=("fwd", "rev"))
    check_grads(lambda x: jk.jacobian(robot, x), (q,), order=1, modes=("fwd", "rev"))


@pytest.mark.parametrize("measure", _MEASURES)
@pytest.mark.parametrize("where", ["random", "wrist", "elbow"])
def test_check_grads_manipulability(robot, measure, where):
    if where == "random":
        q = jnp.asarray(random_q(np.random.default_rng(15)))
    else:
        # next to (not exactly at) the singular set: the measures are smooth there, while at
        # the set itself |det J| and σ_min have a kink that finite differences cannot check
        q = jnp.asarray(SINGULAR[where]) + 1e-3
    check_grads(
        lambda x: jk.manipulability(robot, x, measure=measure), (q,), order=1, modes=("fwd", "rev")
    )


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "q, message",
    [
        (np.zeros((300, 7)), r"q must have shape \(\.\.\., 6\), got \(300, 7\)"),
        (np.zeros(()), r"q must have shape \(\.\.\., 6\), got \(\)"),
        (np.full(6, np.nan), "q must be finite"),
        (np.array([0, 0, 0, 0, 0, np.inf]), "q must be finite"),
        (
            np.zeros(6, dtype=np.int32),
            r"q must be a floating-point array \(float32 or float64\), got dtype int32",
        ),
        (np.zeros(6, dtype=np.float16), "q must be float32 or float64, got dtype float16"),
    ],
)
def test_bad_q_is_rejected(robot, q, message):
    for f in (jk.fk, jk.fk_frames, jk.jacobian, jk.jacobian_autodiff, jk.manipulability):
        with pytest.raises(ValueError, match=message):
            f(robot, q)


def test_bad_base_pose_is_rejected(robot):
    with pytest.raises(
        ValueError, match=r"T_world_base must have shape \(\.\.\., 4, 4\), got \(3, 3\)"
    ):
        jk.fk(robot, np.zeros(6), np.eye(3))
    with pytest.raises(ValueError, match="T_world_base must be finite"):
        jk.fk(robot, np.zeros(6), np.full((4, 4), np.nan))


def test_batched_robot_is_rejected(robot):
    batched = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), robot)
    with pytest.raises(
        ValueError,
        match=r"T_links must have shape \(7, 4, 4\), got \(2, 7, 4, 4\) \(a batched Robot",
    ):
        jk.fk(batched, np.zeros(6))


def test_unknown_measure_is_rejected(robot):
    with pytest.raises(ValueError, match="measure must be one of"):
        jk.manipulability(robot, np.zeros(6), measure="volume")


def test_generic_arm_matches_pinocchio_and_autodiff():
    """A non-UR geometry (skewed α, offsets everywhere) takes the generic DH path."""
    pin = pytest.importorskip("pinocchio")
    rng = np.random.default_rng(16)
    r = generic_copy(
        jk.ur5e(T_flange_tool=_tool()),
        alpha=rng.uniform(-np.pi, np.pi, 6),
        a=rng.uniform(-0.4, 0.4, 6),
        d=rng.uniform(-0.2, 0.2, 6),
    )
    model, _, tool_id = pinocchio_model(r)
    data = model.createData()
    q = random_q(rng, (10,))
    T, J = (np.asarray(x) for x in jk.fk_and_jacobian(r, q))
    np.testing.assert_allclose(J, jk.jacobian_autodiff(r, q), atol=1e-12)
    for k in range(len(q)):
        pin.forwardKinematics(model, data, q[k])
        pin.updateFramePlacements(model, data)
        np.testing.assert_allclose(T[k], data.oMf[tool_id].homogeneous, atol=1e-12)
        J_pin = pin.computeFrameJacobian(model, data, q[k], tool_id, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(J[k], J_pin, atol=1e-12)
