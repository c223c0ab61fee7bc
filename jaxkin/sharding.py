"""Running a batched sweep across every local device, in chunks of bounded size.

One mechanism for every sweep in jaxkin (the singularity grids, the placement candidates):
:func:`sharded_map` takes a *batched* function and arrays that share a leading "candidate"
axis, and

1. pads the candidate axis to a multiple of ``n_devices × chunk_size`` (repeating the last
   candidate, so padding never feeds a function zeros or NaN),
2. walks over it one *step* of ``n_devices × chunk_size`` candidates at a time (a Python loop
   over chunks, never over candidates),
3. places each step on a 1-D :class:`jax.sharding.Mesh` over the devices with a
   :class:`jax.sharding.NamedSharding` that splits the candidate axis, so the jitted function
   runs SPMD-partitioned — each device evaluates its ``chunk_size`` candidates,
4. streams each step's result back to host memory (NumPy) while the next step runs, trims
   the padding and either concatenates the results or hands each chunk to a ``consumer``.

Device memory is bounded by one step (two in flight); host memory by the outputs, or by one
chunk when a ``consumer`` writes them away — so a grid larger than memory is a long
candidate axis of *indices* (``np.arange(n)``) whose function builds its own cells from the
index and reduces them (counts, minima, histograms) before returning.

Multi-device host
-----------------
Every device of ``jax.local_devices()`` is used by default. On a CPU-only machine XLA can
present the cores as several devices (set before ``jax`` is first imported)::

    XLA_FLAGS=--xla_force_host_platform_device_count=4 python my_sweep.py

On a GPU/TPU host nothing needs setting: all local accelerators are used.

Several hosts (``jax.distributed``)
-----------------------------------
Start the same program, with the same inputs, on every host and call
``jax.distributed.initialize(coordinator_address, num_processes, process_id)`` once, before
any other JAX call (the library never does; a study does it from its command-line options,
see :mod:`jaxkin.studies._distributed`). From then on every :func:`sharded_map` splits the
candidate axis over the processes: process ``k`` sweeps the contiguous rows
:func:`process_slice` ``(N)`` on its own ``jax.local_devices()``, in chunks, and the shares
are all-gathered at the end
(:func:`jax.experimental.multihost_utils.process_allgather`), so every process returns the
same ``(N, ...)`` result as a single process would::

    jax.distributed.initialize("10.0.0.1:1234", num_processes=2, process_id=k)
    out = sharded_map(fn, candidates)                  # rows k·N/2 … (k+1)·N/2 here, then all

Sweeps are embarrassingly parallel: the one collective is that final gather (on CPU hosts it
runs over gloo, JAX's default CPU collectives). Each step still runs on a mesh of *local*
devices only — a cross-host mesh would make every step a collective. With a single process
(``jax.process_count() == 1``, no ``initialize``) the share is everything and nothing is
gathered: the same code, the same numbers. The gather holds the whole result on every process
(in host memory, and during the gather on its devices); a result too large for that goes
to a ``consumer`` instead, which each process calls on its own share's chunks only.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "candidates"

# jax.jit caches compilations per function object; keep the vmapped wrappers of recent
# per-candidate functions so that repeated sweeps of one function compile once
_vmapped = functools.lru_cache(maxsize=32)(jax.vmap)


def device_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A 1-D mesh named ``"candidates"`` over ``devices`` (default ``jax.local_devices()``)."""
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must be a non-empty sequence of jax devices, got none")
    return Mesh(np.asarray(devices, dtype=object), (AXIS,))


def shard_rows(x, mesh: Mesh) -> jax.Array:
    """Place ``x`` (leading size a multiple of the mesh size) split by rows over ``mesh``."""
    n_dev = mesh.devices.size
    if np.ndim(x) == 0 or np.shape(x)[0] % n_dev:
        raise ValueError(
            f"x must have a leading axis divisible by the {n_dev} devices, got {np.shape(x)}"
        )
    return jax.device_put(x, NamedSharding(mesh, PartitionSpec(AXIS)))


def process_slice(n: int, process_index: int | None = None, process_count: int | None = None):
    """This process's contiguous share ``slice(start, stop)`` of ``n`` candidates.

    With ``jax.distributed`` each process sweeps ``candidates[process_slice(n)]``; the shares
    are as equal as possible (sizes differ by at most one) and cover ``range(n)`` exactly.
    """
    if n < 0:
        raise ValueError(f"n must be a non-negative number of candidates, got {n}")
    k = jax.process_index() if process_index is None else int(process_index)
    m = jax.process_count() if process_count is None else int(process_count)
    if not 0 <= k < m:
        raise ValueError(f"process_index must be in [0, {m}), got {k}")
    return slice(k * n // m, (k + 1) * n // m)


def _leading_size(leaves) -> int:
    sizes = {np.shape(x)[0] if np.ndim(x) > 0 else None for x in leaves}
    if None in sizes:
        raise ValueError("every batched argument must have a leading candidate axis, got a scalar")
    if len(sizes) != 1:
        shapes = [tuple(np.shape(x)) for x in leaves]
        raise ValueError(f"batched arguments must share their leading axis, got shapes {shapes}")
    return sizes.pop()


def _pad_rows(x: np.ndarray, start: int, stop: int) -> np.ndarray:
    """Rows ``start:stop`` of ``x``, padded past the end by repeating the last row."""
    n = x.shape[0]
    if stop <= n:
        return x[start:stop]
    idx = np.minimum(np.arange(start, stop), n - 1)
    return x[idx]


def _gather_shares(local, n: int, count: int):
    """The ``(n, ...)`` whole from every process's :func:`process_slice` rows ``local``.

    Collective: every process must call it with the same ``n`` and output structure. Shares
    are padded to the largest one (sizes differ by at most one) for the all-gather.
    """
    from jax.experimental import multihost_utils  # only multi-process runs need it

    shares = [process_slice(n, k, count) for k in range(count)]
    size = max(s.stop - s.start for s in shares)

    def pad(x):
        out = np.zeros((size,) + x.shape[1:], x.dtype)
        out[: x.shape[0]] = x
        return out

    stacked = multihost_utils.process_allgather(jax.tree_util.tree_map(pad, local), tiled=False)

    def join(whole, like):
        whole = np.asarray(whole)  # (count, size, ...)
        rows = [whole[k, : s.stop - s.start] for k, s in enumerate(shares)]
        return np.concatenate(rows, axis=0).astype(like.dtype, copy=False)

    return jax.tree_util.tree_map(join, stacked, local)


def sharded_map(
    fn: Callable[..., Any],
    *batched_args,
    chunk_size: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    consts=(),
    consumer: Callable[[int, Any], None] | None = None,
    vectorized: bool = True,
    progress: Callable[[int, int], None] | None = None,
    across_processes: bool = True,
    compiler_options: dict | None = None,
):
    """Evaluate ``fn`` over the leading axis of ``batched_args`` on all devices, in chunks.

    Args:
        fn: a function of the batched arguments. With ``vectorized=True`` (default) it takes
            leaves of shape ``(B, ...)`` and returns a pytree of arrays of shape ``(B, ...)``
            (jaxkin's functions are batched already); with ``vectorized=False`` it takes one
            candidate and is ``jax.vmap``-ped. It is called as ``fn(*consts, *batch)``.
            Compilations are cached per ``fn`` object and shapes, so pass constants that
            change between sweeps (the robot, a target) as ``consts`` to a module-level ``fn``
            rather than closing over them in a fresh lambda, which recompiles every call.
        *batched_args: pytrees of arrays (NumPy or JAX) sharing the leading size ``N``.
        chunk_size: candidates per device per step (default, and at most: all of them in
            one step). Device memory is about ``2 × n_devices × chunk_size`` candidates'
            worth; each distinct step shape compiles once.
        devices: devices of this process to shard over (default ``jax.local_devices()``).
        consts: a tuple of pytrees (arrays, a ``Robot``) passed unbatched, replicated on
            every device, before the batched arguments.
        consumer: if given, called as ``consumer(start, out)`` with each step's trimmed host
            outputs (``out`` leaves are NumPy arrays of rows ``start:start+len``), in order,
            and nothing is kept: ``sharded_map`` then returns ``None``. Across processes each
            process's consumer receives only its own share's chunks (``start`` counts rows
            of the whole axis).
        vectorized: whether ``fn`` is already batched (see ``fn``).
        progress: if given, called as ``progress(done, total)`` on the host after each step's
            outputs arrive: ``done`` of this process's ``total`` rows (all ``N`` in a single
            process) are finished.
        across_processes: split the candidate axis over every JAX process
            (``jax.process_count()``; 1 unless the program called
            ``jax.distributed.initialize``) and all-gather the shares, so that every process
            returns the whole result (see the module docstring); every process must then make
            the same calls with the same inputs. ``False``: this process sweeps all ``N``
            alone.
        compiler_options: XLA compile options of the step's program (``jax.jit``'s
            ``compiler_options``; default XLA's own).
    Returns:
        The pytree ``fn`` returns, leaves NumPy arrays of shape ``(N, ...)`` — equal to
        ``fn(*batched_args)`` up to floating-point reassociation — or ``None`` with a
        ``consumer``.
    Raises:
        ValueError: on a non-positive ``chunk_size``, arguments without a shared leading axis,
            no arguments, or ``devices`` that belong to another process.
    """
    if not batched_args:
        raise ValueError("sharded_map needs at least one batched argument")
    leaves, treedef = jax.tree_util.tree_flatten(batched_args)
    if not leaves:
        raise ValueError("batched arguments contain no arrays")
    n_all = _leading_size(leaves)
    count = jax.process_count() if across_processes else 1
    share = process_slice(n_all, process_count=count) if count > 1 else slice(0, n_all)
    if devices is not None:
        here = jax.process_index()
        foreign = [d for d in devices if d.process_index != here]
        if foreign:
            raise ValueError(
                f"devices must belong to this process ({here}), got {foreign} of other processes"
            )
    mesh = device_mesh(devices)
    n = share.stop - share.start
    n_dev = mesh.devices.size
    full = max(1, math.ceil(n / n_dev))  # one step holds everything
    chunk_size = full if chunk_size is None else int(chunk_size)
    if chunk_size <= 0:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size}")
    chunk_size = min(chunk_size, full)  # never pad a small sweep up to a large chunk
    step = n_dev * chunk_size
    host = [x if isinstance(x, np.ndarray) else np.asarray(x) for x in leaves]
    if count > 1:
        host = [x[share] for x in host]

    if not isinstance(consts, tuple):
        raise ValueError(f"consts must be a tuple of pytrees, got {type(consts).__name__}")
    n_consts = len(consts)
    batched_fn = (
        fn if vectorized else _vmapped(fn, in_axes=(None,) * n_consts + (0,) * len(batched_args))
    )
    # compiled once per function, options and chunk shape
    jitted = jax.jit(batched_fn, compiler_options=compiler_options or None)
    replicated = jax.device_put(consts, NamedSharding(mesh, PartitionSpec()))

    def call(flat):
        return jitted(*replicated, *jax.tree_util.tree_unflatten(treedef, flat))

    collected = []

    def finish(start, out):
        stop = min(start + step, n)
        rows = jax.tree_util.tree_map(lambda y: np.asarray(y)[: stop - start], out)
        if consumer is not None:
            consumer(share.start + start, rows)
        else:
            collected.append(rows)
        if progress is not None:
            progress(stop, n)

    pending = None
    for start in range(0, n, step):
        chunk = [shard_rows(_pad_rows(x, start, start + step), mesh) for x in host]
        out = call(chunk)  # dispatched asynchronously
        if pending is not None:
            finish(*pending)  # fetch the previous step while this one runs
        pending = (start, out)
    if pending is not None:
        finish(*pending)
    if consumer is not None:
        return None
    if collected:
        local = jax.tree_util.tree_map(lambda *ys: np.concatenate(ys, axis=0), *collected)
    else:  # an empty share: shapes of the output from an empty batch
        empty = [np.zeros((0,) + x.shape[1:], x.dtype) for x in host]
        shapes = jax.eval_shape(
            lambda flat: batched_fn(*consts, *jax.tree_util.tree_unflatten(treedef, flat)), empty
        )
        local = jax.tree_util.tree_map(lambda s: np.zeros(s.shape, s.dtype), shapes)
    return local if count == 1 else _gather_shares(local, n_all, count)
