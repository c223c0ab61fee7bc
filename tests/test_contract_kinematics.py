"""The failure contract of the robot model, kinematics, dynamics and singularity functions.

Each test covers a class of bad (or merely unusual) input over the whole class, in float32 and
float64, eagerly and under ``jit``, with batch sizes 0 and 1 among the shapes:

* large joint angles up to the exact range of the sin/cos (2²⁰ rad in float64, 2¹³ rad in
  float32) give the pose of that angle (against NumPy's libm in float64 of the same
  floating-point values), for every function that takes sines of joint angles;
* NaN/±inf angles and finite ones beyond that range: a ``ValueError`` eagerly; under ``jit``
  NaN in the outputs that depend on the angle (the rotation block of the pose, every Jacobian
  entry), other configurations intact;
* float16/bfloat16 and integer arrays: a ``ValueError`` naming the argument and the dtype,
  eagerly and under ``jit`` (dtypes are static); Python lists work like arrays;
* non-rigid base poses: the one rule of :func:`jaxkin.lie.check_rigid` — the same poses that
  ``ik`` rejects — eagerly; under ``jit`` the matrix is applied as given;
* batch shapes that do not broadcast: a ``ValueError`` naming both arguments and shapes;
* UR-family parameters the closed forms cannot handle (a2, a3 or d6 zero): a ``ValueError``
  naming the field and value, while every other sign and size round-trips through ``ik``.
"""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import dh_matrix, random_pose
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import jaxkin as jk
from jaxkin import dynamics, lie
from jaxkin import inverse as ik
from jaxkin import singularity as sg
from jaxkin._fastmath import FAST_RANGE

DTYPES = [np.float64, np.float32]
N = 8  # configurations per property example: one compiled shape per dtype


def _tool():
    T = np.eye(4)
    T[:3, :3] = np.asarray(lie.rot_y(jnp.deg2rad(20.0)))
    T[:3, 3] = (0.03, 0.0, 0.12)
    return T


ROBOT = jk.ur5e(T_flange_tool=_tool())
ROBOTS = {np.float64: ROBOT, np.float32: ROBOT.astype(jnp.float32)}


def _everything(robot, q, T_world_base):
    """Every kinematic output of one call, for one compilation per dtype."""
    T, J = jk.fk_and_jacobian(robot, q, T_world_base)
    return dict(
        fk=jk.fk(robot, q, T_world_base),
        frames=jk.fk_frames(robot, q, T_world_base),
        fk_and_J=T,
        J_of_fk_and_J=J,
        jacobian=jk.jacobian(robot, q, T_world_base),
        det=jk.jacobian_det(robot, q),
        yoshikawa=jk.manipulability(robot, q),
        sigma_min=jk.manipulability(robot, q, T_world_base, measure="min_singular"),
    )


_everything_jit = jax.jit(_everything)
_classify_jit = jax.jit(lambda robot, q: sg.classify(robot, q, sigma_min=False))


_jacobian64 = jax.jit(jk.jacobian)


def _reference(robot, q, T_world_base):
    """The same quantities from NumPy: libm sin/cos in float64 of the same angles."""
    theta = np.asarray(q + np.asarray(robot.theta_offset), np.float64)  # formed in q's dtype
    d, a, alpha = (np.asarray(x, np.float64) for x in (robot.d, robot.a, robot.alpha))
    T_tool = np.asarray(robot.T_flange_tool, np.float64)
    poses, frames = [], []
    for th in theta:
        T = np.asarray(T_world_base, np.float64)
        F = [T]
        for i in range(6):
            T = T @ dh_matrix(th[i], d[i], a[i], alpha[i])  # np.sin/np.cos of θ itself
            F.append(T)
        poses.append(T @ T_tool)
        frames.append(np.stack(F))
    # J depends on θ only through sin θ, cos θ: evaluate it at the angle libm reduces it to
    reduced = np.arctan2(np.sin(theta), np.cos(theta)) - np.asarray(ROBOT.theta_offset)
    J = np.asarray(_jacobian64(ROBOT, reduced, np.asarray(T_world_base, np.float64)))
    return dict(
        fk=np.stack(poses),
        frames=np.stack(frames),
        fk_and_J=np.stack(poses),
        J_of_fk_and_J=J,
        jacobian=J,
        det=np.linalg.det(J),
        yoshikawa=np.abs(np.linalg.det(J)),
        sigma_min=np.linalg.svd(J, compute_uv=False)[..., -1],
    )


def _assert_raises(call, name: str, match: str) -> None:
    """``call()`` raises a ValueError whose message matches ``match`` (naming ``name`` if not)."""
    try:
        call()
    except ValueError as err:
        assert re.search(match, str(err)), f"{name}: unexpected message {err}"
        return
    raise AssertionError(f"{name} accepted the input (expected a ValueError matching {match!r})")


def _calls(robot, q, T=None):
    """Every public function taking q (and T_world_base where it has one), as thunks."""
    return {
        "fk": lambda: jk.fk(robot, q, T),
        "fk_frames": lambda: jk.fk_frames(robot, q, T),
        "fk_points": lambda: jk.fk_points(robot, q, T),
        "jacobian": lambda: jk.jacobian(robot, q, T),
        "fk_and_jacobian": lambda: jk.fk_and_jacobian(robot, q, T),
        "jacobian_autodiff": lambda: jk.jacobian_autodiff(robot, q, T),
        "manipulability": lambda: jk.manipulability(robot, q, T),
        "min_singular": lambda: jk.manipulability(robot, q, T, measure="min_singular"),
        "singular_values": lambda: jk.singular_values(robot, q, T),
        "gravity_torques": lambda: dynamics.gravity_torques(robot, q, T),
        "inverse_dynamics": lambda: dynamics.inverse_dynamics(robot, q, q, q, T),
        "forward_dynamics": lambda: dynamics.forward_dynamics(robot, q, q, q, T),
    }


def _calls_q_only(robot, q):
    return {
        "jacobian_det": lambda: jk.jacobian_det(robot, q),
        "mass_matrix": lambda: dynamics.mass_matrix(robot, q),
        "classify": lambda: sg.classify(robot, q),
        "singularity_factors": lambda: sg.singularity_factors(robot, q),
        "family_distances": lambda: sg.family_distances(robot, q),
    }


def _angles(dtype):
    """Angles of every magnitude inside the exact range: sign · (1..10) · 10^e, at most half the
    range (the DH offsets are added to them)."""
    lim = float(FAST_RANGE[np.dtype(dtype)]) / 2
    return st.builds(
        lambda m, e, neg: dtype((-1.0 if neg else 1.0) * min((1.0 + 9.0 * m) * 10.0**e, lim)),
        st.floats(0.0, 1.0),
        st.integers(-3, int(np.log10(lim))),
        st.booleans(),
    )


# ---------------------------------------------------------------------------------------
# large angles: exact up to the range, rejected beyond it
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
@settings(max_examples=10, deadline=None)
@given(data=st.data())
def test_large_angles_give_the_pose_of_that_angle(dtype, data):
    q = data.draw(hnp.arrays(dtype, (N, 6), elements=_angles(dtype)))
    robot = ROBOTS[dtype]
    Tb = random_pose(np.random.default_rng(0)).astype(dtype)
    got = _everything_jit(robot, jnp.asarray(q), jnp.asarray(Tb))
    ref = _reference(robot, q, Tb)
    tol = 1e-12 if dtype == np.float64 else 5e-6
    for key, value in got.items():
        assert value.dtype == dtype, key
        err = float(np.max(np.abs(np.asarray(value, np.float64) - ref[key])))
        assert err <= tol, f"{key}: error {err:.3g} at q = {q.tolist()}"


@pytest.mark.parametrize("dtype", DTYPES)
def test_large_angles_eagerly_batch_sizes_0_and_1_and_gradients(dtype):
    robot = ROBOTS[dtype]
    lim = float(FAST_RANGE[np.dtype(dtype)])
    big = np.array([[0.9 * lim, -0.7 * lim, 0.5 * lim, 1e3, -0.99 * lim, 0.3 * lim]], dtype)
    Tb = np.eye(4, dtype=dtype)
    tol = 1e-12 if dtype == np.float64 else 5e-6
    ref = _reference(robot, big, Tb)
    np.testing.assert_allclose(jk.fk(robot, big), ref["fk"], atol=tol)
    np.testing.assert_allclose(jk.fk(robot, big[0]), ref["fk"][0], atol=tol)
    np.testing.assert_allclose(jk.jacobian(robot, big), ref["jacobian"], atol=tol)
    assert jk.fk(robot, big[:0]).shape == (0, 4, 4)
    assert jax.jit(jk.jacobian)(robot, big[:0]).shape == (0, 6, 6)
    # derivatives at a large angle equal those at the same angle reduced by libm
    reduced = np.arctan2(np.sin(big[0].astype(np.float64)), np.cos(big[0].astype(np.float64)))
    for jac in (jax.jacfwd, jax.jacrev):
        d = jax.jit(jac(lambda x: jk.fk(robot, x)))
        d_big, d_red = d(jnp.asarray(big[0])), d(jnp.asarray(reduced, dtype))
        np.testing.assert_allclose(d_big, d_red, atol=50 * tol)
    # singularity factors take sines of the same angles
    w, e, s = sg.singularity_factors(robot, big)
    theta = big.astype(np.float64)
    np.testing.assert_allclose(w, np.sin(theta[:, 4]), atol=tol)
    np.testing.assert_allclose(e, np.sin(theta[:, 2]), atol=tol)
    assert np.all(np.isfinite(np.asarray(s)))


def _beyond(dtype) -> list:
    """Finite angles beyond the exact range of ``dtype``: just past it, far past it."""
    lim = FAST_RANGE[np.dtype(dtype)]
    return [float(np.nextafter(dtype(lim), dtype(np.inf))), -3.0 * lim, 1e30]


@pytest.mark.parametrize("dtype", DTYPES)
def test_angles_beyond_the_range_are_rejected_eagerly(dtype):
    """Every public function that takes sines of joint angles names the range and the fix."""
    for bad in _beyond(dtype):
        q = np.zeros((1, 6), dtype)
        q[0, 2] = bad
        for name, call in {**_calls(ROBOTS[dtype], q), **_calls_q_only(ROBOTS[dtype], q)}.items():
            _assert_raises(call, name, r"joint angles must satisfy \|angle\| <= 2\*\*(20|13) rad")
    # the limit itself is inside the range: no error, the pose of that angle
    q = np.zeros((1, 6), dtype)
    q[0, 5] = FAST_RANGE[np.dtype(dtype)]
    ref = _reference(ROBOTS[dtype], q, np.eye(4, dtype=dtype))["fk"]
    np.testing.assert_allclose(jk.fk(ROBOTS[dtype], q), ref, atol=5e-6)


# ---------------------------------------------------------------------------------------
# NaN and infinite angles
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_angles_are_rejected_eagerly(dtype, bad):
    q = np.zeros((1, 6), dtype)
    q[0, 3] = bad
    for name, call in {**_calls(ROBOTS[dtype], q), **_calls_q_only(ROBOTS[dtype], q)}.items():
        _assert_raises(call, name, "q must be finite")


@pytest.mark.parametrize("dtype", DTYPES)
@settings(max_examples=12, deadline=None)
@given(
    row=st.integers(0, N - 1),
    joint=st.integers(0, 5),
    bad=st.sampled_from([np.nan, np.inf, -np.inf, "beyond", "far"]),
)
def test_non_finite_angles_under_jit_give_nan_in_that_configuration(dtype, row, joint, bad):
    """Under jit nothing can raise: a NaN, infinite or finite angle beyond the exact range gives
    NaN in the rotation block of that configuration's pose and in its Jacobian, and every other
    configuration is computed as usual (one code path: bit for bit up to a few eps)."""
    if isinstance(bad, str):
        bad = _beyond(dtype)[0 if bad == "beyond" else 2]
    robot = ROBOTS[dtype]
    q = np.random.default_rng(row).uniform(-3, 3, (N, 6)).astype(dtype)
    Tb = jnp.eye(4, dtype=dtype)
    clean = _everything_jit(robot, jnp.asarray(q), Tb)
    q_ok = q.copy()
    q[row, joint] = bad
    got = _everything_jit(robot, jnp.asarray(q), Tb)
    others = np.arange(N) != row
    eps = float(np.finfo(dtype).eps)
    for key in ("fk", "frames", "jacobian", "fk_and_J", "J_of_fk_and_J", "sigma_min"):
        a, b = np.asarray(got[key])[others], np.asarray(clean[key])[others]
        np.testing.assert_allclose(a, b, rtol=0, atol=8 * eps, err_msg=key)
    assert np.any(np.isnan(np.asarray(got["fk"])[row, :3, :3]))
    assert np.any(np.isnan(np.asarray(got["jacobian"])[row]))
    assert np.isnan(float(got["sigma_min"][row]))
    assert np.any(np.isnan(np.asarray(got["frames"])[row, joint + 1]))
    # |det J| depends on θ2..θ5 only
    assert np.isnan(float(got["det"][row])) == (1 <= joint <= 4)
    # the singularity classification names no family for it (rather than a plausible one)
    info, clean_info = _classify_jit(robot, jnp.asarray(q)), _classify_jit(robot, jnp.asarray(q_ok))
    nearest = np.asarray(info.nearest)
    assert nearest[row] == (-1 if 1 <= joint <= 4 else np.asarray(clean_info.nearest)[row])
    np.testing.assert_array_equal(nearest[others], np.asarray(clean_info.nearest)[others])


# ---------------------------------------------------------------------------------------
# dtypes and Python lists
# ---------------------------------------------------------------------------------------

_BAD_DTYPES = [jnp.float16, jnp.bfloat16]


@pytest.mark.parametrize("dtype", _BAD_DTYPES + [jnp.int32])
@pytest.mark.parametrize("batch", [(), (0,), (1,)])
def test_unsupported_q_dtypes_are_rejected_eagerly_and_under_jit(dtype, batch):
    q = jnp.zeros(batch + (6,), dtype)
    want = "q must be a floating-point array" if dtype == jnp.int32 else "q must be float32 or"
    for name, call in {**_calls(ROBOT, q), **_calls_q_only(ROBOT, q)}.items():
        _assert_raises(call, name, want)
    # under jit the dtype is static: the same error at trace time
    with pytest.raises(ValueError, match=want):
        jax.jit(jk.fk)(ROBOT, q)
    with pytest.raises(ValueError, match=want):
        jax.jit(dynamics.gravity_torques)(ROBOT, q)


@pytest.mark.parametrize("dtype", _BAD_DTYPES)
def test_unsupported_pose_and_robot_dtypes_are_rejected(dtype):
    q = jnp.zeros(6)
    for name, call in _calls(ROBOT, q, jnp.eye(4, dtype=dtype)).items():
        _assert_raises(call, name, "T_world_base must be float32 or float64")
    with pytest.raises(ValueError, match=f"dtype must be float32 or float64, got {dtype.__name__}"):
        jk.ur5e(dtype=dtype)
    with pytest.raises(ValueError, match="float32 or float64"):
        ROBOT.astype(dtype)
    with pytest.raises(ValueError, match="dtype must be float32 or float64"):
        sg.joint_sweep(ROBOT, (2, 2, 2, 2), (0.1,), dtype=dtype)
    with pytest.raises(ValueError, match="p_world_tool must be float32 or float64"):
        sg.cartesian_sweep(ROBOT, np.zeros((2, 3), dtype), np.eye(3))


def test_python_lists_work_like_arrays_eagerly_and_under_jit():
    q = [0.1, -1.2, 0.8, -0.5, 1.1, 0.3]
    T = random_pose(np.random.default_rng(3))
    names = ("fk_frames", "fk_and_jacobian", "min_singular", "inverse_dynamics")
    eager = {k: c() for k, c in _calls(ROBOT, [q, q], T.tolist()).items() if k in names}
    ref = {k: c() for k, c in _calls(ROBOT, np.asarray([q, q]), T).items() if k in names}
    for k in ref:
        leaves = jax.tree_util.tree_leaves(eager[k]), jax.tree_util.tree_leaves(ref[k])
        for a, b in zip(*leaves, strict=True):
            assert a.dtype == np.float64 and a.shape == b.shape, k
            np.testing.assert_allclose(a, b, atol=1e-12, err_msg=k)
    for lst, Tl in ((q, None), ([0, -1, 1, 0, 1, 0], None), (q, T.tolist())):  # ints too
        arr, Ta = np.asarray(lst, np.float64), None if Tl is None else np.asarray(Tl)
        for f in (jk.fk, jk.jacobian):
            want = f(ROBOT, arr, Ta)
            np.testing.assert_allclose(f(ROBOT, lst, Tl), want, atol=1e-12)
            np.testing.assert_allclose(jax.jit(f)(ROBOT, lst, Tl), want, atol=1e-12)
    assert jk.fk(ROBOT, [[0.0] * 6]).shape == (1, 4, 4)
    w, _, _ = jax.jit(sg.singularity_factors)(ROBOT, q)
    np.testing.assert_allclose(w, np.sin(q[4]), atol=1e-15)
    tau = jax.jit(dynamics.gravity_torques)(ROBOT, q)
    np.testing.assert_allclose(tau, dynamics.gravity_torques(ROBOT, np.asarray(q)), atol=1e-12)


# ---------------------------------------------------------------------------------------
# base poses that are not rigid transforms
# ---------------------------------------------------------------------------------------


def _distort(T, kind, amount):
    T = np.array(T)
    if kind == "scale":
        T[:3, :3] *= amount
    elif kind == "shear":
        T[0, :3] += amount * T[1, :3]
    elif kind == "reflect":
        T[:3, 0] *= -1.0
    elif kind == "row":
        T[3, :3] = amount
    return T


_NON_RIGID = st.tuples(
    st.sampled_from(["scale", "shear", "reflect", "row"]),
    st.one_of(st.floats(0.3, 0.99), st.floats(1.01, 2.0)),
)


@pytest.mark.parametrize("dtype", DTYPES)
@settings(max_examples=10, deadline=None)
@given(distortion=_NON_RIGID, seed=st.integers(0, 2**16))
def test_non_rigid_base_poses_are_rejected_like_ik_does(dtype, distortion, seed):
    kind, amount = distortion
    amount = amount if kind != "row" else amount - 1.0 + 0.01 * np.sign(amount - 1.0)
    T_ok = random_pose(np.random.default_rng(seed), (2,))
    T_bad = T_ok.copy()
    T_bad[1] = _distort(T_ok[1], kind, amount)
    q = np.zeros((2, 6), dtype)
    Tb = T_bad.astype(dtype)
    for name, call in _calls(ROBOT, q, Tb).items():
        _assert_raises(call, name, "T_world_base must hold rigid transforms")
    with pytest.raises(ValueError, match="rigid transform"):
        ik.ik_analytic(ROBOT, jk.fk(ROBOT, q), Tb)  # the same rule for ik's base pose
    with pytest.raises(ValueError, match="rigid transform"):
        ik.ik_analytic(ROBOT, Tb)  # and for its targets


@pytest.mark.parametrize("dtype", DTYPES)
def test_rigid_base_poses_pass_everywhere(dtype):
    """Rigid poses, also ones rounded to the dtype or off by far less than the tolerance."""
    T = random_pose(np.random.default_rng(8), (3,))
    T[1] = _distort(T[1], "scale", 1.0 + 0.01 * lie.rigid_atol(dtype))
    Tb = T.astype(dtype)
    q = np.zeros((3, 6), dtype)
    for name, call in _calls(ROBOT, q, Tb).items():
        if name in ("fk", "jacobian", "gravity_torques"):  # the rest share their checks
            out = call()
            assert np.all(np.isfinite(np.asarray(out))), name
    ik.ik_analytic(ROBOT, Tb, Tb)


def test_rigidity_tolerance_is_the_dtype_s():
    T = random_pose(np.random.default_rng(4))
    for dtype, ok, bad in ((np.float64, 1e-8, 1e-5), (np.float32, 1e-5, 1e-3)):
        jk.fk(ROBOT, np.zeros(6, dtype), _distort(T, "scale", 1 + ok).astype(dtype))
        with pytest.raises(ValueError, match="rigid"):
            jk.fk(ROBOT, np.zeros(6, dtype), _distort(T, "scale", 1 + bad).astype(dtype))
        assert lie.rigid_atol(dtype) == (1e-6 if dtype == np.float64 else 1e-4)


def test_non_rigid_base_pose_under_jit_is_applied_as_given():
    """Under jit the pose is traced and cannot be checked: fk is then T_world_base · T_base_tool
    for whatever matrix was passed (documented; validate before jitting)."""
    T = _distort(random_pose(np.random.default_rng(5)), "scale", 0.5)
    q = np.random.default_rng(6).uniform(-3, 3, 6)
    got = jax.jit(jk.fk)(ROBOT, q, T)
    np.testing.assert_allclose(got, T @ np.asarray(jk.fk(ROBOT, q)), atol=1e-14)


# ---------------------------------------------------------------------------------------
# batch shapes that do not broadcast
# ---------------------------------------------------------------------------------------


@settings(max_examples=10, deadline=None)
@given(a=st.integers(2, 5), b=st.integers(2, 5), lead=st.integers(0, 2))
def test_batch_shape_mismatch_names_both_arguments(a, b, lead):
    if a == b:
        b = a + 1
    q = np.zeros((1,) * lead + (a, 6))
    T = np.broadcast_to(np.eye(4), (b, 4, 4))
    shape = re.escape(str(q.shape))
    for name, call in _calls(ROBOT, q, T).items():
        names = "q and T_world_base" if "dynamics" not in name else "q, qd, qdd, gravity and T_w"
        if name == "gravity_torques":
            names = "q, qd, qdd, gravity and T_w"
        _assert_raises(call, name, rf"{names}.* must have broadcastable batch shapes.*q {shape}")
    with pytest.raises(ValueError, match="q and T_world_base must have broadcastable"):
        jax.jit(jk.fk)(ROBOT, q, T)
    with pytest.raises(ValueError, match=r"tau and the batch of q.*\(9, 6\)"):
        dynamics.forward_dynamics(ROBOT, np.zeros((a, 6)), np.zeros(6), np.zeros((9, 6)))


# ---------------------------------------------------------------------------------------
# UR-family parameters
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "index", "label"), [("a", 1, "a2"), ("a", 2, "a3"), ("d", 5, "d6")]
)
@pytest.mark.parametrize("value", [0.0, 1e-9, -3e-7])
def test_ur_family_rejects_lengths_the_closed_form_divides_by(field, index, label, value):
    x = np.array(getattr(ROBOT, field))
    x[index] = value
    with pytest.raises(
        ValueError, match=rf"{label} = Robot\.{field}\[{index}\] nonzero.*got {value!r}"
    ):
        ROBOT.replace(**{field: x})
    generic = ROBOT.replace(**{field: x}, family="generic")  # the generic chain is fine
    assert np.all(np.isfinite(np.asarray(jk.fk(generic, np.zeros(6)))))


@settings(max_examples=10, deadline=None)
@given(
    signs=st.lists(st.sampled_from([-1.0, 1.0]), min_size=6, max_size=6),
    scales=st.lists(st.floats(0.3, 2.0), min_size=6, max_size=6),
    zero_d=st.sets(st.sampled_from([0, 3, 4])),
)
def test_ur_family_accepts_every_supported_geometry_and_ik_round_trips(signs, scales, zero_d):
    """Any signs and sizes of d1, a2, a3, d4, d5, d6 (d1, d4, d5 may be zero) build a UR-family
    robot whose closed form reproduces poses of random configurations."""
    d = np.asarray(ROBOT.d) * [s * k for s, k in zip(signs, scales, strict=True)]
    a = np.asarray(ROBOT.a) * [s * k for s, k in zip(signs[::-1], scales[::-1], strict=True)]
    d[list(zero_d)] = 0.0
    robot = ROBOT.replace(d=d, a=a)
    q = np.random.default_rng(7).uniform(-np.pi, np.pi, (16, 6))
    T = jk.fk(robot, q)
    sol, valid = ik.ik_analytic(robot, T)
    err = np.abs(np.asarray(jk.fk(robot, sol)) - np.asarray(T)[:, None]).max(axis=(-2, -1))
    found = np.any(np.asarray(valid) & (err < 1e-8), axis=1)
    assert found.mean() >= 0.9, f"closed form found {found.mean():.0%} (d={d}, a={a})"
