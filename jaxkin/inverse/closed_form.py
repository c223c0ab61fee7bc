"""The UR family's closed-form inverse kinematics: all 8 branches, one branch, branch labels."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin._fastmath import atan2
from jaxkin._soa import _UR_SIN_COS_ALPHA, _add, _apply_tool, _dh_frames_cs, _mul, _neg
from jaxkin.angles import wrap as _wrap
from jaxkin.angles import wrap_into_limits as _wrap_into_limits
from jaxkin.inverse._common import (
    _as_float,
    _broadcast_batches,
    _check_q_like,
    _check_robot,
    _check_target,
    _is_concrete,
    _jit,
    _not_rigid_any,
    _raise_if_not_rigid,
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


def _soa_dh(c, s, d, a, i):
    """DH transform ``i`` (0-based) of the UR family from ``cos θ, sin θ`` as a struct-of-arrays
    pair (rows of R, p); the family's structural ``(sin α, cos α)`` (:mod:`jaxkin._soa`) are
    Python numbers, so their zeros and ones fold at trace time."""
    sa, ca = _UR_SIN_COS_ALPHA[i]
    R = (
        (c, _neg(_mul(s, ca)), _mul(s, sa)),
        (s, _mul(c, ca), _neg(_mul(c, sa))),
        (0.0, sa, ca),
    )
    return R, (_mul(a, c), _mul(a, s), d)


def _soa_mul(A, B):
    (Ra, pa), (Rb, pb) = A, B
    R = tuple(
        tuple(_dot3([Ra[i][k] for k in range(3)], [Rb[k][j] for k in range(3)]) for j in range(3))
        for i in range(3)
    )
    p = tuple(_add(_dot3(Ra[i], pb), pa[i]) for i in range(3))
    return R, p


def _dot3(u, v):
    acc = 0.0
    for a, b in zip(u, v, strict=True):
        acc = _add(acc, _mul(a, b))
    return acc


def _soa_inv(A):
    R, p = A
    Rt = tuple(tuple(R[j][i] for j in range(3)) for i in range(3))
    return Rt, tuple(_neg(_dot3(Rt[i], p)) for i in range(3))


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
    sig_s, sig_w, sig_e = signs
    # θ1: the wrist centre p05 = p − d6·z6 lies at distance d4 from the shoulder's plane
    p05x, p05y = p[0] - d6 * R[0][2], p[1] - d6 * R[1][2]
    r = _norm2(p05x, p05y)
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
    A1 = _soa_dh(c1, s1, d1, 0.0, 0)
    y6_raw = -R[0][1] * s1 + R[1][1] * c1
    x6_raw = R[0][0] * s1 - R[1][0] * c1
    h6 = _norm2(x6_raw, y6_raw)
    s5 = sig_w * h6
    singular6 = h6 <= 1e2 * eps
    h6 = jnp.where(singular6, 1.0, h6)
    c6, s6 = _wrist_singular_theta6(robot, R, p, A1, singular6)
    c6 = jnp.where(singular6, c6, sig_w * x6_raw / h6)
    s6 = jnp.where(singular6, s6, sig_w * y6_raw / h6)
    # the planar 2R problem (joints 2, 3) for frame 1 → frame 4
    A56 = _soa_mul(_soa_dh(c5, s5, d5, 0.0, 4), _soa_dh(c6, s6, d6, 0.0, 5))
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
    h2 = _norm2(X2, Y2)
    h2 = jnp.where(h2 > 0, h2, 1.0)
    c2, s2 = X2 / h2, Y2 / h2
    # frame 4's x-axis in frame 3: frame 1's rotated by −(θ2 + θ3) about z (α2 = α3 = 0)
    c23, s23 = c2 * c3 - s2 * s3, s2 * c3 + c2 * s3
    x4x, x4y = T14[0][0][0], T14[0][1][0]
    C4, S4 = c23 * x4x + s23 * x4y, c23 * x4y - s23 * x4x
    # (cos θ_i, sin θ_i) up to a positive factor (θ_i = atan2 of the pair), and the unit pairs
    # (θ1, θ3, θ6 are unit by construction; θ4, θ5 only where the solution is exact)
    directions = ((c1, s1), (X2, Y2), (c3, s3), (C4, S4), (c5, s5), (c6, s6))
    unit = ((c1, s1), (c2, s2), (c3, s3), _unit(C4, S4), _unit(c5, s5), (c6, s6))
    ok = ok1 & ok5 & ok3 & (L2 > 0)
    return directions, unit, ok, (c_phi_raw, c5_raw, c3_raw)


@jax.custom_jvp
def _norm2(x, y):
    """``sqrt(x² + y²)`` without ``hypot``'s rescaling (a division per element): the closed
    form's pairs are lengths of an arm and unit-vector components, far from overflow. A zero
    (not NaN) derivative at the origin (an exact shoulder or wrist singularity)."""
    return jnp.sqrt(x * x + y * y)


@_norm2.defjvp
def _norm2_jvp(primals, tangents):
    (x, y), (dx, dy) = primals, tangents
    n = _norm2(x, y)
    pos = n > 0
    return n, jnp.where(pos, (x * dx + y * dy) / jnp.where(pos, n, 1.0), 0.0)


def _unit(c, s):
    """``(c, s) / hypot(c, s)``: the cosine and sine of ``atan2(s, c)`` ((1, 0) for (0, 0))."""
    h = jnp.sqrt(c * c + s * s)
    good = h > 0
    h = jnp.where(good, h, 1.0)
    return jnp.where(good, c / h, 1.0), jnp.where(good, s / h, 0.0)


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
    X = _add(_dot3(Ra[0], p05), pa[0])
    Y = _add(_dot3(Ra[1], p05), pa[1])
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
    z4 = tuple(_add(_mul(R1[i][0], ux), _mul(R1[i][1], uy)) for i in range(3))
    s6 = _neg(_dot3(z4, [R[i][0] for i in range(3)]))
    c6 = _neg(_dot3(z4, [R[i][1] for i in range(3)]))
    h = _norm2(c6, s6)
    good = singular6 & (h > 0)
    h = jnp.where(good, h, 1.0)
    return jnp.where(good, c6 / h, 1.0), jnp.where(good, s6 / h, 0.0)


def _entries(T):
    """The rotation rows and origin of ``(..., 4, 4)`` poses as struct-of-arrays entries."""
    return tuple(tuple(T[..., i, j] for j in range(3)) for i in range(3)), tuple(
        T[..., i, 3] for i in range(3)
    )


def _ur_solutions(robot: Robot, R, p, branch: int | None, near):
    """The closed form on the flange pose's entries ``R``, ``p`` (each of one batch shape
    ``(...)``), laid out for XLA: the batch flattened to ``M`` lanes, minor and contiguous, the
    branch axes ``(2, 2, 2)`` major (every branch), or ``(M,)`` (one static ``branch``).

    ``near``: six angles to wrap towards, each a Python-free scalar or an ``(...)`` array.
    Returns per joint (six-lists) the wrapped angles ``q_i`` and unit ``(cos θ_i, sin θ_i)``, the
    mask of the existence conditions (finite pose, within the joint limits), the reach
    arguments and ``to_out``, which turns a lane array into ``(..., 8)`` (or ``(...)``)."""
    batch = R[0][0].shape
    M = int(np.prod(batch, dtype=np.int64))
    if branch is None:
        sig = jnp.asarray([1.0, -1.0], R[0][0].dtype)
        signs = (sig[:, None, None, None], sig[None, :, None, None], sig[None, None, :, None])
        lanes = (2, 2, 2, M)

        def lane(x):
            return jnp.reshape(x, (1, 1, 1, M))

        def to_out(x):
            return jnp.broadcast_to(x, lanes).reshape(8, M).T.reshape(batch + (8,))
    else:
        signs = _BRANCH_SIGNS[branch]
        lanes = (M,)

        def lane(x):
            return jnp.reshape(x, (M,))

        def to_out(x):
            return jnp.broadcast_to(x, lanes).reshape(batch)

    R = tuple(tuple(lane(x) for x in row) for row in R)
    p = tuple(lane(x) for x in p)
    finite = functools.reduce(
        jnp.logical_and, [jnp.isfinite(x) for x in p + tuple(x for row in R for x in row)]
    )
    directions, unit, ok, reach = _closed_form(robot, R, p, signs)
    q, in_limits = [], True
    for i, (c, s) in enumerate(directions):
        near_i = near[i] if np.ndim(near[i]) == 0 else lane(near[i])
        lo, hi = robot.q_min[i], robot.q_max[i]
        qi = _wrap_into_limits(atan2(s, c) - robot.theta_offset[i], near_i, lo, hi)
        qi = jnp.where(jnp.isfinite(qi), qi, 0.0)
        in_limits = in_limits & (qi >= lo) & (qi <= hi)
        q.append(qi)
    cs = (
        [jnp.broadcast_to(c, lanes) for c, _ in unit],
        [jnp.broadcast_to(s, lanes) for _, s in unit],
    )
    return q, cs, ok & finite & in_limits, reach, (R, p), to_out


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
    q, valid, not_rigid = _ik_analytic_jit(robot, T_target, T_world_base, near, tol)
    _raise_if_not_rigid(T_target, not_rigid)
    return q, valid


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
    q, valid, reach, not_rigid = _ik_branch_jit(
        robot, T_target, T_world_base, near, tol, int(branch), bool(verify)
    )
    _raise_if_not_rigid(T_target, not_rigid)
    return (q, valid, reach) if return_reach else (q, valid)


def _prepare_analytic(robot, T_target, T_world_base, q_near, tol, what):
    _check_robot(robot)
    _require_ur(robot, what)
    T_target = _check_target(T_target, rigid=False)  # checked in the solve, raised after it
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
    tol = np.asarray(tol, dtype) if _is_concrete(tol) else jnp.asarray(tol, dtype)
    return robot, T_target, T_world_base, q_near, tol


def _analytic_core(robot, T_target, T_world_base, q_near, tol, verify=True, branch=None):
    """``(q (..., 8, 6), valid (..., 8), reach (..., 8, 3))``, or with a static ``branch``
    ``(q (..., 6), valid (...), reach (..., 3))``. ``verify`` adds the FK round trip to the
    validity test (without it: the geometric existence conditions, finite rigid input and the
    joint limits). Struct-of-arrays throughout: the base-frame flange pose, the closed form and
    the round trip are entries of the batch shape, stacked once at the end."""
    # flange pose in the base frame: T_world_base⁻¹ · T_target · T_flange_tool⁻¹
    T06 = _entries(T_target)
    if T_world_base is not None:
        T06 = _soa_mul(_soa_inv(_entries(T_world_base)), T06)
    T06 = _soa_mul(T06, _soa_inv(_entries(robot.T_flange_tool)))
    good = _rigid(jax.lax.stop_gradient(T_target))
    if T_world_base is not None:
        good = good & _rigid(jax.lax.stop_gradient(T_world_base))
    if q_near is None:
        mid = 0.5 * (robot.q_min + robot.q_max)
        near = [mid[i] for i in range(N_JOINTS)]
        batch = jnp.broadcast_shapes(T06[1][0].shape, good.shape)
    else:
        good = good & jnp.all(jnp.isfinite(jax.lax.stop_gradient(q_near)), axis=-1)
        batch = jnp.broadcast_shapes(T06[1][0].shape, good.shape)
        near = [jnp.broadcast_to(q_near[..., i], batch) for i in range(N_JOINTS)]
    T06 = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, batch), T06)
    q, cs, valid, reach, (R, p), to_out = _ur_solutions(robot, *T06, branch, near)
    valid = valid & _lane_like(jnp.broadcast_to(good, batch), R[0][0])
    if verify:  # the FK round trip (flange + tool, base frame) from the solution's cos/sin pairs
        tool = _apply_tool(robot, _dh_frames_cs(robot, *cs, None)[-1])
        Rt, pt = _soa_mul((R, p), _entries(robot.T_flange_tool))
        pos2 = sum((tool[3][r] - pt[r]) ** 2 for r in range(3))
        # ‖R_fk − R_target‖_F = 2·√2·|sin(angle/2)| ≈ √2·angle for small errors
        d2 = sum((tool[k][r] - Rt[r][k]) ** 2 for k in range(3) for r in range(3))
        valid = valid & (jnp.sqrt(pos2) <= tol) & (jnp.sqrt(d2 / 2) <= tol)
    q = jnp.stack([to_out(x) for x in q], axis=-1)
    reach = jnp.stack([to_out(x) for x in reach], axis=-1)
    return q, to_out(valid), reach


def _lane_like(x, like):
    """An ``(...)`` batch array in the lane layout of ``like`` (see :func:`_ur_solutions`)."""
    return jnp.reshape(x, (1,) * (like.ndim - 1) + (-1,))


def _not_rigid(T_target):
    return _not_rigid_any(T_target, _rigid(jax.lax.stop_gradient(T_target)))


@_jit()
def _ik_analytic_jit(robot, T_target, T_world_base, q_near, tol):
    q, valid, _ = _analytic_core(robot, T_target, T_world_base, q_near, tol)
    return q, valid, _not_rigid(T_target)


@_jit(static_argnames=("branch", "verify"))
def _ik_branch_jit(robot, T_target, T_world_base, q_near, tol, branch, verify):
    out = _analytic_core(robot, T_target, T_world_base, q_near, tol, verify, branch)
    return (*out, _not_rigid(T_target))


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
