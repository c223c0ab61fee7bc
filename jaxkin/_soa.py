"""The fast paths of :mod:`jaxkin.kinematics`: the chain in struct-of-arrays form, in chunks.

What makes forward kinematics and Jacobians fast on XLA's CPU backend:

* The DH chain is composed in struct-of-arrays form: each rotation column and the origin are
  triples of ``(...,)`` arrays, so a DH step (``Rz·Tz·Tx·Rx``) costs a handful of
  multiply–adds instead of a 4×4 matrix product. Structural constants — the identity base,
  the UR family's α ∈ {0, ±π/2} and its zero link lengths — are Python numbers folded at trace
  time, so no arithmetic and no array is spent on a zero or a one.
* A general chain (a robot without a DH table) is composed in the same form: a revolute step
  rotates two columns, a prismatic one moves the origin, and each fixed link is one dense
  transform applied to the columns.
* ``sin``/``cos`` of each joint angle come once from a polynomial in plain ``jnp`` arithmetic
  (:mod:`jaxkin._fastmath`; XLA's own ``sin``/``cos`` are scalar library calls, about 14 ns
  each in float64, and are re-evaluated in every fused consumer). Its argument reduction is
  exact for ``|θ| ≤ 2¹³`` rad (float32) / ``2²⁰`` rad (float64); an angle beyond is rejected
  (a ``ValueError`` from the public functions' checks, NaN under ``jit``), so there is one
  code path and every kernel is traced and compiled once.
* For the UR family the Jacobian uses the closed-form planar structure of joints 2–4
  (cylindrical coordinates about joint 1); the tool point is materialised once.
* Results are assembled row by row (XLA writes each row of a ``(..., 4, 4)`` in its own
  vectorised loop; one long concatenation along the last axis is several times slower), and
  batches of more than a few ten thousand configurations are evaluated in cache-sized chunks,
  so those row passes stay in the cache and the result goes to memory once (CPU only: on a
  GPU/TPU the polynomial and the chunks give way to the device's own, see
  :mod:`jaxkin._backend`).
* ``manipulability(measure="yoshikawa")`` is ``|det J|`` in the UR closed form.

Private to jaxkin: :mod:`jaxkin.kinematics` is the public API (argument checks, shapes,
docstrings); this module holds only how the frames and Jacobian rows are computed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import _backend
from jaxkin.robot import Robot

# ---------------------------------------------------------------------------------------
# the DH chain in struct-of-arrays form
#
# A "scalar" is either a Python float (a structural constant: exactly 0, ±1, ...) or an array
# of the batch shape; a "vec" is a tuple of three scalars (x, y, z); a frame is the tuple
# (x-axis, y-axis, z-axis, origin). The helpers below fold the structural constants at trace
# time, so the identity base, the UR family's α ∈ {0, ±π/2} and its zero link lengths cost
# no arithmetic at all, and nothing of size N is ever materialised for a zero or a one.
# ---------------------------------------------------------------------------------------

# the UR family's static DH structure (see Robot.family): (sin α, cos α) per joint and which
# a_i, d_i can be non-zero
_UR_SIN_COS_ALPHA = ((1.0, 0.0), (0.0, 1.0), (0.0, 1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0))
_UR_A_FREE = (False, True, True, False, False, False)
_UR_D_FREE = (True, False, False, True, True, True)


def _const(x) -> bool:
    return isinstance(x, float | int)


def _mul(a, b):
    if _const(a) and _const(b):
        return float(a * b)
    if _const(b):
        a, b = b, a
    if _const(a):
        if a == 0:
            return 0.0
        if a == 1:
            return b
        if a == -1:
            return -b
    return a * b


def _add(a, b):
    if _const(a) and _const(b):
        return float(a + b)
    if _const(a) and a == 0:
        return b
    if _const(b) and b == 0:
        return a
    return a + b


def _neg(a):
    return -a if not _const(a) else float(-a)


def _sub(a, b):
    return _add(a, _neg(b))


def _lin(*terms):
    """Σ scalar_k · vec_k for (scalar, vec) pairs."""
    out = []
    for i in range(3):
        acc = 0.0
        for s, v in terms:
            acc = _add(acc, _mul(s, v[i]))
        out.append(acc)
    return tuple(out)


def _vadd(u, v):
    return tuple(_add(a, b) for a, b in zip(u, v, strict=True))


def _vsub(u, v):
    return tuple(_sub(a, b) for a, b in zip(u, v, strict=True))


def _cross(u, v):
    return (
        _sub(_mul(u[1], v[2]), _mul(u[2], v[1])),
        _sub(_mul(u[2], v[0]), _mul(u[0], v[2])),
        _sub(_mul(u[0], v[1]), _mul(u[1], v[0])),
    )


def _dot(u, v):
    return _add(_add(_mul(u[0], v[0]), _mul(u[1], v[1])), _mul(u[2], v[2]))


_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))


def _dh_structure(robot: Robot):
    """Per joint ``(sin α, cos α, a, d)``: Python constants where the family fixes them."""
    if robot.family == "ur":
        return [
            (sa, ca, robot.a[i] if _UR_A_FREE[i] else 0.0, robot.d[i] if _UR_D_FREE[i] else 0.0)
            for i, (sa, ca) in enumerate(_UR_SIN_COS_ALPHA)
        ]
    sa, ca = jnp.sin(robot.alpha), jnp.cos(robot.alpha)
    return [(sa[i], ca[i], robot.a[i], robot.d[i]) for i in range(robot.n_joints)]


def _base_frame(T_world_base):
    if T_world_base is None:
        return _IDENTITY
    return tuple(tuple(T_world_base[..., r, k] for r in range(3)) for k in range(4))


def _joint_sincos(robot: Robot, q: jax.Array, sincos):
    """``sin θ_i``, ``cos θ_i`` as two lists of six ``(...,)`` arrays, ``θ = q + θ_offset``.

    Evaluated on the joint-major ``(6, ...)`` layout, so each joint's values are contiguous:
    XLA then vectorises every fusion that reads one of them (in the Jacobian, strided
    ``q[..., i]`` slices made it re-derive single columns in scalar loops). The FK chain keeps
    the ``(..., 6)`` layout, which measured as fast or faster there.
    """
    s, c = sincos(jnp.moveaxis(q + robot.theta_offset, -1, 0))
    n = robot.n_joints
    return [s[i] for i in range(n)], [c[i] for i in range(n)]


def _dh_frames(robot: Robot, q: jax.Array, T_world_base, sincos):
    """World frames 0..6 (base, then after each joint) as struct-of-arrays tuples.

    Each step is ``Rz(θ)·Tz(d)·Tx(a)·Rx(α)`` applied to the columns: the rotated x-axis
    ``u = cθ·x + sθ·y`` and y-axis ``w = cθ·y − sθ·x``, then ``y' = cα·w + sα·z``,
    ``z' = cα·z − sα·w``, ``o' = o + a·u + d·z``. ``sin θ``/``cos θ`` are computed once per
    joint (:func:`jaxkin._fastmath.sincos`).
    """
    s, c = sincos(q + robot.theta_offset)
    n = robot.n_joints
    return _dh_frames_cs(
        robot, [c[..., i] for i in range(n)], [s[..., i] for i in range(n)], T_world_base
    )


def _dh_frames_cs(robot: Robot, c, s, T_world_base):
    """:func:`_dh_frames` from ``cos θ_i``, ``sin θ_i`` given as two lists of ``n`` scalars
    (arrays of the batch shape, ``θ = q + θ_offset``): the DH chain's one law, also fed by a
    closed form that already holds each joint's cosine and sine."""
    frame = _base_frame(T_world_base)
    frames = [frame]
    for i, (sa, ca, a, d) in enumerate(_dh_structure(robot)):
        x, y, z, o = frame
        ci, si = c[i], s[i]
        u = _lin((ci, x), (si, y))
        w = _lin((ci, y), (_neg(si), x))
        frame = (
            u,
            _lin((ca, w), (sa, z)),
            _lin((ca, z), (_neg(sa), w)),
            _vadd(o, _lin((a, u), (d, z))),
        )
        frames.append(frame)
    return frames


def _apply(frame, T):
    """SoA frame · a fixed rigid transform given by its top rows ``T[r][k]`` (r < 3): a
    ``(4, 4)`` array or nested lists whose Python-number entries fold (SoA)."""
    x, y, z, o = frame
    cols = tuple(_lin((T[0][k], x), (T[1][k], y), (T[2][k], z)) for k in range(3))
    origin = _vadd(o, _lin((T[0][3], x), (T[1][3], y), (T[2][3], z)))
    return cols + (origin,)


def _apply_tool(robot: Robot, frame):
    """Flange frame (SoA) → tool frame (SoA)."""
    return _apply(frame, robot.T_flange_tool)


def _chain_frames(robot: Robot, q: jax.Array, T_world_base, sincos):
    """World frames ``0..n`` of a general chain (see :class:`~jaxkin.robot.Robot`), SoA.

    ``frame_i = frame_{i-1}·M_i(q_i)·T_links[i]``: a revolute step rotates the x/y columns
    (``u = c·x + s·y``, ``w = c·y − s·x``), a prismatic one moves the origin along z, and each
    fixed link is one dense :func:`_apply`.
    """
    s, c = sincos(q)
    links = [_link_entries(robot, i) for i in range(robot.n_joints + 1)]
    frame = _apply(_base_frame(T_world_base), links[0])
    frames = [frame]
    for i, kind in enumerate(robot.joint_types):
        x, y, z, o = frame
        if kind == "revolute":
            ci, si = c[..., i], s[..., i]
            frame = (_lin((ci, x), (si, y)), _lin((ci, y), (_neg(si), x)), z, o)
        else:
            frame = (x, y, z, _vadd(o, _lin((q[..., i], z))))
        frame = _apply(frame, links[i + 1])
        frames.append(frame)
    return frames


def _link_entries(robot: Robot, i: int):
    """``T_links[i]``'s top three rows as nested lists: Python numbers where
    :attr:`~jaxkin.robot.Robot.link_structure` makes them structural, array scalars else."""
    T = robot.T_links[i]
    pattern = robot.link_structure[i] if robot.link_structure is not None else None
    return [
        [T[r, k] if pattern is None or pattern[r][k] is None else pattern[r][k] for k in range(4)]
        for r in range(3)
    ]


def _frames(robot: Robot, q: jax.Array, T_world_base, sincos):
    """World frames ``0..n`` (SoA): the DH fast path when the robot has a DH table."""
    if robot.dh is not None:
        return _dh_frames(robot, q, T_world_base, sincos)
    return _chain_frames(robot, q, T_world_base, sincos)


def _full(x, shape, dtype) -> jax.Array:
    if _const(x):
        return jnp.full(shape, x, dtype)
    return jnp.broadcast_to(x, shape).astype(dtype)


def _stack_rows(rows, shape, dtype) -> jax.Array:
    """Nested list of scalars (rows × columns) → ``(*shape, n_rows, n_cols)``.

    Rows are stacked outermost: XLA's CPU backend then writes each row in its own vectorised
    loop, which is several times faster than one loop over a long minor-axis concatenation.
    """
    return jnp.stack(
        [jnp.stack([_full(v, shape, dtype) for v in row], axis=-1) for row in rows], axis=-2
    )


def _to_matrix(frame, shape, dtype) -> jax.Array:
    """SoA frame → ``(*shape, 4, 4)``."""
    rows = [[frame[k][r] for k in range(4)] for r in range(3)]
    rows.append([0.0, 0.0, 0.0, 1.0])
    return _stack_rows(rows, shape, dtype)


def _batch_shape(q, T_world_base) -> tuple[int, ...]:
    if T_world_base is None:
        return tuple(q.shape[:-1])
    return tuple(jnp.broadcast_shapes(q.shape[:-1], T_world_base.shape[:-2]))


def _jacobian_rows(frames, tool, joint_types):
    """Rows ``[v; ω]`` of the geometric Jacobian as nested lists of SoA scalars: column ``i``
    is ``[z × (p − o); z]`` (revolute) or ``[z; 0]`` (prismatic) with ``z``, ``o`` the axis and
    origin of ``frame_{i-1}``."""
    p = tool[3]
    cols = []
    for i, kind in enumerate(joint_types):
        z, o = frames[i][2], frames[i][3]
        cols.append(_cross(z, _vsub(p, o)) + z if kind == "revolute" else z + (0.0, 0.0, 0.0))
    return [[col[r] for col in cols] for r in range(6)]


def _ur_jacobian_rows(robot: Robot, q: jax.Array, T_world_base, sincos):
    """Jacobian rows for the UR family, from its closed-form structure.

    Joints 2–4 are parallel, so every frame is described in the cylindrical basis
    ``e_r = (c1, s1, 0)``, ``e_t = (s1, −c1, 0)``, ``e_z`` of the base frame (left-handed:
    ``e_r × e_t = −e_z``), where the arm is a planar linkage with angles ``θ2``, ``θ23``,
    ``θ234``. Each column then costs a few products. The tool point ``P`` (used by all six
    linear columns) is materialised once; XLA would otherwise re-derive it in every row.
    """
    (s1, s2, s3, s4, s5, s6), (c1, c2, c3, c4, c5, c6) = _joint_sincos(robot, q, sincos)
    s23, c23 = s2 * c3 + c2 * s3, c2 * c3 - s2 * s3
    s234, c234 = s23 * c4 + c23 * s4, c23 * c4 - s23 * s4
    d1, a2, a3, d4, d5, d6 = robot.d[0], robot.a[1], robot.a[2], robot.d[3], robot.d[4], robot.d[5]
    # origins and axes in (ρ, τ, h) coordinates
    rho2, h2 = a2 * c2, d1 + a2 * s2
    rho3, h3 = rho2 + a3 * c23, h2 + a3 * s23
    z4 = (s234, 0.0, -c234)
    o4 = (rho3, d4, h3)
    o5 = (rho3 + d5 * s234, d4, h3 - d5 * c234)
    c5c234, c5s234 = c5 * c234, c5 * s234
    x6 = (c6 * c5c234 - s6 * s234, c6 * s5, c6 * c5s234 + s6 * c234)
    y6 = (-s6 * c5c234 - c6 * s234, -s6 * s5, c6 * c234 - s6 * c5s234)
    z5 = (-s5 * c234, c5, -s5 * s234)
    o6 = _vadd(o5, _lin((d6, z5)))
    T = robot.T_flange_tool
    P = _vadd(o6, _lin((T[0, 3], x6), (T[1, 3], y6), (T[2, 3], z5)))
    P = tuple(jax.lax.optimization_barrier(jnp.stack(P, axis=0)))

    def world(v):
        return (_add(_mul(v[0], c1), _mul(v[1], s1)), _sub(_mul(v[0], s1), _mul(v[1], c1)), v[2])

    def cross_cyl(u, v):  # the basis is left-handed
        return tuple(_neg(x) for x in _cross(u, v))

    Pw = world(P)
    e_t = (s1, -c1, 0.0)
    cols = [((_neg(Pw[1]), Pw[0], 0.0), (0.0, 0.0, 1.0))]  # joint 1: e_z × P
    for rho, h in ((0.0, d1), (rho2, h2), (rho3, h3)):  # joints 2–4: e_t × (P − o)
        dr, dh = P[0] - rho, P[2] - h
        cols.append(((-(dh * c1), -(dh * s1), dr), e_t))
    for z, o in ((z4, o4), (z5, o5)):  # joints 5, 6
        cols.append((world(cross_cyl(z, _vsub(P, o))), world(z)))
    if T_world_base is not None:
        x, y, z, _ = _base_frame(T_world_base)
        cols = [tuple(_lin((v[0], x), (v[1], y), (v[2], z)) for v in col) for col in cols]
    cols = [v + w for v, w in cols]
    return [[col[r] for col in cols] for r in range(6)]


def _jacobian_rows_for(robot: Robot, q, T_world_base, sincos, frames=None):
    if robot.family == "ur":
        return _ur_jacobian_rows(robot, q, T_world_base, sincos)
    frames = _frames(robot, q, T_world_base, sincos) if frames is None else frames
    return _jacobian_rows(frames, _apply_tool(robot, frames[-1]), robot.joint_types)


def _angles(robot: Robot, q: jax.Array) -> jax.Array:
    """The angles whose sin/cos the chain needs (``q + θ_off`` for a DH table, else ``q``)."""
    return q + robot.theta_offset if robot.dh is not None else q


# ---------------------------------------------------------------------------------------
# large batches: cache-sized chunks
# ---------------------------------------------------------------------------------------


def _chunk_size(q: jax.Array, out_elems: int) -> int | None:
    """Configurations per chunk: ``chunk_bytes`` of output (:mod:`jaxkin._backend`; on the CPU
    about the L2 cache), a power of two in [1024, 32768]; ``None`` (no chunks) off the CPU."""
    chunk_bytes = _backend.choice("chunk_bytes")
    if chunk_bytes is None:
        return None
    per_item = out_elems * q.dtype.itemsize
    return int(min(max(2 ** int(np.log2(chunk_bytes / per_item)), 1024), 32768))


def _divisor_near(n: int, B: int) -> int | None:
    """A divisor of ``n`` within a factor 2 of ``B``, the closest to it (``None`` if none)."""
    for delta in range(B // 2 + 1):
        for d in (B - delta, B + delta):
            if B // 2 <= d <= 2 * B and n % d == 0:
                return d
    return None


def _map_chunks(kernel, q: jax.Array, T_world_base, tails):
    """``kernel(q, T_world_base) -> tuple of (*batch, *tail)`` over cache-sized chunks.

    XLA's CPU backend writes a ``(N, 4, 4)`` result row by row (one loop per matrix row).
    For large ``N`` every row pass streams through the whole output in memory; in chunks of
    a few thousand configurations the passes stay in the cache and the result is written to
    memory once. When ``N`` has a divisor near ``B`` the chunks are a ``lax.map``; otherwise
    chunk ``i`` covers ``[min(i·B, N − B), … + B)`` of a zero-initialised result: the last one
    overlaps its predecessor and rewrites identical values.
    Small batches, batched base poses, traced shapes under ``vmap`` and every batch off the CPU
    (``chunk_bytes`` of :mod:`jaxkin._backend`) go straight through.
    """
    batch = q.shape[:-1]
    n = int(np.prod(batch, dtype=np.int64)) if batch else 1
    B = _chunk_size(q, max(int(np.prod(t)) for t in tails))
    batched_base = T_world_base is not None and T_world_base.ndim > 2
    if B is None or n < 4 * B or batched_base:
        return kernel(q, T_world_base)
    q2 = q.reshape(n, q.shape[-1])
    exact = _divisor_near(n, B)
    if exact is not None:  # lax.map writes its stacked output without initialising it first
        parts = jax.lax.map(
            lambda x: kernel(x, T_world_base), q2.reshape(n // exact, exact, q.shape[-1])
        )
        return tuple(o.reshape(batch + o.shape[2:]) for o in parts)

    def body(i, outs):
        start = jnp.minimum(i * B, n - B)
        part = kernel(jax.lax.dynamic_slice_in_dim(q2, start, B, 0), T_world_base)
        return tuple(
            jax.lax.dynamic_update_slice_in_dim(o, p, start, 0)
            for o, p in zip(outs, part, strict=True)
        )

    outs = tuple(jnp.zeros((n, *t), q.dtype) for t in tails)
    outs = jax.lax.fori_loop(0, -(-n // B), body, outs)
    return tuple(o.reshape(batch + o.shape[1:]) for o in outs)
