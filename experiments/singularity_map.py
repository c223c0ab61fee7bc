"""How close the UR5e comes to its singularities: along the painting path and over the door plane.

    python experiments/singularity_map.py            # door-plane grid 141 × 111
    python experiments/singularity_map.py --quick    # 36 × 28

``det J`` of a UR arm factors into a wrist (``sin θ5``), an elbow (``sin θ3``) and a shoulder
term [m] (``jaxkin.singularity``). Along the default painting path (on the closed-form branch
the painting planner keeps) the three factors are drawn against the scene's thresholds;
over the plane where the nozzle works (the nominal stand-off in front of the door) a Cartesian
sweep gives, per cell, how many branches reach it and how far the best one is from a singular
family. Writes ``experiments/out/singularity_map.json`` and ``singularity_map.png``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import _repo
import jax
import numpy as np
from matplotlib.figure import Figure

from jaxkin import singularity
from jaxkin.inverse import BRANCH_LABELS
from jaxkin.painting import planner, task
from jaxkin.painting.scene import default_scene, robot_for


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a coarse door-plane grid")
    parser.add_argument("--out", type=Path, default=_repo.OUT, help="output folder")
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    scene = default_scene()
    robot = robot_for(scene)
    T_world_base = task.base_pose(scene)
    t = np.asarray(task.via_times(scene))
    T_path = task.tool_targets(scene, t)

    # along the path: the via-point IK of the planner (one branch for the whole path)
    hold_spin = planner.is_axial_tool(robot)
    q, valid, branch = planner.solve_via_points(scene, robot, T_path, T_world_base, hold_spin)
    branch = int(branch)
    factors = np.stack(singularity.singularity_factors(robot, q), -1)  # (N, 3)
    closest = float(np.asarray(singularity.family_distances(robot, q)).min())
    limits = [float(scene.wrist_min), float(scene.elbow_min), float(scene.shoulder_min)]

    # over the nozzle plane: reachability and the best branch's distance to a family
    nx, nz = (36, 28) if args.quick else (141, 111)
    xs, zs = np.linspace(-0.7, 0.7, nx), np.linspace(-0.5, 0.6, nz)
    X, Z = np.meshgrid(xs, zs)
    y = float(scene.door_y - scene.standoff_nominal)
    p = np.stack([X.ravel(), np.full(X.size, y), Z.ravel()], -1)
    R = np.asarray(task.tool_rotation(scene), float)
    cells = singularity.cartesian_sweep(robot, p, R, np.asarray(T_world_base))
    reach = (cells.n_branches > 0).reshape(X.shape)
    distance = np.where(reach, cells.distance.reshape(X.shape), np.nan)

    summary = dict(
        path_branch=BRANCH_LABELS[branch],
        path_valid=bool(np.all(valid)),
        path_min_factor=dict(
            zip(singularity.FAMILIES, np.abs(factors).min(axis=0).tolist(), strict=True)
        ),
        path_thresholds=dict(zip(singularity.FAMILIES, limits, strict=True)),
        path_min_distance_rad=closest,
        plane_y_m=y,
        grid_x_z=[nx, nz],
        plane_reachable_share=float(reach.mean()),
        plane_max_distance_rad=float(np.nanmax(distance)),
        environment=_repo.environment(),
    )
    print(json.dumps(summary, indent=1))

    fig = Figure(figsize=(12, 4.2), layout="constrained")
    ax_path, ax_map = fig.subplots(1, 2)
    for k, (name, limit) in enumerate(zip(singularity.FAMILIES, limits, strict=True)):
        (line,) = ax_path.plot(t, np.abs(factors[:, k]), label=f"|{name} factor|")
        ax_path.axhline(limit, color=line.get_color(), ls=":", lw=1)
    ax_path.set_xlabel("t [s]")
    ax_path.set_ylabel("|factor| (wrist, elbow: 1; shoulder: m)")
    ax_path.set_title(f"along the painting path, branch {BRANCH_LABELS[branch]}", fontsize=9)
    ax_path.legend(fontsize=8)
    im = ax_map.pcolormesh(xs, zs, np.rad2deg(distance), cmap="magma", shading="auto")
    fig.colorbar(im, ax=ax_map, label="best branch: distance to nearest family [deg]")
    p_path = np.asarray(T_path)[:, :3, 3]
    ax_map.plot(p_path[:, 0], p_path[:, 2], color="lime", lw=1.2, label="nozzle path")
    ax_map.set_xlabel("world x [m]")
    ax_map.set_ylabel("world z [m]")
    ax_map.set_aspect("equal")
    ax_map.set_title(f"nozzle plane y = {y:.2f} m (blank: unreachable)", fontsize=9)
    ax_map.legend(fontsize=8, loc="lower right")

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "singularity_map.json").write_text(json.dumps(summary, indent=1) + "\n")
    fig.savefig(args.out / "singularity_map.png", dpi=90)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
