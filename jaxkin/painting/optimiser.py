"""The search over placements: exact metrics of many candidates, grids, the gradient optimiser.

* :func:`make_evaluator` and :func:`sweep` — the exact metrics of
  :func:`jaxkin.painting.placement.metrics` for any number of candidates ``Z (N, 7)``, through
  :func:`jaxkin.sharding.sharded_map` (all local devices, in chunks); :func:`grid` builds
  regular candidate grids.
* :func:`make_optimiser` — optax Adam with a cosine-decay schedule on the normalised variables
  ``u = (z − lo)/(hi − lo) ∈ [0, 1]`` (projection by clipping after each step) for several
  starts at once (``vmap``), the loop one ``lax.scan``; it returns the best iterate per start.
  The path of each step is solved by Levenberg–Marquardt warm-started from the previous step's
  path (:func:`jaxkin.painting.placement.objective_lm`, any arm) or, for a UR-family arm, by
  the closed form on one branch (:func:`jaxkin.painting.placement.objective`); either way the
  gradient through the IK is the implicit-function theorem's.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxkin import _backend
from jaxkin.painting.placement import (
    BASE_ONLY,
    N_VARS,
    PATH_IK,
    VARIABLES,
    Weights,
    _check_variables,
    bounds,
    exact_objective,
    initial_path,
    metrics,
    metrics_lm,
    objective,
    objective_lm,
    seed_variables,
)
from jaxkin.painting.scene import Scene
from jaxkin.robot import Robot
from jaxkin.sharding import sharded_map

_DEFAULT_WEIGHTS = Weights()  # frozen: safe as a shared default
#: the path solvers of :func:`make_evaluator` and :func:`make_optimiser`
SOLVERS = ("lm", "closed_form")


def _check_solver(robot: Robot, solver: str) -> None:
    """Reject an unknown solver, or the closed form for an arm outside the UR family."""
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if solver == "closed_form" and robot.family != "ur":
        raise ValueError(
            f"solver='closed_form' needs a UR-family arm, got {robot.name!r}; use solver='lm'"
        )


# ---------------------------------------------------------------------------------------
# sweeps (exact metrics of many candidates, sharded over the local devices)
# ---------------------------------------------------------------------------------------

#: the per-candidate outputs of an evaluator / sweep
SWEEP_FIELDS = ("objective", "manipulability", "peak_velocity", "margins", "feasible")


def make_evaluator(
    robot: Robot,
    scene: Scene,
    branch: int,
    weights: Weights = _DEFAULT_WEIGHTS,
    *,
    solver: str = "closed_form",
):
    """A batched function ``Z (B, 7) → dict`` of the exact metrics of ``B`` candidates.

    Outputs (leading axis ``B``): ``objective`` (exact objective), ``manipulability``,
    ``peak_velocity``, ``margins (B, 6)``, ``feasible``. No gradients through the IK. The path
    of each candidate: ``solver="closed_form"`` (UR family; the sweep's fast path) the closed
    form on ``branch`` (:func:`~jaxkin.painting.placement.metrics`); ``solver="lm"`` (any arm)
    Levenberg–Marquardt from :func:`~jaxkin.painting.placement.initial_path` with
    :data:`~jaxkin.painting.placement.PATH_IK` (:func:`~jaxkin.painting.placement.metrics_lm`).
    Build it once and reuse it: :func:`sweep` then compiles once per chunk shape.
    """
    _check_solver(robot, solver)

    def one(z):
        if solver == "lm":
            q0 = initial_path(robot, scene, z, branch)
            m = metrics_lm(robot, scene, z, q0, config=PATH_IK)
        else:
            m = metrics(robot, scene, z, branch, implicit=False)
        out = {k: m[k] for k in SWEEP_FIELDS if k != "objective"}
        out["objective"] = exact_objective(m, weights)
        return out

    return jax.vmap(one)


def sweep(evaluator, Z, *, chunk_size: int | None = None, devices=None, progress=None) -> dict:
    """Evaluate candidates ``Z (N, 7)`` with an evaluator from :func:`make_evaluator`.

    The candidate axis is split over every local device with
    :func:`jaxkin.sharding.sharded_map` (a 1-D ``Mesh`` and ``NamedSharding``), ``chunk_size``
    candidates per device per step, compiled with the backend's placement options (on the CPU
    without XLA's YNNPACK reduction fusions, three times faster); ``progress(done, N)``, if
    given, is called on the host after each step. Returns a dict of NumPy arrays with leading
    axis ``N``.
    """
    Z = np.asarray(Z)
    if Z.ndim != 2 or Z.shape[1] != N_VARS:
        raise ValueError(f"Z must have shape (N, {N_VARS}), got {Z.shape}")
    if not np.all(np.isfinite(Z)):
        raise ValueError("Z must be finite, got NaN or infinite values")
    options = _backend.compile_options("placement_xla_options")
    return sharded_map(
        evaluator, Z, chunk_size=chunk_size, devices=devices, progress=progress,
        compiler_options=options,
    )  # fmt: skip


def grid(scene: Scene, shape, *, variables=(0, 1, 2, 5), z_fixed=None, lo=None, hi=None):
    """A regular grid over four placement variables (default base x, y, z and the stand-off).

    Args:
        scene: the scene (bounds and the seed's values of the other variables).
        shape: ``(n_a, n_b, n_c, n_d)`` points per variable, spanning the bounds (a yaw or spin
            axis excludes its repeated endpoint ``+π``; one point: the box centre).
        variables: indices into :data:`~jaxkin.painting.placement.VARIABLES` of the four
            gridded variables. Base yaw and spin are pure joint-1 / joint-6 offsets for the UR
            (see :func:`~jaxkin.painting.placement.metrics`), so the default grids stand-off
            instead of yaw.
        z_fixed: ``(7,)`` values of the other variables (default
            :func:`~jaxkin.painting.placement.seed_variables`).
        lo, hi: optional ``(7,)`` bounds overriding :func:`~jaxkin.painting.placement.bounds`.
    Returns:
        ``(prod(shape), 7)`` candidates in C order (the first variable slowest).
    """
    if len(shape) != len(variables) or min(shape) < 1:
        raise ValueError(
            f"shape must hold one positive count per gridded variable {tuple(variables)}, "
            f"got {tuple(shape)}"
        )
    blo, bhi = bounds(scene)
    lo = blo if lo is None else np.asarray(lo, float)
    hi = bhi if hi is None else np.asarray(hi, float)
    axes = []
    for v, n in zip(variables, shape, strict=True):
        if n == 1:
            axes.append(np.array([0.5 * (lo[v] + hi[v])]))
        elif VARIABLES[v] in ("yaw", "spin"):
            axes.append(lo[v] + (hi[v] - lo[v]) * np.arange(n) / n)
        else:
            axes.append(np.linspace(lo[v], hi[v], n))
    mesh = np.meshgrid(*axes, indexing="ij")
    z_fixed = seed_variables(scene) if z_fixed is None else np.asarray(z_fixed, float)
    Z = np.broadcast_to(z_fixed, mesh[0].shape + (N_VARS,)).copy()
    for v, m in zip(variables, mesh, strict=True):
        Z[..., v] = m
    return Z.reshape(-1, N_VARS)


def screen_candidates(scene: Scene, n: int, free, *, seed: int = 0) -> np.ndarray:
    """``(n, 7)`` candidates uniform inside :func:`~jaxkin.painting.placement.bounds` in the
    ``free`` variables (NumPy generator ``seed``), the others at the seed's values
    (:func:`~jaxkin.painting.placement.seed_variables`): the random screen that picks starts."""
    lo, hi = bounds(scene)
    free = np.asarray(free, bool)
    Z = lo + (hi - lo) * np.random.default_rng(seed).uniform(size=(int(n), N_VARS))
    Z[:, ~free] = seed_variables(scene)[~free]
    return Z


def best_starts(scene: Scene, Z, evaluated: dict, n_starts: int) -> np.ndarray:
    """``(n_starts, 7)`` optimiser starts: the seed's placement, then the ``n_starts − 1``
    candidates of ``Z`` with the lowest exact objective, feasible ones first (``evaluated``:
    an evaluator's output over ``Z``, :func:`make_evaluator`)."""
    key = np.where(evaluated["feasible"], evaluated["objective"], np.inf)
    order = np.argsort(key)
    return np.concatenate([seed_variables(scene)[None], np.asarray(Z)[order[: n_starts - 1]]])


# ---------------------------------------------------------------------------------------
# the optimiser: optax Adam, several starts vmapped, the loop one lax.scan
# ---------------------------------------------------------------------------------------


def make_optimiser(
    robot: Robot,
    scene: Scene,
    branch: int,
    *,
    solver: str = "lm",
    free=BASE_ONLY,
    steps: int = 200,
    learning_rate: float = 0.02,
    lo=None,
    hi=None,
    progress=None,
    progress_every: int = 20,
):
    """Build ``run(z_starts (S, 7), weights) -> dict``: projected Adam from ``S`` starts at once.

    The variables are normalised, ``u = (z − lo)/(hi − lo)``; each step takes the gradient of
    the smooth objective (implicit-function gradients through the IK), an optax Adam update
    with a cosine-decay schedule (``learning_rate`` → 5 % of it over ``steps``, in units of the
    box width), and clips ``u`` back into ``[0, 1]`` (projection onto the bounds); the
    variables not ``free`` keep their start values. Non-finite gradients are zeroed. The loop
    is a ``lax.scan``; the starts are vmapped and the whole run is one jitted function.

    ``solver="lm"`` (any arm): each step's path is solved by Levenberg–Marquardt seeded by the
    previous step's path (:func:`~jaxkin.painting.placement.objective_lm`, at most
    :data:`~jaxkin.painting.placement.WARM_IK` iterations); the first from
    :func:`~jaxkin.painting.placement.initial_path` (the closed form on ``branch`` for a UR,
    the planner's LM-alone solve for any other arm). A step whose path did not converge at
    every via-point is never the best iterate. ``solver="closed_form"`` (UR family): the
    closed form on ``branch`` every step (:func:`~jaxkin.painting.placement.objective`).

    ``weights`` is a :class:`~jaxkin.painting.placement.Weights` whose leaves are scalars or
    ``(S,)`` arrays (one weight set per start, e.g. for a Pareto sweep). The starts are sharded
    over every local device (or ``devices``) with :func:`jaxkin.sharding.sharded_map`; results
    are NumPy arrays.

    ``progress``, if given, is a host function ``progress(step, objective)`` called through
    ``jax.debug.callback`` every ``progress_every`` steps for each start (the library does no
    I/O itself; the study prints a progress line from it).

    Returns (from ``run``):
        ``z (S, 7)`` the best iterate of each start (lowest smooth objective), ``objective
        (S,)`` its smooth objective, ``history (steps, S)`` the smooth objective per step,
        ``path (steps, S, 7)`` the iterates; with ``solver="lm"`` also ``q (S, N, n)`` the
        best iterate's joint path, ``converged (S,)`` whether it converged (False only when
        no iterate of that start did) and ``step_converged (steps, S)`` whether each step's
        path converged at every via-point (a step that did not is taken back halfway towards the
        last iterate that did, without an Adam update, and the next warm start is that
        iterate's path).
    Raises:
        ValueError: an unknown ``solver``, the closed form for an arm outside the UR family, a
            ``free`` mask of the wrong shape, ``steps < 1``.
    """
    _check_solver(robot, solver)
    blo, bhi = bounds(scene)
    lo = jnp.asarray(blo if lo is None else lo)
    hi = jnp.asarray(bhi if hi is None else hi)
    free = jnp.asarray(np.asarray(free, bool))
    if free.shape != (N_VARS,):
        raise ValueError(f"free must be a boolean mask of shape ({N_VARS},), got {free.shape}")
    if int(steps) < 1:
        raise ValueError(f"steps must be a positive integer, got {steps}")
    span = hi - lo
    schedule = optax.cosine_decay_schedule(learning_rate, int(steps), alpha=0.05)
    opt = optax.adam(schedule)
    lm = solver == "lm"

    def to_z(u, z_fix):
        return jnp.where(free, lo + span * jnp.clip(u, 0.0, 1.0), z_fix)

    def loss(u, q, z_fix, w):  # -> (f, (q_next, converged))
        z = to_z(u, z_fix)
        if lm:
            return objective_lm(robot, scene, z, q, w)
        return objective(robot, scene, z, branch, w), (q, jnp.asarray(True))

    value_and_grad = jax.value_and_grad(loss, has_aux=True)

    def one_start(z0, q0, w):
        u0 = jnp.clip((z0 - lo) / span, 0.0, 1.0)

        def step(carry, i):
            u, q, state, u_ok, best_u, best_q, best_f = carry
            (f, (q_new, conv)), g = value_and_grad(u, q, z0, w)
            if progress is not None:
                jax.lax.cond(
                    i % int(progress_every) == 0,
                    lambda: jax.debug.callback(progress, i, f),
                    lambda: None,
                )
            g = jnp.where(jnp.isfinite(g) & free, g, 0.0)
            better = jnp.isfinite(f) & conv & (f < best_f)
            best_u = jnp.where(better, u, best_u)
            best_q = jnp.where(better, q_new, best_q)
            best_f = jnp.where(better, f, best_f)
            upd, state_new = opt.update(g, state, u)
            u_new = jnp.clip(optax.apply_updates(u, upd), 0.0, 1.0)
            # a step whose path did not converge is taken back halfway towards the last
            # iterate that did (no Adam update), and the warm start stays that iterate's path
            state = jax.tree_util.tree_map(lambda a, b: jnp.where(conv, a, b), state_new, state)
            u_next = jnp.where(conv, u_new, 0.5 * (u + u_ok))
            u_ok = jnp.where(conv, u, u_ok)
            q_next = jnp.where(conv, q_new, q)
            carry = (u_next, q_next, state, u_ok, best_u, best_q, best_f)
            return carry, (f, to_z(u_next, z0), conv)

        inf = jnp.asarray(jnp.inf, u0.dtype)
        init = (u0, q0, opt.init(u0), u0, u0, q0, inf)
        steps_ = jnp.arange(int(steps))
        (u, q, _, _, best_u, best_q, best_f), (hist, path, ok) = jax.lax.scan(step, init, steps_)
        f_last, (q_last, conv) = loss(u, q, z0, w)  # the final iterate may be the best
        better = jnp.isfinite(f_last) & conv & (f_last < best_f)
        best_u = jnp.where(better, u, best_u)
        best_q = jnp.where(better, q_last, best_q)
        best_f = jnp.where(better, f_last, best_f)
        out = dict(z=to_z(best_u, z0), objective=best_f, history=hist, path=path)
        if lm:
            out.update(q=best_q, converged=jnp.isfinite(best_f), step_converged=ok)
        return out

    batched = jax.jit(jax.vmap(one_start))
    start_paths = jax.jit(jax.vmap(lambda z: initial_path(robot, scene, z, branch)))

    def run(z_starts, weights: Weights = _DEFAULT_WEIGHTS, *, devices=None):
        z_starts = _check_variables(z_starts, "z_starts")
        if z_starts.ndim != 2:
            raise ValueError(f"z_starts must have shape (S, {N_VARS}), got {z_starts.shape}")
        S = z_starts.shape[0]
        w = jax.tree_util.tree_map(
            lambda x: np.broadcast_to(np.asarray(x, z_starts.dtype), (S,)), weights
        )
        # the first paths (LM: the warm start of the first step; closed form: a placeholder)
        if lm:
            q0 = np.asarray(start_paths(z_starts))
        else:
            q0 = np.zeros((S, scene.n_samples, robot.n_joints), z_starts.dtype)
        # the starts are independent: shard them over every local device
        out = sharded_map(batched, np.asarray(z_starts), q0, w, devices=devices)
        out["history"] = np.swapaxes(out["history"], 0, 1)
        out["path"] = np.swapaxes(out["path"], 0, 1)
        if lm:
            out["step_converged"] = np.swapaxes(out["step_converged"], 0, 1)
        return out

    run.batched = batched
    run.start_paths = start_paths
    return run


__all__ = [
    "SOLVERS",
    "SWEEP_FIELDS",
    "best_starts",
    "grid",
    "make_evaluator",
    "make_optimiser",
    "screen_candidates",
    "sweep",
]
