"""Forward kinematics, geometric Jacobians and manipulability measures.

Every function takes joint values ``q`` of shape ``(..., n)`` (``n = robot.n_joints``; rad for
revolute joints, m for prismatic ones) with any leading batch
dimensions, and an optional base pose ``T_world_base`` of shape ``(4, 4)`` or broadcastable
``(..., 4, 4)``; results are in the world frame (the base frame when ``T_world_base`` is
``None``). They are pure, so ``jit``, ``vmap`` and ``grad`` compose with them; jit the
outermost computation.

How it is computed fast is :mod:`jaxkin._soa` (``jaxkin bench`` measures it).

Inputs (see the failure contract in the docs): ``q`` float32 or float64 ``(..., n)`` (Python
sequences become the default float dtype), finite when concrete, and every revolute angle
``q + θ_off`` within 2²⁰ rad (float64) / 2¹³ rad (float32) (:func:`check_angles`);
``T_world_base`` a rigid transform when concrete (:func:`jaxkin.lie.check_rigid`, the rule
``ik`` applies to its poses); batch shapes that broadcast. Results are in ``q``'s dtype. Under
``jit`` values are not checked: a NaN angle, or one beyond that range, gives NaN in the outputs
that depend on it; a non-rigid base pose is applied as given.

For family ``"ur"`` the structural constants are taken from the family, not from the traced
``robot.alpha``: gradients with respect to ``alpha`` (or the zero ``a``/``d`` entries) are not
propagated there — use ``family="generic"`` to differentiate the geometry itself.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import _fastmath, lie
from jaxkin._soa import (
    _angles,
    _apply_tool,
    _batch_shape,
    _frames,
    _jacobian_rows_for,
    _map_chunks,
    _stack_rows,
    _to_matrix,
)
from jaxkin.robot import FLOAT_DTYPES, N_JOINTS, Robot, dh_links, validate_robot

# ---------------------------------------------------------------------------------------
# input checking at the public boundary
# ---------------------------------------------------------------------------------------


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _float_array(x, name: str) -> jax.Array:
    """``x`` as a float32/float64 jax array; Python sequences and scalars (no ``dtype``) become
    JAX's default float dtype, arrays keep theirs (integer or float16/bfloat16 ones are
    rejected, naming ``name`` and the dtype)."""
    if not hasattr(x, "dtype"):
        x = jnp.asarray(x)
        if not jnp.issubdtype(x.dtype, jnp.floating):
            x = x.astype(jnp.zeros(()).dtype)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        raise ValueError(
            f"{name} must be a floating-point array (float32 or float64), got dtype {x.dtype}"
        )
    if np.dtype(x.dtype) not in FLOAT_DTYPES:
        raise ValueError(
            f"{name} must be float32 or float64, got dtype {x.dtype} "
            f"(cast it first, e.g. {name}.astype(jnp.float32))"
        )
    return jnp.asarray(x)


def check_q(q, name: str = "q", n: int = N_JOINTS) -> jax.Array:
    """Validate joint values: float32/float64 ``(..., n)`` [rad or m], finite when concrete.

    ``n`` is the robot's number of joints (``robot.n_joints``). Python sequences are converted
    to JAX's default float dtype. Returns a jax array.
    """
    q = _float_array(q, name)
    if q.ndim < 1 or q.shape[-1] != n:
        raise ValueError(f"{name} must have shape (..., {n}), got {tuple(q.shape)}")
    if _concrete(q) and not np.all(np.isfinite(np.asarray(q))):
        raise ValueError(f"{name} must be finite, got NaN or infinite values")
    return q


def check_angles(robot: Robot, q, name: str = "q") -> None:
    """Raise a ``ValueError`` when concrete joint values put a revolute joint's angle (``q +
    θ_off`` for a DH arm) beyond the exact range of the sin/cos: 2²⁰ rad in float64, 2¹³ rad
    in float32 (:mod:`jaxkin._fastmath`). Under ``jit`` nothing is checked: the sin/cos of
    such an angle are NaN, as for a NaN angle."""
    th = _angles(robot, q)
    if _concrete(th):
        _fastmath.check_range(np.asarray(th)[..., robot.revolute], name)


def check_pose(T, name: str = "T_world_base") -> jax.Array:
    """Validate a pose: float32/float64 ``(..., 4, 4)``; when concrete, finite and rigid.

    Rigid means :func:`jaxkin.lie.check_rigid` (orthonormal rotation block with det +1, last
    row ``0 0 0 1``, within 1e-6 in float64 / 1e-4 in float32). A traced pose (under ``jit``)
    is not checked. Python sequences are converted to JAX's default float dtype.
    """
    T = _float_array(T, name)
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {tuple(T.shape)}")
    if _concrete(T):
        lie.check_rigid(T, name)
    return T


def check_batch_shapes(**args) -> tuple[int, ...]:
    """The broadcast batch shape of named ``(shape, n_core)`` pairs (``n_core`` trailing
    dimensions are not batch), or a ``ValueError`` naming every argument and its full shape:
    ``check_batch_shapes(q=(q.shape, 1), T_world_base=(T.shape, 2))``."""
    batches = [tuple(shape)[: len(shape) - n_core] for shape, n_core in args.values()]
    try:
        return tuple(jnp.broadcast_shapes(*batches))
    except ValueError as err:
        names = list(args)
        names = ", ".join(names[:-1]) + " and " + names[-1] if len(names) > 1 else names[0]
        got = ", ".join(f"{k} {tuple(shape)}" for k, (shape, _) in args.items())
        raise ValueError(
            f"{names} must have broadcastable batch shapes (the leading dimensions), got {got}"
        ) from err


def _prepare(robot: Robot, q, T_world_base):
    validate_robot(robot)
    q = check_q(q, n=robot.n_joints)
    robot = robot.astype(q.dtype) if robot.dtype != q.dtype else robot
    check_angles(robot, q)
    if T_world_base is not None:
        T_world_base = check_pose(T_world_base).astype(q.dtype)
        check_batch_shapes(q=(q.shape, 1), T_world_base=(T_world_base.shape, 2))
    return robot, q, T_world_base


# ---------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------


def fk(robot: Robot, q, T_world_base=None) -> jax.Array:
    """Tool pose.

    Args:
        robot: the arm.
        q: ``(..., n)`` joint values [rad or m].
        T_world_base: optional ``(4, 4)`` or ``(..., 4, 4)`` base pose in the world.
    Returns:
        ``(..., 4, 4)`` pose of the tool frame in the world, in ``q``'s dtype.
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)

    def run(sincos):  # the backend's sin/cos, chosen once for the whole batch
        def kernel(q, T_world_base):
            tool = _apply_tool(robot, _frames(robot, q, T_world_base, sincos)[-1])
            return (_to_matrix(tool, _batch_shape(q, T_world_base), q.dtype),)

        return _map_chunks(kernel, q, T_world_base, [(4, 4)])[0]

    return _fastmath.dispatch(run)


def fk_frames(robot: Robot, q, T_world_base=None) -> jax.Array:
    """Base frame and every joint frame.

    Args:
        robot, q, T_world_base: as for :func:`fk`.
    Returns:
        ``(..., n+1, 4, 4)``: ``frame_0 … frame_n`` of :class:`~jaxkin.robot.Robot` in the
        world — ``frame_{i-1}`` carries joint ``i`` (z = its axis); for a DH arm index ``i``
        is DH frame ``i`` and index 0 the base; index ``n`` is the flange (the tool is
        :func:`fk`).
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)

    def run(sincos):  # the backend's sin/cos, chosen once for the whole batch
        def kernel(q, T_world_base):
            shape = _batch_shape(q, T_world_base)
            frames = _frames(robot, q, T_world_base, sincos)
            return (jnp.stack([_to_matrix(f, shape, q.dtype) for f in frames], axis=-3),)

        return _map_chunks(kernel, q, T_world_base, [(robot.n_joints + 1, 4, 4)])[0]

    return _fastmath.dispatch(run)


def fk_points(robot: Robot, q, T_world_base=None) -> jax.Array:
    """The origins of every frame and the tool point, without the frames' rotations.

    What the link capsules of :mod:`jaxkin.clearance` need, at a fraction of
    :func:`fk_frames`' cost (a sweep writes ``n + 2`` points per configuration instead of
    ``n + 1`` full ``4×4`` frames); the same points as
    ``chain_points(fk_frames(robot, q, T_world_base), robot.T_flange_tool)``.

    Args:
        robot, q, T_world_base: as for :func:`fk`.
    Returns:
        ``(..., n+2, 3)`` [m]: the origins of ``frame_0 … frame_n`` (see :func:`fk_frames`),
        then the tool point (the translation of :func:`fk`), in the world.
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)

    def run(sincos):  # the backend's sin/cos, chosen once for the whole batch
        def kernel(q, T_world_base):
            shape = _batch_shape(q, T_world_base)
            frames = _frames(robot, q, T_world_base, sincos)
            points = [f[3] for f in frames] + [_apply_tool(robot, frames[-1])[3]]
            return (_stack_rows(points, shape, q.dtype),)

        return _map_chunks(kernel, q, T_world_base, [(robot.n_joints + 2, 3)])[0]

    return _fastmath.dispatch(run)


def fk_and_jacobian(robot: Robot, q, T_world_base=None) -> tuple[jax.Array, jax.Array]:
    """Tool pose and geometric Jacobian from one pass over the chain.

    Returns:
        ``(T_world_tool (..., 4, 4), J (..., 6, n))`` — see :func:`jacobian`.
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)

    def run(sincos):  # the backend's sin/cos, chosen once for the whole batch
        def kernel(q, T_world_base):
            frames = _frames(robot, q, T_world_base, sincos)
            tool = _apply_tool(robot, frames[-1])
            shape = _batch_shape(q, T_world_base)
            rows = _jacobian_rows_for(robot, q, T_world_base, sincos, frames)
            return _to_matrix(tool, shape, q.dtype), _stack_rows(rows, shape, q.dtype)

        return _map_chunks(kernel, q, T_world_base, [(4, 4), (6, robot.n_joints)])

    return _fastmath.dispatch(run)


def jacobian(robot: Robot, q, T_world_base=None) -> jax.Array:
    """Geometric Jacobian of the tool.

    Column ``i`` is ``[z_{i-1} × (p_tool − o_{i-1}); z_{i-1}]``: rows ``[v; ω]``, world axes,
    reference point the tool origin, so ``[v; ω] = J(q) · q̇`` with ``v`` the velocity of the
    tool point [m/s] and ``ω`` the angular velocity [rad/s].

    Args:
        robot, q, T_world_base: as for :func:`fk`.
    Returns:
        ``(..., 6, n)`` [m/rad for the top rows, dimensionless below; a prismatic joint's
        column is ``[z_{i-1}; 0]``, dimensionless over zero].
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)

    def run(sincos):  # the backend's sin/cos, chosen once for the whole batch
        def kernel(q, T_world_base):
            rows = _jacobian_rows_for(robot, q, T_world_base, sincos)
            return (_stack_rows(rows, _batch_shape(q, T_world_base), q.dtype),)

        return _map_chunks(kernel, q, T_world_base, [(6, robot.n_joints)])[0]

    return _fastmath.dispatch(run)


def jacobian_autodiff(robot: Robot, q, T_world_base=None) -> jax.Array:
    """The same geometric Jacobian, from ``jax.jacfwd`` of :func:`fk` (a cross-check).

    The linear rows are ``∂p/∂q``; the angular rows are ``vee(∂R/∂q · Rᵀ)``.
    Returns ``(..., 6, n)``.
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)

    def single(qi, Tb):
        return fk(robot, qi, Tb)

    def jac_one(qi, Tb):
        T = single(qi, Tb)
        dT = jax.jacfwd(single)(qi, Tb)  # (4, 4, n)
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
    """``det J(q)`` of the 6×6 geometric Jacobian of a six-joint arm, ``(..., 6)`` → ``(...,)``.

    The determinant does not depend on the base pose (a rotation of both blocks) nor on the
    tool point (a unimodular change of reference point), only on the arm's own joints.
    For the UR family it factorises in closed form (see :mod:`jaxkin.singularity`):
    ``det J = a2·a3·sin θ3·sin θ5·(a2·cos θ2 + a3·cos(θ2+θ3) + d5·sin(θ2+θ3+θ4))``;
    the general LU determinant is used for any other geometry.
    """
    robot, q, _ = _prepare(robot, q, None)
    if robot.n_joints != 6:
        raise ValueError(
            f"jacobian_det needs a square Jacobian (6 joints), robot {robot.name!r} has "
            f"{robot.n_joints}: use manipulability(..., measure='yoshikawa')"
        )
    if robot.family != "ur":
        return jnp.linalg.det(jacobian(robot, q))

    def body(sincos):
        s, c = sincos(q + robot.theta_offset)
        s2, s3, s4, s5 = s[..., 1], s[..., 2], s[..., 3], s[..., 4]
        c2, c3, c4 = c[..., 1], c[..., 2], c[..., 3]
        s23, c23 = s2 * c3 + c2 * s3, c2 * c3 - s2 * s3
        s234 = s23 * c4 + c23 * s4
        a2, a3, d5 = robot.a[1], robot.a[2], robot.d[4]
        return (a2 * a3) * (s3 * s5) * (a2 * c2 + a3 * c23 + d5 * s234)

    return _fastmath.dispatch(body)


_MEASURES = (
    "yoshikawa",
    "min_singular",
    "inverse_condition",
    "yoshikawa_translational",
    "min_singular_translational",
    "inverse_condition_translational",
)


def singular_values(robot: Robot, q, T_world_base=None, *, translational: bool = False):
    """Singular values of the Jacobian, descending: ``(..., min(6, n))`` (``(..., min(3, n))``
    for ``J_v``).

    Gradients are finite everywhere (only singular values are differentiated, never vectors).
    """
    J = jacobian(robot, q, T_world_base)
    if translational:
        J = J[..., :3, :]
    return jnp.linalg.svd(J, compute_uv=False)


def manipulability(robot: Robot, q, T_world_base=None, *, measure: str = "yoshikawa") -> jax.Array:
    """Manipulability of the arm at ``q``, ``(..., n)`` → ``(...,)``.

    Measures (``_translational`` variants use the 3×6 linear block ``J_v`` only, which is
    unit-consistent [m/rad]; the full ones mix metres and radians, so they depend on the tool
    offset and are best compared between poses of the same tool):

    * ``"yoshikawa"``: ``sqrt(det(J Jᵀ))`` (volume of the velocity ellipsoid; ``|det J|`` for
      six joints, zero for fewer than six).
    * ``"min_singular"``: ``σ_min(J)`` — the worst-direction gain; zero at any singularity.
    * ``"inverse_condition"``: ``σ_min / σ_max`` in ``[0, 1]`` (isotropy).
    * ``"yoshikawa_translational"``: ``sqrt(det(J_v J_vᵀ)) = Π σ_i(J_v)`` [m³].
    * ``"min_singular_translational"``, ``"inverse_condition_translational"``.

    All values and gradients are finite at singular configurations.
    """
    if measure not in _MEASURES:
        raise ValueError(f"measure must be one of {_MEASURES}, got {measure!r}")
    if measure == "yoshikawa" and robot.n_joints == 6:  # |det J| does not depend on the base
        _prepare(robot, q, T_world_base)  # pose; it is checked alike
        return jnp.abs(jacobian_det(robot, q))
    if measure == "yoshikawa" and robot.n_joints < 6:
        robot, q, T_world_base = _prepare(robot, q, T_world_base)
        return jnp.zeros(_batch_shape(q, T_world_base), q.dtype)
    sv = singular_values(robot, q, T_world_base, translational=measure.endswith("_translational"))
    base = measure.removesuffix("_translational")
    if base == "yoshikawa":
        return jnp.prod(sv, axis=-1)
    if base == "min_singular":
        return sv[..., -1]
    return sv[..., -1] / sv[..., 0]


def fk_frames_reference(robot: Robot, q, T_world_base=None) -> jax.Array:
    """``frame_0 … frame_n`` as plain products of ``4×4`` matrices,
    ``frame_i = frame_{i-1}·M_i(q_i)·T_links[i]`` — the law of :func:`fk_frames` in its
    textbook form (for a DH-built robot the links are formed from ``robot.dh`` here, so
    derivatives with respect to the table propagate).

    A small graph, fast to compile under nested ``jacfwd``/``grad`` (the dynamics and the
    implicit-gradient rule of :func:`jaxkin.ik` use it), and an independent cross-check of the
    fast paths. No input checks.

    Args:
        robot: the arm. q: ``(..., n)`` joint values [rad or m].
        T_world_base: optional ``(4, 4)`` or ``(..., 4, 4)`` base pose.
    Returns:
        ``(..., n+1, 4, 4)`` frames in the world (the base when ``T_world_base`` is None).
    """
    q = jnp.asarray(q)
    if robot.dh is not None:
        dh = robot.dh
        links = dh_links(dh.d, dh.a, dh.alpha, dh.theta_offset).astype(q.dtype)
    else:
        links = robot.T_links.astype(q.dtype)
    zero, one = jnp.zeros_like(q[..., 0]), jnp.ones_like(q[..., 0])
    T = jnp.broadcast_to(links[0], q.shape[:-1] + (4, 4))
    if T_world_base is not None:
        T = jnp.asarray(T_world_base, q.dtype) @ T
    frames = [T]
    for i, kind in enumerate(robot.joint_types):
        qi = q[..., i]
        if kind == "revolute":
            c, s = jnp.cos(qi), jnp.sin(qi)
            rows = [[c, -s, zero, zero], [s, c, zero, zero], [zero, zero, one, zero]]
        else:
            rows = [[one, zero, zero, zero], [zero, one, zero, zero], [zero, zero, one, qi]]
        rows.append([zero, zero, zero, one])
        T = T @ jnp.stack([jnp.stack(r, -1) for r in rows], -2) @ links[i + 1]
        frames.append(T)
    return jnp.stack(frames, -3)


def fk_reference(robot: Robot, q, T_world_base=None) -> jax.Array:
    """Tool pose ``(..., 4, 4)`` from :func:`fk_frames_reference` (same arguments): the law
    of :func:`fk` as plain ``4×4`` products, for nested differentiation and cross-checks."""
    frames = fk_frames_reference(robot, q, T_world_base)
    return frames[..., -1, :, :] @ robot.T_flange_tool.astype(frames.dtype)
