"""Inverse dynamics against Pinocchio, against Euler–Lagrange by autodiff, and by hand."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest
from helpers import random_chain
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads

from jaxkin import dynamics
from jaxkin._fastmath import FAST_RANGE
from jaxkin.dynamics import (
    bias_torques,
    forward_dynamics,
    gravity_torques,
    inverse_dynamics,
    mass_matrix,
)
from jaxkin.kinematics import jacobian
from jaxkin.lie import make_pose, rot_x, rot_y, rot_z
from jaxkin.models.ur import simplified_mass_model, ur5e
from jaxkin.robot import make_robot

G = 9.81


# ---------------------------------------------------------------------------------------
# models
# ---------------------------------------------------------------------------------------


def _tool():
    return np.asarray(make_pose(rot_x(0.3) @ rot_y(-0.2), jnp.array([0.01, -0.02, 0.12])))


def _ur5e_loaded(dtype=jnp.float64):
    return ur5e(
        T_flange_tool=_tool(), payload_mass=1.7, payload_com=(0.02, 0.01, 0.05), dtype=dtype
    )


def _random_robot(seed=3):
    """A generic (non-UR) arm: random DH, offsets, masses, full inertias, tool and payload."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 3, 3))
    inertia = 0.02 * (A @ np.swapaxes(A, -1, -2)) + 0.001 * np.eye(3)
    return make_robot(
        d=rng.uniform(-0.3, 0.3, 6),
        a=rng.uniform(-0.4, 0.4, 6),
        alpha=rng.uniform(-math.pi, math.pi, 6),
        theta_offset=rng.uniform(-1, 1, 6),
        q_min=-np.full(6, 2 * math.pi),
        q_max=np.full(6, 2 * math.pi),
        qd_max=np.full(6, math.pi),
        tau_max=np.full(6, 100.0),
        link_mass=rng.uniform(0.5, 5.0, 6),
        link_com=rng.uniform(-0.2, 0.2, (6, 3)),
        link_inertia=inertia,
        T_flange_tool=_tool(),
        payload_mass=2.2,
        payload_com=(0.03, -0.04, 0.06),
        name="random",
        dtype=jnp.float64,
    )


def _dh(d, a, alpha):
    """Tz(d)·Tx(a)·Rx(α) — the constant part of a standard DH step."""
    c, s = math.cos(alpha), math.sin(alpha)
    R = np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    return pin.SE3(R, np.array([a, 0.0, d]))


def _pinocchio_model(robot, R_world_base=None, gravity=(0.0, 0.0, -G)):
    """The same arm in Pinocchio.

    Pinocchio joint i (a revolute-z joint) sits at DH frame i-1, so frame i = joint frame ·
    Tz(d)·Tx(a)·Rx(α): that constant is both the placement of joint i+1 in joint i and the
    placement of body i (whose COM/inertia are given in DH frame i) in joint i. The
    Pinocchio angle is q + θ_offset. Gravity is given in the base frame.
    """
    names = ("d", "a", "alpha", "link_mass", "link_com", "link_inertia", "T_flange_tool")
    r = {k: np.asarray(getattr(robot, k), np.float64) for k in names + ("payload_com",)}
    model = pin.Model()
    parent, placement = 0, pin.SE3.Identity()
    for i in range(6):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        X = _dh(r["d"][i], r["a"][i], r["alpha"][i])
        body = pin.Inertia(float(r["link_mass"][i]), r["link_com"][i], r["link_inertia"][i])
        model.appendBodyToJoint(jid, body, X)
        parent, placement = jid, X
    T = r["T_flange_tool"]
    c_payload = T[:3, :3] @ r["payload_com"] + T[:3, 3]
    payload = pin.Inertia(float(robot.payload_mass), c_payload, np.zeros((3, 3)))
    model.appendBodyToJoint(parent, payload, placement)
    R = np.eye(3) if R_world_base is None else np.asarray(R_world_base)
    model.gravity.linear = R.T @ np.asarray(gravity)
    return model


def _samples(n, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-math.pi, math.pi, (n, 6))
    qd = rng.uniform(-math.pi, math.pi, (n, 6))
    qdd = rng.uniform(-20, 20, (n, 6))
    return q, qd, qdd


def _T_world_base():
    return make_pose(rot_z(0.7) @ rot_x(0.25) @ rot_y(-0.4), jnp.array([0.3, -0.2, 0.1]))


# ---------------------------------------------------------------------------------------
# Pinocchio
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["ur5e", "random", "seed_mass_model"])
def test_rnea_matches_pinocchio(which):
    robot = {
        "ur5e": _ur5e_loaded,
        "random": _random_robot,
        "seed_mass_model": lambda: simplified_mass_model(ur5e(payload_mass=1.0)),
    }[which]()
    T_wb = np.asarray(_T_world_base())
    model = _pinocchio_model(robot, T_wb[:3, :3])
    data = model.createData()
    q, qd, qdd = _samples(25)
    offset = np.asarray(robot.theta_offset)
    ours = np.asarray(inverse_dynamics(robot, q, qd, qdd, T_world_base=T_wb))
    rows = zip(q + offset, qd, qdd, strict=True)
    ref = np.stack([pin.rnea(model, data, a, b, c) for a, b, c in rows])
    err = np.abs(ours - ref).max()
    assert err < 1e-10, f"{which}: max |τ − τ_pinocchio| = {err:.3e} N·m"
    assert np.abs(ref).max() > 1.0  # the comparison is not vacuous


def test_mass_matrix_matches_pinocchio_crba_and_is_spd():
    robot = _random_robot()
    model = _pinocchio_model(robot)
    data = model.createData()
    q, _, _ = _samples(10, seed=1)
    M = np.asarray(mass_matrix(robot, q))
    for Mi, qi in zip(M, q, strict=True):
        ref = pin.crba(model, data, qi + np.asarray(robot.theta_offset))
        ref = np.triu(ref) + np.triu(ref, 1).T
        err = np.abs(Mi - ref).max()
        assert err < 1e-12, f"max |M − M_crba| = {err:.3e}"
    assert np.abs(M - np.swapaxes(M, -1, -2)).max() < 1e-14
    assert np.linalg.eigvalsh(M).min() > 0, "mass matrix must be positive definite"


def test_bias_and_gravity_match_pinocchio():
    robot = _ur5e_loaded()
    model = _pinocchio_model(robot)
    data = model.createData()
    q, qd, _ = _samples(5, seed=2)
    for qi, qdi in zip(q, qd, strict=True):
        nle = pin.nonLinearEffects(model, data, qi, qdi)
        grav = pin.computeGeneralizedGravity(model, data, qi)
        assert np.abs(np.asarray(bias_torques(robot, qi, qdi)) - nle).max() < 1e-10
        assert np.abs(np.asarray(gravity_torques(robot, qi)) - grav).max() < 1e-10


# ---------------------------------------------------------------------------------------
# an independent implementation: Euler–Lagrange equations by autodiff of the energies
# ---------------------------------------------------------------------------------------


def _chain(robot, q, T_wb):
    """World poses of DH frames 1..6 and of the tool by plain 4×4 products (no jaxkin FK)."""
    T = T_wb
    frames = []
    for i in range(6):
        th = q[i] + robot.theta_offset[i]
        c, s = jnp.cos(th), jnp.sin(th)
        ca, sa = jnp.cos(robot.alpha[i]), jnp.sin(robot.alpha[i])
        A = jnp.array(
            [
                [c, -s * ca, s * sa, robot.a[i] * c],
                [s, c * ca, -c * sa, robot.a[i] * s],
                [0.0, sa, ca, robot.d[i]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        T = T @ A
        frames.append(T)
    return jnp.stack(frames), T @ robot.T_flange_tool


def _lagrangian(robot, q, qd, T_wb, gravity):
    """L = T − V of links and payload, velocities by a jvp of the poses along q̇."""

    def bodies(qq):
        frames, T_tool = _chain(robot, qq, T_wb)
        R, o = frames[:, :3, :3], frames[:, :3, 3]
        com = o + jnp.einsum("kij,kj->ki", R, robot.link_com)
        payload = T_tool[:3, :3] @ robot.payload_com + T_tool[:3, 3]
        return R, com, payload

    (R, com, payload), (Rdot, v, v_payload) = jax.jvp(bodies, (q,), (qd,))
    W = Rdot @ jnp.swapaxes(R, -1, -2)  # skew(ω) in world axes
    omega_world = jnp.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], -1)
    omega_body = jnp.einsum("kji,kj->ki", R, omega_world)
    kinetic = 0.5 * jnp.sum(robot.link_mass * jnp.sum(v * v, -1))
    kinetic += 0.5 * jnp.sum(jnp.einsum("ki,kij,kj->k", omega_body, robot.link_inertia, omega_body))
    kinetic += 0.5 * robot.payload_mass * jnp.sum(v_payload * v_payload)
    g = jnp.asarray(gravity)
    potential = -jnp.sum(robot.link_mass * (com @ g)) - robot.payload_mass * (payload @ g)
    return kinetic - potential


def _euler_lagrange_torques(robot, q, qd, qdd, T_wb, gravity):
    """τ = d/dt ∂L/∂q̇ − ∂L/∂q = (∂²L/∂q̇∂q)·q̇ + (∂²L/∂q̇²)·q̈ − ∂L/∂q."""
    dL_dqd = jax.grad(_lagrangian, argnums=2)
    dL_dq = jax.grad(_lagrangian, argnums=1)
    _, d_dt = jax.jvp(lambda a, b: dL_dqd(robot, a, b, T_wb, gravity), (q, qd), (qd, qdd))
    return d_dt - dL_dq(robot, q, qd, T_wb, gravity)


@settings(max_examples=3, deadline=None)
@given(
    types=st.lists(st.sampled_from(["revolute", "prismatic"]), min_size=1, max_size=8),
    seed=st.integers(0, 2**31 - 1),
)
def test_struct_of_arrays_rnea_equals_the_stacked_recursion(types, seed):
    """The fast recursion (struct of arrays, unrolled) and the textbook one (stacked arrays,
    prefix sums) are two implementations of one law: equal on random chains with random
    inertials and payload, per-sample gravity, in float64 and float32."""
    rng = np.random.default_rng(seed)
    robot = random_chain(rng, tuple(types))
    n = robot.n_joints
    q, qd, qdd = (rng.uniform(-2, 2, (7, n)) for _ in range(3))
    revolute = [i for i, t in enumerate(types) if t == "revolute"]
    g = rng.normal(size=(7, 3)) * 9.81
    for dtype, tol in ((np.float64, 1e-10), (np.float32, 2e-3)):
        if revolute:  # an angle near the top of the polynomial sin/cos's exact range
            q[3, revolute[0]] = 0.9 * FAST_RANGE[np.dtype(dtype)]
        r = robot.astype(dtype)
        args = [jnp.asarray(x, dtype) for x in (q, qd, qdd, g)]
        fast = np.asarray(dynamics._rnea(r, *args))
        ref = np.asarray(jax.jit(dynamics._rnea_reference)(r, *args))
        assert fast.dtype == dtype
        np.testing.assert_allclose(fast, ref, atol=tol * (1 + np.abs(ref).max()))


def test_rnea_matches_euler_lagrange_autodiff():
    robot = _random_robot(seed=5)
    T_wb = _T_world_base()
    g = jnp.array([0.3, -0.5, -G])
    q, qd, qdd = (jnp.asarray(x) for x in _samples(6, seed=4))
    el = jax.jit(jax.vmap(lambda a, b, c: _euler_lagrange_torques(robot, a, b, c, T_wb, g)))
    ref = el(q, qd, qdd)
    ours = inverse_dynamics(robot, q, qd, qdd, T_world_base=T_wb, gravity=g)
    err = float(jnp.max(jnp.abs(ours - ref)))
    assert err < 1e-9, f"max |τ_rnea − τ_euler_lagrange| = {err:.3e} N·m"
    # the kinetic energy is ½ q̇ᵀ M q̇
    ke = jax.vmap(lambda a, b: _lagrangian(robot, a, b, T_wb, jnp.zeros(3)))(q, qd)
    ke_m = 0.5 * jnp.einsum("ni,nij,nj->n", qd, mass_matrix(robot, q), qd)
    assert float(jnp.max(jnp.abs(ke - ke_m))) < 1e-10


# ---------------------------------------------------------------------------------------
# physics by hand
# ---------------------------------------------------------------------------------------


def test_payload_torque_change_by_hand_at_stretched_pose():
    """At q = 0 the UR5e is stretched horizontally along −x: the payload at the flange hangs
    a2 + a3 in x from the shoulder-lift axis and a3 from the elbow axis, both axes along −y,
    and the wrist, base and wrist-3 axes see no lever arm. Holding torque change = weight ×
    lever arm, with the sign of (r × F)·z negated."""
    m = 2.5
    robot0, robot1 = ur5e(), ur5e(payload_mass=m)
    q = jnp.zeros(6)
    dtau = np.asarray(gravity_torques(robot1, q) - gravity_torques(robot0, q))
    a2, a3 = -0.425, -0.3922
    expected = m * G * np.array([0.0, a2 + a3, a3, 0.0, 0.0, 0.0])
    assert np.abs(dtau - expected).max() < 1e-12, (dtau, expected)


def test_payload_torque_change_equals_jacobian_transpose_weight():
    """Virtual work: a point weight F at the tool point needs τ = −J_vᵀ·F."""
    robot0 = ur5e(T_flange_tool=_tool())
    robot1 = ur5e(T_flange_tool=_tool(), payload_mass=3.0)
    T_wb = _T_world_base()
    q = jnp.asarray(_samples(8, seed=7)[0])
    dtau = gravity_torques(robot1, q, T_wb) - gravity_torques(robot0, q, T_wb)
    F = 3.0 * jnp.array([0.0, 0.0, -G])
    expected = -jnp.einsum("nij,i->nj", jacobian(robot1, q, T_wb)[:, :3, :], F)
    assert float(jnp.max(jnp.abs(dtau - expected))) < 1e-12
    # and the derivative of τ with respect to the payload mass is the same per kilogram
    dtau_dm = jax.jacfwd(lambda mp: gravity_torques(robot0.replace(payload_mass=mp), q, T_wb))(
        jnp.asarray(1.0)
    )
    assert float(jnp.max(jnp.abs(dtau_dm - expected / 3.0))) < 1e-12


def test_seed_static_gravity_check_magnitude():
    """The seed's static check: UR5e holding torques stay well inside the limits."""
    robot = ur5e(payload_mass=1.0)
    tau = gravity_torques(robot, jnp.zeros(6))
    # stretched arm: link masses and payload about the shoulder; about 55 N·m
    assert 40.0 < -float(tau[1]) < 70.0
    assert float(jnp.abs(tau[0])) < 1e-12  # vertical base axis carries no gravity torque


def test_zero_gravity_and_rest_gives_zero_and_yaw_invariance():
    robot = _ur5e_loaded()
    q = jnp.asarray(_samples(4)[0])
    zero = jnp.zeros_like(q)
    assert float(jnp.max(jnp.abs(inverse_dynamics(robot, q, zero, zero, gravity=(0, 0, 0))))) == 0
    yaw = make_pose(rot_z(1.1), jnp.array([1.0, 2.0, 0.0]))
    a = gravity_torques(robot, q, yaw)
    b = gravity_torques(robot, q)
    assert float(jnp.max(jnp.abs(a - b))) < 1e-12  # gravity along the base z in both


def test_forward_dynamics_inverts_inverse_dynamics():
    robot = _random_robot()
    q, qd, qdd = (jnp.asarray(x) for x in _samples(7, seed=9))
    tau = inverse_dynamics(robot, q, qd, qdd)
    back = forward_dynamics(robot, q, qd, tau)
    assert float(jnp.max(jnp.abs(back - qdd))) < 1e-8


# ---------------------------------------------------------------------------------------
# batching, dtypes, jit, gradients, errors
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("batch", [(), (1,), (3, 1, 2)])
def test_batch_shapes_match_loop(batch):
    robot = _ur5e_loaded()
    n = int(np.prod(batch, dtype=int))
    q, qd, qdd = (jnp.asarray(x.reshape(batch + (6,))) for x in _samples(n))
    tau = inverse_dynamics(robot, q, qd, qdd)
    assert tau.shape == batch + (6,)
    single = jax.jit(lambda a, b, c: inverse_dynamics(robot, a, b, c))
    flat = [
        single(a, b, c)
        for a, b, c in zip(q.reshape(-1, 6), qd.reshape(-1, 6), qdd.reshape(-1, 6), strict=True)
    ]
    assert np.allclose(np.asarray(tau).reshape(-1, 6), np.stack(flat), atol=1e-12, rtol=0)


def test_broadcasting_between_arguments_and_vmap():
    robot = _ur5e_loaded()
    q, qd, qdd = (jnp.asarray(x) for x in _samples(4))
    tau = inverse_dynamics(robot, q[:, None, :], qd[None, :3, :], qdd[0])
    assert tau.shape == (4, 3, 6)
    ref = inverse_dynamics(robot, q[2], qd[1], qdd[0])
    assert float(jnp.max(jnp.abs(tau[2, 1] - ref))) < 1e-12
    T_batch = jnp.stack([_T_world_base(), jnp.eye(4)] * 2)  # (4, 4, 4), one per sample
    tb = inverse_dynamics(robot, q, qd, qdd, T_world_base=T_batch)
    tv = jax.vmap(lambda a, b, c, T: inverse_dynamics(robot, a, b, c, T))(q, qd, qdd, T_batch)
    assert float(jnp.max(jnp.abs(tb - tv))) < 1e-12
    assert float(jnp.max(jnp.abs(tb[1] - inverse_dynamics(robot, q[1], qd[1], qdd[1])))) < 1e-12


def test_jit_matches_eager_and_robot_is_traceable():
    robot = _ur5e_loaded()
    q, qd, qdd = (jnp.asarray(x) for x in _samples(5))
    eager = inverse_dynamics(robot, q, qd, qdd, _T_world_base())
    jitted = jax.jit(inverse_dynamics)(robot, q, qd, qdd, _T_world_base())
    assert float(jnp.max(jnp.abs(eager - jitted))) < 1e-12
    # a stack of robots (two payloads) through vmap, as the painting study does
    robots = jax.tree_util.tree_map(
        lambda *x: jnp.stack(x), robot, robot.replace(payload_mass=5.0, dtype=robot.dtype)
    )
    both = jax.vmap(lambda r: inverse_dynamics(r, q, qd, qdd, _T_world_base()))(robots)
    assert float(jnp.max(jnp.abs(both[0] - eager))) < 1e-12
    rated = inverse_dynamics(robot.replace(payload_mass=5.0), q, qd, qdd, _T_world_base())
    assert float(jnp.max(jnp.abs(both[1] - rated))) < 1e-12


def test_float32_close_to_float64():
    q, qd, qdd = _samples(50, seed=11)
    t64 = inverse_dynamics(_ur5e_loaded(), q, qd, qdd, _T_world_base())
    r32 = _ur5e_loaded(jnp.float32)
    t32 = inverse_dynamics(
        r32,
        q.astype(np.float32),
        qd.astype(np.float32),
        qdd.astype(np.float32),
        _T_world_base().astype(jnp.float32),
    )
    assert t32.dtype == jnp.float32 and t64.dtype == jnp.float64
    err = float(jnp.max(jnp.abs(t32 - t64)))
    scale = float(jnp.max(jnp.abs(t64)))
    assert scale > 10.0  # a loaded arm in motion: torques of tens of N·m
    assert err < 2e-5 * scale, f"float32 vs float64: max error {err:.2e} N·m of peak {scale:.1f}"
    # a float64 robot with float32 q follows q's dtype
    assert inverse_dynamics(_ur5e_loaded(), q.astype(np.float32), qd, qdd).dtype == jnp.float32


def test_gradients_check_grads_including_base_pose():
    """Forward and reverse derivatives against finite differences, with respect to q, q̇, q̈
    and the base pose (whose rotation turns gravity: the placement optimiser's gradient)."""
    robot = _ur5e_loaded()
    q, qd, qdd = (jnp.asarray(x[0]) for x in _samples(1, seed=12))
    T_wb = _T_world_base()

    @jax.jit
    def f(q, qd, qdd, T):
        return inverse_dynamics(robot, q, qd, qdd, T)

    check_grads(f, (q, qd, qdd, T_wb), order=1, modes=("fwd", "rev"), atol=1e-6, rtol=1e-6)
    # the base tilt matters: d τ₂ / d(tilt about x) is not zero at this pose
    dT = jax.jacfwd(f, argnums=3)(q, qd, qdd, T_wb)
    assert float(jnp.max(jnp.abs(dT[:, :3, :3]))) > 1.0


def test_bad_inputs_raise_named_errors():
    robot = ur5e()
    q = jnp.zeros(6)
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 6\)"):
        inverse_dynamics(robot, jnp.zeros(5), q, q)
    with pytest.raises(ValueError, match="qd must have shape"):
        inverse_dynamics(robot, q, jnp.zeros((2, 7)), q)
    with pytest.raises(ValueError, match="qdd must be finite"):
        inverse_dynamics(robot, q, q, q.at[2].set(jnp.nan))
    with pytest.raises(ValueError, match="broadcastable batch shapes"):
        inverse_dynamics(robot, jnp.zeros((3, 6)), jnp.zeros((2, 6)), q)
    with pytest.raises(ValueError, match="gravity must have shape"):
        inverse_dynamics(robot, q, q, q, gravity=(0.0, -9.81))
    with pytest.raises(ValueError, match="T_world_base must have shape"):
        gravity_torques(robot, q, jnp.eye(3))
    with pytest.raises(ValueError, match="tau must have shape"):
        forward_dynamics(robot, q, q, jnp.zeros(4))
    with pytest.raises(ValueError, match="expected a jaxkin Robot"):
        gravity_torques("ur5e", q)
