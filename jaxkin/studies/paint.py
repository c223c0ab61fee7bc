"""``jaxkin paint``: plan, verify and export an arm (default the UR5e) painting a moving door.

The scene's robot (``robot.preset``, ``robot.urdf``, or ``--robot NAME``) is a UR preset —
via-points by LM seeded by the UR closed form, the det-J factor checks, a URScript program —
or any other arm: via-points by LM alone, a generic singularity check (least singular value of
the tool Jacobian), the CSV and the JointTrajectory but no ``paint.script`` (URScript drives
only UR controllers).

Computes first (one jitted call of :func:`jaxkin.painting.planner.plan_and_verify` for the plan
and the seed's baseline) while two child processes draw the figures and the animation
(:mod:`jaxkin.studies._render`, fed the results as they come), then publishes the run's files
together in ``<out>/paint/`` (:class:`jaxkin.studies._io.RunFolder`): the report (JSON,
Markdown), the trajectory CSV, the fine-grid NPZ, ``manifest.json`` and — only when every gating
check passes — the robot programs: the ROS 2 JointTrajectory ``paint_trajectory.yaml`` / ``.json``
and, for a UR, the URScript ``paint.script`` (the exports: :mod:`jaxkin.studies.export`).
Exit code 0 when every gating check passes, 1 when the plan is infeasible (the failing checks
are named with their margins; the report is written, no robot program), 2 for a bad command
line, configuration or output folder (checked before the computation; nothing is written), 3
for an internal error.

(About 600 lines: the command's options, the run, and the report it writes — its JSON fields and
its Markdown — belong together; the figures and the exports are their own modules.)
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

import numpy as np

from jaxkin.studies import export
from jaxkin.studies.export import urscript as urscript
from jaxkin.studies.export import write_trajectory_csv


def default_cache_dir() -> Path:
    """JAX's persistent compilation cache for jaxkin: ``$JAXKIN_CACHE_DIR`` or the user cache."""
    env = os.environ.get("JAXKIN_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jaxkin" / "jax-cache"


PROG = "jaxkin paint"
RUN_NAME = "paint"  # the run folder <out>/paint/
#: the files earlier versions wrote straight into --out; removed there after a run publishes
LEGACY_FILES = (
    "paint_report.json",
    "paint_report.md",
    "paint_trajectory.csv",
    "paint_fine.npz",
    "paint.script",
)


def _parser() -> argparse.ArgumentParser:
    from jaxkin.studies._io import ArgumentParser

    p = ArgumentParser(
        prog=PROG,
        description="Plan, verify and export the UR5e painting a triangle on a moving door.",
    )
    p.add_argument("--config", help="scene TOML overriding the shipped defaults")
    p.add_argument(
        "--robot",
        help="robot preset overriding the scene's robot (a UR preset: ur3e, ur5e, ur10e, "
        "ur16e; a shipped URDF arm: panda, xarm7, ur5, kinova_j2s6s200)",
    )
    p.add_argument(
        "--placement",
        help="a placement file (base_placement.json) or report of `jaxkin place`: plan at its "
        "optimised base placement, door offset and stand-off (default: the scene's placement)",
    )
    p.add_argument(
        "--manual-placement",
        action="store_true",
        help="plan at the scene's manual placement ([base], conveyor.x0_m, standoff.nominal_m), "
        "not its placement file",
    )
    p.add_argument(
        "--out", default="results", help="results folder; the run is published in <out>/paint/"
    )
    p.add_argument("--figures", default="figures", help="figure folder")
    p.add_argument("--no-figures", action="store_true", help="skip figures and animation")
    p.add_argument("--no-gif", action="store_true", help="skip the animation")
    p.add_argument("--cache-dir", default=None, help="JAX compilation cache (default user cache)")
    p.add_argument("--no-cache", action="store_true", help="disable the compilation cache")
    p.add_argument("--repeats", type=int, default=5, help="timed repeats of plan + verify (>= 1)")
    p.add_argument("--quiet", action="store_true", help="no progress log")
    g = p.add_argument_group("robot program (URScript)")
    g.add_argument(
        "--servo-hz",
        type=int,
        choices=(100, 500),
        default=100,
        help="servoj rate of paint.script: 100 Hz (default) or the controller's 500 Hz",
    )
    g.add_argument(
        "--conveyor",
        choices=("trigger", "tracking"),
        default="trigger",
        help="trigger: open-loop start on the door trigger (default); tracking: UR conveyor "
        "tracking from a belt encoder, streaming the door-relative motion",
    )
    g.add_argument(
        "--encoder-ticks-per-m",
        type=float,
        default=None,
        help="belt encoder ticks per metre (required with --conveyor tracking)",
    )
    g.add_argument(
        "--valve-lead-s",
        type=float,
        default=0.0,
        help=f"switch the spray valve this much before the spray window [s], "
        f"0-{export.VALVE_LEAD_MAX_S:g} (default 0)",
    )
    return p


def _exported_span(scene) -> tuple[int, float]:
    """The exported motion: lead-in, spray window, lead-out — ``(lead samples at dt, its
    duration [s])``."""
    n_lead = int(round(scene.lead / scene.dt))
    return n_lead, scene.T + 2 * n_lead * scene.dt


def _spray_window(scene, t):
    """``(n,)`` whether the valve is open at the exported sample times ``t`` [s]."""
    return (t >= -1e-12) & (t <= scene.T + 1e-12)


def _check_program_args(args, scene):
    """The robot-program options, checked against the scene before anything is computed."""
    from jaxkin.studies._io import CliError

    lead = args.valve_lead_s
    if not 0.0 <= lead <= export.VALVE_LEAD_MAX_S:  # NaN fails too
        raise CliError(f"--valve-lead-s must be in [0, {export.VALVE_LEAD_MAX_S:g}] s, got {lead}")
    if args.conveyor == "tracking":
        ticks = args.encoder_ticks_per_m
        if ticks is None:
            raise CliError("--conveyor tracking needs --encoder-ticks-per-m (belt encoder)")
        if not 0.0 < ticks <= 1e9:
            raise CliError(f"--encoder-ticks-per-m must be in (0, 1e9], got {ticks}")
    elif args.encoder_ticks_per_m is not None:
        raise CliError("--encoder-ticks-per-m applies only to --conveyor tracking")
    n_lead, span = _exported_span(scene)
    intervals = span * args.servo_hz
    if abs(intervals - round(intervals)) > 1e-6:
        raise CliError(
            f"--servo-hz {args.servo_hz}: the motion's {span:g} s is not a whole number of "
            f"{1 / args.servo_hz:g} s periods"
        )


class _Log:
    def __init__(self, quiet: bool, clock):
        self.quiet, self.clock = quiet, clock

    def __call__(self, msg: str):
        if not self.quiet:
            print(f"[{self.clock.wall_s:6.2f} s] {msg}", flush=True)


def _cache_folder(args) -> Path | None:
    """The compilation cache folder, checked: an explicit ``--cache-dir`` that cannot be
    written is an error; the default one is skipped with a note."""
    from jaxkin.studies._io import CliError, check_folder

    if args.no_cache:
        return None
    if args.cache_dir:
        return check_folder(args.cache_dir, "--cache-dir")
    try:
        return check_folder(default_cache_dir(), "the default compilation cache")
    except CliError as exc:
        print(f"{PROG}: note: {exc}; running without the compilation cache", file=sys.stderr)
        return None


def _enable_cache(path: Path | None):
    import jax

    if path is None:
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    return path


def _with_placement(scene, path):
    """``scene`` at the placement of a placement file or ``jaxkin place`` report
    (:func:`jaxkin.painting.scene.with_placement`; :class:`CliError` for an unreadable file
    or one optimised for another robot or tool)."""
    from jaxkin.painting.scene import SceneError, with_placement
    from jaxkin.studies._io import CliError

    try:
        return with_placement(scene, path)
    except SceneError as exc:
        raise CliError(f"--placement {path!r}: {exc}") from None


def placement_summary(scene) -> dict:
    """The report's placement section: the manual (seed) placement and the one planned at,
    side by side, with the placement study's metrics of each where a placement file gives
    them."""
    from jaxkin.painting.scene import PLACEMENT_VARIABLES, read_placement

    manual = dict(zip(PLACEMENT_VARIABLES, scene.manual_placement, strict=True))
    used = [*np.asarray(scene.base_xyz, float), scene.base_yaw, scene.x0, scene.standoff_nominal]
    out = dict(
        source="placement file" if scene.placement_file else "manual",
        file=scene.placement_file,
        manual=dict(z=manual),
        chosen=dict(z=dict(zip(PLACEMENT_VARIABLES, map(float, used), strict=True))),
    )
    if scene.placement_file:
        rec = read_placement(scene.placement_file)
        keys = ("feasible", "manipulability", "peak_velocity", "objective")
        out["manual"].update({k: rec["seed"].get(k) for k in keys})
        out["chosen"].update({k: rec["optimum"].get(k) for k in keys})
        out["made_by"] = rec["source"]
    return out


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


def check_rows(checks: dict, robot=None) -> list[dict]:
    """Report rows (name, description, value, limit, worst margin, pass, gating) of a check set
    (the checks of ``robot``, :func:`jaxkin.painting.checks.checks_for`; default the UR ones)."""
    from jaxkin.painting.checks import CHECKS, GATING, checks_for

    if robot is not None:
        CHECKS, GATING = checks_for(robot)  # noqa: N806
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
    from jaxkin.studies._markdown import markdown_table

    rows = []
    for rp, rb in zip(rows_plan, rows_base, strict=True):
        unit = rp["unit"]
        mark = "pass" if rp["passed"] else "**FAIL**"
        mark_b = "pass" if rb["passed"] else "**FAIL**"
        if not rp["gating"]:
            mark += " (info)"
        rows.append(
            [rp["description"], _fmt(rp["value"], unit), _fmt(rp["limit"], unit),
             _fmt(rp["worst_margin"], unit), mark, _fmt(rb["value"], unit), mark_b]
        )  # fmt: skip
    head = ["check", "plan: value", "limit", "margin", "plan", "seed timing: value", "seed"]
    return markdown_table(head, rows)


def _ik_text(report: dict) -> str:
    """The report's IK paragraph: LM seeded by the closed form (UR), or LM alone."""
    s, ik, plan = report["scene"], report["plan"]["ik"], report["plan"]
    step = (
        f"largest joint step between neighbouring via-points {plan['max_joint_step_rad']:.3g} rad"
    )
    verified = (
        f"Verified on {plan['n_fine']} samples at {s['verify_hz']:g} Hz (spray window and leads)."
    )
    if ik["closed_form_gap_rad"] is None:
        return (
            f"IK: batched Levenberg–Marquardt alone (no closed form for this arm), nozzle "
            f"position and axis: the first via-point from {ik['seeds']} seeds around the "
            f"mid-range configuration, then all {ik['via_points']} via-points seeded by it and "
            f"continued from solved neighbours: {ik['converged']} converged, errors ≤ "
            f"{ik['pos_err_max_m']:.1e} m / {ik['rot_err_max_rad']:.1e} rad, ≤ "
            f"{ik['iterations_max']} iterations; {step}; no closed form to compare with. "
            + verified
        )
    return (
        f"IK: batched Levenberg–Marquardt over all {ik['via_points']} via-points, seeded by the "
        f"closed form on branch {plan['branch_label']}: {ik['converged']} converged, "
        f"errors ≤ {ik['pos_err_max_m']:.1e} m / {ik['rot_err_max_rad']:.1e} rad, "
        f"≤ {ik['iterations_max']} iterations; LM and the closed form agree to "
        f"{ik['closed_form_gap_rad']:.1e} rad; {step}. " + verified
    )


def _singularity_text(report: dict) -> str:
    plan = report["plan"]
    if plan["singularity_joint_distance_rad"] is None:
        return (
            "Least singular value of the 6×n tool Jacobian along the motion: "
            f"{plan['singularity_min']['sigma_min']:.3g} (the UR det-J factors do not apply "
            "to this arm)."
        )
    return (
        "Closest joint-space approach to each singularity family along the path "
        "(jaxkin.singularity.family_distances): "
        + ", ".join(f"{k} {v:.3f} rad" for k, v in plan["singularity_joint_distance_rad"].items())
        + "."
    )


def film_summary(film: dict, model, seconds: float) -> dict:
    """The report's film section: the metrics of
    :func:`jaxkin.painting.film.film_report` (no map arrays), the spray ``model`` it was
    computed with and the cost."""
    keys = [k for k in film if k not in ("x", "z", "thickness_um", "vertices")]
    return dict(
        {k: film[k] for k in keys},
        model=dict(
            footprint="Gaussian, width linear in distance; cos(incidence)/distance² on the door",
            solids_flow_m3ps=float(model.solids_flow),
            transfer_efficiency=float(model.transfer_efficiency),
            sigma_ref_m=float(model.sigma_ref),
            standoff_ref_m=float(model.standoff_ref),
        ),
        grid=dict(cells=int(film["thickness_um"].size), cell_m=float(film["x"][1] - film["x"][0])),
        seconds=seconds,
    )


def _film_text(f: dict) -> str:
    b = ", ".join(f"V{i + 1} ×{x:.2f}" for i, x in enumerate(f["corner_buildup"]))
    return (
        f"Dry film (spray model of `jaxkin.painting.film`: {f['model']['footprint']}; "
        f"{1e6 * f['model']['solids_flow_m3ps']:.2f} ml/s of solids, transfer efficiency "
        f"{f['model']['transfer_efficiency']:.2f}, σ = {1e3 * f['model']['sigma_ref_m']:.0f} mm "
        f"at {1e3 * f['model']['standoff_ref_m']:.0f} mm) integrated along the verified 1 kHz "
        f"motion with the valve open during the spray window, on {f['grid']['cells']:,} cells "
        f"of {1e3 * f['grid']['cell_m']:.0f} mm: mean **{f['mean_um']:.1f} µm** on the edges' "
        f"centre line (a straight stroke at the nominal speed: {f['peak_stripe_um']:.1f} µm); "
        f"across the stripe (±{1e3 * f['band_m']:.1f} mm) coefficient of variation "
        f"**{f['band_cv']:.3f}**, min/max {f['band_min_um']:.1f}/{f['band_max_um']:.1f} µm; "
        f"corner build-up (peak within {1e3 * f['corner_radius_m']:.0f} mm of a vertex over the "
        f"edge mean) {b}. Map: `paint_film.png`."
    )


def _shown_path(path: str) -> str:
    """A placement file's path as the report shows it (a shipped one relative to the
    package)."""
    marker = os.sep + os.path.join("jaxkin", "painting", "placements") + os.sep
    if marker in path:
        return "jaxkin/painting/placements/" + path.split(marker)[-1] + " (shipped)"
    return path


def _placement_table(pl: dict) -> str:
    """The manual and the chosen placement side by side (Markdown)."""

    def cell(d, k, scale=1.0, fmt=".3f"):
        x = d["z"][k] if k in d["z"] else d.get(k)
        if x is None:
            return "—"
        if isinstance(x, bool):
            return "yes" if x else "no"
        return f"{scale * x:{fmt}}"

    rows = [
        ("base x [m]", "x", 1.0, ".3f"),
        ("base y [m]", "y", 1.0, ".3f"),
        ("base z [m]", "z", 1.0, ".3f"),
        ("base yaw [°]", "yaw", 180.0 / np.pi, ".1f"),
        ("door offset x0 [m]", "x0", 1.0, ".3f"),
        ("stand-off [m]", "standoff", 1.0, ".3f"),
        ("feasible (placement study)", "feasible", 1.0, ""),
        ("manipulability margin", "manipulability", 1.0, ".3g"),
        ("peak joint-speed ratio", "peak_velocity", 1.0, ".3g"),
    ]
    from jaxkin.studies._markdown import markdown_table

    chosen = "chosen (placement file)" if pl["file"] else "chosen (= manual)"
    body = [
        [label, cell(pl["manual"], k, scale, fmt), cell(pl["chosen"], k, scale, fmt)]
        for label, k, scale, fmt in rows
    ]
    return markdown_table(["", "manual (seed)", chosen], body, "lrr")


def _markdown(report: dict, table: str) -> str:
    s = report["scene"]
    t = report["timing"]
    robot = report["robot"]
    ros = (
        "ROS 2: `paint_trajectory.yaml` / `.json` (`trajectory_msgs/msg/JointTrajectory`, "
        "one point per row of `paint_trajectory.csv`)."
    )
    if report["feasible"] and robot["program"]:
        opt = robot["program_options"]
        program = (
            f"Robot programs: `paint.script` (URScript, one `servoj` per {1e3 / opt['servo_hz']:g}"
            f" ms, conveyor: {opt['conveyor']}, valve lead {opt['valve_lead_s']:g} s); " + ros
        )
    elif report["feasible"]:
        program = "No URScript was written: URScript drives only UR controllers. " + ros
    else:
        program = "No robot program was written: the plan fails a gating check."
    lines = [
        "# jaxkin paint — report",
        "",
        f"Robot: {robot['name']} ({robot['n_joints']} joints) — {robot['source']}.",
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
        "## Placement",
        "",
        (
            f"Planned at the placement of `{_shown_path(report['placement']['file'])}` (made by "
            f"`{report['placement']['made_by'].get('study')}`, run "
            f"`{report['placement']['made_by'].get('run_id')}`); the placement study's metrics "
            "of the scene's manual placement beside it."
            if report["placement"]["file"]
            else "Planned at the scene's manual placement (no placement file)."
        ),
        "",
        _placement_table(report["placement"]),
        "",
        "## Film thickness",
        "",
        _film_text(report["film"]),
        "",
        "**Result: "
        + ("FEASIBLE — every gating check passes**" if report["feasible"] else "INFEASIBLE**")
        + ("" if report["feasible"] else f" (failing: {', '.join(report['failing'])})"),
        "",
        program + f" Run `{report['run_id']}`; `manifest.json` lists this run's files with their "
        "SHA-256.",
        "",
        _ik_text(report),
        "",
        table,
        "",
        "Margins are limit minus value (worst joint / link); positive passes. "
        f"Torques are recursive Newton–Euler with {robot['inertias']} and the payload; "
        "the seed checked only static gravity torques: peak "
        f"{report['plan']['static_gravity_peak_Nm']} N·m (plan path).",
        "",
        f"Paint speed: nominal {report['plan']['nominal_speed_mps']:.4g} m/s; "
        f"{100 * report['plan']['speed_share']:.1f} % of the spray window within "
        f"±{100 * s['speed_band']:.0f} % (seed timing: "
        f"{100 * report['baseline']['speed_share']:.1f} %). "
        f"Largest geometric distance of the nozzle from the triangle: "
        f"{1e3 * report['plan']['path_error_max_m']:.4g} mm. " + _singularity_text(report),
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
        *_phase_lines(t),
        "",
    ]
    return "\n".join(lines)


def _phase_lines(t: dict) -> list[str]:
    """The Markdown timing lines of the command's steps and of the figure process."""
    lines = []
    if t.get("phases_s"):
        steps = ", ".join(f"{k.replace('_', ' ')} {v:.2f}" for k, v in t["phases_s"].items())
        lines.append(f"- the command's steps, wall seconds in order: {steps}")
    if t.get("figures_s"):
        figs = ", ".join(f"{k} {v:.2f}" for k, v in t["figures_s"].items())
        lines.append(f"- figures, drawn by child processes alongside the steps above [s]: {figs}")
    return lines


# ---------------------------------------------------------------------------------------
# the computation (one jitted call): plan + verify both laws, export samples, figure arrays
# ---------------------------------------------------------------------------------------

N_FRAMES = 36  # animation frames
#: the film map's cell [m]: 4 mm resolves the footprint (σ ≈ 12 mm at the optimised stand-off)
#: at a quarter of the 2 mm library default's cost (metrics within 1 % of it)
FILM_CELL_M = 0.004


def compute(scene, robot, robot_rated, hold_spin: bool = False, servo_hz: int = 100):
    """Everything the study needs from JAX, as one function to jit (one compilation).

    Returns ``(out, extras)``: ``out`` from :func:`jaxkin.painting.planner.plan_and_verify`;
    ``extras`` the joint samples at the via-point rate over the whole motion (``t_csv``,
    ``q_csv``, ``qd_csv``, ``qdd_csv``), the same span at ``servo_hz`` for the robot program
    (``t_servo``, ``q_servo``) and the robot chain points (frames 0..6 + nozzle) at the
    snapshot and animation times (``chain``, ``chain_t``).
    """
    import jax
    import jax.numpy as jnp

    from jaxkin.painting import planner, task

    out = planner.plan_and_verify(scene, robot, robot_rated, hold_spin)
    p_plan, m, _ = out["plan"]
    dtype = robot.dtype
    n_lead, span = _exported_span(scene)
    t_csv = jnp.arange(-n_lead, scene.n_intervals + n_lead + 1, dtype=dtype) * scene.dt
    q_csv, qd_csv, qdd_csv, _ = planner.joint_state(p_plan, t_csv)
    n_servo = int(round(span * servo_hz))
    t_servo = -n_lead * scene.dt + jnp.arange(n_servo + 1, dtype=dtype) / servo_hz
    q_servo = planner.joint_state(p_plan, t_servo)[0]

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
        t_servo=t_servo,
        q_servo=q_servo,
        chain=chain,
        chain_t=t[idx],
    )
    return out, extras


def _program_options(args) -> dict:
    """The robot-program options of the command line, as the report records them."""
    return dict(
        servo_hz=args.servo_hz,
        conveyor=args.conveyor,
        valve_lead_s=args.valve_lead_s,
        encoder_ticks_per_m=args.encoder_ticks_per_m,
    )


def _urscript(scene, robot, compiled, rated, extras, args, log):
    """``paint.script`` of a feasible UR plan, and the options it was written with.

    At ``--servo-hz`` from the plan's own spline (``extras["q_servo"]``). With ``--conveyor
    tracking`` the program streams the door-relative motion: the same plan (one more call of
    ``compiled``, no recompilation) with the door held still at its position of the first
    sample; it must pass every gating check and start on the world plan's configuration
    (:class:`CliError` otherwise). The belt direction is the scene's, in the base frame.
    """
    import jax

    from jaxkin.painting import planner, task
    from jaxkin.studies._io import CliError

    t, q = np.asarray(extras["t_servo"]), np.asarray(extras["q_servo"])
    spray = _spray_window(scene, t)
    v = float(scene.conveyor_speed)
    program = dict(
        _program_options(args),
        valve_lead_applied_s=round(args.valve_lead_s * args.servo_hz) / args.servo_hz,
        n_servoj=int(t.shape[0]),
        assumed_conveyor_speed_mps=v,
    )
    tracking = None
    if args.conveyor == "tracking":
        still = scene.replace(
            conveyor_speed=0.0 * scene.conveyor_speed,
            x0=float(scene.x0) + scene.direction * v * float(t[0]),
        )
        out_rel, extras_rel = jax.device_get(compiled(still, robot, rated))
        failing = planner.failing_checks(out_rel["plan"][2])
        if failing:
            worst = {r["name"]: r for r in check_rows(out_rel["plan"][2], robot)}
            details = ", ".join(
                f"{k} (margin {_fmt(worst[k]['worst_margin'], worst[k]['unit'])})" for k in failing
            )
            raise CliError(
                "--conveyor tracking: the door-relative plan (the door held still at "
                f"x = {float(still.x0):.3f} m) fails {details}; no program written "
                "(use --conveyor trigger)"
            )
        q_rel = np.asarray(extras_rel["q_servo"])
        gap = float(np.max(np.abs(q_rel[0] - q[0])))
        if gap > 1e-6:
            raise CliError(
                "--conveyor tracking: the door-relative plan starts on another configuration "
                f"than the verified plan ({gap:.3g} rad apart); no program written"
            )
        R_world_base = np.asarray(task.base_pose(scene))[:3, :3]
        direction = R_world_base.T @ np.array([float(scene.direction), 0.0, 0.0])
        tracking = export.ConveyorTracking(
            direction=tuple(direction.tolist()), ticks_per_meter=args.encoder_ticks_per_m
        )
        program.update(
            door_relative_start_gap_rad=gap,
            belt_direction_base=direction.tolist(),
        )
        log(f"door-relative plan for conveyor tracking: feasible, start gap {gap:.1e} rad")
        q = q_rel
    try:
        script = urscript(
            robot,
            t,
            q,
            spray,
            dt=1.0 / args.servo_hz,
            qdd_max=float(scene.qdd_max),
            conveyor=args.conveyor,
            conveyor_speed=v,
            tracking=tracking,
            valve_lead_s=args.valve_lead_s,
        )
    except ValueError as exc:
        raise RuntimeError(f"the plan passed verification but {exc}") from exc
    return script, program


# ---------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """Run the study; returns the exit code (0 feasible, 1 infeasible, 2 bad input, 3 bug).

    Every failure is one line on stderr (see :func:`jaxkin.studies._io.guarded`).
    """
    from jaxkin.studies._common import Stopwatch
    from jaxkin.studies._io import guarded

    clock = Stopwatch()  # the process age where /proc cannot tell it
    return guarded(PROG, lambda: _main(argv, clock))


def _main(argv: list[str] | None, clock) -> int:
    from jaxkin.studies import _common, _io, _render

    args = _parser().parse_args(argv)
    if args.repeats < 1:
        raise _io.CliError(f"--repeats must be at least 1, got {args.repeats}")
    log = _Log(args.quiet, _common.Stopwatch())
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    # the input and every output folder are checked before anything is computed
    from jaxkin.painting.scene import default_scene, load_scene_file, manual_scene

    robot_arg = args.robot
    if args.config:
        scene = load_scene_file(args.config, robot=robot_arg)
    else:
        scene = default_scene(robot_arg)
    if args.placement and args.manual_placement:
        raise _io.CliError("--placement and --manual-placement exclude each other")
    if args.manual_placement:
        scene = manual_scene(scene)
    if args.placement:
        scene = _with_placement(manual_scene(scene), args.placement)
    _check_program_args(args, scene)
    out_dir = _io.check_run_folder(args.out, RUN_NAME, "--out")
    fig_dir = None if args.no_figures else _io.check_folder(args.figures, "--figures")
    cache_path = _cache_folder(args)
    # the figures are drawn by child processes (the stills; the animation), started now (before
    # JAX) so that they import matplotlib while this one compiles, and fed as the results come
    targets = [] if fig_dir is None else ["render_paint"] + ([] if args.no_gif else ["render_gif"])
    with contextlib.ExitStack() as stack:
        renderers = [
            stack.enter_context(_render.Renderer(f"jaxkin.studies.paint_figures:{t}", fig_dir))
            for t in targets
        ]
        return _run(args, argv, clock, log, scene, out_dir, renderers, cache_path)


def _run(args, argv, clock, log, scene, out_dir, renderers, cache_path) -> int:
    """The run after the options are checked (``renderers`` empty: no figures)."""
    from jaxkin.painting.scene import robot_for, robot_source, scene_to_dict
    from jaxkin.studies import _common, _io

    phases = dict(startup=_common.process_age(clock)[0])  # [s] wall time of each step
    lap = _common.Stopwatch()

    def done(step: str):
        nonlocal lap
        phases[step] = lap.wall_s
        lap = _common.Stopwatch()

    _common.enable_x64()
    import jax

    cache = _enable_cache(cache_path)
    env = dict(_common.environment(), dtype="float64")

    from jaxkin import _backend
    from jaxkin.inverse import BRANCH_LABELS
    from jaxkin.painting import planner

    log(f"scene: {'defaults' if not args.config else args.config}; cache: {cache or 'off'}")

    robot = robot_for(scene)
    rated = robot_for(scene, payload_kg=scene.rated_payload_kg)
    fn = jax.jit(compute, static_argnames=("hold_spin", "servo_hz"))
    hold_spin = planner.is_axial_tool(robot)
    if renderers:  # the workspace map needs only these: computed while this compiles
        scene_host, robot_host = jax.device_get((scene, robot))
        for r in renderers:
            r.send(dict(scene=scene_host, robot=robot_host, cache_dir=cache))
    done("jax_setup")
    with _common.Stopwatch() as compiling:
        lowered = fn.lower(scene, robot, rated, hold_spin=hold_spin, servo_hz=args.servo_hz)
        done("trace_lower")
        compiled = lowered.compile(compiler_options=_backend.compile_options("paint_xla_options"))
        done("xla_compile")
    compile_s, compile_cpu_s = compiling.wall_s, compiling.cpu_s
    log(f"compiled plan + verify in {compile_s:.2f} s ({compile_cpu_s:.2f} s CPU)")
    out, first = _common.call_timed(lambda: compiled(scene, robot, rated))
    done("first_run")
    timing = _common.best_of(
        lambda: compiled(scene, robot, rated), repeats=args.repeats, first=first
    )
    done("timed_runs")
    run_s, cpu_s = timing.run_s, timing.run_cpu_s
    log(
        f"plan + verify (both laws, with export samples): {1e3 * run_s:.2f} ms wall, "
        f"{1e3 * cpu_s:.2f} ms CPU (min of {timing.calls})"
    )
    out, extras = jax.device_get(out)
    for r in renderers:
        r.send(dict(out=out, extras=extras))
    t_csv = np.asarray(extras["t_csv"])
    q, qd, qdd = (np.asarray(extras[k]) for k in ("q_csv", "qd_csv", "qdd_csv"))
    spray = _spray_window(scene, t_csv)

    from jaxkin.painting import film as film_model

    with _common.Stopwatch() as filming:
        spray_model = film_model.SprayModel()
        grid = film_model.door_grid(scene, cell=FILM_CELL_M, dtype=robot.dtype)
        film = film_model.film_report(scene, out["plan"][1], spray_model, grid)
    log(
        f"film thickness on {film['thickness_um'].size} door cells: mean "
        f"{film['mean_um']:.1f} µm, CV {film['band_cv']:.3f}, corner build-up "
        f"×{film['corner_buildup_max']:.2f} ({filming.wall_s:.2f} s)"
    )
    for r in renderers:
        r.send(dict(film=film))
    done("film")
    rows = {key: check_rows(out[key][2], robot) for key in ("plan", "baseline")}
    failing = planner.failing_checks(out["plan"][2])
    feasible = not failing
    is_ur = robot.family == "ur"
    script = trajectory_msg = None
    program_opts = _program_options(args)
    if feasible:  # robot programs only for a plan that passed every check
        try:
            trajectory_msg = export.joint_trajectory(
                robot, t_csv, q, qd, qdd, qdd_max=float(scene.qdd_max)
            )
        except ValueError as exc:
            raise RuntimeError(f"the plan passed verification but {exc}") from exc
    if feasible and is_ur:
        script, program_opts = _urscript(scene, robot, compiled, rated, extras, args, log)

    def summary(key):
        p, m, _ = out[key]
        branch = int(p.branch)
        ik = dict(
            method="Levenberg–Marquardt (jaxkin.ik), all via-points in one batched call, "
            "seeded by the UR closed form on the chosen branch",
            converged=int(np.sum(np.asarray(p.valid))),
            via_points=int(np.asarray(p.valid).shape[0]),
            pos_err_max_m=float(np.max(p.ik_pos_err)),
            rot_err_max_rad=float(np.max(p.ik_rot_err)),
            iterations_max=int(np.max(p.ik_iterations)),
            closed_form_gap_rad=float(p.closed_form_gap),
        )
        if not is_ur:
            ik.update(
                method="Levenberg–Marquardt (jaxkin.ik) alone, axis mode: the first via-point "
                "from fixed seeds around the mid-range configuration, then every via-point "
                f"seeded by it and {planner.CONTINUATION_ROUNDS} continuation rounds from "
                "solved neighbours (no closed form for this arm)",
                seeds=planner.N_SEEDS,
                closed_form_gap_rad=None,
            )
        if is_ur:
            sing_min = dict(
                wrist=float(np.min(m["wrist"])),
                elbow=float(np.min(m["elbow"])),
                shoulder_m=float(np.min(m["shoulder"])),
            )
            sing_dist = dict(
                zip(("wrist", "elbow", "shoulder"), _to_py(m["family_dist_min"]), strict=True)
            )
        else:
            sing_min, sing_dist = dict(sigma_min=float(np.min(m["sigma_min"]))), None
        return dict(
            branch=branch,
            branch_label=BRANCH_LABELS[branch] if branch >= 0 else "none",
            ik=ik,
            max_joint_step_rad=float(p.max_step),
            n_fine=int(np.asarray(m["t"]).shape[0]),
            checks=rows[key],
            failing=planner.failing_checks(out[key][2]),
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
            singularity_min=sing_min,
            singularity_joint_distance_rad=sing_dist,
        )

    report = dict(
        feasible=feasible,
        failing=failing,
        robot=dict(
            name=robot.name,
            family=robot.family,
            n_joints=robot.n_joints,
            joint_names=list(robot.joint_names),
            source=robot_source(scene),
            closed_form=is_ur,
            inertias="the published UR inertias" if is_ur else "the URDF's link inertials",
            program="paint.script" if is_ur else None,
            joint_trajectory=["paint_trajectory.yaml", "paint_trajectory.json"],
            program_options=program_opts if is_ur else None,
            program_note=None
            if is_ur
            else "no paint.script: URScript drives only UR controllers (CSV written)",
        ),
        scene=scene_to_dict(scene),
        placement=placement_summary(scene),
        film=film_summary(film, spray_model, filming.wall_s),
        plan=summary("plan"),
        baseline=summary("baseline"),
        timing=dict(
            compile_s=compile_s,
            compile_cpu_s=compile_cpu_s,
            plan_verify_s=run_s,
            plan_verify_cpu_s=cpu_s,
            load_average=_common.load_average(),
            cpu_count=os.cpu_count(),
            repeats=timing.calls,
            cache_dir=str(cache) if cache else None,
        ),
        environment=env,
    )

    table = _summary_table(rows["plan"], rows["baseline"])
    if not args.quiet:
        print(table)

    done("programs_report")
    figures = {}
    fig_dir = renderers[0].fig_dir if renderers else None
    if renderers:
        written = [path for r in renderers for path in r.finish()]
        done("figures_wait")
        report["timing"]["figures_s"] = {k: v for r in renderers for k, v in r.seconds.items()}
        figures = {Path(p).name: _io.sha256(p) for p in written}
        log(f"wrote {len(written)} figures to {fig_dir}/ (waited {phases['figures_wait']:.2f} s)")

    exit_code = _io.EXIT_OK if feasible else _io.EXIT_INFEASIBLE
    meta = dict(
        study=PROG,
        argv=list(sys.argv[1:] if argv is None else argv),
        feasible=feasible,
        failing=failing,
        exit_code=exit_code,
        robot_program="paint.script" if script is not None else None,
        joint_trajectory="paint_trajectory.yaml" if trajectory_msg is not None else None,
        figures=dict(folder=str(fig_dir), sha256=figures) if fig_dir is not None else None,
    )
    with _io.RunFolder(out_dir, RUN_NAME, meta=meta, legacy=LEGACY_FILES) as run:
        report["run_id"] = run.run_id
        write_trajectory_csv(run.path("paint_trajectory.csv"), t_csv, q, qd, qdd, spray)
        np.savez_compressed(
            run.path("paint_fine.npz"),
            **{f"plan_{k}": np.asarray(v) for k, v in out["plan"][1].items()},
            **{f"baseline_{k}": np.asarray(v) for k, v in out["baseline"][1].items()},
            **{f"film_{k}": film[k] for k in ("x", "z", "thickness_um", "vertices")},
        )
        if trajectory_msg is not None:
            run.write_text("paint_trajectory.yaml", export.trajectory_yaml(trajectory_msg))
            run.write_text("paint_trajectory.json", export.trajectory_json(trajectory_msg))
        if script is not None:
            run.write_text("paint.script", script)
        done("write_files")
        report["timing"]["phases_s"] = phases
        total_s, total_cpu_s = _common.process_age(clock)
        report["timing"]["total_s"], report["timing"]["total_cpu_s"] = total_s, total_cpu_s
        _common.finish_environment(env)
        run.write_text("paint_report.json", _common.to_json(report, indent=2))
        run.write_text("paint_report.md", _markdown(report, table))
    files = ", ".join(sorted(run.files))
    log(f"published run {run.run_id} in {run.link}/: {files}, manifest.json")
    for path in run.removed:
        log(f"removed stale {path}")
    load = report["timing"]["load_average"]
    print(
        f"timing: whole command {report['timing']['total_s']:.2f} s "
        f"({report['timing']['total_cpu_s']:.2f} s CPU) from process start, compile "
        f"{compile_s:.2f} s ({compile_cpu_s:.2f} s CPU), plan + verify {1e3 * run_s:.2f} ms "
        f"({1e3 * cpu_s:.2f} ms CPU); load average {load[0] if load else 'n/a'}"
    )
    if feasible:
        ros = f"JointTrajectory {run.link}/paint_trajectory.yaml"
        program = (
            f"robot program {run.link}/paint.script; {ros}"
            if script is not None
            else f"no URScript for a non-UR arm; {ros}"
        )
        print(f"result: FEASIBLE — every gating check passes; {program}")
        return exit_code
    worst = {r["name"]: r for r in rows["plan"]}
    details = "; ".join(
        f"{name} (margin {_fmt(worst[name]['worst_margin'], worst[name]['unit'])})"
        for name in failing
    )
    print(f"result: INFEASIBLE — failing: {details}; no robot program written")
    return exit_code


if __name__ == "__main__":
    raise SystemExit(main())
