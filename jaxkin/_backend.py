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
| `sweep_chunk` | 1000             | 25000     | placement-sweep candidates per device per step   |
|               |                  |           | (``jaxkin place --chunk``). CPU: bounded memory, |
|               |                  |           | cache-sized steps. GPU/TPU: fewer, larger steps  |
|               |                  |           | (a few GB of intermediates for the UR5e's 301    |
|               |                  |           | via-points).                                     |
| `xla_options` | MLIR fusion      | none      | XLA compile options of jaxkin's own one-shot     |
|               | emitters off     |           | programs (the painting study's plan + verify).   |
|               |                  |           | CPU: XLA's element-wise emitters instead of its  |
|               |                  |           | MLIR fusion emitters (``xla_cpu_use_fusion_      |
|               |                  |           | emitters=False``): that program compiles in 14 s |
|               |                  |           | instead of 24 s and runs in 21 ms, not 25 ms.    |
|               |                  |           | GPU/TPU: the backend's defaults.                 |

CPU-only settings outside the table: :data:`XLA_ONE_THREAD` (the CPU client's intra-op pool off)
is applied only by the CPU pinning of ``jaxkin bench`` (:func:`jaxkin.studies.bench.pinned_child`);
``jaxkin bench --gpu`` runs in its own process without it. jaxkin sets no ``jax_platforms``.

Nothing here sets a flag or changes a global: the table is read, never written.
"""

from __future__ import annotations

import jax

#: XLA flags that turn the CPU client's intra-op thread pool off (one core for a pinned benchmark)
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"

#: ``{choice: {"cpu": value, "accelerator": value}}`` (see the module docstring)
TABLE = {
    "poly_sincos": {"cpu": True, "accelerator": False},
    "chunk_bytes": {"cpu": 2 << 20, "accelerator": None},
    "lm_lanes": {"cpu": 64, "accelerator": 1 << 17},
    "sweep_chunk": {"cpu": 1000, "accelerator": 25_000},
    "xla_options": {"cpu": {"xla_cpu_use_fusion_emitters": False}, "accelerator": {}},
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
    where = platform() if platform_ is None else platform_
    value = TABLE[name]["cpu" if where == "cpu" else "accelerator"]
    return dict(value) if isinstance(value, dict) else value  # the table is never written
