"""The README's and docs' tables, generated from the committed records in ``benchmarks/``.

    python -m jaxkin.studies.tables           # rewrite every generated block
    python -m jaxkin.studies.tables --check   # exit 1 naming every block that differs

A generated block is the text between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->`` in
``README.md`` or any ``docs/*.md``; ``NAME`` is one of :data:`RENDERERS`, each a function of
the records (``benchmarks/NAME.json`` loaded by file stem). Nothing between markers is typed by
hand: edit the record (by rerunning its command) or the renderer, then rerun this.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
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
        f"Per configuration, wall time [ns]; {rules['threads']}; {rules['configurations']}; "
        f"{rules['check']}; {rules['timing']}. A float32 row lists only libraries that computed "
        "in float32. (×k): the peer's time over jaxkin's in the same row."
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
        f"Checks: {rules['check']}. {rules['threads']}; {rules['timing']}. Rows compare "
        "within their group only."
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
    versions: dict[str, str] = {}
    for name in ("bench_kinematics", "bench_ik"):
        versions.update(records.get(name, {}).get("environment", {}).get("versions", {}))
    ver = ", ".join(f"{k} {v}" for k, v in sorted(versions.items()))
    skipped = records.get("bench_kinematics", {}).get("skipped", {})
    skip = "".join(f"\n- skipped {k}: {v}" for k, v in skipped.items())
    return table + f"\n\nVersions: {ver}." + skip


RENDERERS: dict[str, Callable[[dict], str]] = {
    "bench-fk": bench_fk,
    "bench-jacobian": bench_jacobian,
    "bench-manipulability": bench_manipulability,
    "bench-targets": bench_targets,
    "bench-ik": bench_ik,
    "bench-environment": bench_environment,
}


def render(name: str, records: dict) -> str:
    """The Markdown of block ``name`` from ``records`` (``{stem: record}``)."""
    if name not in RENDERERS:
        raise ValueError(f"unknown table {name!r}; known: {sorted(RENDERERS)}")
    return RENDERERS[name](records).rstrip("\n")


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


def main(argv: list[str] | None = None) -> int:
    """Rewrites (or with ``--check`` verifies) every generated block; returns the exit code."""
    parser = argparse.ArgumentParser(prog="python -m jaxkin.studies.tables", description=__doc__)
    parser.add_argument("--check", action="store_true", help="only report stale blocks")
    parser.add_argument("--records", type=Path, default=RECORDS)
    parser.add_argument("files", nargs="*", type=Path, help="default: README.md and docs/*.md")
    args = parser.parse_args(argv)
    records = load_records(args.records)
    stale = 0
    for path in args.files or documents():
        if not path.exists():
            continue
        if args.check:
            for name in stale_blocks(path, records):
                print(f"{path}: block {name} differs from the records", file=sys.stderr)
                stale += 1
        else:
            text = path.read_text()
            fresh = regenerate(text, records)
            if fresh != text:
                path.write_text(fresh)
                print(f"updated {path}")
    return 1 if stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
