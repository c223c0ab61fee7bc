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

Implementation: the Newton–Euler recursion is unrolled over the six joints (a static count)
in struct-of-arrays form — every vector is a triple of ``(...,)`` arrays and each
``Rz(θ)·Rx(α)`` rotation costs a few multiply–adds — so any leading batch dimensions are
handled elementwise, XLA fuses the whole pass into one loop, and ``jit``/``vmap``/``grad``
compose with it. Each link enters through its spatial inertia about its own frame origin
(mass ``m``, first moment ``h = m·c``, rotational inertia ``I_o``), so the payload simply adds
to link 6 and a massless link is no special case.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.kinematics import check_pose, check_q
from jaxkin.robot import N_JOINTS, Robot, validate_robot

#: standard gravity in the world frame [m/s²] (world z up)
GRAVITY = (0.0, 0.0, -9.81)

# ---------------------------------------------------------------------------------------
# input checking
# ---------------------------------------------------------------------------------------


def _check_like_q(x, name: str, dtype) -> jax.Array:
    x = check_q(x, name)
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
    q = check_q(q)
    dtype = q.dtype
    qd = _check_like_q(qd, "qd", dtype)
    qdd = _check_like_q(qdd, "qdd", dtype)
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    g = _check_gravity(gravity, dtype)
    if T_world_base is not None:
        T = check_pose(T_world_base).astype(dtype)
        # gravity in the base frame: R_world_baseᵀ · g_world
        g = jnp.einsum("...ji,...j->...i", T[..., :3, :3], g)
    shapes = [q.shape[:-1], qd.shape[:-1], qdd.shape[:-1], g.shape[:-1]]
    try:
        batch = jnp.broadcast_shapes(*shapes)
    except ValueError as err:
        raise ValueError(
            "q, qd, qdd (..., 6), gravity (..., 3) and T_world_base (..., 4, 4) must have "
            f"broadcastable batch shapes, got {[tuple(s) for s in shapes]}"
        ) from err
    q, qd, qdd = (jnp.broadcast_to(x, batch + (N_JOINTS,)) for x in (q, qd, qdd))
    g = jnp.broadcast_to(g, batch + (3,))
    return robot, q, qd, qdd, g


# ---------------------------------------------------------------------------------------
# struct-of-arrays vector algebra: a vector is a tuple (x, y, z) of arrays
# ---------------------------------------------------------------------------------------


def _add(*vs):
    return tuple(sum(v[k] for v in vs) for k in range(3))


def _scale(s, v):
    return (s * v[0], s * v[1], s * v[2])


def _cross(u, v):
    return (
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    )


def _matvec(M, v):
    """Constant ``(3, 3)`` matrix times a vector."""
    return tuple(M[r, 0] * v[0] + M[r, 1] * v[1] + M[r, 2] * v[2] for r in range(3))


def _rot_t(c, s, ca, sa, v):
    """``Rᵀ·v`` for ``R = Rz(θ)·Rx(α)`` (frame ``i-1`` coordinates → frame ``i``)."""
    wx = c * v[0] + s * v[1]
    wy = -s * v[0] + c * v[1]
    wz = v[2]
    return (wx, ca * wy + sa * wz, -sa * wy + ca * wz)


def _rot(c, s, ca, sa, v):
    """``R·v`` for ``R = Rz(θ)·Rx(α)`` (frame ``i`` coordinates → frame ``i-1``)."""
    ux = v[0]
    uy = ca * v[1] - sa * v[2]
    uz = sa * v[1] + ca * v[2]
    return (c * ux - s * uy, s * ux + c * uy, uz)


def _spatial_inertias(robot: Robot):
    """Per link: mass ``m``, first moment ``h = m·c`` and inertia ``I_o`` about the frame origin.

    The payload (a point mass in the tool frame) is merged into link 6.
    Returns ``(m (6,), h (6, 3), I_o (6, 3, 3))`` in DH-frame-``i`` coordinates.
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
    m = m.at[5].add(mp)
    h = h.at[5].add(mp * r_p)
    I_o = I_o.at[5].add(shift(mp, r_p))
    return m, h, I_o


def _rnea(robot: Robot, q, qd, qdd, g_base):
    """The recursion itself on prepared, broadcast inputs; returns ``(..., 6)`` torques."""
    theta = q + robot.theta_offset
    c, s = jnp.cos(theta), jnp.sin(theta)
    ca, sa = jnp.cos(robot.alpha), jnp.sin(robot.alpha)
    m, h, I_o = _spatial_inertias(robot)
    zero = jnp.zeros_like(q[..., 0])

    omega = (zero, zero, zero)
    alpha = (zero, zero, zero)
    acc = (-g_base[..., 0], -g_base[..., 1], -g_base[..., 2])  # gravity as base acceleration
    forces, moments, rots, p_stars, axes = [], [], [], [], []
    for i in range(N_JOINTS):
        rot = (c[..., i], s[..., i], ca[i], sa[i])
        z = (zero, zero + sa[i], zero + ca[i])  # joint axis z_{i-1} in frame i
        p_star = (zero + robot.a[i], zero + sa[i] * robot.d[i], zero + ca[i] * robot.d[i])
        omega_prev = _rot_t(*rot, omega)
        omega = _add(omega_prev, _scale(qd[..., i], z))
        alpha = _add(
            _rot_t(*rot, alpha),
            _scale(qdd[..., i], z),
            _cross(omega_prev, _scale(qd[..., i], z)),
        )
        acc = _add(_rot_t(*rot, acc), _cross(alpha, p_star), _cross(omega, _cross(omega, p_star)))
        hi = (h[i, 0], h[i, 1], h[i, 2])
        # Newton: F = m·a_o + α × h + ω × (ω × h);  Euler about o: N = I_o·α + ω × I_o·ω + h × a_o
        force = _add(_scale(m[i], acc), _cross(alpha, hi), _cross(omega, _cross(omega, hi)))
        moment = _add(
            _matvec(I_o[i], alpha), _cross(omega, _matvec(I_o[i], omega)), _cross(hi, acc)
        )
        forces.append(force)
        moments.append(moment)
        rots.append(rot)
        p_stars.append(p_star)
        axes.append(z)

    taus = [None] * N_JOINTS
    f_next = (zero, zero, zero)  # force/moment that link i+1 receives, in frame i+1
    n_next = (zero, zero, zero)
    for i in reversed(range(N_JOINTS)):
        if i + 1 < N_JOINTS:
            f_child = _rot(*rots[i + 1], f_next)
            n_child = _rot(*rots[i + 1], n_next)
        else:
            f_child, n_child = f_next, n_next
        f = _add(forces[i], f_child)
        # moment about origin i-1 (on joint i's axis): own + child's + lever of the total force
        n = _add(moments[i], n_child, _cross(p_stars[i], f))
        z = axes[i]
        taus[i] = n[0] * z[0] + n[1] * z[1] + n[2] * z[2]
        f_next, n_next = f, n
    return jnp.stack(taus, axis=-1)


# ---------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------


def inverse_dynamics(robot: Robot, q, qd, qdd, T_world_base=None, gravity=GRAVITY) -> jax.Array:
    """Joint torques for a motion, by the recursive Newton–Euler algorithm.

    Args:
        robot: the arm (link masses, centres of mass, inertias, payload, tool).
        q: ``(..., 6)`` joint angles [rad].
        qd: ``(..., 6)`` joint velocities [rad/s].
        qdd: ``(..., 6)`` joint accelerations [rad/s²].
        T_world_base: optional ``(4, 4)`` or ``(..., 4, 4)`` base pose in the world; only its
            rotation matters (it turns ``gravity`` into the base frame). ``None``: the base
            frame is the world frame.
        gravity: ``(3,)`` or ``(..., 3)`` gravitational acceleration in the world [m/s²];
            ``(0, 0, 0)`` for none.
    Returns:
        ``(..., 6)`` joint torques [N·m] (batch dims broadcast), in ``q``'s dtype:
        ``τ = M(q)·q̈ + C(q, q̇)·q̇ + g(q)``.
    Raises:
        ValueError: wrong shapes, non-float or non-finite inputs, non-broadcastable batches.
    """
    robot, q, qd, qdd, g = _prepare(robot, q, qd, qdd, T_world_base, gravity)
    return _rnea(robot, q, qd, qdd, g)


def gravity_torques(robot: Robot, q, T_world_base=None, gravity=GRAVITY) -> jax.Array:
    """Static holding torques ``g(q)`` [N·m], ``(..., 6)`` → ``(..., 6)`` (the seed's check).

    Same model and arguments as :func:`inverse_dynamics` with ``q̇ = q̈ = 0``.
    """
    q = check_q(q)
    zero = jnp.zeros_like(q)
    return inverse_dynamics(robot, q, zero, zero, T_world_base, gravity)


def mass_matrix(robot: Robot, q) -> jax.Array:
    """Joint-space inertia matrix ``M(q)`` [kg·m²], ``(..., 6)`` → ``(..., 6, 6)``.

    Column ``j`` is the inverse dynamics at ``q̇ = 0``, ``q̈ = e_j`` without gravity; symmetric
    positive definite for a physical model. Includes the payload.
    """
    q = check_q(q)
    eye = jnp.eye(N_JOINTS, dtype=q.dtype)
    zero = jnp.zeros(3, q.dtype)
    # row j of the result is τ for q̈ = e_j, i.e. column j of M (M is symmetric)
    cols = inverse_dynamics(robot, q[..., None, :], jnp.zeros_like(eye), eye, None, zero)
    return jnp.swapaxes(cols, -1, -2)


def bias_torques(robot: Robot, q, qd, T_world_base=None, gravity=GRAVITY) -> jax.Array:
    """Coriolis, centrifugal and gravity torques ``C(q, q̇)·q̇ + g(q)`` [N·m], ``(..., 6)``."""
    q = check_q(q)
    return inverse_dynamics(robot, q, qd, jnp.zeros_like(q), T_world_base, gravity)


def forward_dynamics(robot: Robot, q, qd, tau, T_world_base=None, gravity=GRAVITY) -> jax.Array:
    """Joint accelerations [rad/s²] under joint torques ``tau`` [N·m]: ``M⁻¹·(τ − C·q̇ − g)``.

    Args as :func:`inverse_dynamics`, with ``tau`` ``(..., 6)`` in place of ``qdd``.
    Returns ``(..., 6)`` (batch dims broadcast).
    """
    q = check_q(q)
    tau = _check_like_q(tau, "tau", q.dtype)
    bias = bias_torques(robot, q, qd, T_world_base, gravity)
    M = mass_matrix(robot, q)
    rhs = tau - bias
    M = jnp.broadcast_to(M, rhs.shape[:-1] + M.shape[-2:])
    return jnp.linalg.solve(M, rhs[..., None])[..., 0]
