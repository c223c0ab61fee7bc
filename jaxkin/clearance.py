"""Clearance of an arm's link capsules to planes (walls, floors): signed distances, scene-free.

A link is a capsule: the segment between two consecutive chain points (joint frame origins,
then the tool point) swept by a sphere of the link's radius. The signed distance of a segment
to a plane is linear along it, so its smallest value is at an end point.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def chain_points(frames, T_flange_tool) -> jax.Array:
    """The capsules' end points: every frame origin, then the tool point.

    Args:
        frames: ``(..., F, 4, 4)`` poses of the chain's frames, base first, flange last (e.g.
            :func:`jaxkin.kinematics.fk_frames`, ``F = 7``) [m].
        T_flange_tool: ``(4, 4)`` tool pose in the flange frame [m].
    Returns:
        ``(..., F + 1, 3)`` [m]: the ``F`` origins and the tool point, in the frames' frame.
    """
    frames = jnp.asarray(frames)
    if frames.ndim < 3 or frames.shape[-2:] != (4, 4):
        raise ValueError(f"frames must have shape (..., F, 4, 4), got {tuple(frames.shape)}")
    T_flange_tool = jnp.asarray(T_flange_tool, frames.dtype)
    if T_flange_tool.shape != (4, 4):
        raise ValueError(f"T_flange_tool must have shape (4, 4), got {T_flange_tool.shape}")
    o = frames[..., :3, 3]
    tool = o[..., -1, :] + frames[..., -1, :3, :3] @ T_flange_tool[:3, 3]
    return jnp.concatenate([o, tool[..., None, :]], axis=-2)


def capsule_plane_clearance(points, radii, planes) -> jax.Array:
    """Signed clearance of each capsule to each plane.

    Args:
        points: ``(..., K + 1, 3)`` chain points [m]; capsule ``k`` joins points ``k`` and
            ``k + 1`` (e.g. from :func:`chain_points`).
        radii: ``(K,)`` capsule radii [m].
        planes: ``(P, 4)`` rows ``(n_x, n_y, n_z, c)``: the plane ``n·x = c`` with unit normal
            ``n`` pointing to the free side (a point's signed distance is ``n·x − c``).
    Returns:
        ``(..., K, P)`` [m]: the smallest signed distance of the capsule's surface to the plane,
        ``min(n·a − c, n·b − c) − r`` for the segment ``a → b`` — positive when clear, negative
        the penetration depth.
    Raises:
        ValueError: inconsistent shapes; for concrete ``planes``, normals that are not unit.
    """
    points = jnp.asarray(points)
    if points.ndim < 2 or points.shape[-1] != 3 or points.shape[-2] < 2:
        raise ValueError(f"points must have shape (..., K + 1, 3), K ≥ 1, got {points.shape}")
    dtype = points.dtype
    radii = jnp.asarray(radii, dtype)
    planes = jnp.asarray(planes, dtype)
    K = points.shape[-2] - 1
    if radii.shape != (K,):
        raise ValueError(f"radii must have shape ({K},) (one per capsule), got {radii.shape}")
    if planes.ndim != 2 or planes.shape[-1] != 4:
        raise ValueError(f"planes must have shape (P, 4) rows (n, c), got {planes.shape}")
    if not isinstance(planes, jax.core.Tracer):
        norm = np.linalg.norm(np.asarray(planes, np.float64)[:, :3], axis=-1)
        if not np.allclose(norm, 1.0, atol=1e-6):
            raise ValueError(f"plane normals must be unit vectors, got norms {norm.tolist()}")
    # elementwise, not a matrix product: no reduced-precision matmul on accelerators
    d = jnp.sum(points[..., :, None, :] * planes[:, :3], axis=-1) - planes[:, 3]
    return jnp.minimum(d[..., :-1, :], d[..., 1:, :]) - radii[:, None]


__all__ = ["capsule_plane_clearance", "chain_points"]
