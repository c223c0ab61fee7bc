"""Paint film thickness on the door: a spray footprint integrated along the nozzle motion.

The spray is a point source at the nozzle whose flux, on a plane perpendicular to the nozzle
axis at the reference stand-off ``h_ref``, is a circular Gaussian of width ``σ_ref`` carrying
the deposited solids flow ``Q·TE`` (the Gaussian flux model of the spray path-planning
literature: Balkan & Arikan 1999; Conner et al. 2005; Chen et al. 2009). Rays keep their flow,
so on a surface element at ``r = x − p`` from the nozzle (axial distance ``s = r·a``, range
``R = |r|``, incidence ``cos β = |r·n| / R``) the film grows at

    ḣ(x) = Q·TE / (2π σ_ref²) · exp(−h_ref² |r − s·a|² / (2 σ_ref² s²)) · cos β · h_ref² R / s³

[m/s of dry film]. On any plane perpendicular to the axis at distance ``s`` this is the
Gaussian of width ``σ_ref·s/h_ref`` (the cone grows linearly) carrying all of ``Q·TE``
(inverse-square spreading); a tilted surface gets the ``cos β`` and distance factors of the
central projection. The long story, the parameter sources and the metric definitions are in
``docs/painting.md`` ("Film thickness").

Frames: door-local coordinates of :func:`jaxkin.painting.task.door_local` — x along the door,
y the signed distance behind the surface (the surface is ``y = 0``, the nozzle at
``y = −stand-off``), z up; door points are given by their ``(x, z)``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.ndimage import map_coordinates

from jaxkin.painting import task
from jaxkin.painting.scene import Scene
from jaxkin.painting.task import _dtype  # the first floating dtype (the task's own rule)

# ---------------------------------------------------------------------------------------
# the spray model
# ---------------------------------------------------------------------------------------


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SprayModel:
    """A spray gun's footprint (a pytree of scalar leaves, batched only under ``jax.vmap``;
    validated when concrete).

    Defaults: an automatic air spray gun with a round jet, 135 ml/min of a 40 % volume-solids
    paint (``solids_flow`` 0.9 ml/s = 9e-7 m³/s of dry film), half of it reaching the part
    (conventional air atomisation transfers roughly 30–60 %), a footprint σ of 15 mm at 0.10 m
    (a pattern about 60 mm across at ±2σ). One pass at 0.4 m/s then lays a stripe whose peak
    is ``Q·TE / (√(2π) σ v)`` ≈ 30 µm dry, inside the usual 20–40 µm of one coat.

    Attributes:
        solids_flow: ``Q`` dry-film volume leaving the gun [m³/s] (> 0).
        transfer_efficiency: ``TE`` share of it deposited, in (0, 1].
        sigma_ref: footprint standard deviation on a perpendicular plane at ``standoff_ref``
            [m] (> 0).
        standoff_ref: the reference nozzle–surface distance [m] (> 0).
    """

    solids_flow: Any = 9.0e-7
    transfer_efficiency: Any = 0.5
    sigma_ref: Any = 0.015
    standoff_ref: Any = 0.10

    def __post_init__(self):
        ranges = dict(
            solids_flow=(0.0, 1e-3, " m³/s"),
            transfer_efficiency=(0.0, 1.0, ""),
            sigma_ref=(0.0, 1.0, " m"),
            standoff_ref=(0.0, 2.0, " m"),
        )
        for name, (lo, hi, unit) in ranges.items():
            value = getattr(self, name)
            if not _concrete(value):
                continue
            arr = np.asarray(value)
            if arr.dtype == object:  # a placeholder leaf of a pytree transform
                continue
            v = arr.astype(float)
            if not np.all(np.isfinite(v) & (v > lo) & (v <= hi)):
                bad = v if v.ndim == 0 else v[~(np.isfinite(v) & (v > lo) & (v <= hi))][0]
                raise ValueError(f"SprayModel.{name} must be in ({lo:g}, {hi:g}]{unit}, got {bad}")

    @property
    def deposit_flow(self):
        """``Q·TE`` the dry-film volume deposited per second [m³/s]."""
        return self.solids_flow * self.transfer_efficiency

    def sigma_at(self, standoff):
        """Footprint σ [m] on a perpendicular plane at ``standoff`` [m] (linear cone)."""
        return self.sigma_ref * standoff / self.standoff_ref

    def peak_stripe(self, speed, standoff=None):
        """Closed-form peak thickness [m] of a straight stroke at ``speed`` [m/s] and
        ``standoff`` (default the reference), far from its ends: ``Q·TE / (√(2π) σ v)``."""
        sigma = self.sigma_ref if standoff is None else self.sigma_at(standoff)
        return self.deposit_flow / (jnp.sqrt(2 * jnp.pi) * sigma * speed)


def _shape(x) -> tuple:
    return tuple(x.shape) if hasattr(x, "shape") else np.shape(x)


def _check_vectors(name, x, last: int):
    shape = _shape(x)
    if len(shape) < 1 or shape[-1] != last:
        raise ValueError(f"{name} must have shape (..., {last}), got {shape}")
    if _concrete(x) and not np.all(np.isfinite(np.asarray(x))):
        raise ValueError(f"{name} must be finite, got NaN or inf")


def _rate(model: SprayModel, p, a, grid_xz):
    """Growth rate for nozzles ``p, a (..., 3)`` on door points ``grid_xz (G..., 2)`` →
    ``(..., G...)`` [m/s]; no validation."""
    g = grid_xz.ndim - 1
    p = p.reshape(p.shape[:-1] + (1,) * g + (3,))
    a = a / jnp.linalg.norm(a, axis=-1, keepdims=True)
    a = a.reshape(p.shape)
    x = grid_xz[..., 0]
    z = grid_xz[..., 1]
    r = jnp.stack(jnp.broadcast_arrays(x - p[..., 0], -p[..., 1], z - p[..., 2]), axis=-1)
    s = jnp.sum(r * a, axis=-1)
    front = s > 1e-6  # the surface point is ahead of the nozzle
    s_safe = jnp.where(front, s, 1.0)
    lateral2 = jnp.sum(r * r, axis=-1) - s * s
    lateral2 = jnp.maximum(lateral2, 0.0)
    R = jnp.sqrt(jnp.maximum(jnp.sum(r * r, axis=-1), 1e-30))
    cos_b = jnp.maximum(r[..., 1], 0.0) / R  # the door normal is −y: rays hit it along +y
    h_ref = jnp.asarray(model.standoff_ref, p.dtype)
    sig = jnp.asarray(model.sigma_ref, p.dtype)
    flow = jnp.asarray(model.deposit_flow, p.dtype)
    gauss = jnp.exp(-(h_ref**2) * lateral2 / (2 * sig**2 * s_safe**2))
    rate = flow / (2 * jnp.pi * sig**2) * gauss * cos_b * h_ref**2 * R / s_safe**3
    return jnp.where(front, rate, 0.0)


def deposition_rate(model: SprayModel, p_nozzle_local, axis_local, grid_xz) -> jax.Array:
    """Film growth rate on door points for nozzle poses in the door frame.

    Args:
        model: the spray.
        p_nozzle_local: ``(..., 3)`` nozzle positions, door-local [m] (in front: ``y < 0``).
        axis_local: ``(..., 3)`` nozzle axes (spray direction; normalised here), door-local.
        grid_xz: ``(G..., 2)`` door-surface points ``(x, z)`` [m].
    Returns:
        ``(..., G...)`` dry-film growth rate [m/s].
    Raises:
        ValueError: wrong last dimensions, non-finite values (when concrete).
    """
    _check_vectors("p_nozzle_local", p_nozzle_local, 3)
    _check_vectors("axis_local", axis_local, 3)
    _check_vectors("grid_xz", grid_xz, 2)
    dtype = _dtype(p_nozzle_local, axis_local, grid_xz)
    p = jnp.asarray(p_nozzle_local, dtype)
    a = jnp.broadcast_to(jnp.asarray(axis_local, dtype), p.shape)
    return _rate(model, p, a, jnp.asarray(grid_xz, dtype))


def trapezoid_weights(t) -> jax.Array:
    """``(T,)`` trapezoid-rule weights of the samples ``t (T,)`` [s] (non-uniform allowed)."""
    d = jnp.diff(t)
    zero = jnp.zeros((1,), t.dtype)
    return 0.5 * (jnp.concatenate([zero, d]) + jnp.concatenate([d, zero]))


def film_thickness(
    model: SprayModel, t, p_nozzle_local, axis_local, spray, grid_xz, *, block: int = 64
) -> jax.Array:
    """Dry-film thickness laid by a nozzle motion: the trapezoid rule over the samples.

    ``h(x) = ∫ spray(t) · ḣ(x; p(t), a(t)) dt`` with :func:`deposition_rate`. The samples are
    processed in blocks of ``block`` (static) under ``jax.lax.scan`` with a checkpointed body,
    so the peak memory is ``block × grid`` forward and in reverse mode.

    Args:
        model: the spray.
        t: ``(T,)`` increasing sample times [s] (T ≥ 2).
        p_nozzle_local, axis_local: ``(T, 3)`` nozzle positions [m] and axes, door-local.
        spray: ``(T,)`` bool or float in [0, 1] — the valve open (1) or shut (0).
        grid_xz: ``(G..., 2)`` door-surface points ``(x, z)`` [m].
        block: static time-block length.
    Returns:
        ``(G...)`` thickness [m].
    Raises:
        ValueError: shapes that disagree, non-finite or non-increasing ``t`` (when concrete),
            ``block < 1``.
    """
    if not isinstance(block, int) or block < 1:
        raise ValueError(f"block must be a positive int, got {block!r}")
    t_shape = _shape(t)
    if len(t_shape) != 1 or t_shape[0] < 2:
        raise ValueError(f"t must have shape (T,) with T >= 2, got {t_shape}")
    n = t_shape[0]
    for name, x, want in (
        ("p_nozzle_local", p_nozzle_local, (n, 3)),
        ("axis_local", axis_local, (n, 3)),
        ("spray", spray, (n,)),
    ):
        if _shape(x) != want:
            raise ValueError(f"{name} must have shape {want} (T = len(t)), got {_shape(x)}")
    _check_vectors("p_nozzle_local", p_nozzle_local, 3)
    _check_vectors("axis_local", axis_local, 3)
    _check_vectors("grid_xz", grid_xz, 2)
    if _concrete(t):
        tn = np.asarray(t, np.float64)
        if not np.all(np.isfinite(tn)) or not np.all(np.diff(tn) > 0):
            raise ValueError("t must be finite and strictly increasing")
    dtype = _dtype(t, p_nozzle_local, axis_local, grid_xz)
    t = jnp.asarray(t, dtype)
    w = trapezoid_weights(t) * jnp.asarray(spray, dtype)
    p = jnp.asarray(p_nozzle_local, dtype)
    a = jnp.asarray(axis_local, dtype)
    grid = jnp.asarray(grid_xz, dtype)
    n_blocks = -(-n // block)
    pad = n_blocks * block - n
    if pad:  # zero weight, repeated (finite) last pose
        w = jnp.concatenate([w, jnp.zeros((pad,), dtype)])
        p = jnp.concatenate([p, jnp.broadcast_to(p[-1:], (pad, 3))])
        a = jnp.concatenate([a, jnp.broadcast_to(a[-1:], (pad, 3))])
    xs = (p.reshape(n_blocks, block, 3), a.reshape(n_blocks, block, 3), w.reshape(n_blocks, -1))

    @jax.checkpoint
    def body(acc, x):
        p_b, a_b, w_b = x
        return acc + jnp.tensordot(w_b, _rate(model, p_b, a_b, grid), axes=1), None

    h0 = jnp.zeros(grid.shape[:-1], dtype)
    h, _ = jax.lax.scan(body, h0, xs)
    return h


# ---------------------------------------------------------------------------------------
# the door grid
# ---------------------------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class DoorGrid:
    """A regular grid of cell centres on the door surface.

    Attributes:
        x: ``(nx,)`` door-local x of the cell centres [m], uniform step.
        z: ``(nz,)`` door-local z [m], the same step.
    """

    x: jax.Array
    z: jax.Array

    @property
    def points(self) -> jax.Array:
        """``(nz, nx, 2)`` the cell centres ``(x, z)`` [m] (maps index as ``[iz, ix]``)."""
        X, Z = jnp.meshgrid(self.x, self.z)
        return jnp.stack([X, Z], axis=-1)

    @property
    def cell(self):
        """The cell size [m]."""
        return self.x[1] - self.x[0]


def door_grid(scene: Scene, cell: float = 0.002, margin: float = 0.06, dtype=None) -> DoorGrid:
    """The default film grid: ``cell``-sized squares over the triangle's bounding box grown by
    ``margin`` [m] on every side (0.06 m = 4σ of the default footprint at 0.10 m)."""
    if not cell > 0 or not margin >= 0:
        raise ValueError(f"cell must be > 0 and margin >= 0 [m], got {cell}, {margin}")
    V = np.asarray(task.triangle_vertices(scene), np.float64)
    lo, hi = V.min(axis=0) - margin, V.max(axis=0) + margin
    nx, nz = (int(np.ceil((hi - lo)[i] / cell)) + 1 for i in range(2))
    dtype = jnp.zeros(()).dtype if dtype is None else dtype
    x = jnp.asarray(lo[0] + cell * np.arange(nx), dtype)
    z = jnp.asarray(lo[1] + cell * np.arange(nz), dtype)
    return DoorGrid(x=x, z=z)


# ---------------------------------------------------------------------------------------
# the film of a motion
# ---------------------------------------------------------------------------------------


def _spray_slice(spray):
    """Indices ``[first − 1, last + 2)`` of the open valve (whole range when traced)."""
    if not _concrete(spray):
        return slice(None)
    on = np.nonzero(np.asarray(spray) > 0)[0]
    if on.size == 0:
        return slice(0, 2)
    return slice(max(int(on[0]) - 1, 0), int(on[-1]) + 2)


def film_of_motion(scene: Scene, m: dict, model: SprayModel | None = None, grid=None):
    """The film a sampled motion lays: ``m`` from :func:`jaxkin.painting.planner.sample_motion`
    (``t``, ``spray``, ``p_nozzle`` and ``z_nozzle``, world).

    The nozzle is moved to the door frame (:func:`jaxkin.painting.task.door_local`; the axis
    only rotated, and the door frame is parallel to the world's). Samples outside the spray
    window are skipped when ``m`` is concrete.

    Returns:
        ``(nz, nx)`` thickness [m] on ``grid`` (default :func:`door_grid`).
    """
    model = SprayModel() if model is None else model
    grid = door_grid(scene) if grid is None else grid
    k = _spray_slice(m["spray"])
    t, spray = m["t"][k], m["spray"][k]
    local = task.door_local(scene, m["p_nozzle"][k], t)
    return film_thickness(model, t, local, m["z_nozzle"][k], spray, grid.points)


def ideal_motion(scene: Scene, n: int = 1501, corner_blend=None):
    """The ideal nozzle on the triangle in the door frame over the spray window.

    Args:
        scene: the scene (its timing law).
        n: static number of uniform samples on ``[0, T]``.
        corner_blend: [s] override of ``scene.corner_blend`` (may be traced).
    Returns:
        ``(t (n,), p_local (n, 3), axis_local (n, 3))``: times [s], the nozzle at
        ``y = −standoff_nominal`` and its axis ``+y``.
    """
    if corner_blend is not None:
        scene = scene.replace(corner_blend=corner_blend)
    dtype = _dtype(corner_blend if corner_blend is not None else 0.0)
    t = jnp.linspace(0.0, scene.T, n, dtype=dtype)
    xz = task.triangle_point_local(scene, t)
    standoff = jnp.asarray(scene.standoff_nominal, xz.dtype)
    p = jnp.stack([xz[:, 0], -standoff + 0 * xz[:, 0], xz[:, 1]], axis=-1)
    axis = jnp.broadcast_to(jnp.asarray([0.0, 1.0, 0.0], xz.dtype), p.shape)
    return t, p, axis


def film_of_ideal(scene: Scene, model=None, grid=None, corner_blend=None, n: int = 1501):
    """``(nz, nx)`` film [m] of :func:`ideal_motion` (valve open over ``[0, T]``)."""
    model = SprayModel() if model is None else model
    grid = door_grid(scene) if grid is None else grid
    t, p, a = ideal_motion(scene, n, corner_blend)
    return film_thickness(model, t, p, a, jnp.ones_like(t), grid.points.astype(t.dtype))


# ---------------------------------------------------------------------------------------
# metrics
# ---------------------------------------------------------------------------------------


def centre_line(scene: Scene, n_per_edge: int = 200, dtype=None):
    """``(3·n_per_edge, 2)`` door-local points evenly along the triangle's perimeter (the
    painted centre line), each edge from its start vertex (excluded end)."""
    V = task.triangle_vertices(scene, dtype)
    u = jnp.arange(n_per_edge, dtype=V.dtype) / n_per_edge
    A, B = V, jnp.roll(V, -1, axis=0)
    pts = A[:, None, :] + u[None, :, None] * (B - A)[:, None, :]
    return pts.reshape(-1, 2)


def sample_map(grid: DoorGrid, thickness, xz) -> jax.Array:
    """Bilinear interpolation of a ``(nz, nx)`` map at door points ``xz (..., 2)``."""
    h = grid.cell
    ix = (xz[..., 0] - grid.x[0]) / h
    iz = (xz[..., 1] - grid.z[0]) / h
    return map_coordinates(thickness, [iz, ix], order=1, mode="nearest")


def _zones(scene: Scene, model: SprayModel) -> tuple[float, float]:
    """The default ``(band, corner_radius)`` [m] of :func:`film_metrics`: the footprint σ at
    the nominal stand-off, and 3σ (needs a concrete ``model``)."""
    sigma = float(model.sigma_at(scene.standoff_nominal))
    return sigma, 3 * sigma


def film_metrics(
    scene: Scene,
    grid: DoorGrid,
    thickness,
    *,
    band: float | None = None,
    corner_radius: float | None = None,
    model: SprayModel | None = None,
) -> dict:
    """The paint engineer's numbers of a film map (all differentiable in ``thickness``).

    Args:
        scene: the scene (the triangle).
        grid, thickness: the map ``(nz, nx)`` [m] on ``grid``.
        band: half-width [m] of the stripe band around the centre line (default the
            footprint σ at the nominal stand-off: where a straight stripe stays ≥ 61 % of its
            peak).
        corner_radius: [m] radius of the corner zone around each vertex (default 3σ).
        model: the spray (for the defaults above).
    Returns:
        dict of scalars [m or 1]: ``mean`` centre-line thickness on the edges (the centre
        line outside the corner zones); ``line_cv`` the coefficient of variation (std / mean)
        of the thickness along the whole centre line; ``band_cv``, ``band_min``, ``band_max``,
        ``band_min_max`` (min / max) over the map cells within ``band`` of the perimeter;
        ``corner_buildup`` ``(3,)`` the peak of the map inside each vertex's corner zone over
        ``mean`` (V1, V2, V3), ``corner_buildup_max``.
    """
    model = SprayModel() if model is None else model
    if band is None or corner_radius is None:
        default_band, default_radius = _zones(scene, model)
        band = default_band if band is None else band
        corner_radius = default_radius if corner_radius is None else corner_radius
    thickness = jnp.asarray(thickness)
    line = centre_line(scene, dtype=thickness.dtype)
    V = task.triangle_vertices(scene, thickness.dtype)
    on_line = sample_map(grid, thickness, line)
    d_line = jnp.min(jnp.linalg.norm(line[:, None] - V[None], axis=-1), axis=-1)
    edge = (d_line > corner_radius).astype(thickness.dtype)
    mean = jnp.sum(on_line * edge) / jnp.sum(edge)
    line_mean = jnp.mean(on_line)
    line_cv = jnp.std(on_line) / line_mean

    pts = grid.points.astype(thickness.dtype)
    in_band = task.distance_to_perimeter(scene, pts) <= band
    wb = in_band.astype(thickness.dtype)
    n_b = jnp.sum(wb)
    b_mean = jnp.sum(thickness * wb) / n_b
    b_std = jnp.sqrt(jnp.sum(wb * (thickness - b_mean) ** 2) / n_b)
    b_min = jnp.min(jnp.where(in_band, thickness, jnp.inf))
    b_max = jnp.max(jnp.where(in_band, thickness, -jnp.inf))
    d_vert = jnp.linalg.norm(pts[..., None, :] - V, axis=-1)  # (nz, nx, 3)
    peak = jnp.max(jnp.where(d_vert <= corner_radius, thickness[..., None], -jnp.inf), axis=(0, 1))
    buildup = peak / mean
    return dict(
        mean=mean,
        line_cv=line_cv,
        band_cv=b_std / b_mean,
        band_min=b_min,
        band_max=b_max,
        band_min_max=b_min / b_max,
        corner_buildup=buildup,
        corner_buildup_max=jnp.max(buildup),
    )


@functools.partial(jax.jit, static_argnames=("band", "corner_radius"))
def _map_and_metrics(scene, model, grid, motion, *, band: float, corner_radius: float):
    """:func:`film_of_motion` and :func:`film_metrics` of it, as one program (one compilation
    instead of one per operation; ``motion`` already cut to the spray window)."""
    h = film_of_motion(scene, motion, model, grid)
    return h, film_metrics(scene, grid, h, band=band, corner_radius=corner_radius, model=model)


def film_report(scene: Scene, m: dict, model: SprayModel | None = None, grid=None) -> dict:
    """The film of a verified motion for a report: plain floats and the map.

    Args:
        scene: the scene; m: the metrics of :func:`jaxkin.painting.planner.sample_motion`
            (concrete); model: the spray (default :class:`SprayModel`); grid: default
            :func:`door_grid`.
    Returns:
        dict: ``mean_um``, ``line_cv``, ``band_cv``, ``band_min_um``, ``band_max_um``,
        ``band_min_max``, ``corner_buildup`` (3 floats, V1..V3), ``corner_buildup_max``,
        ``peak_stripe_um`` (the closed-form straight-stroke peak at the nominal speed and
        stand-off), ``band_m``, ``corner_radius_m``; and the map: ``x`` ``(nx,)``, ``z``
        ``(nz,)`` [m], ``thickness_um`` ``(nz, nx)`` NumPy arrays, ``vertices`` ``(3, 2)``.
    """
    model = SprayModel() if model is None else model
    grid = door_grid(scene, dtype=jnp.asarray(m["p_nozzle"]).dtype) if grid is None else grid
    band, corner_radius = _zones(scene, model)
    k = _spray_slice(m["spray"])
    motion = {key: jnp.asarray(m[key][k]) for key in ("t", "spray", "p_nozzle", "z_nozzle")}
    h, met = _map_and_metrics(scene, model, grid, motion, band=band, corner_radius=corner_radius)
    um = 1e6
    return dict(
        mean_um=float(met["mean"]) * um,
        line_cv=float(met["line_cv"]),
        band_cv=float(met["band_cv"]),
        band_min_um=float(met["band_min"]) * um,
        band_max_um=float(met["band_max"]) * um,
        band_min_max=float(met["band_min_max"]),
        corner_buildup=[float(b) for b in np.asarray(met["corner_buildup"])],
        corner_buildup_max=float(met["corner_buildup_max"]),
        peak_stripe_um=float(
            model.peak_stripe(task.nominal_speed(scene), scene.standoff_nominal) * um
        ),
        band_m=band,
        corner_radius_m=corner_radius,
        x=np.asarray(grid.x),
        z=np.asarray(grid.z),
        thickness_um=np.asarray(h) * um,
        vertices=np.asarray(task.triangle_vertices(scene)),
    )
