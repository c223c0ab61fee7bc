"""The UR family's closed-form inverse kinematics: all 8 branches, one branch, branch labels."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.angles import wrap as _wrap
from jaxkin.angles import wrap_into_limits as _wrap_into_limits
from jaxkin.inverse._common import (
    _as_float,
    _base_target,
    _broadcast_batches,
    _check_q_like,
    _check_robot,
    _check_target,
    _is_concrete,
    _jit,
    _mm,
    _require_ur,
    _rigid,
)
from jaxkin.kinematics import fk
from jaxkin.robot import N_JOINTS, Robot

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
_BRANCH_SIGNS = tuple((s, w, e) for s in (1.0, -1.0) for w in (1.0, -1.0) for e in (1.0, -1.0))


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


@jax.custom_jvp
def _sqrt_1m(c):
    """``sqrt(1 − c²)`` for ``c`` already clipped to [−1, 1], with a zero (not infinite)
    derivative where ``c = ±1``, so the closed form's derivatives stay finite (if huge and
    meaningless) at the singular configurations where two branches meet."""
    return jnp.sqrt(jnp.maximum((1.0 - c) * (1.0 + c), 0.0))


@_sqrt_1m.defjvp
def _sqrt_1m_jvp(primals, tangents):
    (c,), (dc,) = primals, tangents
    y = _sqrt_1m(c)
    pos = y > 0
    return y, jnp.where(pos, -c / jnp.where(pos, y, 1.0), 0.0) * dc


def _closed_form(robot: Robot, R, p, signs):
    """The UR closed form on struct-of-arrays entries (the one derivation; every closed-form
    entry point calls it).

    ``R`` (3×3 nested tuples) and ``p`` (3-tuple) are the entries of the flange pose in the base
    frame; ``signs = (σ_shoulder, σ_wrist, σ_elbow)`` are ±1, Python floats (one branch) or
    arrays broadcasting against the entries (several branches at once). Returns the six DH
    angles θ (each of the broadcast shape), the mask of the geometric existence conditions, and
    the three existence ("reach") arguments ``(cos φ, cos θ5, cos θ3)`` before clipping.

    Cosines and sines are propagated algebraically (only the six final angles cost an
    ``atan2``), so XLA fuses the whole closed form into a few elementwise loops."""
    dtype = p[0].dtype
    eps = float(jnp.finfo(dtype).eps)
    tol = 1e3 * eps
    d1, d4, d5, d6 = robot.d[0], robot.d[3], robot.d[4], robot.d[5]
    a2, a3 = robot.a[1], robot.a[2]
    alpha = robot.alpha
    sig_s, sig_w, sig_e = signs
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
    # |sin θ5| = hypot(x6, y6), accurate near the wrist singularity where acos(c5) is not. Its
    # direction is uncertain by ~eps/|sin θ5|, but an error δ in θ6 moves the tool by only
    # ~|sin θ5|·δ (θ4 absorbs the rest), so it is used down to |sin θ5| ~ 100·eps.
    A1 = _soa_dh(c1, s1, d1, 0.0, alpha[0])
    y6_raw = -R[0][1] * s1 + R[1][1] * c1
    x6_raw = R[0][0] * s1 - R[1][0] * c1
    h6 = jnp.hypot(x6_raw, y6_raw)
    s5 = sig_w * h6
    singular6 = h6 <= 1e2 * eps
    h6 = jnp.where(singular6, 1.0, h6)
    c6, s6 = _wrist_singular_theta6(robot, R, p, A1, singular6)
    c6 = jnp.where(singular6, c6, sig_w * x6_raw / h6)
    s6 = jnp.where(singular6, s6, sig_w * y6_raw / h6)
    # the planar 2R problem (joints 2, 3) for frame 1 → frame 4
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
    theta = (
        jnp.arctan2(s1, c1),
        jnp.arctan2(Y2, X2),
        jnp.arctan2(s3, c3),
        jnp.arctan2(c23 * x4y - s23 * x4x, c23 * x4x + s23 * x4y),
        jnp.arctan2(s5, c5),
        jnp.arctan2(s6, c6),
    )
    ok = ok1 & ok5 & ok3 & (L2 > 0)
    return theta, ok, (c_phi_raw, c5_raw, c3_raw)


def _wrist_singular_theta6(robot: Robot, R, p, A1, singular6):
    """``(cos θ6, sin θ6)`` at the wrist singularity (``sin θ5 = 0``, joint 6 parallel to
    joints 2–4), where θ6 is free: any choice is exact for the orientation (θ4 absorbs it), but
    it fixes the joint-5 axis z4 = −(sin θ6·x6 + cos θ6·y6), hence frame 4's origin
    ``p05 − d5·z4`` on a circle of radius d5 around the wrist centre in the arm's plane, which
    the planar 2R problem must reach. Choose z4 so that this origin lies at distance
    ``max(|a2|, |a3|)`` (the middle of the 2R annulus) from joint 2's axis, or as close to it
    as the circle allows: solvable whenever any choice is. Returns (1, 0) where not singular."""
    d5, d6 = robot.d[4], robot.d[5]
    a2, a3 = robot.a[1], robot.a[2]
    (Ra, pa) = _soa_inv(A1)
    p05 = tuple(p[i] - d6 * R[i][2] for i in range(3))
    # the wrist centre in frame 1 (x1, y1 span the arm's plane), with safe values elsewhere
    X = sum(Ra[0][k] * p05[k] for k in range(3)) + pa[0]
    Y = sum(Ra[1][k] * p05[k] for k in range(3)) + pa[1]
    X = jnp.where(singular6, X, 1.0)
    Y = jnp.where(singular6, Y, 0.0)
    rho2 = X * X + Y * Y
    rho = jnp.sqrt(jnp.where(rho2 > 0, rho2, 1.0))
    ex, ey = jnp.where(rho2 > 0, X / rho, 1.0), jnp.where(rho2 > 0, Y / rho, 0.0)
    r_star = jnp.clip(
        jnp.maximum(jnp.abs(a2), jnp.abs(a3)), jnp.abs(rho - jnp.abs(d5)), rho + jnp.abs(d5)
    )
    den = 2.0 * d5 * rho
    cg = (rho * rho + d5 * d5 - r_star * r_star) / jnp.where(den != 0, den, 1.0)
    cg = jnp.where(den != 0, jnp.clip(cg, -1.0, 1.0), 1.0)
    sg = _sqrt_1m(cg)
    ux, uy = cg * ex - sg * ey, cg * ey + sg * ex  # z4 in frame 1: the radial unit turned by γ
    R1 = A1[0]
    z4 = tuple(R1[i][0] * ux + R1[i][1] * uy for i in range(3))
    s6 = -sum(z4[i] * R[i][0] for i in range(3))
    c6 = -sum(z4[i] * R[i][1] for i in range(3))
    h = jnp.hypot(c6, s6)
    good = singular6 & (h > 0)
    h = jnp.where(good, h, 1.0)
    return jnp.where(good, c6 / h, 1.0), jnp.where(good, s6 / h, 0.0)


def _ur_solutions(robot: Robot, T06: jax.Array, branch: int | None = None):
    """DH joint angles of the flange pose ``T06 (..., 4, 4)`` (base frame): every branch,
    ``θ (..., 8, 6)`` with the mask ``(..., 8)`` and reach arguments ``(..., 8, 3)`` (branch
    axes broadcast only where a quantity depends on them), or one static ``branch`` (index into
    :data:`BRANCH_LABELS`): ``θ (..., 6)``, ``(...)``, ``(..., 3)``."""
    batch = T06.shape[:-2]
    finite = jnp.all(jnp.isfinite(T06), axis=(-2, -1))
    if branch is None:
        sig = jnp.asarray([1.0, -1.0], T06.dtype)
        signs = (sig[:, None, None], sig[None, :, None], sig[None, None, :])
        R = tuple(tuple(T06[..., i, j, None, None, None] for j in range(3)) for i in range(3))
        p = tuple(T06[..., i, 3, None, None, None] for i in range(3))
        finite = finite[..., None, None, None]
        tail = (8,)
    else:
        signs = _BRANCH_SIGNS[branch]
        R = tuple(tuple(T06[..., i, j] for j in range(3)) for i in range(3))
        p = tuple(T06[..., i, 3] for i in range(3))
        tail = ()
    angles, ok, reach = _closed_form(robot, R, p, signs)
    shape = jnp.broadcast_shapes(*(t.shape for t in angles + reach), ok.shape, finite.shape)
    theta = jnp.stack([jnp.broadcast_to(t, shape) for t in angles], axis=-1)
    reach = jnp.stack([jnp.broadcast_to(t, shape) for t in reach], axis=-1)
    ok = jnp.broadcast_to(ok & finite, shape)
    return (
        theta.reshape(batch + tail + (N_JOINTS,)),
        ok.reshape(batch + tail),
        reach.reshape(batch + tail + (3,)),
    )


def ik_analytic(
    robot: Robot, T_target, T_world_base=None, *, q_near=None, tol=None
) -> tuple[jax.Array, jax.Array]:
    """Every closed-form inverse kinematics solution of a UR-family arm.

    The UR wrist is not spherical (``d5, d6 ≠ 0``), so the classic decoupling does not apply;
    the solution uses the real geometry (Hawkins' derivation): θ1 from the wrist centre
    ``p − d6·z``, which lies at distance ``d4`` from the shoulder's plane; θ5 from the flange
    position along the shoulder's offset axis; θ6 from the base axes seen in the flange; then a
    planar two-link problem for θ2, θ3 and θ4 from the remaining rotation. At the wrist
    singularity (``sin θ5 = 0``, to within ``100·eps``) θ6 is free; it is chosen so that the
    planar problem has a solution whenever one exists (θ4 absorbs the rest).

    Args:
        robot: a robot with ``family == "ur"`` (any DH lengths, tool and θ offsets).
        T_target: ``(..., 4, 4)`` tool poses in the world (float32 or float64).
        T_world_base: optional ``(4, 4)`` or ``(..., 4, 4)`` base pose in the world.
        q_near: optional ``(..., 6)`` configuration; each angle is shifted by a multiple of 2π to
            be closest to it within the limits (default: the midpoint of the limits).
        tol: validity tolerance of the FK round trip [m and rad]; default ``sqrt(eps)`` of the
            dtype (1.5e-8 in float64, 3.5e-4 in float32).
    Returns:
        ``q (..., 8, 6)`` [rad], always finite (zeros where no solution exists), branch order
        :data:`BRANCH_LABELS`; ``valid (..., 8)`` True where the solution exists, lies inside the
        joint limits and reproduces the target within ``tol``. False for unreachable targets,
        and (under ``jit``, where values are not checked) for NaN or non-rigid targets or base
        poses and for non-finite ``q_near``. Batch shape: ``T_target``, ``T_world_base`` and
        ``q_near`` broadcast together.
    Raises:
        ValueError: a non-UR robot; a bad shape or dtype; concrete input with a non-rigid
            (finite) pose, a non-finite ``q_near`` or a negative ``tol``.
    """
    robot, T_target, T_world_base, near, tol = _prepare_analytic(
        robot, T_target, T_world_base, q_near, tol, "ik_analytic"
    )
    return _ik_analytic_jit(robot, T_target, T_world_base, near, tol)


def ik_analytic_branch(
    robot: Robot,
    T_target,
    branch: int,
    T_world_base=None,
    *,
    q_near=None,
    tol=None,
    verify: bool = True,
    return_reach: bool = False,
):
    """One closed-form branch of a UR-family arm, without computing the other seven.

    The same derivation, numbers and validity rule as :func:`ik_analytic` (its ``branch``-th
    solution, see :data:`BRANCH_LABELS` and :func:`branch_index`), for sweeps that follow one
    branch.

    Args:
        robot: a robot with ``family == "ur"``.
        T_target: ``(..., 4, 4)`` tool poses in the world.
        branch: static branch index, 0..7.
        T_world_base: optional ``(4, 4)`` or ``(..., 4, 4)`` base pose in the world.
        q_near, tol: as for :func:`ik_analytic`.
        verify: static; include the FK round trip in ``valid`` (as :func:`ik_analytic` does).
            ``False`` skips it (cheaper): ``valid`` then means the existence conditions hold
            (within ``1000·eps``), the target is finite and rigid, and ``q`` is in the limits.
        return_reach: static; also return the three existence arguments.
    Returns:
        ``q (..., 6)`` [rad] (finite; zeros where no solution exists) and ``valid (...)``; with
        ``return_reach``, also ``reach (..., 3)``: ``(d4 / r, cos θ5, cos θ3)`` before clipping
        (``r``: distance of the wrist centre from the base z-axis), the branch exists iff all
        three lie in [−1, 1]; differentiable with respect to the target and the robot.
    Raises:
        ValueError: as :func:`ik_analytic`, or a ``branch`` outside 0..7.
    """
    if isinstance(branch, bool) or not isinstance(branch, int | np.integer) or not 0 <= branch < 8:
        raise ValueError(f"branch must be an int in 0..7, got {branch!r}")
    robot, T_target, T_world_base, near, tol = _prepare_analytic(
        robot, T_target, T_world_base, q_near, tol, "ik_analytic_branch"
    )
    q, valid, reach = _ik_branch_jit(
        robot, T_target, T_world_base, near, tol, int(branch), bool(verify)
    )
    return (q, valid, reach) if return_reach else (q, valid)


def _prepare_analytic(robot, T_target, T_world_base, q_near, tol, what):
    _check_robot(robot)
    _require_ur(robot, what)
    T_target = _check_target(T_target)
    dtype = T_target.dtype
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    shapes = {"T_target": T_target.shape[:-2]}
    if T_world_base is not None:
        T_world_base = _check_target(T_world_base, "T_world_base").astype(dtype)
        shapes["T_world_base"] = T_world_base.shape[:-2]
    if q_near is not None:
        q_near = _check_q_like(q_near, "q_near", dtype, N_JOINTS)
        shapes["q_near"] = q_near.shape[:-1]
    _broadcast_batches(shapes)
    if tol is None:
        tol = float(jnp.finfo(dtype).eps) ** 0.5
    elif _is_concrete(tol) and not (np.ndim(tol) == 0 and float(tol) >= 0.0):
        raise ValueError(f"tol must be a non-negative scalar, got {tol!r}")
    return robot, T_target, T_world_base, q_near, jnp.asarray(tol, dtype)


def _analytic_core(robot, T_target, T_world_base, q_near, tol, verify=True, branch=None):
    """``(q (..., 8, 6), valid (..., 8), reach (..., 8, 3))``, or with a static ``branch``
    ``(q (..., 6), valid (...), reach (..., 3))``. ``verify`` adds the FK round trip to the
    validity test (without it: the geometric existence conditions, finite rigid input and the
    joint limits)."""
    T06 = _base_target(robot, T_target, T_world_base)
    good = _rigid(jax.lax.stop_gradient(T_target))
    if T_world_base is not None:
        good = good & _rigid(jax.lax.stop_gradient(T_world_base))
    if q_near is not None:
        batch = jnp.broadcast_shapes(T06.shape[:-2], q_near.shape[:-1])
        T06 = jnp.broadcast_to(T06, batch + (4, 4))
        good = good & jnp.all(jnp.isfinite(jax.lax.stop_gradient(q_near)), axis=-1)
    theta, ok, reach = _ur_solutions(robot, T06, branch)
    q = theta - robot.theta_offset
    one = branch is not None
    if q_near is None:
        near = 0.5 * (robot.q_min + robot.q_max)
    else:
        near = jnp.broadcast_to(q_near if one else q_near[..., None, :], q.shape)
    q = _wrap_into_limits(q, near, robot.q_min, robot.q_max)
    q = jnp.where(jnp.isfinite(q), q, 0.0)
    in_limits = jnp.all((q >= robot.q_min) & (q <= robot.q_max), axis=-1)
    valid = ok & in_limits & (good if one else good[..., None])
    if verify:
        T_fk = fk(robot, q)  # flange + tool; compare in the base frame
        T_tb = _mm(T06, robot.T_flange_tool)
        T_tb = T_tb if one else T_tb[..., None, :, :]
        pos_err = jnp.linalg.norm(T_fk[..., :3, 3] - T_tb[..., :3, 3], axis=-1)
        # ‖R_fk − R_target‖_F = 2·√2·|sin(angle/2)| ≈ √2·angle for small errors
        d2 = jnp.sum((T_fk[..., :3, :3] - T_tb[..., :3, :3]) ** 2, axis=(-2, -1))
        valid = valid & (pos_err <= tol) & (jnp.sqrt(d2 / 2) <= tol)
    return q, valid, reach


@_jit()
def _ik_analytic_jit(robot, T_target, T_world_base, q_near, tol):
    return _analytic_core(robot, T_target, T_world_base, q_near, tol)[:2]


@_jit(static_argnames=("branch", "verify"))
def _ik_branch_jit(robot, T_target, T_world_base, q_near, tol, branch, verify):
    return _analytic_core(robot, T_target, T_world_base, q_near, tol, verify, branch)


def branch_index(robot: Robot, q) -> jax.Array:
    """The closed-form branch (index into :data:`BRANCH_LABELS`) of configurations ``(..., 6)``.

    Returns ``(...,)`` int32, consistent with :func:`ik_analytic`'s ordering (away from the
    branch boundaries — shoulder, wrist and elbow singularities — where two branches meet and
    either index may come back); −1 for a non-finite configuration under ``jit``.

    Raises:
        ValueError: a non-UR robot, a shape other than ``(..., 6)``, a dtype other than
            float32/float64, or (concrete input) a non-finite angle.
    """
    _check_robot(robot)
    _require_ur(robot, "branch_index")
    q = _as_float(q, "q")
    q = _check_q_like(q, "q", q.dtype, N_JOINTS)
    robot = robot.astype(q.dtype) if robot.dtype != q.dtype else robot
    finite = jnp.all(jnp.isfinite(q), axis=-1)
    q = jnp.where(finite[..., None], q, 0.0)
    theta = q + robot.theta_offset
    T06 = fk(robot.replace(T_flange_tool=np.eye(4), dtype=robot.dtype), q)
    p05 = T06[..., :3, 3] - robot.d[5] * T06[..., :3, 2]
    psi = jnp.arctan2(p05[..., 1], p05[..., 0])
    shoulder_minus = _wrap(theta[..., 0] - psi - 0.5 * math.pi) < 0
    wrist_minus = jnp.sin(theta[..., 4]) < 0
    elbow_minus = jnp.sin(theta[..., 2]) < 0
    k = 4 * shoulder_minus + 2 * wrist_minus + elbow_minus
    return jnp.where(finite, k, -1).astype(jnp.int32)
