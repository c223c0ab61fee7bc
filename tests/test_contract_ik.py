"""The failure contract of jaxkin.inverse, class by class: what ``ik``, ``ik_analytic``,
``ik_analytic_branch``, ``ik_path`` and ``IKConfig`` do with bad values eagerly, under ``jit``
and under ``jvp``/``grad``.

Every jitted helper here has one fixed input shape per dtype, so each compiles once; hypothesis
draws seeds and magnitudes, never shapes.
"""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxkin as jk
from jaxkin import inverse as jik
from jaxkin import lie

A2, A3, D5 = -0.425, -0.3922, 0.0997  # UR5e
TIGHT = jik.IKConfig(pos_tol=3e-13, rot_tol=3e-13, step_tol=3e-13)
K = 4  # targets per derivative example (also: the four singular poses below)
N_PARAMS = 16


def robot_for(dtype):
    return jk.ur5e(dtype=dtype)


def shoulder_factor(q):
    """UR shoulder singularity factor a2 cos θ2 + a3 cos θ23 + d5 sin θ234 [m] (NumPy)."""
    t2, t3, t4 = q[..., 1], q[..., 2], q[..., 3]
    return A2 * np.cos(t2) + A3 * np.cos(t2 + t3) + D5 * np.sin(t2 + t3 + t4)


def ordinary_q(rng, n, margin=0.25):
    """Configurations at least ``margin`` rad from the wrist and elbow singularities and 5 cm
    from the shoulder one (rejection sampling), in [−2.5, 2.5]."""
    out = np.empty((0, 6))
    while len(out) < n:
        q = rng.uniform(-2.5, 2.5, (4 * n, 6))
        ok = (
            (np.abs(np.sin(q[:, 4])) > math.sin(margin))
            & (np.abs(np.sin(q[:, 2])) > math.sin(margin))
            & (np.abs(shoulder_factor(q)) > 0.05)
        )
        out = np.concatenate([out, q[ok]])
    return out[:n]


def singular_q():
    """UR5e configurations on each singular family: wrist (θ5 = 0), elbow (θ3 = 0), shoulder
    (wrist point in the plane of the joint-1 and joint-2 axes), and the zero configuration
    (elbow and wrist at once)."""
    t2, t3 = -math.pi / 2, 0.2
    t234 = math.asin(-(A2 * math.cos(t2) + A3 * math.cos(t2 + t3)) / D5)
    Q = np.array(
        [
            [0.3, -1.2, 1.4, -0.9, 0.0, 0.4],
            [0.3, -1.2, 0.0, -0.9, 1.1, 0.4],
            [0.3, t2, t3, t234 - t2 - t3, 1.1, 0.4],
            [0.0] * 6,
        ]
    )
    assert abs(shoulder_factor(Q[2])) < 1e-15
    return Q


# ---------------------------------------------------------------------------------------
# derivatives: forward and reverse mode against finite differences, and at singularities
# ---------------------------------------------------------------------------------------


def _solve(kind, robot0, p, T0, q0, q_ref, w):
    """The solution (K·6,) as a function of 16 parameters: a target twist (6, all targets), a
    base twist (6), d1, a2, d6 and the tool's z-offset; ``ik_path`` in its default axis mode.
    Also returns (converged, singular, sigma_min)."""
    dtype = T0.dtype
    T_target = lie.make_pose(lie.so3_exp(p[3:6]) @ T0[:, :3, :3], T0[:, :3, 3] + p[:3])
    T_wb = lie.make_pose(lie.so3_exp(p[9:12]), p[6:9])
    robot = robot0.replace(
        d=robot0.d.at[0].add(p[12]).at[5].add(p[14]),
        a=robot0.a.at[1].add(p[13]),
        T_flange_tool=jnp.eye(4, dtype=dtype).at[2, 3].set(p[15]),
    )
    if kind == "path":
        # q_start fixes the branch and the 2π shift (discrete choices) for finite differences
        res = jik.ik_path(
            robot,
            T_target,
            T_world_base=T_wb,
            config=TIGHT,
            q_start=q0[0],
            q_ref=q_ref,
            spin_weight=w,
        )
    else:
        res = jik.ik(
            robot,
            T_target,
            q0,
            T_world_base=T_wb,
            config=TIGHT,
            mode=kind,
            q_ref=q_ref if kind == "axis" else None,
            spin_weight=w,
        )
    return res.q.reshape(-1), (res.converged, res.singular, res.sigma_min)


@functools.cache
def jacobians_fn(kind, dtype):
    """jit: (q, (converged, singular, sigma_min), J_fwd, J_rev) at parameters p; one compile
    per kind and dtype."""
    robot0 = robot_for(dtype)

    @jax.jit
    def run(p, T0, q0, q_ref, w):
        def f(p):
            return _solve(kind, robot0, p, T0, q0, q_ref, w)

        q, flags = f(p)
        J_fwd = jax.jacfwd(lambda p: f(p)[0])(p)
        J_rev = jax.jacrev(lambda p: f(p)[0])(p)
        return q, flags, J_fwd, J_rev

    return run


@functools.cache
def central_differences_fn(kind):
    """jit, float64: the fourth-order central-difference Jacobian (K·6, 16), all 64 solves in
    one vmap."""
    robot0 = robot_for(jnp.float64)

    @jax.jit
    def run(p, T0, q0, q_ref, w, h):
        E = h * jnp.eye(N_PARAMS)
        P = jnp.concatenate([p + 2 * E, p + E, p - E, p - 2 * E])
        q = jax.vmap(lambda pi: _solve(kind, robot0, pi, T0, q0, q_ref, w)[0])(P)
        q2, q1, m1, m2 = jnp.split(q, 4)
        return ((8 * (q1 - m1) - (q2 - m2)) / (12 * h)).T

    return run


def derivative_case(seed, kind, w):
    """K targets (a short smooth path for ``ik_path``), seeds off by up to 0.05 rad, q_ref."""
    rng = np.random.default_rng(seed)
    if kind == "path":
        q_true = ordinary_q(rng, 1, margin=0.4) + np.linspace(0, 0.1, K)[:, None] * rng.normal(
            size=6
        )
    else:
        q_true = ordinary_q(rng, K)
    T0 = np.asarray(jk.fk(robot_for(jnp.float64), q_true))
    q0 = q_true + rng.uniform(-0.05, 0.05, q_true.shape)
    q_ref = q_true + rng.normal(scale=0.1, size=q_true.shape)
    p = rng.normal(scale=1e-3, size=N_PARAMS)
    return p, T0, q0, q_ref, w


def cast(args, dtype):
    """Every argument as a (strongly typed) array of ``dtype``: one compile per helper."""
    return [jnp.asarray(a, dtype) for a in args]


spin_weights = st.one_of(st.just(0.0), st.floats(0.01, 2.0))


@pytest.mark.parametrize("kind", ["pose", "axis", "path"])
@settings(max_examples=3, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), w=spin_weights)
def test_derivatives_match_central_differences(kind, seed, w):
    """Ordinary configurations, float64, spin_weight 0 and > 0: forward mode (jacfwd) and
    reverse mode (jacrev) of the solution with respect to target, base pose and DH/tool
    parameters both equal central differences (which solve the IK again)."""
    args = derivative_case(seed, kind, w)
    q, (conv, sing, _), J_fwd, J_rev = jacobians_fn(kind, jnp.float64)(*cast(args, jnp.float64))
    assert bool(jnp.all(conv)) and not bool(jnp.any(sing)), (conv, sing)
    # h = 1e-5: the 4th-order stencil's truncation error is ∝ h⁴ with a large constant on some
    # paths (measured 6e-5 relative at h = 1e-4, 6e-9 at 1e-5), its rounding error ~1e-10
    J_fd = np.asarray(central_differences_fn(kind)(*cast(args, jnp.float64), 1e-5))
    scale = np.abs(J_fd).max()
    assert scale > 0.1  # not trivially zero
    for name, J in (("forward", J_fwd), ("reverse", J_rev)):
        J = np.asarray(J)
        assert np.all(np.isfinite(J)), f"{kind} {name}: non-finite derivative"
        rel = np.abs(J - J_fd).max() / scale
        assert rel <= 1e-6, f"{kind} {name} mode vs central differences: relative {rel:.2e}"


@pytest.mark.parametrize("kind", ["pose", "axis"])
@settings(max_examples=2, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), w=spin_weights)
def test_derivatives_float32(kind, seed, w):
    """float32: forward and reverse mode finite and equal to the float64 derivatives (checked
    against central differences above) to float32 accuracy; exactly zero for a target that did
    not converge (float32 axis mode can stall just above its 7.6e-6 tolerance floor)."""
    args = derivative_case(seed, kind, w)
    ref = jacobians_fn(kind, jnp.float64)(*cast(args, jnp.float64))
    args32 = cast(args, jnp.float32)
    q, (conv, _, _), J_fwd, J_rev = jacobians_fn(kind, jnp.float32)(*args32)
    assert q.dtype == jnp.float32 and J_fwd.dtype == jnp.float32
    conv = np.repeat(np.asarray(conv), 6)
    assert conv.mean() >= 0.5, conv
    J64 = np.asarray(ref[2])[conv]
    for name, J in (("forward", J_fwd), ("reverse", J_rev)):
        J = np.asarray(J, np.float64)
        assert np.all(np.isfinite(J)), f"{kind} {name}: non-finite float32 derivative"
        assert np.all(J[~conv] == 0.0), f"{kind} {name}: non-zero derivative, not converged"
        rel = np.abs(J[conv] - J64).max() / np.abs(J64).max()
        assert rel <= 2e-2, f"{kind} {name} mode, float32 vs float64: relative {rel:.2e}"


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_forward_mode_eager_axis_mode(dtype):
    """``jax.jvp`` of ``ik`` in axis mode with respect to the target, outside any ``jit`` and
    with the default ``spin_weight = 0``: finite, and equal to the jitted Jacobian applied to
    the same target twist."""
    p, T0, q0, q_ref, _ = derivative_case(7, "axis", 0.0)
    p = np.zeros(N_PARAMS)
    v = np.zeros(N_PARAMS)
    v[:6] = np.random.default_rng(8).normal(size=6)  # a twist of every target
    T_dot = np.zeros_like(T0)  # d/dε of make_pose(exp(ε·ω)·R, p + ε·v)
    T_dot[:, :3, :3] = np.asarray(lie.skew(jnp.asarray(v[3:6]))) @ T0[:, :3, :3]
    T_dot[:, :3, 3] = v[:3]
    T0_, q0_, q_ref_, T_dot_ = (jnp.asarray(a, dtype) for a in (T0, q0, q_ref, T_dot))
    robot = robot_for(dtype)

    def solve(T):
        return jik.ik(robot, T, q0_, mode="axis", q_ref=q_ref_, config=TIGHT).q

    q_val, q_dot = jax.jvp(solve, (T0_,), (T_dot_,))
    assert q_dot.dtype == dtype and bool(jnp.all(jnp.isfinite(q_dot)))
    args = cast((p, T0, q0, q_ref, 0.0), dtype)
    J = jacobians_fn("axis", dtype)(*args)[2]
    tol = 1e-9 if dtype == jnp.float64 else 2e-3
    scale = float(jnp.abs(J @ jnp.asarray(v, dtype)).max())
    np.testing.assert_allclose(
        np.asarray(q_dot).reshape(-1), np.asarray(J @ jnp.asarray(v, dtype)), atol=tol * scale
    )


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.parametrize("kind", ["pose", "axis"])
def test_singular_poses_flagged_with_finite_derivatives(kind, dtype):
    """At exact UR5e singularities (wrist, elbow, shoulder, q = 0), seeded there: converged,
    ``singular`` set, ``sigma_min`` tiny, and the forward- and reverse-mode derivatives finite,
    bounded by the damping and transposes of each other."""
    Q = singular_q()
    T0 = np.asarray(jk.fk(robot_for(jnp.float64), Q))
    args = cast((np.zeros(N_PARAMS), T0, Q, Q, 0.0), dtype)
    q, (conv, sing, sigma_min), J_fwd, J_rev = jacobians_fn(kind, dtype)(*args)
    assert bool(jnp.all(conv)), conv
    assert bool(jnp.all(sing)), f"{kind} {dtype.__name__}: singular flags {sing}"
    kappa = max(1e-5, math.sqrt(64 * float(jnp.finfo(dtype).eps)))
    assert float(sigma_min.max()) <= kappa * 3.0, sigma_min
    J_fwd, J_rev = np.asarray(J_fwd, np.float64), np.asarray(J_rev, np.float64)
    assert np.all(np.isfinite(J_fwd)) and np.all(np.isfinite(J_rev))
    # damped least squares: |q̇| ≤ |b| / (2·κ·‖A‖_F), so far below 1e16
    assert np.abs(J_fwd).max() < 10.0 / kappa, np.abs(J_fwd).max()
    np.testing.assert_allclose(J_fwd, J_rev, rtol=1e-3, atol=1e-3 * np.abs(J_fwd).max())


@pytest.mark.parametrize("kind", ["pose", "axis"])
def test_flagged_elements_have_zero_derivative_and_leak_no_nan(kind):
    """Under jit, a NaN target and a non-rigid one in the batch: not converged, their rows of
    the Jacobian exactly zero, and the other rows (which share the robot and base parameters
    with them) finite and equal to those of a clean batch."""
    p, T0, q0, q_ref, w = derivative_case(3, kind, 0.0)
    clean = jacobians_fn(kind, jnp.float64)(*cast((p, T0, q0, q_ref, w), jnp.float64))
    T_bad = np.array(T0)
    T_bad[1, 0, 3] = np.nan
    T_bad[2, :3, :3] *= 1.05
    q, (conv, _, _), J_fwd, J_rev = jacobians_fn(kind, jnp.float64)(
        *cast((p, T_bad, q0, q_ref, w), jnp.float64)
    )
    np.testing.assert_array_equal(np.asarray(conv), [True, False, False, True])
    assert bool(jnp.all(jnp.isfinite(q)))
    rows_bad = np.r_[6:18]
    rows_ok = np.r_[0:6, 18:24]
    for J, J_clean in ((J_fwd, clean[2]), (J_rev, clean[3])):
        J = np.asarray(J)
        assert np.all(J[rows_bad] == 0.0)
        np.testing.assert_allclose(J[rows_ok], np.asarray(J_clean)[rows_ok], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("kind", ["pose", "axis"])
def test_sigma_min_against_svd(kind):
    """``sigma_min`` = (Σ σᵢ⁻²)^(−1/2) of the constraint Jacobian (NumPy SVD of the core
    Jacobian), so within [σ_min/√6, σ_min]; ``singular`` exactly when it is below
    1e-5·‖J‖_F. Random configurations, a quarter 1e-7 from the wrist singularity, seeded and
    referenced at themselves (the compiled helper of the derivative tests, K at a time)."""
    robot = robot_for(jnp.float64)
    rng = np.random.default_rng(20)
    q = rng.uniform(-3, 3, (8 * K, 6))
    near = np.arange(8 * K) % 4 == 0
    q[near, 4] = 1e-7
    T = np.asarray(jk.fk(robot, q))
    fn = jacobians_fn(kind, jnp.float64)
    p0 = np.zeros(N_PARAMS)
    flags = [
        fn(*cast((p0, T[i : i + K], q[i : i + K], q[i : i + K], 0.0), jnp.float64))[1]
        for i in range(0, 8 * K, K)
    ]
    conv, sing, got = (np.concatenate([np.asarray(f[j]) for f in flags]) for j in range(3))
    assert conv[~near].all()
    J = np.asarray(jk.jacobian(robot, q))
    if kind == "axis":  # rows: position, and the tool axis against the target's x and y axes
        z, x_t, y_t = T[:, :3, 2], T[:, :3, 0], T[:, :3, 1]
        rows = [np.einsum("ni,nij->nj", np.cross(z, a), J[:, 3:]) for a in (x_t, y_t)]
        J = np.concatenate([J[:, :3], np.stack(rows, 1)], 1)
    s = np.linalg.svd(J, compute_uv=False)
    harmonic = np.sum(s**-2.0, axis=-1) ** -0.5
    # resolved down to about sqrt(eps)·‖J‖: compare away from the singularity
    far = ~near
    np.testing.assert_allclose(got[far], harmonic[far], rtol=1e-6)
    assert np.all(got[far] <= s[far, -1] * (1 + 1e-6))
    assert np.all(got[far] >= s[far, -1] / math.sqrt(6))
    expect = got <= 1e-5 * np.sqrt(np.sum(J**2, axis=(-2, -1)))
    np.testing.assert_array_equal(sing, expect)
    assert expect[near].all() and not expect[far].any()


# ---------------------------------------------------------------------------------------
# non-rigid targets and base poses under jit: never converged, never valid
# ---------------------------------------------------------------------------------------

N_RIGID = 8


@functools.cache
def flags_fn(dtype):
    """jit over (targets (8, 4, 4), base (4, 4), seeds (8, 6)): every solver's success flags."""
    robot = robot_for(dtype)

    @jax.jit
    def run(T, T_wb, q0):
        return dict(
            ik_pose=jik.ik(robot, T, T_world_base=T_wb).converged,
            ik_axis=jik.ik(robot, T, T_world_base=T_wb, mode="axis").converged,
            ik_seeded=jik.ik(robot, T, q0, T_world_base=T_wb).converged,
            analytic=jnp.any(jik.ik_analytic(robot, T, T_wb)[1], axis=-1),
            branch=jik.ik_analytic_branch(robot, T, 2, T_wb, verify=False)[1],
            path=jik.ik_path(robot, T, T_world_base=T_wb, mode="pose").converged,
        )

    return run


def corrupt(T, kind, m, rng):
    """A non-rigid copy of the pose T: rotation scaled by 1 − m or 1 + m/5, sheared by m,
    reflected, or with its bottom row perturbed by m."""
    T = np.array(T)
    if kind == "scale":
        T[:3, :3] *= 1.0 + m * rng.choice([-1.0, 0.2])
    elif kind == "shear":
        S = np.eye(3)
        i = rng.integers(3)
        S[i, (i + rng.integers(1, 3)) % 3] = m
        T[:3, :3] = T[:3, :3] @ S
    elif kind == "reflect":
        T[:3, :3] = T[:3, :3] @ np.diag([1.0, 1.0, -1.0])
    else:
        T[3, rng.integers(4)] += m
    return T


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@settings(max_examples=4, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["scale", "shear", "reflect", "row"]),
    m=st.floats(2e-3, 0.5),
    where=st.sampled_from(["target", "base"]),
)
def test_non_rigid_poses_never_succeed_under_jit(dtype, seed, kind, m, where):
    """Scaled (×0.5–1.1), sheared, reflected rotations and bad bottom rows, in the targets or
    in the base pose: under jit every solver reports failure exactly for the corrupted
    elements, the rigid ones still succeed; eagerly the same input raises."""
    rng = np.random.default_rng(seed)
    q = ordinary_q(rng, N_RIGID, margin=0.3)
    T = np.array(jk.fk(robot_for(jnp.float64), q))
    T_wb = np.eye(4)
    bad = np.zeros(N_RIGID, bool)
    if where == "target":
        bad[rng.permutation(N_RIGID)[: N_RIGID // 2]] = True
        T[bad] = [corrupt(t, kind, m, rng) for t in T[bad]]
    else:
        T_wb = corrupt(T_wb, kind, m, rng)
        bad[:] = True
    q0 = jnp.asarray(q + rng.uniform(-0.05, 0.05, q.shape), dtype)
    flags = flags_fn(dtype)(jnp.asarray(T, dtype), jnp.asarray(T_wb, dtype), q0)
    for name, ok in flags.items():
        ok = np.asarray(ok)
        assert not ok[bad].any(), f"{name}: a non-rigid {where} ({kind}, {m:.3g}) succeeded"
        if name not in ("branch", "path"):  # one branch / one path may not reach every target
            assert ok[~bad].all(), f"{name}: a rigid target failed beside the corrupted ones"
    arg = "T_target" if where == "target" else "T_world_base"
    with pytest.raises(ValueError, match=f"{arg} must hold rigid transforms"):
        jik.ik_analytic(robot_for(dtype), jnp.asarray(T, dtype), jnp.asarray(T_wb, dtype))


# ---------------------------------------------------------------------------------------
# dtypes, lists, empty and single batches, paths of one pose
# ---------------------------------------------------------------------------------------


def reachable_pose():
    return np.asarray(jk.fk(robot_for(jnp.float64), np.array([0.3, -1.2, 1.4, -0.9, 1.1, 0.4])))


@pytest.mark.parametrize("dtype", [np.float16, jnp.bfloat16, np.complex64])
def test_unsupported_dtypes_are_named(dtype):
    robot = robot_for(jnp.float64)
    T = jnp.asarray(reachable_pose()).astype(dtype)
    name = jnp.dtype(dtype).name
    calls = {
        "T_target": [
            lambda: jik.ik(robot, T),
            lambda: jik.ik_analytic(robot, T),
            lambda: jik.ik_analytic_branch(robot, T, 0),
        ],
        "T_targets": [lambda: jik.ik_path(robot, T[None])],
        "q0": [lambda: jik.ik(robot, reachable_pose(), jnp.zeros(6, dtype))],
        "T_world_base": [lambda: jik.ik(robot, reachable_pose(), T_world_base=T)],
    }
    for arg, fns in calls.items():
        for fn in fns:
            with pytest.raises(ValueError, match=f"{arg} must be float32 or float64.*{name}"):
                fn()


def test_python_lists_eagerly_and_under_jit():
    robot = robot_for(jnp.float64)
    T = reachable_pose().tolist()
    q0 = [0.3, -1.2, 1.4, -0.9, 1.1, 0.4]
    assert bool(jik.ik(robot, T, q0).converged)
    conv = jax.jit(lambda T, q0: jik.ik(robot, T, q0).converged)(T, q0)
    valid = jax.jit(lambda T: jik.ik_analytic(robot, T)[1])(T)
    assert bool(conv) and bool(jnp.any(valid))
    with pytest.raises(ValueError, match="T_target"):
        jik.ik(robot, [[1.0, 0.0], [0.0, 1.0, 2.0]])


@pytest.mark.parametrize("n", [0, 1])
def test_batches_of_zero_and_one(n):
    robot = robot_for(jnp.float64)
    T = np.broadcast_to(reachable_pose(), (n, 4, 4))
    for res in (jik.ik(robot, T), jik.ik(robot, T, np.zeros((n, 6)), mode="axis")):
        assert res.q.shape == (n, 6) and res.converged.shape == (n,)
        assert res.singular.shape == (n,) and res.sigma_min.shape == (n,)
        assert bool(jnp.all(res.converged))
    q, valid = jik.ik_analytic(robot, T)
    assert q.shape == (n, 8, 6) and valid.shape == (n, 8)
    assert bool(jnp.all(jnp.any(valid, axis=-1)))
    q, valid = jik.ik_analytic_branch(robot, T, 5)
    assert q.shape == (n, 6) and valid.shape == (n,)


@pytest.mark.parametrize("mode", ["pose", "axis"])
def test_path_of_one_pose_and_of_none(mode):
    robot = robot_for(jnp.float64)
    res = jik.ik_path(robot, reachable_pose()[None], mode=mode)
    assert res.q.shape == (1, 6) and bool(res.converged[0])
    assert float(res.max_step) == 0.0
    with pytest.raises(ValueError, match="T_targets must hold at least one pose"):
        jik.ik_path(robot, np.zeros((0, 4, 4)), mode=mode)


# ---------------------------------------------------------------------------------------
# messages: shapes, NaN references, spin weights, solver settings
# ---------------------------------------------------------------------------------------


def test_shape_mismatches_name_the_arguments():
    robot = robot_for(jnp.float64)
    T = np.broadcast_to(reachable_pose(), (3, 4, 4))
    cases = [
        (lambda: jik.ik(robot, T, np.zeros((4, 6))), r"T_target \(3,\), q0 \(4,\)"),
        (
            lambda: jik.ik(robot, T, np.zeros((2, 5, 6)), seeds=True),
            r"T_target \(3,\), q0 \(less its seed axis\) \(2,\)",
        ),
        (
            lambda: jik.ik(robot, T, T_world_base=np.broadcast_to(np.eye(4), (2, 4, 4))),
            r"T_target \(3,\), T_world_base \(2,\)",
        ),
        (lambda: jik.ik(robot, T, q_ref=np.zeros((2, 6))), r"T_target \(3,\), q_ref \(2,\)"),
        (
            lambda: jik.ik_analytic(robot, T, q_near=np.zeros((2, 6))),
            r"T_target \(3,\), q_near \(2,\)",
        ),
        (lambda: jik.ik_path(robot, T, q_ref=np.zeros((2, 6))), r"q_ref must have shape"),
        (lambda: jik.ik_path(robot, T, q_start=np.zeros(5)), r"q_start must have shape"),
        (lambda: jik.ik(robot, T, np.zeros(7)), r"q0 must have shape \(\.\.\., 6\)"),
    ]
    for fn, msg in cases:
        with pytest.raises(ValueError, match=msg):
            fn()


def test_nan_references_raise_eagerly_and_flag_under_jit():
    robot = robot_for(jnp.float64)
    T = reachable_pose()
    nan6 = np.full(6, np.nan)
    with pytest.raises(ValueError, match="q_near must be finite"):
        jik.ik_analytic(robot, T, q_near=nan6)
    with pytest.raises(ValueError, match="q_near must be finite"):
        jik.ik_analytic_branch(robot, T, 0, q_near=nan6)
    with pytest.raises(ValueError, match="q_ref must be finite"):
        jik.ik(robot, T, np.zeros(6), q_ref=nan6)
    with pytest.raises(ValueError, match="q_start must be finite"):
        jik.ik_path(robot, T[None], q_start=nan6)
    q_near = np.stack([np.zeros(6), nan6])
    valid = jax.jit(lambda qn: jik.ik_analytic(robot, T, q_near=qn)[1])(q_near)
    assert bool(valid[0].any()) and not bool(valid[1].any())
    conv = jax.jit(lambda r: jik.ik(robot, T, q_ref=r, mode="axis").converged)(q_near)
    assert bool(conv[0]) and not bool(conv[1])


def test_branch_index_and_tolerance_checks():
    robot = robot_for(jnp.float64)
    q = np.array([[0.3, -1.2, 1.4, -0.9, 1.1, 0.4], [np.nan] * 6])
    with pytest.raises(ValueError, match="q must be finite"):
        jik.branch_index(robot, q)
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 6\)"):
        jik.branch_index(robot, np.zeros(5))
    k = jax.jit(lambda q: jik.branch_index(robot, q))(q)
    assert int(k[0]) in range(8) and int(k[1]) == -1
    with pytest.raises(ValueError, match="tol must be a non-negative scalar"):
        jik.ik_analytic(robot, reachable_pose(), tol=-1e-9)


def test_spin_weight_must_be_a_non_negative_scalar():
    robot = robot_for(jnp.float64)
    T, q0 = reachable_pose(), np.array([0.3, -1.2, 1.4, -0.9, 1.1, 0.4])
    for w in (-0.1, np.nan, np.inf):
        with pytest.raises(ValueError, match="spin_weight must be a finite number ≥ 0"):
            jik.ik(robot, T, q0, mode="axis", spin_weight=w)
        with pytest.raises(ValueError, match="spin_weight must be a finite number ≥ 0"):
            jik.ik_path(robot, T[None], spin_weight=w)
    with pytest.raises(ValueError, match="spin_weight must be a scalar"):
        jik.ik(robot, T, q0, mode="axis", spin_weight=np.ones(2))
    solve = jax.jit(lambda w: jik.ik(robot, T, q0, mode="axis", spin_weight=w).converged)
    assert bool(solve(0.5)) and not bool(solve(-0.5)) and not bool(solve(np.nan))


@pytest.mark.parametrize(
    "bad",
    [
        dict(max_iters=-5),
        dict(max_iters=0),
        dict(max_iters=2.5),
        dict(pos_tol=-1e-9),
        dict(rot_tol=0.0),
        dict(step_tol=float("nan")),
        dict(lambda_init=-1.0),
        dict(lambda_max=float("inf")),
        dict(axis_switch=0.0),
        dict(singular_tol=1.5),
    ],
)
def test_ik_config_rejects_nonsense(bad):
    with pytest.raises(ValueError, match=f"IKConfig.{next(iter(bad))}"):
        jik.IKConfig(**bad)


def test_one_iteration_never_looks_converged():
    """With a single iteration from a far seed the target is evaluated once: finite errors,
    not converged (before, an unevaluated target reported pos_err 0)."""
    robot = robot_for(jnp.float64)
    res = jik.ik(robot, reachable_pose(), np.zeros(6), config=jik.IKConfig(max_iters=1))
    assert not bool(res.converged) and float(res.pos_err) > 1e-3
    assert np.isfinite(float(res.pos_err)) and np.isfinite(float(res.rot_err))
