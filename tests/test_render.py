"""The figure child process: its figures appear only when it succeeds; a failure is loud."""

from __future__ import annotations

import os
import textwrap

import pytest

from jaxkin.studies import _io
from jaxkin.studies._render import FigureError, Renderer

TARGETS = textwrap.dedent(
    """
    from pathlib import Path

    def draw(inbox, staging):
        names = next(inbox)["names"]
        extra = next(inbox)["extra"]  # the second message, sent while this one "draws"
        for name in [extra, *names]:
            (Path(staging) / name).write_text(name)
        return dict(written=[(n, 0.5) for n in [extra, *names]], seconds=dict(setup=1.0))

    def broken(inbox, staging):
        next(inbox)
        (Path(staging) / "half.png").write_text("x")
        raise ValueError("the torque figure broke")

    def liar(inbox, staging):
        list(inbox)
        return dict(written=[("never.png", 0.1)], seconds={})
    """
)


@pytest.fixture
def targets(tmp_path, monkeypatch):
    (tmp_path / "fake_figures.py").write_text(TARGETS)
    path = os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH")) if p)
    monkeypatch.setenv("PYTHONPATH", path)
    figs = tmp_path / "figs"
    figs.mkdir()
    return figs


def test_figures_are_moved_in_after_the_child_succeeds_in_its_order(targets):
    with Renderer("fake_figures:draw", targets) as r:
        r.send(dict(names=["a.png", "b.gif"]))
        r.send(dict(extra="film.png"))
        written = r.finish()
    assert [p.name for p in written] == ["film.png", "a.png", "b.gif"]
    assert all(p.parent == targets and p.read_text() == p.name for p in written)
    assert sorted(p.name for p in targets.iterdir()) == ["a.png", "b.gif", "film.png"]
    assert r.seconds == {"setup": 1.0, "film.png": 0.5, "a.png": 0.5, "b.gif": 0.5}


@pytest.mark.parametrize(
    "target, pattern",
    [
        ("fake_figures:broken", r"exit code 1\): ValueError: the torque figure broke"),
        ("fake_figures:liar", r"listed 'never.png' but did not write it"),
    ],
)
def test_a_failing_child_raises_and_leaves_no_figures(targets, target, pattern, capsys):
    with pytest.raises(FigureError, match=pattern):
        with Renderer(target, targets) as r:
            r.send(dict(names=["a.png"]))
            r.finish()
    assert list(targets.iterdir()) == []  # neither figures nor the staging folder
    # the command turns it into exit code 3 and one line naming the figure error
    rc = _io.guarded("jaxkin paint", lambda: (_ for _ in ()).throw(FigureError("figs broke")))
    assert rc == _io.EXIT_INTERNAL
    assert capsys.readouterr().err.strip().endswith("FigureError: figs broke")


def test_an_error_in_the_parent_stops_the_child_and_removes_its_folder(targets):
    with pytest.raises(RuntimeError, match="the parent failed"):
        with Renderer("fake_figures:draw", targets) as r:
            r.send(dict(names=["a.png"]))
            raise RuntimeError("the parent failed")
    assert r.proc.poll() is not None
    assert list(targets.iterdir()) == []
