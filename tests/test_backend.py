"""The backend-chosen settings: the CPU's values on a CPU, the accelerator's elsewhere, and the
accelerator's choices (hardware sin/cos, no chunks, wide LM lanes) give the same numbers."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import jaxkin as jk
from jaxkin import _backend, _fastmath

ROBOT = jk.ur5e()
RNG = np.random.default_rng(3)
Q = jnp.asarray(RNG.uniform(-np.pi, np.pi, (1_000, 6)))


@pytest.fixture
def on_gpu(monkeypatch):
    """Every choice read as on a GPU. The choices are read when a function is traced, so each
    test traces fresh functions (a trace cached under one platform would be reused)."""
    monkeypatch.setattr(_backend, "platform", lambda: "gpu")


def test_the_cpu_takes_the_cpu_column_and_the_rest_the_accelerator_column(monkeypatch):
    assert _backend.platform() == "cpu"
    for name, values in _backend.TABLE.items():
        assert _backend.choice(name) == values["cpu"]
        assert _backend.choice(name, "gpu") == _backend.choice(name, "tpu") == values["accelerator"]
    for jax_name, ours in (("cuda", "gpu"), ("rocm", "gpu"), ("tpu", "tpu"), ("cpu", "cpu")):
        monkeypatch.setattr(jax, "default_backend", lambda n=jax_name: n)
        assert _backend.platform() == ours
    with pytest.raises(ValueError, match="name must be one of"):
        _backend.choice("chunk")


def test_override_switches_a_choice_inside_and_restores_it():
    def hlo():  # a new jax.jit of the same function each time: JAX may reuse the trace
        return jax.jit(_fastmath.atan2).lower(Q[:, 0], Q[:, 1]).as_text()

    assert "stablehlo.atan2" not in hlo()  # traced before the block, with the polynomial
    with _backend.override(poly_atan2=False):
        assert _backend.choice("poly_atan2") is False
        assert "stablehlo.atan2" in hlo()  # traced afresh inside it, not the cached trace
    assert _backend.choice("poly_atan2") is True
    assert "stablehlo.atan2" not in hlo()  # and afresh after it
    with pytest.raises(ValueError, match="override takes names among"):
        with _backend.override(poly_atan=False):
            pass


def _fk_jaxpr(n: int) -> str:
    """The jaxpr of FK of ``n`` float32 configurations, traced afresh."""
    robot = ROBOT.astype(jnp.float32)
    shape = jax.ShapeDtypeStruct((n, 6), jnp.float32)
    return str(jax.make_jaxpr(lambda q: jk.fk(robot, q))(shape))


def test_large_fk_is_chunked_on_cpu_and_one_kernel_on_gpu(monkeypatch):
    n = 200_000  # well above 4 chunks on the CPU
    on_cpu = _fk_jaxpr(n)
    assert "cond[" not in on_cpu and ("scan[" in on_cpu or "while[" in on_cpu)
    assert " sin " not in on_cpu and " cos " not in on_cpu  # the polynomial
    monkeypatch.setattr(_backend, "platform", lambda: "gpu")
    on_gpu = _fk_jaxpr(n)
    for primitive in ("cond[", "scan[", "while["):
        assert primitive not in on_gpu
    assert " sin " in on_gpu and " cos " in on_gpu


def test_lm_lanes_follow_the_backend(monkeypatch):
    """Two seeds per target: 64 lanes (32 targets at a time) on the CPU, one lane per target and
    seed on a GPU. ``jk.ik`` is jitted inside (a module-level trace cache, keyed on shapes), so
    the two traces use different batch sizes."""

    def lanes_jaxpr(b: int) -> str:
        T = jk.fk(ROBOT, Q[:b])
        q0 = jnp.broadcast_to(Q[500 : 500 + b, None], (b, 2, 6))
        return str(jax.make_jaxpr(lambda T, q0: jk.ik(ROBOT, T, q0).q)(T, q0))

    on_cpu = lanes_jaxpr(300)
    assert "f64[64,6]" in on_cpu and "f64[600,6]" not in on_cpu
    monkeypatch.setattr(_backend, "platform", lambda: "gpu")
    on_gpu = lanes_jaxpr(301)
    assert "f64[602,6]" in on_gpu and "f64[64,6]" not in on_gpu


def test_gpu_choices_give_the_cpu_numbers(on_gpu):
    gpu_T, gpu_J = jax.jit(lambda q: jk.fk_and_jacobian(ROBOT, q))(Q)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_backend, "platform", lambda: "cpu")
        cpu_T, cpu_J = jax.jit(lambda q: jk.fk_and_jacobian(ROBOT, q))(Q)
    np.testing.assert_allclose(gpu_T, cpu_T, rtol=0, atol=1e-14)
    np.testing.assert_allclose(gpu_J, cpu_J, rtol=0, atol=1e-14)


@pytest.mark.parametrize("dtype, tol", [(np.float64, 1e-15), (np.float32, 2e-7)])
def test_gpu_sincos_is_xlas_with_the_analytic_derivatives(on_gpu, dtype, tol):
    lim = _fastmath.FAST_RANGE[np.dtype(dtype)]
    x = RNG.uniform(-lim, lim, 4_000).astype(dtype)
    s, c = _fastmath.sincos(jnp.asarray(x))
    np.testing.assert_allclose(s, np.sin(x.astype(np.float64)), rtol=0, atol=tol)
    np.testing.assert_allclose(c, np.cos(x.astype(np.float64)), rtol=0, atol=tol)
    beyond = jnp.asarray([np.inf, np.nan, 2 * lim, -1e30], dtype)  # the CPU's range as well
    assert np.all(np.isnan(_fastmath.sincos(beyond)[0]))
    if dtype == np.float64:
        check_grads(lambda v: jnp.stack(_fastmath.sincos(v)), (jnp.asarray(x[:8]),), 2)


def test_compile_options_keep_what_xla_knows_and_drop_the_rest(monkeypatch):
    """On the CPU both option sets keep only the dots of XLA's YNNPACK fusions (the painting
    program's also turn its MLIR fusion emitters off) and compile; an option the installed XLA
    does not know is dropped, not passed on to fail the compilation; a choice that is not a dict
    of options is refused."""
    sweep = _backend.compile_options("placement_xla_options")
    paint = _backend.compile_options("paint_xla_options")
    assert sweep == {"xla_cpu_experimental_ynn_fusion_type": "LIBRARY_FUSION_TYPE_INDIVIDUAL_DOT"}
    assert paint == {**sweep, "xla_cpu_use_fusion_emitters": False}
    for options in (sweep, paint):
        x = jnp.arange(12.0).reshape(4, 3)
        f = jax.jit(lambda v: jnp.sum(v * v, axis=-1), compiler_options=options)
        np.testing.assert_array_equal(f(x), np.sum(np.asarray(x) ** 2, axis=-1))
    table = {
        **_backend.TABLE,
        "placement_xla_options": {"cpu": {"xla_no_such_option": True, **sweep}},
    }
    monkeypatch.setattr(_backend, "TABLE", table)
    assert _backend.compile_options("placement_xla_options") == sweep
    with pytest.raises(ValueError, match="dict of XLA options"):
        _backend.compile_options("lm_lanes")
