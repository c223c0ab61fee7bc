"""The polynomial sin/cos against NumPy's libm, in float64 and float32, with derivatives."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxkin._fastmath import sincos


def _samples(rng) -> np.ndarray:
    """Joint-angle range densely, far arguments sparsely, and the quadrant boundaries."""
    return np.concatenate(
        [
            rng.uniform(-7.0, 7.0, 200_000),
            rng.uniform(-1e4, 1e4, 50_000),
            np.arange(-64, 65) * (np.pi / 4),
            np.nextafter(np.arange(-16, 17) * (np.pi / 4), np.inf),
            [0.0, -0.0, 1e-300, -1e-30, 5e-8],
        ]
    )


@pytest.mark.parametrize(
    ("dtype", "abs_tol", "ulp_tol"), [(np.float64, 4.5e-16, 2.0), (np.float32, 2e-7, 2.0)]
)
def test_matches_libm(dtype, abs_tol, ulp_tol):
    x = _samples(np.random.default_rng(0)).astype(dtype)
    s, c = jax.jit(sincos)(jnp.asarray(x))
    assert s.dtype == dtype and c.dtype == dtype and s.shape == x.shape
    x64 = x.astype(np.float64)  # the float32 inputs, exactly
    for got, ref in ((s, np.sin(x64)), (c, np.cos(x64))):
        err = np.abs(np.asarray(got, np.float64) - ref)
        assert err.max() <= abs_tol, f"max abs error {err.max():.3g}"
        # relative accuracy where the value is not tiny
        big = np.abs(ref) > 1e-3
        ulps = err[big] / (np.abs(ref[big]) * np.finfo(dtype).eps)
        assert ulps.max() <= ulp_tol, f"max error {ulps.max():.2f} ulp"


def test_exact_values_and_signs():
    x = jnp.array([0.0, np.pi / 2, np.pi, -np.pi / 2, 2 * np.pi])
    s, c = sincos(x)
    np.testing.assert_allclose(s, np.sin(np.asarray(x)), atol=3e-16)
    np.testing.assert_allclose(c, np.cos(np.asarray(x)), atol=3e-16)
    assert float(sincos(jnp.array(0.0))[1]) == 1.0
    assert float(sincos(jnp.array(1e-300))[0]) == 1e-300  # sin x = x for tiny x


def test_non_finite_inputs_give_nan():
    s, c = sincos(jnp.array([np.nan, np.inf, -np.inf]))
    assert np.all(np.isnan(s)) and np.all(np.isnan(c))


def test_derivatives_are_cos_and_minus_sin():
    x = jnp.asarray(np.random.default_rng(1).uniform(-7, 7, 64))
    ds = jax.vmap(jax.grad(lambda t: sincos(t)[0]))(x)
    dc = jax.vmap(jax.grad(lambda t: sincos(t)[1]))(x)
    np.testing.assert_allclose(ds, np.cos(np.asarray(x)), atol=5e-16)
    np.testing.assert_allclose(dc, -np.sin(np.asarray(x)), atol=5e-16)
    d2s = jax.vmap(jax.grad(jax.grad(lambda t: sincos(t)[0])))(x)
    np.testing.assert_allclose(d2s, -np.sin(np.asarray(x)), atol=5e-16)


def test_check_grads():
    x = jnp.array([0.3, -2.0, 4.0, 1.5707963])

    def f(t):
        s, c = sincos(t)
        return s * c + 2.0 * s

    check_grads(f, (x,), order=2, modes=("fwd", "rev"))


def test_float32_gradients_keep_dtype():
    x = jnp.linspace(-3, 3, 7, dtype=jnp.float32)
    g = jax.grad(lambda t: jnp.sum(sincos(t)[0]))(x)
    assert g.dtype == jnp.float32
    np.testing.assert_allclose(g, np.cos(np.asarray(x, np.float64)), atol=3e-7)


def test_vmap_matches_batch():
    x = jnp.asarray(np.random.default_rng(2).uniform(-5, 5, (4, 3)))
    s_b, c_b = sincos(x)
    s_v, c_v = jax.vmap(sincos)(x)
    np.testing.assert_array_equal(s_b, s_v)
    np.testing.assert_array_equal(c_b, c_v)


# --------------------------------------------------------------------------- large batches
# jaxkin.kinematics evaluates big batches in cache-sized chunks (the last chunk overlapping
# its predecessor); the result must not depend on it.


def _batch_sizes(B: int):
    """One size handled by ``lax.map`` (a divisor near ``B``) and one by the overlapping loop."""
    from jaxkin.kinematics import _divisor_near

    ragged = next(n for n in range(4 * B + 1, 6 * B) if _divisor_near(n, B) is None)
    assert _divisor_near(5 * B, B) == B
    return [5 * B, ragged]


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_chunked_large_batches_match_per_configuration(dtype):
    import jaxkin as jk
    from jaxkin.kinematics import _chunk_size

    robot = jk.ur5e(T_flange_tool=np.diag([1.0, -1.0, -1.0, 1.0])).astype(dtype)
    tol = 1e-14 if dtype == jnp.float64 else 2e-6
    rng = np.random.default_rng(3)
    for f, elems in ((jk.fk, 16), (jk.jacobian, 36)):
        for n in _batch_sizes(_chunk_size(jnp.zeros((1, 6), dtype), elems)):
            q = jnp.asarray(rng.uniform(-np.pi, np.pi, (n, 6)), dtype)
            whole = jax.jit(f)(robot, q)
            single = jax.jit(jax.vmap(lambda x, f=f: f(robot, x)))(q)  # unbatched: no chunks
            assert whole.dtype == dtype
            err = float(jnp.max(jnp.abs(whole - single)))
            assert err <= tol, f"{f.__name__}, N={n}: chunked differs by {err:.3g}"
    n = _batch_sizes(_chunk_size(jnp.zeros((1, 6), dtype), 36))[1]
    q = jnp.asarray(rng.uniform(-np.pi, np.pi, (1, n, 6)), dtype)
    T, J = jk.fk_and_jacobian(robot, q)
    assert T.shape == (1, n, 4, 4) and J.shape == (1, n, 6, 6)
    np.testing.assert_allclose(T[0, -5:], jk.fk(robot, q[0, -5:]), atol=tol)
    np.testing.assert_allclose(J[0, :5], jk.jacobian(robot, q[0, :5]), atol=tol)
