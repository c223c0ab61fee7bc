r"""Differentiable placement: the metrics and objective of a robot base placement and door offset.

Decision variables
------------------
One placement is a vector ``z`` of :data:`N_VARS` = 7 numbers, in the order of
:data:`VARIABLES`:

==========  =====  ===============================================================
``x, y, z``  [m]    robot base position in the world (the conveyor runs along world x)
``yaw``      [rad]  base rotation about world z (pitch and roll stay zero)
``x0``       [m]    door offset: door-local origin at ``x0 + v·t`` (``t = 0``: spray opens)
``standoff`` [m]    nominal nozzle distance from the door, inside the scene's band
``spin``     [rad]  tool rotation about the nozzle axis, constant along the path (the spray
                    is axisymmetric, so this is free; ``0``: tool x along world x)
==========  =====  ===============================================================

For a UR arm, base yaw and tool spin are pure offsets of joints 1 and 6 (they rotate the target
about the base axis and the nozzle axis), so every metric except the joint-limit margin is
invariant to them, and along the conveyor only ``x − x0`` matters: :data:`EFFECTIVE` (base x,
y, z and the stand-off) are the variables that change the motion.
A boolean ``free`` mask chooses which of them an optimiser moves (the others keep the seed's
values; :func:`jaxkin.painting.optimiser.make_optimiser`); bounds come from the scene
(:func:`bounds`).

The path of a placement
-----------------------
The 301 tool targets come from :func:`jaxkin.painting.task.tool_targets` (door, triangle,
timing law);
the joint path is the UR closed form on one fixed branch (static, see
:data:`jaxkin.inverse.BRANCH_LABELS`; :func:`jaxkin.inverse.ik_analytic_branch`), unwrapped
along the path (:func:`jaxkin.angles.unwrap`).
Its dependence on ``z`` is attached by the **implicit function theorem**: with the residual
``r(q, z) = pose_error(fk(q; z), T(z))`` and the converged ``q*`` (no gradient),
``q(z) = q* + J(q*)⁻¹·r(q*, z)`` with the Jacobian held constant. Its value is ``q*`` (plus one
Newton correction of size ``|r| ≈ 1e-15``) and its derivative is exactly
``dq/dz = −(∂r/∂q)⁻¹·∂r/∂z`` at the solution — no iterations are unrolled and nothing is
finite-differenced. (``∂r/∂q = −J`` at zero error: the ``so3_log`` Jacobian is the identity
there.)

Metrics (:func:`metrics`)
-------------------------
* **manipulability margin** — ``min`` over the path of the *normalised singularity factors*
  of the UR's ``det J = a2·a3·sin θ3·sin θ5·s(θ2, θ3, θ4)`` (:mod:`jaxkin.singularity`):
  ``|sin θ5|`` (wrist), ``|sin θ3|`` (elbow) and ``|s| / (|a2| + |a3| + d5)`` (shoulder), each in
  ``[0, 1]``. Why this measure: it is unit-free and does not depend on the tool offset or the
  base pose (σ-based measures of the mixed-unit 6×6 Jacobian do), it is exactly zero on each of
  the three singular families and nowhere else, and taking the minimum of the three factors
  (rather than their product, the normalised Yoshikawa measure, also reported) does not let a
  healthy elbow hide a wrist about to flip. It is cheap (three closed forms per via-point),
  which matters for the 100 000-candidate sweep.
* **peak joint-velocity ratio** ``max_{j,t} |q̇ⱼ(t)| / q̇ⱼ,max`` from the interpolating cubic
  spline of the joint path (natural end conditions, velocities at the via-points:
  :func:`jaxkin.trajectory.natural_spline_derivatives`), not from finite differences.
* **feasibility margins** (feasible iff all ``≥ 0``): reach (the closed form's three
  existence arguments, ``1 − max|·|``), joint limits [rad], peak velocity ``1 − ratio``, torque
  ``1 − max |τⱼ|/τⱼ,max`` (full inverse dynamics with the spline's q̇, q̈, the scene's
  payload; the three from :func:`jaxkin.limits.limit_margins`), clearance of every link
  capsule to the door plane and the floor minus the scene's margin [m]
  (:func:`jaxkin.clearance.capsule_plane_clearance`), stand-off inside its band [m], and the
  IK residual (reported).

Exact values use ``min``/``max``. The optimiser uses smooth surrogates:
``softmin_τ(x) = −τ·log Σ exp(−x/τ)`` and ``softmax_τ(x) = τ·log Σ exp(x/τ)`` (log-sum-exp),
conservative (``softmin ≤ min``, ``softmax ≥ max``, gap ``≤ τ·log n``), at temperatures
:data:`TEMPERATURES` in each metric's units; :func:`metrics` returns both.

Objective
---------
``f(z) = −w_m·margin + w_v·peak_ratio + ρ·Σ_c relu(−g_c / s_c)²`` (smooth surrogates, penalty
on each margin ``g_c`` with scale ``s_c``); the exact objective swaps in the exact values.
The search over placements (gradient optimiser, grids, sharded sweeps) is
:mod:`jaxkin.painting.optimiser`.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import lie
from jaxkin.angles import unwrap
from jaxkin.clearance import capsule_plane_clearance
from jaxkin.inverse import IKConfig, ik, ik_analytic_branch
from jaxkin.kinematics import fk, fk_points, jacobian, manipulability
from jaxkin.limits import limit_margins
from jaxkin.painting import task
from jaxkin.painting.planner import comfort_configuration, solve_via_points_lm
from jaxkin.painting.scene import Scene, at_placement
from jaxkin.robot import Robot
from jaxkin.singularity import singularity_factors
from jaxkin.trajectory import natural_spline_derivatives

VARIABLES: tuple[str, ...] = ("x", "y", "z", "yaw", "x0", "standoff", "spin")
N_VARS = len(VARIABLES)
#: the base-only variables (x, y, z, yaw): what the exhaustive sweep grids over
BASE_ONLY = np.array([True, True, True, True, False, False, False])
#: every variable free
ALL_FREE = np.ones(N_VARS, dtype=bool)
#: base x, y, z and the stand-off: the variables that matter for a UR (yaw and spin are pure
#: joint-1 / joint-6 offsets, and only base x − door offset x0 matters along the conveyor)
EFFECTIVE = np.array([True, True, True, False, False, True, False])
#: what the studies optimise: the base placement (y, z, yaw) and the door offset x0 (the
#: trigger time, which a cell can retune per job), with the base x held where it is bolted
#: (along the conveyor only x − x0 matters, so x0 spans the same motions), and the stand-off
PLACEMENT = np.array([False, True, True, True, True, True, False])
#: the closed-form branch the studies use (:data:`jaxkin.inverse.BRANCH_LABELS`): shoulder+,
#: wrist−, elbow− (the best of the eight in a random screen of the default scene)
DEFAULT_BRANCH = 3

#: margins (feasible iff ≥ 0), in the order of the penalty scales below
MARGINS: tuple[str, ...] = ("reach", "joint_limits", "velocity", "torque", "clearance", "standoff")
#: penalty scale of each margin (its unit: 1, rad, 1, 1, m, m)
MARGIN_SCALES = np.array([0.05, 0.1, 0.1, 0.1, 0.01, 0.01])
#: soft-min / soft-max temperatures, in each quantity's unit
TEMPERATURES = {
    "manipulability": 0.005,
    "velocity": 0.005,
    "reach": 0.005,
    "joint_limits": 0.01,
    "torque": 0.005,
    "clearance": 0.001,
}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Weights:
    """Objective weights (pytree leaves, so they can be vmapped for a Pareto sweep).

    Attributes:
        manipulability: ``w_m`` on the manipulability margin (maximised).
        velocity: ``w_v`` on the peak joint-velocity ratio (minimised).
        penalty: ``ρ`` on the squared scaled margin violations.
    """

    manipulability: float | jax.Array = 1.0
    velocity: float | jax.Array = 1.0
    penalty: float | jax.Array = 100.0


# ---------------------------------------------------------------------------------------
# variables, bounds, poses
# ---------------------------------------------------------------------------------------


def bounds(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds ``(lo (7,), hi (7,))`` of the decision variables, from the scene.

    Base x ±0.6 m around the scene's base; base y from ``door_y − 1.2`` (beyond reach) to
    ``door_y − 0.15`` m (the base column clear of the door); base z from 0.1 m above the floor
    to 0.4 m; yaw and spin ±π; the door offset within ``±0.45`` m of the seed's centred
    ``−v·T/2``; the stand-off inside the scene's band.
    """
    bx = float(np.asarray(scene.base_xyz)[0])
    x0c = -scene.direction * float(scene.conveyor_speed) * scene.T / 2
    lo = [bx - 0.6, scene.door_y - 1.2, scene.floor_z + 0.1, -math.pi, x0c - 0.45]
    hi = [bx + 0.6, scene.door_y - 0.15, 0.4, math.pi, x0c + 0.45]
    lo += [scene.standoff_min, -math.pi]
    hi += [scene.standoff_max, math.pi]
    return np.asarray(lo, float), np.asarray(hi, float)


def seed_variables(scene: Scene, spin: float = 0.0) -> np.ndarray:
    """The scene's (the seed's manual) placement as ``z (7,)``: base pose, ``x0``, nominal
    stand-off, and ``spin`` [rad]."""
    xyz = np.asarray(scene.base_xyz, float)
    return np.array(
        [*xyz, float(scene.base_yaw), float(scene.x0), float(scene.standoff_nominal), spin]
    )


def apply(scene: Scene, z) -> Scene:
    """The scene with placement ``z (7,)`` applied (:func:`jaxkin.painting.scene.at_placement`):
    base position ``z[:3]`` [m], yaw ``z[3]`` [rad], door offset ``x0 = z[4]`` [m] and nominal
    stand-off ``z[5]`` [m] (the spin ``z[6]`` is no scene value: the plan holds the spin of an
    axisymmetric nozzle itself); no placement file (``placement_file`` None).

    Raises:
        ValueError: ``z`` not 7 finite numbers, or a stand-off outside the scene's band.
    """
    z = np.asarray(z, float)
    if z.shape != (N_VARS,) or not np.all(np.isfinite(z)):
        raise ValueError(f"z must be {N_VARS} finite numbers {VARIABLES}, got {z.tolist()}")
    return at_placement(scene, z[:6])


def _check_variables(z, name: str = "z") -> jax.Array:
    """Validate placement variables: floating ``(..., 7)``, finite when concrete."""
    z = jnp.asarray(z)
    if not jnp.issubdtype(z.dtype, jnp.floating):
        z = z.astype(jnp.zeros(()).dtype)
    if z.ndim < 1 or z.shape[-1] != N_VARS:
        raise ValueError(f"{name} must have shape (..., {N_VARS}) {VARIABLES}, got {z.shape}")
    if not isinstance(z, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(z))):
        raise ValueError(f"{name} must be finite, got NaN or infinite values")
    return z


def _T_world_base(scene: Scene, z: jax.Array) -> jax.Array:
    """``(4, 4)`` base pose in the world of one placement ``z (7,)`` (translation, yaw)."""
    return task.base_pose(scene, z[:3], z[3])


def _T_world_tool(scene: Scene, z: jax.Array) -> jax.Array:
    """``(N, 4, 4)`` world tool targets of one placement ``z (7,)`` (door offset, stand-off,
    spin about the nozzle)."""
    return task.tool_targets(scene, x0=z[4], standoff=z[5], spin=z[6]).astype(z.dtype)


# ---------------------------------------------------------------------------------------
# the joint path: one closed-form branch, unwrapped, with implicit-function gradients
# ---------------------------------------------------------------------------------------


def solve_path(robot: Robot, scene: Scene, z: jax.Array, branch: int, *, implicit: bool = True):
    """Joint path of one placement on one closed-form branch.

    Args:
        robot: a UR-family arm (the scene's robot, :func:`jaxkin.painting.scene.robot_for`).
        scene: the painting scene.
        z: ``(7,)`` placement variables.
        branch: static closed-form branch, ``0..7`` (:data:`jaxkin.inverse.BRANCH_LABELS`).
        implicit: attach implicit-function gradients (see the module docstring); ``False``
            returns the closed-form values only (no gradient through ``q``; for sweeps).
    Returns:
        ``(q (N, 6) [rad], reach (N, 3))``: the unwrapped path and the closed form's three
        existence arguments per via-point (:func:`jaxkin.inverse.ik_analytic_branch`'s
        ``reach``; the path exists iff every ``|reach| ≤ 1``).
    """
    if not 0 <= int(branch) < 8:
        raise ValueError(f"branch must be an integer in [0, 8), got {branch!r}")
    Tb = _T_world_base(scene, z)
    T_world_tool = _T_world_tool(scene, z)
    # the closed form's angles carry no gradient (it is attached below); its existence
    # arguments depend on z directly (differentiable)
    q_branch, _, reach = ik_analytic_branch(
        robot, T_world_tool, int(branch), Tb, verify=False, return_reach=True
    )
    # continuous along the path, each joint's mean in [−π, π)
    q_star = unwrap(jax.lax.stop_gradient(q_branch), axis=-2, reference=0.0, anchor="mean")
    if not implicit:
        return q_star, reach
    q_star = jax.lax.stop_gradient(q_star)
    r = lie.pose_error(fk(robot, q_star, Tb), T_world_tool)  # (N, 6), ≈ 0 where reachable
    J = jax.lax.stop_gradient(jacobian(robot, q_star, Tb))
    ok = jnp.all(jnp.abs(reach) <= 1.0, axis=-1) & (jnp.abs(jnp.linalg.det(J)) > 1e-12)
    J = jnp.where(ok[:, None, None], J, jnp.eye(6, dtype=J.dtype))
    dq = jnp.linalg.solve(J, jnp.where(ok[:, None], r, 0.0)[..., None])[..., 0]
    return q_star + dq, reach


#: LM settings of the optimiser's warm-started path solve: the previous step's path is a small
#: step from the new one, so a few iterations (a UR: 1–3; a redundant arm's constrained steps:
#: 5–12 for a step of 0.1–3 % of the box) reach tolerances (1e-12 m / rad) that leave a UR's
#: path within rounding of the closed form
WARM_IK = IKConfig(max_iters=20, pos_tol=1e-12, rot_tol=1e-12)
#: LM settings of a path solved once (a sweep candidate, the final evaluation of an optimum)
PATH_IK = IKConfig(max_iters=60, pos_tol=1e-12, rot_tol=1e-12)


def solve_path_lm(
    robot: Robot, scene: Scene, z: jax.Array, q_warm: jax.Array, *, config=WARM_IK, follow=False
):
    """Joint path of one placement by batched Levenberg–Marquardt, seeded by ``q_warm``.

    All via-points in one :func:`jaxkin.ik` call, each seeded by its row of ``q_warm`` (the
    previous optimiser step's path, or :func:`initial_path`). A UR-family arm is solved in
    pose mode (the targets' spin, like :func:`solve_path`'s closed form, which it then equals
    to the tolerances). Any other arm in axis mode (nozzle position and axis), its free motions
    (the spin about the nozzle, a 7th joint's self-motion) resolved towards a reference:

    * ``follow=False`` — the planner's law (:func:`jaxkin.painting.planner.solve_via_points_lm`):
      the first via-point nearest the comfortable configuration
      (:func:`jaxkin.painting.planner.comfort_configuration`), every via-point nearest that
      first solution — a function of the targets, what ``jaxkin paint`` plans;
    * ``follow=True`` — every via-point nearest its own warm start (the least joint motion
      from the previous step: the optimiser's continuation of the self-motion; the
      constrained steps converge in a few iterations because the reference is near).

    Gradients with respect to ``z`` are :func:`jaxkin.ik`'s implicit-function ones (none flow
    into ``q_warm``); via-points that did not converge get none.

    Args:
        robot: any arm (the scene's robot, :func:`jaxkin.painting.scene.robot_for`).
        scene: the painting scene.
        z: ``(7,)`` placement variables.
        q_warm: ``(N, n)`` seeds [rad or m], one per via-point.
        config: :class:`jaxkin.IKConfig` (default :data:`WARM_IK`).
        follow: static, see above (no effect on a UR-family arm).
    Returns:
        ``(q (N, n), converged (N,) bool)``.
    """
    Tb = _T_world_base(scene, z)
    T = _T_world_tool(scene, z)
    q_warm = jax.lax.stop_gradient(q_warm)
    if robot.family == "ur":
        res = ik(robot, T, q_warm, T_world_base=Tb, config=config)
        return res.q, res.converged
    mode = "axis"
    if follow:
        res = ik(robot, T, q_warm, T_world_base=Tb, mode=mode, q_ref=q_warm, config=config)
        return res.q, res.converged
    ref = comfort_configuration(robot)
    first = ik(robot, T[0], q_warm[0], T_world_base=Tb, mode=mode, q_ref=ref, config=config)
    res = ik(robot, T, q_warm, T_world_base=Tb, mode=mode, q_ref=first.q, config=config)
    return res.q, res.converged & first.converged


def initial_path(robot: Robot, scene: Scene, z: jax.Array, branch: int = DEFAULT_BRANCH):
    """A first joint path ``(N, n)`` [rad or m] of one placement, to seed :func:`solve_path_lm`:
    the closed form on ``branch`` for a UR-family arm (:func:`solve_path`), the planner's
    LM-alone solve (:func:`jaxkin.painting.planner.solve_via_points_lm`) for any other."""
    if robot.family == "ur":
        return solve_path(robot, scene, z, branch, implicit=False)[0]
    return solve_via_points_lm(robot, _T_world_tool(scene, z), _T_world_base(scene, z))["q"]


# ---------------------------------------------------------------------------------------
# metrics
# ---------------------------------------------------------------------------------------


def _smooth_min(x: jax.Array, tau: float) -> jax.Array:
    """``−τ·log Σ exp(−x/τ)`` over all elements: a smooth lower bound of ``min x``."""
    return -tau * jax.nn.logsumexp(-x.ravel() / tau)


def _smooth_max(x: jax.Array, tau: float) -> jax.Array:
    """``τ·log Σ exp(x/τ)`` over all elements: a smooth upper bound of ``max x``."""
    return tau * jax.nn.logsumexp(x.ravel() / tau)


def _manipulability_factors(robot: Robot, q: jax.Array, Tb: jax.Array) -> jax.Array:
    """``(N, k)`` factors whose minimum is the manipulability margin: the UR family's three
    normalised det-J factors (wrist, elbow, shoulder), any other arm's least singular value of
    the tool Jacobian (``k = 1``; the quantity of the plan's ``singularity`` check)."""
    if robot.family != "ur":
        return manipulability(robot, q, Tb, measure="min_singular")[:, None]
    wrist, elbow, shoulder = singularity_factors(robot, q)
    a2, a3, d5 = jnp.abs(robot.a[1]), jnp.abs(robot.a[2]), jnp.abs(robot.d[4])
    return jnp.stack([jnp.abs(wrist), jnp.abs(elbow), jnp.abs(shoulder) / (a2 + a3 + d5)], -1)


def _path_quantities(robot: Robot, scene: Scene, z, q, reach_m):
    """The raw per-via-point arrays behind every metric of one placement with path ``q``."""
    Tb = _T_world_base(scene, z)
    qd, qdd = natural_spline_derivatives(q, scene.dt)
    factors = _manipulability_factors(robot, q, Tb)
    limits = limit_margins(
        robot, q, qd, qdd, T_world_base=Tb, q_margin=scene.q_margin, axis=()
    )  # per via-point; torques by inverse dynamics with the spline's q̇, q̈
    # link capsules (frame origins, then flange → nozzle) to the door plane and the floor
    chain = fk_points(robot, q, Tb)  # (N, n + 2, 3)
    radii = jnp.asarray(scene.link_radii, q.dtype)
    planes = task.obstacle_planes(scene, q.dtype)
    clear = capsule_plane_clearance(chain, radii, planes) - scene.margin  # (N, n + 1, 2)
    stand = jnp.stack([z[5] - scene.standoff_min, scene.standoff_max - z[5]])
    return dict(
        q=q, Tb=Tb, factors=factors, vel=limits["velocity"]["ratio"],
        torque=limits["torque"]["ratio"], lim=limits["position"]["margin"], clear=clear,
        reach=reach_m, standoff=stand, nozzle=chain[:, -1],
    )  # fmt: skip


def _yoshikawa(robot: Robot, P: dict) -> jax.Array:
    """Least normalised Yoshikawa measure along the path (UR: the product of the three
    factors; any other arm: ``sqrt(det(J·Jᵀ))``, unnormalised)."""
    if robot.family == "ur":
        return jnp.min(jnp.prod(P["factors"], axis=-1))
    return jnp.min(manipulability(robot, P["q"], P["Tb"]))


def _metrics_of(robot: Robot, scene: Scene, z, P: dict) -> dict:
    """:func:`metrics`' dict from :func:`_path_quantities`' arrays."""
    t = TEMPERATURES
    peak = jnp.max(P["vel"])
    peak_s = _smooth_max(P["vel"], t["velocity"])
    exact = jnp.stack(
        [
            jnp.min(P["reach"]),
            jnp.min(P["lim"]),
            1.0 - peak,
            1.0 - jnp.max(P["torque"]),
            jnp.min(P["clear"]),
            jnp.min(P["standoff"]),
        ]
    )
    smooth = jnp.stack(
        [
            _smooth_min(P["reach"], t["reach"]),
            _smooth_min(P["lim"], t["joint_limits"]),
            1.0 - peak_s,
            1.0 - _smooth_max(P["torque"], t["torque"]),
            _smooth_min(P["clear"], t["clearance"]),
            jnp.min(P["standoff"]),
        ]
    )
    T_target = _T_world_tool(scene, z)
    res = jnp.max(jnp.linalg.norm(P["nozzle"] - T_target[..., :3, 3], axis=-1))
    return dict(
        manipulability=jnp.min(P["factors"]),
        manipulability_smooth=_smooth_min(P["factors"], t["manipulability"]),
        yoshikawa=_yoshikawa(robot, P),
        peak_velocity=peak,
        peak_velocity_smooth=peak_s,
        margins=exact,
        margins_smooth=smooth,
        feasible=jnp.all(exact >= 0.0) & (res <= scene.tracking_tol),
        ik_residual=res,
    )


def metrics(robot: Robot, scene: Scene, z, branch: int, *, implicit: bool = True) -> dict:
    """Every metric of one placement, exact and smooth, its path by the UR closed form.

    Args:
        robot: a UR-family arm with the scene's tool and payload
            (:func:`jaxkin.painting.scene.robot_for`).
        scene: the painting scene.
        z: ``(7,)`` placement variables (:data:`VARIABLES`).
        branch: static closed-form branch ``0..7``.
        implicit: implicit-function gradients through the IK (needed for ``grad``).
    Returns:
        A dict of scalars: ``manipulability`` (exact margin, dimensionless),
        ``manipulability_smooth``, ``yoshikawa`` (min over the path of ``|det J|`` normalised
        by ``|a2·a3|·(|a2|+|a3|+d5)``), ``peak_velocity`` (ratio), ``peak_velocity_smooth``,
        ``margins`` / ``margins_smooth`` ``(6,)`` in :data:`MARGINS` order (units 1, rad, 1, 1,
        m, m), ``feasible`` (bool: every exact margin ≥ 0), ``ik_residual`` [m] (max position
        error of the path vs its targets).
    """
    q, reach = solve_path(robot, scene, z, branch, implicit=implicit)
    P = _path_quantities(robot, scene, z, q, 1.0 - jnp.abs(reach))
    return _metrics_of(robot, scene, z, P)


def metrics_lm(robot: Robot, scene: Scene, z, q_warm, *, config=WARM_IK, follow=False) -> dict:
    """Every metric of one placement, its path by LM (:func:`solve_path_lm`) from ``q_warm``.

    Any arm. The keys of :func:`metrics`, and ``q (N, n)`` (the path, the next call's warm
    start) and ``converged`` (bool: every via-point converged; ``feasible`` requires it).
    Differences from the closed-form metrics: the ``reach`` margin is ``+1`` where a
    via-point converged and ``−1`` where it did not (no gradient; there are no existence
    arguments without the closed form); for an arm outside the UR family ``manipulability`` is
    the least singular value of the tool Jacobian along the path (the plan's ``singularity``
    check) and ``yoshikawa`` the least ``sqrt(det(J·Jᵀ))``.

    Args:
        robot: any arm with the scene's tool and payload.
        scene: the painting scene.
        z: ``(7,)`` placement variables.
        q_warm: ``(N, n)`` seeds of the path (:func:`initial_path`, or the previous step's
            ``q``).
        config: :class:`jaxkin.IKConfig` of the solve (default :data:`WARM_IK`).
        follow: static; the redundancy law of :func:`solve_path_lm`.
    """
    q, conv = solve_path_lm(robot, scene, z, q_warm, config=config, follow=follow)
    reach = jnp.where(conv, 1.0, -1.0).astype(q.dtype)[:, None]
    P = _path_quantities(robot, scene, z, q, reach)
    m = _metrics_of(robot, scene, z, P)
    ok = jnp.all(conv)
    return {**m, "feasible": m["feasible"] & ok, "converged": ok, "q": q}


def _combine(m, v, margins, w: Weights):
    scales = jnp.asarray(MARGIN_SCALES, margins.dtype)
    viol = jnp.maximum(-margins / scales, 0.0)
    return -w.manipulability * m + w.velocity * v + w.penalty * jnp.sum(viol**2)


def objective(robot: Robot, scene: Scene, z, branch: int, weights: Weights = Weights()):
    """Smooth objective (to minimise) of one placement ``z (7,)`` → scalar.

    ``−w_m·softmin(margin) + w_v·softmax(peak ratio) + ρ·Σ relu(−g_c/s_c)²`` with the smooth
    margins ``g_c`` and :data:`MARGIN_SCALES` ``s_c``. Differentiable in ``z`` (and in the
    weights); gradients through the IK by the implicit function theorem.
    """
    m = metrics(robot, scene, z, branch)
    smooth = (m["manipulability_smooth"], m["peak_velocity_smooth"], m["margins_smooth"])
    return _combine(*smooth, weights)


def objective_lm(robot: Robot, scene: Scene, z, q_warm, weights: Weights = Weights()):
    """:func:`objective` with the path by LM from ``q_warm`` (:func:`metrics_lm`, any arm; the
    free motions of a redundant arm follow the warm start, ``follow=True``).

    Returns ``(f, (q (N, n), converged))``: the smooth objective (a scalar; ``+ρ·(1/s)²`` per
    unconverged via-point through the reach margin) and the path with its flag, the warm start
    of the next step (``jax.value_and_grad(..., has_aux=True)``).
    """
    m = metrics_lm(robot, scene, z, q_warm, follow=True)
    smooth = (m["manipulability_smooth"], m["peak_velocity_smooth"], m["margins_smooth"])
    return _combine(*smooth, weights), (m["q"], m["converged"])


def exact_objective(m: dict, weights: Weights = Weights()):
    """The objective with the exact (min/max) values of a :func:`metrics` dict."""
    return _combine(m["manipulability"], m["peak_velocity"], m["margins"], weights)


__all__ = [
    "ALL_FREE",
    "BASE_ONLY",
    "DEFAULT_BRANCH",
    "EFFECTIVE",
    "MARGINS",
    "MARGIN_SCALES",
    "N_VARS",
    "TEMPERATURES",
    "VARIABLES",
    "Weights",
    "bounds",
    "PATH_IK",
    "PLACEMENT",
    "WARM_IK",
    "apply",
    "exact_objective",
    "initial_path",
    "metrics",
    "metrics_lm",
    "objective",
    "objective_lm",
    "seed_variables",
    "solve_path",
    "solve_path_lm",
]
