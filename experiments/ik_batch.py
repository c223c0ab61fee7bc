"""Inverse kinematics of 10 000 random UR5e poses, checked by an independent forward kinematics.

    python experiments/ik_batch.py            # 10 000 targets
    python experiments/ik_batch.py --quick    # 1 000 targets

Random configurations (uniform in half of every joint range, seed 0) → their tool poses by
``jk.fk`` → ``ik`` on every target in one call (closed-form seed + Levenberg–Marquardt). The
returned angles are judged by a NumPy DH product written below, not by jaxkin: success is a
pose error of at most 1e-9 m and 1e-9 rad. Writes ``experiments/out/ik_batch.json`` and
``ik_batch.png``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import _repo
import jax
import numpy as np
from matplotlib.figure import Figure

import jaxkin as jk
from jaxkin.inverse import ik

TOL = 1e-9  # [m] and [rad]


def numpy_fk(robot, q: np.ndarray) -> np.ndarray:
    """Tool poses ``(N, 4, 4)`` of ``q (N, 6)``: products of Rz(θ)·Tz(d)·Tx(a)·Rx(α)."""
    d, a, alpha = (np.asarray(getattr(robot, k), float) for k in ("d", "a", "alpha"))
    theta = q + np.asarray(robot.theta_offset, float)
    T = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4))
    for i in range(6):
        ct, st = np.cos(theta[:, i]), np.sin(theta[:, i])
        ca, sa = np.cos(alpha[i]), np.sin(alpha[i])
        A = np.zeros(q.shape[:-1] + (4, 4))
        A[:, 0] = np.stack([ct, -st * ca, st * sa, a[i] * ct], -1)
        A[:, 1] = np.stack([st, ct * ca, -ct * sa, a[i] * st], -1)
        A[:, 2, 1:] = sa, ca, d[i]
        A[:, 3, 3] = 1.0
        T = T @ A
    return T @ np.asarray(robot.T_flange_tool, float)


def pose_errors(T: np.ndarray, T_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error [m] and rotation angle [rad] between poses (accurate at small angles)."""
    pos = np.linalg.norm(T[:, :3, 3] - T_ref[:, :3, 3], axis=-1)
    R = np.swapaxes(T_ref[:, :3, :3], -1, -2) @ T[:, :3, :3]
    axis = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    return pos, np.arctan2(np.linalg.norm(axis, axis=-1), np.trace(R, axis1=1, axis2=2) - 1.0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1 000 targets instead of 10 000")
    parser.add_argument("--out", type=Path, default=_repo.OUT, help="output folder")
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    robot = jk.ur5e()
    n = 1_000 if args.quick else 10_000
    rng = np.random.default_rng(0)
    q_true = rng.uniform(np.asarray(robot.q_min) / 2, np.asarray(robot.q_max) / 2, (n, 6))
    T_target = jk.fk(robot, q_true)

    t0 = time.perf_counter()
    jax.block_until_ready(ik(robot, T_target))  # the first call compiles
    t1 = time.perf_counter()
    result = jax.block_until_ready(ik(robot, T_target))
    t2 = time.perf_counter()

    q, converged = np.asarray(result.q), np.asarray(result.converged)
    pos, rot = pose_errors(numpy_fk(robot, q), numpy_fk(robot, q_true))
    ok = (pos <= TOL) & (rot <= TOL)
    in_limits = np.all((q >= np.asarray(robot.q_min)) & (q <= np.asarray(robot.q_max)), axis=-1)
    same = np.all(np.abs((q - q_true + np.pi) % (2 * np.pi) - np.pi) < 1e-6, axis=-1)
    summary = dict(
        targets=n,
        seed=0,
        tolerance=TOL,
        success_rate=float(ok.mean()),
        converged_rate=float(converged.mean()),
        converged_but_wrong=int(np.sum(converged & ~ok)),
        in_limits_rate=float(in_limits.mean()),
        same_solution_as_sampled_rate=float(same.mean()),
        max_pos_err_m=float(pos[ok].max(initial=0.0)),
        max_rot_err_rad=float(rot[ok].max(initial=0.0)),
        first_call_s=t1 - t0,
        run_s=t2 - t1,
        environment=_repo.environment(),
    )
    print(json.dumps(summary, indent=1))

    fig = Figure(figsize=(8, 3.2), layout="constrained")
    panels = zip(fig.subplots(1, 2), (pos, rot), ("position [m]", "rotation [rad]"), strict=True)
    for ax, err, name in panels:
        ax.hist(np.log10(np.maximum(err, 1e-18)), bins=40, color="C0")
        ax.axvline(np.log10(TOL), color="k", ls="--", label=f"tolerance {TOL:g}")
        ax.set_xlabel(f"log10 error, {name}")
        ax.legend(fontsize=8)
    fig.axes[0].set_ylabel("targets")
    fig.suptitle(f"ik on {n:,} random UR5e poses: {100 * ok.mean():.2f} % within tolerance")

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "ik_batch.json").write_text(json.dumps(summary, indent=1) + "\n")
    fig.savefig(out / "ik_batch.png", dpi=90)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
