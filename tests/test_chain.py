"""Any serial chain: FK, frames, Jacobians and dynamics against Pinocchio and NumPy references."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import pinocchio_chain, random_chain
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads

import jaxkin as jk
from jaxkin import dynamics, kinematics

pin = pytest.importorskip("pinocchio")

TYPES = st.lists(st.sampled_from(["revolute", "prismatic"]), min_size=1, max_size=9)


def _pin_reference(robot, Q, QD, QDD):
    """Tool pose, world Jacobian [v; ω] at the tool, frames and RNEA torques from Pinocchio."""
    model, fid = pinocchio_chain(robot)
    data = model.createData()
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    out = dict(T=[], J=[], tau=[], O=[])  # O: joint placements
    for q, qd, qdd in zip(Q, QD, QDD, strict=True):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        out["T"].append(data.oMf[fid].homogeneous)
        out["O"].append(np.stack([data.oMi[j].homogeneous for j in range(1, model.njoints)]))
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        out["J"].append(np.reshape(J, (6, model.nv)))
        out["tau"].append(pin.rnea(model, data, q, qd, qdd))
    return {k: np.stack(v) for k, v in out.items()}


@settings(max_examples=4, deadline=None)
@given(types=TYPES, seed=st.integers(0, 2**31 - 1))
def test_random_chains_match_pinocchio(types, seed):
    """FK, joint origins, Jacobian and RNEA of random chains (revolute and prismatic joints,
    1–9 of them, random links, inertials, tool and payload) equal Pinocchio's to 1e-12/1e-10."""
    rng = np.random.default_rng(seed)
    robot = random_chain(rng, tuple(types))
    n = robot.n_joints
    Q, QD, QDD = (rng.uniform(-2, 2, (5, n)) for _ in range(3))
    ref = _pin_reference(robot, Q, QD, QDD)
    np.testing.assert_allclose(jk.fk(robot, Q), ref["T"], atol=1e-12)
    frames = np.asarray(jk.fk_frames(robot, Q))
    # Pinocchio's joint i frame is frame_{i-1}·M_i(q_i), so frame_i = (its placement)·T_links[i]
    np.testing.assert_allclose(frames[:, 1:], ref["O"] @ np.asarray(robot.T_links)[1:], atol=1e-12)
    np.testing.assert_allclose(frames[:, 0], np.broadcast_to(robot.T_links[0], (5, 4, 4)))
    np.testing.assert_allclose(jk.jacobian(robot, Q), ref["J"], atol=1e-12)
    np.testing.assert_allclose(
        dynamics.inverse_dynamics(robot, Q, QD, QDD), ref["tau"], atol=1e-10, rtol=1e-10
    )
    np.testing.assert_allclose(kinematics.fk_reference(robot, Q), ref["T"], atol=1e-12)


def test_dh_fast_path_equals_the_general_chain():
    """A UR5e (DH fast path, UR Jacobian) and the same arm as a plain chain of its T_links."""
    ur = jk.ur5e(T_flange_tool=np.diag([1.0, -1.0, -1.0, 1.0]), payload_mass=2.0)
    chain = jk.make_chain(
        ur.T_links,
        ur.joint_types,
        ur.q_min,
        ur.q_max,
        ur.qd_max,
        ur.tau_max,
        ur.link_mass,
        ur.link_com,
        ur.link_inertia,
        T_flange_tool=ur.T_flange_tool,
        payload_mass=ur.payload_mass,
    )
    assert chain.dh is None and chain.family == "generic"
    rng = np.random.default_rng(0)
    Q, QD, QDD = (rng.uniform(-3, 3, (20, 6)) for _ in range(3))
    for f in (jk.fk, jk.fk_frames, jk.jacobian, jk.manipulability):
        np.testing.assert_allclose(f(ur, Q), f(chain, Q), atol=1e-13)
    np.testing.assert_allclose(
        dynamics.inverse_dynamics(ur, Q, QD, QDD),
        dynamics.inverse_dynamics(chain, Q, QD, QDD),
        atol=1e-10,
    )


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_seven_joint_chain_jacobian_and_manipulability(dtype):
    """7 joints: J is 6×7 and equals jacfwd of FK; Yoshikawa is sqrt(det(J Jᵀ)) (NumPy);
    det J is refused with a named error; float32 tracks float64."""
    rng = np.random.default_rng(3)
    robot = random_chain(rng, ("revolute",) * 5 + ("prismatic", "revolute"))
    Q = rng.uniform(-2, 2, (16, 7))
    tol = 1e-12 if dtype == jnp.float64 else 2e-5
    r = robot.astype(dtype)
    J = np.asarray(jk.jacobian(r, Q.astype(dtype)))
    assert J.shape == (16, 6, 7) and J.dtype == dtype
    np.testing.assert_allclose(J, jk.jacobian_autodiff(r, Q.astype(dtype)), atol=tol)
    J64 = np.asarray(jk.jacobian(robot, Q))
    np.testing.assert_allclose(J, J64, atol=tol * 10)
    w = np.sqrt(np.linalg.det(J64 @ np.swapaxes(J64, -1, -2)))
    np.testing.assert_allclose(jk.manipulability(robot, Q), w, rtol=1e-9)
    with pytest.raises(ValueError, match="square Jacobian"):
        jk.jacobian_det(robot, Q)


def test_fk_gradients_wrt_angles_and_links():
    """check_grads (forward and reverse) of the tool pose of a 7-joint chain with respect to q
    and to the chain's own link transforms."""
    rng = np.random.default_rng(5)
    robot = random_chain(rng, ("revolute", "prismatic") + ("revolute",) * 5)
    q = jnp.asarray(rng.uniform(-1, 1, 7))
    check_grads(lambda x: jk.fk(robot, x), (q,), order=1, modes=("fwd", "rev"))

    # under jit: the perturbed links of the finite differences are not exactly rigid
    of_links = jax.jit(lambda L: jk.fk(dataclasses.replace(robot, T_links=L), q))
    check_grads(of_links, (robot.T_links,), order=1, modes=("fwd", "rev"))


def _mdh(alpha, a, theta, d):
    """Craig's modified DH step Rx(α)·Tx(a)·Rz(θ)·Tz(d) (NumPy, textbook form)."""
    ca, sa, ct, st_ = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st_, 0.0, a],
            [st_ * ca, ct * ca, -sa, -sa * d],
            [st_ * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


# Franka Panda, Craig's convention (Franka's published table; flange 0.107 m beyond joint 7)
_PANDA_MDH = dict(
    a=(0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088),
    d=(0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0),
    alpha=(0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2),
)


def test_modified_dh_builds_the_same_chain():
    """A modified-DH table (the Panda's) gives the textbook product of Craig's steps."""
    n = 7
    flange = np.eye(4)
    flange[2, 3] = 0.107
    robot = jk.make_robot(
        **_PANDA_MDH,
        q_min=-2.8 * np.ones(n),
        q_max=2.8 * np.ones(n),
        qd_max=np.ones(n),
        tau_max=np.ones(n),
        link_mass=np.ones(n),
        link_com=np.zeros((n, 3)),
        T_flange_tool=flange,
        modified=True,
    )
    assert robot.dh is None and robot.n_joints == n
    rng = np.random.default_rng(7)
    for q in rng.uniform(-2.8, 2.8, (5, n)):
        T = np.eye(4)
        for i in range(n):
            T = T @ _mdh(_PANDA_MDH["alpha"][i], _PANDA_MDH["a"][i], q[i], _PANDA_MDH["d"][i])
        np.testing.assert_allclose(jk.fk(robot, q), T @ flange, atol=1e-12)


def test_make_chain_rejects_bad_models():
    rng = np.random.default_rng(9)
    good = random_chain(rng, ("revolute", "revolute"))
    args = [good.T_links, good.joint_types, good.q_min, good.q_max, good.qd_max, good.tau_max]
    bad_links = np.array(good.T_links)
    bad_links[1, :3, :3] *= 1.1
    with pytest.raises(ValueError, match="T_links must be a rigid transform"):
        jk.make_chain(bad_links, *args[1:])
    with pytest.raises(ValueError, match=r"T_links must have shape \(3, 4, 4\)"):
        jk.make_chain(np.array(good.T_links)[:2], *args[1:])
    with pytest.raises(ValueError, match="joint_types entries must be one of"):
        jk.make_chain(args[0], ("revolute", "spherical"), *args[2:])
    with pytest.raises(ValueError, match="q_min must be < Robot.q_max"):
        jk.make_chain(args[0], args[1], args[3], args[2], *args[4:])
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 2\)"):
        jk.fk(good, np.zeros(6))
    with pytest.raises(ValueError, match="has no DH table"):
        _ = good.d


def test_structural_link_entries_fold_and_change_nothing():
    """A URDF's right-angle links: the exact 0/±1 entries are found on build (a static
    pattern), the folded fast path equals the plain 4×4 product, and fold_structure=False keeps
    every entry a leaf."""
    rot = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0.3], [0, 0, 0, 1]])  # Rx(π/2)
    rot[1, 1] = rot[2, 2] = math.cos(math.pi / 2)  # 6e-17, as a URDF's rpy gives
    rng = np.random.default_rng(11)
    links = np.stack([rot, rot, rng.permutation(np.eye(4)[:3]).tolist() + [[0, 0, 0, 1]], rot])
    links[2][:3, 3] = (0.1, -0.2, 0.05)
    links[2][:3, :3] *= np.sign(np.linalg.det(links[2][:3, :3]))
    args = (("revolute", "prismatic", "revolute"), -np.ones(3), np.ones(3), np.ones(3), np.ones(3))
    folded = jk.make_chain(links, *args)
    plain = jk.make_chain(links, *args, fold_structure=False)
    assert folded.link_structure is not None and plain.link_structure is None
    assert folded.link_structure[0][2][3] is None and folded.link_structure[0][1][2] == -1.0
    assert float(folded.T_links[0, 1, 1]) == 0.0 and folded.link_structure[0][1][1] == 0.0
    Q = rng.uniform(-1, 1, (9, 3))
    for r in (folded, plain):
        np.testing.assert_allclose(jk.fk(r, Q), kinematics.fk_reference(plain, Q), atol=1e-14)
        np.testing.assert_allclose(jk.jacobian(r, Q), jk.jacobian_autodiff(plain, Q), atol=1e-13)
