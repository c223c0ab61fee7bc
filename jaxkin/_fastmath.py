"""Polynomial ``sin``/``cos`` in plain ``jnp`` arithmetic (internal).

XLA's CPU backend evaluates ``jnp.sin``/``jnp.cos`` through a scalar library call (about 5 ns
per element) and re-evaluates them in every fused consumer. :func:`sincos` instead reduces the
argument once (Cody–Waite, ``x = k·π/2 + r`` with ``|r| ≤ π/4``) and evaluates two short
polynomials on ``r``, sharing the reduction between sine and cosine; XLA vectorises it like any
other multiply–add chain.

Accuracy (measured in ``tests/test_fastmath.py``, ``|x| ≤ 1e4``): float64 within 2 ulp of
``numpy.sin``/``numpy.cos`` (fdlibm's kernel polynomials, degree 13/14, three-part π/2); float32
within 2e-7 absolute (Cephes' ``sinf``/``cosf`` polynomials, degree 7/8). The reduction is
exact only for ``|x| < 2¹⁹·π/2`` in float64 and ``|x| < 2¹²`` in float32 — far beyond any joint
angle; larger arguments lose accuracy gradually (no Payne–Hanek reduction).

Derivatives: :func:`sincos` has a custom JVP (``d sin = cos·dx``, ``d cos = −sin·dx``), so
gradients of any order are the analytic ones, evaluated with the same polynomials.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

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


def _horner(z, coeffs):
    acc = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        acc = c + z * acc
    return acc


def _sincos_impl(x):
    wide = x.dtype == jnp.float64
    pio2, cs, cc = (_PIO2_64, _SIN_64, _COS_64) if wide else (_PIO2_32, _SIN_32, _COS_32)
    k = jnp.round(x * (2.0 / jnp.pi).__float__())
    r = ((x - k * pio2[0]) - k * pio2[1]) - k * pio2[2]
    z = r * r
    sin_r = r + (r * z) * _horner(z, cs)
    cos_r = (1.0 - 0.5 * z) + (z * z) * _horner(z, cc)
    n = k.astype(jnp.int32)
    swap = (n & 1) == 1
    s = jnp.where(swap, cos_r, sin_r)
    c = jnp.where(swap, sin_r, cos_r)
    s = jnp.where((n & 2) == 2, -s, s)
    c = jnp.where(((n + 1) & 2) == 2, -c, c)
    return s, c


@jax.custom_jvp
def sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(sin x, cos x)`` elementwise, for floating ``x`` of any shape [rad].

    Returns two arrays of ``x``'s shape and dtype. See the module docstring for accuracy.
    """
    return _sincos_impl(x)


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -s * dx)
