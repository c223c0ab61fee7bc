r"""Singularities of the UR arm: the factorised det J, per-configuration classification, sweeps.

The factorisation
-----------------
For the UR structure (``Robot.family == "ur"``: α = (π/2, 0, 0, π/2, −π/2, 0),
a1 = a4 = a5 = a6 = 0, d2 = d3 = 0) and θ_i = q_i + θ_off_i,

    det J = a2 · a3 · sin θ3 · sin θ5 · (a2 cos θ2 + a3 cos(θ2+θ3) + d5 sin(θ2+θ3+θ4)),

so the singular set is the union of three families:

* **wrist**    ``sin θ5 = 0``: the axes of joints 4 and 6 are parallel;
* **elbow**    ``sin θ3 = 0``: the arm is stretched out or folded back;
* **shoulder** ``s(θ2, θ3, θ4) = a2 cos θ2 + a3 cos θ23 + d5 sin θ234 = 0``: the wrist point
  lies in the plane spanned by the joint-1 axis and the (common) joint-2/3/4 axis direction.

Derivation. det J changes neither with the frame its rows are expressed in (a block rotation
``diag(R, R)``, det 1) nor with its reference point (``[I −[r]×; 0 I]``, det 1), so take the
reference point ``P = o5``, the origin of DH frame 5. Since a5 = 0, ``o5 = o4 + d5 z4`` lies on
the joint-5 axis (through ``o4`` along ``z4``) and on the joint-6 axis (through ``o5`` along
``z5``), so the columns of joints 5 and 6 are ``[0; z4]`` and ``[0; z5]``. Joints 2, 3, 4 have
parallel axes (α2 = α3 = 0) with unit direction ``n = z1 = z2 = z3``, so

    c_k = [n × (P − o_{k−1}); n],  k = 2, 3, 4,

and the column operations ``c4 ← c4 − c3``, ``c3 ← c3 − c2`` (det unchanged) give
``c3' = [n × (o1 − o2); 0] = [−a2 n × x2; 0]`` and ``c4' = [−a3 n × x3; 0]`` (``o2 = o1 + a2 x2``,
``o3 = o2 + a3 x3`` because d2 = d3 = 0). Expanding by Laplace over the three linear rows,
only columns (c3', c4', c1) can pair with (c2, c5, c6) — the alternative pairing multiplies
``n · (n × (P − o1)) = 0`` — and the permutation to that order is even, so

    det J = det[c3'_v, c4'_v, c1_v] · det[n, z4, z5]
          = ((c3'_v × c4'_v) · c1_v) · (n · (z4 × z5)).

With ``(n × x2) × (n × x3) = (n · (x2 × x3)) n = sin θ3 n`` (``x3`` is ``x2`` turned by θ3
about ``n``), the first factor is ``a2 a3 sin θ3 · n · (z0 × (P − o0))
= a2 a3 sin θ3 · ((n × z0) · (P − o0))``. In frame-1 coordinates ``z0 = y1``, ``n = z1``, so
``n × z0 = −x1``; the planar chain gives ``x1 · (P − o0) = a2 cos θ2 + a3 cos θ23 + d5 sin θ234``
(``z4 = (sin θ234, −cos θ234)`` in the x1–y1 plane, ``o3 → o4`` runs along ``n``). For the
second factor, in frame-4 coordinates ``n = (0, 1, 0)``, ``z4 = (0, 0, 1)`` and
``z5 = Rz(θ5) Rx(−π/2) e_z = (−sin θ5, cos θ5, 0)``, so ``n · (z4 × z5) = −sin θ5``. Together,

    det J = a2 a3 sin θ3 · (−s) · (−sin θ5) = a2 a3 sin θ3 sin θ5 s(θ2, θ3, θ4).

Where exactly one factor vanishes (and the other two do not), J loses exactly one rank: the
tests check σ6 ≈ 0 < σ5 by SVD on hand-made and random points of each family. Nothing depends
on θ1 (a rotation of the whole arm about z0: ``J → diag(R, R) J``) or θ6 (with the tool point
on the joint-6 axis the Jacobian does not depend on θ6 at all; off the axis only its singular
values change, never the rank), so joint-space sweeps run over (θ2, θ3, θ4, θ5).

Distances to the families
-------------------------
:func:`family_distances` turns the factors into comparable joint-space distances [rad]:
exact for the wrist and the elbow (the distance of θ5 or θ3 to the nearest multiple of π) and
first order for the shoulder (``|s| / ‖∇_{θ2,θ3,θ4} s‖``, the distance to the surface ``s = 0``
in (θ2, θ3, θ4), exact up to ``O(s²)``; ``∇s`` never vanishes on the surface for the presets).
The shoulder factor itself is also a distance: the wrist point's offset [m] from that plane.

Everything here is pure and batched over leading dimensions; sweeps run through
:func:`jaxkin.sharding.sharded_map` in chunks, so grids larger than memory stay bounded.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import inverse, lie
from jaxkin._fastmath import check_range, dispatch
from jaxkin.kinematics import check_angles, check_pose, check_q, singular_values
from jaxkin.robot import Robot, check_float_dtype, validate_robot
from jaxkin.sharding import sharded_map

#: names of the families, in the order of the ``distance`` axis and of ``nearest``
FAMILIES = ("wrist", "elbow", "shoulder")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Singularity:
    """Per-configuration classification (a pytree; every field has the batch shape ``(...)``).

    Attributes:
        wrist: ``sin θ5`` (zero on the wrist family).
        elbow: ``sin θ3`` (zero on the elbow family).
        shoulder: ``a2 cos θ2 + a3 cos θ23 + d5 sin θ234`` [m] (zero on the shoulder family).
        det: ``det J = a2 a3 · wrist · elbow · shoulder`` [m³].
        distance: ``(..., 3)`` joint-space distance to the wrist, elbow, shoulder family [rad].
        nearest: index into :data:`FAMILIES` of the nearest family (int32); −1 where the
            distances are NaN (a non-finite ``q`` under ``jit``).
        sigma_min: smallest singular value of the 6×6 Jacobian at the tool point (mixed
            units, m/rad and 1), or ``None`` when not asked for.
    """

    wrist: jax.Array
    elbow: jax.Array
    shoulder: jax.Array
    det: jax.Array
    distance: jax.Array
    nearest: jax.Array
    sigma_min: jax.Array | None


def _check_ur(robot: Robot) -> Robot:
    validate_robot(robot)
    if robot.family != "ur":
        raise ValueError(
            f"the singularity factorisation needs a UR-structured robot (family='ur'), "
            f"got family={robot.family!r}"
        )
    return robot


def _prepare(robot: Robot, q):
    _check_ur(robot)
    q = check_q(q)
    robot = robot.astype(q.dtype) if robot.dtype != q.dtype else robot
    check_angles(robot, q)
    # the static label would make every preset its own compilation; only `family` matters here
    return dataclasses.replace(robot, name="ur"), q


def _factors_th(robot: Robot, t2, t3, t4, t5, sincos):
    """Unchecked core on DH angles θ_k = q_k + θ_off_k: wrist, elbow, shoulder, ∇shoulder.

    ``sincos`` is the one :func:`jaxkin._fastmath.dispatch` picked for these angles (callers
    wrap the whole computation in it, so that it stays one fused program)."""
    a2, a3, d5 = robot.a[1], robot.a[2], robot.d[4]
    s2, c2 = sincos(t2)
    s3, c3 = sincos(t3)
    s4, c4 = sincos(t4)
    s23, c23 = s2 * c3 + c2 * s3, c2 * c3 - s2 * s3  # angle sums: 4 reductions, not 6
    s234, c234 = s23 * c4 + c23 * s4, c23 * c4 - s23 * s4
    shoulder = a2 * c2 + a3 * c23 + d5 * s234
    g4 = d5 * c234
    g3 = g4 - a3 * s23
    grad = (g3 - a2 * s2, g3, g4)
    return sincos(t5)[0], s3, shoulder, grad


def _angle_to_pi_multiple(t):
    """Distance of ``t`` to the nearest multiple of π, in [0, π/2] [rad]."""
    return jnp.abs(t - jnp.pi * jnp.round(t / jnp.pi))


def _distances_th(t3, t5, shoulder, grad):
    """``(..., 3)`` family distances [rad] from DH angles and the shoulder factor/gradient."""
    g2 = grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2]
    tiny = jnp.finfo(shoulder.dtype).tiny
    d_shoulder = jnp.abs(shoulder) * jax.lax.rsqrt(jnp.maximum(g2, tiny))
    return jnp.stack([_angle_to_pi_multiple(t5), _angle_to_pi_multiple(t3), d_shoulder], -1)


def _theta(robot: Robot, q):
    th = q + robot.theta_offset
    return th[..., 1], th[..., 2], th[..., 3], th[..., 4]


@jax.jit
def _factors_jit(robot: Robot, q):
    def body(sincos):
        w, e, s, _ = _factors_th(robot, *_theta(robot, q), sincos)
        return w, e, s

    return dispatch(body)


@jax.jit
def _distances_jit(robot: Robot, q):
    def body(sincos):
        th = _theta(robot, q)
        _, _, s, grad = _factors_th(robot, *th, sincos)
        return _distances_th(th[1], th[3], s, grad)

    return dispatch(body)


def singularity_factors(robot: Robot, q) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The three factors of ``det J = a2·a3·wrist·elbow·shoulder`` (see the module docstring).

    Args:
        robot: a UR-structured arm (``family == "ur"``).
        q: ``(..., 6)`` joint angles [rad].
    Returns:
        ``(wrist, elbow, shoulder)``, each ``(...,)``: ``sin θ5``, ``sin θ3`` (dimensionless)
        and ``a2 cos θ2 + a3 cos θ23 + d5 sin θ234`` [m].
    Raises:
        ValueError: for a non-UR robot or malformed ``q``.
    """
    robot, q = _prepare(robot, q)
    return _factors_jit(robot, q)


def family_distances(robot: Robot, q) -> jax.Array:
    """Joint-space distance of each configuration to each singularity family.

    This is the along-the-path measure: pass the plan's ``q (N, 6)`` to get ``(N, 3)``.

    Args:
        robot: a UR-structured arm.
        q: ``(..., 6)`` joint angles [rad].
    Returns:
        ``(..., 3)`` distances [rad] to the wrist, elbow and shoulder families (order of
        :data:`FAMILIES`): exact for wrist and elbow, first order (``|s|/‖∇s‖``) for the
        shoulder. Finite everywhere, with finite gradients.
    """
    robot, q = _prepare(robot, q)
    return _distances_jit(robot, q)


def _argmin3(a, b, c):
    """Elementwise index of the smallest of three arrays (first on ties), int32."""
    return jnp.where(a <= b, jnp.where(a <= c, 0, 2), jnp.where(b <= c, 1, 2)).astype(jnp.int32)


def _classify(robot: Robot, q, sigma_min: bool) -> Singularity:
    def body(sincos):
        th = _theta(robot, q)
        w, e, s, grad = _factors_th(robot, *th, sincos)
        dist = _distances_th(th[1], th[3], s, grad)
        det = robot.a[1] * robot.a[2] * w * e * s
        nearest = _argmin3(dist[..., 0], dist[..., 1], dist[..., 2])
        # a non-finite angle, or one beyond the sin/cos range (only possible under jit), has NaN
        # factors (and, if non-finite, distances): no family, no guess
        unknown = jnp.any(jnp.isnan(dist), axis=-1) | jnp.isnan(det)
        nearest = jnp.where(unknown, -1, nearest).astype(jnp.int32)
        return w, e, s, det, dist, nearest

    w, e, s, det, dist, nearest = dispatch(body)
    sig = singular_values(robot, q)[..., -1] if sigma_min else None
    return Singularity(w, e, s, det, dist, nearest, sig)


_classify_jit = jax.jit(_classify, static_argnums=2)


def classify(robot: Robot, q, *, sigma_min: bool = True) -> Singularity:
    """Classify configurations: the factors, ``det J``, family distances, nearest family, σ_min.

    Args:
        robot: a UR-structured arm.
        q: ``(..., 6)`` joint angles [rad].
        sigma_min: static; also compute the smallest singular value of J by SVD (about a
            microsecond per configuration — the rest is closed form and ~50× cheaper).
    Returns:
        A :class:`Singularity` whose fields have batch shape ``(...)``.
    """
    robot, q = _prepare(robot, q)
    return _classify_jit(robot, q, sigma_min)


# ---------------------------------------------------------------------------------------
# joint-space sweep over (θ2, θ3, θ4, θ5)
# ---------------------------------------------------------------------------------------


def joint_grid_axes(shape: tuple[int, int, int, int], dtype=None) -> tuple[np.ndarray, ...]:
    """Cell-centred grid axes over ``[−π, π)`` for (θ2, θ3, θ4, θ5) [rad].

    Cell centres (``−π + (i + ½)·2π/n``) make the fraction of cells near a family an unbiased
    estimate of its measure; one period covers the ±2π joint ranges (everything is 2π-periodic).
    """
    if len(shape) != 4 or any(int(n) < 1 for n in shape):
        raise ValueError(f"shape must be four positive grid sizes (θ2, θ3, θ4, θ5), got {shape}")
    dtype = check_float_dtype(jnp.zeros(()).dtype if dtype is None else dtype, "dtype")
    return tuple(
        (-math.pi + (np.arange(int(n)) + 0.5) * (2 * math.pi / int(n))).astype(dtype) for n in shape
    )


def joint_sweep(
    robot: Robot,
    shape: tuple[int, int, int, int] = (64, 64, 64, 64),
    thresholds=(0.01, 0.02, 0.05, 0.1, 0.2),
    *,
    chunk_size: int | None = 4,
    devices=None,
    dtype=None,
    progress=None,
) -> dict:
    """Fraction of the (θ2, θ3, θ4, θ5) grid within each distance of each family.

    θ1 and θ6 are left out: nothing about the singular set depends on them (module docstring).

    Args:
        robot: a UR-structured arm.
        shape: grid sizes (n2, n3, n4, n5) over ``[−π, π)`` each; ``prod(shape)`` cells.
        thresholds: ``(K,)`` joint-space distances [rad].
        chunk_size: θ2-rows per device per step (memory ≈ chunk · n3·n4·n5 cells per device).
        devices: devices to shard over (default all local ones), see :mod:`jaxkin.sharding`.
        dtype: grid dtype (default JAX's default float).
        progress: optional ``progress(done, total)`` after each step: θ2-rows finished of this
            process's ``total`` (see :func:`jaxkin.sharding.sharded_map`).
    Returns:
        ``{"shape", "cells", "thresholds" (K,), "fraction" (3, K) per family,
        "fraction_any" (K,), "min_distance" (3,)}`` as NumPy arrays / Python numbers.
    """
    _check_ur(robot)
    axes = joint_grid_axes(shape, dtype)
    robot = robot.astype(axes[0].dtype)
    thr = jnp.asarray(np.asarray(thresholds, axes[0].dtype))
    if thr.ndim != 1 or thr.size == 0:
        raise ValueError(f"thresholds must be a non-empty 1-D sequence, got {thresholds!r}")
    t3 = jnp.asarray(axes[1])[:, None, None]
    t4 = jnp.asarray(axes[2])[None, :, None]
    t5 = jnp.asarray(axes[3])[None, None, :]

    def rows(t2):  # t2: (B,) grid values of θ2 -> per-row counts
        def body(sincos):
            th = jnp.broadcast_arrays(t2[:, None, None, None], t3[None], t4[None], t5[None])
            th = [t + off for t, off in zip(th, robot.theta_offset[1:5], strict=True)]
            _, _, s, grad = _factors_th(robot, *th, sincos)
            dist = _distances_th(th[1], th[3], s, grad)  # (B, n3, n4, n5, 3)
            near = dist[..., None] <= thr  # (B, n3, n4, n5, 3, K)
            count = jnp.sum(near, axis=(1, 2, 3), dtype=jnp.int32)  # (B, 3, K)
            any_ = jnp.sum(jnp.any(near, axis=-2), axis=(1, 2, 3), dtype=jnp.int32)  # (B, K)
            return count, any_, jnp.min(dist, axis=(1, 2, 3))

        return dispatch(body)

    grid = [
        np.asarray(x) + o for x, o in zip(axes, np.asarray(robot.theta_offset)[1:5], strict=True)
    ]
    check_range(np.concatenate(grid), "the joint grid")

    count, any_, dmin = sharded_map(
        rows, axes[0], chunk_size=chunk_size, devices=devices, progress=progress
    )
    cells = int(np.prod(shape))
    return {
        "shape": tuple(int(n) for n in shape),
        "cells": cells,
        "thresholds": np.asarray(thresholds, float),
        "fraction": count.sum(0, dtype=np.int64) / cells,
        "fraction_any": any_.sum(0, dtype=np.int64) / cells,
        "min_distance": dmin.min(0),
    }


# ---------------------------------------------------------------------------------------
# Cartesian sweep: closed-form IK on a grid of tool positions at a fixed tool orientation
# ---------------------------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CartesianMap:
    """Per-cell result of :func:`cartesian_sweep` (leaves ``(N,)`` unless stated).

    Attributes:
        n_branches: number of valid closed-form IK branches (0–8); 0 means unreachable.
        yoshikawa: largest ``|det J|`` over the valid branches [m³] (0 where unreachable).
        distance: largest, over the valid branches, distance to the nearest family [rad]
            (0 where unreachable).
        family: nearest family (index into :data:`FAMILIES`) of that branch (−1 unreachable).
        q: ``(N, 6)`` that branch's joint angles [rad] (zeros where unreachable).
    """

    n_branches: jax.Array
    yoshikawa: jax.Array
    distance: jax.Array
    family: jax.Array
    q: jax.Array


def _best_branches(robot: Robot, q_branches, valid) -> CartesianMap:
    """Reduce ``q (N, 8, 6)``, ``valid (N, 8)`` to the per-cell :class:`CartesianMap`."""
    q_safe = jnp.where(valid[..., None], q_branches, 0.0)

    def body(sincos):
        t2, t3, t4, t5 = _theta(robot, q_safe)
        w, e, s, grad = _factors_th(robot, t2, t3, t4, t5, sincos)
        d = _distances_th(t3, t5, s, grad)
        dw, de, ds = d[..., 0], d[..., 1], d[..., 2]
        dmin = jnp.where(valid, jnp.minimum(jnp.minimum(dw, de), ds), -1.0)
        family = _argmin3(dw, de, ds)
        best = jnp.argmax(dmin, axis=-1)
        pick = (
            jnp.arange(valid.shape[-1]) == best[..., None]
        ) & valid  # one-hot; none if unreachable
        yosh = jnp.abs(robot.a[1] * robot.a[2] * w * e * s)
        fam = jnp.where(jnp.any(valid, -1), jnp.sum(jnp.where(pick, family, 0), -1), -1)
        return CartesianMap(
            n_branches=jnp.sum(valid, axis=-1, dtype=jnp.int32),
            yoshikawa=jnp.max(jnp.where(valid, yosh, 0.0), axis=-1),
            distance=jnp.maximum(jnp.max(dmin, axis=-1), 0.0),
            family=fam.astype(jnp.int32),
            q=jnp.sum(jnp.where(pick[..., None], q_safe, 0.0), axis=-2),
        )

    return dispatch(body)


def _cartesian_cells(robot: Robot, R, T_world_base, p):
    """One chunk of :func:`cartesian_sweep`: ``p (B, 3)`` → :class:`CartesianMap` of ``(B,)``."""
    n = p.shape[0]
    T = jnp.zeros((n, 4, 4), p.dtype)
    T = T.at[:, :3, :3].set(R).at[:, :3, 3].set(p).at[:, 3, 3].set(1.0)
    q, valid = inverse.ik_analytic(robot, T, T_world_base)
    return _best_branches(robot, q, valid)


def cartesian_sweep(
    robot: Robot,
    p_world_tool,
    R_world_tool,
    T_world_base=None,
    *,
    chunk_size: int | None = 65536,
    devices=None,
    consumer=None,
    progress=None,
) -> CartesianMap | None:
    """Closed-form IK (all 8 branches) and singularity measures on a grid of tool positions.

    Args:
        robot: a UR-structured arm.
        p_world_tool: ``(N, 3)`` tool-point positions in the world [m] (flatten a grid first).
        R_world_tool: ``(3, 3)`` tool orientation shared by every cell. For a tool whose
            nozzle is the flange z-axis, spinning about it only changes θ6, so one spin
            represents them all.
        T_world_base: optional ``(4, 4)`` base pose.
        chunk_size: cells per device per step of :func:`jaxkin.sharding.sharded_map`.
        devices: devices to shard over (default all local ones).
        consumer: optional ``consumer(start, chunk_map)`` receiving each chunk's
            :class:`CartesianMap` of rows ``start:start+len`` instead of keeping them (for
            grids larger than host memory; see :func:`jaxkin.sharding.sharded_map`).
        progress: optional ``progress(done, total)`` after each step: cells finished of this
            process's ``total``.
    Returns:
        A :class:`CartesianMap` of NumPy arrays with leading size ``N`` (``None`` with a
        ``consumer``).
    """
    _check_ur(robot)
    p = np.asarray(p_world_tool)
    if p.ndim != 2 or p.shape[-1] != 3:
        raise ValueError(f"p_world_tool must be a floating (N, 3) array, got {p.shape} {p.dtype}")
    check_float_dtype(p.dtype, "p_world_tool")
    if not np.all(np.isfinite(p)):
        raise ValueError("p_world_tool must be finite, got NaN or infinite values")
    R = np.asarray(R_world_tool, p.dtype)
    if R.shape != (3, 3) or not lie.is_rotation(R, atol=lie.rigid_atol(p.dtype)):
        got = R.tolist() if R.shape == (3, 3) else f"shape {R.shape}"
        raise ValueError(
            f"R_world_tool must be a (3, 3) rotation matrix (orthonormal, det +1), got {got}"
        )
    robot = dataclasses.replace(robot.astype(p.dtype), name="ur")
    Tb = None if T_world_base is None else check_pose(T_world_base).astype(p.dtype)
    return sharded_map(
        _cartesian_cells,
        p,
        consts=(robot, jnp.asarray(R), Tb),
        chunk_size=chunk_size,
        devices=devices,
        consumer=consumer,
        progress=progress,
    )
