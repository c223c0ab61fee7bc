"""Angles modulo 2π: wrap, unwrap, wrap into limits — against frozen reference copies of the
rules the closed-form IK and the placement path used before they shared one owner, bit for bit."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads

from jaxkin import angles

TWO_PI = 2.0 * math.pi
Q_MIN = np.array([-2 * np.pi] * 6)
Q_MAX = np.array([2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])


# reference copies (written out here, so a change of the owner cannot change them too)
def _ref_wrap(x):
    return (x + math.pi) % TWO_PI - math.pi


def _ref_wrap_into_limits(q, q_near, q_min, q_max):
    q = q_near + _ref_wrap(q - q_near)
    q = jnp.where((q > q_max) & (q - TWO_PI >= q_min), q - TWO_PI, q)
    return jnp.where((q < q_min) & (q + TWO_PI <= q_max), q + TWO_PI, q)


def _ref_unwrap_ik(q, q_near, q_min, q_max):  # (N, 6): nearest q_near, then into the limits
    steps = _ref_wrap(jnp.diff(q, axis=0))
    path = q[:1] + jnp.concatenate([jnp.zeros_like(q[:1]), jnp.cumsum(steps, axis=0)], axis=0)
    path = path + TWO_PI * jnp.round((q_near - path[0]) / TWO_PI)
    lo, hi = jnp.min(path, axis=0), jnp.max(path, axis=0)
    down = (hi > q_max) & (lo - TWO_PI >= q_min)
    up = (lo < q_min) & (hi + TWO_PI <= q_max)
    return path - TWO_PI * down + TWO_PI * up


def _ref_unwrap_mean(q):  # (..., N, 6): each joint's mean into [−π, π)
    steps = _ref_wrap(jnp.diff(q, axis=-2))
    q = jnp.concatenate([q[..., :1, :], q[..., :1, :] + jnp.cumsum(steps, axis=-2)], axis=-2)
    mean = jnp.mean(q, axis=-2, keepdims=True)
    return q - TWO_PI * jnp.round(mean / TWO_PI)


def _paths(rng, shape, step=1.0, offset=6.0):
    """Angles of random smooth paths, wrapped into [−π, π) plus whole turns (jumps of 2πk)."""
    smooth = np.cumsum(rng.normal(scale=step, size=shape), axis=-2)
    turns = rng.integers(-2, 3, size=shape) * TWO_PI
    return _ref_wrap(smooth + offset) + turns


_unwrap_ik = jax.jit(
    jax.vmap(lambda q, near: angles.unwrap(q, 0, near, q_min=Q_MIN, q_max=Q_MAX), (1, None))
)
_ref_ik = jax.jit(jax.vmap(lambda q, near: _ref_unwrap_ik(q, near, Q_MIN, Q_MAX), (1, None)))
_unwrap_mean = jax.jit(lambda q: angles.unwrap(q, -2, 0.0, anchor="mean"))
_ref_mean = jax.jit(_ref_unwrap_mean)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_owner_reproduces_the_old_rules_bit_for_bit(dtype):
    rng = np.random.default_rng(0)
    q = _paths(rng, (301, 8, 6)).astype(dtype)  # via-points × branches × joints
    near = rng.uniform(-3, 3, 6).astype(dtype)
    np.testing.assert_array_equal(_unwrap_ik(q, near), _ref_ik(q, near))
    qb = _paths(rng, (5, 301, 6)).astype(dtype)
    np.testing.assert_array_equal(_unwrap_mean(qb), _ref_mean(qb))
    x = rng.uniform(-20, 20, (1000, 6)).astype(dtype)
    np.testing.assert_array_equal(angles.wrap(x), _ref_wrap(x))
    np.testing.assert_array_equal(
        angles.wrap_into_limits(x, near, Q_MIN, Q_MAX), _ref_wrap_into_limits(x, near, Q_MIN, Q_MAX)
    )
    assert _unwrap_ik(q, near).dtype == dtype


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), step=st.floats(0.05, 1.5), n=st.integers(2, 40))
def test_unwrap_is_continuous_and_congruent(seed, step, n):
    rng = np.random.default_rng(seed)
    q = _paths(rng, (3, n, 6), step)
    ref = rng.uniform(-5, 5, 6)
    for anchor in ("first", "mean"):
        out = np.asarray(angles.unwrap(q, -2, ref, anchor=anchor))
        assert np.abs(np.diff(out, axis=-2)).max(initial=0.0) <= np.pi + 1e-12
        assert np.abs(_ref_wrap(out - q)).max() < 1e-9  # equal modulo 2π
        at = out[:, :1] if anchor == "first" else out.mean(axis=-2, keepdims=True)
        assert np.abs(at - ref).max() <= np.pi + 1e-9
    # with limits: a path inside stays; one outside that a turn either way fits is moved inside
    lo, hi = np.full(6, -np.pi), np.full(6, 3 * np.pi)
    free = np.asarray(angles.unwrap(q, -2, ref))
    out = np.asarray(angles.unwrap(q, -2, ref, q_min=lo, q_max=hi))

    def inside(p):
        return (p.min(-2) >= lo) & (p.max(-2) <= hi)

    keep = inside(free)[:, None, :]
    assert np.array_equal(np.where(keep, out, 0.0), np.where(keep, free, 0.0))
    movable = ~inside(free) & (inside(free - TWO_PI) | inside(free + TWO_PI))
    assert np.all(inside(out)[movable])
    assert np.abs(_ref_wrap(out - q)).max() < 1e-9


def test_wrap_range_and_wrap_into_limits():
    x = np.array([-np.pi, np.pi, 3 * np.pi, -7.0, 0.0, 100.0])
    w = np.asarray(angles.wrap(x))
    assert np.all((w >= -np.pi) & (w < np.pi)) and w[1] == -np.pi
    assert np.abs(_ref_wrap(w - x)).max() < 1e-12
    # nearest q_near first; then one turn back inside the limits where that is possible
    lim = angles.wrap_into_limits(np.array([3.0, 3.0]), np.array([5.0, 0.0]), -1.0, 4.0)
    assert np.allclose(np.asarray(lim), [3.0, 3.0])
    out = angles.wrap_into_limits(np.array([0.5]), np.array([6.5]), -1.0, 4.0)
    assert np.allclose(np.asarray(out), [0.5])  # 6.78 is nearest 6.5 but outside: one turn down


def test_unwrap_gradient_passes_through():
    rng = np.random.default_rng(3)
    q = jnp.asarray(np.cumsum(rng.normal(scale=0.3, size=(7, 6)), axis=0))
    check_grads(lambda x: angles.unwrap(x, 0, 0.0, anchor="mean"), (q,), 1, modes=("fwd", "rev"))


def test_unwrap_bad_inputs():
    with pytest.raises(ValueError, match="anchor must be one of"):
        angles.unwrap(np.zeros((3, 6)), anchor="last")
    with pytest.raises(ValueError, match="q_min and q_max"):
        angles.unwrap(np.zeros((3, 6)), q_min=-1.0)
    with pytest.raises(ValueError, match="floating-point"):
        angles.unwrap(np.zeros((3, 6), int))
    with pytest.raises(ValueError, match="finite"):
        angles.unwrap(np.full((3, 6), np.nan))
