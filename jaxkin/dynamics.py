"""Rigid-body dynamics of the DH chain: recursive Newton–Euler inverse dynamics and friends.

Model (see :mod:`jaxkin.robot`): link ``i`` (1..6) moves with joint ``i``, which turns about
the z-axis of DH frame ``i-1``; its mass ``link_mass[i]``, centre of mass ``link_com[i]`` (in
DH frame ``i``) and inertia ``link_inertia[i]`` (about the centre of mass, frame-``i`` axes)
come from the :class:`~jaxkin.robot.Robot`. The payload is a point mass ``payload_mass`` at
``payload_com`` in the tool frame (``T_flange_tool`` after the flange, DH frame 6), rigidly
attached to link 6. The base is fixed; gravity is given in the world and rotated into the
base by ``T_world_base``.

Conventions: joint torques [N·m] are the torques the motors must apply about their joint
axes (positive along ``z_{i-1}``), so that ``τ = M(q)·q̈ + C(q, q̇)·q̇ + g(q)``. Angles in rad,
velocities rad/s, accelerations rad/s², gravity m/s².

Implementation: the Newton–Euler recursion in base coordinates — the outward pass (angular
velocities and accelerations, accelerations of the frame origins) and the inward pass (forces
and moments) — unrolled over the ``n`` joints in struct-of-arrays form (:mod:`jaxkin._soa`:
every vector a triple of batch-shaped arrays, the frames from the kinematics' fast path), so
XLA fuses it into a few vectorised elementwise loops and any leading batch dimensions
broadcast; ``jit``/``vmap``/``grad`` compose with it. The same sums written with every quantity
stacked over the joints, ``(..., n, 3)``, as prefix and suffix sums are kept as
:func:`_rnea_reference`, the tests' second implementation (about 100× slower on XLA's CPU
backend). Each link enters through its spatial inertia about its own frame origin (mass ``m``,
first moment ``h = m·c``, rotational inertia ``I_o``), so the payload simply adds to link 6 and
a massless link is no special case.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin._fastmath import dispatch
from jaxkin._soa import _cross, _dot, _frames, _full, _lin, _vadd, _vsub
from jaxkin.kinematics import (
    check_angles,
    check_batch_shapes,
    check_pose,
    check_q,
    fk_frames_reference,
)
from jaxkin.robot import Robot, validate_robot

#: standard gravity in the world frame [m/s²] (world z up)
GRAVITY = (0.0, 0.0, -9.81)

# ---------------------------------------------------------------------------------------
# input checking
# ---------------------------------------------------------------------------------------


def _check_like_q(x, name: str, dtype, n: int) -> jax.Array:
    x = check_q(x, name, n)
    return x.astype(dtype)


def _check_gravity(gravity, dtype) -> jax.Array:
    g = jnp.asarray(gravity)
    if not (jnp.issubdtype(g.dtype, jnp.floating) or jnp.issubdtype(g.dtype, jnp.integer)):
        raise ValueError(f"gravity must be a numeric array, got dtype {g.dtype}")
    if g.ndim < 1 or g.shape[-1] != 3:
        raise ValueError(f"gravity must have shape (..., 3) [m/s²], got {tuple(g.shape)}")
    if not isinstance(g, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(g))):
        raise ValueError("gravity must be finite, got NaN or infinite values")
    return g.astype(dtype)


def _prepare(robot: Robot, q, qd, qdd, T_world_base, gravity):
    """Validate, cast everything to ``q``'s dtype and broadcast to one batch shape."""
    validate_robot(robot)
    n = robot.n_joints
    q = check_q(q, n=n)
    dtype = q.dtype
    qd = _check_like_q(qd, "qd", dtype, n)
    qdd = _check_like_q(qdd, "qdd", dtype, n)
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    check_angles(robot, q)
    g = _check_gravity(gravity, dtype)
    shapes = dict(q=(q.shape, 1), qd=(qd.shape, 1), qdd=(qdd.shape, 1), gravity=(g.shape, 1))
    if T_world_base is not None:
        T = check_pose(T_world_base).astype(dtype)
        batch = check_batch_shapes(**shapes, T_world_base=(T.shape, 2))
        # gravity in the base frame: R_world_baseᵀ · g_world
        g = jnp.einsum("...ji,...j->...i", T[..., :3, :3], g)
    else:
        batch = check_batch_shapes(**shapes)
    q, qd, qdd = (jnp.broadcast_to(x, batch + (n,)) for x in (q, qd, qdd))
    g = jnp.broadcast_to(g, batch + (3,))
    return robot, q, qd, qdd, g


# ---------------------------------------------------------------------------------------
# the recursion, vectorised over the joints
# ---------------------------------------------------------------------------------------


def _spatial_inertias(robot: Robot):
    """Per link: mass ``m``, first moment ``h = m·c`` and inertia ``I_o`` about the frame origin.

    The payload (a point mass in the tool frame) is merged into the last link.
    Returns ``(m (n,), h (n, 3), I_o (n, 3, 3))`` in ``frame_i`` coordinates.
    """
    m = robot.link_mass
    c = robot.link_com
    eye = jnp.eye(3, dtype=m.dtype)

    def shift(mass, r):  # parallel-axis term m·(|r|²·E − r·rᵀ)
        return mass[..., None, None] * (
            jnp.sum(r * r, -1)[..., None, None] * eye - r[..., :, None] * r[..., None, :]
        )

    h = m[:, None] * c
    I_o = robot.link_inertia + shift(m, c)
    T = robot.T_flange_tool
    r_p = T[:3, :3] @ robot.payload_com + T[:3, 3]  # payload position in frame 6
    mp = robot.payload_mass
    m = m.at[-1].add(mp)
    h = h.at[-1].add(mp * r_p)
    I_o = I_o.at[-1].add(shift(mp, r_p))
    return m, h, I_o


def _shift_in(x):
    """``x[..., i-1, :]`` for joint ``i`` along axis -2, zero for the first joint."""
    return jnp.concatenate([jnp.zeros_like(x[..., :1, :]), x[..., :-1, :]], axis=-2)


def _rev_cumsum(x):
    """``Σ_{k ≥ i} x[..., k, :]`` along axis -2."""
    return jnp.flip(jnp.cumsum(jnp.flip(x, -2), axis=-2), -2)


@jax.jit
def _rnea(robot: Robot, q, qd, qdd, g_base):
    """The recursion on prepared, broadcast inputs; returns ``(..., n)`` torques.

    The same sums as :func:`_rnea_reference`, in struct-of-arrays form (see
    :mod:`jaxkin._soa`): every vector is a triple of ``(...,)`` arrays, the frames come from
    the kinematics' fast path (polynomial sin/cos, structural zeros folded at trace time) in
    the base frame, and the outward and inward recursions are unrolled over the ``n`` joints,
    so XLA fuses the whole recursion into a few vectorised elementwise loops. Its derivatives
    are those of :func:`_rnea_reference` (a custom JVP): the same values, and a differentiated
    program (the placement optimiser's gradient) that stays as small and as quick to compile as
    before. Jitted on its own so that an eager call compiles one program (cached per shape and
    dtype) rather than dispatching each operation; inside an outer ``jit`` it is inlined.
    """
    return _rnea_fast(robot, q, qd, qdd, g_base)


@jax.custom_jvp
def _rnea_fast(robot: Robot, q, qd, qdd, g_base):
    return dispatch(lambda sincos: _rnea_soa(robot, q, qd, qdd, g_base, sincos))


@_rnea_fast.defjvp
def _rnea_fast_jvp(primals, tangents):
    _, dtau = jax.jvp(_rnea_reference, primals, tangents)
    return _rnea_fast(*primals), dtau


def _rnea_soa(robot: Robot, q, qd, qdd, g_base, sincos):
    frames = _frames(robot, q, None, sincos)  # frame_0 … frame_n in the base, SoA
    n = robot.n_joints
    m, h, I_o = _spatial_inertias(robot)
    g = tuple(-g_base[..., k] for k in range(3))
    omega, alpha, acc = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), g
    force, moment = [], []
    for i in range(n):
        x, y, z, o = frames[i + 1]  # frame i, attached to link i
        Z, o_prev = frames[i][2], frames[i][3]  # joint i's axis z_{i-1} and origin o_{i-1}
        r = _vsub(o, o_prev)
        qd_i, qdd_i = qd[..., i], qdd[..., i]
        if robot.joint_types[i] == "revolute":
            w = _lin((qd_i, Z))
            alpha = _vadd(_vadd(alpha, _lin((qdd_i, Z))), _cross(omega, w))
            omega = _vadd(omega, w)
            slide = (0.0, 0.0, 0.0)
        else:
            v = _lin((qd_i, Z))
            slide = _vadd(_lin((qdd_i, Z)), _lin((2.0, _cross(omega, v))))
        acc = _vadd(
            acc,
            _vadd(_vadd(_cross(alpha, r), _cross(omega, _cross(omega, r))), slide),
        )

        # link i's loads about its origin o_i, in base axes: R·h, R·I_o·Rᵀ·v
        def rot(v, x=x, y=y, z=z):
            return _lin((v[0], x), (v[1], y), (v[2], z))

        def rot_t(v, x=x, y=y, z=z):
            return tuple(_dot(c, v) for c in (x, y, z))

        def inertia(v, i=i, rot=rot, rot_t=rot_t):
            u = rot_t(v)
            return rot(tuple(_dot(tuple(I_o[i, r, c] for c in range(3)), u) for r in range(3)))

        hw = rot(tuple(h[i, k] for k in range(3)))
        force.append(
            _vadd(
                _vadd(_lin((m[i], acc)), _cross(alpha, hw)),
                _cross(omega, _cross(omega, hw)),
            )
        )
        moment.append(_vadd(_vadd(inertia(alpha), _cross(omega, inertia(omega))), _cross(hw, acc)))
    # inward: f_i = Σ_{k≥i} F_k; moment about o_{i-1}: Σ_{k≥i} (N_k + o_k × F_k) − o_{i-1} × f_i
    tau = [None] * n
    f, nk = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for i in reversed(range(n)):
        o, Z, o_prev = frames[i + 1][3], frames[i][2], frames[i][3]
        f = _vadd(f, force[i])
        nk = _vadd(nk, _vadd(moment[i], _cross(o, force[i])))
        if robot.joint_types[i] == "revolute":
            tau[i] = _dot(_vsub(nk, _cross(o_prev, f)), Z)
        else:
            tau[i] = _dot(f, Z)
    return _stack_minor([_full(t, q.shape[:-1], q.dtype) for t in tau])


def _stack_minor(values):
    """``n`` arrays ``(...,)`` → ``(..., n)``, written as ``Σ_i v_i·e_i``.

    ``jnp.stack(values, -1)`` is a concatenation, which XLA's CPU backend fuses with its
    producers as a per-element select: every output element re-evaluates its operand's whole
    expression, so the unrolled recursion ran about 30× slower than its arithmetic. The
    weighted sum is one elementwise loop in which the operands' shared subexpressions are
    computed once (the zeros of ``e_i`` are exact, so the values are unchanged)."""
    eye = np.eye(len(values), dtype=values[0].dtype)
    return sum(v[..., None] * eye[i] for i, v in enumerate(values))


def _rnea_reference(robot: Robot, q, qd, qdd, g_base):
    """The recursion on prepared, broadcast inputs in stacked-array form; returns ``(..., n)``
    torques: the textbook statement of the law, kept as the independent cross-check of
    :func:`_rnea` (the tests compare them).

    All quantities are in base coordinates, stacked over the joints as ``(..., n, 3)``, so
    the outward recursions (angular velocity and acceleration, origin accelerations) are
    prefix sums and the inward one (forces, moments) a suffix sum: no loop but the six
    ``3×3`` products that place the DH frames. On XLA's CPU backend its small batched matrix
    products and prefix sums are slow (about 8 µs per configuration); :func:`_rnea` computes
    the same sums in struct-of-arrays form.
    """
    F = fk_frames_reference(robot, q)  # (..., n+1, 4, 4): frame_0 … frame_n in the base
    R, O = F[..., :3, :3], F[..., :3, 3]
    Rp, Op = R[..., :-1, :, :], O[..., :-1, :]  # frame i-1: carries joint i
    R, O = R[..., 1:, :, :], O[..., 1:, :]  # frame i, attached to link i
    Z = Rp[..., :, 2]  # joint i's axis z_{i-1}

    rev = jnp.asarray(robot.revolute, q.dtype)[:, None]  # (n, 1): 1 revolute, 0 prismatic
    # outward: ω_i = Σ_{j≤i} q̇_j z_{j-1} (revolute j);
    # α_i = Σ_{j≤i} (q̈_j z_{j-1} + ω_{j-1} × q̇_j z_{j-1}) (revolute j)
    w = rev * qd[..., None] * Z
    omega = jnp.cumsum(w, axis=-2)
    alpha = jnp.cumsum(rev * qdd[..., None] * Z + jnp.cross(_shift_in(omega), w), axis=-2)
    # origin accelerations: o_{i-1} is on joint i's axis, so for a revolute joint it moves with
    # link i too; a prismatic joint adds its sliding q̈·z and Coriolis 2ω × q̇·z there.
    # Gravity enters as −g at the base.
    r = O - Op
    slide = (1.0 - rev) * (qdd[..., None] * Z + 2.0 * jnp.cross(omega, qd[..., None] * Z))
    acc = jnp.cumsum(jnp.cross(alpha, r) + jnp.cross(omega, jnp.cross(omega, r)) + slide, -2)
    acc = acc - g_base[..., None, :]

    # link loads about each origin o_i, in base axes
    m, h, I_o = _spatial_inertias(robot)
    hw = jnp.einsum("...kij,kj->...ki", R, h)
    Iw = jnp.einsum("...kij,kjl,...kml->...kim", R, I_o, R)
    Iw_omega = jnp.einsum("...kij,...kj->...ki", Iw, omega)
    force = m[:, None] * acc + jnp.cross(alpha, hw) + jnp.cross(omega, jnp.cross(omega, hw))
    moment = (
        jnp.einsum("...kij,...kj->...ki", Iw, alpha)
        + jnp.cross(omega, Iw_omega)
        + jnp.cross(hw, acc)
    )
    # inward: link i carries links i..n; moments about o_{i-1} = Σ_k (N_k + (o_k − o_{i-1}) × F_k)
    f = _rev_cumsum(force)
    n = _rev_cumsum(moment + jnp.cross(O, force)) - jnp.cross(Op, f)
    # a revolute joint carries the moment about its axis, a prismatic one the force along it
    return jnp.sum(jnp.where(rev > 0, n, f) * Z, axis=-1)


# ---------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------


def inverse_dynamics(robot: Robot, q, qd, qdd, T_world_base=None, gravity=GRAVITY) -> jax.Array:
    """Joint torques for a motion, by the recursive Newton–Euler algorithm.

    Args:
        robot: the arm (link masses, centres of mass, inertias, payload, tool).
        q: ``(..., n)`` joint values [rad; m for prismatic joints].
        qd: ``(..., n)`` joint velocities [rad/s or m/s].
        qdd: ``(..., n)`` joint accelerations [rad/s² or m/s²].
        T_world_base: optional ``(4, 4)`` or ``(..., 4, 4)`` base pose in the world; only its
            rotation matters (it turns ``gravity`` into the base frame). ``None``: the base
            frame is the world frame.
        gravity: ``(3,)`` or ``(..., 3)`` gravitational acceleration in the world [m/s²];
            ``(0, 0, 0)`` for none.
    Returns:
        ``(..., n)`` joint torques [N·m] (forces [N] for prismatic joints; batch dims
        broadcast), in ``q``'s dtype:
        ``τ = M(q)·q̈ + C(q, q̇)·q̇ + g(q)``.
    Raises:
        ValueError: wrong shapes, non-float or non-finite inputs, non-broadcastable batches.
    """
    robot, q, qd, qdd, g = _prepare(robot, q, qd, qdd, T_world_base, gravity)
    return _rnea(robot, q, qd, qdd, g)


def gravity_torques(robot: Robot, q, T_world_base=None, gravity=GRAVITY) -> jax.Array:
    """Static holding torques ``g(q)`` [N·m], ``(..., n)`` → ``(..., n)`` (the seed's check).

    Same model and arguments as :func:`inverse_dynamics` with ``q̇ = q̈ = 0``.
    """
    q = check_q(q, n=validate_robot(robot).n_joints)
    zero = jnp.zeros_like(q)
    return inverse_dynamics(robot, q, zero, zero, T_world_base, gravity)


def mass_matrix(robot: Robot, q) -> jax.Array:
    """Joint-space inertia matrix ``M(q)`` [kg·m²], ``(..., n)`` → ``(..., n, n)``.

    Column ``j`` is the inverse dynamics at ``q̇ = 0``, ``q̈ = e_j`` without gravity; symmetric
    positive definite for a physical model. Includes the payload.
    """
    q = check_q(q, n=validate_robot(robot).n_joints)
    eye = jnp.eye(robot.n_joints, dtype=q.dtype)
    zero = jnp.zeros(3, q.dtype)
    # row j of the result is τ for q̈ = e_j, i.e. column j of M (M is symmetric)
    cols = inverse_dynamics(robot, q[..., None, :], jnp.zeros_like(eye), eye, None, zero)
    return jnp.swapaxes(cols, -1, -2)


def bias_torques(robot: Robot, q, qd, T_world_base=None, gravity=GRAVITY) -> jax.Array:
    """Coriolis, centrifugal and gravity torques ``C(q, q̇)·q̇ + g(q)`` [N·m], ``(..., n)``."""
    q = check_q(q, n=validate_robot(robot).n_joints)
    return inverse_dynamics(robot, q, qd, jnp.zeros_like(q), T_world_base, gravity)


def forward_dynamics(robot: Robot, q, qd, tau, T_world_base=None, gravity=GRAVITY) -> jax.Array:
    """Joint accelerations [rad/s²] under joint torques ``tau`` [N·m]: ``M⁻¹·(τ − C·q̇ − g)``.

    Args as :func:`inverse_dynamics`, with ``tau`` ``(..., n)`` in place of ``qdd``.
    Returns ``(..., n)`` (batch dims broadcast).
    """
    q = check_q(q, n=validate_robot(robot).n_joints)
    tau = _check_like_q(tau, "tau", q.dtype, robot.n_joints)
    bias = bias_torques(robot, q, qd, T_world_base, gravity)
    check_batch_shapes(
        tau=(tau.shape, 1), **{"the batch of q, qd, T_world_base, gravity": (bias.shape, 1)}
    )
    M = mass_matrix(robot, q)
    rhs = tau - bias
    M = jnp.broadcast_to(M, rhs.shape[:-1] + M.shape[-2:])
    return jnp.linalg.solve(M, rhs[..., None])[..., 0]
