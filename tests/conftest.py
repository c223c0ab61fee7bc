"""Test setup: float64 for the whole suite (float32 cases cast explicitly), set once at start,
and one persistent compilation cache shared by every test process of a run.

The cache is a fresh temporary folder per run (the controller creates it before the xdist
workers start, they inherit its path through ``JAXKIN_TEST_CACHE``, and the controller
removes it at the end), so a program that several test files compile (the painting study's
plan, the LM solver on the UR5e) is compiled by XLA once per run, never taken from an earlier
run. A study called with ``--cache-dir`` or ``--no-cache`` sets its own cache for the rest of
that process.

The suite compiles with XLA's backend (LLVM) optimisation level 0 and XLA's element-wise
(not the MLIR fusion) emitters, ``XLA_FLAGS`` set here before JAX starts and inherited by the
tests' child processes: the tests' programs are many and each runs a few times, and these
options cut a program's compile time by about 45 % (the UR5e placement objective's gradient:
20 -> 11 s) for a slower run. The arithmetic is IEEE either way (no fast-math);
``JAXKIN_TEST_XLA_OPT=default`` leaves XLA's defaults.

``JAXKIN_TEST_COMPILE_LOG=<folder>`` (set by the speed benchmark's suite row) makes every test
process write, at its end, the seconds JAX spent tracing, lowering and compiling with XLA
(JAX's own duration events) into ``<folder>/<pid>.json``: what the suite's time is made of.
"""

import os
import shutil
import tempfile
from pathlib import Path

from helpers import XLA_TEST_OPTIONS

os.environ.setdefault("JAX_PLATFORMS", "cpu")
if os.environ.get("JAXKIN_TEST_XLA_OPT") != "default":  # each option unless XLA_FLAGS sets it
    _flags = os.environ.get("XLA_FLAGS", "")
    _extra = [
        f"--{k}={str(v).lower()}" for k, v in XLA_TEST_OPTIONS.items() if f"--{k}" not in _flags
    ]
    os.environ["XLA_FLAGS"] = " ".join([_flags, *_extra]).strip()

import jax  # noqa: E402
import pytest  # noqa: E402

from jaxkin.studies._common import write_json  # noqa: E402

jax.config.update("jax_enable_x64", True)

_CACHE_ENV = "JAXKIN_TEST_CACHE"
_created: list[str] = []


def pytest_configure(config):
    """Runs first in the controller (before it starts the workers) and then in each worker.
    ``JAXKIN_TEST_CACHE=off`` runs without the cache."""
    if os.environ.get(_CACHE_ENV) == "off":
        return
    if not os.environ.get(_CACHE_ENV):
        os.environ[_CACHE_ENV] = tempfile.mkdtemp(prefix="jaxkin-test-cache-")
        _created.append(os.environ[_CACHE_ENV])
    jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE_ENV])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


_COMPILE_ENV = "JAXKIN_TEST_COMPILE_LOG"
#: JAX's duration events (jax._src.dispatch) -> the key written for them
COMPILE_EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace_s",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
    "/jax/core/compile/backend_compile_duration": "xla_compile_s",
}
_compile_seconds = dict.fromkeys(COMPILE_EVENTS.values(), 0.0)


def _on_duration(event: str, duration: float, **_) -> None:
    if event in COMPILE_EVENTS:
        _compile_seconds[COMPILE_EVENTS[event]] += float(duration)


if os.environ.get(_COMPILE_ENV):
    jax.monitoring.register_event_duration_secs_listener(_on_duration)


def pytest_unconfigure(config):
    if os.environ.get(_COMPILE_ENV):
        write_json(Path(os.environ[_COMPILE_ENV]) / f"{os.getpid()}.json", _compile_seconds)
    for path in _created:
        shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    """The run's compilation cache folder, for the studies' ``--cache-dir``."""
    if os.environ.get(_CACHE_ENV) == "off":
        return tmp_path_factory.mktemp("jaxkin-jax-cache")
    return Path(os.environ[_CACHE_ENV])
