"""Batched Levenberg–Marquardt IK with hard limits, axis mode and implicit gradients."""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import lie
from jaxkin.inverse._common import (
    _as_float,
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
from jaxkin.inverse.closed_form import _analytic_core
from jaxkin.kinematics import fk, fk_and_jacobian
from jaxkin.robot import N_JOINTS, Robot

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
