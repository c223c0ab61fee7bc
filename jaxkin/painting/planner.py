"""Plan and verify the painting motion: pure functions from a scene to arrays.

:func:`plan` turns a :class:`~jaxkin.painting.scene.Scene` into a joint trajectory:

1. **via-points** — the tool targets of :func:`jaxkin.painting.task.tool_targets` at ``t_k = k·dt``
   (301 by default) under the scene's timing law;
2. **IK, batched Levenberg–Marquardt seeded by the closed form** — the UR closed form
   (:func:`jaxkin.inverse.ik_analytic`) for every via-point and all 8 branches at once; one
   branch is kept for the whole path (valid at the most via-points, clear of door and floor,
   then farthest from the singularity families in the worst case), angles unwrapped. Those
   solutions seed :func:`jaxkin.ik` (all via-points in one call), whose result is the plan's
   path; the largest gap between the two is :attr:`Plan.closed_form_gap` (the cross-check of
   the closed form; LM's own residuals are :attr:`Plan.ik_pos_err`/:attr:`Plan.ik_rot_err`).
   The task fixes only 5 constraints (nozzle position and axis): with the nozzle on the flange
   axis the free spin about the nozzle is exactly joint 6, so ``hold_spin`` holds it constant
   (no joint-6 motion at all; LM in axis mode keeps the held spin); otherwise the spin stays
   the targets' (tool x along world x; LM in pose mode);
3. **spray window** ``[0, T]`` — a clamped cubic spline in joint space through the via-points
   (:func:`jaxkin.trajectory.cubic_spline`; end slopes from 4th-order one-sided differences of
   the via-points);
4. **lead-in / lead-out** ``[−lead, 0]`` and ``[T, T + lead]`` — quintic Hermite segments
   (:func:`jaxkin.trajectory.hermite_quintic`) from
   rest to the spline's position, velocity and acceleration at ``t = 0`` (and back to rest after
   ``T``), so the arm reaches the moving start point with the right velocity before the spray
   opens and the nozzle tracks the moving triangle during the whole window.

:func:`verify` samples the trajectory on the fine grid (``scene.verify_hz`` ≥ 1 kHz, leads
included) and returns every metric as arrays plus a table of checks (value, limit, margin,
pass). Everything is jittable: :func:`plan_and_verify` runs both laws — the corner-aware one
and the seed's constant-speed baseline — as one batched computation.

The checks and their limits are :mod:`jaxkin.painting.checks`. (About 560 lines: the plan and
its via-point IK for the UR family and for any other arm; the via-point IK is the seam along
which it is to be split.)
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import singularity
from jaxkin.angles import unwrap
from jaxkin.clearance import capsule_plane_clearance, chain_points
from jaxkin.dynamics import inverse_dynamics
from jaxkin.inverse import IKConfig, ik, ik_analytic
from jaxkin.kinematics import fk_and_jacobian, fk_frames
from jaxkin.painting import task
from jaxkin.painting.checks import CHECKS as CHECKS
from jaxkin.painting.checks import GATING as GATING
from jaxkin.painting.checks import _spray_max
from jaxkin.painting.checks import checks_for as checks_for
from jaxkin.painting.checks import evaluate as evaluate_checks
from jaxkin.painting.checks import failing_checks as failing_checks
from jaxkin.painting.scene import Scene
from jaxkin.robot import Robot
from jaxkin.trajectory import (
    PPoly,
    cubic_spline,
    hermite_quintic,
    ppoly_concat,
    ppoly_derivatives,
    ppoly_eval,
)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Plan:
    """A planned joint trajectory (a pytree; leading batch dims allowed on every field).

    Attributes:
        t_via: ``(N,)`` via-point times [s] (``N = T/dt + 1``).
        q_via: ``(N, n)`` joint angles at the via-points [rad].
        traj: the whole joint trajectory as one :class:`jaxkin.trajectory.PPoly` on
            ``[−lead, T + lead]``: quintic lead-in, the clamped cubic spline through the
            via-points, quintic lead-out.
        valid: ``(N,)`` the via-point's IK solution is valid on the chosen branch and LM
            converged there.
        branch: ``()`` int, index into :data:`jaxkin.inverse.BRANCH_LABELS` (−1: an arm
            without the closed form, solved by LM alone).
        ik_pos_err, ik_rot_err: ``(N,)`` LM's tool position [m] and rotation [rad] errors at
            the via-points (rotation: of the tool axis when the spin is held).
        ik_iterations: ``(N,)`` int32 LM iterations.
        closed_form_gap: ``()`` largest ``|q_LM − q_closed_form|`` over via-points and joints
            [rad] where both are valid — LM and the closed form agree to this; NaN for an arm
            without the closed form (nothing to compare).
        max_step: ``()`` largest ``|q[k+1] − q[k]|`` between neighbouring via-points over
            joints [rad] (a jump here is a branch or self-motion switch).
        targets: ``(N, 4, 4)`` the via-point tool targets in the world.
        lead: static lead duration [s]; T: static spray time [s].
    """

    t_via: jax.Array
    q_via: jax.Array
    traj: PPoly
    valid: jax.Array
    branch: jax.Array
    targets: jax.Array
    ik_pos_err: jax.Array
    ik_rot_err: jax.Array
    ik_iterations: jax.Array
    closed_form_gap: jax.Array
    max_step: jax.Array
    lead: float = dataclasses.field(default=1.0, metadata=dict(static=True))
    T: float = dataclasses.field(default=3.0, metadata=dict(static=True))


# ---------------------------------------------------------------------------------------
# splines: jaxkin.trajectory
# ---------------------------------------------------------------------------------------


def _one_sided_slope(y: jax.Array, h: float) -> jax.Array:
    """4th-order forward difference ``y'(0) ≈ (−25y0 + 48y1 − 36y2 + 16y3 − 3y4) / 12h``."""
    return (-25 * y[0] + 48 * y[1] - 36 * y[2] + 16 * y[3] - 3 * y[4]) / (12 * h)


# ---------------------------------------------------------------------------------------
# IK for the via-points: one batched closed-form call, one branch for the whole path
# ---------------------------------------------------------------------------------------


def singularity_factors(robot: Robot, q: jax.Array):
    """``(|sin θ5|, |sin θ3|, |a2 cos θ2 + a3 cos θ23 + d5 sin θ234|)``, each ``(...,)``.

    The magnitudes of :func:`jaxkin.singularity.singularity_factors` (the three factors of
    the UR closed-form ``det J``): the wrist, elbow and shoulder families are where they
    vanish; the last is in metres.
    """
    return tuple(jnp.abs(f) for f in singularity.singularity_factors(robot, q))


def solve_via_points(
    scene: Scene, robot: Robot, targets: jax.Array, T_world_base: jax.Array, hold_spin: bool = False
):
    """IK for every via-point in one batched call, on one branch.

    All 8 closed-form branches are solved at every via-point at once; the branch kept is, in
    this order of preference, valid at the most via-points, clear of door and floor (link
    capsules at the via-points, with the margin), and farthest from the singularity families
    in the worst case along the path.

    Args:
        scene: the scene (door, floor, margin, link radii, singularity thresholds).
        robot: the arm (UR family).
        targets: ``(N, 4, 4)`` tool targets in the world.
        T_world_base: ``(4, 4)`` base pose.
        hold_spin: static; with the nozzle on the flange axis (:func:`is_axial_tool`) the free
            spin about the nozzle is joint 6 exactly, and True holds it at its start value;
            otherwise the spin of the targets (tool x along world x) is kept.
    Returns:
        ``(q (N, 6), valid (N,), branch ())``.
    """
    q_all, valid_all = ik_analytic(robot, targets, T_world_base)  # (N, 8, 6), (N, 8)
    w, e, s = singularity_factors(robot, q_all)
    sing = jnp.minimum(
        jnp.minimum(w / scene.wrist_min, e / scene.elbow_min), s / scene.shoulder_min
    )  # ≥ 1 where every factor clears its threshold
    frames = fk_frames(robot, q_all, T_world_base)  # (N, 8, 7, 4, 4)
    pts = jnp.concatenate(
        [
            frames[..., :3, 3],
            jnp.broadcast_to(targets[:, None, None, :3, 3], q_all.shape[:-1] + (1, 3)),
        ],
        axis=-2,
    )  # (N, 8, 8, 3): frame origins 0..6 and the nozzle
    planes = task.obstacle_planes(scene, q_all.dtype)
    clear = capsule_plane_clearance(pts, scene.link_radii, planes)  # (N, 8, 7, 2)
    clear = jnp.min(clear, axis=(-2, -1)) - scene.margin  # (N, 8)
    valid_f = valid_all.astype(q_all.dtype)
    n_valid = jnp.sum(valid_f, axis=0)
    clear_ok = jnp.all(jnp.where(valid_all, clear >= 0, False), axis=0)
    worst = jnp.min(jnp.where(valid_all, jnp.minimum(sing, 10.0), 0.0), axis=0)  # (8,)
    key = n_valid * 100.0 + clear_ok * 20.0 + worst
    branch = jnp.argmax(key)
    q = unwrap(q_all[:, branch, :], axis=0)
    valid = valid_all[:, branch]
    if hold_spin:
        q = q.at[:, 5].set(q[0, 5])
    return q, valid, branch


# ---------------------------------------------------------------------------------------
# plan
# ---------------------------------------------------------------------------------------


def is_axial_tool(robot: Robot) -> bool:
    """True when the tool point lies on the flange z-axis and the tool z-axis is the flange's
    (then the free spin about the nozzle is joint 6 exactly). Needs a concrete robot (call it
    outside ``jit`` and pass the result as the static ``hold_spin``); False when traced."""
    T = robot.T_flange_tool
    if isinstance(T, jax.core.Tracer):
        return False
    T = np.asarray(T, np.float64)
    return bool(np.allclose(T[:2, 3], 0.0, atol=1e-12) and np.allclose(T[:3, 2], [0, 0, 1]))


#: LM settings of the plan: the closed-form seed is already converged to ~1e-15, so a few
#: iterations at the library's default tolerances (1e-10 m / rad) suffice
PLAN_IK = IKConfig(max_iters=10)


def refine_via_points(robot: Robot, targets, T_world_base, q_seed, hold_spin: bool = False):
    """All via-points by batched Levenberg–Marquardt (:func:`jaxkin.ik`), seeded by ``q_seed``.

    Args:
        robot: the arm. targets: ``(N, 4, 4)`` tool targets in the world.
        T_world_base: ``(4, 4)`` base pose. q_seed: ``(N, n)`` seeds [rad] (the closed form's
            path on its branch).
        hold_spin: static; True solves in axis mode (position and nozzle axis, the free spin
            kept nearest the seed, i.e. the held joint 6), False in pose mode.
    Returns:
        :class:`jaxkin.IKResult` over the ``N`` via-points.
    """
    mode = "axis" if hold_spin else "pose"
    q_ref = q_seed if hold_spin else None
    return ik(
        robot, targets, q_seed, T_world_base=T_world_base, mode=mode, q_ref=q_ref, config=PLAN_IK
    )


#: seeds of the first via-point of an arm without the closed form: the comfortable
#: configuration and 15 fixed offsets from it (uniform in ±1, NumPy generator seed 0, times a
#: quarter of each joint's range, at most π/2; drawn for up to 16 joints)
N_SEEDS = 16
_SEED_OFFSETS = np.concatenate(
    [np.zeros((1, 16)), np.random.default_rng(0).uniform(-1.0, 1.0, (N_SEEDS - 1, 16))]
)
#: LM settings of an arm without the closed form: the first via-point from cold seeds, then
#: the continuation rounds (each via-point from a solved neighbour)
FIRST_IK = IKConfig(max_iters=100)
PATH_IK = IKConfig(max_iters=60)
#: continuation rounds after the first: each re-seeds the via-points still unsolved from
#: their nearest solved neighbour
CONTINUATION_ROUNDS = 4


def comfort_configuration(robot: Robot) -> jax.Array:
    """``(n,)`` the middle of each joint's limits, clipped to ``[−π, π]`` [rad or m]: the
    configuration the first via-point of an arm without the closed form is solved near."""
    return jnp.clip(0.5 * (robot.q_min + robot.q_max), -jnp.pi, jnp.pi)


def first_via_seeds(robot: Robot) -> jax.Array:
    """``(N_SEEDS, n)`` deterministic in-limit seeds around :func:`comfort_configuration`."""
    mid = comfort_configuration(robot)
    width = jnp.minimum(0.25 * (robot.q_max - robot.q_min), 0.5 * jnp.pi)
    offsets = jnp.asarray(_SEED_OFFSETS[:, : robot.n_joints], robot.dtype)
    return jnp.clip(mid + offsets * width, robot.q_min, robot.q_max)


def nearest_solved(solved: jax.Array) -> jax.Array:
    """``(N,)`` int: for each via-point the index of the nearest solved one (itself when
    solved; the earlier on a tie; itself when none is solved); ``solved (N,)`` bool."""
    n = solved.shape[0]
    k = jnp.arange(n)
    prev = jax.lax.cummax(jnp.where(solved, k, -1))
    nxt = jax.lax.cummin(jnp.where(solved, k, n), reverse=True)
    use_prev = (prev >= 0) & ((nxt >= n) | (k - prev <= nxt - k))
    return jnp.where(use_prev, prev, jnp.where(nxt < n, nxt, k))


def solve_via_points_lm(robot: Robot, targets: jax.Array, T_world_base: jax.Array) -> dict:
    """IK of every via-point by Levenberg–Marquardt alone (an arm without the closed form).

    Axis mode (nozzle position and axis; the spin about the nozzle and any other redundancy
    free, resolved towards ``q_ref``). The first via-point is solved from
    :func:`first_via_seeds` with ``q_ref`` the comfortable configuration (the converged seed
    closest to it is kept). Then every via-point in one batched :func:`jaxkin.ik` call, seeded
    by that solution with ``q_ref`` = it, so the free motions stay on the one self-motion
    nearest the start; :data:`CONTINUATION_ROUNDS` more batched calls re-seed the via-points
    still unsolved from their nearest solved neighbour (:func:`nearest_solved`), so the path
    continues from solved via-points. Every via-point's ``q_ref`` is the first one's solution:
    the path is the configuration nearest it at each via-point (a function of the targets, the
    one :func:`jaxkin.painting.placement.solve_path_lm` tracks).

    Args:
        robot: any arm. targets: ``(N, 4, 4)`` tool targets in the world.
        T_world_base: ``(4, 4)`` base pose.
    Returns:
        dict of ``q (N, n)``, ``converged (N,)`` (the via-point's validity), ``pos_err`` [m],
        ``rot_err`` [rad] (nozzle axis), ``iterations`` (summed over the rounds), each ``(N,)``.
    """
    first = ik(
        robot,
        targets[0],
        first_via_seeds(robot),
        T_world_base=T_world_base,
        mode="axis",
        q_ref=comfort_configuration(robot),
        config=FIRST_IK,
    )
    q_seed = jnp.broadcast_to(first.q, targets.shape[:-2] + first.q.shape)
    n = targets.shape[0]
    state = dict(
        q=q_seed,
        converged=jnp.zeros(n, bool),
        pos_err=jnp.full(n, jnp.inf, q_seed.dtype),
        rot_err=jnp.full(n, jnp.inf, q_seed.dtype),
        iterations=jnp.zeros(n, jnp.int32),
    )

    def round_(_, st):
        j = nearest_solved(st["converged"])
        seed = jnp.where(jnp.any(st["converged"]), st["q"][j], q_seed)
        res = ik(
            robot,
            targets,
            seed,
            T_world_base=T_world_base,
            mode="axis",
            q_ref=first.q,
            config=PATH_IK,
        )
        keep = st["converged"]
        pick = lambda a, b: jnp.where(keep.reshape(keep.shape + (1,) * (a.ndim - 1)), a, b)  # noqa: E731
        return dict(
            q=pick(st["q"], res.q),
            converged=keep | res.converged,
            pos_err=pick(st["pos_err"], res.pos_err),
            rot_err=pick(st["rot_err"], res.rot_err),
            iterations=st["iterations"] + jnp.where(keep, 0, res.iterations),
        )

    return jax.lax.fori_loop(0, 1 + CONTINUATION_ROUNDS, round_, state)


def plan_from_targets(
    scene: Scene, robot: Robot, targets: jax.Array, hold_spin: bool = False
) -> Plan:
    """Plan through given via-point targets ``(N, 4, 4)`` (see :func:`plan`); vmappable.

    A UR-family arm (``robot.family == "ur"``) is seeded by the closed form
    (:func:`solve_via_points`, :func:`refine_via_points`); any other arm is solved by LM
    alone (:func:`solve_via_points_lm`; ``hold_spin`` is then moot: the spin is always free).
    """
    t_via = task.via_times(scene).astype(robot.dtype)
    T_world_base = task.base_pose(scene).astype(robot.dtype)
    if robot.family == "ur":
        q_cf, valid_cf, branch = solve_via_points(scene, robot, targets, T_world_base, hold_spin)
        lm = refine_via_points(robot, targets, T_world_base, q_cf, hold_spin)
        sol = dict(pos_err=lm.pos_err, rot_err=lm.rot_err, iterations=lm.iterations)
        q_via = lm.q
        valid = valid_cf & lm.converged
        gap = jnp.max(jnp.where(valid[:, None], jnp.abs(q_via - q_cf), 0.0))
    else:
        sol = solve_via_points_lm(robot, targets, T_world_base)
        q_via, valid = sol["q"], sol["converged"]
        branch = jnp.asarray(-1, jnp.int32)
        gap = jnp.asarray(jnp.nan, robot.dtype)
    max_step = jnp.max(jnp.abs(jnp.diff(q_via, axis=0)))
    h = scene.dt
    d0 = _one_sided_slope(q_via, h)
    d1 = -_one_sided_slope(q_via[::-1], h)
    spray = cubic_spline(t_via, q_via, "clamped", d0, d1)
    a0 = ppoly_eval(spray, t_via[:1], 2)[0]
    a1 = ppoly_eval(spray, t_via[-1:], 2)[0]
    D = scene.lead
    zero = jnp.zeros_like(d0)
    q_rest_in = q_via[0] - d0 * D / 2
    q_rest_out = q_via[-1] + d1 * D / 2
    lead_in = hermite_quintic(-D, 0.0, q_rest_in, zero, zero, q_via[0], d0, a0)
    lead_out = hermite_quintic(scene.T, scene.T + D, q_via[-1], d1, a1, q_rest_out, zero, zero)
    traj = ppoly_concat(lead_in, spray, lead_out)
    return Plan(
        t_via=t_via,
        q_via=q_via,
        traj=traj,
        valid=valid,
        branch=branch,
        targets=targets,
        ik_pos_err=sol["pos_err"],
        ik_rot_err=sol["rot_err"],
        ik_iterations=sol["iterations"],
        closed_form_gap=gap,
        max_step=max_step,
        lead=D,
        T=scene.T,
    )


def plan(
    scene: Scene, robot: Robot, *, law: str | None = None, x0=None, hold_spin: bool = False
) -> Plan:
    """Plan the painting motion for ``scene`` (see the module docstring).

    Args:
        scene: the scene; ``law`` overrides its timing law ("corner" | "constant").
        robot: the arm with the sprayer tool (e.g. :func:`jaxkin.painting.scene.robot_for`).
        x0: door offset [m] (default the scene's), may be traced.
        hold_spin: static, see :func:`solve_via_points`.
    Returns:
        A :class:`Plan`. Never raises for an unreachable scene: ``valid`` says which via-points
        had no solution (their joint values are then finite stand-ins).
    """
    t_via = task.via_times(scene).astype(robot.dtype)
    targets = task.tool_targets(scene, t_via, x0=x0, law=law)
    return plan_from_targets(scene, robot, targets, hold_spin)


def joint_state(p: Plan, t: jax.Array):
    """Joint position, velocity, acceleration and jerk of the plan at times ``t (T,)`` [s].

    Before ``−lead`` and after ``T + lead`` the arm is at rest at the segment's end.
    Returns four ``(T, n)`` arrays [rad, rad/s, rad/s², rad/s³].
    """
    lo, hi = -p.lead, p.T + p.lead
    tc = jnp.clip(t, lo, hi)
    q, qd, qdd, qddd = ppoly_derivatives(p.traj, tc, 3)
    outside = ((t < lo) | (t > hi))[:, None]
    return q, *(jnp.where(outside, 0.0, x) for x in (qd, qdd, qddd))


# ---------------------------------------------------------------------------------------
# verify
# ---------------------------------------------------------------------------------------


def sample_motion(scene: Scene, p: Plan, robots: Robot, *, law: str | None = None, p_ideal=None):
    """The plan sampled on the fine grid: every quantity the checks of :func:`verify` judge.

    Args and the returned ``metrics`` dict: as for :func:`verify`.
    """
    robot, robot_rated = robots
    dtype = robot.dtype
    t = task.fine_times(scene).astype(dtype)
    spray = (t >= 0.0) & (t <= scene.T)
    T_world_base = task.base_pose(scene).astype(dtype)
    # the barrier keeps XLA from fusing (and re-evaluating) the spline inside every consumer
    q, qd, qdd, qddd = jax.lax.optimization_barrier(joint_state(p, t))

    T_tool, J = fk_and_jacobian(robot, q, T_world_base)  # (T, 4, 4), (T, 6, 6)
    J_v = J[:, :3]
    chain = chain_points(fk_frames(robot, q, T_world_base), robot.T_flange_tool)  # (T, 8, 3)
    p_noz = T_tool[:, :3, 3]
    z_noz = T_tool[:, :3, 2]
    if p_ideal is None:
        p_ideal = task.nozzle_position(scene, t, law=law)
    err = jnp.linalg.norm(p_noz - p_ideal, axis=-1)
    local = task.door_local(scene, p_noz, t)
    standoff = -local[:, 1]
    inward = -task.door_normal(scene).astype(dtype)
    cos_a = jnp.clip(z_noz @ inward, -1.0, 1.0)
    sin_a = jnp.linalg.norm(jnp.cross(z_noz, inward), axis=-1)
    angle = jnp.arctan2(sin_a, cos_a)
    v_world = jnp.einsum("tij,tj->ti", J_v, qd)
    v_rel = v_world - task.door_velocity(scene).astype(dtype)
    speed = jnp.linalg.norm(v_rel, axis=-1)
    path_dist = task.distance_to_perimeter(scene, local[:, jnp.array([0, 2])])

    # RNEA: the motion with both payloads; the static (seed's) torques at the via-points ride
    # along in the first call (one RNEA graph per payload keeps compilation short)
    n_fine, zeros = q.shape[0], jnp.zeros_like(p.q_via)
    tau_all = inverse_dynamics(
        robot,
        jnp.concatenate([q, p.q_via]),
        jnp.concatenate([qd, zeros]),
        jnp.concatenate([qdd, zeros]),
        T_world_base,
    )
    tau, tau_static = tau_all[:n_fine], tau_all[n_fine:]
    tau_rated = inverse_dynamics(robot_rated, q, qd, qdd, T_world_base)

    clear = capsule_plane_clearance(chain, scene.link_radii, task.obstacle_planes(scene, dtype))
    door_clear, floor_clear = clear[..., 0], clear[..., 1]  # (T, 7) each
    if robot.family == "ur":
        wrist, elbow, shoulder = singularity_factors(robot, q)
        family_dist = singularity.family_distances(robot, q)  # (T, 3) joint-space dist. [rad]
        sing = dict(
            wrist=wrist,
            elbow=elbow,
            shoulder=shoulder,
            family_dist_min=jnp.min(family_dist, axis=0),
        )
    else:  # no closed-form factors: the least singular value of the tool Jacobian
        sing = dict(sigma_min=jnp.linalg.svd(J, compute_uv=False)[..., -1])

    nominal = task.nominal_speed(scene)
    in_band = spray & (jnp.abs(speed - nominal) <= scene.speed_band * nominal)
    share = jnp.sum(in_band) / jnp.sum(spray)
    return dict(
        t=t,
        t_via=p.t_via,
        spray=spray,
        q=q,
        qd=qd,
        qdd=qdd,
        qddd=qddd,
        tau=tau,
        tau_rated=tau_rated,
        tau_static=tau_static,
        p_nozzle=p_noz,
        z_nozzle=z_noz,
        p_ideal=p_ideal,
        err=err,
        path_dist=path_dist,
        standoff=standoff,
        angle=angle,
        speed=speed,
        door_clear=door_clear,
        floor_clear=floor_clear,
        **sing,
        chain=chain,  # frame origins 0..n and the nozzle
        static_peak=jnp.max(jnp.abs(tau_static), axis=0),
        path_error_max=_spray_max(spray, path_dist),
        speed_share=share,
        nominal_speed=jnp.asarray(nominal, dtype),
    )


def verify(scene: Scene, p: Plan, robots: Robot, *, law: str | None = None, p_ideal=None):
    """Sample the plan on the fine grid and evaluate every check.

    Args:
        scene: the scene the plan was made for (``law`` as in :func:`plan`).
        p: the plan.
        robots: ``(robot with the scene payload, robot with the rated payload)``.
        p_ideal: optional ``(T, 3)`` ideal nozzle positions on the fine grid (default from
            ``law``; :func:`plan_and_verify` passes them, one law after the other).
    Returns:
        ``(metrics, checks)``: ``metrics`` a dict of arrays over the fine grid ``t (T,)``
        (``q``, ``qd``, ``qdd``, ``qddd``, ``tau``, ``tau_rated``, ``tau_static``,
        ``p_nozzle``, ``z_nozzle`` (the nozzle axis, world), ``p_ideal``, ``err`` [m],
        ``standoff`` [m], ``angle`` [rad],
        ``speed`` [m/s] door-relative, ``door_clear``/``floor_clear`` ``(T, 7)`` [m],
        ``chain`` ``(T, n + 2, 3)`` the frame origins 0..n and the nozzle [m],
        UR family: singularity factors ``wrist``/``elbow``/``shoulder`` and
        ``family_dist_min``; other arms: ``sigma_min`` ``(T,)`` the least singular value of
        the tool Jacobian; ``spray`` bool; ``tau_static``
        and ``t_via`` at the via-points); ``checks`` a dict name →
        ``{value, limit, margin, passed}`` of scalars (margin > 0 ⇔ pass), in the order of
        :func:`jaxkin.painting.checks.checks_for`.
    """
    m = sample_motion(scene, p, robots, law=law, p_ideal=p_ideal)
    return m, evaluate_checks(scene, robots, m, p.valid)


def plan_and_verify(scene: Scene, robot: Robot, robot_rated: Robot, hold_spin: bool = False):
    """The study's whole computation: plan and verify the scene's law and the seed's baseline.

    Both timing laws go through the same pipeline, one after the other in one
    ``jax.lax.map``: one traced copy of the pipeline, traced without a batching layer (a
    ``vmap`` over the two laws would batch every primitive and every inner ``jit`` again,
    which more than doubles the tracing time of this large program).

    Args:
        scene: the scene; robot / robot_rated: the arm with the scene's / the rated payload.
        hold_spin: static, see :func:`solve_via_points`.
    Returns:
        ``{"plan": (Plan, metrics, checks), "baseline": (Plan, metrics, checks)}`` — the
        baseline is the seed's constant-speed law. Jit this.
    """
    laws = (scene.law, "constant")
    t_via = task.via_times(scene).astype(robot.dtype)
    t_fine = task.fine_times(scene).astype(robot.dtype)
    targets = jnp.stack([task.tool_targets(scene, t_via, law=law) for law in laws])
    ideal = jnp.stack([task.nozzle_position(scene, t_fine, law=law) for law in laws])
    robots = (robot, robot_rated)

    def one(args):
        tg, pi = args
        p = plan_from_targets(scene, robot, tg, hold_spin)
        return (p, *verify(scene, p, robots, p_ideal=pi))

    plans, metrics, checks = jax.lax.map(one, (targets, ideal))

    def pick(k):
        return jax.tree_util.tree_map(lambda x: x[k], (plans, metrics, checks))

    return {"plan": pick(0), "baseline": pick(1)}
