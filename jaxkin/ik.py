"""Inverse kinematics: the UR closed form, batched Levenberg–Marquardt, paths, implicit gradients.

Conventions are those of :mod:`jaxkin.kinematics`: targets are tool poses ``(..., 4, 4)`` in the
world, the base placement is the separate argument ``T_world_base`` (``(4, 4)`` or broadcastable
``(..., 4, 4)``), joint angles ``(..., 6)`` [rad], errors in metres and radians.

* :func:`ik_analytic` — every closed-form solution of the UR family (non-spherical wrist, up to
  8), with a validity mask; vectorised, jittable, finite for unreachable or NaN targets.
* :func:`ik` — Levenberg–Marquardt over any batch (and an optional seed axis), full pose
  (``mode="pose"``, 6 constraints) or position + tool z-axis (``mode="axis"``, 5 constraints,
  spin about the nozzle free), hard joint limits, per-element stopping, best-seed selection,
  and gradients of the solution by the implicit function theorem.
* :func:`ik_path` — an ordered sequence of targets as one consistent, unwrapped joint path.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import lie
from jaxkin.kinematics import fk
from jaxkin.robot import N_JOINTS, Robot, validate_robot

_TWO_PI = 2.0 * math.pi

# ---------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------


def _mm(A: jax.Array, B: jax.Array) -> jax.Array:
    """Batched matrix product written elementwise (fuses into one loop under XLA on CPU)."""
    return jnp.sum(A[..., :, :, None] * B[..., None, :, :], axis=-2)


def _dh(theta: jax.Array, d, a, alpha) -> jax.Array:
    """One standard DH transform ``Rz(θ)·Tz(d)·Tx(a)·Rx(α)``, ``theta (...)`` → ``(..., 4, 4)``."""
    c, s = jnp.cos(theta), jnp.sin(theta)
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    rows = [
        jnp.stack([c, -s * ca, s * sa, a * c], -1),
        jnp.stack([s, c * ca, -c * sa, a * s], -1),
        jnp.stack([zero, sa + zero, ca + zero, d + zero], -1),
        jnp.stack([zero, zero, zero, one], -1),
    ]
    return jnp.stack(rows, -2)


def _wrap(x: jax.Array) -> jax.Array:
    """Angle(s) wrapped into ``[−π, π)``."""
    return (x + math.pi) % _TWO_PI - math.pi


def _wrap_into_limits(q: jax.Array, q_near: jax.Array, q_min, q_max) -> jax.Array:
    """Shift each angle by a multiple of 2π to lie as close as possible to ``q_near``, then
    (if that falls outside ``[q_min, q_max]``) by ±2π back inside when that is possible."""
    q = q_near + _wrap(q - q_near)
    q = jnp.where((q > q_max) & (q - _TWO_PI >= q_min), q - _TWO_PI, q)
    q = jnp.where((q < q_min) & (q + _TWO_PI <= q_max), q + _TWO_PI, q)
    return q


def _check_target(T, name: str = "T_target") -> jax.Array:
    """Shape/dtype checks always; for concrete input, every finite block must be a rigid
    transform (NaN blocks are allowed: they are reported through the failure flags)."""
    if not hasattr(T, "dtype"):
        T = np.asarray(T, dtype=np.result_type(float, jnp.zeros(()).dtype))
    T = jnp.asarray(T)
    if not jnp.issubdtype(T.dtype, jnp.floating):
        raise ValueError(f"{name} must be a floating-point array, got dtype {T.dtype}")
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {tuple(T.shape)}")
    if not isinstance(T, jax.core.Tracer):
        Tn = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
        finite = np.all(np.isfinite(Tn), axis=(-2, -1))
        Tf = Tn[finite]
        if Tf.size:
            R = Tf[:, :3, :3]
            err_orth = np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max(axis=(-2, -1))
            err_det = np.abs(np.linalg.det(R) - 1.0)
            err_row = np.abs(Tf[:, 3] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1)
            atol = 1e-6 if T.dtype == jnp.float64 else 1e-4
            bad = (err_orth > atol) | (err_det > atol) | (err_row > atol)
            if np.any(bad):
                k = int(np.flatnonzero(bad)[0])
                raise ValueError(
                    f"{name} must hold rigid transforms (orthonormal rotation block with det +1, "
                    f"last row 0 0 0 1); block {k} of {int(bad.size)} finite ones is not "
                    f"(|RRᵀ−I| = {err_orth[k]:.2e}, |det R − 1| = {err_det[k]:.2e}, "
                    f"|last row − (0,0,0,1)| = {err_row[k]:.2e})"
                )
    return T


def _base_target(robot: Robot, T_target, T_world_base) -> jax.Array:
    """Flange pose in the base frame: ``T_world_base⁻¹ · T_target · T_flange_tool⁻¹``."""
    T = T_target
    if T_world_base is not None:
        T = _mm(lie.pose_inverse(T_world_base), T)
    return _mm(T, lie.pose_inverse(robot.T_flange_tool))


def _require_ur(robot: Robot, what: str) -> None:
    if robot.family != "ur":
        raise ValueError(
            f"{what} needs a UR-family robot (Robot.family == 'ur'), got family={robot.family!r}"
        )


# ---------------------------------------------------------------------------------------
# closed form for the UR family
# ---------------------------------------------------------------------------------------

#: labels of the 8 closed-form branches, in the order of :func:`ik_analytic`'s solution axis.
#: ``shoulder ±`` is the sign of the ``acos`` term in θ1 (which side of the shoulder's offset
#: plane the wrist centre lies on), ``wrist ±`` the sign of sin θ5, ``elbow ±`` the sign of
#: sin θ3. Index ``k = 4·[shoulder −] + 2·[wrist −] + [elbow −]``.
BRANCH_LABELS: tuple[str, ...] = tuple(
    f"shoulder{s} wrist{w} elbow{e}" for s in "+-" for w in "+-" for e in "+-"
)
_SIGN_SHOULDER = np.array([1.0, 1, 1, 1, -1, -1, -1, -1])
_SIGN_WRIST = np.array([1.0, 1, -1, -1, 1, 1, -1, -1])
_SIGN_ELBOW = np.array([1.0, -1, 1, -1, 1, -1, 1, -1])


def _soa_dh(c, s, d, a, alpha):
    """A DH transform from ``cos θ, sin θ`` as a struct-of-arrays pair (rows of R, p)."""
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    zero = jnp.zeros_like(c)
    R = ((c, -s * ca, s * sa), (s, c * ca, -c * sa), (zero, sa + zero, ca + zero))
    return R, (a * c, a * s, d + zero)


def _soa_mul(A, B):
    (Ra, pa), (Rb, pb) = A, B
    R = tuple(tuple(sum(Ra[i][k] * Rb[k][j] for k in range(3)) for j in range(3)) for i in range(3))
    p = tuple(sum(Ra[i][k] * pb[k] for k in range(3)) + pa[i] for i in range(3))
    return R, p


def _soa_inv(A):
    R, p = A
    Rt = tuple(tuple(R[j][i] for j in range(3)) for i in range(3))
    return Rt, tuple(-sum(Rt[i][k] * p[k] for k in range(3)) for i in range(3))


def _sqrt_1m(c):
    """``sqrt(1 − c²)`` for ``c`` already clipped to [−1, 1]."""
    return jnp.sqrt(jnp.maximum((1.0 - c) * (1.0 + c), 0.0))


def _ur_solutions(robot: Robot, T06: jax.Array) -> tuple[jax.Array, jax.Array]:
    """DH joint angles θ ``(..., 8, 6)`` of the flange pose ``T06 (..., 4, 4)`` (base frame),
    and a mask ``(..., 8)`` of the geometric feasibility conditions.

    Struct-of-arrays form, branch axes ``(shoulder 2, wrist 2, elbow 2)`` broadcast only where a
    quantity depends on them, and cosines/sines propagated algebraically: only the six final
    angles cost an ``atan2``, so XLA fuses the whole closed form into a few elementwise loops."""
    dtype = T06.dtype
    tol = 1e3 * float(jnp.finfo(dtype).eps)
    d1, d4, d5, d6 = robot.d[0], robot.d[3], robot.d[4], robot.d[5]
    a2, a3 = robot.a[1], robot.a[2]
    alpha = robot.alpha
    sig = jnp.asarray([1.0, -1.0], dtype)
    sig_s, sig_w, sig_e = sig[:, None, None], sig[None, :, None], sig[None, None, :]

    # entries with three trailing branch axes (…, 1, 1, 1)
    R = tuple(tuple(T06[..., i, j, None, None, None] for j in range(3)) for i in range(3))
    p = tuple(T06[..., i, 3, None, None, None] for i in range(3))
    # θ1: the wrist centre p05 = p − d6·z6 lies at distance d4 from the shoulder's plane
    p05x, p05y = p[0] - d6 * R[0][2], p[1] - d6 * R[1][2]
    r = jnp.hypot(p05x, p05y)
    r_safe = jnp.where(r > 0, r, 1.0)
    c_psi, s_psi = p05x / r_safe, p05y / r_safe
    c_phi_raw = d4 / r_safe
    ok1 = (jnp.abs(c_phi_raw) <= 1.0 + tol) & (r > 0)
    c_phi = jnp.clip(jnp.where(jnp.isfinite(c_phi_raw), c_phi_raw, 0.0), -1.0, 1.0)
    s_phi = sig_s * _sqrt_1m(c_phi)
    # θ1 = ψ ± φ + π/2
    s1 = c_psi * c_phi - s_psi * s_phi
    c1 = -(s_psi * c_phi + c_psi * s_phi)
    # θ5: the flange position seen along the shoulder's offset axis
    c5_raw = (p[0] * s1 - p[1] * c1 - d4) / d6
    ok5 = jnp.abs(c5_raw) <= 1.0 + tol
    c5 = jnp.clip(jnp.where(jnp.isfinite(c5_raw), c5_raw, 0.0), -1.0, 1.0)
    # θ6 from the base axes seen in the flange frame: (x6, y6) = sin θ5·(cos θ6, sin θ6), so
    # |sin θ5| = hypot(x6, y6), accurate near the wrist singularity where acos(c5) is not
    y6_raw = -R[0][1] * s1 + R[1][1] * c1
    x6_raw = R[0][0] * s1 - R[1][0] * c1
    h6 = jnp.hypot(x6_raw, y6_raw)
    s5 = sig_w * h6
    singular6 = h6 < tol**0.5  # wrist singularity: θ6 is free, set to 0 (θ4 absorbs it)
    h6 = jnp.where(singular6, 1.0, h6)
    c6 = jnp.where(singular6, 1.0, sig_w * x6_raw / h6)
    s6 = jnp.where(singular6, 0.0, sig_w * y6_raw / h6)
    # the planar 2R problem (joints 2, 3) for frame 1 → frame 4
    A1 = _soa_dh(c1, s1, d1, 0.0, alpha[0])
    A56 = _soa_mul(_soa_dh(c5, s5, d5, 0.0, alpha[4]), _soa_dh(c6, s6, d6, 0.0, alpha[5]))
    T14 = _soa_mul(_soa_mul(_soa_inv(A1), (R, p)), _soa_inv(A56))
    px, py = T14[1][0], T14[1][1]
    L2 = px * px + py * py
    c3_raw = (L2 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    ok3 = jnp.abs(c3_raw) <= 1.0 + tol
    c3 = jnp.clip(jnp.where(jnp.isfinite(c3_raw), c3_raw, 0.0), -1.0, 1.0)
    s3 = sig_e * _sqrt_1m(c3)
    # T14's origin in frame 1 is a2·e(θ2) + a3·e(θ2 + θ3): θ2 = atan2(py, px) − atan2(v, u)
    u, v = a2 + a3 * c3, a3 * s3
    X2, Y2 = px * u + py * v, py * u - px * v
    h2 = jnp.hypot(X2, Y2)
    h2 = jnp.where(h2 > 0, h2, 1.0)
    c2, s2 = X2 / h2, Y2 / h2
    # frame 4's x-axis in frame 3: frame 1's rotated by −(θ2 + θ3) about z (α2 = α3 = 0)
    c23, s23 = c2 * c3 - s2 * s3, s2 * c3 + c2 * s3
    x4x, x4y = T14[0][0][0], T14[0][1][0]
    shape = jnp.broadcast_shapes(c23.shape, x4x.shape)
    angles = [
        jnp.arctan2(s1, c1),
        jnp.arctan2(Y2, X2),
        jnp.arctan2(s3, c3),
        jnp.arctan2(c23 * x4y - s23 * x4x, c23 * x4x + s23 * x4y),
        jnp.arctan2(s5, c5),
        jnp.arctan2(s6, c6),
    ]
    theta = jnp.stack([jnp.broadcast_to(t, shape) for t in angles], axis=-1)
    finite = jnp.all(jnp.isfinite(T06), axis=(-2, -1))[..., None, None, None]
    ok = jnp.broadcast_to(ok1 & ok5 & ok3 & (L2 > 0) & finite, shape)
    batch = T06.shape[:-2]
    return theta.reshape(batch + (8, N_JOINTS)), ok.reshape(batch + (8,))


def ik_analytic(
    robot: Robot, T_target, T_world_base=None, *, q_near=None, tol=None
) -> tuple[jax.Array, jax.Array]:
    """Every closed-form inverse kinematics solution of a UR-family arm.

    The UR wrist is not spherical (``d5, d6 ≠ 0``), so the classic decoupling does not apply;
    the solution uses the real geometry (Hawkins' derivation): θ1 from the wrist centre
    ``p − d6·z``, which lies at distance ``d4`` from the shoulder's plane; θ5 from the flange
    position along the shoulder's offset axis; θ6 from the base axes seen in the flange; then a
    planar two-link problem for θ2, θ3 and θ4 from the remaining rotation. At the wrist
    singularity (``sin θ5 = 0``) θ6 is free and set to 0 (θ4 absorbs it).

    Args:
        robot: a robot with ``family == "ur"`` (any DH lengths, tool and θ offsets).
        T_target: ``(..., 4, 4)`` tool poses in the world.
        T_world_base: optional ``(4, 4)`` or ``(..., 4, 4)`` base pose in the world.
        q_near: optional ``(..., 6)`` configuration; each angle is shifted by a multiple of 2π to
            be closest to it within the limits (default: the midpoint of the limits).
        tol: validity tolerance of the FK round trip [m and rad]; default ``sqrt(eps)`` of the
            dtype (1.5e-8 in float64, 3.5e-4 in float32).
    Returns:
        ``q (..., 8, 6)`` [rad], always finite (zeros where no solution exists), branch order
        :data:`BRANCH_LABELS`; ``valid (..., 8)`` True where the solution exists, lies inside the
        joint limits and reproduces the target within ``tol`` (False for unreachable or NaN
        targets).
    """
    validate_robot(robot)
    _require_ur(robot, "ik_analytic")
    T_target = _check_target(T_target)
    dtype = T_target.dtype
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    if T_world_base is not None:
        T_world_base = _check_target(T_world_base, "T_world_base").astype(dtype)
    tol = float(jnp.finfo(dtype).eps) ** 0.5 if tol is None else tol

    near = None if q_near is None else jnp.asarray(q_near, dtype)
    return _ik_analytic_jit(robot, T_target, T_world_base, near, jnp.asarray(tol, dtype))


@jax.jit
def _ik_analytic_jit(robot, T_target, T_world_base, q_near, tol):
    T06 = _base_target(robot, T_target, T_world_base)
    theta, ok = _ur_solutions(robot, T06)
    q = theta - robot.theta_offset
    if q_near is None:
        near = 0.5 * (robot.q_min + robot.q_max)
    else:
        near = jnp.broadcast_to(q_near[..., None, :], q.shape)
    q = _wrap_into_limits(q, near, robot.q_min, robot.q_max)
    q = jnp.where(jnp.isfinite(q), q, 0.0)
    in_limits = jnp.all((q >= robot.q_min) & (q <= robot.q_max), axis=-1)
    T_fk = fk(robot, q)  # flange + tool; compare in the base frame
    T_tb = _mm(T06, robot.T_flange_tool)[..., None, :, :]
    pos_err = jnp.linalg.norm(T_fk[..., :3, 3] - T_tb[..., :3, 3], axis=-1)
    # ‖R_fk − R_target‖_F = 2·√2·|sin(angle/2)| ≈ √2·angle for small errors
    rot_err = jnp.sqrt(jnp.sum((T_fk[..., :3, :3] - T_tb[..., :3, :3]) ** 2, axis=(-2, -1)) / 2)
    good = (pos_err <= tol) & (rot_err <= tol)
    return q, ok & in_limits & good


def branch_index(robot: Robot, q) -> jax.Array:
    """The closed-form branch (index into :data:`BRANCH_LABELS`) of configurations ``(..., 6)``.

    Returns ``(...,)`` int32, consistent with :func:`ik_analytic`'s ordering (away from the
    branch boundaries — shoulder, wrist and elbow singularities — where two branches meet).
    """
    validate_robot(robot)
    _require_ur(robot, "branch_index")
    q = jnp.asarray(q)
    robot = robot.astype(q.dtype) if robot.dtype != q.dtype else robot
    theta = q + robot.theta_offset
    T06 = fk(robot.replace(T_flange_tool=np.eye(4), dtype=robot.dtype), q)
    p05 = T06[..., :3, 3] - robot.d[5] * T06[..., :3, 2]
    psi = jnp.arctan2(p05[..., 1], p05[..., 0])
    shoulder_minus = _wrap(theta[..., 0] - psi - 0.5 * math.pi) < 0
    wrist_minus = jnp.sin(theta[..., 4]) < 0
    elbow_minus = jnp.sin(theta[..., 2]) < 0
    return (4 * shoulder_minus + 2 * wrist_minus + elbow_minus).astype(jnp.int32)
