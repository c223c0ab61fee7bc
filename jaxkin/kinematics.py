"""Forward kinematics, geometric Jacobians and manipulability measures.

Every function takes joint angles ``q`` of shape ``(..., 6)`` [rad] with any leading batch
dimensions, and an optional base pose ``T_world_base`` of shape ``(4, 4)`` or broadcastable
``(..., 4, 4)``; results are in the world frame (the base frame when ``T_world_base`` is
``None``). They are pure, so ``jit``, ``vmap`` and ``grad`` compose with them; jit the
outermost computation.

Implementation: the DH chain is composed in struct-of-arrays form (each rotation column and
translation a triple of ``(...,)`` arrays, each ``sin``/``cos`` evaluated once), which XLA fuses
into one elementwise loop; the special structure of a DH step (``Rz·Tz·Tx·Rx``) means each
link costs a handful of multiply–adds instead of a 4×4 matrix product.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.robot import N_JOINTS, Robot, validate_robot

# ---------------------------------------------------------------------------------------
# input checking at the public boundary
# ---------------------------------------------------------------------------------------


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def check_q(q, name: str = "q") -> jax.Array:
    """Validate joint angles: floating ``(..., 6)``, finite when concrete. Returns a jax array."""
    if not hasattr(q, "dtype"):
        q = jnp.asarray(q)
        if not jnp.issubdtype(q.dtype, jnp.floating):
            q = q.astype(jnp.zeros(()).dtype)
    if not jnp.issubdtype(q.dtype, jnp.floating):
        raise ValueError(f"{name} must be a floating-point array, got dtype {q.dtype}")
    if q.ndim < 1 or q.shape[-1] != N_JOINTS:
        raise ValueError(f"{name} must have shape (..., {N_JOINTS}), got {tuple(q.shape)}")
    if _concrete(q) and not np.all(np.isfinite(np.asarray(q))):
        raise ValueError(f"{name} must be finite, got NaN or infinite values")
    return jnp.asarray(q)


def check_pose(T, name: str = "T_world_base") -> jax.Array:
    """Validate a pose: floating ``(..., 4, 4)``, finite when concrete."""
    T = jnp.asarray(T)
    if not jnp.issubdtype(T.dtype, jnp.floating):
        raise ValueError(f"{name} must be a floating-point array, got dtype {T.dtype}")
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {tuple(T.shape)}")
    if _concrete(T) and not np.all(np.isfinite(np.asarray(T))):
        raise ValueError(f"{name} must be finite, got NaN or infinite values")
    return T


def _prepare(robot: Robot, q, T_world_base):
    validate_robot(robot)
    q = check_q(q)
    robot = robot.astype(q.dtype) if robot.dtype != q.dtype else robot
    if T_world_base is not None:
        T_world_base = check_pose(T_world_base).astype(q.dtype)
    return robot, q, T_world_base


# ---------------------------------------------------------------------------------------
# the DH chain in struct-of-arrays form
# a "vec" is a tuple of three arrays (x, y, z); a frame is (col0, col1, col2, origin)
# ---------------------------------------------------------------------------------------


def _lin(*terms):
    """Σ scalar_k · vec_k for (scalar, vec) pairs."""
    return tuple(sum(s * v[i] for s, v in terms) for i in range(3))


def _vadd(u, v):
    return (u[0] + v[0], u[1] + v[1], u[2] + v[2])


def _dh_frames(robot: Robot, q: jax.Array, T_world_base):
    """World frames 0..6 (base, then after each joint) as struct-of-arrays tuples."""
    theta = q + robot.theta_offset
    c, s = jnp.cos(theta), jnp.sin(theta)
    ca, sa = jnp.cos(robot.alpha), jnp.sin(robot.alpha)
    zero = jnp.zeros_like(q[..., 0])
    one = zero + 1.0
    if T_world_base is None:
        frame = ((one, zero, zero), (zero, one, zero), (zero, zero, one), (zero, zero, zero))
    else:
        Tb = jnp.broadcast_to(T_world_base, q.shape[:-1] + (4, 4))
        frame = tuple(tuple(Tb[..., r, col] for r in range(3)) for col in range(4))
    frames = [frame]
    for i in range(N_JOINTS):
        r0, r1, r2, p = frame
        ci, si = c[..., i], s[..., i]
        u = _lin((ci, r0), (si, r1))  # Rz(θ) x-axis
        w = _lin((-si, r0), (ci, r1))  # Rz(θ) y-axis
        x_new = u
        y_new = _lin((ca[i], w), (sa[i], r2))
        z_new = _lin((-sa[i], w), (ca[i], r2))
        p_new = _vadd(p, _lin((robot.a[i], u), (robot.d[i], r2)))
        frame = (x_new, y_new, z_new, p_new)
        frames.append(frame)
    return frames


def _apply_tool(robot: Robot, frame):
    """Flange frame (SoA) → tool frame (SoA)."""
    r0, r1, r2, p = frame
    T = robot.T_flange_tool
    cols = tuple(_lin((T[0, k], r0), (T[1, k], r1), (T[2, k], r2)) for k in range(3))
    origin = _vadd(p, _lin((T[0, 3], r0), (T[1, 3], r1), (T[2, 3], r2)))
    return cols + (origin,)


def _to_matrix(frame) -> jax.Array:
    """SoA frame → ``(..., 4, 4)``."""
    cols = frame
    zero = jnp.zeros_like(cols[0][0])
    rows = [jnp.stack([cols[0][r], cols[1][r], cols[2][r], cols[3][r]], -1) for r in range(3)]
    rows.append(jnp.stack([zero, zero, zero, zero + 1.0], -1))
    return jnp.stack(rows, -2)


def _cross(u, v):
    return (
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    )


# ---------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------


def fk(robot: Robot, q, T_world_base=None) -> jax.Array:
    """Tool pose.

    Args:
        robot: the arm.
        q: ``(..., 6)`` joint angles [rad].
        T_world_base: optional ``(4, 4)`` or ``(..., 4, 4)`` base pose in the world.
    Returns:
        ``(..., 4, 4)`` pose of the tool frame in the world, in ``q``'s dtype.
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)
    return _to_matrix(_apply_tool(robot, _dh_frames(robot, q, T_world_base)[-1]))


def fk_frames(robot: Robot, q, T_world_base=None) -> jax.Array:
    """Base frame and every joint frame.

    Args:
        robot, q, T_world_base: as for :func:`fk`.
    Returns:
        ``(..., 7, 4, 4)``: index 0 the base (``T_world_base``), index ``i`` DH frame ``i``
        (after joint ``i``); index 6 is the flange (the tool is :func:`fk`).
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)
    return jnp.stack([_to_matrix(f) for f in _dh_frames(robot, q, T_world_base)], axis=-3)


def fk_and_jacobian(robot: Robot, q, T_world_base=None) -> tuple[jax.Array, jax.Array]:
    """Tool pose and geometric Jacobian from one pass over the chain.

    Returns:
        ``(T_world_tool (..., 4, 4), J (..., 6, 6))`` — see :func:`jacobian`.
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)
    frames = _dh_frames(robot, q, T_world_base)
    tool = _apply_tool(robot, frames[-1])
    p = tool[3]
    cols = []
    for i in range(N_JOINTS):
        z, o = frames[i][2], frames[i][3]
        v = _cross(z, (p[0] - o[0], p[1] - o[1], p[2] - o[2]))
        cols.append(jnp.stack(list(v) + list(z), axis=-1))
    return _to_matrix(tool), jnp.stack(cols, axis=-1)


def jacobian(robot: Robot, q, T_world_base=None) -> jax.Array:
    """Geometric Jacobian of the tool.

    Column ``i`` is ``[z_{i-1} × (p_tool − o_{i-1}); z_{i-1}]``: rows ``[v; ω]``, world axes,
    reference point the tool origin, so ``[v; ω] = J(q) · q̇`` with ``v`` the velocity of the
    tool point [m/s] and ``ω`` the angular velocity [rad/s].

    Args:
        robot, q, T_world_base: as for :func:`fk`.
    Returns:
        ``(..., 6, 6)`` [m/rad for the top rows, dimensionless below].
    """
    return fk_and_jacobian(robot, q, T_world_base)[1]


def jacobian_autodiff(robot: Robot, q, T_world_base=None) -> jax.Array:
    """The same geometric Jacobian, from ``jax.jacfwd`` of :func:`fk` (a cross-check).

    The linear rows are ``∂p/∂q``; the angular rows are ``vee(∂R/∂q · Rᵀ)``.
    Returns ``(..., 6, 6)``.
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)

    def single(qi, Tb):
        return fk(robot, qi, Tb)

    def jac_one(qi, Tb):
        T = single(qi, Tb)
        dT = jax.jacfwd(single)(qi, Tb)  # (4, 4, 6)
        Jv = dT[:3, 3, :]
        W = jnp.einsum("ijk,lj->kil", dT[:3, :3, :], T[:3, :3])  # (6, 3, 3) = dR_k Rᵀ
        Jw = jnp.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=0)
        return jnp.concatenate([Jv, Jw], axis=0)

    batch = q.shape[:-1]
    Tb = jnp.eye(4, dtype=q.dtype) if T_world_base is None else T_world_base
    Tb = jnp.broadcast_to(Tb, batch + (4, 4))
    f = jac_one
    for _ in batch:
        f = jax.vmap(f)
    return f(q, Tb)


def jacobian_det(robot: Robot, q) -> jax.Array:
    """``det J(q)`` of the 6×6 geometric Jacobian, ``(..., 6)`` → ``(...,)``.

    The determinant does not depend on the base pose (a rotation of both blocks) nor on the
    tool point (a unimodular change of reference point), only on the arm's own joints.
    For the UR family it factorises in closed form (see :mod:`jaxkin.singularity`):
    ``det J = a2·a3·sin θ3·sin θ5·(a2·cos θ2 + a3·cos(θ2+θ3) + d5·sin(θ2+θ3+θ4))``;
    the general LU determinant is used for any other geometry.
    """
    robot, q, _ = _prepare(robot, q, None)
    if robot.family != "ur":
        return jnp.linalg.det(jacobian(robot, q))
    th = q + robot.theta_offset
    a2, a3, d5 = robot.a[1], robot.a[2], robot.d[4]
    t2, t3, t4, t5 = th[..., 1], th[..., 2], th[..., 3], th[..., 4]
    reach = a2 * jnp.cos(t2) + a3 * jnp.cos(t2 + t3) + d5 * jnp.sin(t2 + t3 + t4)
    return a2 * a3 * jnp.sin(t3) * jnp.sin(t5) * reach


_MEASURES = (
    "yoshikawa",
    "min_singular",
    "inverse_condition",
    "yoshikawa_translational",
    "min_singular_translational",
    "inverse_condition_translational",
)


def singular_values(robot: Robot, q, T_world_base=None, *, translational: bool = False):
    """Singular values of the Jacobian, descending: ``(..., 6)`` (or ``(..., 3)`` for ``J_v``).

    Gradients are finite everywhere (only singular values are differentiated, never vectors).
    """
    J = jacobian(robot, q, T_world_base)
    if translational:
        J = J[..., :3, :]
    return jnp.linalg.svd(J, compute_uv=False)


def manipulability(robot: Robot, q, T_world_base=None, *, measure: str = "yoshikawa") -> jax.Array:
    """Manipulability of the arm at ``q``, ``(..., 6)`` → ``(...,)``.

    Measures (``_translational`` variants use the 3×6 linear block ``J_v`` only, which is
    unit-consistent [m/rad]; the full ones mix metres and radians, so they depend on the tool
    offset and are best compared between poses of the same tool):

    * ``"yoshikawa"``: ``sqrt(det(J Jᵀ)) = |det J|`` (volume of the velocity ellipsoid).
    * ``"min_singular"``: ``σ_min(J)`` — the worst-direction gain; zero at any singularity.
    * ``"inverse_condition"``: ``σ_min / σ_max`` in ``[0, 1]`` (isotropy).
    * ``"yoshikawa_translational"``: ``sqrt(det(J_v J_vᵀ)) = Π σ_i(J_v)`` [m³].
    * ``"min_singular_translational"``, ``"inverse_condition_translational"``.

    All values and gradients are finite at singular configurations.
    """
    if measure not in _MEASURES:
        raise ValueError(f"measure must be one of {_MEASURES}, got {measure!r}")
    if measure == "yoshikawa":
        return jnp.abs(jacobian_det(robot, q))
    sv = singular_values(robot, q, T_world_base, translational=measure.endswith("_translational"))
    base = measure.removesuffix("_translational")
    if base == "yoshikawa":
        return jnp.prod(sv, axis=-1)
    if base == "min_singular":
        return sv[..., -1]
    return sv[..., -1] / sv[..., 0]
