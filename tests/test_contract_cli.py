"""The command line's failure contract.

Every failure of ``jaxkin paint | place | singularities`` is one line on stderr naming the
problem, with exit code 2 for bad input (scene file, options, output folders) — checked before
any computation — 3 for an internal error and 130 for Ctrl-C; ``paint`` exits 1 for an
infeasible plan (tested in ``test_paint.py``). Outputs are published whole: a run folder
swapped in by one rename, so an interrupted run leaves the previous complete run or the new
one, never a mix (failures injected at every step).
"""

import errno
import json
import os
import re
import sys
import tempfile
import types
from pathlib import Path

import pytest
from helpers import _leftovers, _one_line, _publish, _published
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxkin import cli
from jaxkin.models import urdf_path
from jaxkin.studies import _io
from jaxkin.studies import arms as arms_study
from jaxkin.studies import paint as paint_study
from jaxkin.studies import place as place_study
from jaxkin.studies import singularities as sing_study


@pytest.fixture
def no_work(monkeypatch):
    """Any study computation fails the test: the checks must come first."""

    def started(*args, **kwargs):
        raise AssertionError("the computation started before the input checks")

    monkeypatch.setattr("jaxkin.painting.planner.plan_and_verify", started)
    monkeypatch.setattr(place_study, "compute", started)
    monkeypatch.setattr(place_study, "speed_study", started)
    monkeypatch.setattr(sing_study, "joint_study", started)
    monkeypatch.setattr(arms_study, "compute", started)


def _report_with(tool=0.15, **z) -> dict:
    """A minimal `jaxkin place` report for the UR5e with the seed's placement, ``z`` changed,
    for a nozzle ``tool`` m ahead of the flange."""
    zd = {**dict(x=0.0, y=0.0, z=0.0, yaw=0.0, x0=-0.15, standoff=0.1, spin=0.0), **z}
    scene = {"robot": "ur5e", "nozzle_offset_m": [0.0, 0.0, tool]}
    return {"scene": scene, "optimiser": {"best": {"z": zd}}}


def _write(path: Path, data) -> Path:
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


# ---------------------------------------------------------------------------------------
# bad input: one line, exit 2, nothing computed, nothing written
# ---------------------------------------------------------------------------------------

PAINT_CASES = {
    "config not UTF-8": (
        lambda d: ["--config", str(_write(d / "s.toml", b"[door]\n# T\xfcre\n"))],
        r"scene config '.*s.toml' is not UTF-8 text: byte 0xfc at offset 10",
    ),
    "duplicate key": (
        lambda d: ["--config", str(_write(d / "s.toml", "[door]\nwidth_m=1\nwidth_m=2\n"))],
        r"key 'door.width_m' is defined twice \(line 3\)",
    ),
    "config missing": (lambda d: ["--config", str(d / "none.toml")], r"cannot read .*none.toml"),
    "config a folder": (lambda d: ["--config", str(d)], r"cannot read .*Is a directory"),
    "value out of range": (
        lambda d: ["--config", str(_write(d / "s.toml", "[timing]\nT_s = -1\n"))],
        r"'timing.T_s' must be in \(0, 60\] s, got -1",
    ),
    "robot unknown": (
        lambda d: ["--robot", "kuka"],
        r"robot override must be one of \[.*'panda'.*got 'kuka'",
    ),
    "urdf missing": (
        lambda d: ["--config", str(_write(d / "s.toml", '[robot]\nurdf = "arm.urdf"\n'))],
        r"scene key 'robot.urdf': no such file '.*arm.urdf'",
    ),
    "urdf link missing": (
        lambda d: [
            "--config",
            str(
                _write(
                    d / "s.toml",
                    f'[robot]\nurdf = "{urdf_path("panda")}"\ntip_link = "no_link"\n',
                )
            ),
        ],
        r"scene key 'robot.urdf'.*no_link",
    ),
    "placement missing": (
        lambda d: ["--placement", str(d / "none.json")],
        r"--placement '.*none.json': cannot read placement file '.*none.json': No such file",
    ),
    "placement not a report": (
        lambda d: ["--placement", str(_write(d / "p.json", '{"optimiser": {}}'))],
        r"--placement '.*p.json': placement file '.*p.json' is not a `jaxkin place` placement "
        r"file or report: missing or bad 'scene'",
    ),
    "placement of another robot": (
        lambda d: ["--robot", "panda", "--placement", "jaxkin/painting/placements/ur5e.json"],
        r"--placement '.*ur5e.json': placement file '.*ur5e.json' was optimised for 'ur5e', "
        r"the scene's robot is 'panda'",
    ),
    "placement of another tool": (
        lambda d: ["--placement", str(_write(d / "p.json", json.dumps(_report_with(tool=0.03))))],
        r"optimised for the nozzle offset \[0.0, 0.0, 0.03\] m, the scene's "
        r"tool.nozzle_offset_m is \[0.0, 0.0, 0.15\] m: rerun `jaxkin place` for this tool",
    ),
    "placement and manual placement": (
        lambda d: ["--placement", "x.json", "--manual-placement"],
        r"--placement and --manual-placement exclude each other",
    ),
    "placement stand-off out of band": (
        lambda d: [
            "--placement",
            str(_write(d / "p.json", json.dumps(_report_with(standoff=0.5)))),
        ],
        r"--placement '.*p.json': placement file .*p.json': stand-off 0.5 m is outside the "
        r"scene's band",
    ),
    "repeats 0": (lambda d: ["--repeats", "0"], r"--repeats must be at least 1, got 0"),
    "repeats not a number": (lambda d: ["--repeats", "x"], r"argument --repeats: invalid int"),
    "unknown option": (lambda d: ["--bogus"], r"unrecognized arguments: --bogus \(see --help\)"),
    "out an existing file": (
        lambda d: ["--out", str(_write(d / "f", "x"))],
        r"--out '.*f' is an existing file, not a folder",
    ),
    "out below a file": (
        lambda d: ["--out", str(_write(d / "f", "x") / "sub")],
        r"--out '.*f/sub' is not a writable folder",
    ),
    "run folder taken": (
        lambda d: (d / "o" / "paint").mkdir(parents=True) or ["--out", str(d / "o")],
        r"--out: '.*o/paint' exists and is not a run link written by jaxkin",
    ),
    "figures an existing file": (
        lambda d: ["--figures", str(_write(d / "f.png", "x"))],
        r"--figures '.*f.png' is an existing file",
    ),
    "cache below a file": (
        lambda d: ["--cache-dir", str(_write(d / "f", "x") / "c")],
        r"--cache-dir '.*' is not a writable folder",
    ),
    "servo rate not offered": (
        lambda d: ["--servo-hz", "250"],
        r"argument --servo-hz: invalid choice: 250",
    ),
    "conveyor mode unknown": (
        lambda d: ["--conveyor", "belt"],
        r"argument --conveyor: invalid choice: 'belt'",
    ),
    "valve lead negative": (
        lambda d: ["--valve-lead-s", "-0.01"],
        r"--valve-lead-s must be in \[0, 0.5\] s, got -0.01",
    ),
    "valve lead not a number": (
        lambda d: ["--valve-lead-s", "nan"],
        r"--valve-lead-s must be in \[0, 0.5\] s, got nan",
    ),
    "tracking without an encoder": (
        lambda d: ["--conveyor", "tracking"],
        r"--conveyor tracking needs --encoder-ticks-per-m",
    ),
    "encoder ticks zero": (
        lambda d: ["--conveyor", "tracking", "--encoder-ticks-per-m", "0"],
        r"--encoder-ticks-per-m must be in \(0, 1e9\], got 0.0",
    ),
    "encoder ticks without tracking": (
        lambda d: ["--encoder-ticks-per-m", "1000"],
        r"--encoder-ticks-per-m applies only to --conveyor tracking",
    ),
}


@pytest.mark.parametrize("case", sorted(PAINT_CASES))
def test_paint_bad_input_is_one_line_exit_2_before_any_work(case, tmp_path, capsys, no_work):
    make, pattern = PAINT_CASES[case]
    extra = make(tmp_path)
    argv = ["--out", str(tmp_path / "results"), "--figures", str(tmp_path / "figs")]
    no_cache = [] if "--cache-dir" in extra else ["--no-cache"]
    rc = paint_study.main(argv + no_cache + ["--quiet"] + extra)
    line = _one_line(capsys, "jaxkin paint")
    assert rc == 2, line
    assert re.search(pattern, line), line
    if "--out" not in extra:
        results = tmp_path / "results"
        assert not results.exists() or not any(results.iterdir())  # nothing was published


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only folder")
def test_paint_unwritable_out_folder(tmp_path, capsys, no_work):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    rc = paint_study.main(["--out", str(locked), "--no-figures", "--no-cache"])
    assert rc == 2
    assert "is not a writable folder: Permission denied" in _one_line(capsys, "jaxkin paint")


PLACE_CASES = {
    "steps 0": (lambda d: ["--steps", "0"], r"--steps must be at least 1, got 0"),
    "branch 9": (lambda d: ["--branch", "9"], r"--branch must be in 0..7, got 9"),
    "closed form for a panda": (
        lambda d: ["--robot", "panda", "--solver", "closed-form"],
        r"--solver closed-form needs a UR arm, got 'panda'",
    ),
    "solver unknown": (lambda d: ["--solver", "newton"], r"argument --solver: invalid choice"),
    "robot unknown": (lambda d: ["--robot", "kuka"], r"robot override must be one of"),
    "lr nan": (lambda d: ["--lr", "nan"], r"--lr must be a positive number, got nan"),
    "grid 0": (lambda d: ["--grid", "2", "0", "2", "2"], r"--grid must be 4 counts"),
    "speeds negative": (lambda d: ["--speeds", "-0.1"], r"--speeds must be in \[0, 2\] m/s"),
    "speeds and times": (
        lambda d: ["--speeds", "0.1", "--times", "3"],
        r"--speeds must be given without --times",
    ),
    "config not UTF-8": (
        lambda d: ["--config", str(_write(d / "p.toml", b"\xff"))],
        r"'.*p.toml' is not UTF-8 text",
    ),
    "out an existing file": (
        lambda d: ["--out", str(_write(d / "f", "x"))],
        r"--out '.*f' is an existing file",
    ),
    "speed study out a file": (
        lambda d: ["--speeds", "0.1", "--out", str(_write(d / "f", "x"))],
        r"--out '.*f' is an existing file",
    ),
    "figures below a file": (
        lambda d: ["--figures", str(_write(d / "f", "x") / "g")],
        r"--figures '.*' is not a writable folder",
    ),
}


@pytest.mark.parametrize("case", sorted(PLACE_CASES))
def test_place_bad_input_is_one_line_exit_2_before_any_work(case, tmp_path, capsys, no_work):
    make, pattern = PLACE_CASES[case]
    argv = ["--out", str(tmp_path / "results"), "--figures", str(tmp_path / "figs")]
    rc = place_study.main(argv + make(tmp_path))
    line = _one_line(capsys, "jaxkin place")
    assert rc == 2 and re.search(pattern, line), line


ARMS_CASES = {
    "steps 0": (lambda d: ["--steps", "0"], r"--steps must be at least 1, got 0"),
    "starts negative": (lambda d: ["--starts", "-2"], r"--starts must be at least 1, got -2"),
    "unknown arm": (lambda d: ["--arms", "ur4e"], r"argument --arms: invalid choice: 'ur4e'"),
    "out an existing file": (
        lambda d: ["--out", str(_write(d / "f", "x"))],
        r"--out '.*f' is an existing file",
    ),
    "figures below a file": (
        lambda d: ["--figures", str(_write(d / "f", "x") / "g")],
        r"--figures '.*' is not a writable folder",
    ),
}


@pytest.mark.parametrize("case", sorted(ARMS_CASES))
def test_arms_bad_input_is_one_line_exit_2_before_any_work(case, tmp_path, capsys, no_work):
    make, pattern = ARMS_CASES[case]
    argv = ["--out", str(tmp_path / "records"), "--figures", str(tmp_path / "figs")]
    rc = arms_study.main(argv + make(tmp_path))
    line = _one_line(capsys, "jaxkin arms")
    assert rc == 2 and re.search(pattern, line), line


SING_CASES = {
    "results a folder": (lambda d: ["--results", str(d)], r"--results '.*' is a folder"),
    "results below a file": (
        lambda d: ["--results", str(_write(d / "f", "x") / "s.json")],
        r"--results's folder '.*f' is an existing file",
    ),
    "figures a file": (
        lambda d: ["--figures", str(_write(d / "f", "x"))],
        r"--figures '.*f' is an existing file",
    ),
    "unknown option": (lambda d: ["--fast"], r"unrecognized arguments: --fast"),
}


@pytest.mark.parametrize("case", sorted(SING_CASES))
def test_singularities_bad_input_is_one_line_exit_2(case, tmp_path, capsys, no_work):
    make, pattern = SING_CASES[case]
    argv = ["--quick", "--results", str(tmp_path / "s.json"), "--figures", str(tmp_path / "f")]
    rc = sing_study.main(argv + make(tmp_path))
    line = _one_line(capsys, "jaxkin singularities")
    assert rc == 2 and re.search(pattern, line), line


# ---------------------------------------------------------------------------------------
# the jaxkin command
# ---------------------------------------------------------------------------------------


def test_cli_unknown_or_missing_command(capsys):
    assert cli.main(["paintt"]) == 2
    assert "unknown command 'paintt' (commands: paint, place" in _one_line(capsys, "jaxkin")
    assert cli.main([]) == 2
    assert "no command given" in _one_line(capsys, "jaxkin")
    assert cli.main(["--help"]) == 0 and "usage: jaxkin" in capsys.readouterr().out


def test_cli_tables_check_is_one_line_and_regenerates(tmp_path, capsys):
    doc = tmp_path / "doc.md"
    doc.write_text("intro\n<!-- table:paint-speed -->\nstale\n<!-- /table:paint-speed -->\nend\n")
    assert cli.main(["tables", "--check", str(doc)]) == 1
    line = _one_line(capsys, "jaxkin tables")
    assert re.search(r"differ from the records .*doc\.md \(paint-speed\)", line), line
    assert cli.main(["tables", str(doc)]) == 0
    capsys.readouterr()
    text = doc.read_text()
    assert text.startswith("intro\n") and text.endswith("end\n") and "stale" not in text
    assert "Paint speed:" in text
    assert cli.main(["tables", "--check", str(doc)]) == 0
    assert cli.main(["tables", "--records", str(tmp_path / "none")]) == 2
    assert "--records '" in _one_line(capsys, "jaxkin tables")
    assert cli.main(["tables", "--bogus"]) == 2
    assert "(see --help)" in _one_line(capsys, "jaxkin tables")


def test_cli_passes_the_study_exit_code(capsys, no_work):
    assert cli.main(["paint", "--repeats", "-3", "--no-cache"]) == 2
    assert "--repeats must be at least 1, got -3" in _one_line(capsys, "jaxkin paint")


@pytest.mark.parametrize(
    "exc, code, pattern",
    [
        (ValueError("q must have shape (..., 6), got (3,)"), 2, r"q must have shape"),
        (OSError(errno.EISDIR, "Is a directory", "out.json"), 2, r"Is a directory: 'out.json'"),
        (_io.CliError("--sizes must be positive"), 2, r"--sizes must be positive"),
        (KeyboardInterrupt(), 130, r"interrupted"),
    ],
)
def test_cli_maps_what_escapes_a_study_to_one_line(monkeypatch, capsys, exc, code, pattern):
    """A study that lets an exception escape (e.g. ``bench`` writing its report into a
    folder) still gets the contract's one line and exit code from the ``jaxkin`` command."""

    def main(argv):
        raise exc

    monkeypatch.setitem(sys.modules, "fake_study", types.SimpleNamespace(main=main))
    monkeypatch.setitem(cli.COMMANDS, "fake", ("fake_study", "a study that fails"))
    assert cli.main(["fake"]) == code
    assert re.search(pattern, _one_line(capsys, "jaxkin fake"))


def test_cli_internal_error_shows_the_traceback_and_exits_3(monkeypatch, capsys):
    def main(argv):
        raise TypeError("unsupported operand")

    monkeypatch.setitem(sys.modules, "fake_study", types.SimpleNamespace(main=main))
    monkeypatch.setitem(cli.COMMANDS, "fake", ("fake_study", "a study with a bug"))
    assert cli.main(["fake"]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err
    last = err.splitlines()[-1]
    assert last == "jaxkin fake: internal error (a bug; the traceback is above): TypeError: " + (
        "unsupported operand"
    )


# ---------------------------------------------------------------------------------------
# atomic outputs: one file, one run folder
# ---------------------------------------------------------------------------------------


def test_atomic_file_is_complete_or_untouched(tmp_path):
    path = tmp_path / "report.json"
    path.write_text("old")
    with pytest.raises(RuntimeError), _io.atomic_path(path) as tmp:
        tmp.write_text("half of the new")
        raise RuntimeError("interrupted mid-write")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["report.json"]
    _io.write_text(path, "new")
    assert path.read_text() == "new" and [p.name for p in tmp_path.iterdir()] == ["report.json"]
    plain = tmp_path / "plain"
    plain.write_text("x")
    assert path.stat().st_mode == plain.stat().st_mode  # the usual permissions, not 0600


def test_run_folder_publishes_replaces_and_keeps_only_the_current_run(tmp_path):
    a = {"paint_report.json": b'{"run": 1}', "paint.script": b"def p():\nend\n"}
    id_a = _publish(tmp_path, a)
    assert _published(tmp_path) == (id_a, a)
    assert os.readlink(tmp_path / "paint") == os.path.join(".paint-runs", id_a)  # relative
    b = {"paint_report.json": b'{"run": 2}', "paint_fine.npz": bytes(range(256)) * 50}
    id_b = _publish(tmp_path, b)
    assert _published(tmp_path) == (id_b, b)  # the old paint.script is gone with its run
    assert sorted(p.name for p in (tmp_path / ".paint-runs").iterdir()) == [id_b]
    manifest = json.loads((tmp_path / "paint" / "manifest.json").read_text())
    assert manifest["study"] == "test" and set(manifest["files"]) == set(b)
    assert not _leftovers(tmp_path)


def test_run_interrupted_mid_write_leaves_the_previous_run_or_nothing(tmp_path):
    files = {"a.csv": b"1,2\n", "b.npz": b"\x00" * 1000, "c.json": b"{}"}
    with pytest.raises(OSError, match="No space"):
        _publish(tmp_path, files, fail_in_body_after=2)
    assert _published(tmp_path) == (None, {}) and not _leftovers(tmp_path)  # nothing at all
    old = _publish(tmp_path, files)
    for k in range(3):
        with pytest.raises(OSError):
            _publish(tmp_path, {f: d + b"new" for f, d in files.items()}, fail_in_body_after=k)
        assert _published(tmp_path) == (old, files) and not _leftovers(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        with _io.RunFolder(tmp_path, "paint") as run:
            run.write_text("a.csv", "partial")
            raise KeyboardInterrupt
    assert _published(tmp_path) == (old, files) and not _leftovers(tmp_path)


class _FailAt:
    """Patches the file-system calls publishing uses; the ``fail_at``-th call raises."""

    def __init__(self, monkeypatch, fail_at: int | None):
        self.calls, self.fail_at = 0, fail_at
        for name in ("rename", "replace", "symlink", "fsync"):
            monkeypatch.setattr(os, name, self._wrap(getattr(os, name)))
        monkeypatch.setattr(Path, "mkdir", self._wrap(Path.mkdir))
        monkeypatch.setattr(_io, "sha256", self._wrap(_io.sha256))

    def _wrap(self, fn):
        def wrapper(*args, **kwargs):
            self.calls += 1
            if self.calls == self.fail_at:
                raise OSError(errno.EIO, "injected I/O error")
            return fn(*args, **kwargs)

        return wrapper


def test_a_failure_at_any_step_of_publishing_leaves_the_old_run_or_the_new(tmp_path):
    """Every file-system call of a run (create, write, fsync, hash, rename, link) made to fail
    in turn: afterwards the folder shows the complete old run or the complete new one."""
    old_files = {"r.json": b"old", "t.csv": b"1\n", "p.script": b"old program"}
    new_files = {"r.json": b"new", "t.csv": b"2\n"}
    outcomes = set()
    for k in range(1, 200):
        parent = tmp_path / f"k{k}"
        old = _publish(parent, old_files)
        with pytest.MonkeyPatch.context() as mp:
            probe = _FailAt(mp, k)
            try:
                new = _publish(parent, new_files)
            except OSError:
                new = None
        got = _published(parent)
        if new is None:
            assert got == (old, old_files), k
        else:
            assert got == (new, new_files), k  # a failure while tidying up is harmless
        assert not any(n.endswith(".partial") for n in _leftovers(parent)), k
        outcomes.add("old" if new is None else "new")
        if probe.calls < k:  # this run made fewer calls: every step has been failed once
            break
    assert outcomes == {"old", "new"} and k > 10, (outcomes, k)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.dictionaries(st.sampled_from(["a.csv", "b.json", "c.npz"]), st.binary(), min_size=1),
            st.one_of(st.none(), st.integers(0, 3)),
        ),
        min_size=1,
        max_size=5,
    )
)
def test_any_sequence_of_runs_shows_the_last_complete_one(runs):
    """Runs that complete or fail mid-write, in any order: the folder always shows exactly the
    last complete run's files (or nothing before the first), with no partial folder left."""
    with tempfile.TemporaryDirectory() as d:
        expect = (None, {})
        for files, fail in runs:
            try:
                run_id = _publish(d, files, fail_in_body_after=fail)
            except OSError:
                pass
            else:
                expect = (run_id, files)
            assert _published(d) == expect
            assert not _leftovers(d)


def test_tidying_removes_abandoned_runs_and_legacy_files(tmp_path):
    runs = tmp_path / ".paint-runs"
    (runs / "20000101T000000Z-000000.partial").mkdir(parents=True)  # killed an hour ago
    (runs / "29990101T000000Z-000000.partial").mkdir()  # a run still being written
    (runs / "20000101T000000Z-111111").mkdir()  # complete, but never published
    os.symlink("x", tmp_path / ".paint.20000101T000000Z-000000.link")
    old = os.path.getmtime(runs) - 2 * _io.STALE_S
    os.utime(runs / "20000101T000000Z-000000.partial", (old, old))
    os.utime(tmp_path / ".paint.20000101T000000Z-000000.link", (old, old), follow_symlinks=False)
    (tmp_path / "paint_report.json").write_text("{}")  # the flat layout of earlier versions
    (tmp_path / "paint.script").write_text("stale program")
    (tmp_path / "paint_fine.npz").mkdir()  # not a file: left alone
    legacy = ("paint_report.json", "paint.script", "paint_fine.npz", "paint_trajectory.csv")
    run_id = _publish(tmp_path, {"x.json": b"{}"}, legacy=legacy)
    assert sorted(p.name for p in runs.iterdir()) == sorted(
        [run_id, "29990101T000000Z-000000.partial"]
    )
    assert (
        not (tmp_path / "paint.script").exists() and not (tmp_path / "paint_report.json").exists()
    )
    assert (tmp_path / "paint_fine.npz").is_dir()
    assert _leftovers(tmp_path) == ["29990101T000000Z-000000.partial"]


def test_read_run_detects_a_changed_or_foreign_file(tmp_path):
    _publish(tmp_path, {"r.json": b"{}", "t.csv": b"1\n"})
    link = tmp_path / "paint"
    (link / "t.csv").write_bytes(b"2\n")
    with pytest.raises(ValueError, match="t.csv differs from its manifest"):
        _io.read_run(link)
    (link / "t.csv").write_bytes(b"1\n")
    (link / "extra.csv").write_bytes(b"")
    with pytest.raises(ValueError, match="extra.csv"):
        _io.read_run(link)
