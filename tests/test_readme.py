"""The README and docs: the quick start runs, and every link, path and name they cite exists."""

from __future__ import annotations

import glob
import importlib
import pathlib
import re

import jaxkin

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = [README, *sorted((ROOT / "docs").glob("*.md"))]

#: the README's bounds: at most this many lines written by hand (outside generated blocks) ...
README_MAX_HAND_LINES = 160
#: ... and in all (the benchmark tables live in docs/benchmarks.md)
README_MAX_LINES = 200

_GENERATED = re.compile(r"<!-- table:([\w-]+) -->\n.*?<!-- /table:\1 -->", re.S)
_FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def _section(name: str) -> str:
    text = README.read_text()
    match = re.search(rf"<!-- section:{name} -->(.*?)<!-- /section:{name} -->", text, re.S)
    assert match, f"README has no {name} section"
    return match.group(1)


def _prose(text: str) -> str:
    """``text`` without fenced code blocks and generated blocks (what was written by hand)."""
    return _FENCE.sub("", _GENERATED.sub("", text))


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(path: pathlib.Path) -> set[str]:
    text = _FENCE.sub("", path.read_text())
    found: set[str] = set()
    for heading in re.findall(r"^#{1,6} +(.+?) *$", text, re.M):
        slug, k = _slug(heading), 1
        while slug in found:  # GitHub numbers repeated headings
            slug, k = f"{_slug(heading)}-{k}", k + 1
        found.add(slug)
    return found


def test_usage_example_runs():
    """The quick start, as written. It needs the top-level IK re-exports (``jk.ik``,
    ``jk.ik_analytic``, ``jk.ik_path``) and fails without them."""
    blocks = re.findall(r"```python\n(.*?)```", _section("usage"), re.S)
    assert blocks, "the usage section has no python example"
    namespace: dict = {}
    exec(compile(blocks[0], "README-usage", "exec"), namespace)
    assert namespace["T"].shape == (4, 4)
    assert namespace["J"].shape == (6, 6)
    assert float(namespace["w"]) > 1e-3, "the quick start's pose is (nearly) singular"
    assert namespace["T_batch"].shape == (1000, 4, 4)
    assert namespace["path"].q.shape == (301, 6)


def test_first_screen_has_the_two_fresh_machine_commands():
    head = README.read_text().split("<!-- section:usage -->")[0]
    commands = [line for line in head.splitlines() if line.startswith("python3 -m venv")]
    assert len(commands) == 2, commands
    assert commands[0].endswith("jaxkin paint")
    assert commands[1].endswith("python -m pytest -q")


def test_readme_is_short():
    text = README.read_text()
    total = len(text.splitlines())
    by_hand = len(_GENERATED.sub("", text).splitlines())
    assert by_hand <= README_MAX_HAND_LINES, f"README: {by_hand} lines outside generated blocks"
    assert total <= README_MAX_LINES, f"README: {total} lines"


def test_readme_and_docs_stand_on_their_own():
    """No reference to files outside the repository or to issue numbers."""
    for path in DOCS:
        text = path.read_text()
        assert "DESIGN.md" not in text and "STYLE.md" not in text, path.name
        hits = re.findall(r"\b[Ii]ssues? ?#?\d+", text)
        assert not hits, (path.name, hits)


def test_relative_links_point_to_existing_files_and_headings():
    bad = []
    for path in DOCS:
        for target in re.findall(r"\]\(([^)\s]+)\)", _FENCE.sub("", path.read_text())):
            if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
                continue
            file, _, anchor = target.partition("#")
            dest = (path.parent / file).resolve() if file else path
            if not dest.exists():
                bad.append(f"{path.name}: {target} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
                bad.append(f"{path.name}: {target} (no such heading)")
    assert not bad, bad


_REPO_PATH = re.compile(
    r"(?<![\w./])((?:jaxkin|experiments|benchmarks|tests|docs|figures)/[\w./*-]+)"
)


def test_cited_repository_paths_exist():
    """Every ``jaxkin/…``, ``experiments/…``, ``benchmarks/…`` … path the documents name (globs
    such as ``figures/singularity_*.png`` included) matches a file or folder of the repository."""
    bad = []
    for path in DOCS:
        for cited in set(_REPO_PATH.findall(path.read_text())):
            cited = cited.rstrip(".")
            if not glob.glob(str(ROOT / cited)):
                bad.append(f"{path.name}: {cited}")
    assert not bad, bad


_DOTTED = re.compile(r"(?<![\w.])jaxkin(?:\.\w+)+")


def _resolve(name: str):
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(name)


def test_cited_jaxkin_names_exist():
    """Every dotted ``jaxkin.…`` name in the documents imports (modules, functions, constants)."""
    bad = []
    for path in DOCS:
        for name in sorted(set(_DOTTED.findall(path.read_text()))):
            try:
                _resolve(name)
            except (ImportError, AttributeError) as exc:
                bad.append(f"{path.name}: {name} ({type(exc).__name__}: {exc})")
    assert not bad, bad


def test_cited_top_level_names_are_public():
    """Every ``jk.NAME`` in the documents is in ``jaxkin.__all__`` (the public API). Fails until
    the IK functions are re-exported at the top level."""
    bad = []
    for path in DOCS:
        for name in sorted(set(re.findall(r"(?<![\w.])jk\.(\w+)", path.read_text()))):
            if name not in jaxkin.__all__:
                bad.append(f"{path.name}: jk.{name}")
    assert not bad, bad


def test_hand_written_tables_have_one_cell_per_column():
    """A ``|`` inside a table cell must be escaped (``\\|``), or the row gets an extra column."""
    bad = []
    for path in DOCS:
        lines = _prose(path.read_text()).splitlines()
        for k, line in enumerate(lines):
            if not line.startswith("|") or (k and lines[k - 1].startswith("|")):
                continue
            rows = _table_at(lines, k)
            widths = {len(re.split(r"(?<!\\)\|", row.strip().strip("|"))) for row in rows}
            if len(widths) > 1:
                bad.append(f"{path.name}: the table starting '{line[:40]}' has rows of {widths}")
    assert not bad, bad


def _table_at(lines: list[str], start: int) -> list[str]:
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append(line)
    return rows
