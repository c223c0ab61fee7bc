"""Trajectories: piecewise polynomials, cubic splines, quintic segments, a time law, derivatives.

A trajectory of ``D`` channels (for a robot, the six joints) through ``N`` knots is a
:class:`PPoly` — knot times ``breaks (N,)`` and coefficients ``coef (N-1, K+1, *trail)`` of the
local polynomial ``Σ_k coef[i, k]·(t − breaks[i])^k`` — so cubic splines, quintic lead-in /
lead-out segments and their concatenation share one evaluator, :func:`ppoly_eval`. Trailing dims
``*trail`` are arbitrary (``(6,)`` for joints, ``(3,)`` for a Cartesian path); other batch axes
are handled with ``jax.vmap``. :func:`polyline_progress` is the time law along a polyline (rest
at the vertices, or constant speed). Angle unwrapping is :func:`jaxkin.angles.unwrap`.

Units: times [s]; positions in the units of ``y`` (rad for joints, m for paths); derivatives
in those units per second, per second², per second³.

One module on purpose (just over 500 lines): every piece here builds or samples a
time-parametrised path on the one :class:`PPoly` representation, so splines, segments, the time
law and derivatives are read side by side; limit checks are :mod:`jaxkin.limits`.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.lax.linalg import tridiagonal_solve

_BCS = ("clamped", "natural", "not-a-knot", "periodic")

# ---------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------


def _concrete(*xs) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


def _float_dtype(*xs):
    """Common floating dtype of arrays (Python scalars are weak: they follow the arrays)."""
    dtype = jnp.result_type(*xs)
    return dtype if jnp.issubdtype(dtype, jnp.floating) else jnp.zeros(()).dtype


def _as_float(x, name: str, dtype=None) -> jax.Array:
    x = jnp.asarray(x)
    if not (jnp.issubdtype(x.dtype, jnp.floating) or jnp.issubdtype(x.dtype, jnp.integer)):
        raise ValueError(f"{name} must be a numeric array, got dtype {x.dtype}")
    if dtype is None:
        dtype = x.dtype if jnp.issubdtype(x.dtype, jnp.floating) else jnp.zeros(()).dtype
    x = x.astype(dtype)
    if _concrete(x) and not np.all(np.isfinite(np.asarray(x))):
        raise ValueError(f"{name} must be finite, got NaN or infinite values")
    return x


def _check_knots(t, n_min: int, name: str = "t") -> None:
    if t.ndim != 1 or t.shape[0] < n_min:
        raise ValueError(f"{name} must have shape (N,) with N ≥ {n_min}, got {tuple(t.shape)}")
    if _concrete(t) and not np.all(np.diff(np.asarray(t)) > 0):
        raise ValueError(f"{name} must be strictly increasing")


# ---------------------------------------------------------------------------------------
# piecewise polynomials
# ---------------------------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PPoly:
    """A piecewise polynomial in local coordinates (a pytree; jit/vmap/grad pass through).

    Attributes:
        breaks: ``(N,)`` increasing break times [s].
        coef: ``(N-1, K+1, *trail)``; on ``[breaks[i], breaks[i+1]]`` the value is
            ``Σ_k coef[i, k]·(t − breaks[i])^k`` (degree ``K``, static from the shape).
    """

    breaks: jax.Array
    coef: jax.Array

    @property
    def degree(self) -> int:
        """Polynomial degree ``K``."""
        return self.coef.shape[1] - 1

    @property
    def trail_shape(self) -> tuple[int, ...]:
        """Shape of one sample, e.g. ``(6,)``."""
        return tuple(self.coef.shape[2:])

    @property
    def t_start(self) -> jax.Array:
        """First break time [s]."""
        return self.breaks[0]

    @property
    def t_end(self) -> jax.Array:
        """Last break time [s]."""
        return self.breaks[-1]


def ppoly_eval(pp: PPoly, t, nu: int = 0) -> jax.Array:
    """Evaluate the ``nu``-th time derivative of a piecewise polynomial.

    Args:
        pp: the polynomial.
        t: times [s], any shape ``S``. Outside ``[t_start, t_end]`` the end pieces are
            extended (polynomial extrapolation).
        nu: static derivative order (0 position, 1 velocity, 2 acceleration, 3 jerk, …).
    Returns:
        ``(*S, *trail)`` values [units of y / s^nu].
    """
    if not isinstance(nu, int) or nu < 0:
        raise ValueError(f"nu must be a non-negative int, got {nu!r}")
    t = _as_float(t, "t", pp.coef.dtype)
    return _ppoly_eval(pp.breaks, pp.coef, t, nu)


@jax.jit(static_argnames=("nu",))
def _ppoly_eval(breaks, coef, t, nu):
    n = breaks.shape[0]
    trail = coef.shape[2:]
    K = coef.shape[1] - 1
    if nu > K:
        return jnp.zeros(t.shape + trail, coef.dtype)
    idx = jnp.clip(jnp.searchsorted(breaks, t, side="right") - 1, 0, n - 2)
    h = t - breaks[idx]
    c = coef[idx]  # (*S, K+1, *trail)
    h = h.reshape(h.shape + (1,) * len(trail))

    def term(k):  # c_k·k!/(k−nu)!, the derivative's k−nu coefficient
        return jnp.take(c, k, axis=t.ndim) * (math.factorial(k) / math.factorial(k - nu))

    out = term(K)
    for k in range(K - 1, nu - 1, -1):  # Horner
        out = out * h + term(k)
    return out


def ppoly_derivatives(pp: PPoly, t, order: int = 3) -> tuple[jax.Array, ...]:
    """Position and its first ``order`` derivatives at times ``t``.

    Returns a tuple of ``order + 1`` arrays ``(*S, *trail)``: (position, velocity,
    acceleration, jerk, …) for ``order = 3``.
    """
    return tuple(ppoly_eval(pp, t, nu) for nu in range(order + 1))


def ppoly_derivative(pp: PPoly, nu: int = 1) -> PPoly:
    """The ``nu``-th derivative as a :class:`PPoly` of degree ``K − nu`` (at least 0)."""
    K = pp.degree
    if nu > K:
        return PPoly(pp.breaks, jnp.zeros_like(pp.coef[:, :1]))
    scale = np.array([math.factorial(k) / math.factorial(k - nu) for k in range(nu, K + 1)])
    scale = scale.reshape((1, -1) + (1,) * len(pp.trail_shape))
    return PPoly(pp.breaks, pp.coef[:, nu:] * jnp.asarray(scale, pp.coef.dtype))


def ppoly_concat(*pieces: PPoly) -> PPoly:
    """Join piecewise polynomials end to start (each ``t_end`` must equal the next ``t_start``).

    Degrees may differ (lower ones are padded with zero coefficients); trailing shapes must
    match. Continuity of values/derivatives at the joins is the caller's design (e.g. a
    :func:`hermite_quintic` lead-in matching a spline's start state).
    """
    if not pieces:
        raise ValueError("ppoly_concat needs at least one PPoly")
    trail = pieces[0].trail_shape
    for p in pieces:
        if p.trail_shape != trail:
            raise ValueError(
                f"all pieces must share a trailing shape, got {trail} and {p.trail_shape}"
            )
    for a, b in zip(pieces[:-1], pieces[1:], strict=True):
        if _concrete(a.breaks, b.breaks):
            gap = abs(float(a.breaks[-1]) - float(b.breaks[0]))
            eps = float(jnp.finfo(jnp.result_type(a.breaks, b.breaks)).eps)
            tol = 16 * eps * max(1.0, abs(float(b.breaks[0])))
            if gap > tol:
                raise ValueError(
                    f"pieces must join: t_end {float(a.breaks[-1])} != next t_start "
                    f"{float(b.breaks[0])}"
                )
    K = max(p.degree for p in pieces)
    dtype = jnp.result_type(*[p.coef.dtype for p in pieces])

    def pad(c):
        width = [(0, 0), (0, K + 1 - c.shape[1])] + [(0, 0)] * len(trail)
        return jnp.pad(c.astype(dtype), width)

    breaks = jnp.concatenate(
        [pieces[0].breaks.astype(dtype)] + [p.breaks[1:].astype(dtype) for p in pieces[1:]]
    )
    return PPoly(breaks, jnp.concatenate([pad(p.coef) for p in pieces], axis=0))


# ---------------------------------------------------------------------------------------
# cubic splines
# ---------------------------------------------------------------------------------------


def _cyclic_solve(dl, d, du, corner_lo, corner_hi, b):
    """Solve a cyclic tridiagonal system by Sherman–Morrison (two tridiagonal solves).

    ``corner_hi = A[0, n-1]``, ``corner_lo = A[n-1, 0]``; ``b`` is ``(n, P)``.
    """
    n = d.shape[0]
    gamma = -d[0]
    d_mod = d.at[0].add(-gamma).at[n - 1].add(-corner_lo * corner_hi / gamma)
    u = jnp.zeros((n, 1), b.dtype).at[0, 0].set(gamma).at[n - 1, 0].set(corner_lo)
    sol = tridiagonal_solve(dl, d_mod, du, jnp.concatenate([b, u], axis=1))
    x, z = sol[:, :-1], sol[:, -1:]
    vx = x[0] + corner_hi / gamma * x[n - 1]
    vz = z[0, 0] + corner_hi / gamma * z[n - 1, 0]
    return x - z * (vx / (1.0 + vz))[None, :]


def cubic_spline(t, y, bc: str = "clamped", v_start=None, v_end=None) -> PPoly:
    """C² cubic spline through knots, by one tridiagonal solve for the knot slopes.

    Args:
        t: ``(N,)`` strictly increasing knot times [s].
        y: ``(N, *trail)`` knot values (e.g. ``(N, 6)`` joint angles [rad]).
        bc: static boundary condition:
            ``"clamped"`` — given end velocities ``v_start``, ``v_end`` (default 0: rest);
            ``"natural"`` — zero second derivative at both ends;
            ``"not-a-knot"`` — continuous third derivative at the second and second-last knots
            (N ≥ 4);
            ``"periodic"`` — ``y[0] == y[-1]`` and matching velocity and acceleration at the
            ends (N ≥ 4).
        v_start, v_end: ``(*trail)`` or broadcastable end velocities for ``"clamped"``
            [units of y / s].
    Returns:
        :class:`PPoly` of degree 3 with ``coef (N-1, 4, *trail)``.
    Raises:
        ValueError: unknown ``bc``, shapes, too few knots, non-increasing ``t``, non-finite
            values, velocities given for a non-clamped spline, a periodic ``y`` that does not
            close.
    """
    if bc not in _BCS:
        raise ValueError(f"bc must be one of {_BCS}, got {bc!r}")
    if bc != "clamped" and (v_start is not None or v_end is not None):
        raise ValueError(f"v_start / v_end apply only to bc='clamped', got bc={bc!r}")
    y = jnp.asarray(y)
    t = jnp.asarray(t)
    dtype = _float_dtype(t, y)
    t = _as_float(t, "t", dtype)
    y = _as_float(y, "y", dtype)
    _check_knots(t, 4 if bc in ("not-a-knot", "periodic") else 2)
    n = t.shape[0]
    if y.ndim < 1 or y.shape[0] != n:
        raise ValueError(f"y must have shape (N, ...) with N = {n} knots, got {tuple(y.shape)}")
    trail = y.shape[1:]
    Y = y.reshape(n, -1)  # (N, P)
    if bc == "periodic" and _concrete(Y):
        gap = float(np.max(np.abs(np.asarray(Y[0] - Y[-1])), initial=0.0))
        if gap > 1e-9 * max(1.0, float(np.max(np.abs(np.asarray(Y)), initial=0.0))):
            raise ValueError(f"bc='periodic' needs y[0] == y[-1], got a gap of {gap:.3g}")
    P = Y.shape[1]
    v0 = jnp.zeros(trail, dtype) if v_start is None else v_start
    v1 = jnp.zeros(trail, dtype) if v_end is None else v_end
    v0, v1 = _as_float(v0, "v_start", dtype), _as_float(v1, "v_end", dtype)
    try:
        v0 = jnp.broadcast_to(v0, trail).reshape(1, P)
        v1 = jnp.broadcast_to(v1, trail).reshape(1, P)
    except ValueError as err:
        raise ValueError(
            f"v_start / v_end must broadcast to {trail}, got {v0.shape} and {v1.shape}"
        ) from err
    coef = _cubic_coef(t, Y, v0, v1, bc)  # (N-1, 4, P)
    return PPoly(t, coef.reshape((n - 1, 4) + trail))


@jax.jit(static_argnames=("bc",))
def _cubic_coef(t, Y, v0, v1, bc):
    """Knot slopes by one tridiagonal solve, then the cubic coefficients ``(N-1, 4, P)``."""
    dtype = Y.dtype
    h = jnp.diff(t)  # (N-1,)
    m = jnp.diff(Y, axis=0) / h[:, None]  # (N-1, P)

    # interior rows i = 1..N-2: h_i·s_{i-1} + 2(h_{i-1}+h_i)·s_i + h_{i-1}·s_{i+1} = rhs
    dl_in = h[1:]
    d_in = 2.0 * (h[:-1] + h[1:])
    du_in = h[:-1]
    b_in = 3.0 * (h[1:, None] * m[:-1] + h[:-1, None] * m[1:])
    one = jnp.ones((1,), dtype)
    zero = jnp.zeros((1,), dtype)

    if bc == "periodic":
        # unknowns s_0..s_{N-2} (s_{N-1} = s_0); row 0 wraps round to the last interval
        hl, h0 = h[-1], h[0]
        d = jnp.concatenate([2.0 * (hl + h0)[None], d_in])
        dl = jnp.concatenate([zero, dl_in])
        du = jnp.concatenate([(hl * one), du_in])
        b = jnp.concatenate([3.0 * (h0 * m[-1] + hl * m[0])[None], b_in])
        # cyclic entries: A[0, n-2] = h_0 (coefficient of s_{-1}); A[n-2, 0] = h_{N-3}
        corner_hi = h0
        corner_lo = du[-1]
        du = du.at[-1].set(0.0)
        s = _cyclic_solve(dl, d, du, corner_lo, corner_hi, b)
        s = jnp.concatenate([s, s[:1]], axis=0)
    else:
        if bc == "clamped":
            first = (one, zero, v0)  # (d, du, b) of row 0
            last = (zero, one, v1)  # (dl, d, b) of row N-1
        elif bc == "natural":
            first = (2.0 * one, one, 3.0 * m[:1])
            last = (one, 2.0 * one, 3.0 * m[-1:])
        else:  # not-a-knot
            h0, h1 = h[0], h[1]
            hA, hB = h[-2], h[-1]
            first = (
                h1 * one,
                (h0 + h1) * one,
                (((h0 + 2.0 * (h0 + h1)) * h1 * m[0] + h0 * h0 * m[1]) / (h0 + h1))[None],
            )
            last = (
                (hA + hB) * one,
                hA * one,
                ((hB * hB * m[-2] + (2.0 * (hA + hB) + hB) * hA * m[-1]) / (hA + hB))[None],
            )
        d = jnp.concatenate([first[0], d_in, last[1]])
        du = jnp.concatenate([first[1], du_in, zero])
        dl = jnp.concatenate([zero, dl_in, last[0]])
        b = jnp.concatenate([first[2], b_in, last[2]], axis=0)
        s = tridiagonal_solve(dl, d, du, b)  # (N, P) knot slopes

    hh = h[:, None]
    c2 = (3.0 * m - 2.0 * s[:-1] - s[1:]) / hh
    c3 = (s[:-1] + s[1:] - 2.0 * m) / (hh * hh)
    return jnp.stack([Y[:-1], s[:-1], c2, c3], axis=1)


def natural_spline_derivatives(y, dt) -> tuple[jax.Array, jax.Array]:
    """First and second derivatives at the knots of the natural cubic spline through samples
    at uniform spacing.

    The same spline as :func:`cubic_spline` with ``bc="natural"`` on the knots ``k·dt``, solved
    for the knot second derivatives (the ``[1, 4, 1]`` system of a uniform grid) instead of
    building a :class:`PPoly`: the cheap path when only the knot values are needed (e.g. peak
    joint velocities of many candidate paths).

    Args:
        y: ``(..., N, D)`` samples along axis ``-2``, ``N ≥ 3`` (e.g. joint angles [rad]).
        dt: static scalar knot spacing [s] (> 0).
    Returns:
        ``(yd, ydd)``, each ``(..., N, D)`` [units of y / s, / s²]; ``ydd = 0`` at both ends
        (natural end conditions). Linear in ``y`` (one tridiagonal solve), so differentiable.
    Raises:
        ValueError: fewer than 3 samples, ``dt`` not positive, non-finite concrete ``y``.
    """
    y = _as_float(y, "y")
    n = y.shape[-2] if y.ndim >= 2 else 0
    if n < 3:
        raise ValueError(f"y must have shape (..., N, D) with N ≥ 3 samples, got {y.shape}")
    h = float(dt)
    if not h > 0:
        raise ValueError(f"dt must be > 0, got {h}")
    rhs = (6.0 / h**2) * (y[..., 2:, :] - 2.0 * y[..., 1:-1, :] + y[..., :-2, :])
    m = n - 2
    batch = rhs.shape[:-2]
    ones = jnp.ones(m - 1, y.dtype)
    zero1 = jnp.zeros(1, y.dtype)
    dl = jnp.broadcast_to(jnp.concatenate([zero1, ones]), batch + (m,))
    du = jnp.broadcast_to(jnp.concatenate([ones, zero1]), batch + (m,))
    dd = jnp.broadcast_to(jnp.full(m, 4.0, y.dtype), batch + (m,))
    M_in = tridiagonal_solve(dl, dd, du, rhs)
    zero = jnp.zeros_like(y[..., :1, :])
    M = jnp.concatenate([zero, M_in, zero], axis=-2)
    slope = (y[..., 1:, :] - y[..., :-1, :]) / h
    yd_left = slope - h * (2.0 * M[..., :-1, :] + M[..., 1:, :]) / 6.0
    yd_last = slope[..., -1:, :] + h * (M[..., -2:-1, :] + 2.0 * M[..., -1:, :]) / 6.0
    return jnp.concatenate([yd_left, yd_last], axis=-2), M


# ---------------------------------------------------------------------------------------
# quintic segments
# ---------------------------------------------------------------------------------------


def hermite_quintic(t0, t1, y0, v0, a0, y1, v1, a1) -> PPoly:
    """The quintic on ``[t0, t1]`` matching position, velocity and acceleration at both ends.

    With ``v0 = a0 = v1 = a1 = 0`` it is the minimum-jerk rest-to-rest move. Use it for
    lead-in (rest → the moving start state) and lead-out (end state → rest) segments.

    Args:
        t0, t1: scalar start and end times [s], ``t1 > t0``.
        y0, v0, a0, y1, v1, a1: end states, each broadcastable to a common ``trail`` shape
            (e.g. ``(6,)``) [units, units/s, units/s²].
    Returns:
        :class:`PPoly` with one piece, ``coef (1, 6, *trail)``.
    """
    ends = [jnp.asarray(x) for x in (y0, v0, a0, y1, v1, a1)]
    t0, t1 = jnp.asarray(t0), jnp.asarray(t1)
    dtype = _float_dtype(t0, t1, *ends)
    names = ("y0", "v0", "a0", "y1", "v1", "a1")
    ends = [_as_float(x, name, dtype) for x, name in zip(ends, names, strict=True)]
    t0, t1 = _as_float(t0, "t0", dtype), _as_float(t1, "t1", dtype)
    if t0.ndim or t1.ndim:
        raise ValueError(f"t0 and t1 must be scalars, got shapes {t0.shape} and {t1.shape}")
    if _concrete(t0, t1) and not float(t1) > float(t0):
        raise ValueError(f"hermite_quintic needs t1 > t0, got t0={float(t0)}, t1={float(t1)}")
    try:
        y0, v0, a0, y1, v1, a1 = jnp.broadcast_arrays(*ends)
    except ValueError as err:
        raise ValueError(
            f"end states must broadcast to one shape, got {[tuple(x.shape) for x in ends]}"
        ) from err
    T = t1 - t0
    dy = y1 - y0
    c3 = (20.0 * dy - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T**2) / (2.0 * T**3)
    c4 = (-30.0 * dy + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T**2) / (2.0 * T**4)
    c5 = (12.0 * dy - 6.0 * (v1 + v0) * T + (a1 - a0) * T**2) / (2.0 * T**5)
    coef = jnp.stack([y0, v0, 0.5 * a0, c3, c4, c5], axis=0)[None]
    return PPoly(jnp.stack([t0, t1]), coef)


# ---------------------------------------------------------------------------------------
# time law along a polyline
# ---------------------------------------------------------------------------------------


def _smoothstep5(u):
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


def _smoothstep5_integral(u):
    # ∫₀ᵘ S(x) dx = 2.5u⁴ − 3u⁵ + u⁶, equal to 1/2 at u = 1
    return u**4 * (2.5 + u * (-3.0 + u))


def polyline_progress(t, duration, n_edges: int, edge_length, blend=None):
    """Where a point walking a polyline of equal edges is at time ``t``: edge, distance, speed.

    The ``n_edges`` edges of length ``L`` are walked one after the other in
    ``duration``, each in ``Te = duration / n_edges``.

    * ``blend=None``: constant speed ``L / Te``; the velocity turns instantly at each vertex.
    * ``blend = τ_b`` in ``(0, Te/2]``: rest at every vertex. Along each edge the speed rises
      from 0 to the cruise speed ``v_c = L / (Te − τ_b)`` over ``τ_b`` with the quintic
      smoothstep ``S(u) = 10u³ − 15u⁴ + 6u⁵``, cruises, and falls back to 0 symmetrically, so
      distance, speed, acceleration and jerk are continuous and the last three vanish at
      every vertex.

    Args:
        t: ``(...,)`` times [s]; clipped to ``[0, duration]``.
        duration: total time [s] (> 0).
        n_edges: static number of edges (≥ 1).
        edge_length: ``()`` length of every edge [m] (any length unit).
        blend: ``()`` speed-up / slow-down time at each vertex [s], or None.
    Returns:
        ``(edge (...,) int32 in [0, n_edges), s (...,) distance along that edge in [0, L],
        speed (...,) ds/dt)`` [m, m/s].
    Raises:
        ValueError: ``n_edges < 1``; for concrete values, ``duration ≤ 0``, ``blend`` outside
            ``(0, Te/2]``, non-finite ``t``.
    """
    if not isinstance(n_edges, int) or n_edges < 1:
        raise ValueError(f"n_edges must be a positive int, got {n_edges!r}")
    t = _as_float(t, "t")
    L = _as_float(edge_length, "edge_length", t.dtype)
    if _concrete(duration) and not float(duration) > 0:
        raise ValueError(f"duration must be > 0 [s], got {float(duration)}")
    Te = duration / n_edges
    t = jnp.clip(t, 0.0, duration)
    edge = jnp.clip(jnp.floor(t / Te), 0, n_edges - 1)
    tau = t - edge * Te
    if blend is None:
        speed = jnp.full_like(tau, 1.0) * (L / Te)
        return edge.astype(jnp.int32), tau * (L / Te), speed
    tb = _as_float(blend, "blend", t.dtype)
    if _concrete(tb, duration) and not 0.0 < float(tb) <= float(Te) / 2:
        raise ValueError(f"blend must be in (0, Te/2] = (0, {float(Te) / 2:g}] s, got {float(tb)}")
    vc = L / (Te - tb)
    u_in = jnp.clip(tau / tb, 0.0, 1.0)
    u_out = jnp.clip((Te - tau) / tb, 0.0, 1.0)
    s_in = vc * tb * _smoothstep5_integral(u_in)
    s_out = L - vc * tb * _smoothstep5_integral(u_out)
    s_mid = vc * (tau - tb / 2)
    s = jnp.where(tau < tb, s_in, jnp.where(tau > Te - tb, s_out, s_mid))
    speed = vc * jnp.minimum(_smoothstep5(u_in), _smoothstep5(u_out))
    return edge.astype(jnp.int32), s, speed


# ---------------------------------------------------------------------------------------
# joint-space helpers
# ---------------------------------------------------------------------------------------


def finite_difference(y, dt, axis: int = 0) -> jax.Array:
    """Second-order accurate derivative of uniformly sampled data.

    Central differences inside, second-order one-sided differences at both ends.

    Args:
        y: samples, ``N ≥ 3`` along ``axis`` (any other dims).
        dt: scalar sample interval [s] (> 0).
        axis: static sample axis.
    Returns:
        Array of ``y``'s shape [units of y / s].
    """
    y = _as_float(y, "y")
    dt = _as_float(dt, "dt", y.dtype)
    if dt.ndim:
        raise ValueError(f"dt must be a scalar, got shape {dt.shape}")
    if _concrete(dt) and not float(dt) > 0:
        raise ValueError(f"dt must be > 0, got {float(dt)}")
    y = jnp.moveaxis(y, axis, 0)
    if y.shape[0] < 3:
        raise ValueError(f"finite_difference needs ≥ 3 samples along axis {axis}, got {y.shape[0]}")
    inner = (y[2:] - y[:-2]) / (2 * dt)
    first = (-3 * y[0] + 4 * y[1] - y[2]) / (2 * dt)
    last = (3 * y[-1] - 4 * y[-2] + y[-3]) / (2 * dt)
    return jnp.moveaxis(jnp.concatenate([first[None], inner, last[None]], axis=0), 0, axis)


def finite_differences(y, dt, order: int = 3, axis: int = 0) -> tuple[jax.Array, ...]:
    """Repeated :func:`finite_difference`: ``(ẏ, ÿ, …)`` up to ``order`` (static)."""
    out, cur = [], y
    for _ in range(order):
        cur = finite_difference(cur, dt, axis)
        out.append(cur)
    return tuple(out)


__all__ = [
    "PPoly",
    "cubic_spline",
    "finite_difference",
    "finite_differences",
    "hermite_quintic",
    "natural_spline_derivatives",
    "polyline_progress",
    "ppoly_concat",
    "ppoly_derivative",
    "ppoly_derivatives",
    "ppoly_eval",
]
