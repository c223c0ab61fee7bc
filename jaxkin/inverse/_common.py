"""Shared pieces of the IK solvers: input checks, rigidity, compile options."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import lie
from jaxkin.robot import Robot, validate_robot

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
    elif isinstance(x, jax.Array) and np.dtype(x.dtype) in _FLOAT_DTYPES:
        return x  # the common case, without a copy or a conversion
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


def _rigidity_errors(T: jax.Array):
    """``(|R·Rᵀ − I|_max, |det R − 1|, |last row − (0, 0, 0, 1)|_max)``, each ``(...)``: the
    traced (jnp) form of :func:`jaxkin.lie.rigid_errors`, written entry by entry (XLA fuses it
    into one elementwise loop; a batched 3×3 product becomes a library call per block)."""
    R = [[T[..., i, j] for j in range(3)] for i in range(3)]
    errs = []
    for i in range(3):
        for j in range(i, 3):  # R·Rᵀ is symmetric
            g = R[i][0] * R[j][0] + R[i][1] * R[j][1] + R[i][2] * R[j][2]
            errs.append(jnp.abs(g - 1.0) if i == j else jnp.abs(g))
    det = (
        R[0][0] * (R[1][1] * R[2][2] - R[1][2] * R[2][1])
        - R[0][1] * (R[1][0] * R[2][2] - R[1][2] * R[2][0])
        + R[0][2] * (R[1][0] * R[2][1] - R[1][1] * R[2][0])
    )
    row = [jnp.abs(T[..., 3, k] - (1.0 if k == 3 else 0.0)) for k in range(4)]
    return (
        functools.reduce(jnp.maximum, errs),
        jnp.abs(det - 1.0),
        functools.reduce(jnp.maximum, row),
    )


def _rigid(T: jax.Array) -> jax.Array:
    """``(...)`` bool: the block is finite and a rigid transform within
    :func:`jaxkin.lie.rigid_atol` — the traced form of :func:`jaxkin.lie.check_rigid` (the
    check :func:`_check_target` makes on concrete input)."""
    atol = lie.rigid_atol(T.dtype)
    e1, e2, e3 = _rigidity_errors(T)
    return (e1 <= atol) & (e2 <= atol) & (e3 <= atol) & jnp.all(jnp.isfinite(T), axis=(-2, -1))


def _check_target(T, name: str = "T_target", *, rigid: bool = True) -> jax.Array:
    """Dtype and shape checks always; for concrete input and ``rigid``
    :func:`jaxkin.lie.check_rigid` (every finite block a rigid transform; NaN blocks are
    allowed: they are reported through the failure flags). Traced input is checked by
    :func:`_rigid` inside the solvers instead; a solver that returns that check's verdict calls
    :func:`_raise_if_not_rigid` after the solve and passes ``rigid=False`` here."""
    T = _as_float(T, name)
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {tuple(T.shape)}")
    if rigid and _is_concrete(T):
        lie.check_rigid(T, name, skip_non_finite=True)
    return T


def _not_rigid_any(T: jax.Array, rigid: jax.Array) -> jax.Array:
    """Scalar bool: some finite block of ``T`` fails :func:`_rigid` (whose result is ``rigid``)."""
    return jnp.any(jnp.all(jnp.isfinite(T), axis=(-2, -1)) & ~rigid)


def _raise_if_not_rigid(T, not_rigid, name: str = "T_target") -> None:
    """The deferred :func:`_check_target` of concrete ``T``: where the solve found a finite
    non-rigid block (``not_rigid``, from :func:`_not_rigid_any`), :func:`jaxkin.lie.check_rigid`
    names it. Waits for the solve (one scalar read) only for concrete ``T``."""
    if _is_concrete(T) and bool(not_rigid):
        lie.check_rigid(T, name, skip_non_finite=True)


def _n_joints(robot: Robot) -> int:
    """The number of joints ``n`` of the arm (static)."""
    return int(robot.q_min.shape[-1])


def _check_q_like(x, name: str, dtype, n: int, *, finite: bool = True) -> jax.Array:
    """A ``(..., n)`` joint-space argument cast to ``dtype``; concrete values must be finite
    when ``finite`` (traced ones are flagged by the solvers)."""
    x = _as_float(x, name)
    if x.ndim < 1 or x.shape[-1] != n:
        raise ValueError(f"{name} must have shape (..., {n}), got {tuple(x.shape)}")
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
