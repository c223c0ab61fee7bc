"""Polynomial ``sin``/``cos`` in plain ``jnp`` arithmetic (internal).

XLA's CPU backend evaluates ``jnp.sin``/``jnp.cos`` through a scalar library call (about 5 ns
per element) and re-evaluates them in every fused consumer. :func:`sincos` instead reduces the
argument once (Cody–Waite, ``x = k·π/2 + r`` with ``|r| ≤ π/4``) and evaluates two short
polynomials on ``r``, sharing the reduction between sine and cosine; XLA vectorises it like any
other multiply–add chain.

Range: the reduction is exact (every product ``k·c`` of ``k`` with a part ``c`` of π/2 is
exact) for ``|x| ≤`` :data:`FAST_RANGE`: 2²⁰ rad in float64 (π/2 split 33 + 33 + 53 bits) and
2¹³ rad in float32 (8 + 11 + 24 bits). :func:`dispatch` runs a computation with the polynomial
when every angle of it is in that range, and otherwise with :func:`sincos_mixed`, which takes
XLA's ``jnp.sin``/``jnp.cos`` (a full-precision reduction for every finite argument; NaN for
NaN and ±inf) for the elements beyond. The choice is made in Python where the angles are
concrete and by one ``lax.cond`` under ``jit``, so ordinary angles pay one reduction over the
input. Under ``vmap`` the range test answers for the whole batch (a custom batching rule), so
it stays a branch instead of becoming a select that runs both paths.

Accuracy (asserted in ``tests/test_fastmath.py`` against ``numpy.sin``/``numpy.cos`` in float64
of the same floating-point values, at every magnitude up to the largest float): within
4.5e-16 (float64) / 2e-7 (float32) absolute, and where ``|value| > 1e-3`` within 1.5·eps·|value|
(fdlibm's kernel polynomials, degree 13/14, in float64; Cephes' ``sinf``/``cosf``, degree 7/8,
in float32). Only float32 and float64 are supported.

Backend: the polynomial is the CPU's choice (:mod:`jaxkin._backend`, ``poly_sincos``). On a GPU
or TPU, where ``sin``/``cos`` are vectorised device intrinsics, :func:`dispatch` hands ``fn``
:func:`sincos_xla` (XLA's own, every finite argument) and no range test runs.

Derivatives: :func:`sincos` has a custom JVP (``d sin = cos·dx``, ``d cos = −sin·dx``), so
gradients of any order are the analytic ones, evaluated with the same function.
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
    """Elements the polynomial path cannot reduce: ``|x| > FAST_RANGE``, NaN, ±inf."""
    return ~(jnp.abs(x) <= FAST_RANGE[np.dtype(x.dtype)])


def _mixed(x):
    """The polynomial path where it is exact, XLA's ``sin``/``cos`` elsewhere."""
    far = _beyond(x)
    s, c = _fast(jnp.where(far, jnp.zeros_like(x), x))
    x_far = jnp.where(far, x, jnp.zeros_like(x))
    return jnp.where(far, jnp.sin(x_far), s), jnp.where(far, jnp.cos(x_far), c)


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


sincos_fast = _with_jvp(_fast)
sincos_mixed = _with_jvp(_mixed)
sincos_xla = _with_jvp(lambda x: (jnp.sin(x), jnp.cos(x)))


@jax.custom_batching.custom_vmap
def _all_in_range(x):
    return jnp.all(jnp.abs(x) <= FAST_RANGE[np.dtype(x.dtype)])  # False for NaN


@_all_in_range.def_vmap
def _all_in_range_vmap(axis_size, in_batched, x):
    # one answer for the whole batch, so that a cond on it stays a branch under vmap
    return _all_in_range(x), False


def in_fast_range(x) -> jax.Array:
    """Scalar bool: every element of ``x`` lies in :data:`FAST_RANGE` (False for NaN/±inf).

    Under ``vmap`` the answer is the one for the whole batch (not per batch element), so that a
    ``lax.cond`` on it stays a branch instead of becoming a select that runs both sides.
    """
    return _all_in_range(jax.lax.stop_gradient(x))


def dispatch(fn, x, fast: bool | None = None):
    """``fn(sc)`` with ``sc`` the fastest sin/cos that is exact for every element of ``x``.

    Off the CPU (``poly_sincos`` of :mod:`jaxkin._backend` false) ``fn`` receives
    :func:`sincos_xla` and nothing else is decided. On the CPU ``fn`` receives
    :func:`sincos_fast` when :func:`in_fast_range` ``(x)``, else :func:`sincos_mixed`.
    ``fast`` (a Python bool) states the answer when the caller knows it; otherwise, where it
    is concrete (eager calls, also under an eager ``grad`` or ``vmap``), Python picks, and
    under ``jit`` one ``lax.cond`` does. Wrap the whole computation that consumes the sines
    and cosines, up to its outputs, so that it stays one fused program.
    """
    if not _backend.choice("poly_sincos"):
        return fn(sincos_xla)
    if fast is None:
        fast = concrete_in_fast_range(x)
    if fast is None:  # traced: decided at run time
        return jax.lax.cond(in_fast_range(x), lambda: fn(sincos_fast), lambda: fn(sincos_mixed))
    return fn(sincos_fast if fast else sincos_mixed)


def concrete_in_fast_range(x) -> bool | None:
    """:func:`in_fast_range` as a Python bool, or ``None`` where ``x`` is traced."""
    try:
        return bool(in_fast_range(x))
    except jax.errors.ConcretizationTypeError:
        return None


def sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(sin x, cos x)`` elementwise, for float32 or float64 ``x`` of any shape [rad].

    Returns two arrays of ``x``'s shape and dtype; correct for every finite ``x``, NaN where
    ``x`` is NaN or ±inf. See the module docstring for the accuracy and the fast range.
    """
    x = jnp.asarray(x)
    if np.dtype(x.dtype) not in FAST_RANGE:
        raise ValueError(f"sincos needs float32 or float64, got dtype {x.dtype}")
    return dispatch(lambda sc: sc(x), x)
