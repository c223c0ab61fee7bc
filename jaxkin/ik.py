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

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import lie
from jaxkin.kinematics import fk, fk_and_jacobian
from jaxkin.robot import N_JOINTS, Robot, validate_robot

_TWO_PI = 2.0 * math.pi
# XLA:CPU compile options for the solver's jits: LLVM's expensive passes cost seconds of compile
# time on these large fused elementwise graphs and buy no measurable run time here
_COMPILER_OPTIONS = {"xla_llvm_disable_expensive_passes": True}


def _jit(static_argnames=()):
    """``jax.jit`` with :data:`_COMPILER_OPTIONS` when called at top level; inside another
    trace (a user's ``jit``/``grad``/``vmap``), where compiler options are not allowed, the
    plain ``jax.jit``."""

    def wrap(fun):
        plain = jax.jit(fun, static_argnames=static_argnames)
        fast = jax.jit(fun, static_argnames=static_argnames, compiler_options=_COMPILER_OPTIONS)

        @functools.wraps(fun)
        def call(*args, **kwargs):
            leaves = jax.tree_util.tree_leaves((args, kwargs))
            traced = any(isinstance(x, jax.core.Tracer) for x in leaves)
            return (plain if traced else fast)(*args, **kwargs)

        return call

    return wrap


# ---------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------


def _mm(A: jax.Array, B: jax.Array) -> jax.Array:
    """Batched matrix product written elementwise (fuses into one loop under XLA on CPU)."""
    return jnp.sum(A[..., :, :, None] * B[..., None, :, :], axis=-2)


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


def _check_robot(robot) -> None:
    """Cheap per-call check: a :class:`Robot` with the expected field shapes. Its values were
    validated when it was built (:func:`jaxkin.robot.make_robot`, ``Robot.replace``); a Robot
    assembled by hand with ``Robot(...)`` is validated in full."""
    if not isinstance(robot, Robot):
        raise ValueError(f"expected a jaxkin Robot, got {type(robot).__name__}")
    if id(robot) not in _VALIDATED:
        validate_robot(robot)
        if all(not isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(robot)):
            _VALIDATED[id(robot)] = robot  # keeps it alive, so the id cannot be reused
            if len(_VALIDATED) > 64:
                _VALIDATED.pop(next(iter(_VALIDATED)))


_VALIDATED: dict[int, Robot] = {}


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
    _check_robot(robot)
    _require_ur(robot, "ik_analytic")
    T_target = _check_target(T_target)
    dtype = T_target.dtype
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    if T_world_base is not None:
        T_world_base = _check_target(T_world_base, "T_world_base").astype(dtype)
    tol = float(jnp.finfo(dtype).eps) ** 0.5 if tol is None else tol

    near = None if q_near is None else jnp.asarray(q_near, dtype)
    return _ik_analytic_jit(robot, T_target, T_world_base, near, jnp.asarray(tol, dtype))


def _analytic_core(robot, T_target, T_world_base, q_near, tol, verify: bool = True):
    """``(q (..., 8, 6), valid (..., 8))``. ``verify`` adds the FK round trip to the validity
    test (without it: the geometric existence conditions and the joint limits only)."""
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
    valid = ok & in_limits
    if verify:
        T_fk = fk(robot, q)  # flange + tool; compare in the base frame
        T_tb = _mm(T06, robot.T_flange_tool)[..., None, :, :]
        pos_err = jnp.linalg.norm(T_fk[..., :3, 3] - T_tb[..., :3, 3], axis=-1)
        # ‖R_fk − R_target‖_F = 2·√2·|sin(angle/2)| ≈ √2·angle for small errors
        d2 = jnp.sum((T_fk[..., :3, :3] - T_tb[..., :3, :3]) ** 2, axis=(-2, -1))
        valid = valid & (pos_err <= tol) & (jnp.sqrt(d2 / 2) <= tol)
    return q, valid


@_jit()
def _ik_analytic_jit(robot, T_target, T_world_base, q_near, tol):
    return _analytic_core(robot, T_target, T_world_base, q_near, tol)


def branch_index(robot: Robot, q) -> jax.Array:
    """The closed-form branch (index into :data:`BRANCH_LABELS`) of configurations ``(..., 6)``.

    Returns ``(...,)`` int32, consistent with :func:`ik_analytic`'s ordering (away from the
    branch boundaries — shoulder, wrist and elbow singularities — where two branches meet).
    """
    _check_robot(robot)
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


# ---------------------------------------------------------------------------------------
# Levenberg–Marquardt
# ---------------------------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class IKConfig:
    """Settings of :func:`ik` — a pytree: ``max_iters`` is static (changing it recompiles), every
    other field is a traced leaf (changing it does not).

    Attributes:
        max_iters: iteration cap (static).
        pos_tol: position tolerance [m]; converged means ``pos_err ≤ pos_tol``.
        rot_tol: rotation tolerance [rad] (pose mode: rotation angle of the error; axis mode:
            angle between the tool z-axis and the target's).
        step_tol: axis mode only: the free spin is converged when the last step is below this
            [rad] (the configuration is then stationary on the constraint manifold).
        lambda_init: initial damping, relative to ``max diag(JᵀJ)`` (Nielsen's τ).
        lambda_max: damping beyond which an element is declared stalled (stops, not converged).
        axis_switch: axis mode: residual norm below which the solver takes the constrained
            Gauss–Newton (SQP) steps that pick the spin; above it, plain LM on the 5 constraints.

    Tolerances below ``64·eps`` of the working dtype are raised to it (1.4e-14 in float64,
    7.6e-6 in float32), so a float64 default can be used unchanged in float32.
    """

    max_iters: int = dataclasses.field(default=50, metadata=dict(static=True))
    pos_tol: float = 1e-10
    rot_tol: float = 1e-10
    step_tol: float = 1e-11
    lambda_init: float = 1e-3
    lambda_max: float = 1e12
    axis_switch: float = 1e-3


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class IKResult:
    """Output of :func:`ik` (a pytree).

    Attributes:
        q: ``(..., 6)`` joint angles [rad], always finite and inside the joint limits.
        converged: ``(...,)`` bool — the tolerances of :class:`IKConfig` are met.
        pos_err: ``(...,)`` tool position error [m] (``inf`` for a NaN target).
        rot_err: ``(...,)`` rotation error [rad] (axis mode: angle between the tool axes).
        iterations: ``(...,)`` int32 LM iterations of the selected seed.
    """

    q: jax.Array
    converged: jax.Array
    pos_err: jax.Array
    rot_err: jax.Array
    iterations: jax.Array


def _eval(mode: str, robot: Robot, q, T_t, q_ref, spin_w):
    """Residual ``r (N, 6)``, its Jacobian ``Jr (N, 6, 6)``, errors, and (axis mode) the
    secondary residual ``s (N, 8)`` with Jacobian ``Js (N, 8, 6)``; targets in the base frame."""
    T, J = fk_and_jacobian(robot, q)
    p, R = T[..., :3, 3], T[..., :3, :3]
    p_t, R_t = T_t[..., :3, 3], T_t[..., :3, :3]
    Jv, Jw = J[..., :3, :], J[..., 3:, :]
    dp = p - p_t
    pos_err = jnp.linalg.norm(dp, axis=-1)
    if mode == "pose":
        w = lie.so3_log(R @ jnp.swapaxes(R_t, -1, -2))
        r = jnp.concatenate([dp, w], axis=-1)
        return r, J, pos_err, jnp.linalg.norm(w, axis=-1), None, None
    x_c, z_c = R[..., :, 0], R[..., :, 2]
    x_t, y_t, z_t = R_t[..., :, 0], R_t[..., :, 1], R_t[..., :, 2]
    dot = lambda a, b: jnp.sum(a * b, axis=-1)  # noqa: E731
    rows = lambda v: jnp.einsum("...i,...ij->...j", v, Jw)  # noqa: E731  (vᵀ J_ω)
    r_axis = jnp.stack([dot(x_t, z_c), dot(y_t, z_c), dot(z_t, z_c) - 1.0], axis=-1)
    J_axis = jnp.stack(
        [rows(jnp.cross(z_c, x_t)), rows(jnp.cross(z_c, y_t)), rows(jnp.cross(z_c, z_t))], -2
    )
    r = jnp.concatenate([dp, r_axis], axis=-1)
    Jr = jnp.concatenate([Jv, J_axis], axis=-2)
    rot_err = jnp.arctan2(jnp.linalg.norm(jnp.cross(z_c, z_t), axis=-1), dot(z_c, z_t))
    sw = jnp.sqrt(spin_w)
    s = jnp.concatenate(
        [q - q_ref, sw * jnp.stack([dot(x_t, x_c) - 1.0, dot(y_t, x_c)], axis=-1)], axis=-1
    )
    eye = jnp.broadcast_to(jnp.eye(N_JOINTS, dtype=q.dtype), Jr.shape)
    Js = jnp.concatenate(
        [eye, sw * jnp.stack([rows(jnp.cross(x_c, x_t)), rows(jnp.cross(x_c, y_t))], -2)], -2
    )
    return r, Jr, pos_err, rot_err, s, Js


def _sqp_step(r, Jr, s, Js, eps):
    """Constrained Gauss–Newton step: ``min ½|s + Js·δ|²`` s.t. ``c + Jc·δ = 0`` (c = r[:5])."""
    c, Jc = r[..., :5], Jr[..., :5, :]
    H = jnp.swapaxes(Js, -1, -2) @ Js
    g = jnp.einsum("...ki,...k->...i", Js, s)
    top = jnp.concatenate([H, jnp.swapaxes(Jc, -1, -2)], axis=-1)
    bottom = jnp.concatenate(
        [Jc, -eps * jnp.broadcast_to(jnp.eye(5, dtype=r.dtype), c.shape + (5,))], -1
    )
    K = jnp.concatenate([top, bottom], axis=-2)
    sol = jnp.linalg.solve(K, jnp.concatenate([-g, -c], axis=-1)[..., None])[..., 0]
    return sol[..., :N_JOINTS]


def _solve_lm(
    mode: str, robot: Robot, T_t, q0, q_ref, spin_w, config: IKConfig, bad, group: int = 1
):
    """Batched LM over ``N`` elements: ``T_t (N, 4, 4)`` base-frame targets, ``q0 (N, 6)``
    (inside the limits), ``bad (N,)`` elements that must not converge. Consecutive runs of
    ``group`` elements are the seeds of one target: all stop once any of them has converged.

    One FK + Jacobian evaluation per iteration (the candidate of the previous iteration is
    evaluated at the top of the loop body, so the graph holds it once). Returns
    ``(q, converged, pos_err, rot_err, iterations)``, each with leading ``N``."""
    dtype = q0.dtype
    floor = 64.0 * float(jnp.finfo(dtype).eps)
    pos_tol = jnp.maximum(jnp.asarray(config.pos_tol, dtype), floor)
    rot_tol = jnp.maximum(jnp.asarray(config.rot_tol, dtype), floor)
    step_tol = jnp.maximum(jnp.asarray(config.step_tol, dtype), floor)
    lam_max = jnp.asarray(config.lambda_max, dtype)
    switch = jnp.asarray(config.axis_switch, dtype)
    kkt_eps = 16.0 * float(jnp.finfo(dtype).eps)
    q_min, q_max = robot.q_min, robot.q_max
    eye = jnp.eye(N_JOINTS, dtype=dtype)
    axis = mode == "axis"
    n = q0.shape[0]

    def evaluate(q):
        r, Jr, pe, re, s, Js = _eval(mode, robot, q, T_t, q_ref, spin_w)
        pt = dict(q=q, r=r, Jr=Jr, pe=pe, re=re, F=0.5 * jnp.sum(r * r, -1))
        if axis:
            pt.update(s=s, Js=Js)
        return pt

    def rows_where(mask, a, b):
        return jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), a, b)

    cur0 = jax.eval_shape(evaluate, q0)
    cur0 = jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), cur0)
    cur0["F"] = jnp.full(n, jnp.inf, dtype)
    zeros = jnp.zeros(n, dtype)
    state = dict(
        cur=cur0,
        cand=q0,
        step=jnp.zeros_like(q0),
        pred=zeros,
        sqp=jnp.zeros(n, bool),
        first=jnp.ones(n, bool),
        lam=zeros,
        nu=jnp.full(n, 2.0, dtype),
        alpha=jnp.ones(n, dtype),
        conv=jnp.zeros(n, bool),
        done=jnp.zeros(n, bool),
        iters=jnp.full(n, -1, jnp.int32),
        it=jnp.zeros((), jnp.int32),
    )

    def cond(st):
        return (st["it"] <= config.max_iters) & ~jnp.all(st["done"])

    def body(st):
        cur, first = st["cur"], st["first"]
        new = evaluate(st["cand"])
        finite = jnp.isfinite(new["F"])
        pred = st["pred"]
        rho = (cur["F"] - new["F"]) / jnp.where(pred > 0, pred, 1.0)
        acc_lm = (rho > 0) & (pred > 0) & finite
        acc_sqp = finite & (jnp.sqrt(2.0 * new["F"]) <= switch)
        sqp = st["sqp"]
        accept = first | jnp.where(sqp, acc_sqp, acc_lm)
        # Nielsen's damping update (LM steps); step halving for rejected SQP steps
        shrink = jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
        lam, nu = st["lam"], st["nu"]
        lam = jnp.where(sqp, lam, jnp.where(accept, lam * shrink, lam * nu))
        nu = jnp.where(sqp | accept, 2.0, 2.0 * nu)
        alpha = st["alpha"]
        alpha = jnp.where(sqp, jnp.where(accept, jnp.minimum(1.0, 2.0 * alpha), 0.5 * alpha), 1.0)
        pt = jax.tree_util.tree_map(lambda a, b: rows_where(accept, a, b), new, cur)
        Jr, r = pt["Jr"], pt["r"]
        Jt = jnp.swapaxes(Jr, -1, -2)
        g = jnp.einsum("...ij,...j->...i", Jt, r)
        H = Jt @ Jr
        lam = jnp.where(
            first, config.lambda_init * jnp.max(jnp.diagonal(H, axis1=-2, axis2=-1), -1), lam
        )
        met = (pt["pe"] <= pos_tol) & (pt["re"] <= rot_tol)
        if axis:
            small = jnp.max(jnp.abs(st["step"]), axis=-1) <= step_tol
            conv = met & accept & sqp & small
        else:
            conv = met
        conv = conv & ~bad
        stalled = (lam > lam_max) | (alpha < 1e-6) | bad
        if group > 1:  # a target is finished as soon as one of its seeds has converged
            any_conv = jnp.any(conv.reshape(-1, group), axis=-1, keepdims=True)
            stalled = stalled | jnp.broadcast_to(any_conv, (n // group, group)).reshape(n)
        # the next candidate
        d = -jnp.linalg.solve(H + lam[:, None, None] * eye, g[..., None])[..., 0]
        if axis:
            d_sqp = alpha[:, None] * _sqp_step(r, Jr, pt["s"], pt["Js"], kkt_eps)
            sqp_next = jnp.sqrt(2.0 * pt["F"]) <= switch
            d = jnp.where(sqp_next[:, None], d_sqp, d)
        else:
            sqp_next = jnp.zeros_like(first)
        d = jnp.where(jnp.isfinite(d), d, 0.0)
        cand = jnp.clip(pt["q"] + d, q_min, q_max)
        dc = cand - pt["q"]
        Jd = jnp.einsum("...ij,...j->...i", Jr, dc)
        pred_next = -jnp.sum(dc * g, -1) - 0.5 * jnp.sum(Jd * Jd, -1)
        upd = dict(
            cur=pt,
            cand=cand,
            step=dc,
            pred=pred_next,
            sqp=sqp_next,
            first=jnp.zeros_like(first),
            lam=lam,
            nu=nu,
            alpha=alpha,
            conv=conv,
            done=conv | stalled,
        )
        active = ~st["done"]
        out = jax.tree_util.tree_map(
            lambda a, b: rows_where(active, a, b), upd, {k: st[k] for k in upd}
        )
        out["iters"] = st["iters"] + active.astype(jnp.int32)
        out["it"] = st["it"] + 1
        return out

    st = jax.lax.while_loop(cond, body, state)
    pt = st["cur"]
    return pt["q"], st["conv"], pt["pe"], pt["re"], jnp.maximum(st["iters"], 0)


# ---------------------------------------------------------------------------------------
# implicit differentiation of the solution
# ---------------------------------------------------------------------------------------


def _fk_single(robot: Robot, q, T_wb):
    """Tool pose of one configuration ``(6,)`` as a chain of 4×4 products: a small graph (fast
    to compile under nested ``jacfwd``/``grad``), used only in the implicit-gradient rule."""
    theta = q + robot.theta_offset
    c, s = jnp.cos(theta), jnp.sin(theta)
    ca, sa = jnp.cos(robot.alpha), jnp.sin(robot.alpha)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    A = jnp.stack(
        [
            jnp.stack([c, -s * ca, s * sa, robot.a * c], -1),
            jnp.stack([s, c * ca, -c * sa, robot.a * s], -1),
            jnp.stack([zero, sa + zero, ca + zero, robot.d + zero], -1),
            jnp.stack([zero, zero, zero, one], -1),
        ],
        -2,
    )  # (6, 4, 4)
    T = T_wb
    for i in range(N_JOINTS):
        T = T @ A[i]
    return T @ robot.T_flange_tool


def _constraints_single(mode, q, robot, T_t, T_wb, q_ref, spin_w):
    """Per element: pose mode → the 6 residuals; axis mode → (the 5 constraints, the secondary
    residual s). World frame, full chain (base, DH, tool), so every parameter is differentiable."""
    T = _fk_single(robot, q, T_wb)
    p, R = T[:3, 3], T[:3, :3]
    dp = p - T_t[:3, 3]
    R_t = T_t[:3, :3]
    if mode == "pose":
        return jnp.concatenate([dp, lie.so3_log(R @ R_t.T)])
    c = jnp.concatenate([dp, jnp.stack([R_t[:, 0] @ R[:, 2], R_t[:, 1] @ R[:, 2]])])
    sw = jnp.sqrt(spin_w)
    s = jnp.concatenate(
        [q - q_ref, sw * jnp.stack([R_t[:, 0] @ R[:, 0] - 1.0, R_t[:, 1] @ R[:, 0]])]
    )
    return c, s


def _optimality_single(mode, x, robot, T_t, T_wb, q_ref, spin_w):
    """The root function F(x, θ) = 0 the solution satisfies. Pose: ``x = q``, F = residual.
    Axis: ``x = (q, μ)``, F = KKT conditions of ``min ½|s(q)|²`` s.t. ``c(q) = 0``."""
    if mode == "pose":
        return _constraints_single(mode, x, robot, T_t, T_wb, q_ref, spin_w)
    q, mu = x[:N_JOINTS], x[N_JOINTS:]

    def lagrangian(q):
        c, s = _constraints_single(mode, q, robot, T_t, T_wb, q_ref, spin_w)
        return 0.5 * jnp.sum(s * s) + jnp.sum(mu * c)

    c, _ = _constraints_single(mode, q, robot, T_t, T_wb, q_ref, spin_w)
    return jnp.concatenate([jax.grad(lagrangian)(q), c])


def _multipliers_single(mode, q, robot, T_t, T_wb, q_ref, spin_w):
    """Axis mode: least-squares Lagrange multipliers μ (5,) at a solution q."""

    def c_of(q):
        return _constraints_single(mode, q, robot, T_t, T_wb, q_ref, spin_w)[0]

    def half_s2(q):
        s = _constraints_single(mode, q, robot, T_t, T_wb, q_ref, spin_w)[1]
        return 0.5 * jnp.sum(s * s)

    Jc = jax.jacfwd(c_of)(q)
    g = jax.grad(half_s2)(q)
    return -jnp.linalg.solve(Jc @ Jc.T, Jc @ g)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _implicit_identity(mode, q_star, conv, robot, T_t, T_wb, q_ref, spin_w):
    del mode, conv, robot, T_t, T_wb, q_ref, spin_w
    return q_star


@_implicit_identity.defjvp
def _implicit_jvp(mode, primals, tangents):
    """Implicit function theorem: ``q̇ = −[∂F/∂x]⁻¹ · ∂F/∂θ · θ̇`` at the solution, per element;
    zero for elements that did not converge (their A and b are sanitised so no NaN can leak
    into shared parameters)."""
    q_star, conv, robot, T_t, T_wb, q_ref, spin_w = primals
    _, _, robot_d, T_t_d, T_wb_d, q_ref_d, spin_w_d = tangents
    dtype = q_star.dtype
    eye4 = jnp.eye(4, dtype=dtype)
    T_wb_safe = jnp.where(conv[:, None, None], T_wb, eye4)
    T_here = jax.lax.stop_gradient(fk(robot, q_star, T_wb_safe))
    T_t_safe = jnp.where(conv[:, None, None], T_t, T_here)
    q_ref_safe = jnp.where(conv[:, None], q_ref, q_star)
    if mode == "axis":
        mu = jax.vmap(_multipliers_single, (None, 0, None, 0, 0, 0, None))(
            mode, q_star, robot, T_t_safe, T_wb_safe, q_ref_safe, spin_w
        )
        x_star = jnp.concatenate([q_star, mu], axis=-1)
    else:
        x_star = q_star

    def F(x, robot, T_t, T_wb, q_ref, spin_w):
        return _optimality_single(mode, x, robot, T_t, T_wb, q_ref, spin_w)

    A = jax.vmap(jax.jacfwd(F), (0, None, 0, 0, 0, None))(
        x_star, robot, T_t_safe, T_wb_safe, q_ref_safe, spin_w
    )
    A = jnp.where(conv[:, None, None], A, jnp.eye(A.shape[-1], dtype=dtype))

    def F_params(robot, T_t, T_wb, q_ref, spin_w):
        return jax.vmap(F, (0, None, 0, 0, 0, None))(x_star, robot, T_t, T_wb, q_ref, spin_w)

    T_t_d = jnp.where(conv[:, None, None], T_t_d, 0.0)
    _, b = jax.jvp(
        F_params,
        (robot, T_t_safe, T_wb_safe, q_ref_safe, spin_w),
        (robot_d, T_t_d, T_wb_d, q_ref_d, spin_w_d),
    )
    b = jnp.where(conv[:, None], b, 0.0)
    x_dot = -jnp.linalg.solve(A, b[..., None])[..., 0]
    return q_star, jnp.where(conv[:, None], x_dot[..., :N_JOINTS], 0.0)


# ---------------------------------------------------------------------------------------
# the public solver
# ---------------------------------------------------------------------------------------

_MODES = ("pose", "axis")


def ik(
    robot: Robot,
    T_target,
    q0=None,
    *,
    T_world_base=None,
    config: IKConfig = IKConfig(),  # noqa: B008  (a frozen pytree: safe as a default)
    mode: str = "pose",
    q_ref=None,
    spin_weight=0.0,
    seeds: bool | None = None,
) -> IKResult:
    """Batched inverse kinematics by Levenberg–Marquardt, with exact implicit gradients.

    **Modes.** ``"pose"``: the tool pose equals ``T_target`` (6 constraints; residual
    ``[p − p_t, log(R·R_tᵀ)]``). ``"axis"``: the tool position and the tool z-axis equal the
    target's (``T_target[..., :3, 2]``), 5 constraints; the spin about the tool axis is free and
    chosen as the configuration on that 5-constraint manifold that is (locally) closest to
    ``q_ref``, optionally pulled towards the target's own spin: the solution minimises
    ``½|q − q_ref|² + spin_weight·(1 − cos σ)`` (σ: angle between the tool x-axis and
    ``T_target[..., :3, 0]`` about the axis) subject to the 5 constraints. ``rot_err`` is then
    the angle between the tool axis and the target axis.

    **Algorithm.** Levenberg–Marquardt with Nielsen's damping update (gain ratio ρ of actual
    to predicted reduction; λ ← λ·max(1/3, 1 − (2ρ − 1)³) on success, λ ← λ·ν, ν ← 2ν on
    failure). Nielsen's rule was chosen over Marquardt's diagonal scaling because the unknowns
    are all joint angles in radians (one scale, so plain ``λ·I`` damping is already
    well-posed), and its continuous update avoids the ×10/÷10 oscillation near convergence, so
    the final iterations are undamped Gauss–Newton steps with quadratic convergence down to
    1e-10 and below. Hard joint limits: every candidate is projected into
    ``[q_min, q_max]`` before it is evaluated, and the gain ratio uses the projected step, so
    no returned configuration is ever outside the limits. Axis mode: LM on the constraints
    until the residual is below ``config.axis_switch``, then constrained Gauss–Newton (SQP)
    steps that also minimise the spin objective (halved when they leave that neighbourhood).
    One ``lax.while_loop`` runs the whole batch; each element stops changing once converged
    (or stalled, ``λ > lambda_max``), and the loop ends when all are done or at ``max_iters``.

    **Seeds.** ``q0`` is ``(..., 6)`` (one seed per target, broadcast against the targets) or
    ``(..., S, 6)`` with ``S`` seeds per target. Rule: with ``seeds=None`` the last batch axis
    of ``q0`` is a seed axis exactly when ``q0.ndim == T_target.ndim`` (i.e. ``q0`` has one more
    batch axis than ``T_target``); pass ``seeds=True/False`` to override. ``q0=None`` (UR
    family only) seeds every target with its closed-form solution (:func:`ik_analytic`) closest
    to ``q_ref`` (valid ones first), which LM then polishes — one seed instead of eight.
    The best seed per target is the converged one closest to ``q_ref`` (default: the middle of
    the joint limits), else the one with the smallest residual. NaN seeds or targets give
    ``converged = False`` and a finite ``q``.

    **Gradients.** ``result.q`` is differentiable (``jax.grad``, ``jax.jvp``, ``jax.jacrev``)
    with respect to ``T_target``, ``T_world_base``, every leaf of ``robot`` (DH lengths, tool),
    ``q_ref`` and ``spin_weight`` by the implicit function theorem on the optimality conditions
    (pose: the residual; axis: the KKT system), never by unrolling the iterations. Elements that
    did not converge get zero gradient; the gradient with respect to ``q0`` is zero in pose mode.

    Args:
        robot: the arm.
        T_target: ``(..., 4, 4)`` target tool poses in the world.
        q0: seeds, see above.
        T_world_base: optional ``(4, 4)`` / ``(..., 4, 4)`` base pose in the world.
        config: :class:`IKConfig`.
        mode: ``"pose"`` or ``"axis"`` (static).
        q_ref: optional ``(..., 6)`` reference configuration (seed tie-break; axis-mode pull;
            default in axis mode: each seed itself).
        spin_weight: axis mode: weight of the pull towards the target's spin [1/rad²].
        seeds: whether ``q0`` carries a seed axis (``None``: the rule above).
    Returns:
        :class:`IKResult` with batch shape ``broadcast(T_target.shape[:-2], q0 batch)``.
    Raises:
        ValueError: bad shapes or dtypes, an unknown mode, a concrete ``T_target`` whose
            rotation block is not a rotation, or ``q0=None`` for a non-UR robot.
    """
    _check_robot(robot)
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
    if not isinstance(config, IKConfig):
        raise ValueError(f"config must be an IKConfig, got {type(config).__name__}")
    T_target = _check_target(T_target)
    if T_world_base is not None:
        T_world_base = _check_target(T_world_base, "T_world_base")
    if q0 is None:
        _require_ur(robot, "ik with q0=None (closed-form seeds)")
        dtype = T_target.dtype
    else:
        q0 = jnp.asarray(q0)
        if not jnp.issubdtype(q0.dtype, jnp.floating):
            q0 = q0.astype(T_target.dtype)
        if q0.ndim < 1 or q0.shape[-1] != N_JOINTS:
            raise ValueError(f"q0 must have shape (..., {N_JOINTS}), got {tuple(q0.shape)}")
        dtype = jnp.result_type(T_target.dtype, q0.dtype)
        q0 = q0.astype(dtype)
        if seeds is None:
            seeds = q0.ndim == T_target.ndim
        if seeds and q0.ndim < 2:
            raise ValueError(f"q0 with a seed axis must have shape (..., S, 6), got {q0.shape}")
    if q_ref is not None:
        q_ref = jnp.asarray(q_ref, dtype)
        if q_ref.ndim < 1 or q_ref.shape[-1] != N_JOINTS:
            raise ValueError(f"q_ref must have shape (..., {N_JOINTS}), got {q_ref.shape}")
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    T_target = T_target.astype(dtype)
    if T_world_base is not None:
        T_world_base = T_world_base.astype(dtype)
    spin_weight = jnp.asarray(spin_weight, dtype)
    return _ik_jit(robot, T_target, q0, T_world_base, config, q_ref, spin_weight, mode, bool(seeds))


def _best_analytic(robot, T_target, T_world_base, q_ref):
    """The closed-form solution closest to ``q_ref`` (default: the middle of the limits) among
    those that exist (no FK round trip here: LM verifies); any branch if none exists."""
    q_all, valid = _analytic_core(robot, T_target, T_world_base, q_ref, 0.0, verify=False)
    ref = 0.5 * (robot.q_min + robot.q_max) if q_ref is None else q_ref[..., None, :]
    dist = jnp.sum((q_all - ref) ** 2, axis=-1)
    score = jnp.where(valid, dist, 1e20 + dist)
    k = jnp.argmin(score, axis=-1)
    return jnp.take_along_axis(q_all, k[..., None, None], axis=-2)[..., 0, :]


@_jit(static_argnames=("mode", "seeds"))
def _ik_jit(robot, T_target, q0, T_world_base, config, q_ref, spin_weight, mode, seeds):
    dtype = T_target.dtype
    if q0 is None:
        q0 = _best_analytic(robot, T_target, T_world_base, q_ref)
        seeds = False
    if not seeds:
        q0 = q0[..., None, :]
    n_seeds = q0.shape[-2]
    shapes = [T_target.shape[:-2], q0.shape[:-2]]
    if T_world_base is not None:
        shapes.append(T_world_base.shape[:-2])
    if q_ref is not None:
        shapes.append(q_ref.shape[:-1])
    batch = jnp.broadcast_shapes(*shapes)
    B = math.prod(batch)
    T_w = jnp.broadcast_to(T_target, batch + (4, 4)).reshape(B, 4, 4)
    T_wb = jnp.eye(4, dtype=dtype) if T_world_base is None else T_world_base
    T_wb = jnp.broadcast_to(T_wb, batch + (4, 4)).reshape(B, 4, 4)
    q0 = jnp.broadcast_to(q0, batch + (n_seeds, N_JOINTS)).reshape(B, n_seeds, N_JOINTS)
    mid = 0.5 * (robot.q_min + robot.q_max)
    if q_ref is None:
        ref_pick = jnp.broadcast_to(mid, (B, N_JOINTS))
        ref_elem = q0
    else:
        ref_pick = jnp.broadcast_to(q_ref, batch + (N_JOINTS,)).reshape(B, N_JOINTS)
        ref_elem = jnp.broadcast_to(ref_pick[:, None, :], q0.shape)

    # the numeric solve: no gradient flows through it (the implicit rule provides it)
    sg = jax.lax.stop_gradient
    robot_s, T_w_s, T_wb_s, q0_s = sg(robot), sg(T_w), sg(T_wb), sg(q0)
    bad_target = ~(
        jnp.all(jnp.isfinite(T_w_s), axis=(-2, -1)) & jnp.all(jnp.isfinite(T_wb_s), axis=(-2, -1))
    )
    bad_seed = ~jnp.all(jnp.isfinite(q0_s), axis=-1)
    T_bt = _mm(
        lie.pose_inverse(jnp.where(bad_target[:, None, None], jnp.eye(4, dtype=dtype), T_wb_s)),
        T_w_s,
    )
    T_bt = jnp.where(bad_target[:, None, None], jnp.eye(4, dtype=dtype), T_bt)
    q_start = jnp.clip(jnp.where(jnp.isfinite(q0_s), q0_s, mid), robot_s.q_min, robot_s.q_max)
    ref_elem_s = jnp.where(jnp.isfinite(sg(ref_elem)), sg(ref_elem), q_start)
    N = B * n_seeds
    q, conv, pe, re, iters = _solve_lm(
        mode,
        robot_s,
        jnp.repeat(T_bt, n_seeds, axis=0),
        q_start.reshape(N, N_JOINTS),
        ref_elem_s.reshape(N, N_JOINTS),
        sg(spin_weight),
        config,
        (jnp.repeat(bad_target, n_seeds) | bad_seed.reshape(N)),
        n_seeds,
    )
    q = q.reshape(B, n_seeds, N_JOINTS)
    conv = conv.reshape(B, n_seeds)
    pe = jnp.where(jnp.isfinite(pe), pe, jnp.inf).reshape(B, n_seeds)
    re = jnp.where(jnp.isfinite(re), re, jnp.inf).reshape(B, n_seeds)
    pe = jnp.where(jnp.repeat(bad_target, n_seeds).reshape(B, n_seeds), jnp.inf, pe)
    re = jnp.where(jnp.repeat(bad_target, n_seeds).reshape(B, n_seeds), jnp.inf, re)
    iters = iters.reshape(B, n_seeds)
    # best seed: converged and closest to the reference, else the smallest residual
    dist = jnp.sum((q - sg(ref_pick)[:, None, :]) ** 2, axis=-1)
    score = jnp.where(conv, dist, 1e20 + pe + re)
    k = jnp.argmin(score, axis=-1)

    def pick(a):
        idx = k.reshape((B, 1) + (1,) * (a.ndim - 2))
        return jnp.take_along_axis(a, idx, axis=1)[:, 0]

    q_sel, conv_sel = pick(q), pick(conv)
    q_ref_sel = pick(ref_elem)  # differentiable (q_ref or the seed)
    q_out = _implicit_identity(mode, sg(q_sel), conv_sel, robot, T_w, T_wb, q_ref_sel, spin_weight)
    return IKResult(
        q=q_out.reshape(batch + (N_JOINTS,)),
        converged=conv_sel.reshape(batch),
        pos_err=pick(pe).reshape(batch),
        rot_err=pick(re).reshape(batch),
        iterations=pick(iters).reshape(batch),
    )


# ---------------------------------------------------------------------------------------
# paths
# ---------------------------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PathResult:
    """Output of :func:`ik_path` (a pytree).

    Attributes:
        q: ``(N, 6)`` joint path [rad], one arm branch, unwrapped (no 2π jumps), in limits.
        converged: ``(N,)`` bool per via-point.
        pos_err: ``(N,)`` [m]; rot_err: ``(N,)`` [rad] (axis mode: angle between tool axes).
        max_step: ``()`` largest ``|q[k+1] − q[k]|`` over joints and via-points [rad].
        branch: ``()`` int32 index into :data:`BRANCH_LABELS` of the branch used (−1 if none).
    """

    q: jax.Array
    converged: jax.Array
    pos_err: jax.Array
    rot_err: jax.Array
    max_step: jax.Array
    branch: jax.Array

    @property
    def branch_label(self) -> str:
        """The branch as a label (concrete results only)."""
        k = int(self.branch)
        return BRANCH_LABELS[k] if k >= 0 else "none"


def _unwrap_path(q: jax.Array, q_near, q_min, q_max) -> jax.Array:
    """``(N, 6)`` → continuous path (consecutive differences wrapped into [−π, π)), shifted as
    a whole by multiples of 2π per joint to be closest to ``q_near`` and inside the limits."""
    steps = _wrap(jnp.diff(q, axis=0))
    path = q[:1] + jnp.concatenate([jnp.zeros_like(q[:1]), jnp.cumsum(steps, axis=0)], axis=0)
    shift = q_near - path[0]
    k = jnp.round(shift / _TWO_PI)
    path = path + _TWO_PI * k
    # if the shifted path leaves the limits, try one turn either way
    lo, hi = jnp.min(path, axis=0), jnp.max(path, axis=0)
    down = (hi > q_max) & (lo - _TWO_PI >= q_min)
    up = (lo < q_min) & (hi + _TWO_PI <= q_max)
    return path - _TWO_PI * down + _TWO_PI * up


def ik_path(
    robot: Robot,
    T_targets,
    *,
    T_world_base=None,
    mode: str = "axis",
    q_start=None,
    config: IKConfig = IKConfig(),  # noqa: B008
    q_ref=None,
    spin_weight=0.0,
    branch: int | None = None,
) -> PathResult:
    """Solve an ordered sequence of targets as one usable joint path, all via-points at once.

    UR family: the closed form gives every via-point's 8 solutions; each branch is unwrapped
    along the path and the branch is chosen once for the whole path — the given ``branch``, or
    among the branches valid at every via-point the one whose first configuration is closest to
    ``q_start`` (when given), else the one with the smallest maximum joint step. Its (unwrapped)
    solutions seed :func:`ik` in the requested mode; the result is unwrapped again and its
    largest joint step reported. Other robots: every via-point is seeded with ``q_start``.

    In axis mode the spin about the tool axis is free: with ``q_ref=None`` each via-point stays
    at the configuration nearest its seed (the target's own spin); pass ``q_ref`` (``(6,)`` or
    ``(N, 6)``, e.g. a comfortable configuration) and/or ``spin_weight`` to use the freedom (see
    :func:`ik`).

    Args:
        robot: the arm.
        T_targets: ``(N, 4, 4)`` tool poses in the world, in path order.
        T_world_base: optional ``(4, 4)`` base pose.
        mode: ``"axis"`` (default: position + tool axis) or ``"pose"``.
        q_start: optional ``(6,)`` configuration the path should start near (required for a
            non-UR robot).
        config, q_ref, spin_weight: passed to :func:`ik`.
        branch: force a branch index (0..7) instead of choosing one.
    Returns:
        :class:`PathResult`. Differentiable like :func:`ik` (the branch choice is discrete).
    """
    _check_robot(robot)
    T_targets = _check_target(T_targets, "T_targets")
    if T_targets.ndim != 3:
        raise ValueError(f"T_targets must have shape (N, 4, 4), got {tuple(T_targets.shape)}")
    dtype = T_targets.dtype
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    if q_start is not None:
        q_start = jnp.asarray(q_start, dtype)
        if q_start.shape != (N_JOINTS,):
            raise ValueError(f"q_start must have shape ({N_JOINTS},), got {q_start.shape}")
    if branch is not None and not (isinstance(branch, int) and 0 <= branch < 8):
        raise ValueError(f"branch must be an int in 0..7, got {branch!r}")
    if robot.family != "ur" and q_start is None:
        raise ValueError("ik_path needs q_start for a non-UR robot (no closed-form seeds)")
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
    if T_world_base is not None:
        T_world_base = _check_target(T_world_base, "T_world_base").astype(dtype)
    if q_ref is not None:
        q_ref = jnp.asarray(q_ref, dtype)
    return _ik_path_jit(
        robot,
        T_targets,
        T_world_base,
        q_start,
        config,
        q_ref,
        jnp.asarray(spin_weight, dtype),
        mode,
        branch,
    )


@_jit(static_argnames=("mode", "branch"))
def _ik_path_jit(robot, T_targets, T_world_base, q_start, config, q_ref, spin_weight, mode, branch):
    if robot.family == "ur":
        q_all, valid = _analytic_core(robot, T_targets, T_world_base, None, 0.0, verify=False)
        near = 0.5 * (robot.q_min + robot.q_max) if q_start is None else q_start
        paths = jax.vmap(_unwrap_path, (1, None, None, None))(
            q_all, near, robot.q_min, robot.q_max
        )  # (8, N, 6)
        ok = jnp.all(valid, axis=0) & jnp.all(
            (paths >= robot.q_min) & (paths <= robot.q_max), axis=(1, 2)
        )
        steps = jnp.max(jnp.abs(jnp.diff(paths, axis=1)), axis=(1, 2))
        if branch is not None:
            k = jnp.asarray(branch, jnp.int32)
        else:
            key = steps if q_start is None else jnp.sum((paths[:, 0] - q_start) ** 2, -1)
            n_valid = jnp.sum(valid, axis=0)
            score = jnp.where(ok, key, 1e20 - n_valid)
            k = jnp.argmin(score).astype(jnp.int32)
        seed = paths[k]
    else:
        seed = jnp.broadcast_to(q_start, T_targets.shape[:-2] + (N_JOINTS,))
        k = jnp.asarray(-1, jnp.int32)
    res = _ik_jit(robot, T_targets, seed, T_world_base, config, q_ref, spin_weight, mode, False)
    # ik stays next to its seeds; the unwrapping only matters for the joint-step report
    max_step = jnp.max(jnp.abs(jnp.diff(res.q, axis=0)))
    return PathResult(
        q=res.q,
        converged=res.converged,
        pos_err=res.pos_err,
        rot_err=res.rot_err,
        max_step=max_step,
        branch=k,
    )
