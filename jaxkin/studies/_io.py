"""How the studies write their outputs and report their failures.

* :func:`atomic_path`, :func:`write_text`, :func:`write_bytes`, :func:`save_figure`: a file
  appears under its final name complete or not at all (a temporary file in the same folder,
  ``fsync``, then one ``os.replace``).
* :class:`RunFolder`: the files of one run are written into a hidden folder
  ``<out>/.<name>-runs/<run id>/`` and published together by replacing one symbolic link,
  ``<out>/<name> -> .<name>-runs/<run id>``. A reader of ``<out>/<name>/`` sees the previous
  run's complete set or this run's, never a mix; ``manifest.json`` in it names the run id and
  lists every file with its size and SHA-256. Superseded runs are removed after the swap.
* :func:`check_folder`, :func:`check_file`, :func:`check_run_folder`: output options checked
  before the expensive work.
* :func:`guarded`: a command's failures as one line on stderr with the exit codes
  :data:`EXIT_BAD_INPUT` (bad input, output not writable), :data:`EXIT_INTERNAL` (a bug; the
  traceback is printed) and :data:`EXIT_INTERRUPTED`.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import hashlib
import json
import os
import secrets
import shutil
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path

EXIT_OK = 0
EXIT_INFEASIBLE = 1  # the plan fails a gating check (its report is written)
EXIT_BAD_INPUT = 2  # bad command line or configuration, or an output that cannot be written
EXIT_INTERNAL = 3  # an unexpected exception (a bug): traceback, then one line
EXIT_INTERRUPTED = 130  # Ctrl-C

MANIFEST = "manifest.json"
#: a partial run folder or temporary link older than this is abandoned (its run was killed)
STALE_S = 3600.0


class CliError(Exception):
    """A bad command line or an output that cannot be written (one line, exit code 2)."""


class ArgumentParser(argparse.ArgumentParser):
    """``argparse`` with one-line errors: a bad option raises :class:`CliError`."""

    def error(self, message: str):
        raise CliError(f"{message} (see --help)")


def one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines included) collapsed to one space."""
    return " ".join(str(text).split())


def _say(prog: str, message: str) -> None:
    print(f"{prog}: {one_line(message)}", file=sys.stderr, flush=True)


def os_error_text(exc: OSError) -> str:
    """``"<reason>: '<file>'"`` for an ``OSError``."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    return f"{reason}: {str(exc.filename)!r}" if exc.filename else reason


def guarded(prog: str, body: Callable[[], int]) -> int:
    """Run a command's ``body`` and turn its failures into the exit codes of the contract.

    ``CliError``, ``ValueError`` (bad input; :class:`jaxkin.painting.scene.SceneError` is one) and
    ``OSError`` (an output that cannot be written) print ``"<prog>: <message>"`` as one line on
    stderr and return :data:`EXIT_BAD_INPUT`; Ctrl-C returns :data:`EXIT_INTERRUPTED`; any other
    exception is a bug: its traceback, then one line, and :data:`EXIT_INTERNAL`. Returns
    ``body()``'s exit code otherwise.
    """
    try:
        return int(body() or 0)
    except (CliError, ValueError) as exc:
        _say(prog, str(exc) or type(exc).__name__)
        return EXIT_BAD_INPUT
    except OSError as exc:
        _say(prog, os_error_text(exc))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _say(prog, "interrupted")
        return EXIT_INTERRUPTED
    except Exception as exc:
        traceback.print_exc()
        _say(prog, f"internal error (a bug; the traceback is above): {type(exc).__name__}: {exc}")
        return EXIT_INTERNAL


# ---------------------------------------------------------------------------------------
# one file at a time
# ---------------------------------------------------------------------------------------


def _fsync_file(path: Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def _fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (a no-op where folders cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) for a writer that takes a file name.

    When the block ends normally the file is flushed to disk and renamed onto ``path`` in one
    step; when it raises, the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(path.parent)


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`); returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically (see :func:`atomic_path`)."""
    return write_bytes(path, text.encode("utf-8"))


def save_figure(fig, path, **savefig_kw) -> Path:
    """``fig.savefig(path, **savefig_kw)`` atomically (the format follows the suffix)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **savefig_kw)
    return Path(path)


def sha256(path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ---------------------------------------------------------------------------------------
# checks before the expensive work
# ---------------------------------------------------------------------------------------


def check_folder(path, option: str) -> Path:
    """Create the folder ``path`` if needed and prove a file can be written in it.

    Raises :class:`CliError` naming ``option`` for an existing file, a folder that cannot be
    created or one that is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise CliError(f"{option} {str(path)!r} is an existing file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".jaxkin-probe-{secrets.token_hex(4)}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise CliError(f"{option} {str(path)!r} is not a writable folder: {reason}") from None
    return path


def check_file(path, option: str) -> Path:
    """``path`` is a file that can be written (not a folder; its folder writable, created)."""
    path = Path(path)
    if path.is_dir():
        raise CliError(f"{option} {str(path)!r} is a folder; give a file name")
    check_folder(path.parent, f"{option}'s folder")
    return path


def check_run_folder(parent, name: str, option: str) -> Path:
    """``parent`` can hold the run folder ``parent/name`` of :class:`RunFolder`.

    The folder must be writable and support symbolic links, and ``parent/name`` must be absent
    or a link (a run published earlier). Raises :class:`CliError` naming ``option``.
    """
    parent = check_folder(parent, option)
    link = parent / name
    if link.exists() and not link.is_symlink():
        raise CliError(
            f"{option}: {str(link)!r} exists and is not a run link written by jaxkin; "
            f"move it away or choose another {option}"
        )
    probe = parent / f".jaxkin-probe-{secrets.token_hex(4)}.link"
    try:
        os.symlink(".", probe)
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise CliError(
            f"{option} {str(parent)!r} does not support symbolic links ({reason}); "
            "choose a folder on a local file system"
        ) from None
    return parent


# ---------------------------------------------------------------------------------------
# one run, published whole
# ---------------------------------------------------------------------------------------


def new_run_id() -> str:
    """A sortable, unique run id: UTC time and 6 random hex digits, ``20250101T120000Z-3f9a1c``."""
    now = datetime.datetime.now(datetime.UTC)
    return now.strftime("%Y%m%dT%H%M%SZ") + "-" + secrets.token_hex(3)


class RunFolder:
    """The output files of one run, published together (see the module docstring).

    Use as a context manager::

        with RunFolder("results", "paint", meta={...}) as run:
            run.write_text("paint_report.json", text)
            np.savez_compressed(run.path("paint_fine.npz"), ...)

    Leaving the block normally publishes the run: ``manifest.json`` (``run_id``,
    ``created_utc``, ``meta``'s keys and ``files``: name → bytes, SHA-256) is written, the
    folder gets its final name and the link ``parent/name`` is replaced by one pointing to it.
    Leaving it with an exception discards the run: ``parent/name`` still shows the previous
    run. After publishing, older runs, partial folders of runs killed more than
    :data:`STALE_S` ago and the ``legacy`` files directly in ``parent`` (the same study's
    outputs in an older flat layout) are removed. One run at a time per folder.
    """

    def __init__(self, parent, name: str, *, meta: dict | None = None, legacy=()):
        self.parent = Path(parent)
        self.name = name
        self.link = self.parent / name
        self.runs = self.parent / f".{name}-runs"
        self.run_id = new_run_id()
        self.staging = self.runs / f"{self.run_id}.partial"
        self.final = self.runs / self.run_id
        self.meta = dict(meta or {})
        self.legacy = tuple(legacy)
        self.files: dict[str, Path] = {}
        self.removed: list[str] = []

    def __enter__(self) -> RunFolder:
        self.staging.mkdir(parents=True)
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.commit()
        else:
            shutil.rmtree(self.staging, ignore_errors=True)
        return False

    def path(self, filename: str) -> Path:
        """Where to write the run's file ``filename`` (inside the unpublished folder)."""
        if (
            not filename
            or filename != Path(filename).name
            or filename.startswith(".")
            or filename == MANIFEST
        ):
            raise ValueError(f"run file name must be a plain file name, got {filename!r}")
        self.files[filename] = self.staging / filename
        return self.files[filename]

    def write_text(self, filename: str, text: str) -> Path:
        """Write the run's file ``filename`` as UTF-8 text."""
        path = self.path(filename)
        path.write_text(text, encoding="utf-8")
        return path

    def commit(self) -> Path:
        """Publish the run (called by the context manager); returns ``parent/name``."""
        published = False
        try:
            entries = {}
            for filename, path in sorted(self.files.items()):
                if not path.is_file():
                    raise FileNotFoundError(f"run file {filename!r} was declared but not written")
                _fsync_file(path)
                entries[filename] = dict(bytes=path.stat().st_size, sha256=sha256(path))
            manifest = dict(
                run_id=self.run_id,
                created_utc=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                **self.meta,
                files=entries,
            )
            (self.staging / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
            _fsync_file(self.staging / MANIFEST)
            _fsync_dir(self.staging)
            os.rename(self.staging, self.final)
            _fsync_dir(self.runs)
            tmp_link = self.parent / f".{self.name}.{self.run_id}.link"
            os.symlink(os.path.join(self.runs.name, self.run_id), tmp_link)
            try:
                os.replace(tmp_link, self.link)  # the one step that publishes the run
            except BaseException:
                with contextlib.suppress(OSError):
                    tmp_link.unlink()
                raise
            published = True
            _fsync_dir(self.parent)
        finally:
            if not published:
                shutil.rmtree(self.staging, ignore_errors=True)
                shutil.rmtree(self.final, ignore_errors=True)
        self._tidy()
        return self.link

    def _tidy(self) -> None:
        """Remove superseded runs, abandoned partial runs and legacy files (best effort)."""
        now = time.time()

        def stale(p: Path) -> bool:
            with contextlib.suppress(OSError):
                return now - p.lstat().st_mtime > STALE_S
            return False

        with contextlib.suppress(OSError):
            for entry in self.runs.iterdir():
                if entry.name == self.run_id:
                    continue
                if not entry.name.endswith(".partial") or stale(entry):
                    shutil.rmtree(entry, ignore_errors=True)
                    self.removed.append(str(entry))
        with contextlib.suppress(OSError):
            for entry in self.parent.glob(f".{self.name}.*.link"):
                if stale(entry):
                    entry.unlink()
        for filename in self.legacy:
            p = self.parent / filename
            if p.is_file() and not p.is_symlink():
                with contextlib.suppress(OSError):
                    p.unlink()
                    self.removed.append(str(p))


def read_run(link) -> dict:
    """The manifest of the run published at ``link`` (``<out>/<name>``) with its files checked.

    Returns the manifest; raises ``ValueError`` if a listed file is missing or differs from
    its recorded size or SHA-256, or if the folder holds a file the manifest does not list.
    """
    link = Path(link)
    manifest = json.loads((link / MANIFEST).read_text(encoding="utf-8"))
    files = manifest["files"]
    present = {p.name for p in link.iterdir()} - {MANIFEST}
    if present != set(files):
        raise ValueError(f"run {manifest['run_id']}: files {sorted(present ^ set(files))} differ")
    for filename, entry in files.items():
        path = link / filename
        if path.stat().st_size != entry["bytes"] or sha256(path) != entry["sha256"]:
            raise ValueError(f"run {manifest['run_id']}: {filename} differs from its manifest")
    return manifest
