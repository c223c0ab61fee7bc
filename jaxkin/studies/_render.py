"""Figures drawn by a child process while the study computes.

A study starts the child early with :class:`Renderer` — a fresh interpreter
(``python -m jaxkin.studies._render``, never a fork of a process that has started JAX) that
imports matplotlib and the figure code while the parent traces and compiles — sends it
pickled messages on its stdin as results become available (:meth:`Renderer.send`), and waits
for it at the end (:meth:`Renderer.finish`).

The child calls the study's render function ``fn(inbox, staging)`` (``inbox`` an iterator
over the messages, ``staging`` a hidden folder inside the figure folder), which writes each
figure atomically into ``staging`` and returns ``dict(written=[(file name, seconds), ...],
seconds={phase: seconds})``, the figures in the order they are listed; the child answers
with one JSON line on stdout. :meth:`Renderer.finish` then moves every figure into the
figure folder (one ``os.replace`` each, complete or not at all) and returns the final paths.
A failure of the child (an exception, a crash, a missing file) raises :class:`FigureError`
naming it, and the staging folder is removed: a failed run leaves no figures behind, and the
parent never treats a missing figure as drawn.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import pickle
import queue
import secrets
import shutil
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Iterator
from pathlib import Path


class FigureError(RuntimeError):
    """The figure process failed (its message names the figure code's error)."""


class Renderer:
    """The parent's handle on a figure child process (a context manager).

    Args:
        target: ``"module:function"``, the render function the child calls as
            ``function(inbox, staging) -> dict(written=[(file name, seconds), ...],
            seconds={phase: seconds})``.
        fig_dir: the figure folder (exists, writable); the staging folder is made in it.

    Leaving the ``with`` block by an exception stops the child and removes the staging
    folder; :meth:`finish` must be called on the normal path.
    """

    def __init__(self, target: str, fig_dir):
        self.target = target
        self.fig_dir = Path(fig_dir)
        self.staging = self.fig_dir / f".figures-{secrets.token_hex(4)}.partial"
        self.proc: subprocess.Popen | None = None
        #: after :meth:`finish`: seconds per figure file and per other phase of the child
        self.seconds: dict[str, float] = {}
        self._send_error: str | None = None

    def __enter__(self) -> Renderer:
        self.staging.mkdir()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "jaxkin.studies._render", self.target, str(self.staging)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            self.abort()
        return False

    def send(self, payload) -> None:
        """Pickle ``payload`` to the child (a failed child is reported by :meth:`finish`)."""
        if self._send_error is not None:
            return
        try:
            pickle.dump(payload, self.proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self.proc.stdin.flush()
        except OSError as exc:  # the child has exited: finish() says why
            self._send_error = f"{type(exc).__name__}: {exc}"

    def finish(self) -> list[Path]:
        """Wait for the child; move its figures into the figure folder.

        Returns:
            the final figure paths, in the render function's order.
        Raises:
            FigureError: the child failed, crashed or did not write a figure it listed.
        """
        try:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()
            answer = self.proc.stdout.read().decode("utf-8", "replace").strip()
            rc = self.proc.wait()
            try:
                result = json.loads(answer.splitlines()[-1]) if answer else {}
            except ValueError:
                result = {}
            if rc != 0 or "written" not in result:
                why = result.get("error") or self._send_error or "no answer"
                raise FigureError(f"the figure process failed (exit code {rc}): {why}")
            self.seconds.update(result.get("seconds") or {})
            paths = []
            for name, seconds in result["written"]:
                src = self.staging / name
                if name != Path(name).name or not src.is_file():
                    raise FigureError(f"the figure process listed {name!r} but did not write it")
                self.seconds[name] = float(seconds)
                paths.append((src, self.fig_dir / name))
            for src, dst in paths:
                os.replace(src, dst)
            return [dst for _, dst in paths]
        finally:
            shutil.rmtree(self.staging, ignore_errors=True)

    def abort(self) -> None:
        """Stop the child (if still running) and remove the staging folder."""
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()
            self.proc.kill()
            self.proc.wait()
        shutil.rmtree(self.staging, ignore_errors=True)


def _inbox(stream) -> Iterator:
    """The parent's messages until it closes the pipe, read by a thread as they come (the
    parent's writes never wait for a figure to be drawn)."""
    box: queue.Queue = queue.Queue()
    end = object()

    def read():
        try:
            while True:
                box.put(pickle.load(stream))
        except EOFError:
            box.put(end)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the render function
            box.put(exc)

    threading.Thread(target=read, daemon=True).start()
    while (item := box.get()) is not end:
        if isinstance(item, BaseException):
            raise item
        yield item


def timed(items: Iterator[Path]) -> list[tuple[str, float]]:
    """``[(file name, seconds), ...]`` of a generator that writes one figure per step."""
    out, t0 = [], time.perf_counter()
    for path in items:
        t1 = time.perf_counter()
        out.append((Path(path).name, round(t1 - t0, 4)))
        t0 = t1
    return out


def _child(target: str, staging: str) -> int:
    module, _, name = target.partition(":")
    answer = sys.stdout
    sys.stdout = sys.stderr  # the figure code's prints never corrupt the answer
    try:
        fn = getattr(importlib.import_module(module), name)
        result = fn(_inbox(sys.stdin.buffer), Path(staging))
        answer.write(json.dumps(result) + "\n")
        return 0
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which fails loudly
        traceback.print_exc()
        answer.write(json.dumps(dict(error=f"{type(exc).__name__}: {exc}")) + "\n")
        return 1
    finally:
        answer.flush()


if __name__ == "__main__":
    code = _child(sys.argv[1], sys.argv[2])
    sys.stderr.flush()
    os._exit(code)  # at once: the reader thread may still wait on the parent's pipe
