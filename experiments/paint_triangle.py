"""Plan and verify the UR5e painting a triangle on the moving door, and print every check.

    python experiments/paint_triangle.py                  # the default scene, corner-aware law
    python experiments/paint_triangle.py --law constant   # the seed's constant-speed law
    python experiments/paint_triangle.py --config my.toml # any scene file

``jaxkin.painting.planner.plan`` solves the 301 via-points on one closed-form branch and
splines them (with lead-in and lead-out); ``verify`` samples the motion at 1 kHz and checks
tracking, stand-off, nozzle angle, joint limits, torques, clearance, singularities and paint
speed. Both run as one jitted call. Writes ``experiments/out/paint_triangle.json`` (the checks)
and ``paint_triangle.png`` (the paint on the door, the joint speeds). For the robot program and
the full report use ``jaxkin paint``.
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

from jaxkin.inverse import BRANCH_LABELS
from jaxkin.painting import planner, task
from jaxkin.painting.scene import default_scene, load_scene_file, robot_for


def plan_and_check(scene, robot, robot_rated, hold_spin: bool, law: str):
    """The plan and its verification for one timing law (jit this)."""
    p = planner.plan(scene, robot, law=law, hold_spin=hold_spin)
    metrics, checks = planner.verify(scene, p, (robot, robot_rated), law=law)
    return p.branch, metrics, checks


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", help="scene TOML (default: the shipped scene)")
    parser.add_argument("--law", choices=("corner", "constant"), help="timing law override")
    parser.add_argument("--out", type=Path, default=_repo.OUT, help="output folder")
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    scene = load_scene_file(args.config) if args.config else default_scene()
    law = args.law or scene.law
    robot = robot_for(scene)
    rated = robot_for(scene, payload_kg=scene.rated_payload_kg)
    run = jax.jit(plan_and_check, static_argnames=("hold_spin", "law"))
    hold_spin = planner.is_axial_tool(robot)
    t0 = time.perf_counter()
    branch, m, checks = jax.device_get(run(scene, robot, rated, hold_spin, law))
    seconds = time.perf_counter() - t0

    rows = []
    for name, description, unit in planner.CHECKS:
        c = checks[name]
        rows.append(
            dict(
                name=name,
                description=description,
                unit=unit,
                worst_margin=float(np.min(c["margin"])),
                passed=bool(c["passed"]),
                gating=name in planner.GATING,
            )
        )
    failing = planner.failing_checks(checks)
    print(f"law {law!r}, branch {BRANCH_LABELS[int(branch)]}, {len(m['t'])} samples at 1 kHz")
    for r in rows:
        mark = "pass" if r["passed"] else "FAIL"
        print(f"  {mark} {r['description']:<55} margin {r['worst_margin']:+.4g} {r['unit']}")
    print("feasible" if not failing else f"infeasible: {', '.join(failing)}")
    summary = dict(
        law=law,
        branch=BRANCH_LABELS[int(branch)],
        feasible=not failing,
        failing=failing,
        checks=rows,
        tracking_max_m=float(np.max(np.where(m["spray"], m["err"], 0.0))),
        seconds_with_compile=seconds,
        environment=_repo.environment(),
    )

    fig = Figure(figsize=(11, 4), layout="constrained")
    ax_door, ax_qd = fig.subplots(1, 2)
    local = np.asarray(task.door_local(scene, m["p_nozzle"], m["t"]))[m["spray"]]
    V = np.asarray(task.triangle_vertices(scene))
    ax_door.plot(*np.vstack([V, V[:1]]).T, "k--", lw=1, label="the triangle")
    ax_door.plot(local[:, 0], local[:, 2], "C3", lw=2, label="nozzle, relative to the door")
    ax_door.set_aspect("equal")
    ax_door.set_xlabel("door-local x [m]")
    ax_door.set_ylabel("door-local z [m]")
    ax_door.legend(fontsize=8)
    ax_qd.plot(m["t"], np.abs(m["qd"]), lw=1)
    ax_qd.axhline(float(np.min(robot.qd_max)), color="k", ls="--", lw=1, label="limit")
    ax_qd.axvspan(0.0, scene.T, color="0.92", zorder=0, label="spray on")
    ax_qd.set_xlabel("t [s]")
    ax_qd.set_ylabel("|joint speed| [rad/s]")
    ax_qd.legend(fontsize=8)
    fig.suptitle(f"law {law!r}: {'feasible' if not failing else 'fails ' + ', '.join(failing)}")

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "paint_triangle.json").write_text(json.dumps(summary, indent=1) + "\n")
    fig.savefig(args.out / "paint_triangle.png", dpi=90)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
