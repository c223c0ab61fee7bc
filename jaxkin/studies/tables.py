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

from jaxkin.studies.tables_bench import (
    bench_chain,
    bench_environment,
    bench_fk,
    bench_ik,
    bench_jacobian,
    bench_lm,
    bench_manipulability,
    bench_speed,
    bench_targets,
)
from jaxkin.studies.tables_studies import STUDIES as STUDIES
from jaxkin.studies.tables_studies import (
    arms_summary,
    arms_table,
    film_timing,
    paint_checks,
    paint_seed,
    paint_speed,
    paint_timing,
    placement_pareto,
    placement_speed,
    placement_summary,
    placement_table,
    placement_time,
    placement_timing,
    singularity_door,
    singularity_fractions,
    singularity_run,
    singularity_summary,
    singularity_sweeps,
    study_environment,
)

ROOT = Path(__file__).resolve().parents[2]
RECORDS = ROOT / "benchmarks"
BLOCK = re.compile(r"(<!-- table:([\w-]+) -->\n)(.*?)(<!-- /table:\2 -->)", re.S)


def load_records(folder: Path = RECORDS) -> dict[str, dict]:
    """Every ``*.json`` record in ``folder``, by file stem."""
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}


def documents(root: Path = ROOT) -> list[Path]:
    """The files whose blocks are generated: ``README.md`` and ``docs/*.md``."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


# ---------------------------------------------------------------------------------------
# study records: small copies of the studies' JSON reports (``results/`` is not committed)
# ---------------------------------------------------------------------------------------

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


RENDERERS: dict[str, Callable[[dict], str]] = {
    "bench-fk": bench_fk,
    "bench-speed": bench_speed,
    "bench-jacobian": bench_jacobian,
    "bench-manipulability": bench_manipulability,
    "bench-targets": bench_targets,
    "bench-ik": bench_ik,
    "bench-environment": bench_environment,
    "bench-chain": bench_chain,
    "bench-lm": bench_lm,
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
    "singularity-fractions": singularity_fractions,
    "singularity-run": singularity_run,
    "study-environment": study_environment,
    "singularity-door": singularity_door,
    "arms-table": arms_table,
    "arms-summary": arms_summary,
    "film-timing": film_timing,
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
