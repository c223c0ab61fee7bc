"""SO(3)/SE(3) helpers: round trips, π and identity edge cases, gradients."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import BATCH_SHAPES, random_pose
from jax.test_util import check_grads

from jaxkin import lie


def _rotvecs(rng, shape):
    """Rotation vectors sampled three ways: generic, tiny, and near angle π."""
    axis = rng.normal(size=tuple(shape) + (3,))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    return [
        axis * rng.uniform(0.1, 3.0, size=tuple(shape) + (1,)),
        axis * 1e-9,
        axis * (np.pi - 1e-7),
    ]


@pytest.mark.parametrize("shape", BATCH_SHAPES)
def test_exp_log_round_trip(shape):
    rng = np.random.default_rng(0)
    for w in _rotvecs(rng, shape):
        R = lie.so3_exp(jnp.asarray(w))
        assert R.shape == tuple(shape) + (3, 3)
        np.testing.assert_allclose(
            R @ jnp.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
        )
        np.testing.assert_allclose(lie.so3_exp(lie.so3_log(R)), R, atol=1e-9)
    # away from π the vector itself comes back
    w = _rotvecs(rng, shape)[0]
    np.testing.assert_allclose(lie.so3_log(lie.so3_exp(jnp.asarray(w))), w, atol=1e-12)


def test_exp_matches_matrix_exponential():
    from scipy.linalg import expm

    w = np.array([0.3, -1.1, 0.7])
    np.testing.assert_allclose(
        lie.so3_exp(jnp.asarray(w)), expm(np.asarray(lie.skew(jnp.asarray(w)))), atol=1e-14
    )


def test_log_gradient_is_finite_at_identity_and_pi():
    """Regression for the classic NaN at angle π (and 0/0 at the identity)."""
    for angle in (0.0, np.pi, np.pi - 1e-12):
        R0 = lie.rot_z(jnp.asarray(angle))

        def f(w, R0=R0):
            return jnp.sum(lie.so3_log(R0 @ lie.so3_exp(w)) ** 2)

        g = jax.grad(f)(jnp.zeros(3))
        assert np.all(np.isfinite(g)), (angle, g)


def test_check_grads_log_and_exp():
    w = jnp.array([0.4, -0.2, 1.3])
    check_grads(lie.so3_exp, (w,), order=2, modes=("fwd", "rev"))
    R = lie.so3_exp(w)
    check_grads(
        lambda d: lie.so3_log(R @ lie.so3_exp(d)), (jnp.array([0.01, 0.02, -0.03]),), order=1
    )


def test_quaternion_is_unit_and_consistent():
    rng = np.random.default_rng(1)
    T = random_pose(rng, (200,))
    q = lie.rotation_to_quaternion(jnp.asarray(T[:, :3, :3]))
    np.testing.assert_allclose(jnp.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    assert np.all(np.asarray(q[:, 0]) >= 0)
    angle = 2 * np.arccos(np.clip(np.asarray(q[:, 0]), -1, 1))
    np.testing.assert_allclose(lie.rotation_angle(jnp.asarray(T[:, :3, :3])), angle, atol=1e-7)


def test_pose_inverse_and_error():
    rng = np.random.default_rng(2)
    T = jnp.asarray(random_pose(rng, (5,)))
    np.testing.assert_allclose(
        T @ lie.pose_inverse(T), np.broadcast_to(np.eye(4), (5, 4, 4)), atol=1e-12
    )
    np.testing.assert_allclose(lie.pose_error(T, T), 0.0, atol=1e-12)
    # a pure rotation by 0.2 rad about world z shows up as ω = (0, 0, 0.2)
    dR = lie.make_pose(lie.rot_z(jnp.asarray(0.2)), jnp.zeros(3))
    T2 = dR @ T
    err = lie.pose_error(T, T2)
    np.testing.assert_allclose(err[:, 3:], np.broadcast_to([0, 0, 0.2], (5, 3)), atol=1e-12)


def test_interpolate_endpoints_and_midpoint():
    R0 = lie.rot_x(jnp.asarray(0.1))
    R1 = lie.rot_x(jnp.asarray(1.1))
    np.testing.assert_allclose(lie.so3_interpolate(R0, R1, 0.0), R0, atol=1e-12)
    np.testing.assert_allclose(lie.so3_interpolate(R0, R1, 1.0), R1, atol=1e-12)
    np.testing.assert_allclose(
        lie.so3_interpolate(R0, R1, 0.5), lie.rot_x(jnp.asarray(0.6)), atol=1e-12
    )


def test_is_rotation():
    assert lie.is_rotation(np.eye(3))
    assert not lie.is_rotation(2 * np.eye(3))
    assert not lie.is_rotation(np.diag([1.0, 1.0, -1.0]))


def test_rigid_errors_and_check_rigid():
    T = random_pose(np.random.default_rng(3), (4,))
    T[1, :3, :3] *= 1.5  # |RRᵀ − I| = 1.25, |det − 1| = 1.5³ − 1
    T[2, 3, 0] = 0.2  # last row off by 0.2
    T[3, :3, 0] *= -1.0  # a reflection: orthonormal, det −1
    orth, det, row = lie.rigid_errors(T)
    np.testing.assert_allclose(orth, [0, 1.25, 0, 0], atol=1e-12)
    np.testing.assert_allclose(det, [0, 1.5**3 - 1, 0, 2], atol=1e-12)
    np.testing.assert_allclose(row, [0, 0, 0.2, 0], atol=1e-15)
    lie.check_rigid(T[:1], "T")
    for k in (1, 2, 3):
        with pytest.raises(ValueError, match=r"T must hold rigid transforms.*block 0 of 1 "):
            lie.check_rigid(T[k : k + 1], "T")
    with pytest.raises(ValueError, match="block 1 of 4 finite ones"):  # the first bad one
        lie.check_rigid(T, "T")
    bad = T[:1].copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="T must be finite"):
        lie.check_rigid(bad, "T")
    lie.check_rigid(bad, "T", skip_non_finite=True)  # the caller flags NaN blocks itself
    # float32 poses get float32's tolerance
    near = T[0].copy()
    near[:3, :3] *= 1 + 1e-5
    lie.check_rigid(near.astype(np.float32), "T")
    with pytest.raises(ValueError, match="rigid"):
        lie.check_rigid(near, "T")
