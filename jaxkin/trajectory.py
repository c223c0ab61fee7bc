"""Trajectories: piecewise polynomials, cubic splines, quintic segments, time scaling, checks.

Everything is a pure function of arrays. A trajectory of ``D`` channels (for a robot, the six
joints) through ``N`` knots is a :class:`PPoly` — knot times ``breaks (N,)`` and coefficients
``coef (N-1, K+1, *trail)`` of the local polynomial ``Σ_k coef[i, k]·(t − breaks[i])^k`` —
so cubic splines, quintic lead-in/lead-out segments and their concatenation share one
evaluator, :func:`ppoly_eval`, which takes any array of times and returns positions or any
derivative (velocity, acceleration, jerk). Trailing dims ``*trail`` are arbitrary (``(6,)``
for joints, ``(3,)`` for a Cartesian path, ``(B, 6)`` for a batch of trajectories sharing knot
times); other batch axes are handled with ``jax.vmap``.

Time scaling of a path given by arc length ``s ∈ [0, L]`` (:class:`SpeedProfile`): the
constant-speed baseline and a corner-aware profile that slows to a chosen fraction of the
cruise speed around given corner arc lengths, within the same total time.

Units: times [s]; positions in the units of ``y`` (rad for joints, m for paths); derivatives
in those units per second, per second², per second³.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.lax.linalg import tridiagonal_solve

from jaxkin.dynamics import GRAVITY, inverse_dynamics
from jaxkin.kinematics import check_q
from jaxkin.robot import Robot, validate_robot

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
# time scaling along a path parametrised by arc length
# ---------------------------------------------------------------------------------------
# dip shape b(u) = ((1 + cos πu)/2)² on |u| < 1, 0 outside: b(0) = 1, C³ at |u| = 1 (so the
# path speed is C³, the path jerk C¹), area ∫b = 3/4, antiderivative B(u) in closed form.

_DIP_AREA = 0.75


def _dip(u):
    inside = jnp.abs(u) < 1.0
    pu = jnp.pi * jnp.clip(u, -1.0, 1.0)
    b = 0.375 + 0.5 * jnp.cos(pu) + 0.125 * jnp.cos(2 * pu)
    db = -0.5 * jnp.pi * jnp.sin(pu) - 0.25 * jnp.pi * jnp.sin(2 * pu)
    ddb = -0.5 * jnp.pi**2 * (jnp.cos(pu) + jnp.cos(2 * pu))
    uc = jnp.clip(u, -1.0, 1.0)
    B = 0.375 * (uc + 1.0) + jnp.sin(pu) / (2 * jnp.pi) + jnp.sin(2 * pu) / (16 * jnp.pi)
    zero = jnp.zeros_like(u)
    return B, jnp.where(inside, b, zero), jnp.where(inside, db, zero), jnp.where(inside, ddb, zero)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SpeedProfile:
    """Time scaling ``s(t)`` of a path of length ``L`` covered in time ``T`` (a pytree).

    ``ṡ(t) = V·(1 − (1 − f)·Σ_c b((t − t_c)/w))``: cruise speed ``V``, dipping to ``f·V`` at
    each corner time ``t_c``, the time at which ``s(t_c)`` equals the corner's arc length;
    ``b`` is a smooth bump of half-width ``w`` (see :func:`corner_slowdown`).

    Attributes:
        length: ``()`` path length L [m].
        duration: ``()`` total time T [s].
        cruise_speed: ``()`` V [m/s] (equals ``L/T`` without corners).
        corner_s: ``(K,)`` arc lengths of the corners [m].
        corner_t: ``(K,)`` times at which the path passes them [s].
        min_speed_ratio: ``()`` f, the corner speed as a fraction of V.
        half_width: ``()`` w, the half-width of each dip [s].
        residual: ``()`` max |s(t_c) − s_c|, |s(T) − L| after the solve [m].
        valid: ``()`` bool: solve converged, dips do not overlap (so the speed stays ≥ f·V > 0).
    """

    length: jax.Array
    duration: jax.Array
    cruise_speed: jax.Array
    corner_s: jax.Array
    corner_t: jax.Array
    min_speed_ratio: jax.Array
    half_width: jax.Array
    residual: jax.Array
    valid: jax.Array

    @property
    def nominal_speed(self) -> jax.Array:
        """``L / T`` [m/s], the constant-speed baseline."""
        return self.length / self.duration

    @property
    def corner_speed(self) -> jax.Array:
        """``f·V`` [m/s], the speed at each corner (when dips do not overlap)."""
        return self.min_speed_ratio * self.cruise_speed


def _unit_s(t, t_c, f, w):
    """``s(t)/V`` and its time derivatives for given corner times, s(0) = 0."""
    u = (t[..., None] - t_c) / w
    B, b, db, ddb = _dip(u)
    B0 = _dip(-t_c / w)[0]
    depth = 1.0 - f
    s = t - depth * w * jnp.sum(B - B0, axis=-1)
    sd = 1.0 - depth * jnp.sum(b, axis=-1)
    sdd = -depth / w * jnp.sum(db, axis=-1)
    sddd = -depth / (w * w) * jnp.sum(ddb, axis=-1)
    return s, sd, sdd, sddd


def corner_slowdown(
    length, duration, corner_s, min_speed_ratio, half_width, *, iterations: int = 30
) -> SpeedProfile:
    """A speed profile that slows to ``min_speed_ratio × V`` around each corner, in time ``T``.

    The speed ``ṡ = V·(1 − (1 − f)·Σ_c b((t − t_c)/w))`` uses the bump
    ``b(u) = ((1 + cos πu)/2)²`` for ``|u| < 1`` (zero outside): ``b(0) = 1`` so the speed at
    each corner is exactly ``f·V``; it is C³, so acceleration and jerk along the path are
    continuous. The cruise speed ``V`` and the corner times ``t_c`` solve
    ``s(T) = L`` and ``s(t_c) = s_c`` (Newton's method, warm-started from the closed form for
    non-overlapping dips; the gradient with respect to every input is the implicit one,
    from a final Newton step on the stopped solution). ``s(t)`` is then closed-form.

    Args:
        length: ``()`` path length L [m] (> 0).
        duration: ``()`` total time T [s] (> 0).
        corner_s: ``(K,)`` increasing corner arc lengths in ``[0, L]`` [m] (K may be 0).
        min_speed_ratio: ``()`` f in ``(0, 1]``: corner speed / cruise speed.
        half_width: ``()`` w > 0, half-width of each dip [s].
        iterations: static Newton iteration count.
    Returns:
        :class:`SpeedProfile`; evaluate with :func:`time_scaling_eval`. ``valid`` is False
        (a flag, not an error, so it can be used under ``jit``) when the dips overlap or the
        solve did not converge; lower ``half_width`` then.
    Raises:
        ValueError: for concrete inputs out of range.
    """
    length, duration, corner_s = jnp.asarray(length), jnp.asarray(duration), jnp.asarray(corner_s)
    f, w = jnp.asarray(min_speed_ratio), jnp.asarray(half_width)
    dtype = _float_dtype(length, duration, corner_s, f, w)
    L = _as_float(length, "length", dtype)
    T = _as_float(duration, "duration", dtype)
    s_c = _as_float(corner_s, "corner_s", dtype)
    f = _as_float(f, "min_speed_ratio", dtype)
    w = _as_float(w, "half_width", dtype)
    for name, x in (("length", L), ("duration", T), ("min_speed_ratio", f), ("half_width", w)):
        if x.ndim:
            raise ValueError(f"{name} must be a scalar, got shape {x.shape}")
    if s_c.ndim != 1:
        raise ValueError(f"corner_s must have shape (K,), got {tuple(s_c.shape)}")
    if _concrete(L, T, s_c, f, w):
        Lf, Tf, ff, wf = float(L), float(T), float(f), float(w)
        if Lf <= 0 or Tf <= 0:
            raise ValueError(f"length and duration must be > 0, got {Lf} and {Tf}")
        if not 0.0 < ff <= 1.0:
            raise ValueError(f"min_speed_ratio must be in (0, 1], got {ff}")
        if wf <= 0:
            raise ValueError(f"half_width must be > 0 [s], got {wf}")
        sc = np.asarray(s_c)
        if sc.size and (np.any(np.diff(sc) <= 0) or sc.min() < 0 or sc.max() > Lf):
            raise ValueError(f"corner_s must be increasing within [0, {Lf}], got {sc.tolist()}")
    return _solve_profile(L, T, s_c, f, w, iterations)


@jax.jit(static_argnames=("iterations",))
def _solve_profile(L, T, s_c, f, w, iterations):
    """Newton solve of ``s(T) = L``, ``s(t_c) = s_c`` for ``(V, t_c)``; jitted once per shape."""
    dtype = L.dtype
    K = s_c.shape[0]
    depth = 1.0 - f

    def residual(x, L, T, s_c, f, w):
        V, t_c = x[0], x[1:]
        sT = _unit_s(T[None], t_c, f, w)[0][0]
        sc_now = _unit_s(t_c, t_c, f, w)[0]
        return jnp.concatenate([(V * sT - L)[None], V * sc_now - s_c])

    # closed form for non-overlapping dips entirely inside [0, T]
    V0 = L / (T - depth * w * _DIP_AREA * K)
    k = jnp.arange(K, dtype=dtype)
    t0 = s_c / V0 + depth * w * _DIP_AREA * (k + 0.5)
    x0 = jnp.concatenate([V0[None], t0])
    args = (L, T, s_c, f, w)
    jac = jax.jacfwd(residual)

    def newton(x, args):
        return x - jnp.linalg.solve(jac(x, *args), residual(x, *args))

    x0 = jax.lax.stop_gradient(x0)
    x_stop = jax.lax.fori_loop(0, iterations, lambda i, x: newton(x, args), x0)
    x_stop = jax.lax.stop_gradient(x_stop)
    x = newton(x_stop, args)  # value unchanged at convergence; carries the implicit gradient
    res = jnp.max(jnp.abs(residual(x_stop, *args)))
    V, t_c = x[0], x[1:]
    tol = 1e3 * jnp.finfo(dtype).eps * jnp.maximum(L, 1.0)
    ok = (res <= tol) & jnp.isfinite(V) & (V > 0)
    if K > 1:
        ok = ok & jnp.all(jnp.diff(t_c) >= 2.0 * w * (1.0 - 1e-9))
    return SpeedProfile(
        length=L,
        duration=T,
        cruise_speed=V,
        corner_s=s_c,
        corner_t=t_c,
        min_speed_ratio=f,
        half_width=w,
        residual=res,
        valid=ok,
    )


def constant_speed(length, duration) -> SpeedProfile:
    """The baseline: ``s(t) = L·t/T``, constant speed ``L/T`` [m/s] (no corners)."""
    length, duration = jnp.asarray(length), jnp.asarray(duration)
    dtype = _float_dtype(length, duration)
    return corner_slowdown(
        length, duration, jnp.zeros((0,), dtype), jnp.asarray(1.0, dtype), jnp.asarray(1.0, dtype)
    )


def time_scaling_eval(profile: SpeedProfile, t) -> tuple[jax.Array, ...]:
    """Arc length and its derivatives at times ``t``.

    Args:
        profile: from :func:`corner_slowdown` or :func:`constant_speed`.
        t: times [s], any shape ``S`` (meant for ``[0, T]``; the formula extends smoothly).
    Returns:
        ``(s, ṡ, s̈, s⃛)``, each ``S`` [m, m/s, m/s², m/s³].
    """
    t = _as_float(t, "t", profile.cruise_speed.dtype)
    return _scaling_eval(profile, t)


@jax.jit
def _scaling_eval(profile: SpeedProfile, t):
    V = profile.cruise_speed
    s, sd, sdd, sddd = _unit_s(t, profile.corner_t, profile.min_speed_ratio, profile.half_width)
    return V * s, V * sd, V * sdd, V * sddd


# ---------------------------------------------------------------------------------------
# joint-space helpers and limit checks
# ---------------------------------------------------------------------------------------


def unwrap_joints(q, axis: int = -2, reference=None) -> jax.Array:
    """Remove 2π jumps between consecutive samples of joint angles.

    Args:
        q: ``(..., N, 6)`` (or any array; ``axis`` is the sample axis) [rad].
        axis: static sample axis (default ``-2``).
        reference: optional ``(6,)`` (broadcastable to one sample) angles [rad]; the whole
            unwrapped trajectory is then shifted by a multiple of 2π per joint so that its
            first sample lies within π of ``reference`` (e.g. the middle of the joint range).
    Returns:
        Array of ``q``'s shape with ``|q[k+1] − q[k]| ≤ π`` along ``axis``; every sample
        equals the input modulo 2π.
    """
    q = _as_float(q, "q")
    out = jnp.unwrap(q, axis=axis, period=2 * jnp.pi)
    if reference is not None:
        ref = _as_float(reference, "reference", q.dtype)
        first = jnp.take(out, jnp.array([0]), axis=axis)
        shift = 2 * jnp.pi * jnp.round((ref - first) / (2 * jnp.pi))
        out = out + shift
    return out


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


def limit_margins(
    robot: Robot,
    q,
    qd,
    qdd=None,
    tau=None,
    *,
    T_world_base=None,
    gravity=GRAVITY,
    axis=None,
) -> dict:
    """Per-joint margins to the robot's position, velocity and torque limits, with pass flags.

    Args:
        robot: the arm (``q_min``, ``q_max``, ``qd_max``, ``tau_max``).
        q: ``(..., 6)`` joint angles [rad] (e.g. ``(N, 6)`` samples of a trajectory).
        qd: ``(..., 6)`` joint velocities [rad/s].
        qdd: optional ``(..., 6)`` accelerations [rad/s²]; with it (and no ``tau``) the torques
            are computed by :func:`jaxkin.dynamics.inverse_dynamics` (``T_world_base``,
            ``gravity`` as there).
        tau: optional ``(..., 6)`` joint torques [N·m].
        axis: leading axes to reduce over (static int or tuple); default all leading axes,
            giving ``(6,)`` margins. E.g. ``axis=-2`` on ``(C, N, 6)`` gives ``(C, 6)``.
    Returns:
        ``{"position": {...}, "velocity": {...}, "torque": {...} (when known), "ok": bool}``;
        each entry holds ``margin`` (per joint: limit minus the worst value over the reduced
        axes; negative = violated) [rad, rad/s, N·m], ``ratio`` (worst |value| / limit; for
        position the worst distance from the range centre / half the range, so 1 = at the
        limit), ``peak`` (worst |value|; for position the worst angle nearest a limit) and
        ``ok`` (all margins ≥ 0).
    """
    validate_robot(robot)
    q = check_q(q)
    dtype = q.dtype
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    qd = check_q(qd, "qd").astype(dtype)
    if axis is None:
        axes = tuple(range(q.ndim - 1))
    else:
        axes = tuple(a % q.ndim for a in ((axis,) if isinstance(axis, int) else axis))
        if any(a == q.ndim - 1 for a in axes):
            raise ValueError("axis must not include the joint axis (-1)")

    def worst(x):
        return jnp.max(x, axis=axes) if axes else x

    centre = 0.5 * (robot.q_max + robot.q_min)
    half = 0.5 * (robot.q_max - robot.q_min)
    pos_margin = -worst(jnp.abs(q - centre) - half)
    excursion = worst(jnp.abs(q - centre))  # largest distance from the range centre [rad]
    out = {"position": {"margin": pos_margin, "ratio": excursion / half, "peak": excursion}}
    vel = worst(jnp.abs(qd))
    out["velocity"] = {"margin": robot.qd_max - vel, "ratio": vel / robot.qd_max, "peak": vel}
    if tau is None and qdd is not None:
        tau = inverse_dynamics(robot, q, qd, qdd, T_world_base, gravity)
    if tau is not None:
        tau = check_q(tau, "tau").astype(dtype)
        peak = worst(jnp.abs(tau))
        out["torque"] = {
            "margin": robot.tau_max - peak,
            "ratio": peak / robot.tau_max,
            "peak": peak,
        }
    ok = None
    for entry in out.values():
        entry["ok"] = jnp.all(entry["margin"] >= 0, axis=-1)
        ok = entry["ok"] if ok is None else ok & entry["ok"]
    out["ok"] = ok
    return out


__all__ = [
    "PPoly",
    "SpeedProfile",
    "constant_speed",
    "corner_slowdown",
    "cubic_spline",
    "finite_difference",
    "finite_differences",
    "hermite_quintic",
    "limit_margins",
    "ppoly_concat",
    "ppoly_derivative",
    "ppoly_derivatives",
    "ppoly_eval",
    "time_scaling_eval",
    "unwrap_joints",
]
