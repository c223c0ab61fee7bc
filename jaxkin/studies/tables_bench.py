"""The benchmark tables of the README and ``docs/benchmarks.md``, rendered from the records
``benchmarks/bench_kinematics.json`` and ``benchmarks/bench_ik.json`` (registered in
:data:`jaxkin.studies.tables.RENDERERS`)."""

from __future__ import annotations

from jaxkin.studies._markdown import fmt_ms, fmt_ns, fmt_pct, markdown_table, spaced_count

PEER_NAMES = {
    "jaxkin": "jaxkin",
    "numpy": "NumPy",
    "pinocchio": "Pinocchio",
    "rtb": "Robotics Toolbox",
    "pytorch_kinematics": "pytorch_kinematics",
    "jaik": "jaik",
}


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
        cells = [spaced_count(n), dtype, fmt_ns(ours["ns"]), f"{ours['compile_s']:.2f}"]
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
                    mark = f" ⁽{spaced_count(r['timed_n'])}⁾"
                cells.append(f"{fmt_ns(r['ns'])} (×{r['ns'] / ours['ns']:.1f}){mark}")
        body.append(cells)
    head = ["N", "dtype", "jaxkin [ns]", "jaxkin compile [s]"] + [PEER_NAMES[p] for p in peers]
    text = markdown_table(head, body, "rl" + "r" * (len(head) - 2))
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
    closed = markdown_table(
        ["N", "dtype", "jaxkin closed form [ns]", "compile [s]"],
        [
            [spaced_count(r["n"]), r["dtype"], fmt_ns(r["ns"]), f"{r['compile_s']:.2f}"]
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
    return markdown_table(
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
                    spaced_count(r["n"]),
                    r["seeds"],
                    *t,
                    compile_s,
                    conv,
                    check,
                ]
            )
        out.append(f"**{group}** — {rules['groups'][group]}:")
        out.append(
            markdown_table(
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
    table = markdown_table(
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
# general chains from URDF (benchmarks/fk_chain.json)
# ---------------------------------------------------------------------------------------

CHAIN_ARMS = {
    "ur5e_dh": "UR5e, DH fast path",
    "ur5e": "UR5e, URDF chain",
    "panda": "Franka Panda",
    "xarm7": "xArm7",
}
_OP_NAMES = {"fk": "FK", "jacobian": "Jacobian"}


def _chain_cell(r: dict, key: str, fmt) -> str:
    return fmt(r[key]) if r["status"] == "timed" and key in r else "—"


def _chain_target(t: dict) -> str:
    parts = []
    for clock in ("cpu", "wall"):
        c = t[clock]
        ahead = ", ".join(PEER_NAMES[p] for p in c["ahead_of"]) or "no peer"
        behind = f", behind {', '.join(PEER_NAMES[p] for p in c['behind'])}" if c["behind"] else ""
        parts.append(f"{clock} ×{c['per_joint_vs_fast_path']:.2f}, ahead of {ahead}{behind}")
    ok = "met" if t["met"] else "**not met**"
    return f"- {_OP_NAMES[t['op']]}, {CHAIN_ARMS[t['arm']]}: {'; '.join(parts)}: {ok}"


def bench_chain(records: dict) -> str:
    """The general-chain FK/Jacobian tables of ``benchmarks/fk_chain.json``."""
    rec = records["fk_chain"]
    rules = rec["rules"]
    out = [
        f"Per configuration and per joint [ns], N = {spaced_count(rec['n'])}. Thread budget: "
        f"{rules['threads']}. Inputs: {rules['configurations']}. Check: {rules['check']}. "
        f"Timing: {rules['timing']}. ÷ fast path: {rules['ratio']}. Wall: elapsed time; CPU: "
        "the process's CPU time over the same calls."
    ]
    for op in ("fk", "jacobian"):
        body = []
        for r in (r for r in rec["rows"] if r["op"] == op):
            timed = r["status"] == "timed"
            body.append(
                [
                    CHAIN_ARMS.get(r["arm"], r["arm"]),
                    str(r["joints"]),
                    PEER_NAMES.get(r["library"], r["library"]),
                    r["dtype"],
                    spaced_count(r["timed_n"]),
                    fmt_ns(r["ns"]) if timed else r["status"],
                    _chain_cell(r, "cpu_ns", fmt_ns),
                    _chain_cell(r, "cpu_ns", lambda x, j=r["joints"]: f"{x / j:.1f}"),
                    _chain_cell(r, "cpu_per_joint_vs_fast_path", lambda x: f"×{x:.2f}"),
                    _chain_cell(r, "per_joint_vs_fast_path", lambda x: f"×{x:.2f}"),
                    _chain_cell(r, "compile_s", lambda x: f"{x:.2f}"),
                    f"{r['max_abs_diff']:.1e}" if r.get("max_abs_diff") is not None else "—",
                ]
            )
        out.append(f"**{_OP_NAMES[op]}**:")
        out.append(
            markdown_table(
                [
                    "arm",
                    "joints",
                    "library",
                    "dtype",
                    "timed on",
                    "wall [ns]",
                    "CPU [ns]",
                    "CPU per joint [ns]",
                    "÷ fast path (CPU)",
                    "÷ fast path (wall)",
                    "compile [s]",
                    "check max Δ",
                ],
                body,
                "lrllrrrrrrrr",
            )
        )
    methods = {(r["library"], r["method"]) for r in rec["rows"]}
    out.append(
        "How each library computes it: "
        + "; ".join(f"{PEER_NAMES.get(lib, lib)}: {how}" for lib, how in sorted(methods))
        + "."
    )
    lines = [
        "Targets (jaxkin float32 on a general chain: per joint within ×2 of the UR5e DH fast "
        "path, and ahead of every peer on the same URDF per configuration; both clocks):"
    ]
    lines += [_chain_target(t) for t in rec["targets"]]
    env = rec["environment"]
    load = f"{env['load_average_start'][0]:.2f} → {env['load_average_end'][0]:.2f}"
    lines.append(
        f"- run: `{rec['command']}`{' (quick)' if rec['quick'] else ''}, {env['timestamp_utc']}, "
        f"{env['cpu']}, {env['cpu_count']} cores, CPUs {env['threads']['pinned_cpus']}, 1-min "
        f"load {load}, {rec['wall_s']:.0f} s"
    )
    lines += [f"- skipped {k}: {v}" for k, v in rec["skipped"].items()]
    return "\n\n".join(out) + "\n\n" + "\n".join(lines)


# ---------------------------------------------------------------------------------------
# LM alone from random seeds (benchmarks/bench_lm.json)
# ---------------------------------------------------------------------------------------

LM_ARMS = {"ur5e": "UR5e", "panda": "Franka Panda", "xarm7": "xArm7"}
LM_LIBRARIES = {"jaxkin": "jaxkin", "optik": "optik-py", "pytorch_kinematics": "pytorch_kinematics"}


def _lm_cell(r: dict, key: str, fmt) -> str:
    return fmt(r[key]) if r.get("status") == "timed" and r.get(key) is not None else "—"


def bench_lm(records: dict) -> str:
    """The LM-alone table of ``benchmarks/bench_lm.json``: per arm and library, reachable and
    unreachable targets."""
    rec = records["bench_lm"]
    rules = rec["rules"]
    out = [
        f"{spaced_count(rec['n'])} reachable and {spaced_count(rec['n_unreachable'])} "
        f"unreachable targets per arm, up to {rec['restarts']} restarts. Targets: "
        f"{rules['targets']}. Seeds: {rules['seeds']}. Criterion: {rules['criterion']}. "
        f"Thread budget: {rules['threads']}. Timing: {rules['timing']}. Model: {rules['model']}. "
        f"Peers: {rules['urdf']}; "
        "a peer is run on the first targets of the same batch (column 'targets')."
    ]
    body = []
    for r in rec["rows"]:
        timed = r.get("status") == "timed"
        flagged = r.get("flagged_converged")
        body.append(
            [
                LM_ARMS.get(r["arm"], r["arm"]),
                LM_LIBRARIES.get(r["library"], r["library"]),
                r["targets"],
                spaced_count(r["n"]) if timed else "—",
                f"{r['solved_pct']:.2f}" if timed else r.get("status", "—"),
                _lm_cell(r, "solved_loose_pct", lambda x: f"{x:.2f}"),
                "—" if flagged is None else str(flagged),
                _lm_cell(r, "per_target_us", lambda x: f"{x:,.1f}".replace(",", " ")),
                _lm_cell(r, "mean_attempts", lambda x: f"{x:.2f}"),
                _lm_cell(r, "compile_s", lambda x: f"{x:.1f}"),
                _lm_cell(r, "model_fk_max_abs_diff", lambda x: f"{x:.1e}"),
            ]
        )
    out.append(
        markdown_table(
            [
                "arm",
                "library",
                "targets",
                "n",
                f"solved ≤ {rec['rows'][0]['threshold']:g} [%]" if rec["rows"] else "solved [%]",
                "≤ 1e-6 [%]",
                "flagged converged",
                "µs/target",
                "attempts (mean)",
                "compile [s]",
                "model Δ",
            ],
            body,
            "lllrrrrrrrr",
        )
    )
    methods = {(r["library"], r["method"]) for r in rec["rows"]}
    out.append(
        "How each library solves: "
        + "; ".join(f"{LM_LIBRARIES.get(lib, lib)}: {how}" for lib, how in sorted(methods))
        + "."
    )
    lines = ["Targets (jaxkin, each arm):"]
    for t in rec["targets"]:
        unit = "" if t["unit"] == "%" else f" {t['unit']}"
        got = f"{t['got']:.2f}{unit}" if isinstance(t["got"], float) else f"{t['got']}{unit}"
        state = {True: "met", False: "**not met**", None: "not judged (not full size)"}[t["met"]]
        lines.append(f"- {t['target']}: {got}: {state}")
    lines += [f"- skipped {k}: {v}" for k, v in rec.get("skipped", {}).items()]
    env = rec["environment"]
    load = f"{env['load_average_start'][0]:.2f} → {env['load_average_end'][0]:.2f}"
    ver = ", ".join(f"{k} {v}" for k, v in sorted(env.get("versions", {}).items()))
    lines.append(
        f"- run: `{rec['command']}`{' (quick)' if rec['quick'] else ''}, {env['timestamp_utc']}, "
        f"{env['cpu']}, {env['cpu_count']} cores, CPUs {env['threads']['pinned_cpus']}, 1-min "
        f"load {load}, {rec['wall_s']:.0f} s; {ver}"
    )
    return "\n\n".join(out) + "\n\n" + "\n".join(lines)


# ---------------------------------------------------------------------------------------
# speed and scale (benchmarks/bench_speed.json)
# ---------------------------------------------------------------------------------------


def _speed_peer_cells(rows: list[dict], key: str, scale: float, fmt) -> list[str]:
    """Per library of a single-call row: median (min) in the row's unit, or why not timed."""
    cells = []
    for r in rows:
        if "skipped" in r:
            cell = f"skipped ({r['skipped'].split(':')[0]})"
        elif key not in r:
            cell = f"not timed: {r.get('check', 'check failed')}"
        else:
            cell = f"{fmt(r[key] * scale)} ({fmt(r['min_us'] * scale)})"
        cells.append(f"{r['library']}: {cell}")
    return cells


def bench_speed(records: dict) -> str:
    rec = records["bench_speed"]
    d = rec["data"]
    rows = []
    single = (  # (where, key, label, scale, format) of the single-call rows
        (d, "closed_form", "closed form, 301 poses × 8 branches, one call [ms], median (min)",
         1e-3, "{:.3f}"),
        (d, "fk", "FK, one call on 301 configurations, dispatch included [µs], median (min)",
         1.0, "{:.1f}"),
        (d.get("sync", {}), "closed_form",
         "closed form, one call [ms], median (min), synchronous CPU dispatch", 1e-3, "{:.3f}"),
        (d.get("sync", {}), "fk",
         "FK, one call on 301 configurations [µs], median (min), synchronous CPU dispatch",
         1.0, "{:.1f}"),
    )  # fmt: skip
    for where, key, label, scale, fmt in single:
        if key in where:
            cells = _speed_peer_cells(where[key], "median_us", scale, fmt.format)
            rows.append([label, cells[0].split(": ", 1)[1], "; ".join(cells[1:]) or "—"])
    if "dynamics" in d:
        fast, ref = d["dynamics"]
        rows.append([
            f"inverse dynamics, {spaced_count(fast['n'])} UR5e configurations, per configuration "
            "[ns]",
            f"{fast['ns_per_config']:.0f}",
            f"jaxkin, stacked arrays + prefix sums (the replaced implementation): "
            f"{ref['ns_per_config']:,.0f} (×{ref['ns_per_config'] / fast['ns_per_config']:.0f});"
            f" max |Δτ| {ref['max_abs_diff_nm']:.1e} N·m",
        ])  # fmt: skip
    if "sweep" in d:
        s = d["sweep"]
        rows.append([
            f"placement sweep, {spaced_count(s['candidates'])} candidates × {s['via_points']} "
            f"via-points, every metric [s] (compile: first chunk {s['first_chunk_s']:.1f} s)",
            f"{s['seconds']:.1f}", "none computes it",
        ])  # fmt: skip
    cores = rec["environment"].get("cpu_count") or 1

    def cpu_bound(cpu_s):  # the wall time the CPU time needs at least, on every core
        return f"{cpu_s:.0f} CPU-s: at least {cpu_s / cores:.0f} s on {cores} cores"

    if "paint" in d:
        p = d["paint"]
        for key, cache in (("cold", "empty"), ("warm", "filled")):
            run = p[key]
            extra = f" ({cpu_bound(run['cpu_s'])}, children included)" if "cpu_s" in run else ""
            rows.append([f"`jaxkin paint`, whole command, {cache} compilation cache [s]{extra}",
                         f"{run['wall_s']:.1f}", "—"])  # fmt: skip
    if "suite" in d:
        t = d["suite"]
        label = "test suite, `python -m pytest -q` [s]"
        if "xla_compile_s" in t:
            jax_s = t["trace_s"] + t["lower_s"]
            label += (f" ({cpu_bound(t['cpu_s'])}; in the test processes, "
                      f"{t['xla_compile_s']:.0f} s of XLA compilation and "
                      f"{jax_s:.0f} s of JAX tracing and lowering)")  # fmt: skip
        rows.append([label, f"{t['seconds']:.0f}", "—"])
    head = ["work", "jaxkin", "peers and variants, same inputs, same run"]
    table = markdown_table(head, rows, "lrl")
    targets = markdown_table(
        ["target", "measured", "met"],
        [
            [t["target"], f"{t['measured']:.3g} {t['unit']}", "yes" if t["met"] else "**no**"]
            for t in d["targets"]
        ],  # fmt: skip
        "lrl",
    )
    env = rec["environment"]
    load = env.get("load_average_start", env.get("load_average"))
    return (
        table + "\n\n" + targets + "\n\n"
        f"- run: `{rec['command'].strip()}`, {rec['written_utc']}, {env.get('cpu', '')}, "
        f"{env.get('cpu_count', '')} cores, 1-min load {load}, {rec['wall_s']:.0f} s"
    )
