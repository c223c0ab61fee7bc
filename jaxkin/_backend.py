"""The choices that depend on the hardware a computation runs on, in one table (internal).

Each choice below was measured on XLA's CPU backend; on an accelerator the natural choice is
another one. :func:`choice` returns the value for the platform jaxkin computes on:
``jax.default_backend()`` (``"cpu"``, ``"gpu"`` — also for ``"cuda"``/``"rocm"`` — or
``"tpu"``), read when a function is traced, so one process uses one set throughout (a trace
is cached with the choices it was made with). Arrays placed on another platform than the
default one (``jax.device_put(x, cpu)`` in a GPU process) get the default's choices: the same
numbers, the other platform's speed.

| choice        | cpu              | gpu / tpu | why                                              |
| ------------- | ---------------- | --------- | ------------------------------------------------ |
| `poly_sincos` | True             | False     | CPU: XLA's sin/cos are scalar library calls      |
|               |                  |           | (about 28 ns per sin/cos pair, re-run in every   |
|               |                  |           | fused consumer); the polynomial of               |
|               |                  |           | :mod:`jaxkin._fastmath` vectorises (2.6 ns).     |
|               |                  |           | GPU/TPU: sin/cos are vectorised device           |
|               |                  |           | intrinsics; the polynomial only adds registers.  |
| `poly_atan2`  | True             | False     | the same for ``atan2`` (:func:`jaxkin._fastmath. |
|               |                  |           | atan2`): a library call per element on the CPU,  |
|               |                  |           | a device intrinsic on a GPU/TPU.                 |
| `chunk_bytes` | 2 MiB            | None      | output bytes per chunk of a large FK/Jacobian    |
|               |                  |           | batch (:mod:`jaxkin._soa`). CPU: about the L2    |
|               |                  |           | cache, so each row pass stays in it. GPU/TPU     |
|               |                  |           | (None: no chunks): one kernel over the whole     |
|               |                  |           | batch; a loop of chunks would serialise it.      |
| `lm_lanes`    | 64               | 131072    | (target × seed) lanes of one Levenberg–Marquardt |
|               |                  |           | solve (:mod:`jaxkin.inverse.lm`). CPU: the       |
|               |                  |           | lanes' state stays in the cache. GPU/TPU: each   |
|               |                  |           | iteration is a few kernel launches, so as many   |
|               |                  |           | lanes as targets × seeds (up to 2¹⁷) share them. |
| `sweep_chunk` | 128              | 25000     | placement-sweep candidates per device per step   |
|               |                  |           | (``jaxkin place --chunk``). CPU: one step's      |
|               |                  |           | per-via-point arrays (128 × 301 float64, 300 kB) |
|               |                  |           | stay in the core's 512 kB L2 cache: the 10⁵      |
|               |                  |           | sweep takes 13.5–17 s in steps of 128, 15.6 s in |
|               |                  |           | steps of 64, 22 s of 256, 24 s of 1000 (without  |
|               |                  |           | YNNPACK reductions, see below; with XLA's        |
|               |                  |           | defaults 41 s in steps of 100–150, 61 s of       |
|               |                  |           | 1000). GPU/TPU: fewer, larger steps (a few GB of |
|               |                  |           | intermediates for the UR5e's 301 via-points).    |
| `placement_   | YNNPACK          | none      | XLA compile options of the placement sweep's     |
| xla_options`  | reduction        |           | program                                          |
|               | fusions off      |           | (:func:`jaxkin.painting.optimiser.sweep`). CPU:  |
|               |                  |           | XLA's YNNPACK reduction fusions off              |
|               |                  |           | (``xla_cpu_experimental_ynn_fusion_type``        |
|               |                  |           | ``INDIVIDUAL_DOT`` only). They take the small    |
|               |                  |           | reductions (4 × 4 products, 3-vector dot         |
|               |                  |           | products) out of XLA's fused loops into library  |
|               |                  |           | calls, which cost more than the arithmetic: the  |
|               |                  |           | 10⁵ sweep takes 17 s instead of 52 s (steps of   |
|               |                  |           | 128) and its step compiles in 5 s instead of 9   |
|               |                  |           | s. (The singularity maps keep XLA's defaults,    |
|               |                  |           | about 20 % faster with the YNNPACK fusions.)     |
|               |                  |           | GPU/TPU: the backend's defaults.                 |
| `paint_xla_   | YNNPACK          | none      | the same for the painting study's one program    |
| options`      | reduction        |           | (plan + verify). CPU: also XLA's element-wise    |
|               | fusions and MLIR |           | emitters instead of its MLIR fusion emitters     |
|               | fusion emitters  |           | (``xla_cpu_use_fusion_emitters=False``): that    |
|               | off              |           | program compiles in 14 s instead of 24 s and     |
|               |                  |           | runs in 21 ms, not 25 ms; without the YNNPACK    |
|               |                  |           | reduction fusions in 17.5 ms. (The sweep keeps   |
|               |                  |           | the fusion emitters: 15 s with them, 17 s        |
|               |                  |           | without.) GPU/TPU: the backend's defaults.       |

:func:`compile_options` returns an options choice less any option the installed XLA does not
know (an older jaxlib has neither), so a program never fails to compile over a speed setting.

CPU-only settings outside the table: :data:`XLA_ONE_THREAD` (the CPU client's intra-op pool off)
is applied only by the CPU pinning of ``jaxkin bench`` (:func:`jaxkin.studies.bench.pinned_child`);
``jaxkin bench --gpu`` runs in its own process without it. jaxkin sets no ``jax_platforms``.

Nothing here sets a flag: the table is read, never written (the one memo is which compile
options the installed XLA accepts). :func:`override` changes a choice inside a ``with`` block
(a benchmark's ablation rows) and clears JAX's trace and compile caches on entry and exit, so
what is traced inside it sees the change and nothing traced outside does.
"""

from __future__ import annotations

import contextlib
import functools

import jax
import numpy as np

#: XLA flags that turn the CPU client's intra-op thread pool off (one core for a pinned benchmark)
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"

#: XLA's YNNPACK reduction fusions off: jaxlib 0.10's default list of YNNPACK fusion types
#: is ``INDIVIDUAL_DOT,REDUCE``; this keeps the dots (an empty list, every YNNPACK fusion off,
#: made the placement optimiser's program hang: every XLA thread idle, the result never ready)
_NO_YNN_REDUCE = {"xla_cpu_experimental_ynn_fusion_type": "LIBRARY_FUSION_TYPE_INDIVIDUAL_DOT"}

#: ``{choice: {"cpu": value, "accelerator": value}}`` (see the module docstring)
TABLE = {
    "poly_sincos": {"cpu": True, "accelerator": False},
    "poly_atan2": {"cpu": True, "accelerator": False},
    "chunk_bytes": {"cpu": 2 << 20, "accelerator": None},
    "lm_lanes": {"cpu": 64, "accelerator": 1 << 17},
    "sweep_chunk": {"cpu": 128, "accelerator": 25_000},
    "placement_xla_options": {"cpu": dict(_NO_YNN_REDUCE), "accelerator": {}},
    "paint_xla_options": {
        "cpu": {**_NO_YNN_REDUCE, "xla_cpu_use_fusion_emitters": False},
        "accelerator": {},
    },
}


def platform() -> str:
    """``"cpu"``, ``"gpu"`` or ``"tpu"``: the platform of JAX's default backend."""
    name = jax.default_backend()
    return "gpu" if name in ("cuda", "rocm") else name


def choice(name: str, platform_: str | None = None):
    """The value of the choice ``name`` (a key of :data:`TABLE`) on ``platform_`` (default:
    :func:`platform`); every platform other than ``"cpu"`` takes the accelerator's value."""
    if name not in TABLE:
        raise ValueError(f"name must be one of {sorted(TABLE)}, got {name!r}")
    if name in _OVERRIDES:
        return _OVERRIDES[name]
    where = platform() if platform_ is None else platform_
    value = TABLE[name]["cpu" if where == "cpu" else "accelerator"]
    return dict(value) if isinstance(value, dict) else value  # the table is never written


@functools.cache
def _known(option: str, value) -> bool:
    """Whether the installed XLA accepts the compile option (one trivial compile per option)."""
    try:
        jax.jit(lambda x: x + 1).lower(np.float32(0)).compile(compiler_options={option: value})
    except Exception:  # an unknown option: XlaRuntimeError / JaxRuntimeError by jax version
        return False
    return True


def compile_options(name: str) -> dict:
    """The XLA compile options of the choice ``name`` (``"placement_xla_options"`` or
    ``"paint_xla_options"``) on the default platform, less those the installed XLA does not
    know: pass them as ``compiler_options`` to ``jax.jit`` or ``Lowered.compile``."""
    options = choice(name)
    if not isinstance(options, dict):
        raise ValueError(f"name must name a dict of XLA options, got {name!r}")
    return {k: v for k, v in options.items() if _known(k, v)}


_OVERRIDES: dict = {}


@contextlib.contextmanager
def override(**choices):
    """Within the ``with`` block, :func:`choice` returns these values (keys of :data:`TABLE`)
    on every platform: for ablation rows that trace a function afresh with one choice
    switched. JAX's trace and compile caches (``jax.clear_caches``) are cleared on entry and
    on exit, because JAX reuses a function's trace whichever ``jax.jit`` wraps it: without
    that, a function traced before the block (or inside it) would keep the other choice. A
    program compiled inside the block keeps its choice after it."""
    bad = sorted(set(choices) - set(TABLE))
    if bad:
        raise ValueError(f"override takes names among {sorted(TABLE)}, got {bad}")
    saved = dict(_OVERRIDES)
    _OVERRIDES.update(choices)
    jax.clear_caches()
    try:
        yield
    finally:
        _OVERRIDES.clear()
        _OVERRIDES.update(saved)
        jax.clear_caches()
