"""Polynomial ``sin``/``cos`` in plain ``jnp`` arithmetic (internal).

XLA's CPU backend evaluates ``jnp.sin``/``jnp.cos`` through a scalar library call (about
28 ns per element for the pair, float64) and re-evaluates them in every fused consumer.
:func:`sincos` instead reduces the argument once (Cody–Waite, ``x = k·π/2 + r`` with
``|r| ≤ π/4``) and evaluates two short polynomials on ``r``, sharing the reduction between
sine and cosine; XLA vectorises it like any other multiply–add chain.

Range: the reduction is exact (every product ``k·c`` of ``k`` with a part ``c`` of π/2 is
exact) for ``|x| ≤`` :data:`FAST_RANGE`: 2²⁰ rad in float64 (π/2 split 33 + 33 + 53 bits) and
2¹³ rad in float32 (8 + 11 + 24 bits). An angle beyond it is rejected, never reduced wrongly:
:func:`check_range` raises a ``ValueError`` for concrete angles (the public functions call it
on their inputs), and under ``jit`` the sine and cosine of such an angle are NaN, as for a NaN
or infinite one. There is no slower path for huge angles: one code path means one traced and
compiled copy of every kinematic kernel (a run-time branch between two paths doubled the
programs and their compilation time). 2¹³ rad is 1 300 turns; a float32 angle that large is
itself spaced 1e-3 rad apart, so such a joint value needs wrapping (or float64) anyway.

Accuracy (asserted in ``tests/test_fastmath.py`` against ``numpy.sin``/``numpy.cos`` in float64
of the same floating-point values, over the whole range): within 4.5e-16 (float64) / 2e-7
(float32) absolute, and where ``|value| > 1e-3`` within 1.5·eps·|value| (fdlibm's kernel
polynomials, degree 13/14, in float64; Cephes' ``sinf``/``cosf``, degree 7/8, in float32).
Only float32 and float64 are supported.

Backend: the polynomial is the CPU's choice (:mod:`jaxkin._backend`, ``poly_sincos``). On a GPU
or TPU, where ``sin``/``cos`` are vectorised device intrinsics, :func:`dispatch` hands ``fn``
:func:`sincos_xla` (XLA's own, with the same range: NaN beyond it, so that every backend
gives the same answers).

Derivatives: both have a custom JVP (``d sin = cos·dx``, ``d cos = −sin·dx``), so gradients of
any order are the analytic ones, evaluated with the same function.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import _backend

# fdlibm's split of π/2 (33 + 33 + 53 bits) and kernel polynomials (k_sin.c, k_cos.c)
_PIO2_64 = (1.57079632673412561417e00, 6.07710050630396597660e-11, 2.02226624879595063154e-21)
_SIN_64 = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_COS_64 = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)
# Cephes' split of π/2 for float32 (8 + 11 + 24 bits) and sinf/cosf polynomials
_PIO2_32 = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)
_SIN_32 = (-1.6666654611e-1, 8.3321608736e-3, -1.9515295891e-4)
_COS_32 = (4.166664568298827e-2, -1.388731625493765e-3, 2.443315711809948e-5)

#: largest ``|x|`` [rad] reduced by the polynomial path, per dtype: ``k = round(x·2/π)`` stays
#: below 2²⁰ (float64) / 2¹³ (float32), so each ``k·c`` above is exact
FAST_RANGE = {np.dtype(np.float64): 2.0**20, np.dtype(np.float32): 2.0**13}


def _horner(z, coeffs):
    acc = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        acc = c + z * acc
    return acc


def _fast(x):
    """The polynomial path; exact reduction only for ``|x| ≤ FAST_RANGE``."""
    wide = x.dtype == jnp.float64
    pio2, cs, cc = (_PIO2_64, _SIN_64, _COS_64) if wide else (_PIO2_32, _SIN_32, _COS_32)
    k = jnp.round(x * (2.0 / jnp.pi).__float__())
    r = ((x - k * pio2[0]) - k * pio2[1]) - k * pio2[2]
    z = r * r
    sin_r = r + (r * z) * _horner(z, cs)
    cos_r = (1.0 - 0.5 * z) + (z * z) * _horner(z, cc)
    n = k.astype(jnp.int32)  # |k| < 2²⁰ here
    swap = (n & 1) == 1
    s = jnp.where(swap, cos_r, sin_r)
    c = jnp.where(swap, sin_r, cos_r)
    s = jnp.where((n & 2) == 2, -s, s)
    c = jnp.where(((n + 1) & 2) == 2, -c, c)
    return s, c


def _beyond(x):
    """Elements no path reduces: ``|x| > FAST_RANGE``, NaN, ±inf."""
    return ~(jnp.abs(x) <= FAST_RANGE[np.dtype(x.dtype)])


def _in_range(impl):
    """``impl`` with NaN for the elements beyond :data:`FAST_RANGE` (and NaN, ±inf)."""

    def f(x):
        s, c = impl(x)
        far = _beyond(x)
        nan = jnp.full_like(s, jnp.nan)
        return jnp.where(far, nan, s), jnp.where(far, nan, c)

    return f


def _with_jvp(impl):
    @jax.custom_jvp
    def f(x):
        return impl(x)

    @f.defjvp
    def f_jvp(primals, tangents):
        (x,), (dx,) = primals, tangents
        s, c = f(x)
        return (s, c), (c * dx, -s * dx)

    return f


sincos_fast = _with_jvp(_in_range(_fast))
sincos_xla = _with_jvp(_in_range(lambda x: (jnp.sin(x), jnp.cos(x))))


def dispatch(fn):
    """``fn(sc)`` with ``sc`` the backend's sin/cos: :func:`sincos_fast` on the CPU
    (``poly_sincos`` of :mod:`jaxkin._backend`), :func:`sincos_xla` elsewhere. Both give NaN
    beyond :data:`FAST_RANGE`; check concrete angles with :func:`check_range` first."""
    return fn(sincos_fast if _backend.choice("poly_sincos") else sincos_xla)


def check_range(x, name: str = "q") -> None:
    """Raise a ``ValueError`` if a concrete ``x`` (angles [rad]) holds an angle beyond
    :data:`FAST_RANGE` for its dtype; NaN and ±inf are left to the callers' finiteness
    checks. Traced ``x`` (under ``jit``) is not checked: the sin/cos are NaN there."""
    if isinstance(x, jax.core.Tracer):
        return
    a = np.asarray(x)
    if a.dtype not in FAST_RANGE:
        return
    lim = FAST_RANGE[a.dtype]
    big = np.isfinite(a) & (np.abs(a) > lim)
    if np.any(big):
        worst = float(np.max(np.abs(a[big])))
        bits = int(np.log2(lim))
        raise ValueError(
            f"{name}: joint angles must satisfy |angle| <= 2**{bits} rad in {a.dtype} "
            f"({lim:.0f} rad, where the sin/cos reduce exactly), got |angle| = {worst:.6g}; "
            "wrap revolute joint values into a few turns (jaxkin.angles.wrap)"
            + ("" if a.dtype == np.float64 else " or compute in float64")
        )


def sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(sin x, cos x)`` elementwise, for float32 or float64 ``x`` of any shape [rad].

    Returns two arrays of ``x``'s shape and dtype; NaN where ``x`` is NaN, ±inf or beyond
    :data:`FAST_RANGE` (see the module docstring for the accuracy and the range).
    """
    x = jnp.asarray(x)
    if np.dtype(x.dtype) not in FAST_RANGE:
        raise ValueError(f"sincos needs float32 or float64, got dtype {x.dtype}")
    return dispatch(lambda sc: sc(x))


# ---------------------------------------------------------------------------------------
# atan2
# ---------------------------------------------------------------------------------------

# fdlibm's atan polynomial (s_atan.c, |t| < 7/16) and Cephes' atanf (|t| ≤ tan π/8)
_ATAN_64 = (
    3.33333333333329318027e-01,
    -1.99999999998764832476e-01,
    1.42857142725034663711e-01,
    -1.11111104054623557880e-01,
    9.09088713343650656196e-02,
    -7.69187620504482999495e-02,
    6.66107313738753120669e-02,
    -5.83357013379057348645e-02,
    4.97687799461593236017e-02,
    -3.65315727442169155270e-02,
    1.62858201153657823623e-02,
)
_ATAN_32 = (-3.33329491539e-1, 1.99777106478e-1, -1.38776856032e-1, 8.05374449538e-2)
_TAN_PI_8 = 0.41421356237309504880


def _split(x: float, dtype):
    """``x`` as ``hi + lo`` in ``dtype`` (``hi`` = ``x`` rounded, ``lo`` the rest rounded)."""
    hi = np.asarray(x, dtype)
    return float(hi), float(np.asarray(x - float(hi), dtype))


# π/4, π/2, π as (hi, lo) pairs per dtype (the float64 ones are fdlibm's atanhi/atanlo, pi_lo)
_PI_PARTS = {
    np.dtype(np.float64): {
        "pio4": (7.85398163397448278999e-01, 3.06161699786838301793e-17),
        "pio2": (1.57079632679489655800e00, 6.12323399573676603587e-17),
        "pi": (3.1415926535897931160e00, 1.2246467991473531772e-16),
    },
    np.dtype(np.float32): {
        k: _split(v, np.float32)
        for k, v in (("pio4", np.pi / 4), ("pio2", np.pi / 2), ("pi", np.pi))
    },
}


def _atan2_poly(y, x):
    """``atan2(y, x)`` from one reduction to ``|t| ≤ tan(π/8)`` and one polynomial, every
    quadrant and the IEEE special values by selects (no branch, no library call)."""
    wide = x.dtype == jnp.float64
    parts = _PI_PARTS[np.dtype(x.dtype)]
    ax, ay = jnp.abs(x), jnp.abs(y)
    both_inf = jnp.isinf(ax) & jnp.isinf(ay)
    ax = jnp.where(both_inf, 1.0, ax)
    ay = jnp.where(both_inf, 1.0, ay)
    swap = ay > ax
    num, den = jnp.minimum(ax, ay), jnp.maximum(ax, ay)  # 0 ≤ num ≤ den
    den_safe = jnp.where(den > 0, den, 1.0)
    mid = num > _TAN_PI_8 * den  # atan(num/den) = π/4 + atan((num − den)/(num + den))
    big = den > (2.0**1000 if wide else 2.0**120)  # scaled by 1/4 (exact) so num + den is finite
    n4, d4 = jnp.where(big, 0.25 * num, num), jnp.where(big, 0.25 * den, den)
    t = jnp.where(mid, (n4 - d4) / jnp.where(mid, n4 + d4, 1.0), num / den_safe)
    z = t * t
    if wide:
        w = z * z  # fdlibm's even/odd split of the polynomial
        c = _ATAN_64
        s1 = z * (c[0] + w * (c[2] + w * (c[4] + w * (c[6] + w * (c[8] + w * c[10])))))
        s2 = w * (c[1] + w * (c[3] + w * (c[5] + w * (c[7] + w * c[9]))))
        r = t - t * (s1 + s2)
    else:
        r = t + (t * z) * _horner(z, _ATAN_32)
    hi, lo = parts["pio4"]
    a = jnp.where(mid, hi + (r + lo), r)  # atan(num / den) in [0, π/4]
    hi, lo = parts["pio2"]
    a = jnp.where(swap, (hi - a) + lo, a)  # atan(ay / ax) in [0, π/2]
    hi, lo = parts["pi"]
    a = jnp.where(jnp.signbit(x), (hi - a) + lo, a)  # x < 0 or x = −0: π − that
    a = jnp.where(jnp.isnan(x) | jnp.isnan(y), jnp.nan, a)
    return jnp.where(jnp.signbit(y), -a, a)


@jax.custom_jvp
def atan2_poly(y, x):
    """:func:`atan2` by the polynomial, whatever the backend (see :func:`atan2`)."""
    return _atan2_poly(y, x)


@atan2_poly.defjvp
def _atan2_poly_jvp(primals, tangents):
    (y, x), (dy, dx) = primals, tangents
    r2 = x * x + y * y  # the derivative of jnp.arctan2 (NaN at the origin, as there)
    return atan2_poly(y, x), (x * dy - y * dx) / r2


def atan2(y, x) -> jax.Array:
    """``atan2(y, x)`` elementwise [rad, in ``[−π, π]``] for float32 or float64 arrays of one
    shape and dtype (broadcast first).

    On the CPU (``poly_atan2`` of :mod:`jaxkin._backend`), where XLA's ``atan2`` is a scalar
    library call per element, a vectorisable polynomial: the quotient of the
    smaller by the larger of ``|x|, |y|`` is reduced to ``|t| ≤ tan(π/8)``
    (``π/4 + atan((n − d)/(n + d))`` above it), ``atan t`` is fdlibm's degree-23 odd polynomial
    (float64) or Cephes' ``atanf`` (float32), and the octant is restored with π/4, π/2 and π in
    two parts each. Within 2 ulp of ``numpy.arctan2`` (asserted in ``tests/test_fastmath.py``
    over every quadrant and magnitude), and equal to it for ±0, ±inf and NaN. Elsewhere
    ``jnp.arctan2``. Derivatives: ``(x·dy − y·dx) / (x² + y²)`` either way.
    """
    if not _backend.choice("poly_atan2"):
        return jnp.arctan2(y, x)
    return atan2_poly(y, x)
