"""Forward kinematics, geometric Jacobians and manipulability measures.

Every function takes joint values ``q`` of shape ``(..., n)`` (``n = robot.n_joints``; rad for
revolute joints, m for prismatic ones) with any leading batch
dimensions, and an optional base pose ``T_world_base`` of shape ``(4, 4)`` or broadcastable
``(..., 4, 4)``; results are in the world frame (the base frame when ``T_world_base`` is
``None``). They are pure, so ``jit``, ``vmap`` and ``grad`` compose with them; jit the
outermost computation.

Implementation (what makes it fast on XLA's CPU backend; ``jaxkin bench`` measures it):

* The DH chain is composed in struct-of-arrays form: each rotation column and the origin are
  triples of ``(...,)`` arrays, so a DH step (``Rz·Tz·Tx·Rx``) costs a handful of
  multiply–adds instead of a 4×4 matrix product. Structural constants — the identity base,
  the UR family's α ∈ {0, ±π/2} and its zero link lengths — are Python numbers folded at trace
  time, so no arithmetic and no array is spent on a zero or a one.
* ``sin``/``cos`` of each joint angle come once from a polynomial in plain ``jnp`` arithmetic
  (:mod:`jaxkin._fastmath`; XLA's own ``sin``/``cos`` are scalar library calls, about 5 ns
  each, and are re-evaluated in every fused consumer). Its argument reduction is exact for
  ``|θ| ≤ 2¹³`` rad (float32) / ``2²⁰`` rad (float64); a call with any angle beyond (or NaN
  under ``jit``) computes with XLA's ``sin``/``cos`` for those angles instead — one
  ``lax.cond`` around the whole computation, so every finite angle gives its true pose.
* For the UR family the Jacobian uses the closed-form planar structure of joints 2–4
  (cylindrical coordinates about joint 1); the tool point is materialised once.
* Results are assembled row by row (XLA writes each row of a ``(..., 4, 4)`` in its own
  vectorised loop; one long concatenation along the last axis is several times slower), and
  batches of more than a few ten thousand configurations are evaluated in cache-sized chunks,
  so those row passes stay in the cache and the result goes to memory once.
* ``manipulability(measure="yoshikawa")`` is ``|det J|`` in the UR closed form.

Inputs (see the failure contract in the docs): ``q`` float32 or float64 ``(..., n)`` (Python
sequences become the default float dtype), finite when concrete; ``T_world_base`` a rigid
transform when concrete (:func:`jaxkin.lie.check_rigid`, the rule ``ik`` applies to its poses);
batch shapes that broadcast. Results are in ``q``'s dtype. Under ``jit`` values are not checked:
a NaN angle gives NaN in the outputs that depend on it, a non-rigid base pose is applied as given.

For family ``"ur"`` the structural constants are taken from the family, not from the traced
``robot.alpha``: gradients with respect to ``alpha`` (or the zero ``a``/``d`` entries) are not
propagated there — use ``family="generic"`` to differentiate the geometry itself.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import lie
from jaxkin._fastmath import dispatch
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
    if T_world_base is not None:
        T_world_base = check_pose(T_world_base).astype(q.dtype)
        check_batch_shapes(q=(q.shape, 1), T_world_base=(T_world_base.shape, 2))
    return robot, q, T_world_base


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
    frame = _base_frame(T_world_base)
    frames = [frame]
    for i, (sa, ca, a, d) in enumerate(_dh_structure(robot)):
        x, y, z, o = frame
        ci, si = c[..., i], s[..., i]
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
    """SoA frame · a fixed ``(4, 4)`` transform ``T`` (SoA)."""
    x, y, z, o = frame
    cols = tuple(_lin((T[0, k], x), (T[1, k], y), (T[2, k], z)) for k in range(3))
    origin = _vadd(o, _lin((T[0, 3], x), (T[1, 3], y), (T[2, 3], z)))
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
    links = robot.T_links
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


def _with_sincos(robot: Robot, q, body):
    """``body(sincos)`` with the polynomial sin/cos when every joint angle is in its exact range
    (one ``lax.cond`` over the whole computation, so it stays one fused program), else with the
    one that falls back to XLA's ``sin``/``cos`` for the others (see :mod:`jaxkin._fastmath`)."""
    return dispatch(body, _angles(robot, q))


def _angles(robot: Robot, q: jax.Array) -> jax.Array:
    """The angles whose sin/cos the chain needs (``q + θ_off`` for a DH table, else ``q``)."""
    return q + robot.theta_offset if robot.dh is not None else q


# ---------------------------------------------------------------------------------------
# large batches: cache-sized chunks
# ---------------------------------------------------------------------------------------

_CHUNK_BYTES = 2 << 20  # output bytes per chunk: about the L2 cache


def _chunk_size(q: jax.Array, out_elems: int) -> int:
    per_item = out_elems * q.dtype.itemsize
    return int(min(max(2 ** int(np.log2(_CHUNK_BYTES / per_item)), 1024), 32768))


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
    Small batches, batched base poses and traced shapes under ``vmap`` go straight through.
    """
    batch = q.shape[:-1]
    n = int(np.prod(batch, dtype=np.int64)) if batch else 1
    B = _chunk_size(q, max(int(np.prod(t)) for t in tails))
    batched_base = T_world_base is not None and T_world_base.ndim > 2
    if n < 4 * B or batched_base:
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

    def run(sincos):  # the range test once for the whole batch, outside the chunks
        def kernel(q, T_world_base):
            tool = _apply_tool(robot, _frames(robot, q, T_world_base, sincos)[-1])
            return (_to_matrix(tool, _batch_shape(q, T_world_base), q.dtype),)

        return _map_chunks(kernel, q, T_world_base, [(4, 4)])[0]

    return _with_sincos(robot, q, run)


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

    def run(sincos):  # the range test once for the whole batch, outside the chunks
        def kernel(q, T_world_base):
            shape = _batch_shape(q, T_world_base)
            frames = _frames(robot, q, T_world_base, sincos)
            return (jnp.stack([_to_matrix(f, shape, q.dtype) for f in frames], axis=-3),)

        return _map_chunks(kernel, q, T_world_base, [(robot.n_joints + 1, 4, 4)])[0]

    return _with_sincos(robot, q, run)


def fk_and_jacobian(robot: Robot, q, T_world_base=None) -> tuple[jax.Array, jax.Array]:
    """Tool pose and geometric Jacobian from one pass over the chain.

    Returns:
        ``(T_world_tool (..., 4, 4), J (..., 6, n))`` — see :func:`jacobian`.
    """
    robot, q, T_world_base = _prepare(robot, q, T_world_base)

    def run(sincos):  # the range test once for the whole batch, outside the chunks
        def kernel(q, T_world_base):
            frames = _frames(robot, q, T_world_base, sincos)
            tool = _apply_tool(robot, frames[-1])
            shape = _batch_shape(q, T_world_base)
            rows = _jacobian_rows_for(robot, q, T_world_base, sincos, frames)
            return _to_matrix(tool, shape, q.dtype), _stack_rows(rows, shape, q.dtype)

        return _map_chunks(kernel, q, T_world_base, [(4, 4), (6, robot.n_joints)])

    return _with_sincos(robot, q, run)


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

    def run(sincos):  # the range test once for the whole batch, outside the chunks
        def kernel(q, T_world_base):
            rows = _jacobian_rows_for(robot, q, T_world_base, sincos)
            return (_stack_rows(rows, _batch_shape(q, T_world_base), q.dtype),)

        return _map_chunks(kernel, q, T_world_base, [(6, robot.n_joints)])[0]

    return _with_sincos(robot, q, run)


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

    return _with_sincos(robot, q, body)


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
