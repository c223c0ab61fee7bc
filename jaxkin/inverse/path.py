"""IK of an ordered path of targets: one branch, unwrapped, every via-point at once."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.angles import unwrap
from jaxkin.inverse._common import _check_q_like, _check_robot, _check_target, _jit, _n_joints
from jaxkin.inverse.closed_form import BRANCH_LABELS, _analytic_core
from jaxkin.inverse.lm import _MODES, IKConfig, _check_spin_weight, _ik_jit
from jaxkin.robot import Robot

# ---------------------------------------------------------------------------------------
# paths
# ---------------------------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PathResult:
    """Output of :func:`ik_path` (a pytree).

    Attributes:
        q: ``(N, n)`` joint path [rad or m], one arm branch (UR family), unwrapped (no 2π
            jumps), in limits.
        converged: ``(N,)`` bool per via-point.
        pos_err: ``(N,)`` [m]; rot_err: ``(N,)`` [rad] (axis mode: angle between tool axes).
        max_step: ``()`` largest ``|q[k+1] − q[k]|`` over joints and via-points [rad] (0 for
            a single via-point).
        branch: ``()`` int32 index into :data:`BRANCH_LABELS` of the branch used (−1 if none).
        sigma_min: ``(N,)``; singular: ``(N,)`` bool — as in :class:`IKResult`.
    """

    q: jax.Array
    converged: jax.Array
    pos_err: jax.Array
    rot_err: jax.Array
    max_step: jax.Array
    branch: jax.Array
    sigma_min: jax.Array
    singular: jax.Array

    @property
    def branch_label(self) -> str:
        """The branch as a label (concrete results only)."""
        k = int(self.branch)
        return BRANCH_LABELS[k] if k >= 0 else "none"


def ik_path(
    robot: Robot,
    T_targets,
    *,
    T_world_base=None,
    mode: str = "axis",
    q_start=None,
    config: IKConfig = IKConfig(),  # noqa: B008
    q_ref=None,
    spin_weight=0.0,
    branch: int | None = None,
) -> PathResult:
    """Solve an ordered sequence of targets as one usable joint path, all via-points at once.

    UR family: the closed form gives every via-point's 8 solutions; each branch is unwrapped
    along the path and the branch is chosen once for the whole path — the given ``branch``, or
    among the branches valid at every via-point the one whose first configuration is closest to
    ``q_start`` (when given), else the one with the smallest maximum joint step. Its (unwrapped)
    solutions seed :func:`ik` in the requested mode; the result is unwrapped again and its
    largest joint step reported. Other robots: every via-point is seeded with ``q_start``.

    In axis mode the spin about the tool axis is free: with ``q_ref=None`` each via-point stays
    at the configuration nearest its seed (the target's own spin); pass ``q_ref`` (``(n,)`` or
    ``(N, n)``, e.g. a comfortable configuration) and/or ``spin_weight`` to use the freedom (see
    :func:`ik`).

    Args:
        robot: the arm.
        T_targets: ``(N, 4, 4)`` tool poses in the world, in path order.
        T_world_base: optional ``(4, 4)`` base pose.
        mode: ``"axis"`` (default: position + tool axis) or ``"pose"``.
        q_start: optional ``(n,)`` configuration the path should start near (required for a
            non-UR robot).
        config, q_ref, spin_weight: passed to :func:`ik`.
        branch: force a branch index (0..7) instead of choosing one.
    Returns:
        :class:`PathResult`. Differentiable like :func:`ik` (the branch choice is discrete).
    Raises:
        ValueError: as :func:`ik`; also zero targets (one is a valid path), a ``branch``
            outside 0..7, ``T_world_base`` other than ``(4, 4)``, ``q_ref`` other than ``(n,)``
            or ``(N, n)``.
    """
    _check_robot(robot)
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
    if not isinstance(config, IKConfig):
        raise ValueError(f"config must be an IKConfig, got {type(config).__name__}")
    T_targets = _check_target(T_targets, "T_targets")
    if T_targets.ndim != 3:
        raise ValueError(f"T_targets must have shape (N, 4, 4), got {tuple(T_targets.shape)}")
    if T_targets.shape[0] == 0:
        raise ValueError("T_targets must hold at least one pose, got shape (0, 4, 4)")
    n = T_targets.shape[0]
    n_joints = _n_joints(robot)
    dtype = T_targets.dtype
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    if q_start is not None:
        q_start = _check_q_like(q_start, "q_start", dtype, n_joints)
        if q_start.shape != (n_joints,):
            raise ValueError(f"q_start must have shape ({n_joints},), got {q_start.shape}")
    if branch is not None and (
        isinstance(branch, bool) or not isinstance(branch, int | np.integer) or not 0 <= branch < 8
    ):
        raise ValueError(f"branch must be an int in 0..7, got {branch!r}")
    if robot.family != "ur" and q_start is None:
        raise ValueError("ik_path needs q_start for a non-UR robot (no closed-form seeds)")
    if T_world_base is not None:
        T_world_base = _check_target(T_world_base, "T_world_base").astype(dtype)
        if T_world_base.shape != (4, 4):
            raise ValueError(f"T_world_base must have shape (4, 4), got {T_world_base.shape}")
    if q_ref is not None:
        q_ref = _check_q_like(q_ref, "q_ref", dtype, n_joints)
        if q_ref.shape not in ((n_joints,), (n, n_joints)):
            raise ValueError(
                f"q_ref must have shape ({n_joints},) or ({n}, {n_joints}) for {n} targets, "
                f"got {q_ref.shape}"
            )
    return _ik_path_jit(
        robot,
        T_targets,
        T_world_base,
        q_start,
        config,
        q_ref,
        _check_spin_weight(spin_weight, dtype),
        mode,
        None if branch is None else int(branch),
    )


@_jit(static_argnames=("mode", "branch"))
def _ik_path_jit(robot, T_targets, T_world_base, q_start, config, q_ref, spin_weight, mode, branch):
    if robot.family == "ur":
        q_all, valid, _ = _analytic_core(robot, T_targets, T_world_base, None, 0.0, False)
        near = 0.5 * (robot.q_min + robot.q_max) if q_start is None else q_start
        paths = jax.vmap(
            lambda q, near, lo, hi: unwrap(q, 0, near, q_min=lo, q_max=hi), (1, None, None, None)
        )(q_all, near, robot.q_min, robot.q_max)  # (8, N, 6)
        ok = jnp.all(valid, axis=0) & jnp.all(
            (paths >= robot.q_min) & (paths <= robot.q_max), axis=(1, 2)
        )
        steps = jnp.max(jnp.abs(jnp.diff(paths, axis=1)), axis=(1, 2), initial=0.0)
        if branch is not None:
            k = jnp.asarray(branch, jnp.int32)
        else:
            key = steps if q_start is None else jnp.sum((paths[:, 0] - q_start) ** 2, -1)
            n_valid = jnp.sum(valid, axis=0)
            score = jnp.where(ok, key, 1e20 - n_valid)
            k = jnp.argmin(score).astype(jnp.int32)
        seed = paths[k]
    else:
        seed = jnp.broadcast_to(q_start, T_targets.shape[:-2] + q_start.shape[-1:])
        k = jnp.asarray(-1, jnp.int32)
    res = _ik_jit(
        robot, T_targets, seed, T_world_base, config, q_ref, spin_weight, None, mode, False, 0
    )
    # ik stays next to its seeds; the unwrapping only matters for the joint-step report
    max_step = jnp.max(jnp.abs(jnp.diff(res.q, axis=0)), initial=0.0)
    return PathResult(
        q=res.q,
        converged=res.converged,
        pos_err=res.pos_err,
        rot_err=res.rot_err,
        max_step=max_step,
        branch=k,
        sigma_min=res.sigma_min,
        singular=res.singular,
    )
