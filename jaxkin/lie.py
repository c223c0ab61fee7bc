"""SO(3) / SE(3) helpers on plain arrays.

Poses are ``(..., 4, 4)`` homogeneous matrices; rotations ``(..., 3, 3)``; twists and pose
errors are ordered ``[v, ω]`` (linear first, then angular), in the world (base) frame.
Every function takes arbitrary leading batch dimensions and stays finite — values and
gradients — at the identity and at rotations by π (safe ``where``, dtype-aware epsilons).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def _eps(dtype) -> float:
    return float(jnp.finfo(dtype).eps)


def skew(v: jax.Array) -> jax.Array:
    """``(..., 3)`` → ``(..., 3, 3)`` cross-product matrix, ``skew(a) @ b == a × b``."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = jnp.zeros_like(x)
    return jnp.stack(
        [
            jnp.stack([zero, -z, y], -1),
            jnp.stack([z, zero, -x], -1),
            jnp.stack([-y, x, zero], -1),
        ],
        -2,
    )


def so3_exp(omega: jax.Array) -> jax.Array:
    """Rodrigues' formula: rotation vector ``(..., 3)`` [rad] → rotation matrix ``(..., 3, 3)``."""
    theta2 = jnp.sum(omega * omega, axis=-1)[..., None, None]
    small = theta2 < _eps(omega.dtype) ** 0.5
    safe2 = jnp.where(small, 1.0, theta2)
    theta = jnp.sqrt(safe2)
    a = jnp.where(small, 1.0 - theta2 / 6.0, jnp.sin(theta) / theta)
    b = jnp.where(small, 0.5 - theta2 / 24.0, (1.0 - jnp.cos(theta)) / safe2)
    K = skew(omega)
    eye = jnp.eye(3, dtype=omega.dtype)
    return eye + a * K + b * (K @ K)


def rotation_to_quaternion(R: jax.Array) -> jax.Array:
    """``(..., 3, 3)`` → unit quaternion ``(..., 4)`` ordered ``(w, x, y, z)`` with ``w ≥ 0``.

    Shepperd's method, branch-free: each of the four candidate formulas is evaluated and the
    best-conditioned one selected, so it is accurate (and differentiable) near rotations by π.
    """
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    traces = jnp.stack(
        [m00 + m11 + m22, m00 - m11 - m22, -m00 + m11 - m22, -m00 - m11 + m22], axis=-1
    )
    k = jnp.argmax(traces, axis=-1)
    t = 1.0 + jnp.max(traces, axis=-1)
    cands = jnp.stack(
        [
            jnp.stack([t, m21 - m12, m02 - m20, m10 - m01], -1),
            jnp.stack([m21 - m12, t, m10 + m01, m02 + m20], -1),
            jnp.stack([m02 - m20, m10 + m01, t, m21 + m12], -1),
            jnp.stack([m10 - m01, m02 + m20, m21 + m12, t], -1),
        ],
        axis=-2,
    )
    q = jnp.take_along_axis(cands, k[..., None, None], axis=-2)[..., 0, :]
    q = q * (0.5 / jnp.sqrt(t))[..., None]
    return jnp.where(q[..., :1] < 0, -q, q)


def so3_log(R: jax.Array) -> jax.Array:
    """Rotation matrix ``(..., 3, 3)`` → rotation vector ``(..., 3)`` with angle in ``[0, π]``.

    Goes through the quaternion, ``ω = 2·atan2(|v|, w)·v/|v|``, with a Taylor expansion for
    ``|v| → 0``; finite values and gradients at the identity and at angle π.
    """
    quat = rotation_to_quaternion(R)
    w, v = quat[..., 0], quat[..., 1:]
    n2 = jnp.sum(v * v, axis=-1)
    small = n2 < _eps(R.dtype)
    n = jnp.sqrt(jnp.where(small, 1.0, n2))
    safe_w = jnp.where(small, jnp.where(w == 0, 1.0, w), 1.0)
    scale = jnp.where(
        small, 2.0 / safe_w - 2.0 * n2 / (3.0 * safe_w**3), 2.0 * jnp.arctan2(n, w) / n
    )
    return scale[..., None] * v


def rotation_angle(R: jax.Array) -> jax.Array:
    """Angle [rad] of rotation ``(..., 3, 3)``, in ``[0, π]``, accurate near 0 and π."""
    return jnp.linalg.norm(so3_log(R), axis=-1)


def make_pose(R: jax.Array, p: jax.Array) -> jax.Array:
    """Rotation ``(..., 3, 3)`` and translation ``(..., 3)`` [m] → pose ``(..., 4, 4)``."""
    R, p = jnp.broadcast_arrays(R, p[..., None])
    p = p[..., 0]
    top = jnp.concatenate([R, p[..., None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0, 0, 0, 1], dtype=R.dtype), top.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def pose_inverse(T: jax.Array) -> jax.Array:
    """Inverse of a rigid transform ``(..., 4, 4)``."""
    R = T[..., :3, :3]
    Rt = jnp.swapaxes(R, -1, -2)
    return make_pose(Rt, -jnp.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def rot_x(angle: jax.Array) -> jax.Array:
    """Rotation about x by ``angle`` [rad] (any shape) → ``(..., 3, 3)``."""
    return so3_exp(jnp.stack(jnp.broadcast_arrays(angle, 0.0 * angle, 0.0 * angle), -1))


def rot_y(angle: jax.Array) -> jax.Array:
    """Rotation about y by ``angle`` [rad] → ``(..., 3, 3)``."""
    return so3_exp(jnp.stack(jnp.broadcast_arrays(0.0 * angle, angle, 0.0 * angle), -1))


def rot_z(angle: jax.Array) -> jax.Array:
    """Rotation about z by ``angle`` [rad] → ``(..., 3, 3)``."""
    return so3_exp(jnp.stack(jnp.broadcast_arrays(0.0 * angle, 0.0 * angle, angle), -1))


def pose_error(T_current: jax.Array, T_target: jax.Array) -> jax.Array:
    """World-frame error twist ``(..., 6)`` = ``[p_target − p_current, log(R_target·R_currentᵀ)]``.

    Zero iff the poses coincide; its norm splits into position error [m] and rotation
    error [rad]. This is the residual the IK solver drives to zero.
    """
    dp = T_target[..., :3, 3] - T_current[..., :3, 3]
    dR = T_target[..., :3, :3] @ jnp.swapaxes(T_current[..., :3, :3], -1, -2)
    return jnp.concatenate([dp, so3_log(dR)], axis=-1)


def so3_interpolate(R0: jax.Array, R1: jax.Array, s: jax.Array) -> jax.Array:
    """Geodesic interpolation ``R0·exp(s·log(R0ᵀR1))``; ``s`` in [0, 1] broadcasts over batch."""
    delta = so3_log(jnp.swapaxes(R0, -1, -2) @ R1)
    return R0 @ so3_exp(jnp.asarray(s)[..., None] * delta)


def is_rotation(R, atol: float = 1e-6) -> bool:
    """True if every ``(..., 3, 3)`` block of a concrete array is orthonormal with det +1."""
    R = np.asarray(R, dtype=np.float64)
    ortho = np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max(initial=0.0) <= atol
    return bool(ortho and np.all(np.abs(np.linalg.det(R) - 1.0) <= atol))


def rigid_atol(dtype) -> float:
    """Tolerance of :func:`check_rigid` for poses of ``dtype``: 1e-6 (float64), 1e-4 otherwise."""
    return 1e-6 if np.dtype(dtype) == np.float64 else 1e-4


def rigid_errors(T) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How far each block of a concrete ``(..., 4, 4)`` array is from a rigid transform.

    Returns three float64 arrays of the batch shape: ``max |R Rᵀ − I|``, ``|det R − 1|`` and
    ``max |last row − (0, 0, 0, 1)|`` (NaN where the block is not finite).
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    with np.errstate(invalid="ignore"):
        err_orth = np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max(axis=(-2, -1))
        err_det = np.abs(np.linalg.det(R) - 1.0) if R.size else np.zeros(T.shape[:-2])
        err_row = np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1)
    return err_orth, err_det, err_row


def check_rigid(T, name: str, *, skip_non_finite: bool = False) -> None:
    """Raise ``ValueError`` naming ``name`` unless every block of a concrete ``(..., 4, 4)``
    array is a rigid transform within :func:`rigid_atol` of its dtype: orthonormal rotation
    block with det +1 and last row ``0 0 0 1``. The one rule for every pose argument.

    Non-finite blocks fail, unless ``skip_non_finite`` (for callers that flag them instead).
    A traced ``T`` (under ``jit``) cannot be checked; the call then returns without a check.
    """
    if isinstance(T, jax.core.Tracer):
        return
    dtype = T.dtype if hasattr(T, "dtype") else np.float64
    Tn = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    finite = np.all(np.isfinite(Tn), axis=(-2, -1))
    if not skip_non_finite and not np.all(finite):
        k = int(np.flatnonzero(~finite)[0])
        raise ValueError(f"{name} must be finite, got NaN or infinite values (block {k})")
    Tf = Tn[finite]
    if not Tf.size:
        return
    err_orth, err_det, err_row = rigid_errors(Tf)
    atol = rigid_atol(dtype)
    bad = (err_orth > atol) | (err_det > atol) | (err_row > atol)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{name} must hold rigid transforms (orthonormal rotation block with det +1, "
            f"last row 0 0 0 1); block {k} of {int(bad.size)} finite ones is not "
            f"(|RRᵀ−I| = {err_orth[k]:.2e}, |det R − 1| = {err_det[k]:.2e}, "
            f"|last row − (0,0,0,1)| = {err_row[k]:.2e})"
        )
