"""Joint angles modulo 2π: wrap into ``[−π, π)``, unwrap a path, bring angles into the limits.

Pure ``jnp`` on arrays of any shape, jittable and differentiable (every shift is a constant
multiple of 2π, so the gradient passes through unchanged). Angles in [rad].
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

#: one full turn [rad]
TWO_PI = 2 * math.pi

_ANCHORS = ("first", "mean")


def wrap(x) -> jax.Array:
    """Angles ``x`` (any shape) [rad] wrapped into ``[−π, π)``: ``(x + π) mod 2π − π``."""
    return (x + math.pi) % TWO_PI - math.pi


def wrap_into_limits(q, q_near, q_min, q_max) -> jax.Array:
    """Shift each angle by a multiple of 2π to lie closest to ``q_near``, then by one turn
    back inside ``[q_min, q_max]`` if it left the limits and one turn brings it inside.

    Args:
        q: angles [rad], any shape.
        q_near: angles to be near [rad], broadcastable to ``q``.
        q_min, q_max: joint limits [rad], broadcastable to ``q``.
    Returns:
        Array of the broadcast shape; every entry equals ``q`` modulo 2π. An angle that no
        turn brings inside the limits stays nearest ``q_near`` (outside the limits).
    """
    q = q_near + wrap(q - q_near)
    q = jnp.where((q > q_max) & (q - TWO_PI >= q_min), q - TWO_PI, q)
    q = jnp.where((q < q_min) & (q + TWO_PI <= q_max), q + TWO_PI, q)
    return q


def _check_angles(q, name: str) -> jax.Array:
    q = jnp.asarray(q)
    if not jnp.issubdtype(q.dtype, jnp.floating):
        raise ValueError(f"{name} must be a floating-point array, got dtype {q.dtype}")
    if not isinstance(q, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(q))):
        raise ValueError(f"{name} must be finite, got NaN or infinite values")
    return q


def unwrap(
    q, axis: int = -2, reference=None, *, anchor: str = "first", q_min=None, q_max=None
) -> jax.Array:
    """A continuous path from angles known modulo 2π: every step wrapped into ``[−π, π)``.

    The path is ``q[0] + Σ wrap(q[k+1] − q[k])`` along ``axis``; each channel (joint) is then
    shifted as a whole by a multiple of 2π:

    * with ``reference``: so that the anchor — the first sample (``anchor="first"``) or the
      mean over the samples (``anchor="mean"``) — lies within π of ``reference``;
    * with ``q_min`` and ``q_max`` (after the reference shift): by one more turn down (up)
      when the path exceeds ``q_max`` (falls below ``q_min``) and the shifted path still
      respects the other limit.

    Args:
        q: floating array with the samples along ``axis`` (e.g. ``(..., N, 6)``) [rad].
        axis: static sample axis (default ``-2``).
        reference: optional angles [rad] broadcastable to one sample (e.g. ``(6,)``, or ``0.0``).
        anchor: static, ``"first"`` or ``"mean"`` (used only with ``reference``).
        q_min, q_max: optional joint limits [rad] broadcastable to one sample; both or neither.
    Returns:
        Array of ``q``'s shape with ``|Δq| ≤ π`` between consecutive samples; every sample
        equals the input modulo 2π.
    Raises:
        ValueError: non-floating or (when concrete) non-finite ``q``, an unknown ``anchor``,
            only one of ``q_min`` / ``q_max``.
    """
    if anchor not in _ANCHORS:
        raise ValueError(f"anchor must be one of {_ANCHORS}, got {anchor!r}")
    if (q_min is None) != (q_max is None):
        raise ValueError("q_min and q_max must be given together")
    q = _check_angles(q, "q")
    first = jax.lax.slice_in_dim(q, 0, 1, axis=axis)
    steps = wrap(jnp.diff(q, axis=axis))
    path = jnp.concatenate([first, first + jnp.cumsum(steps, axis=axis)], axis)
    if reference is not None:
        if anchor == "first":
            at = jax.lax.slice_in_dim(path, 0, 1, axis=axis)
        else:
            at = jnp.mean(path, axis=axis, keepdims=True)
        path = path + TWO_PI * jnp.round((reference - at) / TWO_PI)
    if q_min is not None:
        lo = jnp.min(path, axis=axis, keepdims=True)
        hi = jnp.max(path, axis=axis, keepdims=True)
        down = (hi > q_max) & (lo - TWO_PI >= q_min)
        up = (lo < q_min) & (hi + TWO_PI <= q_max)
        path = path - TWO_PI * down + TWO_PI * up
    return path


__all__ = ["TWO_PI", "unwrap", "wrap", "wrap_into_limits"]
