"""Film thickness: the spray footprint against closed forms, mass conservation, scaling laws,
dtypes, gradients, the wiring to a sampled motion, the metrics, bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxkin.painting import default_scene, film, task

MODEL = film.SprayModel()
SIG, H_REF = MODEL.sigma_ref, MODEL.standoff_ref


def stroke(v, n=401, half_length=0.12, standoff=H_REF, dtype=jnp.float64):
    """A straight stroke along door-local x through x = 0 at speed ``v``: t, p, axis."""
    duration = 2 * half_length / v
    t = jnp.linspace(0.0, 1.0, n, dtype=dtype) * duration
    x = -half_length + v * t
    p = jnp.stack([x, jnp.full_like(x, -standoff), jnp.zeros_like(x)], axis=-1)
    axis = jnp.broadcast_to(jnp.asarray([0.0, 1.0, 0.0], dtype), p.shape)
    return t, p, axis


#: a line of door points across the stroke at x = 0, z in ±4σ
ACROSS = np.stack([np.zeros(41), np.linspace(-4 * SIG, 4 * SIG, 41)], axis=-1)


@jax.jit
def _stroke_film(v, spray_scale):
    t, p, a = stroke(v, dtype=v.dtype)
    return film.film_thickness(
        MODEL, t, p, a, spray_scale * jnp.ones_like(t), ACROSS.astype(v.dtype)
    )


@pytest.mark.parametrize("dtype, tol", [(jnp.float64, 1e-10), (jnp.float32, 1e-5)])
def test_straight_stroke_matches_closed_form(dtype, tol):
    v = jnp.asarray(0.4, dtype)
    h = np.asarray(_stroke_film(v, jnp.asarray(1.0, dtype)))
    assert h.dtype == dtype
    z = ACROSS[:, 1]
    exact = MODEL.deposit_flow / (np.sqrt(2 * np.pi) * SIG * 0.4) * np.exp(-(z**2) / (2 * SIG**2))
    assert float(MODEL.peak_stripe(0.4)) == pytest.approx(exact.max(), rel=1e-12)
    err = np.max(np.abs(h - exact)) / exact.max()
    assert err < tol, f"closed-form error {err:.2e} of the peak"
    # a realistic coat: one pass at 0.4 m/s lays 20–40 µm
    assert 20e-6 < exact.max() < 40e-6


def test_doubling_speed_halves_and_spray_off_is_zero():
    one = np.asarray(_stroke_film(jnp.asarray(0.4), jnp.asarray(1.0)))
    two = np.asarray(_stroke_film(jnp.asarray(0.8), jnp.asarray(1.0)))
    np.testing.assert_allclose(two, one / 2, rtol=1e-6, atol=1e-12)
    off = np.asarray(_stroke_film(jnp.asarray(0.4), jnp.asarray(0.0)))
    assert np.all(off == 0.0)


@jax.jit
def _stationary(p, axis, grid):
    t = jnp.linspace(0.0, 0.1, 3)
    on = jnp.ones(3, bool)
    h = film.film_thickness(MODEL, t, jnp.tile(p, (3, 1)), jnp.tile(axis, (3, 1)), on, grid)
    return h, film.deposition_rate(MODEL, p, axis, grid[100, 100])


@pytest.mark.parametrize("tilt_deg, standoff", [(0.0, 0.10), (20.0, 0.15)])
def test_mass_conservation_stationary_tilted(tilt_deg, standoff):
    """∫ h dA = Q·TE·t_on for a footprint fully on the grid, tilted or not, at any stand-off."""
    a = np.deg2rad(tilt_deg)
    axis = np.array([np.sin(a), np.cos(a), 0.0])
    p = np.array([0.0, -standoff, 0.0])
    hit = standoff * np.tan(a)  # where the axis meets the door
    cell = 0.0015
    xs = hit + cell * np.arange(-100, 101)
    zs = cell * np.arange(-100, 101)
    grid = np.stack(np.meshgrid(xs, zs), axis=-1)
    h, rate = _stationary(p, axis, grid)
    volume = float(jnp.sum(h)) * cell**2
    assert volume == pytest.approx(MODEL.deposit_flow * 0.1, rel=1e-4)
    # on the axis: ḣ = Q·TE/(2π σ_ref²) · cos β · h_ref² / R² (incidence and inverse square)
    R = standoff / np.cos(a)
    expected = MODEL.deposit_flow / (2 * np.pi * SIG**2) * np.cos(a) * H_REF**2 / R**2
    assert float(rate) == pytest.approx(expected, rel=1e-10)


def test_footprint_grows_with_standoff():
    """Perpendicular at stand-off s: a Gaussian of σ·s/h_ref carrying Q·TE."""
    s = 0.16
    r = np.array([0.0, 0.01, 0.03])
    grid = np.stack([r, np.zeros(3)], axis=-1)
    rate = np.asarray(film.deposition_rate(MODEL, np.array([0.0, -s, 0.0]), [0, 1, 0], grid))
    sig = SIG * s / H_REF
    expected = MODEL.deposit_flow / (2 * np.pi * sig**2) * np.exp(-(r**2) / (2 * sig**2))
    np.testing.assert_allclose(rate, expected, rtol=1e-10)
    # a batch of models under vmap: each its own footprint
    models = jax.tree.map(lambda x: jnp.asarray([x, 2 * x]), MODEL)
    both = jax.vmap(lambda m: film.deposition_rate(m, np.array([0.0, -s, 0.0]), [0, 1, 0], grid))
    wide = film.SprayModel(2 * MODEL.solids_flow, 1.0, 2 * SIG, 2 * H_REF)
    np.testing.assert_allclose(
        both(models)[1], film.deposition_rate(wide, [0, -s, 0], [0, 1, 0], grid)
    )
    # a nozzle facing away deposits nothing
    back = film.deposition_rate(MODEL, np.array([0.0, -s, 0.0]), [0, -1, 0], grid)
    assert np.all(np.asarray(back) == 0.0)


def test_blocks_and_jit_agree():
    """Padded time blocks of any length give the same film; jit agrees with eager."""
    t, p, a = stroke(jnp.asarray(0.4), n=50)
    spray = (t > 0.1) & (t < 0.5)
    grid = ACROSS[::8]

    def both(t, p):
        return [film.film_thickness(MODEL, t, p, a, spray, grid, block=b) for b in (128, 7)]

    ref, small = jax.jit(both)(t, p)
    eager = film.film_thickness(MODEL, t, p, a, spray, grid, block=50)
    np.testing.assert_allclose(small, ref, rtol=1e-12)
    np.testing.assert_allclose(eager, ref, rtol=1e-12)
    assert float(jnp.max(ref)) > 0


def test_gradients_speed_and_corner_blend():
    """Forward and reverse derivatives of the film w.r.t. the stroke speed and the corner blend
    against finite differences (one function of both, so one set of compilations)."""
    grid = ACROSS[::10]
    scene = default_scene()
    V = np.asarray(task.triangle_vertices(scene))
    near = V[1] + np.array([[-0.01, 0.005], [-0.03, 0.01], [0.0, -0.01], [0.02, 0.0], [0, 0]])

    @jax.jit
    def of_speed_and_blend(v, b):
        t, p, a = stroke(v, n=40)
        straight = film.film_thickness(MODEL, t, p, a, jnp.ones_like(t), grid, block=64)
        t, p, a = film.ideal_motion(scene, 40, corner_blend=b)
        corner = film.film_thickness(MODEL, t, p, a, jnp.ones_like(t), near, block=64)
        return straight + corner

    args = (jnp.asarray(0.4), jnp.asarray(0.09))
    check_grads(of_speed_and_blend, args, order=1, modes=("fwd", "rev"), eps=1e-6)


def test_film_of_motion_is_the_door_frame_film():
    """A world-frame motion on the moving door lays the film of the door-frame motion."""
    scene = default_scene()
    grid = film.door_grid(scene, cell=0.02)
    t = jnp.linspace(0.0, scene.T, 151)
    m = dict(
        t=t,
        spray=jnp.ones(t.shape, bool),
        p_nozzle=task.nozzle_position(scene, t),
        z_nozzle=jnp.broadcast_to(jnp.asarray([0.0, 1.0, 0.0]), (151, 3)),
    )
    h, ref = jax.jit(
        lambda m: (
            film.film_of_motion(scene, m, grid=grid),
            film.film_of_ideal(scene, grid=grid, n=151),
        )
    )(m)
    assert h.shape == (grid.z.shape[0], grid.x.shape[0])
    np.testing.assert_allclose(h, ref, rtol=1e-9, atol=1e-15)
    assert float(jnp.max(h)) > 1e-6


def test_report_is_the_map_and_metrics_of_the_spray_window():
    """film_report (one compiled program, samples cut to the open valve) gives the map and
    the metrics of film_of_motion + film_metrics over the whole, uncut motion (zero weight
    outside the valve window)."""
    scene = default_scene()
    grid = film.door_grid(scene, cell=0.02)
    t = jnp.linspace(-0.5, scene.T + 0.5, 201)
    spray = (t >= 0.0) & (t <= scene.T)
    p = task.nozzle_position(scene, jnp.clip(t, 0.0, scene.T))
    axis = jnp.broadcast_to(jnp.asarray([0.0, 1.0, 0.0]), p.shape)
    m = dict(t=t, spray=spray, p_nozzle=p, z_nozzle=axis)
    rep = film.film_report(scene, {k: np.asarray(v) for k, v in m.items()}, grid=grid)
    h = jax.jit(lambda m: film.film_of_motion(scene, m, grid=grid))(m)  # traced: not cut
    met = film.film_metrics(scene, grid, h)
    np.testing.assert_allclose(rep["thickness_um"], 1e6 * np.asarray(h), rtol=1e-9, atol=1e-9)
    assert rep["mean_um"] == pytest.approx(1e6 * float(met["mean"]), rel=1e-9)
    assert rep["band_cv"] == pytest.approx(float(met["band_cv"]), rel=1e-9)
    np.testing.assert_allclose(rep["corner_buildup"], met["corner_buildup"], rtol=1e-9)
    assert rep["thickness_um"].shape == (grid.z.shape[0], grid.x.shape[0])
    assert 10.0 < rep["mean_um"] < 100.0


def test_metrics_of_a_uniform_and_a_corner_map():
    scene = default_scene()
    grid = film.door_grid(scene, cell=0.005)
    flat = jnp.full((grid.z.shape[0], grid.x.shape[0]), 30e-6)
    metrics = jax.jit(lambda h: film.film_metrics(scene, grid, h))
    met = metrics(flat)
    assert float(met["mean"]) == pytest.approx(30e-6, rel=1e-12)
    assert float(met["line_cv"]) < 1e-9 and float(met["band_cv"]) < 1e-9
    assert float(met["band_min_max"]) == pytest.approx(1.0)
    np.testing.assert_allclose(met["corner_buildup"], 1.0, rtol=1e-12)
    # a 2× bump at V2 shows as V2's build-up only
    V2 = np.asarray(task.triangle_vertices(scene))[1]
    bump = jnp.where(jnp.linalg.norm(grid.points - V2, axis=-1) < 0.01, 60e-6, 30e-6)
    met = metrics(bump)
    np.testing.assert_allclose(met["corner_buildup"], [1.0, 2.0, 1.0], rtol=1e-12)
    assert float(met["band_min_max"]) == pytest.approx(0.5)
    assert float(met["line_cv"]) > 0.01


def test_bad_input():
    with pytest.raises(ValueError, match="sigma_ref"):
        film.SprayModel(sigma_ref=-0.01)
    with pytest.raises(ValueError, match="transfer_efficiency"):
        film.SprayModel(transfer_efficiency=1.5)
    with pytest.raises(ValueError, match="solids_flow"):
        film.SprayModel(solids_flow=float("nan"))
    t, p, a = stroke(jnp.asarray(0.4), n=10)
    on = jnp.ones(10)
    with pytest.raises(ValueError, match="p_nozzle_local"):
        film.film_thickness(MODEL, t, p[:5], a, on, ACROSS)
    with pytest.raises(ValueError, match="grid_xz"):
        film.film_thickness(MODEL, t, p, a, on, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="increasing"):
        film.film_thickness(MODEL, t[::-1], p, a, on, ACROSS)
    with pytest.raises(ValueError, match="finite"):
        film.deposition_rate(MODEL, p.at[0, 0].set(jnp.nan), a, ACROSS)
    with pytest.raises(ValueError, match="block"):
        film.film_thickness(MODEL, t, p, a, on, ACROSS, block=0)


def test_path_peaks_of_the_corner_law():
    """The quintic-smoothstep ramps: cruise L/(Te − τ), peak acceleration 15/8 · v_c / τ,
    peak jerk 10/√3 · v_c / τ² (the maxima of S' and S'')."""
    from jaxkin.studies.film import path_peaks

    scene = default_scene()
    tau = 0.08
    v_c = scene.side / (scene.T / 3 - tau)
    v, a, j = (float(x) for x in jax.jit(lambda b: path_peaks(scene, b))(tau))
    assert v == pytest.approx(v_c, rel=1e-12)
    assert a == pytest.approx(15 / 8 * v_c / tau, rel=1e-9)
    assert j == pytest.approx(10 / np.sqrt(3) * v_c / tau**2, rel=1e-3)


def test_the_corner_timing_record():
    """The committed optimisation: the chosen blend is verified, within the joint limits, and
    makes the film more even than the shipped one."""
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "film_timing.json"
    d = json.loads(path.read_text())["data"]
    before, after, lim = d["before"], d["after"], d["limits"]
    assert before["all_passed"] and after["all_passed"], after["failing"]
    assert after["qdd_peak"] <= lim["qdd_max"] and after["qddd_peak"] <= lim["qddd_max"]
    assert after["line_cv"] < before["line_cv"] and after["band_cv"] < before["band_cv"]
    assert after["corner_buildup_max"] < before["corner_buildup_max"]
    assert 20 < after["mean_um"] < 40
