"""``jaxkin place``: optimise the robot base placement and the door offset, check it by a sweep.

Steps (each result saved before it is plotted):

1. the seed's manual placement (base at the origin, door 0.40 m away, ``x0 = −v·T/2``) and its
   exact metrics;
2. multi-start projected Adam (:func:`jaxkin.painting.optimiser.make_optimiser`) over base y,
   z, yaw, the door offset x0 and the stand-off (:data:`jaxkin.painting.placement.PLACEMENT`:
   the base x stays where it is bolted — along the conveyor only ``x − x0`` matters — and the
   tool spin is free for the axisymmetric spray; for a UR the yaw is held too, a pure joint-1
   offset); each step's path by Levenberg–Marquardt
   warm-started from the previous step's (``--solver lm``, the default, any arm) or by the UR
   closed form (``--solver closed-form``); starts = the seed plus the best cells of a small
   random screen; compile time and run time reported apart. For a UR with LM, the closed-form
   optimiser runs from the same starts as the cross-check (objective and placement gaps);
3. the exhaustive sweep (UR family; :func:`jaxkin.painting.optimiser.sweep`, sharded over all
   local devices, the closed form as the fast path) on a regular grid over base x, y, z and
   the stand-off (100 000 candidates by default), its time and throughput in via-point IK
   solves per second, and whether the optimiser matched the best grid cell;
4. the Pareto front between manipulability margin and peak joint-velocity ratio (weights
   swept, all runs in one vmapped call);
5. figures (heatmaps with the optimiser's path, convergence, Pareto front;
   :mod:`jaxkin.studies.place_figures`) in ``figures/``, then the report JSON + Markdown and
   the sweep NPZ published together in ``results/placement/``
   (:class:`jaxkin.studies._io.RunFolder`).

With ``--speeds`` or ``--times`` the command runs the speed / painting-time study instead
(:mod:`jaxkin.studies.place_speed`).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from jaxkin import _backend
from jaxkin.studies import _common
from jaxkin.studies._progress import OptimiserProgress, ProgressLine
from jaxkin.studies.place_speed import speed_study as speed_study

FIG_DIR = "figures"
RESULTS_DIR = "results"


def _parser() -> argparse.ArgumentParser:
    from jaxkin.studies._io import ArgumentParser

    p = ArgumentParser(prog="jaxkin place", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="small grid and few steps (a smoke run)")
    p.add_argument("--config", help="scene TOML file (default: the shipped scene)")
    p.add_argument("--steps", type=int, default=None, help="Adam steps per start (default 150)")
    p.add_argument("--starts", type=int, default=None, help="number of starts (default 8)")
    p.add_argument("--lr", type=float, default=0.03, help="initial learning rate (box units)")
    p.add_argument(
        "--grid",
        type=int,
        nargs=4,
        default=None,
        metavar=("NX", "NY", "NZ", "NS"),
        help="sweep grid over base x, y, z and stand-off (default 40 25 10 10 = 100 000)",
    )
    p.add_argument(
        "--chunk",
        type=int,
        help="sweep candidates per device per step (default: 128 on a CPU, 25000 on a GPU/TPU)",
    )
    p.add_argument("--branch", type=int, default=None, help="closed-form branch 0..7 (UR)")
    p.add_argument(
        "--solver",
        choices=("lm", "closed-form"),
        default="lm",
        help="path IK of every optimiser step: LM warm-started from the previous step (any arm; "
        "default) or the UR closed form",
    )
    p.add_argument("--robot", default=None, help="a shipped arm (e.g. panda), instead of the "
                   "scene's")  # fmt: skip
    p.add_argument("--no-sweep", action="store_true", help="skip the exhaustive sweep")
    p.add_argument(
        "--no-check",
        action="store_true",
        help="skip the closed-form optimiser run that cross-checks LM (UR family)",
    )
    p.add_argument("--no-pareto", action="store_true", help="skip the Pareto front")
    p.add_argument(
        "--speeds",
        type=float,
        nargs="+",
        default=None,
        help="only the conveyor-speed study: is there a feasible placement at each speed [m/s]?",
    )
    p.add_argument(
        "--times",
        type=float,
        nargs="+",
        default=None,
        help="only the painting-time study at the scene's speed: painting times T [s] "
        "(multiples of 3·dt)",
    )
    p.add_argument("--candidates", type=int, default=4000, help="candidates per speed / time")
    p.add_argument(
        "--out",
        default=RESULTS_DIR,
        help="results folder; the run is published in <out>/placement/",
    )
    p.add_argument("--figures", default=FIG_DIR, help="figure directory")
    return p


def _as_metrics(m: dict, names) -> dict:
    out = {k: float(np.asarray(m[k])) for k in ("manipulability", "peak_velocity", "objective")}
    out["feasible"] = bool(np.asarray(m["feasible"]))
    out["margins"] = {n: float(v) for n, v in zip(names, np.asarray(m["margins"]), strict=True)}
    return out


def _z_dict(z, names) -> dict:
    return {n: float(v) for n, v in zip(names, np.asarray(z), strict=True)}


def _scene(args):
    """The study's scene: ``--config`` (or the shipped one), its robot overridden by
    ``--robot``, at its manual placement (the seed; a placement file it names is what this
    study makes, so it is not applied)."""
    from jaxkin.painting import scene as sc

    if args.config:
        scene = sc.load_scene_file(args.config, robot=args.robot)
    else:
        scene = sc.default_scene(args.robot)
    return sc.manual_scene(scene)


def placement_file_record(res: dict, argv: list[str], run_id: str) -> dict:
    """The placement file of a run (:func:`jaxkin.painting.scene.placement_record`): the
    optimum's base pose, door offset and stand-off, with the seed's and the optimum's metrics."""
    from jaxkin.painting.scene import PLACEMENT_VARIABLES, placement_record

    best, seed = res["optimiser"]["best"], res["seed"]
    return placement_record(
        res["scene"]["robot"],
        res["scene"]["nozzle_offset_m"],
        [best["z"][k] for k in PLACEMENT_VARIABLES],
        seed=dict(z={k: seed["z"][k] for k in PLACEMENT_VARIABLES}, **_metrics_of(seed)),
        optimum=_metrics_of(best),
        source=dict(
            study="jaxkin place", argv=list(argv), run_id=run_id, solver=res["solver"],
            note="the best feasible iterate of the multi-start optimiser (exact metrics)",
        ),
    )  # fmt: skip


def _metrics_of(d: dict) -> dict:
    return {k: v for k, v in d.items() if k != "z"}


def compute(args) -> dict:
    """Run the study; returns the raw results (also the arrays the figures need)."""
    import jax
    import jax.numpy as jnp

    from jaxkin.inverse import BRANCH_LABELS
    from jaxkin.painting import optimiser as po
    from jaxkin.painting import placement as pl
    from jaxkin.painting import scene as sc

    quick = args.quick
    scene = _scene(args)
    robot = sc.robot_for(scene)
    ur = robot.family == "ur"
    solver = args.solver.replace("-", "_")
    branch = pl.DEFAULT_BRANCH if args.branch is None else int(args.branch)
    steps = args.steps or (40 if quick else 150)
    n_starts = args.starts or (4 if quick else 8)
    grid_shape = tuple(args.grid) if args.grid else ((6, 5, 3, 2) if quick else (40, 25, 10, 10))
    lo, hi = pl.bounds(scene)
    names = pl.VARIABLES
    free = pl.PLACEMENT.copy()
    # base yaw is a pure joint-1 offset for a UR, whose ±360° joint 1 it never limits: held
    free[pl.VARIABLES.index("yaw")] = not ur
    n_via = scene.n_samples
    res: dict = dict(
        scene=sc.scene_to_dict(scene),
        robot=dict(name=robot.name, n_joints=robot.n_joints, source=sc.robot_source(scene)),
        solver=solver,
        branch=dict(index=branch, label=BRANCH_LABELS[branch]) if ur else None,
        variables=list(names),
        free=[n for n, f in zip(names, free, strict=True) if f],
        bounds=dict(lo=lo.tolist(), hi=hi.tolist()),
        temperatures=pl.TEMPERATURES,
        margin_scales=dict(zip(pl.MARGINS, pl.MARGIN_SCALES.tolist(), strict=True)),
        weights=dict(manipulability=1.0, velocity=1.0, penalty=100.0),
        environment=_common.environment(),
    )

    # candidates (screen, sweep): the closed form for a UR (the fast path), LM for any arm
    evaluator = po.make_evaluator(robot, scene, branch, solver="closed_form" if ur else "lm")
    eval_jit = jax.jit(evaluator)

    def evaluate(Z):
        return _common.to_numpy(eval_jit(jnp.asarray(Z)))

    # the exact metrics of an optimiser's result: its own path (LM), or the closed form
    def with_objective(m):
        return {**m, "objective": pl.exact_objective(m)}

    if solver == "lm":
        at_path = jax.jit(
            jax.vmap(
                lambda z, q: with_objective(pl.metrics_lm(robot, scene, z, q, config=pl.PATH_IK))
            )
        )

        def final_metrics(out):
            return _common.to_numpy(at_path(jnp.asarray(out["z"]), jnp.asarray(out["q"])))
    else:
        at_branch = jax.jit(jax.vmap(lambda z: with_objective(pl.metrics(robot, scene, z, branch))))

        def final_metrics(out):
            return _common.to_numpy(at_branch(jnp.asarray(out["z"])))

    def summary(m, k):
        return _as_metrics({key: v[k] for key, v in m.items()}, pl.MARGINS)

    # 1. the seed
    z_seed = pl.seed_variables(scene)
    seed_out = dict(z=z_seed[None])
    if solver == "lm":
        first_path = jax.jit(lambda z: pl.initial_path(robot, scene, z, branch))
        seed_out["q"] = np.asarray(first_path(jnp.asarray(z_seed)))[None]
    seed = summary(final_metrics(seed_out), 0)
    res["seed"] = dict(z=_z_dict(z_seed, names), **seed)
    print(f"seed placement: {seed}")

    # 2. the optimiser: screen, starts, run (compile, then the timed run)
    n_screen = 64 if quick else 256
    screen = po.screen_candidates(scene, n_screen, free)
    s_out, screen_first = _common.call_timed(lambda: evaluate(screen))
    s_out, screen_run = _common.call_timed(lambda: evaluate(screen))
    t_screen_first, t_screen = screen_first.wall_s, screen_run.wall_s
    starts = po.best_starts(scene, screen, s_out, n_starts)

    def optimise(solver_):
        progress = OptimiserProgress(steps)
        run = po.make_optimiser(
            robot, scene, branch, solver=solver_, free=free, steps=steps,
            learning_rate=args.lr, progress=progress,
        )  # fmt: skip
        print(f"optimiser ({solver_}): {n_starts} starts x {steps} Adam steps (compiling...)")
        out, first = _common.call_timed(lambda: _common.to_numpy(run(starts)))
        progress.close()  # the same compiled run, timed without printing
        t_run = _common.best_of(lambda: run(starts)["z"], repeats=2).run_s
        return run, out, first.wall_s, t_run

    run, opt, t_opt_first, t_opt = optimise(solver)
    m_opt = final_metrics(opt)
    k = int(np.argmin(np.where(m_opt["feasible"], m_opt["objective"], np.inf)))
    z_best = opt["z"][k]
    best = summary(m_opt, k)
    if solver == "lm":
        smooth_f = pl.objective_lm(robot, scene, jnp.asarray(z_best), jnp.asarray(opt["q"][k]))[0]
    else:
        smooth_f = pl.objective(robot, scene, jnp.asarray(z_best), branch)
    gaps = dict(
        manipulability=float(m_opt["manipulability"][k] - m_opt["manipulability_smooth"][k]),
        peak_velocity=float(m_opt["peak_velocity_smooth"][k] - m_opt["peak_velocity"][k]),
        margins={
            n: float(a - b)
            for n, a, b in zip(
                pl.MARGINS, m_opt["margins"][k], m_opt["margins_smooth"][k], strict=True
            )
        },  # fmt: skip
        objective=float(smooth_f) - best["objective"],
    )
    res["optimiser"] = dict(
        solver=solver,
        steps=steps,
        starts=n_starts,
        learning_rate=args.lr,
        schedule="cosine decay to 5 %",
        warm_ik_max_iters=pl.WARM_IK.max_iters if solver == "lm" else None,
        screen=dict(candidates=n_screen, seconds=t_screen, first_call_seconds=t_screen_first),
        compile_and_first_run_seconds=t_opt_first,
        run_seconds=t_opt,
        total_seconds_after_compile=t_opt + t_screen,
        start_z=starts.tolist(),
        final_z=opt["z"].tolist(),
        final_objective_exact=m_opt["objective"].tolist(),
        final_feasible=m_opt["feasible"].tolist(),
        best_start=k,
        best=dict(z=_z_dict(z_best, names), **best),
        smooth_gap=gaps,
        improvement=dict(
            manipulability_ratio=best["manipulability"] / max(seed["manipulability"], 1e-12),
            peak_velocity_ratio=best["peak_velocity"] / seed["peak_velocity"],
            objective_delta=best["objective"] - seed["objective"],
        ),
    )
    res["_history"] = opt["history"]
    res["_path"] = opt["path"]
    print(f"optimum (start {k}): {best}")
    print(f"optimisation: {t_opt:.2f} s after compilation (+ screen {t_screen:.2f} s)")

    # the UR closed form from the same starts: the cross-check of the LM optimiser
    if ur and solver == "lm" and not args.no_check:
        _, cf, t_cf_first, t_cf = optimise("closed_form")
        f_lm, f_cf = opt["objective"], cf["objective"]
        q_cf = np.asarray(jax.jit(jax.vmap(lambda z: pl.solve_path(robot, scene, z, branch)[0]))(
            jnp.asarray(opt["z"])))  # fmt: skip
        # per start: compared where both runs end feasible (from an infeasible start the two
        # solvers' penalty paths differ, and neither result is a placement)
        both = np.asarray(m_opt["feasible"]) & np.asarray(evaluate(cf["z"])["feasible"])
        res["closed_form_check"] = dict(
            run_seconds=t_cf,
            compile_and_first_run_seconds=t_cf_first,
            objective_lm=f_lm.tolist(),
            objective_closed_form=f_cf.tolist(),
            optimum_objective_gap=float(abs(np.min(f_lm) - np.min(f_cf))),
            starts_compared=int(both.sum()),
            max_objective_gap=float(np.max(np.abs(f_lm - f_cf)[both], initial=0.0)),
            max_z_gap=float(np.max(np.abs(opt["z"] - cf["z"])[both], initial=0.0)),
            max_path_gap_rad=float(np.max(np.abs(opt["q"] - q_cf))),
        )
        print(
            f"closed-form optimiser from the same starts: optimum objective gap "
            f"{res['closed_form_check']['optimum_objective_gap']:.1e} (per start ≤ "
            f"{res['closed_form_check']['max_objective_gap']:.1e} over the "
            f"{res['closed_form_check']['starts_compared']} starts both end feasible), "
            "placement gap "
            f"{res['closed_form_check']['max_z_gap']:.1e}, path gap (LM vs closed form at the "
            f"LM optimum) {res['closed_form_check']['max_path_gap_rad']:.1e} rad"
        )

    # 3. the sweep (the closed form: UR family only)
    if ur and not args.no_sweep:
        Z = po.grid(scene, grid_shape)
        n = len(Z)
        per_step = args.chunk or _backend.choice("sweep_chunk")
        chunk = max(1, min(per_step, math.ceil(n / jax.local_device_count())))
        warm = po.grid(scene, grid_shape)[: chunk * jax.local_device_count()]
        _, warming = _common.call_timed(lambda: po.sweep(evaluator, warm, chunk_size=chunk))
        t_warm = warming.wall_s
        print(f"sweep: {n} candidates x {n_via} via-points (chunk {chunk} per device)...")
        line = ProgressLine(n, "  sweep candidates")
        sw, sweeping = _common.call_timed(
            lambda: po.sweep(evaluator, Z, chunk_size=chunk, progress=lambda k, _: line.update(k))
        )
        line.close()
        t_sweep = sweeping.wall_s
        feas = sw["feasible"]
        obj = np.where(feas, sw["objective"], np.inf)
        g = int(np.argmin(obj))
        res["sweep"] = dict(
            grid_shape=list(grid_shape),
            grid_variables=["x", "y", "z", "standoff"],
            candidates=n,
            via_points=n_via,
            chunk_per_device=chunk,
            compile_and_first_chunk_seconds=t_warm,
            seconds=t_sweep,
            ik_solves_per_second=n * n_via / t_sweep,
            feasible_share=float(np.mean(feas)),
            best=dict(
                index=g,
                z=_z_dict(Z[g], names),
                objective=float(sw["objective"][g]),
                manipulability=float(sw["manipulability"][g]),
                peak_velocity=float(sw["peak_velocity"][g]),
            ),
            resolution={
                nm: float((hi[i] - lo[i]) / max(c - 1, 1))
                for nm, i, c in zip(
                    ("x", "y", "z", "standoff"), (0, 1, 2, 5), grid_shape, strict=True
                )
            },
            optimiser_at_least_as_good=bool(best["objective"] <= float(sw["objective"][g]) + 1e-9),
            optimiser_faster=bool(t_opt + t_screen < t_sweep),
        )
        res["_sweep"] = dict(Z=Z, **sw)
        print(
            f"sweep: {t_sweep:.1f} s, {n * n_via / t_sweep:,.0f} IK solves/s, best grid "
            f"objective {float(sw['objective'][g]):.4f} vs optimiser {best['objective']:.4f}"
        )

    # 4. Pareto front: weights swept, every (weight, start) pair in one vmapped run
    if not args.no_pareto:
        # one weight per start (the same batch size: no recompilation), all from the optimum
        alphas = np.linspace(0.05, 0.95, n_starts)
        Zs = np.repeat(z_best[None], n_starts, 0)
        w = pl.Weights(manipulability=2 * (1 - alphas), velocity=2 * alphas, penalty=100.0)
        par, pareto_clock = _common.call_timed(lambda: _common.to_numpy(run(Zs, w)))
        t_par = pareto_clock.wall_s
        pm = evaluate(par["z"])
        front = []
        for j, al in enumerate(alphas):
            front.append(
                dict(
                    alpha=float(al),
                    feasible=bool(pm["feasible"][j]),
                    manipulability=float(pm["manipulability"][j]),
                    peak_velocity=float(pm["peak_velocity"][j]),
                    z=_z_dict(par["z"][j], names),
                )
            )
        res["pareto"] = dict(
            objective="2·(1−α)·(−margin) + 2·α·peak_ratio + penalty",
            seconds=t_par,
            front=front,
        )
    return res


# ---------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------


def _markdown(res: dict) -> str:
    from jaxkin.studies._markdown import markdown_table

    s, o = res["seed"], res["optimiser"]
    b = o["best"]
    lines = [
        "# Placement study (`jaxkin place`)",
        "",
        f"Robot: {res['robot']['name']}; path IK: {res['solver']}"
        + (f", closed-form branch {res['branch']['label']}" if res["branch"] else "")
        + f"; free variables: {', '.join(res['free'])}.",
        "",
    ]
    rows = []
    for name, r in (("seed (manual)", s), ("optimised", b)):
        z = r["z"]
        rows.append(
            [name, f"{z['x']:+.3f}", f"{z['y']:+.3f}", f"{z['z']:+.3f}", f"{z['yaw']:+.3f}",
             f"{z['x0']:+.3f}", f"{z['standoff']:.3f}", f"{r['manipulability']:.3f}",
             f"{r['peak_velocity']:.3f}", f"{r['objective']:+.4f}", str(r["feasible"])]
        )  # fmt: skip
    head = ["", "base x [m]", "base y [m]", "base z [m]", "yaw [rad]", "door x0 [m]",
            "stand-off [m]", "manipulability margin", "peak q̇/q̇max", "objective",
            "feasible"]  # fmt: skip
    lines.append(markdown_table(head, rows))
    lines += [
        "",
        f"Optimiser: {o['starts']} starts × {o['steps']} Adam steps, "
        f"{o['run_seconds']:.2f} s after compilation (+ {o['screen']['seconds']:.2f} s screen of "
        f"{o['screen']['candidates']} candidates; compile + first run "
        f"{o['compile_and_first_run_seconds']:.1f} s).",
        "Smooth-surrogate gap at the optimum: manipulability "
        f"{o['smooth_gap']['manipulability']:.4f}, "
        f"peak velocity {o['smooth_gap']['peak_velocity']:.4f}, objective "
        f"{o['smooth_gap']['objective']:.4f}.",
    ]
    if "sweep" in res:
        w = res["sweep"]
        lines += [
            "",
            f"Sweep: {w['candidates']:,} candidates × {w['via_points']} via-points in "
            f"{w['seconds']:.1f} s ({w['ik_solves_per_second']:,.0f} via-point IK solves/s, "
            f"with all metrics), {100 * w['feasible_share']:.1f} % feasible; best grid cell "
            f"objective {w['best']['objective']:+.4f} (optimiser {b['objective']:+.4f}: "
            f"at least as good = {w['optimiser_at_least_as_good']}, faster = "
            f"{w['optimiser_faster']}).",
        ]
    if "pareto" in res:
        rows = [
            [f"{r['alpha']:.2f}", f"{r['manipulability']:.3f}", f"{r['peak_velocity']:.3f}",
             str(r["feasible"])]
            for r in res["pareto"]["front"]
        ]  # fmt: skip
        head = ["α", "manipulability margin", "peak q̇/q̇max", "feasible"]
        lines += ["", "Pareto front (α: weight on the peak velocity):", "",
                  markdown_table(head, rows)]  # fmt: skip
    env = res["environment"]
    lines += ["", f"Environment: jax {env['versions']['jax']}, {env['n_devices']} device(s) "
              f"{env['devices']}, load average {env['load_average_start']}."]  # fmt: skip
    return "\n".join(lines) + "\n"


def _json_ready(res: dict) -> dict:
    return {k: v for k, v in res.items() if not k.startswith("_")}


def _check_args(args) -> None:
    """Reject option values the study cannot use (:class:`CliError` naming the option)."""
    from jaxkin.studies._io import CliError

    def need(ok: bool, option: str, expected: str, got) -> None:
        if not ok:
            raise CliError(f"{option} must be {expected}, got {got}")

    for option, value in (
        ("--steps", args.steps),
        ("--starts", args.starts),
        ("--chunk", args.chunk),
        ("--candidates", args.candidates),
    ):
        need(value is None or value >= 1, option, "at least 1", value)
    need(args.grid is None or min(args.grid) >= 1, "--grid", "4 counts of at least 1", args.grid)
    need(args.branch is None or 0 <= args.branch <= 7, "--branch", "in 0..7", args.branch)
    need(math.isfinite(args.lr) and args.lr > 0, "--lr", "a positive number", args.lr)
    need(not (args.speeds and args.times), "--speeds", "given without --times", "both")
    need(
        not args.speeds or all(math.isfinite(v) and 0 <= v <= 2 for v in args.speeds),
        "--speeds",
        "in [0, 2] m/s",
        args.speeds,
    )
    need(
        not args.times or all(math.isfinite(v) and v > 0 for v in args.times),
        "--times",
        "positive [s]",
        args.times,
    )
    need(not (args.times and args.config), "--times", "used with the default scene", "--config")


def main(argv=None) -> int:
    """Entry point of ``jaxkin place``; returns the exit code (2 for a bad option, scene or
    output folder: one line on stderr, checked before the computation)."""
    from jaxkin.studies._io import guarded

    return guarded("jaxkin place", lambda: _main(argv))


def _main(argv) -> int:
    from jaxkin.studies import _io

    args = _parser().parse_args(argv)
    _check_args(args)
    _common.enable_x64()
    scene = _scene(args)  # a bad scene or robot fails here, before the computation
    if args.solver == "closed-form":
        from jaxkin.painting.scene import robot_for

        if robot_for(scene).family != "ur":
            raise _io.CliError(f"--solver closed-form needs a UR arm, got {scene.robot!r}")
    suffix = "_quick" if args.quick else ""
    run_name = f"placement{suffix}"
    if args.speeds or args.times:
        name = "placement_time.json" if args.times else "placement_speed.json"
        path = _io.check_folder(args.out, "--out") / name
        res = speed_study(args)
        _common.write_json(path, res)
        best = res.get("shortest_feasible_T", res.get("fastest_feasible_speed"))
        print(f"limit found: {best}; wrote {path}")
        return 0
    out_dir = _io.check_run_folder(args.out, run_name, "--out")
    _io.check_folder(args.figures, "--figures")
    res = compute(args)
    from jaxkin.studies.place_figures import placement_figures

    figs = placement_figures(res, args.figures)
    files = (
        f"placement{suffix}.json",
        f"placement_sweep{suffix}.npz",
        f"placement{suffix}.md",
        f"base_placement{suffix}.json",
    )
    meta = dict(
        study="jaxkin place",
        argv=list(sys.argv[1:] if argv is None else argv),
        figures=dict(folder=str(args.figures), sha256={Path(f).name: _io.sha256(f) for f in figs}),
    )
    with _io.RunFolder(out_dir, run_name, meta=meta, legacy=files) as run:
        res["run_id"] = run.run_id
        run.write_text(files[0], _common.to_json(_json_ready(res)))
        if res["optimiser"]["best"]["feasible"]:  # a placement file only for a feasible optimum
            record = placement_file_record(res, meta["argv"], run.run_id)
            run.write_text(files[3], _common.to_json(_json_ready(record), indent=2))
        if "_sweep" in res:
            sw = res["_sweep"]
            np.savez_compressed(
                run.path(files[1]),
                history=res["_history"],
                path=res["_path"],
                **{k: np.asarray(v) for k, v in sw.items()},
            )
        run.write_text(
            files[2],
            _markdown(res) + f"\nRun `{run.run_id}`; `manifest.json` lists its files.\n",
        )
    print(
        f"published run {run.run_id} in {run.link}/: {', '.join(sorted(run.files))}; "
        + ", ".join(figs)
    )
    return 0
