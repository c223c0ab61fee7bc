"""Margins of a motion to the arm's joint limits: position, velocity, acceleration, jerk, torque."""

from __future__ import annotations

import jax.numpy as jnp

from jaxkin.dynamics import GRAVITY, inverse_dynamics
from jaxkin.kinematics import check_q
from jaxkin.robot import Robot, validate_robot


def limit_margins(
    robot: Robot,
    q,
    qd,
    qdd=None,
    tau=None,
    *,
    qddd=None,
    qdd_max=None,
    qddd_max=None,
    q_margin=0.0,
    T_world_base=None,
    gravity=GRAVITY,
    axis=None,
) -> dict:
    """Per-joint margins to the joint limits, with pass flags.

    Args:
        robot: the arm (``q_min``, ``q_max``, ``qd_max``, ``tau_max``).
        q: ``(..., n)`` joint values [rad or m] (e.g. ``(N, n)`` samples of a trajectory).
        qd: ``(..., n)`` joint velocities [rad/s].
        qdd: optional ``(..., n)`` accelerations [rad/s²]; with it (and no ``tau``) the torques
            are computed by :func:`jaxkin.dynamics.inverse_dynamics` (``T_world_base``,
            ``gravity`` as there).
        tau: optional ``(..., n)`` joint torques [N·m].
        qddd: optional ``(..., n)`` jerks [rad/s³].
        qdd_max, qddd_max: optional acceleration / jerk limits [rad/s², rad/s³], scalars or
            ``(6,)`` (the robot carries none); each adds an entry when its motion is given.
        q_margin: safety distance to keep from the position limits [rad] (subtracted from the
            position margin).
        axis: leading axes to reduce over (static int or tuple); default all leading axes,
            giving ``(6,)`` margins; ``axis=()`` keeps every sample. E.g. ``axis=-2`` on
            ``(C, N, n)`` gives ``(C, n)``.
    Returns:
        ``{"position": {...}, "velocity": {...}, "acceleration"``, ``"jerk"``, ``"torque"``
        (each when known) ``, "ok": bool}``; each entry holds ``margin`` (per joint: limit
        minus the worst value over the reduced axes; negative = violated; for position
        ``min(q − q_min, q_max − q) − q_margin``) [rad, rad/s, rad/s², rad/s³, N·m], ``ratio``
        (worst |value| / limit; for position the worst distance from the range centre / half
        the range, so 1 = at the limit), ``peak`` (worst |value|; for position the worst
        distance from the range centre) and ``ok`` (all margins ≥ 0).
    Raises:
        ValueError: shapes or dtypes of the robot or the motion, an ``axis`` that names the
            joint axis.
    """
    n = validate_robot(robot).n_joints
    q = check_q(q, n=n)
    dtype = q.dtype
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    qd = check_q(qd, "qd", n).astype(dtype)
    if axis is None:
        axes = tuple(range(q.ndim - 1))
    else:
        axes = tuple(a % q.ndim for a in ((axis,) if isinstance(axis, int) else axis))
        if any(a == q.ndim - 1 for a in axes):
            raise ValueError("axis must not include the joint axis (-1)")

    def worst(x):
        return jnp.max(x, axis=axes) if axes else x

    def entry(x, limit):
        peak = worst(jnp.abs(x))
        return {"margin": limit - peak, "ratio": peak / limit, "peak": peak}

    out = {"velocity": entry(qd, robot.qd_max)}
    if qdd is not None and qdd_max is not None:
        out["acceleration"] = entry(check_q(qdd, "qdd", n).astype(dtype), qdd_max)
    if qddd is not None and qddd_max is not None:
        out["jerk"] = entry(check_q(qddd, "qddd", n).astype(dtype), qddd_max)
    if tau is None and qdd is not None:
        tau = inverse_dynamics(robot, q, qd, qdd, T_world_base, gravity)
    if tau is not None:
        out["torque"] = entry(check_q(tau, "tau", n).astype(dtype), robot.tau_max)
    centre = 0.5 * (robot.q_max + robot.q_min)
    half = 0.5 * (robot.q_max - robot.q_min)
    to_limit = jnp.minimum(q - robot.q_min, robot.q_max - q)
    pos_margin = (jnp.min(to_limit, axis=axes) if axes else to_limit) - q_margin
    excursion = worst(jnp.abs(q - centre))  # largest distance from the range centre [rad]
    position = {"margin": pos_margin, "ratio": excursion / half, "peak": excursion}
    out = {"position": position, **out}
    ok = None
    for value in out.values():
        value["ok"] = jnp.all(value["margin"] >= 0, axis=-1)
        ok = value["ok"] if ok is None else ok & value["ok"]
    out["ok"] = ok
    return out


__all__ = ["limit_margins"]
