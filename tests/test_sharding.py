"""jaxkin.sharding: chunked, device-sharded sweeps equal the direct evaluation."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import run_on_four_cpu_devices

from jaxkin import _backend
from jaxkin.sharding import device_mesh, process_slice, shard_rows, sharded_map

ROOT = Path(__file__).resolve().parents[1]


def _fn(a, b):
    """A batched function with a pytree in and out; nonlinear so reordering would show."""
    return {"s": jnp.sin(a["x"]) * b, "n": jnp.sum(a["y"] ** 2, axis=-1), "i": a["k"] * 2}


def _args(n, rng):
    a = {"x": rng.normal(size=(n, 3)), "y": rng.normal(size=(n, 2, 4)), "k": np.arange(n)}
    return a, rng.normal(size=(n, 1))


@pytest.mark.parametrize("n, chunk", [(1, None), (10, None), (10, 3), (17, 4), (8, 8), (5, 100)])
def test_sharded_map_equals_direct(n, chunk):
    rng = np.random.default_rng(n)
    a, b = _args(n, rng)
    expected = jax.tree_util.tree_map(np.asarray, _fn(a, b))
    got = sharded_map(_fn, a, b, chunk_size=chunk)
    assert jax.tree_util.tree_structure(got) == jax.tree_util.tree_structure(expected)
    for key in expected:
        assert got[key].shape == expected[key].shape, key
        assert got[key].dtype == expected[key].dtype, key
        err = np.max(np.abs(got[key] - expected[key]))
        assert err <= 1e-14, f"{key}: max error {err}"


def test_sharded_map_per_candidate_function_is_vmapped():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(11, 3, 3))
    got = sharded_map(lambda m: jnp.trace(m @ m.T), x, chunk_size=2, vectorized=False)
    np.testing.assert_allclose(got, np.einsum("nij,nij->n", x, x), rtol=1e-13)


def test_consumer_streams_ordered_bounded_chunks():
    x = np.arange(23.0)
    seen, done = [], []
    out = sharded_map(
        lambda v: v * v,
        x,
        chunk_size=5,
        consumer=lambda s, o: seen.append((s, o)),
        progress=lambda k, n: done.append((k, n)),
    )
    assert out is None
    n_dev = len(jax.local_devices())
    starts = [s for s, _ in seen]
    assert starts == list(range(0, 23, 5 * n_dev)), starts
    # progress after each step: rows finished so far, of all 23
    assert done == [(min(s + 5 * n_dev, 23), 23) for s in starts], done
    assert all(len(o) <= 5 * n_dev for _, o in seen)
    assert all(isinstance(o, np.ndarray) for _, o in seen)
    np.testing.assert_array_equal(np.concatenate([o for _, o in seen]), x * x)


def test_padding_never_reaches_the_function_as_garbage():
    # the padded rows repeat the last candidate, so a function that fails on zeros never sees one
    x = np.arange(1.0, 8.0)
    got = sharded_map(lambda v: 1.0 / v, x, chunk_size=3)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, 1.0 / x)


def test_empty_candidate_axis():
    out = sharded_map(lambda v: {"a": v[:, :1] * 2}, np.zeros((0, 4)))
    assert out["a"].shape == (0, 1)


def test_bad_input_is_rejected():
    with pytest.raises(ValueError, match="leading axis"):
        sharded_map(lambda a, b: a + b, np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="chunk_size"):
        sharded_map(lambda a: a, np.zeros(3), chunk_size=0)
    with pytest.raises(ValueError, match="at least one"):
        sharded_map(lambda: 0)
    with pytest.raises(ValueError, match="scalar"):
        sharded_map(lambda a: a, np.float64(1.0))
    with pytest.raises(ValueError, match="divisible"):
        shard_rows(np.zeros(3), device_mesh(jax.local_devices() * 2))


@pytest.mark.parametrize("n, m", [(0, 3), (1, 4), (10, 3), (100, 7), (5, 5)])
def test_process_slice_partitions_exactly(n, m):
    parts = [process_slice(n, k, m) for k in range(m)]
    covered = np.concatenate([np.arange(n)[p] for p in parts])
    np.testing.assert_array_equal(covered, np.arange(n))
    sizes = [p.stop - p.start for p in parts]
    assert max(sizes) - min(sizes) <= 1, sizes
    with pytest.raises(ValueError, match="process_index"):
        process_slice(n, m, m)


_SCRIPT = textwrap.dedent(
    """
    import json
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np
    from jaxkin.sharding import device_mesh, shard_rows, sharded_map

    devs = jax.local_devices()
    mesh = device_mesh()
    placed = shard_rows(np.zeros((8, 3)), mesh)

    def fn(x):
        return jnp.cumsum(jnp.sin(x) ** 2, axis=-1), jnp.linalg.norm(x, axis=-1)

    x = np.random.default_rng(0).normal(size=(37, 5))
    direct = jax.tree_util.tree_map(np.asarray, fn(x))
    runs = {}
    for chunk in (None, 1, 3, 16):
        four = sharded_map(fn, x, chunk_size=chunk)
        one = sharded_map(fn, x, chunk_size=chunk, devices=devs[:1])
        runs[str(chunk)] = {
            "shapes_match": all(a.shape == c.shape for a, c in zip(four, direct)),
            "four_vs_direct": max(float(np.max(np.abs(a - c))) for a, c in zip(four, direct)),
            "four_vs_one": max(float(np.max(np.abs(a - b))) for a, b in zip(four, one)),
        }
    print(json.dumps({
        "devices": len(devs),
        "placed_devices": len(placed.sharding.device_set),
        "shard_shapes": sorted({s.data.shape for s in placed.addressable_shards}),
        "runs": runs,
    }))
    """
)


def test_sharded_over_four_host_devices_equals_unsharded():
    out = json.loads(run_on_four_cpu_devices(_SCRIPT).strip().splitlines()[-1])
    assert out["devices"] == 4 and out["placed_devices"] == 4, out
    assert out["shard_shapes"] == [[2, 3]], out["shard_shapes"]
    assert sorted(out["runs"]) == sorted(["None", "1", "3", "16"])
    for chunk, run in out["runs"].items():
        assert run["shapes_match"], chunk
        assert run["four_vs_direct"] <= 1e-14, (chunk, run)
        assert run["four_vs_one"] <= 1e-14, (chunk, run)


_TRACES = []


def _affine(A, b, x):
    _TRACES.append(x.shape)  # runs once per trace, not per call
    return x @ A.T + b


def test_consts_are_passed_unbatched_and_do_not_recompile():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(13, 3))
    A, b = rng.normal(size=(3, 3)), rng.normal(size=3)
    got = sharded_map(_affine, x, consts=(A, b), chunk_size=4)
    np.testing.assert_allclose(got, x @ A.T + b, rtol=1e-13)
    got2 = sharded_map(_affine, x, consts=(2 * A, b), chunk_size=4)  # same shapes: cached
    np.testing.assert_allclose(got2, x @ (2 * A).T + b, rtol=1e-13)
    assert len(_TRACES) == 1, _TRACES  # 4 steps × 2 sweeps, one compilation
    per = sharded_map(lambda A, v: A @ v, x, consts=(A,), vectorized=False)
    np.testing.assert_allclose(per, x @ A.T, rtol=1e-13)
    with pytest.raises(ValueError, match="consts"):
        sharded_map(_affine, x, consts=[A, b])


def test_compile_options_reach_the_compiler():
    """The step's program is compiled with ``compiler_options`` (an option XLA rejects fails the
    sweep), by default with XLA's own; the placement sweep's options give the same numbers."""
    x = np.linspace(-1.0, 1.0, 12).reshape(6, 2)
    with pytest.raises(Exception, match="xla_cpu_experimental_ynn_fusion_type|compile option"):
        sharded_map(
            lambda v: v * v,
            x,
            compiler_options={"xla_cpu_experimental_ynn_fusion_type": "NO_SUCH_TYPE"},
        )
    default = sharded_map(lambda v: jnp.sum(v * v, axis=-1), x, chunk_size=4)
    options = _backend.compile_options("placement_xla_options")
    tuned = sharded_map(
        lambda v: jnp.sum(v * v, axis=-1), x, chunk_size=4, compiler_options=options
    )
    np.testing.assert_allclose(default, np.sum(x * x, axis=-1), rtol=1e-15)
    np.testing.assert_allclose(tuned, default, rtol=1e-15)
