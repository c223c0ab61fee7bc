"""``jaxkin paint``: plan, verify and export the UR5e painting a triangle on a moving door.

Computes first (one jitted call of :func:`jaxkin.paint.plan_and_verify` for the plan and the
seed's baseline), saves the raw results (report JSON/Markdown, trajectory CSV, URScript), then
draws the figures and the animation from them. Exit code 0 when every gating check passes,
1 when the plan is infeasible (the failing checks are named with their margins), 2 for a bad
command line or configuration.
"""

from __future__ import annotations

import time

_T_IMPORT = time.perf_counter()

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def _process_age() -> float:
    """Seconds since this process started (Linux /proc; else since this module's import)."""
    try:
        with open("/proc/self/stat") as fh:
            start_ticks = float(fh.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as fh:
            uptime = float(fh.read().split()[0])
        return uptime - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return time.perf_counter() - _T_IMPORT


def default_cache_dir() -> Path:
    """JAX's persistent compilation cache for jaxkin: ``$JAXKIN_CACHE_DIR`` or the user cache."""
    env = os.environ.get("JAXKIN_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jaxkin" / "jax-cache"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="jaxkin paint",
        description="Plan, verify and export the UR5e painting a triangle on a moving door.",
    )
    p.add_argument("--config", help="scene TOML overriding the shipped defaults")
    p.add_argument("--out", default="results", help="report / CSV / URScript folder")
    p.add_argument("--figures", default="figures", help="figure folder")
    p.add_argument("--no-figures", action="store_true", help="skip figures and animation")
    p.add_argument("--no-gif", action="store_true", help="skip the animation")
    p.add_argument("--cache-dir", default=None, help="JAX compilation cache (default user cache)")
    p.add_argument("--no-cache", action="store_true", help="disable the compilation cache")
    p.add_argument("--repeats", type=int, default=5, help="timed repeats of plan + verify")
    p.add_argument("--quiet", action="store_true", help="no progress log")
    return p


class _Log:
    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.t0 = time.perf_counter()

    def __call__(self, msg: str):
        if not self.quiet:
            print(f"[{time.perf_counter() - self.t0:6.2f} s] {msg}", flush=True)


def _enable_cache(path: Path | None):
    import jax

    if path is None:
        return None
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    return path


def _to_py(x):
    x = np.asarray(x)
    if x.dtype == bool:
        return x.tolist()
    if np.issubdtype(x.dtype, np.integer):
        return x.tolist()
    return np.round(x.astype(float), 9).tolist()


# ---------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------

_UNIT_SCALE = {"m": (1e3, "mm"), "rad": (180 / np.pi, "deg")}


def _fmt(x, unit: str) -> str:
    scale, shown = _UNIT_SCALE.get(unit, (1.0, unit))
    x = np.asarray(x, float) * scale
    if x.ndim == 0:
        return f"{x:.4g} {shown}".strip()
    return "[" + ", ".join(f"{v:.3g}" for v in x.ravel()) + f"] {shown}".rstrip()


def check_rows(checks: dict) -> list[dict]:
    """Report rows (name, description, value, limit, worst margin, pass, gating) of a check set."""
    from jaxkin.paint import CHECKS, GATING

    rows = []
    for name, desc, unit in CHECKS:
        c = checks[name]
        margin = np.asarray(c["margin"], float)
        rows.append(
            dict(
                name=name,
                description=desc,
                unit=unit,
                value=_to_py(c["value"]),
                limit=_to_py(c["limit"]),
                margin=_to_py(c["margin"]),
                worst_margin=float(np.min(margin)),
                passed=bool(np.asarray(c["passed"])),
                gating=name in GATING,
            )
        )
    return rows


def _summary_table(rows_plan, rows_base) -> str:
    """Markdown table: each check for the plan and the seed's baseline."""
    lines = [
        "| check | plan: value | limit | margin | plan | seed timing: value | seed |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for rp, rb in zip(rows_plan, rows_base, strict=True):
        unit = rp["unit"]
        mark = "pass" if rp["passed"] else "**FAIL**"
        mark_b = "pass" if rb["passed"] else "**FAIL**"
        if not rp["gating"]:
            mark += " (info)"
        lines.append(
            f"| {rp['description']} | {_fmt(rp['value'], unit)} | {_fmt(rp['limit'], unit)} | "
            f"{_fmt(rp['worst_margin'], unit)} | {mark} | {_fmt(rb['value'], unit)} | {mark_b} |"
        )
    return "\n".join(lines)


def _write_csv(path: Path, t, q, qd, qdd, spray):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["t"]
            + [f"q{i}" for i in range(1, 7)]
            + [f"qd{i}" for i in range(1, 7)]
            + [f"qdd{i}" for i in range(1, 7)]
            + ["spray"]
        )
        for k in range(len(t)):
            w.writerow(
                [f"{t[k]:.6f}"]
                + [f"{v:.10f}" for v in q[k]]
                + [f"{v:.10f}" for v in qd[k]]
                + [f"{v:.10f}" for v in qdd[k]]
                + [int(spray[k])]
            )


def urscript(t, q, spray, dt: float, name: str = "jaxkin_paint") -> str:
    """A URScript program replaying the joint samples with one ``servoj`` per sample.

    The arm first moves (``movej``) to the rest configuration of the first sample, waits for
    the door trigger on standard digital input 0, then streams every sample with
    ``servoj(q, t=dt)``; the spray valve (tool digital output 0) opens and closes with the
    ``spray`` column.
    """
    lines = [
        f"def {name}():",
        "  # generated by jaxkin paint: one servoj per sample of the planned trajectory",
        f"  # {len(t)} samples, dt = {dt:g} s, t from {t[0]:.3f} s to {t[-1]:.3f} s",
        "  set_tool_digital_out(0, False)",
        "  movej([" + ", ".join(f"{v:.6f}" for v in q[0]) + "], a=0.5, v=0.5)",
        "  # start with the door: wait for the conveyor trigger (spray opens lead_s later)",
        "  while not get_standard_digital_in(0):",
        "    sync()",
        "  end",
    ]
    on = False
    for k in range(len(t)):
        if bool(spray[k]) != on:
            on = bool(spray[k])
            lines.append(f"  set_tool_digital_out(0, {'True' if on else 'False'})")
        joints = ", ".join(f"{v:.6f}" for v in q[k])
        lines.append(f"  servoj([{joints}], t={dt:g}, lookahead_time=0.03, gain=300)")
    if on:
        lines.append("  set_tool_digital_out(0, False)")
    lines += ["  stopj(2.0)", "end", f"{name}()", ""]
    return "\n".join(lines)


def _markdown(report: dict, table: str) -> str:
    s = report["scene"]
    t = report["timing"]
    lines = [
        "# jaxkin paint — report",
        "",
        f"Scene: {s['robot']} at base {s['base_xyz']} m (yaw {np.degrees(s['base_yaw']):.1f}°), "
        f"door plane y = {s['door_y']} m moving {s['conveyor_speed']} m/s "
        f"{'+x' if s['direction'] > 0 else '-x'} (x0 = {s['x0']} m), triangle side {s['side']} m, "
        f"T = {s['T']} s, dt = {s['dt']} s ({s['n_intervals'] + 1} via-points), "
        f"stand-off {s['standoff_nominal']} m (band {s['standoff_min']}–{s['standoff_max']} m), "
        f"nozzle {s['nozzle_offset_m']} m in the flange frame, payload {s['payload_kg']} kg "
        f"(rated {s['rated_payload_kg']} kg), timing law '{s['law']}' "
        f"(corner blend {s['corner_blend']} s), lead-in/out {s['lead']} s.",
        "",
        "**Result: "
        + ("FEASIBLE — every gating check passes**" if report["feasible"] else "INFEASIBLE**")
        + ("" if report["feasible"] else f" (failing: {', '.join(report['failing'])})"),
        "",
        f"IK branch: {report['plan']['branch_label']}; verified on "
        f"{report['plan']['n_fine']} samples at {s['verify_hz']:g} Hz (spray window and leads).",
        "",
        table,
        "",
        "Margins are limit minus value (worst joint / link); positive passes. "
        "Torques are recursive Newton–Euler with the published UR5e inertias and the payload; "
        "the seed checked only static gravity torques: peak "
        f"{report['plan']['static_gravity_peak_Nm']} N·m (plan path).",
        "",
        f"Paint speed: nominal {report['plan']['nominal_speed_mps']:.4g} m/s; "
        f"{100 * report['plan']['speed_share']:.1f} % of the spray window within "
        f"±{100 * s['speed_band']:.0f} % (seed timing: "
        f"{100 * report['baseline']['speed_share']:.1f} %). "
        f"Largest geometric distance of the nozzle from the triangle: "
        f"{1e3 * report['plan']['path_error_max_m']:.4g} mm. Closest joint-space approach to "
        "each singularity family along the path (jaxkin.singularity.family_distances): "
        + ", ".join(
            f"{k} {v:.3f} rad" for k, v in report["plan"]["singularity_joint_distance_rad"].items()
        )
        + ".",
        "",
        "## Timing",
        "",
        f"- whole command so far (fresh process): {t.get('total_s', float('nan')):.2f} s "
        f"({t.get('total_cpu_s', float('nan')):.2f} s CPU)",
        f"- compile (trace, lower, XLA; persistent cache {'on' if t['cache_dir'] else 'off'}): "
        f"{t['compile_s']:.2f} s ({t['compile_cpu_s']:.2f} s CPU)",
        f"- plan + verify after compilation (both laws and the export samples, min of "
        f"{t['repeats']}): {1e3 * t['plan_verify_s']:.2f} ms wall, "
        f"{1e3 * t['plan_verify_cpu_s']:.2f} ms CPU "
        f"(load average {t['load_average']} on {t['cpu_count']} cores)",
        "",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# the computation (one jitted call): plan + verify both laws, export samples, figure arrays
# ---------------------------------------------------------------------------------------

N_FRAMES = 36  # animation frames


def compute(scene, robot, robot_rated, hold_spin: bool = False):
    """Everything the study needs from JAX, as one function to jit (one compilation).

    Returns ``(out, extras)``: ``out`` from :func:`jaxkin.paint.plan_and_verify`; ``extras``
    the joint samples at the via-point rate over the whole motion (``t_csv``, ``q_csv``,
    ``qd_csv``, ``qdd_csv``), the robot chain points (frames 0..6 + nozzle) at the snapshot and
    animation times, and the reachable-workspace grid in the nozzle plane.
    """
    import jax
    import jax.numpy as jnp

    from jaxkin import paint, task

    out = paint.plan_and_verify(scene, robot, robot_rated, hold_spin)
    p_plan, m, _ = out["plan"]
    dtype = robot.dtype
    n_lead = int(round(scene.lead / scene.dt))
    t_csv = jnp.arange(-n_lead, scene.n_intervals + n_lead + 1, dtype=dtype) * scene.dt
    q_csv, qd_csv, qdd_csv, _ = paint.joint_state(p_plan, t_csv)

    t = m["t"]
    n = t.shape[0]
    with jax.ensure_compile_time_eval():
        t_fine = np.asarray(task.fine_times(scene))
    idx_snap = [int(np.argmin(np.abs(t_fine - x))) for x in (0.0, scene.T / 2, scene.T)]
    idx = np.concatenate([idx_snap, np.linspace(0, n - 1, N_FRAMES).round().astype(int)])
    chain = m["chain"][idx]

    extras = dict(
        t_csv=t_csv,
        q_csv=q_csv,
        qd_csv=qd_csv,
        qdd_csv=qdd_csv,
        chain=chain,
        chain_t=t[idx],
    )
    return out, extras


def workspace(scene, robot):
    """Reachable nozzle positions in the nozzle plane (axis perpendicular to the door).

    Closed-form IK on a 61 × 56 grid of world (x, z) at ``y = door_y − stand-off`` in one
    batched call. Returns ``(X, Z, count)`` with ``count`` the number of valid solutions.
    """
    import jax.numpy as jnp

    from jaxkin import task
    from jaxkin.ik import ik_analytic

    dtype = robot.dtype
    T_world_base = task.base_pose(scene).astype(dtype)
    gx = np.linspace(-0.6, 0.6, 61)
    gz = np.linspace(-0.5, 0.6, 56)
    X, Z = np.meshgrid(gx, gz)
    p = jnp.stack(
        [jnp.asarray(X), jnp.full(X.shape, scene.door_y - scene.standoff_nominal), jnp.asarray(Z)],
        axis=-1,
    ).astype(dtype)
    R = jnp.broadcast_to(task.tool_rotation(scene).astype(dtype), X.shape + (3, 3))
    T = jnp.concatenate(
        [
            jnp.concatenate([R, p[..., None]], axis=-1),
            jnp.broadcast_to(jnp.array([[0.0, 0.0, 0.0, 1.0]], dtype), X.shape + (1, 4)),
        ],
        axis=-2,
    )
    _, valid = ik_analytic(robot, T, T_world_base)
    return jnp.asarray(X), jnp.asarray(Z), jnp.sum(valid, axis=-1)


# ---------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """Run the study; returns the exit code (0 feasible, 1 infeasible, 2 bad input)."""
    args = _parser().parse_args(argv)
    log = _Log(args.quiet)
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import jax

    jax.config.update("jax_enable_x64", True)
    cache = None if args.no_cache else _enable_cache(Path(args.cache_dir or default_cache_dir()))

    from jaxkin import paint, task
    from jaxkin.ik import BRANCH_LABELS
    from jaxkin.scene import SceneError, default_scene, load_scene_file, robot_for, scene_to_dict

    try:
        scene = load_scene_file(args.config) if args.config else default_scene()
    except SceneError as exc:
        print(f"jaxkin paint: {exc}", file=sys.stderr)
        return 2
    log(f"scene: {'defaults' if not args.config else args.config}; cache: {cache or 'off'}")

    robot = robot_for(scene)
    rated = robot_for(scene, payload_kg=scene.rated_payload_kg)
    fn = jax.jit(compute, static_argnames="hold_spin")
    t0 = time.perf_counter()
    c0 = time.process_time()
    hold_spin = paint.is_axial_tool(robot)
    compiled = fn.lower(scene, robot, rated, hold_spin=hold_spin).compile()
    compile_s, compile_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    log(f"compiled plan + verify in {compile_s:.2f} s ({compile_cpu_s:.2f} s CPU)")
    out = jax.block_until_ready(compiled(scene, robot, rated))
    runs, cpus = [], []
    for _ in range(max(1, args.repeats)):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(compiled(scene, robot, rated))
        runs.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    run_s, cpu_s = min(runs), min(cpus)
    log(
        f"plan + verify (both laws, with export samples): {1e3 * run_s:.2f} ms wall, "
        f"{1e3 * cpu_s:.2f} ms CPU (min of {len(runs)})"
    )
    out, extras = jax.device_get(out)
    dt = scene.dt
    t_csv = np.asarray(extras["t_csv"])
    q, qd, qdd = (np.asarray(extras[k]) for k in ("q_csv", "qd_csv", "qdd_csv"))
    spray = (t_csv >= -1e-12) & (t_csv <= scene.T + 1e-12)

    rows = {key: check_rows(out[key][2]) for key in ("plan", "baseline")}
    failing = paint.failing_checks(out["plan"][2])
    feasible = not failing

    def summary(key):
        p, m, _ = out[key]
        return dict(
            branch=int(p.branch),
            branch_label=BRANCH_LABELS[int(p.branch)],
            n_fine=int(np.asarray(m["t"]).shape[0]),
            checks=rows[key],
            failing=paint.failing_checks(out[key][2]),
            static_gravity_peak_Nm=_to_py(m["static_peak"]),
            dynamic_peak_Nm=_to_py(np.max(np.abs(m["tau"]), axis=0)),
            dynamic_rated_peak_Nm=_to_py(np.max(np.abs(m["tau_rated"]), axis=0)),
            qd_peak=_to_py(np.max(np.abs(m["qd"]), axis=0)),
            qdd_peak=_to_py(np.max(np.abs(m["qdd"]), axis=0)),
            qddd_peak=_to_py(np.max(np.abs(m["qddd"]), axis=0)),
            tracking_max_m=float(np.max(np.where(m["spray"], m["err"], 0.0))),
            tracking_rms_m=float(np.sqrt(np.mean(np.asarray(m["err"])[m["spray"]] ** 2))),
            path_error_max_m=float(m["path_error_max"]),
            speed_share=float(m["speed_share"]),
            nominal_speed_mps=float(m["nominal_speed"]),
            singularity_min=dict(
                wrist=float(np.min(m["wrist"])),
                elbow=float(np.min(m["elbow"])),
                shoulder_m=float(np.min(m["shoulder"])),
            ),
            singularity_joint_distance_rad=dict(
                zip(("wrist", "elbow", "shoulder"), _to_py(m["family_dist_min"]), strict=True)
            ),
        )

    report = dict(
        feasible=feasible,
        failing=failing,
        scene=scene_to_dict(scene),
        plan=summary("plan"),
        baseline=summary("baseline"),
        timing=dict(
            compile_s=compile_s,
            compile_cpu_s=compile_cpu_s,
            plan_verify_s=run_s,
            plan_verify_cpu_s=cpu_s,
            load_average=list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            cpu_count=os.cpu_count(),
            repeats=len(runs),
            cache_dir=str(cache) if cache else None,
        ),
        environment=dict(
            jax=jax.__version__,
            numpy=np.__version__,
            python=platform.python_version(),
            device=str(jax.devices()[0]),
            dtype="float64",
        ),
    )

    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_csv(out_dir / "paint_trajectory.csv", t_csv, q, qd, qdd, spray)
    (out_dir / "paint.script").write_text(urscript(t_csv, q, spray, dt))
    np.savez_compressed(
        out_dir / "paint_fine.npz",
        **{f"plan_{k}": np.asarray(v) for k, v in out["plan"][1].items()},
        **{f"baseline_{k}": np.asarray(v) for k, v in out["baseline"][1].items()},
    )
    log(f"wrote {out_dir}/paint_trajectory.csv ({len(t_csv)} samples) and paint.script")

    table = _summary_table(rows["plan"], rows["baseline"])
    if not args.quiet:
        print(table)

    fig_dir = Path(args.figures)
    if not args.no_figures:
        from jaxkin import viz

        fig_dir.mkdir(parents=True, exist_ok=True)
        X, Z, count = jax.device_get(jax.jit(workspace)(scene, robot))
        extras.update(ws_x=X, ws_z=Z, ws_count=count)
        written = viz.paint_figures(
            scene, robot, out, extras, fig_dir, gif=not args.no_gif, task=task
        )
        log(f"wrote {len(written)} figures to {fig_dir}/")

    report["timing"]["total_s"] = _process_age()
    report["timing"]["total_cpu_s"] = time.process_time()
    (out_dir / "paint_report.json").write_text(json.dumps(report, indent=2))
    (out_dir / "paint_report.md").write_text(_markdown(report, table))
    log(f"wrote {out_dir}/paint_report.md and paint_report.json")
    load = report["timing"]["load_average"]
    print(
        f"timing: whole command {report['timing']['total_s']:.2f} s "
        f"({report['timing']['total_cpu_s']:.2f} s CPU) from process start, compile "
        f"{compile_s:.2f} s ({compile_cpu_s:.2f} s CPU), plan + verify {1e3 * run_s:.2f} ms "
        f"({1e3 * cpu_s:.2f} ms CPU); load average {load[0] if load else 'n/a'}"
    )
    if feasible:
        print("result: FEASIBLE — every gating check passes")
        return 0
    worst = {r["name"]: r for r in rows["plan"]}
    details = "; ".join(
        f"{name} (margin {_fmt(worst[name]['worst_margin'], worst[name]['unit'])})"
        for name in failing
    )
    print(f"result: INFEASIBLE — failing: {details}")
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
