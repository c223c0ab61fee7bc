"""Splines against SciPy and their own conditions; quintic ends; the polyline time law."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads
from scipy.interpolate import CubicSpline

from jaxkin import angles
from jaxkin.trajectory import (
    PPoly,
    cubic_spline,
    finite_difference,
    finite_differences,
    hermite_quintic,
    natural_spline_derivatives,
    polyline_progress,
    ppoly_concat,
    ppoly_derivative,
    ppoly_derivatives,
    ppoly_eval,
)


def _knots(n=9, d=6, seed=0):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.1, 0.6, n)) - 0.3
    y = rng.normal(size=(n, d))
    return t, y


def _piece_limits(pp, i, nu):
    """Left limit (end of piece i-1) and right value (start of piece i) of the nu-th derivative."""
    left = PPoly(pp.breaks[i - 1 : i + 1], pp.coef[i - 1 : i])
    right = PPoly(pp.breaks[i : i + 2], pp.coef[i : i + 1])
    return ppoly_eval(left, pp.breaks[i], nu), ppoly_eval(right, pp.breaks[i], nu)


# ---------------------------------------------------------------------------------------
# cubic splines
# ---------------------------------------------------------------------------------------

_V0 = np.linspace(-0.5, 0.7, 6)
_V1 = np.linspace(0.4, -0.2, 6)
_SCIPY_BC = {
    "clamped": ((1, _V0), (1, _V1)),
    "natural": "natural",
    "not-a-knot": "not-a-knot",
    "periodic": "periodic",
}


@pytest.mark.parametrize("bc", list(_SCIPY_BC))
def test_cubic_spline_matches_scipy(bc):
    t, y = _knots()
    if bc == "periodic":
        y[-1] = y[0]
    kw = dict(v_start=_V0, v_end=_V1) if bc == "clamped" else {}
    pp = cubic_spline(t, y, bc, **kw)
    ref = CubicSpline(t, y, bc_type=_SCIPY_BC[bc])
    x = np.linspace(t[0], t[-1], 97)
    if bc == "periodic":  # SciPy wraps t_end round to t_start, where the jerk differs
        x = x[:-1]
    for nu in range(4):
        err = float(np.abs(np.asarray(ppoly_eval(pp, x, nu)) - ref(x, nu)).max())
        scale = float(np.abs(ref(x, nu)).max())
        assert err < 1e-12 * max(1.0, scale), f"{bc}, derivative {nu}: error {err:.2e}"


@pytest.mark.parametrize("bc", list(_SCIPY_BC))
def test_cubic_spline_own_conditions(bc):
    """Interpolation, C² continuity at interior knots and each boundary condition itself."""
    t, y = _knots(seed=1)
    if bc == "periodic":
        y[-1] = y[0]
    kw = dict(v_start=_V0, v_end=_V1) if bc == "clamped" else {}
    pp = cubic_spline(t, y, bc, **kw)
    assert pp.coef.shape == (len(t) - 1, 4, 6) and pp.degree == 3
    assert np.abs(np.asarray(ppoly_eval(pp, t)) - y).max() < 1e-13
    for i in range(1, len(t) - 1):
        for nu in range(3):
            a, b = _piece_limits(pp, i, nu)
            assert float(jnp.max(jnp.abs(a - b))) < 1e-10, f"C{nu} jump at knot {i}"
    v0, v1 = ppoly_eval(pp, t[0], 1), ppoly_eval(pp, t[-1], 1)
    a0, a1 = ppoly_eval(pp, t[0], 2), ppoly_eval(pp, t[-1], 2)
    if bc == "clamped":
        assert float(jnp.max(jnp.abs(v0 - _V0))) < 1e-13
        assert float(jnp.max(jnp.abs(v1 - _V1))) < 1e-12
    elif bc == "natural":
        assert float(jnp.max(jnp.abs(a0))) < 1e-12 and float(jnp.max(jnp.abs(a1))) < 1e-11
    elif bc == "not-a-knot":
        for i in (1, len(t) - 2):
            a, b = _piece_limits(pp, i, 3)
            assert float(jnp.max(jnp.abs(a - b))) < 1e-9, f"jerk jump at knot {i}"
    else:
        assert float(jnp.max(jnp.abs(v0 - v1))) < 1e-11
        assert float(jnp.max(jnp.abs(a0 - a1))) < 1e-10


def test_clamped_default_is_rest_and_scalar_trail():
    t = np.array([0.0, 0.5, 1.2, 2.0])
    y = np.array([0.0, 1.0, -0.5, 0.3])
    pp = cubic_spline(t, y)
    assert pp.trail_shape == ()
    assert abs(float(ppoly_eval(pp, 0.0, 1))) < 1e-15 and abs(float(ppoly_eval(pp, 2.0, 1))) < 1e-14
    # two knots with rest ends: the cubic smoothstep 3τ² − 2τ³
    pp2 = cubic_spline(jnp.array([1.0, 3.0]), jnp.array([[0.0], [2.0]]))
    tau = 0.3
    assert abs(float(ppoly_eval(pp2, 1.0 + 2.0 * tau)[0]) - 2.0 * (3 * tau**2 - 2 * tau**3)) < 1e-14


def test_derivatives_match_jacfwd_and_finite_differences():
    t, y = _knots(seed=2)
    pp = cubic_spline(t, y, "not-a-knot")
    x = jnp.linspace(t[0] + 1e-3, t[-1] - 1e-3, 13)
    pos = jax.vmap(lambda s: ppoly_eval(pp, s))
    vel = jax.vmap(jax.jacfwd(lambda s: ppoly_eval(pp, s)))
    acc = jax.vmap(jax.jacfwd(jax.jacfwd(lambda s: ppoly_eval(pp, s))))
    derivs = ppoly_derivatives(pp, x, order=3)
    assert float(jnp.max(jnp.abs(vel(x) - derivs[1]))) < 1e-12
    assert float(jnp.max(jnp.abs(acc(x) - derivs[2]))) < 1e-10
    h = 1e-6
    fd_v = (pos(x + h) - pos(x - h)) / (2 * h)
    fd_j = (ppoly_eval(pp, x + h, 2) - ppoly_eval(pp, x - h, 2)) / (2 * h)
    assert float(jnp.max(jnp.abs(fd_v - derivs[1]))) < 1e-6
    # away from knots (where jerk jumps), the jerk is the derivative of acceleration
    mask = np.min(np.abs(np.asarray(x)[:, None] - t[None, :]), axis=1) > 1e-3
    assert float(jnp.max(jnp.abs(fd_j - derivs[3])[mask])) < 1e-5
    # the derivative PPoly agrees with evaluating derivatives
    d2 = ppoly_derivative(pp, 2)
    assert d2.degree == 1
    assert float(jnp.max(jnp.abs(ppoly_eval(d2, x) - derivs[2]))) < 1e-12
    assert float(jnp.max(jnp.abs(ppoly_eval(pp, x, 4)))) == 0.0


def test_spline_jit_vmap_and_gradients():
    t, y = _knots(n=6, d=2, seed=3)
    x = jnp.linspace(t[0], t[-1], 11)

    def f(y):
        return ppoly_eval(cubic_spline(t, y, "natural"), x, 1)

    assert float(jnp.max(jnp.abs(jax.jit(f)(y) - f(y)))) < 1e-13
    batch = np.stack([y, 2 * y, -y])
    vm = jax.vmap(f)(batch)
    assert float(jnp.max(jnp.abs(vm[1] - 2 * f(y)))) < 1e-12  # a spline is linear in y
    check_grads(f, (jnp.asarray(y),), order=1, modes=("fwd", "rev"))
    # and differentiable with respect to the knot times
    check_grads(
        lambda tt: ppoly_eval(cubic_spline(tt, y, "clamped"), 0.5 * (t[2] + t[3])),
        (jnp.asarray(t),),
        order=1,
        modes=("rev",),
    )


def test_spline_float32():
    t, y = _knots(seed=4)
    pp32 = cubic_spline(t.astype(np.float32), y.astype(np.float32), "natural")
    pp64 = cubic_spline(t, y, "natural")
    x = np.linspace(t[0], t[-1], 50)
    v32 = ppoly_eval(pp32, x.astype(np.float32), 1)
    assert pp32.coef.dtype == jnp.float32 and v32.dtype == jnp.float32
    err = float(jnp.max(jnp.abs(v32 - ppoly_eval(pp64, x, 1))))
    assert err < 1e-4, f"float32 spline velocity error {err:.2e}"


def test_natural_spline_derivatives_are_the_natural_cubic_spline_at_its_knots():
    rng = np.random.default_rng(2)
    y = np.cumsum(rng.normal(size=(2, 31, 6)) * 0.05, axis=1)
    dt = 0.01
    yd, ydd = natural_spline_derivatives(jnp.asarray(y), dt)
    assert yd.shape == ydd.shape == (2, 31, 6)
    t = np.arange(31) * dt
    for k in range(2):
        # the same spline as cubic_spline(..., "natural") and as SciPy's
        pp = cubic_spline(t, y[k], "natural")
        ref = CubicSpline(t, y[k], bc_type="natural", axis=0)
        for nu, got in ((1, yd[k]), (2, ydd[k])):
            scale = float(np.abs(ref(t, nu)).max())
            assert np.abs(np.asarray(got) - ref(t, nu)).max() < 1e-11 * scale, nu
            assert float(jnp.max(jnp.abs(got - ppoly_eval(pp, t, nu)))) < 1e-11 * scale, nu
    # linear in y: exact gradients forward and reverse; float32 stays float32
    check_grads(lambda x: natural_spline_derivatives(x, dt)[1], (jnp.asarray(y[0, :8]),), 1)
    yd32, ydd32 = natural_spline_derivatives(jnp.asarray(y, jnp.float32), dt)
    assert yd32.dtype == ydd32.dtype == jnp.float32
    assert np.abs(np.asarray(yd32, np.float64) - np.asarray(yd)).max() < 1e-4
    with pytest.raises(ValueError, match="N ≥ 3"):
        natural_spline_derivatives(jnp.zeros((2, 6)), dt)
    with pytest.raises(ValueError, match="dt must be > 0"):
        natural_spline_derivatives(jnp.zeros((5, 6)), 0.0)


# ---------------------------------------------------------------------------------------
# quintic segments and concatenation
# ---------------------------------------------------------------------------------------


def test_hermite_quintic_boundary_conditions_exact():
    rng = np.random.default_rng(5)
    ends = rng.normal(size=(6, 6))
    t0, t1 = 0.4, 1.7
    pp = hermite_quintic(t0, t1, *ends)
    assert pp.coef.shape == (1, 6, 6)
    for nu, (start, end) in enumerate([(ends[0], ends[3]), (ends[1], ends[4]), (ends[2], ends[5])]):
        assert float(jnp.max(jnp.abs(ppoly_eval(pp, t0, nu) - start))) < 1e-13
        assert float(jnp.max(jnp.abs(ppoly_eval(pp, t1, nu) - end))) < 1e-12


def test_hermite_quintic_rest_to_rest_is_minimum_jerk():
    pp = hermite_quintic(1.0, 3.0, 0.5, 0.0, 0.0, 2.5, 0.0, 0.0)
    tau = np.linspace(0, 1, 11)
    expected = 0.5 + 2.0 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    assert np.abs(np.asarray(ppoly_eval(pp, 1.0 + 2.0 * tau)) - expected).max() < 1e-14
    # the speed peak of a minimum-jerk move is 15/8 of the mean speed
    assert abs(float(ppoly_eval(pp, 2.0, 1)) - 15 / 8 * 2.0 / 2.0) < 1e-14


def test_lead_in_spline_lead_out_concatenation_is_c2():
    """The painting pattern: rest → quintic → clamped spline → quintic → rest."""
    t, y = _knots(seed=6)
    v_in, v_out = np.full(6, 0.3), np.full(6, -0.4)
    spline = cubic_spline(t, y, "clamped", v_start=v_in, v_end=v_out)
    a_in, a_out = ppoly_eval(spline, t[0], 2), ppoly_eval(spline, t[-1], 2)
    lead_in = hermite_quintic(t[0] - 1.0, t[0], y[0] - 0.2, 0.0, 0.0, y[0], v_in, a_in)
    lead_out = hermite_quintic(t[-1], t[-1] + 0.8, y[-1], v_out, a_out, y[-1] + 0.1, 0.0, 0.0)
    full = ppoly_concat(lead_in, spline, lead_out)
    assert full.degree == 5 and full.breaks.shape == (len(t) + 2,)
    for i in (1, len(t)):  # the two joins
        for nu in range(3):
            a, b = _piece_limits(full, i, nu)
            assert float(jnp.max(jnp.abs(a - b))) < 1e-11, f"C{nu} jump at join {i}"
    x = np.linspace(t[0], t[-1], 40)
    assert float(jnp.max(jnp.abs(ppoly_eval(full, x) - ppoly_eval(spline, x)))) < 1e-13
    assert float(jnp.max(jnp.abs(ppoly_eval(full, full.t_start, 1)))) == 0.0
    assert float(jnp.max(jnp.abs(ppoly_eval(full, full.t_end, 1)))) < 1e-13
    with pytest.raises(ValueError, match="pieces must join"):
        ppoly_concat(spline, lead_in)


# ---------------------------------------------------------------------------------------
# the polyline time law
# ---------------------------------------------------------------------------------------

_progress = jax.jit(polyline_progress, static_argnums=(1, 2))


@pytest.mark.parametrize("n_edges, duration, L, blend", [(3, 3.0, 0.4, 0.09), (4, 2.0, 0.5, 0.25)])
def test_polyline_progress_rests_at_vertices_and_covers_each_edge(n_edges, duration, L, blend):
    Te = duration / n_edges
    t = np.linspace(0.0, duration, 40 * n_edges + 1)  # hits every vertex time k·Te
    edge, s, speed = (np.asarray(x) for x in _progress(t, duration, n_edges, L, blend))
    vertex = np.isclose(np.mod(t + 1e-9, Te), 0.0, atol=1e-6)
    assert edge.dtype == np.int32 and edge.min() == 0 and edge.max() == n_edges - 1
    assert np.abs(speed[vertex]).max() < 1e-12  # at rest at every vertex
    vc = L / (Te - blend)
    assert abs(speed.max() - vc) < 1e-12 * vc and speed.min() >= 0.0
    # each edge is covered exactly: the arc length at the last sample and the integral of speed
    assert abs(s[-1] - L) < 1e-12 and abs(s[0]) < 1e-15
    tf = np.linspace(0.0, Te, 20001)
    _, _, sp = _progress(tf, duration, n_edges, L, blend)
    assert abs(np.trapezoid(np.asarray(sp), tf) - L) < 1e-8
    # speed is ds/dt (autodiff), and its own derivative (the acceleration) is continuous and
    # vanishes at the vertices: the quintic smoothstep S(u) = 10u³ − 15u⁴ + 6u⁵
    tt = jnp.asarray([1e-4 * blend, 0.3 * blend, 0.5 * Te, Te - 0.6 * blend, Te + 0.2 * blend])
    ds = jax.vmap(jax.grad(lambda x: _progress(x, duration, n_edges, L, blend)[1]))(tt)
    dv = jax.vmap(jax.grad(lambda x: _progress(x, duration, n_edges, L, blend)[2]))(tt)
    _, _, sp = _progress(tt, duration, n_edges, L, blend)
    assert np.abs(np.asarray(ds - sp)).max() < 1e-12
    u = np.array([1e-4, 0.3, 1.0, 0.6, 0.2])
    slope = 30 * u**2 * (1 - u) ** 2 * vc / blend * np.array([1, 1, 0, -1, 1])
    assert np.abs(np.asarray(dv) - slope).max() < 1e-9 * vc / blend


def test_polyline_progress_constant_law_and_dtypes():
    t = np.linspace(0.0, 3.0, 31)
    edge, s, speed = (np.asarray(x) for x in _progress(t, 3.0, 3, 0.4, None))
    assert np.abs(speed - 0.4).max() < 1e-15
    expected = np.where(t < 3.0, np.mod(t, 1.0), 1.0) * 0.4
    assert np.abs(s - expected).max() < 1e-12
    assert edge.tolist() == [min(int(x + 1e-9), 2) for x in t]
    # times outside the window are clipped; float32 in, float32 out
    _, s_out, _ = _progress(np.array([-1.0, 4.0]), 3.0, 3, 0.4, 0.09)
    assert np.allclose(np.asarray(s_out), [0.0, 0.4], atol=1e-12)
    _, s32, v32 = polyline_progress(t.astype(np.float32), 3.0, 3, np.float32(0.4), np.float32(0.09))
    assert s32.dtype == jnp.float32 and v32.dtype == jnp.float32
    _, s64, _ = _progress(t, 3.0, 3, 0.4, 0.09)
    assert np.abs(np.asarray(s32, np.float64) - np.asarray(s64)).max() < 1e-6


def test_polyline_progress_bad_inputs():
    with pytest.raises(ValueError, match="blend must be in"):
        polyline_progress(0.5, 3.0, 3, 0.4, 0.6)
    with pytest.raises(ValueError, match="blend must be in"):
        polyline_progress(0.5, 3.0, 3, 0.4, 0.0)
    with pytest.raises(ValueError, match="n_edges must be"):
        polyline_progress(0.5, 3.0, 0, 0.4)
    with pytest.raises(ValueError, match="duration must be > 0"):
        polyline_progress(0.5, 0.0, 3, 0.4)
    with pytest.raises(ValueError, match="t must be finite"):
        polyline_progress(np.array([0.1, np.nan]), 3.0, 3, 0.4)


# ---------------------------------------------------------------------------------------
# joint helpers
# ---------------------------------------------------------------------------------------


def test_unwrap_removes_two_pi_jumps():
    t = np.linspace(0, 1, 50)
    q = np.stack([np.sin(2 * np.pi * t + k) * 2.5 + 4.0 * t for k in range(6)], -1)
    wrapped = (q + np.pi) % (2 * np.pi) - np.pi
    un = np.asarray(angles.unwrap(wrapped, reference=q[0]))
    assert np.abs(un - q).max() < 1e-12
    assert np.abs(np.diff(un, axis=0)).max() <= np.pi
    # batched over leading dims; without a reference, the first sample is kept
    batch = np.stack([wrapped, wrapped + 2 * np.pi])
    out = np.asarray(angles.unwrap(batch))
    assert out.shape == (2, 50, 6) and np.abs(out[:, 0] - batch[:, 0]).max() == 0.0
    assert np.abs(np.diff(out, axis=-2)).max() <= np.pi


def test_finite_difference_exact_for_quadratics_and_second_order():
    dt = 0.01
    t = np.arange(0, 1 + dt / 2, dt)
    y = np.stack([3 * t**2 - t + 2, -(t**2)], -1)
    d1 = finite_difference(y, dt)
    assert np.abs(np.asarray(d1) - np.stack([6 * t - 1, -2 * t], -1)).max() < 1e-10
    errs = []
    for h in (0.02, 0.01):
        tt = np.arange(0, 1 + h / 2, h)
        errs.append(np.abs(np.asarray(finite_difference(np.sin(tt), h)) - np.cos(tt)).max())
    assert 3.0 < errs[0] / errs[1] < 5.0  # second order: halving h quarters the error
    v, a, j = finite_differences(np.sin(t)[:, None], dt, order=3)
    assert np.abs(np.asarray(a)[5:-5, 0] + np.sin(t[5:-5])).max() < 1e-3
    assert finite_difference(np.zeros((3, 4, 6)), dt, axis=1).shape == (3, 4, 6)
    with pytest.raises(ValueError, match="dt must be > 0"):
        finite_difference(y, 0.0)
    with pytest.raises(ValueError, match="≥ 3 samples"):
        finite_difference(y[:2], dt)


# ---------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------


def test_spline_bad_inputs():
    t, y = _knots()
    with pytest.raises(ValueError, match="bc must be one of"):
        cubic_spline(t, y, "quadratic")
    with pytest.raises(ValueError, match="strictly increasing"):
        cubic_spline(t[::-1], y)
    with pytest.raises(ValueError, match="y must have shape"):
        cubic_spline(t, y[:-1])
    with pytest.raises(ValueError, match="N ≥ 4"):
        cubic_spline(t[:3], y[:3], "not-a-knot")
    with pytest.raises(ValueError, match="y\\[0\\] == y\\[-1\\]"):
        cubic_spline(t, y, "periodic")
    with pytest.raises(ValueError, match="only to bc='clamped'"):
        cubic_spline(t, y, "natural", v_start=1.0)
    with pytest.raises(ValueError, match="y must be finite"):
        cubic_spline(t, np.where(y > 1.5, np.nan, y))
    with pytest.raises(ValueError, match="v_start / v_end must broadcast"):
        cubic_spline(t, y, v_start=np.zeros(4))
    with pytest.raises(ValueError, match="t1 > t0"):
        hermite_quintic(1.0, 1.0, 0, 0, 0, 1, 0, 0)
    with pytest.raises(ValueError, match="nu must be"):
        ppoly_eval(cubic_spline(t, y), 0.5, -1)
