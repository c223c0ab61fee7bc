"""The eight closed-form UR5e branches along the painting path, side by side.

    python experiments/compare_branches.py    # the default scene, a few seconds

For the default painting scene (the sprayer on the flange, the door moving past), every
via-point's eight closed-form solutions (``ik_analytic``, one batched call) are unwrapped along
the path branch by branch; for each branch: at how many via-points it is valid, how far each
joint travels, the peak joint speed, and the closest joint-space approach to each singularity
family (``jaxkin.singularity.family_distances``); beside them, the branch the painting planner
keeps (``jaxkin.painting.planner.solve_via_points``). A forward-kinematics round trip checks
every valid solution. Writes ``experiments/out/compare_branches.json`` and ``compare_branches.png``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import _repo
import jax
import numpy as np
from matplotlib.figure import Figure

import jaxkin as jk
from jaxkin import singularity
from jaxkin.angles import unwrap
from jaxkin.inverse import BRANCH_LABELS, ik_analytic
from jaxkin.painting import planner, task
from jaxkin.painting.scene import default_scene, robot_for


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=_repo.OUT, help="output folder")
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    scene = default_scene()
    robot = robot_for(scene)  # the UR5e with the sprayer tool
    t = np.asarray(task.via_times(scene))
    T_target = task.tool_targets(scene, t)  # (N, 4, 4) world poses, nozzle into the door
    T_world_base = task.base_pose(scene)

    q, valid = (np.asarray(x) for x in ik_analytic(robot, T_target, T_world_base))  # (N, 8, ·)
    q = np.asarray(unwrap(q, axis=0))  # each branch continuous along the path
    T_fk = np.asarray(jk.fk(robot, q, T_world_base))
    fk_err = np.linalg.norm(T_fk[..., :3, 3] - np.asarray(T_target)[:, None, :3, 3], axis=-1)
    dist = np.asarray(singularity.family_distances(robot, q))  # (N, 8, 3) [rad]
    travel = np.abs(np.diff(q, axis=0)).sum(axis=0)  # (8, 6) [rad]
    speed = np.abs(np.diff(q, axis=0)).max(axis=(0, 2)) / scene.dt  # (8,) [rad/s]
    _, _, chosen = planner.solve_via_points(scene, robot, T_target, T_world_base)

    branches = []
    for b, label in enumerate(BRANCH_LABELS):
        d = dist[:, b].min(axis=0)
        branches.append(
            dict(
                branch=b,
                label=label,
                valid_everywhere=bool(valid[:, b].all()),
                valid_share=float(valid[:, b].mean()),
                travel_rad=float(travel[b].sum()),
                travel_per_joint_rad=travel[b].tolist(),
                peak_joint_speed_radps=float(speed[b]),
                min_distance_rad=dict(zip(singularity.FAMILIES, d.tolist(), strict=True)),
                nearest_family=singularity.FAMILIES[int(np.argmin(d))],
            )
        )
    usable = [r for r in branches if r["valid_everywhere"]]

    def margin(r):  # the closest approach to any family; on a tie, the shorter joint travel
        return (round(min(r["min_distance_rad"].values()), 6), -r["travel_rad"])

    safest = max(usable, key=margin, default=None)
    summary = dict(
        via_points=len(t),
        usable_branches=[r["label"] for r in usable],
        farthest_from_singularities=safest and safest["label"],
        planner_branch=BRANCH_LABELS[int(chosen)],
        fk_round_trip_max_m=float(fk_err[valid].max(initial=0.0)),
        branches=branches,
        environment=_repo.environment(),
    )
    for r in branches:
        print(
            f"{r['label']:<26} valid {100 * r['valid_share']:5.1f} %  travel "
            f"{r['travel_rad']:6.2f} rad  nearest {r['nearest_family']:<8} "
            f"{min(r['min_distance_rad'].values()):.3f} rad"
        )

    fig = Figure(figsize=(11, 4), layout="constrained")
    ax_travel, ax_dist = fig.subplots(1, 2)
    bottom = np.zeros(len(usable))
    for j in range(6):
        values = [r["travel_per_joint_rad"][j] for r in usable]
        ax_travel.bar(range(len(usable)), values, bottom=bottom, label=f"joint {j + 1}")
        bottom += values
    ax_travel.set_xticks(range(len(usable)), [r["label"] for r in usable], rotation=20, fontsize=7)
    ax_travel.set_ylabel("joint travel along the path [rad]")
    ax_travel.legend(fontsize=7)
    for r in usable:
        ax_dist.plot(t, dist[:, r["branch"]].min(axis=-1), label=r["label"])
    ax_dist.set_xlabel("t [s]")
    ax_dist.set_ylabel("distance to the nearest singular family [rad]")
    ax_dist.legend(fontsize=7)
    fig.suptitle(
        f"{len(usable)} of 8 closed-form branches reach the whole painting path; the planner "
        f"keeps {summary['planner_branch']}"
    )

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "compare_branches.json").write_text(json.dumps(summary, indent=1) + "\n")
    fig.savefig(args.out / "compare_branches.png", dpi=90)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
