"""Link capsules against planes: brute force along the segments, FK for the chain points."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxkin.clearance import capsule_plane_clearance, chain_points
from jaxkin.kinematics import fk, fk_frames
from jaxkin.models.ur import ur5e


def _planes(rng, n):
    normal = rng.normal(size=(n, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return np.concatenate([normal, rng.uniform(-0.5, 0.5, (n, 1))], axis=1)


def _brute(points, radii, planes):
    """Sample every segment densely; smallest signed distance minus the radius."""
    s = np.linspace(0.0, 1.0, 2001)[:, None]
    a, b = points[..., :-1, None, :], points[..., 1:, None, :]
    samples = a + s * (b - a)  # (..., K, S, 3)
    dist = samples @ planes[:, :3].T - planes[:, 3]  # (..., K, S, P)
    return dist.min(axis=-2) - radii[:, None]


@pytest.mark.parametrize("shape", [(), (3, 2)])
def test_capsule_plane_clearance_against_brute_force(shape):
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, shape + (8, 3))
    radii = rng.uniform(0.0, 0.1, 7)
    planes = _planes(rng, 3)
    got = np.asarray(capsule_plane_clearance(points, radii, planes))
    assert got.shape == shape + (7, 3)
    # the minimum of a linear function on a segment is at an end: brute force hits it exactly
    np.testing.assert_allclose(got, _brute(points, radii, planes), atol=1e-12)
    got32 = capsule_plane_clearance(points.astype(np.float32), radii, planes)
    assert got32.dtype == jnp.float32
    assert np.abs(np.asarray(got32, np.float64) - got).max() < 1e-6


def test_axis_aligned_planes_are_exact_and_gradients():
    # a door y = 0.4 (free side −y) and a floor z = −0.5: the distances are plain differences
    planes = np.array([[0.0, -1.0, 0.0, -0.4], [0.0, 0.0, 1.0, -0.5]])
    rng = np.random.default_rng(1)
    points = rng.uniform(-1, 1, (5, 4, 3))
    radii = np.array([0.05, 0.04, 0.03])
    got = np.asarray(capsule_plane_clearance(points, radii, planes))
    door = 0.4 - np.maximum(points[:, :-1, 1], points[:, 1:, 1]) - radii
    floor = np.minimum(points[:, :-1, 2], points[:, 1:, 2]) + 0.5 - radii
    np.testing.assert_array_equal(got, np.stack([door, floor], -1))
    check_grads(
        lambda p, r: capsule_plane_clearance(p, r, planes),
        (jnp.asarray(points), jnp.asarray(radii)),
        order=1,
        modes=("fwd", "rev"),
    )


def test_chain_points_are_frame_origins_and_the_tool_point():
    robot = ur5e()
    q = np.random.default_rng(2).uniform(-np.pi, np.pi, (4, 6))
    frames = fk_frames(robot, q)
    pts = np.asarray(chain_points(frames, robot.T_flange_tool))
    assert pts.shape == (4, 8, 3)
    np.testing.assert_array_equal(pts[:, :7], np.asarray(frames[..., :3, 3]))
    np.testing.assert_allclose(pts[:, 7], np.asarray(fk(robot, q)[..., :3, 3]), atol=1e-14)
    # vmap over configurations agrees with the batched call
    one = jax.vmap(lambda f: chain_points(f, robot.T_flange_tool))(frames)
    np.testing.assert_allclose(np.asarray(one), pts, atol=1e-15)


def test_bad_inputs():
    pts = np.zeros((4, 3))
    planes = np.array([[0.0, 0.0, 1.0, 0.0]])
    with pytest.raises(ValueError, match=r"radii must have shape \(3,\)"):
        capsule_plane_clearance(pts, np.zeros(2), planes)
    with pytest.raises(ValueError, match="unit vectors"):
        capsule_plane_clearance(pts, np.zeros(3), np.array([[0.0, 0.0, 2.0, 0.0]]))
    with pytest.raises(ValueError, match=r"planes must have shape \(P, 4\)"):
        capsule_plane_clearance(pts, np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="points must have shape"):
        capsule_plane_clearance(np.zeros((4, 2)), np.zeros(3), planes)
    with pytest.raises(ValueError, match="frames must have shape"):
        chain_points(np.zeros((4, 4)), np.eye(4))


def test_planes_closed_over_under_jit_are_checked_not_crashed():
    """Concrete planes captured by a jitted function are checked (a bad normal is a clear
    error at trace time) and good ones give the eager result."""
    pts = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]])
    good = jnp.asarray([[0.0, 0.0, 1.0, 0.0]])
    bad = jnp.asarray([[0.0, 0.0, 2.0, 0.0]])
    got = jax.jit(lambda p: capsule_plane_clearance(p, np.zeros(1), good))(pts)
    np.testing.assert_allclose(got, capsule_plane_clearance(pts, np.zeros(1), good))
    with pytest.raises(ValueError, match="unit vectors"):
        jax.jit(lambda p: capsule_plane_clearance(p, np.zeros(1), bad))(pts)
