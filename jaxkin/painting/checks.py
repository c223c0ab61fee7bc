"""The checks of a sampled painting motion: named pure functions, margin ≥ 0 ⇔ pass.

Each takes the scene and the sampled motion ``m`` (:func:`jaxkin.painting.planner.sample_motion`,
arrays over the fine grid) and returns ``{name: {value, limit, margin, passed}}`` of arrays;
:func:`evaluate` runs them all. The checks (the part of the motion each covers in parentheses):

* ``ik`` — every via-point solved: UR family, a valid closed-form solution on the chosen
  branch that LM confirms; other arms, LM converged (one continuous self-motion);
* ``tracking`` — nozzle position error vs the ideal moving triangle [m] (spray window);
* ``standoff`` — nozzle distance to the door inside the band [m] (spray window);
* ``nozzle_angle`` — angle between nozzle axis and the door's inward normal [rad] (spray);
* ``q_limits``, ``qd_limits`` [rad, rad/s]; ``qdd_limits``, ``qddd_limits`` against the
  scene's engineering limits (UR publishes none) — whole motion;
* ``torque`` — RNEA torques with the scene payload vs 150 / 28 N·m (whole motion);
  ``torque_rated`` the same with the rated payload;
* ``door_clearance``, ``floor_clearance`` — every link as a capsule (segment between DH frame
  origins, plus the sprayer body flange → nozzle) against the door plane and the floor, minus
  the safety margin [m] (whole motion);
* ``wrist``, ``elbow``, ``shoulder`` — UR family only: the factors of the closed-form det J
  along the path vs thresholds;
* ``singularity`` — every other arm: the least singular value of the 6×n geometric Jacobian at
  the nozzle along the path vs ``sigma_min`` (those factors do not exist for a generic chain);
* ``paint_speed`` — share of the spray window within ±band of the nominal speed, against
  ``min_speed_share``.

Only ``torque_rated`` is reported without deciding feasibility (:data:`GATING`).
:data:`CHECKS` / :data:`GATING` are the UR family's lists, :data:`GENERIC_CHECKS` /
:data:`GENERIC_GATING` those of every other arm; :func:`checks_for` picks them for a robot.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.limits import limit_margins
from jaxkin.painting.scene import Scene
from jaxkin.robot import Robot

#: names and units of the checks, in report order
CHECKS = (
    ("ik", "via-points solved (closed form, one branch)", "count"),
    ("tracking", "nozzle position error vs moving triangle", "m"),
    ("standoff", "stand-off inside band", "m"),
    ("nozzle_angle", "nozzle axis vs door normal", "rad"),
    ("q_limits", "joint positions inside limits", "rad"),
    ("qd_limits", "joint velocities", "rad/s"),
    ("qdd_limits", "joint accelerations", "rad/s²"),
    ("qddd_limits", "joint jerks", "rad/s³"),
    ("torque", "RNEA torques, scene payload", "N·m"),
    ("torque_rated", "RNEA torques, rated payload", "N·m"),
    ("door_clearance", "link capsules to door (minus margin)", "m"),
    ("floor_clearance", "link capsules to floor (minus margin)", "m"),
    ("wrist", "wrist singularity |sin θ5|", ""),
    ("elbow", "elbow singularity |sin θ3|", ""),
    ("shoulder", "shoulder singularity |a2c2+a3c23+d5s234|", "m"),
    ("paint_speed", "share of spray window within ±band of nominal speed", ""),
)
#: the checks of an arm without the UR closed form: ``ik`` by LM alone, and one generic
#: singularity check in place of the UR det-J factors
GENERIC_CHECKS = tuple(
    ("ik", "via-points solved (LM, one continuous self-motion)", "count")
    if row[0] == "ik"
    else ("singularity", "least singular value of the 6×n tool Jacobian", "")
    if row[0] == "shoulder"
    else row
    for row in CHECKS
    if row[0] not in ("wrist", "elbow")
)
#: checks that decide the exit code (the rest are reported)
GATING = (
    "ik",
    "tracking",
    "standoff",
    "nozzle_angle",
    "q_limits",
    "qd_limits",
    "qdd_limits",
    "qddd_limits",
    "torque",
    "door_clearance",
    "floor_clearance",
    "wrist",
    "elbow",
    "shoulder",
    "paint_speed",
)
#: the gating checks of :data:`GENERIC_CHECKS`
GENERIC_GATING = tuple(
    "singularity" if n == "shoulder" else n for n in GATING if n not in ("wrist", "elbow")
)


def checks_for(robot: Robot) -> tuple[tuple, tuple]:
    """``(checks, gating)`` of ``robot``: :data:`CHECKS`, :data:`GATING` for the UR family
    (``robot.family == "ur"``), :data:`GENERIC_CHECKS`, :data:`GENERIC_GATING` otherwise."""
    if robot.family == "ur":
        return CHECKS, GATING
    return GENERIC_CHECKS, GENERIC_GATING


def _check(value, limit, margin, passed):
    return dict(value=value, limit=limit, margin=margin, passed=passed)


def _spray_max(spray: jax.Array, x: jax.Array) -> jax.Array:
    """``max`` of ``x (T,)`` over the spray window ``spray (T,)``."""
    return jnp.max(jnp.where(spray, x, -jnp.asarray(jnp.inf, x.dtype)))


def _spray_min(spray: jax.Array, x: jax.Array) -> jax.Array:
    """``min`` of ``x (T,)`` over the spray window ``spray (T,)``."""
    return jnp.min(jnp.where(spray, x, jnp.asarray(jnp.inf, x.dtype)))


def ik_check(valid: jax.Array, dtype) -> dict:
    """``ik``: every via-point solved on the chosen branch; ``valid (N,)`` bool, ``dtype`` of
    the margin (value: the count of failures)."""
    n_bad = jnp.sum(~valid)
    return dict(ik=_check(n_bad, 0, 0.0 - n_bad.astype(dtype), n_bad == 0))


def nozzle_checks(scene: Scene, m: dict) -> dict:
    """``tracking`` [m], ``standoff`` [m] and ``nozzle_angle`` [rad] over the spray window."""
    spray = m["spray"]
    e = _spray_max(spray, m["err"])
    tracking = _check(e, scene.tracking_tol, scene.tracking_tol - e, e <= scene.tracking_tol)
    so_lo, so_hi = _spray_min(spray, m["standoff"]), _spray_max(spray, m["standoff"])
    so_margin = jnp.minimum(so_lo - scene.standoff_min, scene.standoff_max - so_hi)
    standoff = _check(
        jnp.stack([so_lo, so_hi]),
        jnp.array([scene.standoff_min, scene.standoff_max]),
        so_margin,
        so_margin >= 0,
    )
    a = _spray_max(spray, m["angle"])
    tol = scene.nozzle_angle_tol
    return dict(
        tracking=tracking, standoff=standoff, nozzle_angle=_check(a, tol, tol - a, a <= tol)
    )


def limit_checks(scene: Scene, robots: Robot, m: dict) -> dict:
    """Joint position, velocity, acceleration, jerk and torque limits over the whole motion
    (:func:`jaxkin.limits.limit_margins`): ``q_limits`` … ``torque``, ``torque_rated``."""
    robot, robot_rated = robots
    dtype = robot.dtype
    q, qd, qdd, qddd, tau = (m[k] for k in ("q", "qd", "qdd", "qddd", "tau"))
    limits = dict(
        qdd_max=jnp.full(robot.n_joints, scene.qdd_max, dtype),
        qddd_max=jnp.full(robot.n_joints, scene.qddd_max, dtype),
    )
    lm = limit_margins(robot, q, qd, qdd, tau, qddd=qddd, q_margin=scene.q_margin, axis=0, **limits)
    lm["torque_rated"] = limit_margins(robot_rated, q, qd, tau=m["tau_rated"], axis=0)["torque"]
    pos = lm["position"]
    checks = dict(
        q_limits=_check(pos["peak"], robot.q_max - scene.q_margin, pos["margin"], pos["ok"])
    )
    for name, key, lim in (
        ("qd_limits", "velocity", robot.qd_max),
        ("qdd_limits", "acceleration", limits["qdd_max"]),
        ("qddd_limits", "jerk", limits["qddd_max"]),
        ("torque", "torque", robot.tau_max),
        ("torque_rated", "torque_rated", robot.tau_max),
    ):
        checks[name] = _check(lm[key]["peak"], lim, lm[key]["margin"], lm[key]["ok"])
    return checks


def clearance_checks(scene: Scene, m: dict) -> dict:
    """``door_clearance``, ``floor_clearance``: per link, the closest approach over the whole
    motion minus the safety margin [m]."""
    checks = {}
    for name, clear in (("door_clearance", m["door_clear"]), ("floor_clearance", m["floor_clear"])):
        per_link = jnp.min(clear, axis=0) - scene.margin  # (7,)
        checks[name] = _check(
            jnp.min(clear, axis=0), scene.margin, per_link, jnp.all(per_link >= 0)
        )
    return checks


def singularity_checks(scene: Scene, m: dict) -> dict:
    """UR family (``m`` has the factors): ``wrist``, ``elbow``, ``shoulder``, the smallest
    factor of det J vs its threshold; other arms (``m["sigma_min"]``): ``singularity``, the
    smallest least singular value of the tool Jacobian along the motion vs ``sigma_min``."""
    if "sigma_min" in m:
        lo, lim = jnp.min(m["sigma_min"]), scene.sigma_min
        return dict(singularity=_check(lo, lim, lo - lim, lo >= lim))
    checks = {}
    for name, lim in (
        ("wrist", scene.wrist_min),
        ("elbow", scene.elbow_min),
        ("shoulder", scene.shoulder_min),
    ):
        lo = jnp.min(m[name])
        checks[name] = _check(lo, lim, lo - lim, lo >= lim)
    return checks


def paint_speed_check(scene: Scene, m: dict) -> dict:
    """``paint_speed``: the share of the spray window within ±band of the nominal speed."""
    share, least = m["speed_share"], scene.min_speed_share
    return dict(paint_speed=_check(share, least, share - least, share >= least))


def evaluate(scene: Scene, robots: Robot, m: dict, valid: jax.Array) -> dict:
    """Every check of a sampled motion, in :data:`CHECKS` order.

    Args:
        scene: the scene (limits, thresholds, band).
        robots: ``(robot with the scene payload, robot with the rated payload)``.
        m: the sampled motion (:func:`jaxkin.painting.planner.sample_motion`).
        valid: ``(N,)`` the via-points' IK validity on the chosen branch.
    Returns:
        A dict name → ``{value, limit, margin, passed}`` (margin ≥ 0 ⇔ pass), in the order
        of :func:`checks_for`.
    """
    return {
        **ik_check(valid, robots[0].dtype),
        **nozzle_checks(scene, m),
        **limit_checks(scene, robots, m),
        **clearance_checks(scene, m),
        **singularity_checks(scene, m),
        **paint_speed_check(scene, m),
    }


def failing_checks(checks: dict, gating=None) -> list[str]:
    """Names of the gating checks that fail (concrete ``checks`` from
    :func:`jaxkin.painting.planner.verify`); ``gating`` default: :data:`GATING` for a UR
    check set, :data:`GENERIC_GATING` for another arm's (it has ``singularity``)."""
    if gating is None:
        gating = GENERIC_GATING if "singularity" in checks else GATING
    return [name for name in gating if not bool(np.asarray(checks[name]["passed"]))]


__all__ = [
    "CHECKS",
    "GATING",
    "GENERIC_CHECKS",
    "GENERIC_GATING",
    "checks_for",
    "clearance_checks",
    "evaluate",
    "failing_checks",
    "ik_check",
    "limit_checks",
    "nozzle_checks",
    "paint_speed_check",
    "singularity_checks",
]
