"""The README's and docs' tables, generated from the committed records in ``benchmarks/``.

    jaxkin tables           # rewrite every generated block (or python -m jaxkin.studies.tables)
    jaxkin tables --check   # exit 1 naming every block that differs

A generated block is the text between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->`` in
``README.md`` or any ``docs/*.md``; ``NAME`` is one of :data:`RENDERERS`, each a function of
the records (``benchmarks/NAME.json`` loaded by file stem). Nothing between markers is typed by
hand: edit the record (by rerunning its command) or the renderer, then rerun this.
"""

from __future__ import annotations

import json
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RECORDS = ROOT / "benchmarks"
BLOCK = re.compile(r"(<!-- table:([\w-]+) -->\n)(.*?)(<!-- /table:\2 -->)", re.S)
PEER_NAMES = {
    "jaxkin": "jaxkin",
    "numpy": "NumPy",
    "pinocchio": "Pinocchio",
    "rtb": "Robotics Toolbox",
    "pytorch_kinematics": "pytorch_kinematics",
    "jaik": "jaik",
}


def load_records(folder: Path = RECORDS) -> dict[str, dict]:
    """Every ``*.json`` record in ``folder``, by file stem."""
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}


def documents(root: Path = ROOT) -> list[Path]:
    """The files whose blocks are generated: ``README.md`` and ``docs/*.md``."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


# ---------------------------------------------------------------------------------------
# formatting
# ---------------------------------------------------------------------------------------


def fmt_ns(ns: float) -> str:
    """A per-item time [ns] with 3 significant digits and thousands separators."""
    if ns >= 100:
        return f"{ns:,.0f}"
    return f"{ns:.1f}" if ns >= 10 else f"{ns:.2f}"


def fmt_ms(ms: float) -> str:
    if ms >= 100:
        return f"{ms:,.0f}"
    return f"{ms:.1f}" if ms >= 10 else f"{ms:.2f}" if ms >= 1 else f"{ms:.3f}"


def fmt_pct(p: float) -> str:
    return "100 %" if p == 100 else f"{p:.1f} %" if p >= 10 else f"{p:.2f} %"


def _table(head: list[str], rows: list[list[str]], align: str = "") -> str:
    align = align or "l" * len(head)
    sep = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _count(n: int) -> str:
    return f"{n:,}".replace(",", " ")


# ---------------------------------------------------------------------------------------
# kinematics benchmark
# ---------------------------------------------------------------------------------------


def _op_table(record: dict, op: str, group: str) -> str:
    rows = [r for r in record["rows"] if r["op"] == op and r["group"] == group]
    peers = [p for p in PEER_NAMES if p != "jaxkin" and any(r["library"] == p for r in rows)]
    subsampled: dict[int, None] = {}
    body = []
    keys = sorted({(r["n"], r["dtype"]) for r in rows}, key=lambda k: (k[0], k[1]))
    for n, dtype in keys:
        here = {r["library"]: r for r in rows if (r["n"], r["dtype"]) == (n, dtype)}
        ours = here["jaxkin"]
        cells = [_count(n), dtype, fmt_ns(ours["ns"]), f"{ours['compile_s']:.2f}"]
        for p in peers:
            r = here.get(p)
            if r is None:
                cells.append("—")
            elif r["status"] == "disagrees":
                cells.append(f"disagrees (Δ {r['max_abs_diff']:.1e})")
            elif r["status"] != "timed":
                cells.append(r["status"])
            else:
                mark = ""
                if r["timed_n"] < n:
                    subsampled[r["timed_n"]] = None
                    mark = f" ⁽{_count(r['timed_n'])}⁾"
                cells.append(f"{fmt_ns(r['ns'])} (×{r['ns'] / ours['ns']:.1f}){mark}")
        body.append(cells)
    head = ["N", "dtype", "jaxkin [ns]", "jaxkin compile [s]"] + [PEER_NAMES[p] for p in peers]
    text = _table(head, body, "rl" + "r" * (len(head) - 2))
    methods = {r["library"]: r["method"] for r in rows}
    notes = [
        "How each library computes it: "
        + "; ".join(f"{PEER_NAMES[k]}: {v}" for k, v in methods.items())
        + "."
    ]
    if subsampled:
        notes.append(
            "⁽m⁾ timed on the first m configurations of the same batch (a per-configuration "
            "loop or a slow batched call), per configuration."
        )
    return text + "\n\n" + "\n".join(notes)


def _rules_line(record: dict) -> str:
    rules = record["rules"]
    return (
        f"Per configuration, wall time [ns]. Thread budget: {rules['threads']}. Inputs: "
        f"{rules['configurations']}. Check: {rules['check']}. Timing: {rules['timing']}. A "
        "float32 row lists only libraries that computed in float32. (×k): the peer's time over "
        "jaxkin's in the same row."
    )


def bench_fk(records: dict) -> str:
    rec = records["bench_kinematics"]
    return _rules_line(rec) + "\n\n" + _op_table(rec, "fk", "fk")


def bench_jacobian(records: dict) -> str:
    rec = records["bench_kinematics"]
    return "Same rules as the FK table.\n\n" + _op_table(rec, "jacobian", "jacobian")


def bench_manipulability(records: dict) -> str:
    rec = records["bench_kinematics"]
    head = (
        "Yoshikawa's measure |det J|. **From the Jacobian** (every library builds the 6×6 "
        "Jacobian and takes its determinant; same rules as the FK table):\n\n"
    )
    jac = _op_table(rec, "manipulability", "from the Jacobian")
    rows = [r for r in rec["rows"] if r["op"] == "manipulability" and r["group"] == "closed form"]
    closed = _table(
        ["N", "dtype", "jaxkin closed form [ns]", "compile [s]"],
        [
            [_count(r["n"]), r["dtype"], fmt_ns(r["ns"]), f"{r['compile_s']:.2f}"]
            for r in sorted(rows, key=lambda r: (r["n"], r["dtype"]))
        ],
        "rlrr",
    )
    return (
        head
        + jac
        + '\n\n**Closed form** (jaxkin only: `jk.manipulability(measure="yoshikawa")`, the UR '
        "factorisation `|a2·a3·sin θ3·sin θ5·(a2 cos θ2 + a3 cos θ23 + d5 sin θ234)|`, no "
        "Jacobian; a different computation, so no ratio to the group above):\n\n" + closed
    )


def _targets_table(targets: list[dict]) -> str:
    return _table(
        ["target", "measured", "met"],
        [
            [t["target"], f"{t['got']:.3g} {t['unit']}", "yes" if t["met"] else "**no**"]
            for t in targets
        ],
        "lrl",
    )


def bench_targets(records: dict) -> str:
    kin = records["bench_kinematics"]["targets"]
    ik = records.get("bench_ik", {}).get("targets", [])
    return _targets_table(kin + ik)


# ---------------------------------------------------------------------------------------
# IK benchmark
# ---------------------------------------------------------------------------------------


def bench_ik(records: dict) -> str:
    rec = records["bench_ik"]
    rules = rec["rules"]
    out = [
        f"Success criterion for every row: {rules['criterion']}. Seeds: {rules['seeds']}. "
        f"Checks: {rules['check']}. Thread budget: {rules['threads']}. Timing: "
        f"{rules['timing']}. Rows compare within their group only."
    ]
    order = list(rules["groups"])
    for group in order:
        rows = [r for r in rec["rows"] if r.get("group") == group]
        if not rows:
            continue
        body = []
        for r in rows:
            if r["status"] == "timed":
                t = [fmt_ms(r["run_ms"]), fmt_ns(r["per_target_us"])]
                conv = fmt_pct(r["converged_pct"])
            else:
                agree = r.get("agree_pct")
                why = f" ({agree:.1f} % agree)" if agree is not None else ""
                t = [r["status"] + why, "—"]
                conv = fmt_pct(r["converged_pct"]) if "converged_pct" in r else "—"
            compile_s = f"{r['compile_s']:.1f}" if "compile_s" in r else "—"
            if r["library"] == "jaxkin":
                check = "reference"
            elif "agree_pct" in r:
                check = "agrees" if r["agree_pct"] == 100 else f"{r['agree_pct']:.1f} % agree"
                if "same_choice_pct" in r:
                    check += f" (same choice: {fmt_pct(r['same_choice_pct'])})"
            else:
                check = "criterion only"
            body.append(
                [
                    r["library"],
                    r["method"],
                    r["targets"],
                    _count(r["n"]),
                    r["seeds"],
                    *t,
                    compile_s,
                    conv,
                    check,
                ]
            )
        out.append(f"**{group}** — {rules['groups'][group]}:")
        out.append(
            _table(
                [
                    "solver",
                    "method",
                    "targets",
                    "N",
                    "seeds",
                    "run [ms]",
                    "per target [µs]",
                    "compile [s]",
                    "converged",
                    "check vs jaxkin",
                ],
                body,
                "lllrlrrrrl",
            )
        )
    skipped = [r for r in rec["rows"] if r.get("status") == "skipped"]
    if skipped:
        out.append("Not run: " + "; ".join(f"{r['library']} ({r['why']})" for r in skipped) + ".")
    return "\n\n".join(out)


# ---------------------------------------------------------------------------------------
# measurement logistics (docs/benchmarks.md)
# ---------------------------------------------------------------------------------------


def bench_environment(records: dict) -> str:
    rows = []
    for name in ("bench_kinematics", "bench_ik"):
        rec = records.get(name)
        if rec is None:
            continue
        env = rec["environment"]
        load = f"{env['load_average_start'][0]:.2f} → {env['load_average_end'][0]:.2f}"
        rows.append(
            [
                f"`benchmarks/{name}.json`",
                env["timestamp_utc"],
                f"`{rec['command']}`" + (" (quick)" if rec["quick"] else ""),
                f"{env['cpu']}, {env['cpu_count']} cores",
                rec["rules"]["threads"] + f" (CPUs {env['threads']['pinned_cpus']})",
                load,
                f"{rec['wall_s']:.0f} s",
            ]
        )
    table = _table(
        [
            "record",
            "started (UTC)",
            "command",
            "CPU",
            "threads",
            "1-min load, start → end",
            "run time",
        ],
        rows,
    )
    lines = []
    for name in ("bench_kinematics", "bench_ik"):
        versions = records.get(name, {}).get("environment", {}).get("versions", {})
        if versions:
            ver = ", ".join(f"{k} {v}" for k, v in sorted(versions.items()))
            lines.append(f"- versions in `{name}.json`: {ver}")
    skipped = records.get("bench_kinematics", {}).get("skipped", {})
    lines += [f"- skipped {k}: {v}" for k, v in skipped.items()]
    return table + "\n\n" + "\n".join(lines)


# ---------------------------------------------------------------------------------------
# study records: small copies of the studies' JSON reports (``results/`` is not committed)
# ---------------------------------------------------------------------------------------

STUDIES = {  # record name: (report in results/, the command that writes it)
    "paint": ("paint_report.json", "jaxkin paint"),
    "placement": ("placement.json", "jaxkin place"),
    "placement_speed": (
        "placement_speed.json",
        "jaxkin place --speeds 0.1 0.2 0.3 0.4 0.42 0.44 0.46 0.48 0.5 0.6",
    ),
    "placement_time": (
        "placement_time.json",
        "jaxkin place --times 3.0 1.5 1.2 1.14 1.08 1.02 0.96 0.9",
    ),
    "singularities": ("singularities.json", "jaxkin singularities --bench"),
}
_DROP = {"placement": {"optimiser": ("start_z", "final_z", "final_objective_exact")}}


def import_results(results: Path, folder: Path = RECORDS) -> list[str]:
    """Copies each study report found in ``results`` into ``folder/NAME.json`` as a record
    ``{record, command, source, data}`` (bulky per-step arrays dropped); returns the names."""
    from jaxkin.studies._common import write_json

    done = []
    for name, (file, command) in STUDIES.items():
        path = results / file
        if not path.exists():
            continue
        data = json.loads(path.read_text())
        for key, drop in _DROP.get(name, {}).items():
            data[key] = {k: v for k, v in data[key].items() if k not in drop}
        written = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(path.stat().st_mtime))
        rec = dict(record=name, command=command, source=str(path), written_utc=written)
        write_json(folder / f"{name}.json", dict(rec, data=data))
        done.append(name)
    return done


def _peak(values, unit: str) -> str:
    k = max(range(len(values)), key=lambda i: abs(values[i]))
    return f"{abs(values[k]):.0f} {unit} (joint {k + 1})"


def paint_checks(records: dict) -> str:
    from jaxkin.studies.paint import _summary_table

    d = records["paint"]["data"]
    return _summary_table(d["plan"]["checks"], d["baseline"]["checks"])


def paint_seed(records: dict) -> str:
    b = records["paint"]["data"]["baseline"]
    tau = b["dynamic_peak_Nm"]
    k = max(range(len(tau)), key=lambda i: abs(tau[i]))
    limit = next(c for c in b["checks"] if c["name"] == "torque")["limit"][k]
    return (
        f"the seed's constant-speed law needs peaks of {_peak(b['qdd_peak'], 'rad/s²')} and "
        f"{_peak(tau, 'N·m')} against a limit of {limit:.0f} N·m, while its static-gravity "
        f"check sees at most {_peak(b['static_gravity_peak_Nm'], 'N·m')}."
    )


def paint_speed(records: dict) -> str:
    d = records["paint"]["data"]
    sc, p = d["scene"], d["plan"]
    return (
        f"Paint speed: {100 * p['speed_share']:.1f} % of the spray window within "
        f"±{100 * sc['speed_band']:.0f} % of the nominal {p['nominal_speed_mps']:.2f} m/s"
    )


def paint_timing(records: dict) -> str:
    t = records["paint"]["data"]["timing"]
    rows = [
        ["whole command (imports, compile, plan, verify, export, figures, GIF)",
         f"{t['total_s']:.1f} s", f"{t['total_cpu_s']:.1f} s", "≤ 15 s",
         "yes" if t["total_s"] <= 15 else "**no**"],
        ["compilation of plan + verify", f"{t['compile_s']:.1f} s",
         f"{t['compile_cpu_s']:.1f} s", "", ""],
        [f"plan + verify after compilation (both laws, min of {t['repeats']})",
         f"{1e3 * t['plan_verify_s']:.0f} ms", f"{1e3 * t['plan_verify_cpu_s']:.0f} ms",
         "≤ 50 ms", "yes" if t["plan_verify_s"] <= 0.05 else "**no**"],
    ]  # fmt: skip
    cache = "on" if t.get("cache_dir") else "off"
    return (
        _table(
            ["`jaxkin paint` in a fresh process", "wall", "CPU", "target", "met"], rows, "lrrrl"
        )  # fmt: skip
        + f"\n\nPersistent compilation cache: {cache} (the report does not say whether it "
        "was already warm); machine and load of this run: docs/benchmarks.md."
    )


def _z(v: float) -> str:
    return f"{v:+.3f}"


def placement_table(records: dict) -> str:
    d = records["placement"]["data"]
    rows = []
    for name, r in (
        ("seed (manual: base at origin, door 0.40 m away)", d["seed"]),
        ("optimised", d["optimiser"]["best"]),
    ):
        z, m = r["z"], r["margins"]
        rows.append(
            [name, _z(z["x"]), _z(z["y"]), _z(z["z"]), f"{z['standoff']:.3f}",
             f"{r['manipulability']:.3f}", f"{r['peak_velocity']:.3f}", f"{m['torque']:.2f}",
             f"{100 * m['clearance']:.1f}", f"{r['objective']:+.3f}"]
        )  # fmt: skip
    head = ["placement", "base x [m]", "base y [m]", "base z [m]", "stand-off [m]",
            "manipulability margin", "peak q̇/q̇max", "torque margin", "clearance margin [cm]",
            "objective"]  # fmt: skip
    return _table(head, rows)


def placement_summary(records: dict) -> str:
    d = records["placement"]["data"]
    s, b, o = d["seed"], d["optimiser"]["best"], d["optimiser"]
    dist = d["scene"]["door_y"] - b["z"]["y"]
    gap = o["smooth_gap"]
    return (
        f"The optimum stands the base {dist:.2f} m from the door and {b['z']['z']:+.2f} m high: "
        f"the manipulability margin goes from {s['manipulability']:.3f} to "
        f"{b['manipulability']:.3f} (×{b['manipulability'] / s['manipulability']:.1f}) and the "
        f"peak joint-velocity ratio from {s['peak_velocity']:.3f} to {b['peak_velocity']:.3f} "
        f"(÷{s['peak_velocity'] / b['peak_velocity']:.1f}) against the seed's placement. "
        f"Surrogate gap at the optimum: {gap['manipulability']:.4f} (margin), "
        f"{gap['peak_velocity']:.4f} (peak ratio)."
    )


def placement_timing(records: dict) -> str:
    d = records["placement"]["data"]
    o, w = d["optimiser"], d.get("sweep")
    out = (
        f"The optimisation, {o['starts']} starts × {o['steps']} Adam steps plus the "
        f"{o['screen']['candidates']}-candidate screen, takes "
        f"**{o['total_seconds_after_compile']:.1f} s** after compilation (compile + first run "
        f"{o['compile_and_first_run_seconds']:.0f} s)."
    )
    if w:
        out += (
            f" The sweep of **{w['candidates']:,} candidates × {w['via_points']} via-points** "
            f"takes **{w['seconds']:.0f} s** = {w['ik_solves_per_second']:,.0f} via-point IK "
            f"solves/s (with every metric; {100 * w['feasible_share']:.1f} % of the cells are "
            f"feasible). Its best cell scores {w['best']['objective']:+.3f}; the optimiser "
            f"reaches {o['best']['objective']:+.3f} (at least as good: "
            f"{w['optimiser_at_least_as_good']}) in "
            f"{100 * o['total_seconds_after_compile'] / w['seconds']:.0f} % of the sweep's time."
            f" Targets: ≤ 10 s ({'met' if o['total_seconds_after_compile'] <= 10 else 'missed'})"
            f" and ≤ 60 s ({'met' if w['seconds'] <= 60 else 'missed'})."
        )
    return out


def placement_pareto(records: dict) -> str:
    front = records["placement"]["data"].get("pareto", {}).get("front", [])
    if not front:
        return "No Pareto front in the record."
    m = [r["manipulability"] for r in front]
    v = [r["peak_velocity"] for r in front]
    return (
        f"margin {min(m):.3f}–{max(m):.3f} against peak ratio {min(v):.3f}–{max(v):.3f} over "
        f"{len(front)} weights."
    )


def _limit_rows(rec: dict, key: str, unit: str) -> str:
    rows = rec["data"]["rows"]
    return "; ".join(f"{r[key]:.2f} {unit}: {100 * r['feasible_share']:.2f} %" for r in rows)


def placement_speed(records: dict) -> str:
    d = records["placement_speed"]["data"]
    best = d["fastest_feasible_speed"]
    return (
        f"The share of {d['candidates']} random placements that pass every check at "
        f"T = {d['T']:g} s — {_limit_rows(records['placement_speed'], 'speed', 'm/s')}. "
        f"The fastest speed with a feasible placement found is **{best:.2f} m/s** (a random "
        f"search: a lower bound of the limit){_beyond(d['rows'], 'speed', best)}."
    )


def placement_time(records: dict) -> str:
    d = records["placement_time"]["data"]
    best = d["shortest_feasible_T"]
    at = next(r for r in d["rows"] if r["T"] == best)
    return (
        f"{_limit_rows(records['placement_time'], 'T', 's')}. The shortest time with a feasible "
        f"placement found is **{best:.2f} s** (a random search: an upper bound), where the best "
        f"placement's peak joint-velocity ratio is {at['peak_velocity']:.2f}"
        f"{_beyond(d['rows'], 'T', best)}."
    )


def _beyond(rows: list[dict], key: str, best: float) -> str:
    """Which margin fails most often at the first value past the limit found."""
    past = [r for r in rows if r["feasible_share"] == 0 and "limiting" in r]
    past = [r for r in past if (r[key] > best if key == "speed" else r[key] < best)]
    if not past:
        return ""
    r = min(past, key=lambda r: abs(r[key] - best))
    where = "beyond" if key == "speed" else "below"
    return f"; {where} it the {r['limiting']} margin fails most often"


_SWEEP_OPS = {
    "singularity_classify": "classify (3 factors, det J, distances, nearest family)",
    "singularity_classify_svd": "classify + σ_min by SVD",
    "cartesian_sweep": "Cartesian sweep, closed-form IK × 8 branches, best branch",
}


def singularity_sweeps(records: dict) -> str:
    d = records["singularities"]["data"]
    rows = []
    for r in d.get("benchmark", []):
        target = r.get("target_seconds")
        met = "" if target is None else f"≤ {target:g} s — {'met' if r['meets_target'] else 'no'}"
        rows.append(
            [_SWEEP_OPS.get(r["op"], r["op"]), r["dtype"], f"{r['n']:.0e}".replace("e+0", "e"),
             f"{r['seconds']:.3g} s", fmt_ns(r["ns_per_item"]), f"{r['cpu_seconds']:.3g} s",
             f"{r['compile_s']:.2f} s", met]
        )  # fmt: skip
    return _table(
        ["op", "dtype", "N", "wall", "ns / item", "CPU", "compile", "target"], rows, "llrrrrrl"
    )


def singularity_run(records: dict) -> str:
    d = records["singularities"]["data"]
    j, c = d["joint_space"], d["cartesian"]
    return (
        f"{j['cells']:,} joint cells, {c['cells']:,} Cartesian cells and the door-plane slice; "
        f"the committed run, timing rows included, computed for {d['seconds_total_compute']:.0f} s"
    )


def singularity_door(records: dict) -> str:
    door = records["singularities"]["data"]["door_plane"]
    out = (
        f"{100 * door['swept_region_reachable_fraction']:.0f} % of the swept region is "
        "reachable. At every point of it the best branch is at least "
        f"{door['swept_region_min_best_distance_deg']:.0f}° from every singular family. "
    )
    if door["path_best_branch"] is None:
        return out + "No single branch reaches the whole path."
    return out + (
        "A path cannot switch branches, though: on the single branch "
        f"`{door['path_best_branch']}` the whole path stays at least "
        f"{door['path_best_branch_min_distance_deg']:.0f}° from every family"
    )


def singularity_summary(records: dict) -> str:
    j = records["singularities"]["data"]["joint_space"]
    f = {k: 100 * v[0] for k, v in j["fraction"].items()}
    return (
        f"Over the (θ2..θ5) grid, {f['wrist']:.1f} % of the cells lie within "
        f"{j['thresholds_deg'][0]:g}° of the wrist family, {f['elbow']:.1f} % of the elbow family "
        f"(the measure 2δ/π is {100 * j['exact_wrist_elbow_measure'][0]:.1f} %), "
        f"{f['shoulder']:.1f} % of the shoulder family and {100 * j['fraction_any'][0]:.1f} % of "
        "at least one"
    )


def _study_load(name: str, data: dict):
    """The load averages a study report recorded (newer reports: ``environment``'s
    ``load_average_start``; older ones: their own keys)."""
    if name == "paint":
        return data["timing"].get("load_average")
    env = data.get("environment", {})
    if "load_average_start" in env:
        return env["load_average_start"]
    if name == "singularities":
        return [data.get("load_average_1min")]
    return env.get("load_average")


def study_environment(records: dict) -> str:
    rows = []
    for name in STUDIES:
        rec = records.get(name)
        if rec is None:
            continue
        load = _study_load(name, rec["data"])
        load = "—" if not load or load[0] is None else f"{load[0]:.2f}"
        rows.append([f"`benchmarks/{name}.json`", rec["written_utc"], f"`{rec['command']}`", load])
    return _table(["record", "report written (UTC)", "command", "1-min load"], rows)


RENDERERS: dict[str, Callable[[dict], str]] = {
    "bench-fk": bench_fk,
    "bench-jacobian": bench_jacobian,
    "bench-manipulability": bench_manipulability,
    "bench-targets": bench_targets,
    "bench-ik": bench_ik,
    "bench-environment": bench_environment,
    "paint-checks": paint_checks,
    "paint-seed": paint_seed,
    "paint-speed": paint_speed,
    "paint-timing": paint_timing,
    "placement-table": placement_table,
    "placement-summary": placement_summary,
    "placement-timing": placement_timing,
    "placement-pareto": placement_pareto,
    "placement-speed": placement_speed,
    "placement-time": placement_time,
    "singularity-sweeps": singularity_sweeps,
    "singularity-summary": singularity_summary,
    "singularity-run": singularity_run,
    "study-environment": study_environment,
    "singularity-door": singularity_door,
}


def render(name: str, records: dict) -> str:
    """The Markdown of block ``name`` from ``records`` (``{stem: record}``)."""
    if name not in RENDERERS:
        raise ValueError(f"unknown table {name!r}; known: {sorted(RENDERERS)}")
    try:
        return RENDERERS[name](records).rstrip("\n")
    except KeyError as exc:
        raise ValueError(f"table {name!r}: the records in benchmarks/ lack {exc}") from exc


def regenerate(text: str, records: dict) -> str:
    """``text`` with every generated block re-rendered from ``records``."""

    def sub(m: re.Match) -> str:
        return f"{m.group(1)}{render(m.group(2), records)}\n{m.group(4)}"

    return BLOCK.sub(sub, text)


def stale_blocks(path: Path, records: dict) -> list[str]:
    """Names of the blocks of ``path`` whose text differs from what the records give."""
    text = path.read_text()
    fresh = regenerate(text, records)
    if fresh == text:
        return []
    old = {m.group(2): m.group(3) for m in BLOCK.finditer(text)}
    new = {m.group(2): m.group(3) for m in BLOCK.finditer(fresh)}
    return [k for k in old if old[k] != new.get(k)]


PROG = "jaxkin tables"


def main(argv: list[str] | None = None) -> int:
    """Rewrites (or with ``--check`` verifies) every generated block; returns the exit code:
    0, 1 when ``--check`` finds a stale block (named on one line on stderr), 2 for a bad option
    or record (one line on stderr, :func:`jaxkin.studies._io.guarded`)."""
    from jaxkin.studies._io import guarded

    return guarded(PROG, lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    from jaxkin.studies._io import ArgumentParser, CliError, write_text

    parser = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report stale blocks")
    parser.add_argument("--records", type=Path, default=RECORDS)
    parser.add_argument(
        "--import-results",
        type=Path,
        metavar="DIR",
        help="first copy the study reports found in DIR (e.g. results/) into the records",
    )
    parser.add_argument("files", nargs="*", type=Path, help="default: README.md and docs/*.md")
    args = parser.parse_args(argv)
    for option, folder in (("--records", args.records), ("--import-results", args.import_results)):
        if folder is not None and not folder.is_dir():
            raise CliError(f"{option} {str(folder)!r} is not a folder")
    if args.import_results:
        names = import_results(args.import_results, args.records)
        print(f"imported {', '.join(names) or 'nothing'} from {args.import_results}")
    records = load_records(args.records)
    stale = []
    for path in args.files or documents():
        if not path.exists():
            continue
        if args.check:
            names = stale_blocks(path, records)
            if names:
                stale.append(f"{path} ({', '.join(names)})")
        else:
            text = path.read_text()
            fresh = regenerate(text, records)
            if fresh != text:
                write_text(path, fresh)
                print(f"updated {path}")
    if stale:
        print(
            f"{PROG}: generated blocks differ from the records in {args.records}: "
            f"{'; '.join(stale)}; run '{PROG}' to regenerate them",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
