"""The README's usage example runs as written."""

from __future__ import annotations

import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def _section(name: str) -> str:
    text = README.read_text()
    match = re.search(rf"<!-- section:{name} -->(.*?)<!-- /section:{name} -->", text, re.S)
    assert match, f"README has no {name} section"
    return match.group(1)


def test_usage_example_runs():
    blocks = re.findall(r"```python\n(.*?)```", _section("usage"), re.S)
    assert blocks, "the usage section has no python example"
    namespace: dict = {}
    exec(compile(blocks[0], "README-usage", "exec"), namespace)
    assert namespace["T_world_tool"].shape == (301, 4, 4)
    assert namespace["J"].shape == (301, 6, 6)


def test_first_screen_has_the_two_fresh_machine_commands():
    head = README.read_text().split("<!-- section:usage -->")[0]
    commands = [line for line in head.splitlines() if line.startswith("python3 -m venv")]
    assert len(commands) == 2, commands
    assert commands[0].endswith("jaxkin paint")
    assert commands[1].endswith("python -m pytest -q")


def test_readme_and_docs_stand_on_their_own():
    """No reference to files outside the repository or to issue numbers."""
    docs = [README, *sorted((README.parent / "docs").glob("*.md"))]
    for path in docs:
        text = path.read_text()
        assert "DESIGN.md" not in text and "STYLE.md" not in text, path.name
        hits = re.findall(r"\b[Ii]ssues? ?#?\d+", text)
        assert not hits, (path.name, hits)
