"""Inverse kinematics: the UR closed form, batched Levenberg–Marquardt, paths, implicit gradients.

Conventions are those of :mod:`jaxkin.kinematics`: targets are tool poses ``(..., 4, 4)`` in the
world, the base placement is the separate argument ``T_world_base`` (``(4, 4)`` or broadcastable
``(..., 4, 4)``), joint angles ``(..., 6)`` [rad], errors in metres and radians.

* :func:`ik_analytic` — every closed-form solution of the UR family (non-spherical wrist, up to
  8), with a validity mask; vectorised, jittable, finite for unreachable or NaN targets;
  :func:`ik_analytic_branch` — one of the eight, from the same derivation.
* :func:`ik` — Levenberg–Marquardt over any batch (and an optional seed axis), full pose
  (``mode="pose"``, 6 constraints) or position + tool z-axis (``mode="axis"``, 5 constraints,
  spin about the nozzle free), hard joint limits, per-element stopping, best-seed selection,
  and gradients of the solution by the implicit function theorem.
* :func:`ik_path` — an ordered sequence of targets as one consistent, unwrapped joint path.

What each does with bad values (eagerly, under ``jit``, under ``jvp``/``grad``) is the
"Inverse kinematics" section of the failure contract in ``docs/``.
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


_FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def _default_float():
    return jnp.zeros(()).dtype


def _as_float(x, name: str) -> jax.Array:
    """``x`` as a float32/float64 jax array. Python lists (also of tracers) and integer or bool
    arrays are converted to the default float dtype; other dtypes (float16, bfloat16, complex)
    are rejected: the solvers need at least float32's precision."""
    if isinstance(x, list | tuple):
        try:
            x = jnp.asarray(x)
        except (TypeError, ValueError) as err:
            raise ValueError(
                f"{name} must be an array (or a nested list of numbers): {err}"
            ) from None
    elif not isinstance(x, jax.Array):
        x = np.asarray(x)
        if x.dtype == object:
            raise ValueError(f"{name} must be a numeric array, got an object array")
    if x.dtype == np.bool_ or jnp.issubdtype(x.dtype, jnp.integer):
        x = jnp.asarray(x, _default_float())
    elif np.dtype(x.dtype) not in _FLOAT_DTYPES:
        raise ValueError(
            f"{name} must be float32 or float64, got dtype {x.dtype} "
            f"(cast it first, e.g. {name}.astype(jnp.float32))"
        )
    return jnp.asarray(x)


def _is_concrete(x) -> bool:
    return x is not None and not isinstance(x, jax.core.Tracer)


def _rigid_tol(dtype) -> float:
    """Tolerance of the rigid-transform test: 1e-6 in float64, 1e-4 in float32."""
    return 1e-6 if dtype == jnp.float64 else 1e-4


def _rigidity_errors(T: jax.Array):
    """``(|R·Rᵀ − I|_max, |det R − 1|, |last row − (0, 0, 0, 1)|_max)``, each ``(...)``."""
    R = T[..., :3, :3]
    err_orth = jnp.max(
        jnp.abs(_mm(R, jnp.swapaxes(R, -1, -2)) - jnp.eye(3, dtype=T.dtype)), (-2, -1)
    )
    det = (
        R[..., 0, 0] * (R[..., 1, 1] * R[..., 2, 2] - R[..., 1, 2] * R[..., 2, 1])
        - R[..., 0, 1] * (R[..., 1, 0] * R[..., 2, 2] - R[..., 1, 2] * R[..., 2, 0])
        + R[..., 0, 2] * (R[..., 1, 0] * R[..., 2, 1] - R[..., 1, 1] * R[..., 2, 0])
    )
    err_row = jnp.max(jnp.abs(T[..., 3, :] - jnp.asarray([0.0, 0.0, 0.0, 1.0], T.dtype)), -1)
    return err_orth, jnp.abs(det - 1.0), err_row


def _rigid(T: jax.Array) -> jax.Array:
    """``(...)`` bool: the block is finite and a rigid transform within :func:`_rigid_tol` (the
    traced form of the check :func:`_check_target` makes on concrete input)."""
    atol = _rigid_tol(T.dtype)
    e1, e2, e3 = _rigidity_errors(T)
    return (e1 <= atol) & (e2 <= atol) & (e3 <= atol) & jnp.all(jnp.isfinite(T), axis=(-2, -1))


def _check_target(T, name: str = "T_target") -> jax.Array:
    """Dtype and shape checks always; for concrete input, every finite block must be a rigid
    transform (NaN blocks are allowed: they are reported through the failure flags). Traced
    input is checked by :func:`_rigid` inside the solvers instead."""
    T = _as_float(T, name)
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {tuple(T.shape)}")
    if _is_concrete(T) and T.size:
        errs = [np.asarray(e).reshape(-1) for e in _rigidity_errors(T)]
        finite = np.all(np.isfinite(np.asarray(T)), axis=(-2, -1)).reshape(-1)
        atol = _rigid_tol(T.dtype)
        bad = finite & ((errs[0] > atol) | (errs[1] > atol) | (errs[2] > atol))
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"{name} must hold rigid transforms (orthonormal rotation block with det +1, "
                f"last row 0 0 0 1); block {k} of {int(bad.size)} is not "
                f"(|RRᵀ−I| = {errs[0][k]:.2e}, |det R − 1| = {errs[1][k]:.2e}, "
                f"|last row − (0,0,0,1)| = {errs[2][k]:.2e}; tolerance {atol:g})"
            )
    return T


def _check_q_like(x, name: str, dtype, *, finite: bool = True) -> jax.Array:
    """A ``(..., 6)`` joint-space argument cast to ``dtype``; concrete values must be finite
    when ``finite`` (traced ones are flagged by the solvers)."""
    x = _as_float(x, name)
    if x.ndim < 1 or x.shape[-1] != N_JOINTS:
        raise ValueError(f"{name} must have shape (..., {N_JOINTS}), got {tuple(x.shape)}")
    if finite and _is_concrete(x) and not bool(jnp.all(jnp.isfinite(x))):
        k = int(np.flatnonzero(~np.all(np.isfinite(np.asarray(x)), axis=-1).reshape(-1))[0])
        raise ValueError(f"{name} must be finite; row {k} (flattened) holds NaN or inf")
    return x.astype(dtype)


def _broadcast_batches(shapes: dict) -> tuple[int, ...]:
    """The common batch shape of the named arguments' batch shapes, or a ValueError naming
    them all."""
    try:
        return tuple(jnp.broadcast_shapes(*shapes.values()))
    except ValueError:
        listed = ", ".join(f"{k} {tuple(v)}" for k, v in shapes.items())
        raise ValueError(f"batch shapes do not broadcast: {listed}") from None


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
        q_near = _check_q_like(q_near, "q_near", dtype)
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
    q = _check_q_like(q, "q", q.dtype)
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


# ---------------------------------------------------------------------------------------
# Levenberg–Marquardt
# ---------------------------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class IKConfig:
    """Settings of :func:`ik` — a pytree: ``max_iters`` is static (changing it recompiles), every
    other field is a traced leaf (changing it does not).

    Attributes:
        max_iters: iteration cap (static), ≥ 1.
        pos_tol: position tolerance [m]; converged means ``pos_err ≤ pos_tol``.
        rot_tol: rotation tolerance [rad] (pose mode: rotation angle of the error; axis mode:
            angle between the tool z-axis and the target's).
        step_tol: axis mode only: the free spin is converged when the last step is below this
            [rad] (the configuration is then stationary on the constraint manifold).
        lambda_init: initial damping, relative to ``max diag(JᵀJ)`` (Nielsen's τ).
        lambda_max: damping beyond which an element is declared stalled (stops, not converged).
        axis_switch: axis mode: residual norm below which the solver takes the constrained
            Gauss–Newton (SQP) steps that pick the spin; above it, plain LM on the 5 constraints.
        singular_tol: relative threshold of :attr:`IKResult.singular`: a solution is singular
            when ``sigma_min ≤ singular_tol · ‖J‖_F`` (``J``: the constraint Jacobian). At the
            default, the square root of the default tolerances, a solution converged to 1e-10
            is only determined to about 1e-5 rad along the near-singular direction, so its
            derivative there has no correct digit.

    Tolerances below ``64·eps`` of the working dtype are raised to it (1.4e-14 in float64,
    7.6e-6 in float32), so a float64 default can be used unchanged in float32; ``singular_tol``
    is raised to ``sqrt(64·eps)`` (2.8e-3 in float32).

    Raises:
        ValueError: on construction, for ``max_iters < 1`` or a tolerance, damping or switch
            value that is not a positive finite number (checked for concrete numbers).
    """

    max_iters: int = dataclasses.field(default=50, metadata=dict(static=True))
    pos_tol: float = 1e-10
    rot_tol: float = 1e-10
    step_tol: float = 1e-11
    lambda_init: float = 1e-3
    lambda_max: float = 1e12
    axis_switch: float = 1e-3
    singular_tol: float = 1e-5

    def __post_init__(self):
        # runs on every construction, including JAX's own unflattening with traced or
        # placeholder leaves: only Python and NumPy numbers are checked
        m = self.max_iters
        if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1:
            raise ValueError(f"IKConfig.max_iters must be an int ≥ 1, got {m!r}")
        for f in dataclasses.fields(self)[1:]:
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.number):
                continue
            if not (math.isfinite(float(v)) and float(v) > 0.0):
                raise ValueError(f"IKConfig.{f.name} must be a positive finite number, got {v!r}")
        if isinstance(self.singular_tol, int | float | np.number) and self.singular_tol >= 1:
            raise ValueError(f"IKConfig.singular_tol must be < 1, got {self.singular_tol!r}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class IKResult:
    """Output of :func:`ik` (a pytree).

    Attributes:
        q: ``(..., 6)`` joint angles [rad], always finite and inside the joint limits.
        converged: ``(...,)`` bool — the tolerances of :class:`IKConfig` are met (never for a
            NaN, infinite or non-rigid target, base pose, seed or ``q_ref``, nor for a
            negative or NaN ``spin_weight``).
        pos_err: ``(...,)`` tool position error [m] (``inf`` where the target was not
            evaluated: NaN or non-rigid target or base pose).
        rot_err: ``(...,)`` rotation error [rad] (axis mode: angle between the tool axes;
            ``inf`` as ``pos_err``).
        iterations: ``(...,)`` int32 LM iterations of the selected seed.
        sigma_min: ``(...,)`` smallest singular value of the constraint Jacobian at ``q``
            (pose: the 6×6 geometric Jacobian; axis: the 5 rows of the position and tool-axis
            constraints), computed as ``(Σ σᵢ⁻²)^(−1/2)`` — within a factor ``√6`` below the
            smallest singular value, and equal to it to first order near a singularity. Units
            of the Jacobian ([m/rad] and [1] rows).
        singular: ``(...,)`` bool — ``sigma_min ≤ singular_tol·‖J‖_F``: ``q`` is (numerically)
            at a singularity. Its derivative is then not meaningful: :func:`ik` returns a
            finite, damped least-squares one instead of the (infinite or undefined) exact one.
    """

    q: jax.Array
    converged: jax.Array
    pos_err: jax.Array
    rot_err: jax.Array
    iterations: jax.Array
    sigma_min: jax.Array
    singular: jax.Array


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
    sw = jnp.sqrt(jnp.maximum(spin_w, 0.0))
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
    ``(q, converged, pos_err, rot_err, iterations, Jc)``, each with leading ``N``; ``Jc`` is
    the constraint Jacobian at ``q`` (pose ``(N, 6, 6)``, axis ``(N, 5, 6)``)."""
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
    # an element that is never evaluated (nothing to do) must never look converged
    cur0["F"] = jnp.full(n, jnp.inf, dtype)
    cur0["pe"] = jnp.full(n, jnp.inf, dtype)
    cur0["re"] = jnp.full(n, jnp.inf, dtype)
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
    Jc = pt["Jr"][..., :5, :] if axis else pt["Jr"]
    return pt["q"], st["conv"], pt["pe"], pt["re"], jnp.maximum(st["iters"], 0), Jc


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
    """Per element: pose mode → the 6 residuals; axis mode → (the 5 constraints, the objective
    ``½|q − q_ref|² + ½·spin_w·|(x_tᵀx − 1, y_tᵀx)|²``, i.e. ``spin_w·(1 − cos σ)`` on the
    constraint manifold). World frame, full chain (base, DH, tool), so every parameter is
    differentiable; ``spin_w`` enters linearly (no square root, whose derivative at 0 is
    infinite)."""
    T = _fk_single(robot, q, T_wb)
    p, R = T[:3, 3], T[:3, :3]
    dp = p - T_t[:3, 3]
    R_t = T_t[:3, :3]
    if mode == "pose":
        return jnp.concatenate([dp, lie.so3_log(R @ R_t.T)])
    c = jnp.concatenate([dp, jnp.stack([R_t[:, 0] @ R[:, 2], R_t[:, 1] @ R[:, 2]])])
    spin = jnp.stack([R_t[:, 0] @ R[:, 0] - 1.0, R_t[:, 1] @ R[:, 0]])
    dq = q - q_ref
    return c, 0.5 * jnp.sum(dq * dq) + 0.5 * spin_w * jnp.sum(spin * spin)


def _optimality_single(mode, x, robot, T_t, T_wb, q_ref, spin_w):
    """The root function F(x, θ) = 0 the solution satisfies. Pose: ``x = q``, F = residual.
    Axis: ``x = (q, μ)``, F = KKT conditions of ``min objective(q)`` s.t. ``c(q) = 0``."""
    if mode == "pose":
        return _constraints_single(mode, x, robot, T_t, T_wb, q_ref, spin_w)
    q, mu = x[:N_JOINTS], x[N_JOINTS:]

    def lagrangian(q):
        c, f = _constraints_single(mode, q, robot, T_t, T_wb, q_ref, spin_w)
        return f + jnp.sum(mu * c)

    c, _ = _constraints_single(mode, q, robot, T_t, T_wb, q_ref, spin_w)
    return jnp.concatenate([jax.grad(lagrangian)(q), c])


def _multipliers_single(mode, q, robot, T_t, T_wb, q_ref, spin_w, damp):
    """Axis mode: least-squares Lagrange multipliers μ (5,) at a solution q (damped by
    ``damp·‖Jc‖_F`` where the constraint Jacobian is singular, ``damp = 0`` otherwise)."""

    def c_of(q):
        return _constraints_single(mode, q, robot, T_t, T_wb, q_ref, spin_w)[0]

    def objective(q):
        return _constraints_single(mode, q, robot, T_t, T_wb, q_ref, spin_w)[1]

    Jc = jax.jacfwd(c_of)(q)
    g = jax.grad(objective)(q)
    G = Jc @ Jc.T + (damp**2 * jnp.sum(Jc * Jc)) * jnp.eye(Jc.shape[0], dtype=Jc.dtype)
    return -jnp.linalg.solve(G, Jc @ g)


def _conditioning(Jc: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(sigma_min, ‖Jc‖_F)`` of ``Jc (..., k, n)``, ``k ≤ n``: ``sigma_min = (Σ σᵢ⁻²)^(−1/2)
    = tr((Jc Jcᵀ)⁻¹)^(−1/2)`` by an unrolled Cholesky factorisation of the Gram matrix (fused
    elementwise arithmetic, far cheaper than a batched SVD); 0 where the factorisation breaks
    down (exactly singular). Resolves values down to about ``sqrt(eps)·‖Jc‖``."""
    k, n = Jc.shape[-2:]
    rows = [[Jc[..., i, m] for m in range(n)] for i in range(k)]
    G = [[sum(rows[i][m] * rows[j][m] for m in range(n)) for j in range(k)] for i in range(k)]
    L = [[None] * k for _ in range(k)]
    broken = jnp.zeros(Jc.shape[:-2], bool)
    for j in range(k):
        s = G[j][j] - sum(L[j][m] * L[j][m] for m in range(j))
        broken = broken | ~(s > 0)
        L[j][j] = jnp.sqrt(jnp.where(s > 0, s, 1.0))
        for i in range(j + 1, k):
            L[i][j] = (G[i][j] - sum(L[i][m] * L[j][m] for m in range(j))) / L[j][j]
    # tr(G⁻¹) = ‖L⁻¹‖_F², L⁻¹ by forward substitution
    M = [[None] * k for _ in range(k)]
    for j in range(k):
        M[j][j] = 1.0 / L[j][j]
        for i in range(j + 1, k):
            M[i][j] = -sum(L[i][m] * M[m][j] for m in range(j, i)) / L[i][i]
    tr = sum(M[i][j] * M[i][j] for j in range(k) for i in range(j, k))
    sigma_min = jnp.where(broken, 0.0, jax.lax.rsqrt(tr))
    frob = jnp.sqrt(sum(G[i][i] for i in range(k)))
    return sigma_min, frob


def _singular_tol(config: IKConfig, dtype) -> jax.Array:
    return jnp.maximum(
        jnp.asarray(config.singular_tol, dtype), math.sqrt(64.0 * float(jnp.finfo(dtype).eps))
    )


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _implicit_identity(mode, q_star, conv, damp, robot, T_t, T_wb, q_ref, spin_w):
    del mode, conv, damp, robot, T_t, T_wb, q_ref, spin_w
    return q_star


@_implicit_identity.defjvp
def _implicit_jvp(mode, primals, tangents):
    """Implicit function theorem: ``q̇ = −[∂F/∂x]⁻¹ · ∂F/∂θ · θ̇`` at the solution, per element;
    zero for elements that did not converge (their A and b are sanitised so no NaN can leak
    into shared parameters). Where ``damp > 0`` (singular solutions) ``A`` is rank-deficient
    to working precision, and the damped least-squares solution
    ``−(AᵀA + (damp·‖A‖_F)²·I)⁻¹·Aᵀb`` replaces it: finite, and the minimum-norm solution of the
    linearised conditions in the limit of small damping. Every matrix that is solved is
    regular in the elements where its result is not used, so reverse mode (the transpose of
    this linear map) cannot produce NaN either."""
    q_star, conv, damp, robot, T_t, T_wb, q_ref, spin_w = primals
    _, _, _, robot_d, T_t_d, T_wb_d, q_ref_d, spin_w_d = tangents
    dtype = q_star.dtype
    eye4 = jnp.eye(4, dtype=dtype)
    singular = conv & (damp > 0)
    T_wb_safe = jnp.where(conv[:, None, None], T_wb, eye4)
    T_here = jax.lax.stop_gradient(fk(robot, q_star, T_wb_safe))
    T_t_safe = jnp.where(conv[:, None, None], T_t, T_here)
    q_ref_safe = jnp.where(conv[:, None], q_ref, q_star)
    if mode == "axis":
        mu = jax.vmap(_multipliers_single, (None, 0, None, 0, 0, 0, None, 0))(
            mode, q_star, robot, T_t_safe, T_wb_safe, q_ref_safe, spin_w, damp
        )
        x_star = jnp.concatenate([q_star, mu], axis=-1)
    else:
        x_star = q_star

    def F(x, robot, T_t, T_wb, q_ref, spin_w):
        return _optimality_single(mode, x, robot, T_t, T_wb, q_ref, spin_w)

    A = jax.vmap(jax.jacfwd(F), (0, None, 0, 0, 0, None))(
        x_star, robot, T_t_safe, T_wb_safe, q_ref_safe, spin_w
    )
    eye = jnp.eye(A.shape[-1], dtype=dtype)
    A = jnp.where(conv[:, None, None], A, eye)
    A = jnp.where(jnp.isfinite(A), A, 0.0)

    def F_params(robot, T_t, T_wb, q_ref, spin_w):
        return jax.vmap(F, (0, None, 0, 0, 0, None))(x_star, robot, T_t, T_wb, q_ref, spin_w)

    T_t_d = jnp.where(conv[:, None, None], T_t_d, 0.0)
    _, b = jax.jvp(
        F_params,
        (robot, T_t_safe, T_wb_safe, q_ref_safe, spin_w),
        (robot_d, T_t_d, T_wb_d, q_ref_d, spin_w_d),
    )
    b = jnp.where(conv[:, None], b, 0.0)
    A_reg = jnp.where(singular[:, None, None], eye, A)
    x_reg = -jnp.linalg.solve(A_reg, b[..., None])[..., 0]
    At = jnp.swapaxes(A, -1, -2)
    mu2 = (damp * jnp.sqrt(jnp.sum(A * A, axis=(-2, -1)))) ** 2
    N = jnp.where(singular[:, None, None], At @ A + mu2[:, None, None] * eye, eye)
    x_damped = -jnp.linalg.solve(N, (At @ b[..., None]))[..., 0]
    x_dot = jnp.where(singular[:, None], x_damped, x_reg)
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
    the joint limits), else the one with the smallest residual.

    **Bad values.** Per element (so one bad target does not fail a batch): NaN or infinite
    targets and seeds give ``converged = False`` and a finite ``q``, eagerly and under ``jit``.
    Eagerly, non-rigid targets or base poses, a non-finite ``q_ref`` and a negative or NaN
    ``spin_weight`` raise ``ValueError``; under ``jit`` (values not known) they give
    ``converged = False`` (non-rigid or NaN targets and bases also ``pos_err = rot_err = inf``).

    **Gradients.** ``result.q`` is differentiable (``jax.grad``, ``jax.jvp``, ``jax.jacrev``)
    with respect to ``T_target``, ``T_world_base``, every leaf of ``robot`` (DH lengths, tool),
    ``q_ref`` and ``spin_weight`` by the implicit function theorem on the optimality conditions
    (pose: the residual; axis: the KKT system), never by unrolling the iterations; forward and
    reverse mode agree. Elements that did not converge get zero gradient; the gradient with
    respect to ``q0`` is zero in pose mode. At a singular solution (``result.singular``) the
    exact derivative is infinite or undefined; the damped least-squares solution of the
    linearised conditions (damping ``singular_tol·‖A‖_F``) is returned instead — finite, but
    not meaningful, which the flag says.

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
        ValueError: bad shapes (naming the arguments whose batch shapes do not broadcast),
            a dtype other than float32/float64 (integers are converted), an unknown mode,
            concrete bad values (see above), or ``q0=None`` for a non-UR robot.
    """
    _check_robot(robot)
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
    if not isinstance(config, IKConfig):
        raise ValueError(f"config must be an IKConfig, got {type(config).__name__}")
    T_target = _check_target(T_target)
    shapes = {"T_target": T_target.shape[:-2]}
    if q0 is None:
        _require_ur(robot, "ik with q0=None (closed-form seeds)")
        dtype = T_target.dtype
        seeds = False
    else:
        q0 = _as_float(q0, "q0")
        if q0.ndim < 1 or q0.shape[-1] != N_JOINTS:
            raise ValueError(f"q0 must have shape (..., {N_JOINTS}), got {tuple(q0.shape)}")
        dtype = jnp.result_type(T_target.dtype, q0.dtype)
        q0 = q0.astype(dtype)
        if seeds is None:
            seeds = q0.ndim == T_target.ndim
        if seeds and q0.ndim < 2:
            raise ValueError(f"q0 with a seed axis must have shape (..., S, 6), got {q0.shape}")
        if seeds and q0.shape[-2] < 1:
            raise ValueError(f"q0 must hold at least one seed per target, got {q0.shape}")
        shapes["q0 (less its seed axis)" if seeds else "q0"] = q0.shape[: -2 if seeds else -1]
    if T_world_base is not None:
        T_world_base = _check_target(T_world_base, "T_world_base").astype(dtype)
        shapes["T_world_base"] = T_world_base.shape[:-2]
    if q_ref is not None:
        q_ref = _check_q_like(q_ref, "q_ref", dtype)
        shapes["q_ref"] = q_ref.shape[:-1]
    _broadcast_batches(shapes)
    spin_weight = _check_spin_weight(spin_weight, dtype)
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    T_target = T_target.astype(dtype)
    return _ik_jit(robot, T_target, q0, T_world_base, config, q_ref, spin_weight, mode, bool(seeds))


def _check_spin_weight(spin_weight, dtype) -> jax.Array:
    w = _as_float(spin_weight, "spin_weight")
    if w.ndim != 0:
        raise ValueError(f"spin_weight must be a scalar, got shape {tuple(w.shape)}")
    if _is_concrete(w) and not (bool(jnp.isfinite(w)) and float(w) >= 0.0):
        raise ValueError(f"spin_weight must be a finite number ≥ 0, got {float(w)!r}")
    return w.astype(dtype)


def _best_analytic(robot, T_target, T_world_base, q_ref):
    """The closed-form solution closest to ``q_ref`` (default: the middle of the limits) among
    those that exist (no FK round trip here: LM verifies); any branch if none exists."""
    q_all, valid, _ = _analytic_core(robot, T_target, T_world_base, q_ref, 0.0, verify=False)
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
    # under jit nothing was checked: NaN/inf or non-rigid targets and base poses are not
    # evaluated; NaN seeds, a NaN q_ref or a bad spin weight never converge
    bad_target = ~(_rigid(T_w_s) & _rigid(T_wb_s))
    bad_seed = ~jnp.all(jnp.isfinite(q0_s), axis=-1)
    bad_elem = bad_target | ~(sg(spin_weight) >= 0) | ~jnp.isfinite(sg(spin_weight))
    if q_ref is not None:
        bad_elem = bad_elem | ~jnp.all(jnp.isfinite(sg(ref_pick)), axis=-1)
    T_bt = _mm(
        lie.pose_inverse(jnp.where(bad_target[:, None, None], jnp.eye(4, dtype=dtype), T_wb_s)),
        T_w_s,
    )
    T_bt = jnp.where(bad_target[:, None, None], jnp.eye(4, dtype=dtype), T_bt)
    q_start = jnp.clip(jnp.where(jnp.isfinite(q0_s), q0_s, mid), robot_s.q_min, robot_s.q_max)
    ref_elem_s = jnp.where(jnp.isfinite(sg(ref_elem)), sg(ref_elem), q_start)
    N = B * n_seeds
    q, conv, pe, re, iters, Jc = _solve_lm(
        mode,
        robot_s,
        jnp.repeat(T_bt, n_seeds, axis=0),
        q_start.reshape(N, N_JOINTS),
        ref_elem_s.reshape(N, N_JOINTS),
        sg(spin_weight),
        config,
        (jnp.repeat(bad_elem, n_seeds) | bad_seed.reshape(N)),
        n_seeds,
    )
    Jc = Jc.reshape((B, n_seeds) + Jc.shape[1:])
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
    sigma_min, frob = _conditioning(pick(Jc))
    kappa = _singular_tol(config, dtype)
    singular = sigma_min <= kappa * frob
    damp = jnp.where(singular & conv_sel, kappa, 0.0)
    q_ref_sel = pick(ref_elem)  # differentiable (q_ref or the seed)
    q_out = _implicit_identity(
        mode, sg(q_sel), conv_sel, damp, robot, T_w, T_wb, q_ref_sel, spin_weight
    )
    return IKResult(
        q=q_out.reshape(batch + (N_JOINTS,)),
        converged=conv_sel.reshape(batch),
        pos_err=pick(pe).reshape(batch),
        rot_err=pick(re).reshape(batch),
        iterations=pick(iters).reshape(batch),
        sigma_min=sigma_min.reshape(batch),
        singular=singular.reshape(batch),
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
        max_step: ``()`` largest ``|q[k+1] − q[k]|`` over joints and via-points [rad] (0 for
            a single via-point).
        branch: ``()`` int32 index into :data:`BRANCH_LABELS` of the branch used (−1 if none).
        sigma_min: ``(N,)``; singular: ``(N,)`` bool — as in :class:`IKResult`.
    """

    q: jax.Array
    converged: jax.Array
    pos_err: jax.Array
    rot_err: jax.Array
    max_step: jax.Array
    branch: jax.Array
    sigma_min: jax.Array
    singular: jax.Array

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
    Raises:
        ValueError: as :func:`ik`; also zero targets (one is a valid path), a ``branch``
            outside 0..7, ``T_world_base`` other than ``(4, 4)``, ``q_ref`` other than ``(6,)``
            or ``(N, 6)``.
    """
    _check_robot(robot)
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
    if not isinstance(config, IKConfig):
        raise ValueError(f"config must be an IKConfig, got {type(config).__name__}")
    T_targets = _check_target(T_targets, "T_targets")
    if T_targets.ndim != 3:
        raise ValueError(f"T_targets must have shape (N, 4, 4), got {tuple(T_targets.shape)}")
    if T_targets.shape[0] == 0:
        raise ValueError("T_targets must hold at least one pose, got shape (0, 4, 4)")
    n = T_targets.shape[0]
    dtype = T_targets.dtype
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    if q_start is not None:
        q_start = _check_q_like(q_start, "q_start", dtype)
        if q_start.shape != (N_JOINTS,):
            raise ValueError(f"q_start must have shape ({N_JOINTS},), got {q_start.shape}")
    if branch is not None and (
        isinstance(branch, bool) or not isinstance(branch, int | np.integer) or not 0 <= branch < 8
    ):
        raise ValueError(f"branch must be an int in 0..7, got {branch!r}")
    if robot.family != "ur" and q_start is None:
        raise ValueError("ik_path needs q_start for a non-UR robot (no closed-form seeds)")
    if T_world_base is not None:
        T_world_base = _check_target(T_world_base, "T_world_base").astype(dtype)
        if T_world_base.shape != (4, 4):
            raise ValueError(f"T_world_base must have shape (4, 4), got {T_world_base.shape}")
    if q_ref is not None:
        q_ref = _check_q_like(q_ref, "q_ref", dtype)
        if q_ref.shape not in ((N_JOINTS,), (n, N_JOINTS)):
            raise ValueError(
                f"q_ref must have shape ({N_JOINTS},) or ({n}, {N_JOINTS}) for {n} targets, "
                f"got {q_ref.shape}"
            )
    return _ik_path_jit(
        robot,
        T_targets,
        T_world_base,
        q_start,
        config,
        q_ref,
        _check_spin_weight(spin_weight, dtype),
        mode,
        None if branch is None else int(branch),
    )


@_jit(static_argnames=("mode", "branch"))
def _ik_path_jit(robot, T_targets, T_world_base, q_start, config, q_ref, spin_weight, mode, branch):
    if robot.family == "ur":
        q_all, valid, _ = _analytic_core(robot, T_targets, T_world_base, None, 0.0, False)
        near = 0.5 * (robot.q_min + robot.q_max) if q_start is None else q_start
        paths = jax.vmap(_unwrap_path, (1, None, None, None))(
            q_all, near, robot.q_min, robot.q_max
        )  # (8, N, 6)
        ok = jnp.all(valid, axis=0) & jnp.all(
            (paths >= robot.q_min) & (paths <= robot.q_max), axis=(1, 2)
        )
        steps = jnp.max(jnp.abs(jnp.diff(paths, axis=1)), axis=(1, 2), initial=0.0)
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
    max_step = jnp.max(jnp.abs(jnp.diff(res.q, axis=0)), initial=0.0)
    return PathResult(
        q=res.q,
        converged=res.converged,
        pos_err=res.pos_err,
        rot_err=res.rot_err,
        max_step=max_step,
        branch=k,
        sigma_min=res.sigma_min,
        singular=res.singular,
    )
