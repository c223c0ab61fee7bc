"""The polynomial sin/cos against NumPy's libm, in float64 and float32, with derivatives."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads

from jaxkin._fastmath import FAST_RANGE, in_fast_range, sincos

# asserted accuracy against numpy.sin/cos in float64 of the same floating-point values: absolute,
# and relative in units of eps·|value| where |value| > 1e-3 (measured: float64 1.41 and 2.2e-16,
# float32 1.07 and 9.2e-8)
TOLERANCES = [(np.float64, 4.5e-16, 1.5), (np.float32, 2e-7, 1.5)]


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


def _huge(rng, dtype) -> np.ndarray:
    """Every magnitude from 1 to the largest finite value, both signs, and both sides of the
    fast range's edge."""
    top = np.finfo(dtype).max
    exps = rng.uniform(0.0, np.log10(top), 20_000)
    x = np.sign(rng.uniform(-1, 1, exps.size)) * 10.0**exps
    edge = FAST_RANGE[np.dtype(dtype)]
    near = [edge, np.nextafter(edge, np.inf), np.nextafter(edge, 0), 2 * edge, top, -top]
    x = np.concatenate([x, np.asarray(near + [-edge], np.float64).astype(dtype)])
    x = x.astype(dtype)
    assert np.all(np.isfinite(x))
    return x


def _assert_matches_libm(x, s, c, dtype, abs_tol, ulp_tol):
    assert s.dtype == dtype and c.dtype == dtype and s.shape == x.shape
    x64 = np.asarray(x).astype(np.float64)  # the float32 inputs, exactly
    for got, ref in ((s, np.sin(x64)), (c, np.cos(x64))):
        err = np.abs(np.asarray(got, np.float64) - ref)
        assert err.max(initial=0.0) <= abs_tol, f"max abs error {err.max():.3g}"
        # relative accuracy where the value is not tiny
        big = np.abs(ref) > 1e-3
        ulps = err[big] / (np.abs(ref[big]) * np.finfo(dtype).eps)
        assert ulps.max(initial=0.0) <= ulp_tol, f"max error {ulps.max():.2f} ulp"


_sincos_jit = jax.jit(sincos)
_sincos_vmap = jax.jit(jax.vmap(sincos))


@pytest.mark.parametrize(("dtype", "abs_tol", "ulp_tol"), TOLERANCES)
def test_matches_libm(dtype, abs_tol, ulp_tol):
    x = _samples(np.random.default_rng(0)).astype(dtype)
    s, c = _sincos_jit(jnp.asarray(x))
    _assert_matches_libm(x, s, c, dtype, abs_tol, ulp_tol)


@pytest.mark.parametrize(("dtype", "abs_tol", "ulp_tol"), TOLERANCES)
def test_huge_arguments_are_reduced_correctly(dtype, abs_tol, ulp_tol):
    """Every finite argument, up to the largest float: beyond the polynomial's exact range the
    call falls back to XLA's sin/cos (eagerly, under jit and under vmap alike)."""
    x = _huge(np.random.default_rng(1), dtype)
    assert not bool(in_fast_range(jnp.asarray(x)))
    for f in (sincos, _sincos_jit, _sincos_vmap):
        s, c = f(jnp.asarray(x))
        _assert_matches_libm(x, s, c, dtype, abs_tol, ulp_tol)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_one_far_argument_leaves_the_others_unchanged(dtype):
    """The fallback changes only the elements it is for: the others keep the polynomial's
    values (to rounding: the two branches are compiled apart), and non-finite elements give
    NaN without touching their neighbours."""
    x = np.random.default_rng(2).uniform(-7, 7, 257).astype(dtype)
    ref = _sincos_jit(jnp.asarray(x))
    eps = float(np.finfo(dtype).eps)
    for bad in (1e30, -3e9, np.nan, np.inf, -np.inf):
        y = x.copy()
        y[100] = dtype(bad)
        got = _sincos_jit(jnp.asarray(y))
        for g, r, f in zip(got, ref, (np.sin, np.cos), strict=True):
            g = np.asarray(g)
            np.testing.assert_allclose(
                np.delete(g, 100), np.delete(np.asarray(r), 100), rtol=0, atol=eps
            )
            if np.isfinite(y[100]):
                assert abs(float(g[100]) - f(np.float64(y[100]))) <= 2e-7
            else:
                assert np.isnan(g[100])


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from([np.float32, np.float64]),
    st.floats(0.0, 1.0),
    st.integers(0, 307),
    st.booleans(),
)
def test_property_any_magnitude(dtype, mantissa, exponent, negative):
    """sin/cos of one float of any magnitude, in a fixed-shape batch of ordinary angles."""
    top = np.log10(np.finfo(dtype).max)
    value = (1.0 + 9.0 * mantissa) * 10.0 ** min(exponent, int(top) - 1)
    value = dtype(-value if negative else value)
    x = np.linspace(-3, 3, 8).astype(dtype)
    x[3] = value
    s, c = _sincos_jit(jnp.asarray(x))
    _assert_matches_libm(x, s, c, dtype, 4.5e-16 if dtype == np.float64 else 2e-7, 1.5)


def test_unsupported_dtypes_are_rejected():
    for dtype in (jnp.float16, jnp.bfloat16):
        with pytest.raises(ValueError, match=f"float32 or float64, got dtype {dtype.__name__}"):
            sincos(jnp.zeros(3, dtype))


def test_vmap_keeps_one_branch_not_a_select_of_both():
    """Under vmap the range test covers the whole batch, so the polynomial path is not run
    beside XLA's sin/cos (a per-element select would run both for every element)."""
    hlo = jax.jit(jax.vmap(sincos)).lower(jnp.zeros((4, 3))).as_text()
    assert "stablehlo.case" in hlo
    grad_hlo = jax.jit(jax.vmap(jax.grad(lambda t: sincos(t)[0]))).lower(jnp.zeros(4)).as_text()
    assert "stablehlo.case" in grad_hlo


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


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_derivatives_at_huge_angles(dtype):
    x = jnp.asarray(np.array([1e6, -3e12, 1e30, 7.0], dtype))
    ref = np.asarray(x, np.float64)
    tol = 5e-16 if dtype == np.float64 else 2e-7
    ds = jax.grad(lambda t: jnp.sum(sincos(t)[0]))(x)
    dc = jax.jacfwd(lambda t: sincos(t)[1])(x)
    assert ds.dtype == dtype
    np.testing.assert_allclose(ds, np.cos(ref), atol=tol)
    np.testing.assert_allclose(np.diag(dc), -np.sin(ref), atol=tol)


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
    from jaxkin._soa import _divisor_near

    ragged = next(n for n in range(4 * B + 1, 6 * B) if _divisor_near(n, B) is None)
    assert _divisor_near(5 * B, B) == B
    return [5 * B, ragged]


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_chunked_large_batches_match_per_configuration(dtype):
    import jaxkin as jk
    from jaxkin._soa import _chunk_size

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
