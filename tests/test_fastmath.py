"""The polynomial sin/cos against NumPy's libm, in float64 and float32, with derivatives."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads

from jaxkin import _backend
from jaxkin._fastmath import FAST_RANGE, atan2, atan2_poly, check_range, sincos

# asserted accuracy against numpy.sin/cos in float64 of the same floating-point values: absolute,
# and relative in units of eps·|value| where |value| > 1e-3 (measured: float64 1.41 and 2.2e-16,
# float32 1.07 and 9.2e-8)
TOLERANCES = [(np.float64, 4.5e-16, 1.5), (np.float32, 2e-7, 1.5)]


def _samples(rng, dtype) -> np.ndarray:
    """Joint-angle range densely, the rest of the exact range sparsely, its edge, and the
    quadrant boundaries."""
    lim = FAST_RANGE[np.dtype(dtype)]
    return np.concatenate(
        [
            rng.uniform(-7.0, 7.0, 200_000),
            rng.uniform(-1e4, 1e4, 50_000).clip(-lim, lim),
            10.0 ** rng.uniform(0.0, np.log10(lim), 5_000) * np.sign(rng.uniform(-1, 1, 5_000)),
            [lim, -lim, np.nextafter(dtype(lim), dtype(0))],
            np.arange(-64, 65) * (np.pi / 4),
            np.nextafter(np.arange(-16, 17) * (np.pi / 4), np.inf),
            [0.0, -0.0, 1e-300, -1e-30, 5e-8],
        ]
    ).astype(dtype)


def _beyond(rng, dtype) -> np.ndarray:
    """Every magnitude past the exact range up to the largest finite value, both signs, and the
    first float past the edge."""
    top = np.finfo(dtype).max
    lim = FAST_RANGE[np.dtype(dtype)]
    exps = rng.uniform(np.log10(lim), np.log10(top), 20_000)
    x = np.sign(rng.uniform(-1, 1, exps.size)) * 10.0**exps
    past = np.nextafter(dtype(lim), dtype(np.inf))
    x = np.concatenate([x.clip(-top, top), [past, -past, 2 * lim, top, -top]]).astype(dtype)
    x = x[np.abs(x) > lim]
    assert np.all(np.isfinite(x)) and x.size > 19_000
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
    x = _samples(np.random.default_rng(0), dtype)
    s, c = _sincos_jit(jnp.asarray(x))
    _assert_matches_libm(x, s, c, dtype, abs_tol, ulp_tol)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_beyond_the_range_is_nan_never_a_wrong_number(dtype):
    """Past the exact range no angle is reduced: NaN (eagerly, under jit and under vmap), and
    check_range rejects it, naming the bound."""
    x = _beyond(np.random.default_rng(1), dtype)
    for f in (sincos, _sincos_jit, _sincos_vmap):
        s, c = f(jnp.asarray(x))
        assert np.all(np.isnan(np.asarray(s))) and np.all(np.isnan(np.asarray(c)))
    bits = 20 if dtype == np.float64 else 13
    with pytest.raises(ValueError, match=rf"\|angle\| <= 2\*\*{bits} rad in {np.dtype(dtype)}"):
        check_range(x[:3], "q")
    check_range(_samples(np.random.default_rng(0), dtype), "q")  # the range itself passes
    check_range(np.array([np.nan, np.inf], dtype), "q")  # finiteness is the callers' check


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_one_bad_argument_leaves_the_others_unchanged(dtype):
    """One code path: an angle beyond the range, NaN or ±inf gives NaN for that element alone,
    and every other element keeps its value bit for bit."""
    x = np.random.default_rng(2).uniform(-7, 7, 257).astype(dtype)
    ref = _sincos_jit(jnp.asarray(x))
    for bad in (1e30, -3e9, float(np.nextafter(dtype(FAST_RANGE[np.dtype(dtype)]), dtype(np.inf))),
                np.nan, np.inf, -np.inf):  # fmt: skip
        y = x.copy()
        y[100] = dtype(bad)
        got = _sincos_jit(jnp.asarray(y))
        for g, r in zip(got, ref, strict=True):
            g = np.asarray(g)
            np.testing.assert_array_equal(np.delete(g, 100), np.delete(np.asarray(r), 100))
            assert np.isnan(g[100])


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from([np.float32, np.float64]),
    st.floats(0.0, 1.0),
    st.integers(0, 307),
    st.booleans(),
)
def test_property_any_magnitude(dtype, mantissa, exponent, negative):
    """sin/cos of one float of any magnitude, in a fixed-shape batch of ordinary angles: libm's
    value inside the exact range, NaN beyond it; the ordinary angles unaffected."""
    top = np.log10(np.finfo(dtype).max)
    value = (1.0 + 9.0 * mantissa) * 10.0 ** min(exponent, int(top) - 1)
    value = dtype(-value if negative else value)
    x = np.linspace(-3, 3, 8).astype(dtype)
    x[3] = value
    s, c = _sincos_jit(jnp.asarray(x))
    tol = 4.5e-16 if dtype == np.float64 else 2e-7
    if abs(float(value)) <= FAST_RANGE[np.dtype(dtype)]:
        _assert_matches_libm(x, s, c, dtype, tol, 1.5)
    else:
        assert np.isnan(float(s[3])) and np.isnan(float(c[3]))
        keep = np.arange(8) != 3
        _assert_matches_libm(x[keep], np.asarray(s)[keep], np.asarray(c)[keep], dtype, tol, 1.5)


def test_unsupported_dtypes_are_rejected():
    for dtype in (jnp.float16, jnp.bfloat16):
        with pytest.raises(ValueError, match=f"float32 or float64, got dtype {dtype.__name__}"):
            sincos(jnp.zeros(3, dtype))


def test_one_code_path_no_branch_in_the_programs():
    """No run-time branch between two sin/cos paths: the programs of sincos, of its vmap and
    gradient, and of the kinematics hold no conditional (each kernel is compiled once)."""
    import jaxkin as jk

    for hlo in (
        jax.jit(jax.vmap(sincos)).lower(jnp.zeros((4, 3))).as_text(),
        jax.jit(jax.vmap(jax.grad(lambda t: sincos(t)[0]))).lower(jnp.zeros(4)).as_text(),
        jax.jit(jk.fk_and_jacobian).lower(jk.ur5e(), jnp.zeros((5, 6))).as_text(),
    ):
        assert "stablehlo.case" not in hlo and "stablehlo.if" not in hlo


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
def test_derivatives_at_large_angles(dtype):
    lim = FAST_RANGE[np.dtype(dtype)]
    x = jnp.asarray(np.array([0.95 * lim, -0.6 * lim, lim, 7.0], dtype))
    ref = np.asarray(x, np.float64)
    tol = 5e-16 if dtype == np.float64 else 2e-7
    ds = jax.grad(lambda t: jnp.sum(sincos(t)[0]))(x)
    dc = jax.jacfwd(lambda t: sincos(t)[1])(x)
    assert ds.dtype == dtype
    np.testing.assert_allclose(ds, np.cos(ref), atol=tol)
    np.testing.assert_allclose(np.diag(dc), -np.sin(ref), atol=tol)
    beyond = jnp.asarray(np.array([2.0 * lim, 7.0], dtype))
    g = jax.grad(lambda t: jnp.sum(sincos(t)[0]))(beyond)
    assert np.isnan(float(g[0])) and float(g[1]) == pytest.approx(np.cos(7.0), abs=tol)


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


# ---------------------------------------------------------------------------------------
# atan2
# ---------------------------------------------------------------------------------------

_atan2_jit = jax.jit(atan2_poly)
# asserted accuracy against numpy.arctan2 of the same floating-point values, in ulp of the
# result's dtype where the result is a normal number (measured: float64 2.0, float32 3.0 —
# numpy's own float32 arctan2 is 1.4 ulp from the float64 one)
ATAN2_ULP = [(np.float64, 2.0), (np.float32, 3.0)]


def _atan2_samples(rng, dtype) -> tuple[np.ndarray, np.ndarray]:
    """Every quadrant and octant at ordinary magnitudes, quotients near tan(π/8), 1 and 0,
    and pairs at every magnitude up to the largest float (no subnormals: XLA's CPU code
    flushes them to zero)."""
    n = 20_000
    y, x = rng.normal(size=(2, n))
    t = np.tan(np.pi / 8) * (1 + rng.uniform(-1e-6, 1e-6, n))
    e = np.log10(np.finfo(dtype).max) - 0.01
    lo = np.log10(np.finfo(dtype).tiny) + 0.01
    mag = 10.0 ** rng.uniform(lo, e, (2, n)) * rng.choice([-1.0, 1.0], (2, n))
    ys = np.concatenate([y, t * x, x, 1e-9 * x, mag[0], [1e308, 3e38, 1.0]])
    xs = np.concatenate([x, x, x * (1 + 1e-12), x, mag[1], [0.9e308, 2.7e38, -1.0]])
    with np.errstate(over="ignore"):
        return ys.astype(dtype), xs.astype(dtype)


@pytest.mark.parametrize("dtype, ulp_tol", ATAN2_ULP)
def test_atan2_matches_numpy(dtype, ulp_tol):
    y, x = _atan2_samples(np.random.default_rng(3), dtype)
    finite = np.isfinite(y) & np.isfinite(x)
    y, x = y[finite], x[finite]
    got = np.asarray(_atan2_jit(jnp.asarray(y), jnp.asarray(x)))
    assert got.dtype == dtype
    ref = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    normal = np.abs(ref) >= np.finfo(dtype).tiny
    ulp = np.spacing(np.abs(ref[normal]).astype(dtype)).astype(np.float64)
    err = np.abs(got[normal].astype(np.float64) - ref[normal]) / ulp
    assert err.max() <= ulp_tol, f"max error {err.max():.2f} ulp"
    assert np.all(np.abs(got[~normal]) <= np.finfo(dtype).tiny)  # flushed to ±0


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_atan2_special_values_are_numpys(dtype):
    vals = np.array([0.0, -0.0, 1.0, -1.0, 2.5, np.inf, -np.inf, np.nan], dtype)
    y, x = (a.ravel() for a in np.meshgrid(vals, vals))
    got = np.asarray(_atan2_jit(jnp.asarray(y), jnp.asarray(x)))
    ref = np.arctan2(y, x)
    nan = np.isnan(ref)
    assert np.array_equal(np.isnan(got), nan)
    np.testing.assert_allclose(got[~nan], ref[~nan], rtol=2 * np.finfo(dtype).eps, atol=0)
    assert np.array_equal(np.signbit(got[~nan]), np.signbit(ref[~nan]))  # ±0, ±π


def test_atan2_derivatives_and_backend_choice():
    rng = np.random.default_rng(4)
    y, x = (jnp.asarray(v) for v in rng.normal(size=(2, 16)))
    dy, dx = jax.vmap(jax.grad(atan2_poly, argnums=(0, 1)))(y, x)
    r2 = np.asarray(x * x + y * y)
    np.testing.assert_allclose(dy, np.asarray(x) / r2, rtol=1e-14)
    np.testing.assert_allclose(dx, -np.asarray(y) / r2, rtol=1e-14)
    check_grads(atan2_poly, (y, x), order=2, modes=("fwd", "rev"))
    # the CPU takes the polynomial, an accelerator XLA's own (both the same numbers here)
    expected = _backend.choice("poly_atan2")
    hlo = jax.jit(atan2).lower(y, x).as_text()
    assert ("stablehlo.atan2" in hlo) != expected
