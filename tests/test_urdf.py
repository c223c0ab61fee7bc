"""URDF reading and writing against Pinocchio and a NumPy reference of the chain model.

The reference FK composes ``frame_i = frame_{i-1} · M_i(q_i) · T_links[i]`` with plain 4×4
products; Pinocchio reads the same URDF (joints off the chain locked at zero). Compared: the
origin and world axis of every joint, the tip pose, and the mass matrix and gravity torques
(a NumPy composite of link Jacobians at the centres of mass) against ``pin.crba`` and
``pin.computeGeneralizedGravity`` — which checks the folded inertials.
"""

from __future__ import annotations

import dataclasses
import math
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pin = pytest.importorskip("pinocchio")
pytest.importorskip("yourdfpy")

from jaxkin.models import ARMS, urdf_path  # noqa: E402
from jaxkin.urdf import ChainSpec, parse_urdf, rpy_from_rotation, write_urdf  # noqa: E402

GRAVITY = np.array([0.0, 0.0, -9.81])

# ---------------------------------------------------------------------------------------
# references
# ---------------------------------------------------------------------------------------


def _rz(t):
    c, s = math.cos(t), math.sin(t)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _tz(x):
    T = np.eye(4)
    T[2, 3] = x
    return T


def fk_ref(spec: ChainSpec, q) -> np.ndarray:
    """frames 0..n ``(n+1, 4, 4)`` in the base frame by 4×4 products."""
    T = spec.T_links[0]
    frames = [T]
    for i, kind in enumerate(spec.joint_types):
        M = _rz(q[i]) if kind == "revolute" else _tz(q[i])
        T = T @ M @ spec.T_links[i + 1]
        frames.append(T)
    return np.stack(frames)


def mass_matrix_and_gravity_ref(spec: ChainSpec, q, g_base) -> tuple[np.ndarray, np.ndarray]:
    """M(q) = Σ_k m_k J_vkᵀ J_vk + J_ωkᵀ I_k J_ωk and g(q) = −Σ_k m_k J_vkᵀ g (link Jacobians at
    the centres of mass, in the base frame)."""
    frames = fk_ref(spec, q)
    n = len(spec.joint_types)
    M, tau_g = np.zeros((n, n)), np.zeros(n)
    for k in range(1, n + 1):
        F = frames[k]
        c = F[:3, :3] @ spec.link_com[k - 1] + F[:3, 3]
        I_base = F[:3, :3] @ spec.link_inertia[k - 1] @ F[:3, :3].T
        Jv, Jw = np.zeros((3, n)), np.zeros((3, n))
        for j in range(k):
            z, o = frames[j][:3, 2], frames[j][:3, 3]
            if spec.joint_types[j] == "revolute":
                Jv[:, j], Jw[:, j] = np.cross(z, c - o), z
            else:
                Jv[:, j] = z
        m = spec.link_mass[k - 1]
        M += m * Jv.T @ Jv + Jw.T @ I_base @ Jw
        tau_g -= m * Jv.T @ g_base
    return M, tau_g


class PinChain:
    """Pinocchio's model of a URDF with every joint off the chain locked at zero."""

    def __init__(self, source: str, spec: ChainSpec, base: str, tip: str):
        if source.lstrip().startswith("<"):
            full = pin.buildModelFromXML(source)
        else:
            full = pin.buildModelFromUrdf(source)
        chain = [full.getJointId(name) for name in spec.joint_names]
        lock = [j for j in range(1, full.njoints) if j not in chain]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        self.data = self.model.createData()
        self.joints = [self.model.joints[self.model.getJointId(n)] for n in spec.joint_names]
        self.base = self.model.getFrameId(base, pin.BODY)
        self.tip = self.model.getFrameId(tip, pin.BODY)
        assert self.model.nv == len(spec.joint_names)

    def q(self, q: np.ndarray) -> np.ndarray:
        q_pin = pin.neutral(self.model)
        for joint, qi in zip(self.joints, q, strict=True):
            if joint.nq == 2:  # continuous: (cos, sin)
                q_pin[joint.idx_q : joint.idx_q + 2] = math.cos(qi), math.sin(qi)
            else:
                q_pin[joint.idx_q] = qi
        return q_pin

    def evaluate(self, q: np.ndarray):
        """(tip pose, joint origins (n, 3), joint axes (n, 3), M, g) in the base frame."""
        model, data, q_pin = self.model, self.data, self.q(q)
        pin.computeJointJacobians(model, data, q_pin)
        pin.updateFramePlacements(model, data)
        T_world_base = data.oMf[self.base].homogeneous
        R_wb = T_world_base[:3, :3]
        T_base = np.linalg.inv(T_world_base)
        tip = T_base @ data.oMf[self.tip].homogeneous
        origins, axes = [], []
        for joint in self.joints:
            # the joint frame before the joint's own motion (a prismatic joint moves its origin)
            before = data.oMi[model.parents[joint.id]] * model.jointPlacements[joint.id]
            origins.append((T_base @ before.homogeneous)[:3, 3])
            col = pin.getJointJacobian(model, data, joint.id, pin.ReferenceFrame.WORLD)
            col = np.reshape(col, (6, -1))[:, joint.idx_v]  # (6,) when nv = 1
            # revolute: angular part is the axis; prismatic: linear part
            axis = col[3:] if np.linalg.norm(col[3:]) > 0.5 else col[:3]
            axes.append(R_wb.T @ axis)
        M = pin.crba(model, data, q_pin)
        M = np.triu(M) + np.triu(M, 1).T
        model.gravity.linear = GRAVITY
        g = pin.computeGeneralizedGravity(model, data, q_pin)
        return tip, np.array(origins), np.array(axes), M, g, R_wb


def random_q(rng, spec: ChainSpec, count: int) -> np.ndarray:
    return rng.uniform(spec.q_min, spec.q_max, size=(count, len(spec.q_min)))


def assert_matches_pinocchio(spec, pin_chain: PinChain, qs, *, tol_fk=1e-12, tol_dyn=1e-10):
    for q in qs:
        tip, origins, axes, M, g, R_wb = pin_chain.evaluate(q)
        frames = fk_ref(spec, q)
        err_tip = np.abs(frames[-1] - tip).max()
        err_origin = np.abs(frames[:-1, :3, 3] - origins).max()
        err_axis = np.abs(frames[:-1, :3, 2] - axes).max()
        assert err_tip < tol_fk, f"tip pose off by {err_tip:.2e} at q={q.tolist()}"
        assert err_origin < tol_fk, f"joint origins off by {err_origin:.2e} at q={q.tolist()}"
        assert err_axis < tol_fk, f"joint axes off by {err_axis:.2e} at q={q.tolist()}"
        M_ref, g_ref = mass_matrix_and_gravity_ref(spec, q, R_wb.T @ GRAVITY)
        err_M, err_g = np.abs(M - M_ref).max(), np.abs(g - g_ref).max()
        assert err_M < tol_dyn, f"mass matrix off by {err_M:.2e} at q={q.tolist()}"
        assert err_g < tol_dyn, f"gravity torques off by {err_g:.2e} at q={q.tolist()}"


# ---------------------------------------------------------------------------------------
# the shipped arms
# ---------------------------------------------------------------------------------------

SPECS = {
    name: parse_urdf(urdf_path(name), arm.base_link, arm.tip_link) for name, arm in ARMS.items()
}
N_JOINTS = {"panda": 7, "xarm7": 7, "ur5": 6, "kinova_j2s6s200": 6}


@pytest.mark.parametrize("name", sorted(ARMS))
def test_shipped_arm_matches_pinocchio(name):
    arm, spec = ARMS[name], SPECS[name]
    assert len(spec.joint_types) == N_JOINTS[name]
    assert spec.T_links.shape == (N_JOINTS[name] + 1, 4, 4)
    pin_chain = PinChain(urdf_path(name), spec, arm.base_link, arm.tip_link)
    rng = np.random.default_rng(sum(map(ord, name)))
    assert_matches_pinocchio(spec, pin_chain, random_q(rng, spec, 25))


def test_shipped_arm_details():
    panda = SPECS["panda"]
    # hand and fingers (fixed and off-chain joints below the flange) fold into link 7
    root = ET.parse(urdf_path("panda")).getroot()
    masses = {
        link.get("name"): float(link.find("inertial/mass").get("value"))
        for link in root.findall("link")
        if link.find("inertial") is not None
    }
    hand = sum(masses[k] for k in ("panda_hand", "panda_leftfinger", "panda_rightfinger"))
    assert panda.link_mass[6] == pytest.approx(masses["panda_link7"] + hand, abs=1e-12)
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    np.testing.assert_array_equal(panda.q_max[3], -0.0698)
    kinova = SPECS["kinova_j2s6s200"]
    # continuous joints 1, 4, 6 get ±2π whatever their <limit> says
    np.testing.assert_array_equal(kinova.q_max[[0, 3, 5]], 2 * np.pi)
    np.testing.assert_array_equal(kinova.q_min[[0, 3, 5]], -2 * np.pi)
    assert kinova.q_min[1] == 0.820304748437
    short = parse_urdf(urdf_path("kinova_j2s6s200"), tip_link=ARMS["kinova_j2s6s200"].tip_link)
    # the default base is the root link "base", rotated by π/2 about z from link_base
    R = short.T_links[0][:3, :3] @ kinova.T_links[0][:3, :3].T
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-11)
    assert parse_urdf(urdf_path("xarm7")).joint_names == SPECS["xarm7"].joint_names
    for spec in SPECS.values():
        assert not spec.T_links.flags.writeable


# ---------------------------------------------------------------------------------------
# synthetic chains
# ---------------------------------------------------------------------------------------


def _floats(xs) -> str:
    return " ".join(repr(float(x)) for x in xs)


def _origin(xyz=(0, 0, 0), rpy=(0, 0, 0)) -> str:
    return f'<origin xyz="{_floats(xyz)}" rpy="{_floats(rpy)}"/>'


def _inertial(mass, xyz=(0, 0, 0), rpy=(0, 0, 0), diag=(0.01, 0.02, 0.03), off=(0, 0, 0)) -> str:
    ixx, iyy, izz, ixy, ixz, iyz = (repr(float(x)) for x in (*diag, *off))
    return (
        f"<inertial>{_origin(xyz, rpy)}<mass value='{float(mass)!r}'/>"
        f"<inertia ixx='{ixx}' ixy='{ixy}' ixz='{ixz}' iyy='{iyy}' iyz='{iyz}' izz='{izz}'/>"
        "</inertial>"
    )


LIMIT = '<limit lower="-2" upper="2.5" effort="10" velocity="3"/>'


def _joint(name, kind, parent, child, *, origin="", axis="0 0 1", limit=LIMIT, extra="") -> str:
    body = f'<parent link="{parent}"/><child link="{child}"/>{origin}'
    if kind != "fixed":
        body += f'<axis xyz="{axis}"/>{limit}'
    return f'<joint name="{name}" type="{kind}">{body}{extra}</joint>'


def _robot(*parts, links=()) -> str:
    decl = "".join(k if k.startswith("<") else f'<link name="{k}"/>' for k in links)
    return f'<robot name="test">{decl}{"".join(parts)}</robot>'


def _link(name, inertial="") -> str:
    return f'<link name="{name}">{inertial}</link>'


def test_canonical_axes_and_folding():
    # axis −z: the joint frame is turned by π about x
    spec = parse_urdf(_robot(_joint("j", "revolute", "a", "b", axis="0 0 -1"), links=("a", "b")))
    np.testing.assert_allclose(spec.T_links[0], np.diag([1.0, -1, -1, 1]), atol=0)
    np.testing.assert_allclose(spec.T_links[1], np.diag([1.0, -1, -1, 1]), atol=0)
    # an unnormalised axis along z changes nothing
    spec = parse_urdf(_robot(_joint("j", "revolute", "a", "b", axis="0 0 3"), links=("a", "b")))
    np.testing.assert_array_equal(spec.T_links, np.stack([np.eye(4)] * 2))
    # fixed joints before, between and after fold into the neighbouring T_links
    xml = _robot(
        _joint("f0", "fixed", "a", "b", origin=_origin((0, 0, 1))),
        _joint("j1", "continuous", "b", "c", origin=_origin((0, 0, 2))),
        _joint("f1", "fixed", "c", "d", origin=_origin((3, 0, 0))),
        _joint("j2", "prismatic", "d", "e", axis="0 0 1"),
        _joint("f2", "fixed", "e", "f", origin=_origin((0, 4, 0))),
        links="abcdef",
    )
    spec = parse_urdf(xml)
    assert spec.joint_types == ("revolute", "prismatic")
    assert spec.joint_names == ("j1", "j2")
    np.testing.assert_array_equal(spec.T_links[:, :3, 3], [[0, 0, 3], [3, 0, 0], [0, 4, 0]])
    np.testing.assert_array_equal(spec.q_min, [-2 * np.pi, -2])
    np.testing.assert_array_equal(spec.q_max, [2 * np.pi, 2.5])
    spec = parse_urdf(xml, continuous_range=np.pi)
    np.testing.assert_array_equal(spec.q_max, [np.pi, 2.5])
    # tip link in the middle of the chain; base link below the root
    spec = parse_urdf(xml, base_link="b", tip_link="d")
    assert spec.joint_names == ("j1",)
    np.testing.assert_array_equal(spec.T_links[:, :3, 3], [[0, 0, 2], [3, 0, 0]])


def test_inertials_fold_fixed_and_off_chain_links():
    side = _robot(
        _joint("j1", "revolute", "a", "b", origin=_origin((0, 0, 0.5))),
        _joint("j2", "revolute", "b", "c", origin=_origin((1, 0, 0)), axis="0 1 0"),
        _joint("fb", "fixed", "b", "b_fixed", origin=_origin((0, 0.5, 0))),
        _joint("side", "revolute", "b", "b_arm", origin=_origin((0, -0.5, 0))),
        links=(
            _link("a", _inertial(100.0)),  # before joint 1: ignored
            _link("b", _inertial(1.0, (0.25, 0, 0))),
            _link("b_fixed", _inertial(2.0)),
            _link("b_arm", _inertial(3.0, (0, 0, 0.1))),
            _link("c", _inertial(4.0)),
        ),
    )
    spec = parse_urdf(side, tip_link="c")
    np.testing.assert_allclose(spec.link_mass, [6.0, 4.0], atol=0)
    # centre of mass of b, b_fixed and b_arm (at q_side = 0) in frame 1 (joint 2's frame,
    # turned so that its axis y becomes z: frame-1 coordinates of the link-b point p are
    # R2ᵀ(p − (1, 0, 0)) with R2 = Rx(−π/2))
    com_b = 1.0 * np.array([0.25, 0, 0]) + 2 * np.array([0, 0.5, 0]) + 3 * np.array([0, -0.5, 0.1])
    com_b = com_b / 6.0 - np.array([1.0, 0, 0])
    R2 = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # Rx(−π/2): ẑ → ŷ
    np.testing.assert_allclose(R2 @ np.array([0, 0, 1.0]), [0, 1, 0], atol=0)
    np.testing.assert_allclose(spec.link_com[0], R2.T @ com_b, atol=1e-15)
    pin_chain = PinChain(side, spec, "a", "c")
    assert_matches_pinocchio(spec, pin_chain, random_q(np.random.default_rng(0), spec, 5))


AXES = st.sampled_from(["z", "-z", "x", "-x", "y", "-y", "random", "random_unnormalised"])
KINDS = st.sampled_from(["revolute", "continuous", "prismatic"])


def _axis_text(kind: str, rng) -> str:
    unit = {"z": (0, 0, 1), "-z": (0, 0, -1), "x": (1, 0, 0), "-x": (-1, 0, 0)}
    unit |= {"y": (0, 1, 0), "-y": (0, -1, 0)}
    if kind in unit:
        return " ".join(map(str, unit[kind]))
    a = rng.normal(size=3)
    a = a / np.linalg.norm(a) if kind == "random" else a * rng.uniform(0.2, 5.0)
    return " ".join(map(repr, a.tolist()))


def random_chain(rng, kinds, axes, fixed_after) -> str:
    """A chain link0 → joints (with random origins/axes/inertials, fixed joints interleaved,
    a side branch with a locked joint) → tip."""
    joints, links = [], ["link0"]
    parent = "link0"

    def inertial():
        A = rng.normal(size=(3, 3)) * 0.1
        I = A @ A.T + 0.01 * np.eye(3)
        return _inertial(
            float(rng.uniform(0.1, 3.0)),
            rng.uniform(-0.2, 0.2, 3),
            rng.uniform(-np.pi, np.pi, 3),
            np.diag(I),
            (I[0, 1], I[0, 2], I[1, 2]),
        )

    def origin():
        return _origin(rng.uniform(-0.5, 0.5, 3), rng.uniform(-np.pi, np.pi, 3))

    for i, (kind, axis, fixed) in enumerate(zip(kinds, axes, fixed_after, strict=True)):
        child = f"l{i}"
        joints.append(
            _joint(f"j{i}", kind, parent, child, origin=origin(), axis=_axis_text(axis, rng))
        )
        links.append(_link(child, inertial()))
        parent = child
        if fixed:
            joints.append(_joint(f"f{i}", "fixed", parent, f"{child}_f", origin=origin()))
            links.append(_link(f"{child}_f", inertial()))
            parent = f"{child}_f"
        if i == 0:  # an off-chain subtree with its own joint, locked at zero
            joints.append(_joint("side", "revolute", parent, "side", origin=origin(), axis="1 1 0"))
            links.append(_link("side", inertial()))
    joints.append(_joint("to_tip", "fixed", parent, "tip", origin=origin()))
    links.append("tip")
    return _robot(*joints, links=links)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.tuples(KINDS, AXES, st.booleans()), min_size=1, max_size=6),
    st.integers(0, 2**31 - 1),
)
def test_random_chains_match_pinocchio(joints, seed):
    rng = np.random.default_rng(seed)
    kinds, axes, fixed = zip(*joints, strict=True)
    xml = random_chain(rng, kinds, axes, fixed)
    spec = parse_urdf(xml, tip_link="tip")
    assert spec.joint_names == tuple(f"j{i}" for i in range(len(kinds)))
    assert spec.joint_types == tuple("prismatic" if k == "prismatic" else "revolute" for k in kinds)
    assert_matches_pinocchio(spec, PinChain(xml, spec, "link0", "tip"), random_q(rng, spec, 3))


def test_rpy_from_rotation_round_trips_at_gimbal_lock():
    rng = np.random.default_rng(1)
    for pitch in (np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, 0.3, np.pi / 2 + 1e-7):
        for roll, yaw in rng.uniform(-np.pi, np.pi, size=(5, 2)):
            T = parse_urdf(
                _robot(
                    _joint(
                        "j", "revolute", "a", "b", origin=_origin((0, 0, 0), (roll, pitch, yaw))
                    ),
                    links="ab",
                )
            ).T_links[0]
            rpy = rpy_from_rotation(T[:3, :3])
            back = parse_urdf(
                _robot(
                    _joint("j", "revolute", "a", "b", origin=_origin((0, 0, 0), rpy)), links="ab"
                )
            ).T_links[0]
            assert np.abs(back - T).max() < 1e-15 * 8, (roll, pitch, yaw)


# ---------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["panda", "kinova_j2s6s200"])
def test_write_urdf_round_trip(name, tmp_path):
    spec = SPECS[name]
    path = tmp_path / "arm.urdf"
    write_urdf(spec, path)
    assert not [p for p in os.listdir(tmp_path) if p != "arm.urdf"]  # no temporary left
    back = parse_urdf(path, "base_link", "flange")
    assert back.joint_names == spec.joint_names and back.joint_types == spec.joint_types
    for field in ("q_min", "q_max", "qd_max", "tau_max", "link_mass"):
        np.testing.assert_array_equal(getattr(back, field), getattr(spec, field), err_msg=field)
    np.testing.assert_allclose(back.link_com, spec.link_com, atol=1e-15)
    np.testing.assert_allclose(back.link_inertia, spec.link_inertia, atol=1e-16)
    qs = random_q(np.random.default_rng(3), spec, 10)
    for q in qs:
        err = np.abs(fk_ref(back, q) - fk_ref(spec, q)).max()
        assert err < 1e-14, f"frames differ by {err:.2e}"
    # and Pinocchio reads the written file as the same arm
    assert_matches_pinocchio(back, PinChain(str(path), back, "base_link", "flange"), qs[:5])


# ---------------------------------------------------------------------------------------
# errors
# ---------------------------------------------------------------------------------------

REV = _joint("j1", "revolute", "a", "b")

ERRORS = [
    ("no robot name", "<robot><link name='a'/></robot>", {}, "the <robot> element has no name"),
    ("no link name", _robot(links=("<link/>",)), {}, "a <link> has no name"),
    (
        "no joint type",
        _robot(REV.replace(' type="revolute"', ""), links="ab"),
        {},
        "joint 'j1' has no type",
    ),
    (
        "no parent",
        _robot(REV.replace('<parent link="a"/>', ""), links="ab"),
        {},
        "joint 'j1' has no <parent link=...>",
    ),
    (
        "not a number",
        _robot(_joint("j1", "revolute", "a", "b", origin='<origin xyz="abc 0 0"/>'), links="ab"),
        {},
        "joint 'j1' <origin> xyz must be 3 numbers, got 'abc 0 0'",
    ),
    (
        "short axis",
        _robot(_joint("j1", "revolute", "a", "b", axis="1 0"), links="ab"),
        {},
        "joint 'j1' <axis> xyz must be 3 numbers, got '1 0'",
    ),
    (
        "incomplete inertia",
        _robot(REV, links=("a", _link("b", _inertial(1.0).replace("ixy='0.0' ", "")))),
        {},
        "link 'b' <inertial> <inertia> has no 'ixy'",
    ),
    ("broken", "<robot name='x'><link name='a'></robot>", {}, "broken XML"),
    ("not a robot", "<model/>", {}, "root element must be <robot>"),
    (
        "missing base",
        _robot(REV, links="ab"),
        {"base_link": "nope"},
        "base_link 'nope' is not a link",
    ),
    ("missing tip", _robot(REV, links="ab"), {"tip_link": "nope"}, "tip_link 'nope' is not a link"),
    (
        "undeclared",
        _robot(REV, links="a"),
        {},
        "joint 'j1' names child link 'b', which is not declared",
    ),
    (
        "tip not below base",
        _robot(REV, _joint("j2", "revolute", "b", "c"), links="abc"),
        {"base_link": "b", "tip_link": "a"},
        "tip_link 'a' is not below base_link 'b'",
    ),
    (
        "two parents",
        _robot(
            REV, _joint("j2", "revolute", "a", "c"), _joint("j3", "revolute", "c", "b"), links="abc"
        ),
        {},
        "link 'b' has two parent joints, 'j1' and 'j3'",
    ),
    (
        "loop",
        _robot(
            REV,
            _joint("j2", "revolute", "c", "d"),
            _joint("j3", "revolute", "d", "c"),
            links="abcd",
        ),
        {},
        "kinematic loop through links",
    ),
    ("several roots", _robot(REV, links="abc"), {}, "several root links ['a', 'c']"),
    (
        "no actuated joint",
        _robot(_joint("f", "fixed", "a", "b"), links="ab"),
        {},
        "no actuated joint below base_link 'a'",
    ),
    (
        "no actuated joint on the path",
        _robot(_joint("f", "fixed", "a", "b"), _joint("j", "revolute", "a", "c"), links="abc"),
        {"tip_link": "b"},
        "no actuated joint between 'a' and 'b'",
    ),
    (
        "ambiguous tip",
        _robot(REV, _joint("j2", "revolute", "a", "c"), links="abc"),
        {},
        "several tip links below base_link 'a': ['b', 'c']; pass tip_link=",
    ),
    (
        "zero axis",
        _robot(_joint("j1", "revolute", "a", "b", axis="0 0 0"), links="ab"),
        {},
        "joint 'j1' (revolute) has a zero <axis>",
    ),
    (
        "no limit",
        _robot(_joint("j1", "revolute", "a", "b", limit=""), links="ab"),
        {},
        "joint 'j1' (revolute) has no <limit>",
    ),
    (
        "no limit on a continuous joint",
        _robot(_joint("j1", "continuous", "a", "b", limit=""), links="ab"),
        {},
        "joint 'j1' (continuous) has no <limit>",
    ),
    (
        "no effort",
        _robot(
            _joint("j1", "prismatic", "a", "b", limit='<limit lower="0" upper="1" velocity="1"/>'),
            links="ab",
        ),
        {},
        "joint 'j1' (prismatic): <limit> has no 'effort'",
    ),
    (
        "no velocity",
        _robot(
            _joint("j1", "revolute", "a", "b", limit='<limit lower="0" upper="1" effort="1"/>'),
            links="ab",
        ),
        {},
        "joint 'j1' (revolute): <limit> has no 'velocity'",
    ),
    (
        "no lower",
        _robot(
            _joint("j1", "revolute", "a", "b", limit='<limit upper="1" effort="1" velocity="1"/>'),
            links="ab",
        ),
        {},
        "joint 'j1' (revolute): <limit> has no 'lower'",
    ),
    (
        "zero velocity",
        _robot(
            _joint(
                "j1",
                "revolute",
                "a",
                "b",
                limit='<limit lower="0" upper="1" effort="1" velocity="0"/>',
            ),
            links="ab",
        ),
        {},
        "<limit> velocity must be > 0, got 0.0",
    ),
    (
        "lower above upper",
        _robot(
            _joint(
                "j1",
                "revolute",
                "a",
                "b",
                limit='<limit lower="1" upper="0" effort="1" velocity="1"/>',
            ),
            links="ab",
        ),
        {},
        "<limit> lower must be < upper, got 1.0 and 0.0",
    ),
    (
        "non-finite origin",
        _robot(_joint("j1", "revolute", "a", "b", origin='<origin xyz="nan 0 0"/>'), links="ab"),
        {},
        "joint 'j1' <origin> must be finite",
    ),
    (
        "non-finite axis",
        _robot(_joint("j1", "revolute", "a", "b", axis="0 inf 1"), links="ab"),
        {},
        "joint 'j1' <axis> must be finite",
    ),
    (
        "non-finite limit",
        _robot(
            _joint(
                "j1",
                "revolute",
                "a",
                "b",
                limit='<limit lower="-1" upper="inf" effort="1" velocity="1"/>',
            ),
            links="ab",
        ),
        {},
        "<limit> upper must be finite, got inf",
    ),
    (
        "non-finite mass",
        _robot(REV, links=("a", _link("b", _inertial(float("inf"))))),
        {},
        "link 'b' <inertial> mass must be finite",
    ),
    (
        "negative mass",
        _robot(REV, links=("a", _link("b", _inertial(-1.0)))),
        {},
        "link 'b' <inertial> mass must be >= 0, got -1.0",
    ),
    (
        "indefinite inertia",
        _robot(REV, links=("a", _link("b", _inertial(1.0, diag=(1.0, -1.0, 1.0))))),
        {},
        "link 'b' <inertial> inertia must be positive semi-definite",
    ),
    (
        "floating",
        _robot(_joint("j1", "floating", "a", "b"), links="ab"),
        {},
        "joint 'j1' is floating: only revolute, continuous, prismatic",
    ),
    (
        "planar",
        _robot(_joint("j1", "planar", "a", "b"), links="ab"),
        {},
        "joint 'j1' is planar",
    ),
    (
        "unknown type",
        _robot(_joint("j1", "spherical", "a", "b"), links="ab"),
        {},
        "unknown type 'spherical'",
    ),
    (
        "mimic on the chain",
        _robot(REV, _joint("j2", "revolute", "b", "c", extra='<mimic joint="j1"/>'), links="abc"),
        {},
        "joint 'j2' (revolute) mimics 'j1': mimic joints on the chain are not supported",
    ),
    (
        "off-chain mimic of a chain joint",
        _robot(
            REV,
            _joint("j2", "revolute", "b", "c"),
            _joint("m", "revolute", "b", "d", extra='<mimic joint="j1"/>'),
            links="abcd",
        ),
        {"tip_link": "c"},
        "joint 'm' mimics chain joint 'j1'",
    ),
]


@pytest.mark.parametrize(
    "xml, kwargs, message", [e[1:] for e in ERRORS], ids=[e[0] for e in ERRORS]
)
def test_errors_name_the_problem(xml, kwargs, message):
    with pytest.raises(ValueError) as info:
        parse_urdf(xml, **kwargs)
    text = str(info.value)
    assert message in text, text
    assert text.startswith("<URDF string>: "), text
    assert "\n" not in text


def test_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text(_robot(REV, links="ab"))
    with pytest.raises(ValueError, match=f"^{path}: tip_link 'x' is not a link"):
        parse_urdf(path, tip_link="x")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        parse_urdf(tmp_path / "none.urdf")
    with pytest.raises(ValueError, match="continuous_range must be positive"):
        parse_urdf(path, continuous_range=0.0)


def test_shipped_files_are_the_ones_the_notice_names():
    import hashlib
    from importlib import resources

    folder = resources.files("jaxkin.models")
    lines = folder.joinpath("NOTICE").read_text().splitlines()
    listed = dict(reversed(line.split()) for line in lines if line.endswith(".urdf"))
    assert sorted(listed) == sorted(arm.file for arm in ARMS.values())
    for file, digest in listed.items():
        assert hashlib.sha256(folder.joinpath(file).read_bytes()).hexdigest() == digest, file


def test_importing_jaxkin_does_not_import_the_parser():
    import subprocess
    import sys

    code = (
        "import sys, jaxkin, jaxkin.urdf, jaxkin.models; "
        "assert 'yourdfpy' not in sys.modules and 'trimesh' not in sys.modules"
    )
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


# ---------------------------------------------------------------------------------------
# jaxkin on the loaded arms, against Pinocchio on the same files
# ---------------------------------------------------------------------------------------

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxkin  # noqa: E402
from jaxkin.dynamics import inverse_dynamics  # noqa: E402
from jaxkin.kinematics import fk_frames_reference  # noqa: E402
from jaxkin.models import load_arm  # noqa: E402
from jaxkin.urdf import load_urdf  # noqa: E402

T_FLANGE_TOOL = np.array(
    [[0.0, -1.0, 0.0, 0.01], [1.0, 0.0, 0.0, -0.02], [0.0, 0.0, 1.0, 0.15], [0.0, 0.0, 0.0, 1.0]]
)
PAYLOAD_MASS, PAYLOAD_COM = 1.5, np.array([0.01, 0.02, 0.03])
N_CONFIGS = 16


@jax.jit
def _kinematics(robot, q, T_world_base):
    return (
        jaxkin.fk(robot, q, T_world_base),
        jaxkin.fk_frames(robot, q, T_world_base),
        jaxkin.jacobian(robot, q, T_world_base),
    )


@jax.jit
def _rnea(robot, q, qd, qdd, T_world_base):
    return inverse_dynamics(robot, q, qd, qdd, T_world_base, jnp.asarray(GRAVITY, q.dtype))


def _unlabelled(robot):
    """``robot`` with its static labels replaced by generic ones, so that arms with the same
    joint count and types share one compilation of the jitted helpers above (compiling the
    general FK and Jacobian takes seconds)."""
    names = tuple(f"joint{i + 1}" for i in range(robot.n_joints))
    return dataclasses.replace(robot, name="arm", joint_names=names)


def _pinocchio_with_tool(name: str) -> tuple[PinChain, int]:
    """The arm's reduced Pinocchio model with the tool frame and the payload on the last joint."""
    arm = ARMS[name]
    chain = PinChain(urdf_path(name), SPECS[name], arm.base_link, arm.tip_link)
    model = chain.model
    tip = model.frames[chain.tip]
    placement = tip.placement * pin.SE3(T_FLANGE_TOOL[:3, :3], T_FLANGE_TOOL[:3, 3])
    tool = model.addFrame(
        pin.Frame("tool", tip.parentJoint, chain.tip, placement, pin.FrameType.OP_FRAME)
    )
    payload = pin.Inertia(PAYLOAD_MASS, PAYLOAD_COM, np.zeros((3, 3)))
    model.appendBodyToJoint(tip.parentJoint, payload, placement)
    model.gravity.linear = GRAVITY
    chain.data = model.createData()
    return chain, tool


@pytest.mark.parametrize("name", sorted(ARMS))
def test_jaxkin_on_shipped_arm_matches_pinocchio(name):
    chain, tool = _pinocchio_with_tool(name)
    model, data = chain.model, chain.data
    robot = load_arm(
        name, T_flange_tool=T_FLANGE_TOOL, payload_mass=PAYLOAD_MASS, payload_com=PAYLOAD_COM
    )
    spec = SPECS[name]
    assert robot.n_joints == len(spec.joint_types) and robot.joint_names == spec.joint_names
    rng = np.random.default_rng(7)
    q = random_q(rng, spec, N_CONFIGS)
    qd = rng.uniform(-1, 1, q.shape) * spec.qd_max
    qdd = rng.uniform(-5, 5, q.shape)
    pin.framesForwardKinematics(model, data, chain.q(q[0]))
    T_world_base = data.oMf[chain.base].homogeneous  # the Kinova's link_base is turned by π/2

    ref_tool, ref_frames, ref_J, ref_tau = [], [], [], []
    for qk, qdk, qddk in zip(q, qd, qdd, strict=True):
        q_pin = chain.q(qk)
        ref_tool.append(pin.updateFramePlacement(model, data, tool).homogeneous)
        ref_frames.append(T_world_base @ fk_ref(spec, qk))
        J = pin.computeFrameJacobian(model, data, q_pin, tool, pin.LOCAL_WORLD_ALIGNED)
        ref_J.append(np.reshape(J, (6, -1)))
        ref_tau.append(pin.rnea(model, data, q_pin, qdk, qddk).copy())
        pin.framesForwardKinematics(model, data, q_pin)
        ref_tool[-1] = data.oMf[tool].homogeneous
    ref = [np.array(x) for x in (ref_tool, ref_frames, ref_J, ref_tau)]

    # float32 kinematics on the 7-joint arms only (one more compilation); dynamics on all
    kinematics32 = robot.n_joints == 7
    for dtype, tol_kin, tol_tau in ((jnp.float64, 1e-12, 1e-10), (jnp.float32, 5e-6, 5e-4)):
        r = _unlabelled(robot.astype(dtype))
        args = [jnp.asarray(x, dtype) for x in (q, qd, qdd, T_world_base)]
        checks = [("inverse_dynamics", _rnea(r, *args), ref[3], tol_tau)]
        if dtype == jnp.float64 or kinematics32:
            T, frames, J = _kinematics(r, args[0], args[3])
            checks += [("fk", T, ref[0], tol_kin), ("fk_frames", frames, ref[1], tol_kin)]
            checks += [("jacobian", J, ref[2], tol_kin)]
        for label, got, want, tol in checks:
            assert got.dtype == dtype, (label, got.dtype)
            err = float(np.abs(np.asarray(got, np.float64) - want).max())
            assert err < tol, f"{name} {np.dtype(dtype)}: {label} off by {err:.2e}"


def test_ur5e_written_and_read_back_is_the_same_arm(tmp_path):
    robot = jaxkin.ur5e(
        T_flange_tool=T_FLANGE_TOOL, payload_mass=PAYLOAD_MASS, payload_com=PAYLOAD_COM
    )
    path = tmp_path / "ur5e.urdf"
    jaxkin.write_urdf(robot, path)
    # read up to the flange, the tool given again (the payload, a point mass on the tool link,
    # folds into link 6), and up to the tool leaf (the tool folded into T_links[6])
    back = jaxkin.load_urdf(path, tip_link="flange", T_flange_tool=robot.T_flange_tool)
    folded = jaxkin.load_urdf(path)
    assert back.joint_names == robot.joint_names and back.dh is None
    assert back.family == "generic"  # the UR fast paths need the DH table; a URDF has none
    for field in ("q_min", "q_max", "qd_max", "tau_max"):
        np.testing.assert_array_equal(getattr(back, field), getattr(robot, field), err_msg=field)
    np.testing.assert_allclose(back.T_links, robot.T_links, atol=1e-15)
    np.testing.assert_array_equal(back.link_mass[:5], robot.link_mass[:5])
    np.testing.assert_allclose(back.link_com[:5], robot.link_com[:5], atol=1e-15)
    np.testing.assert_allclose(back.link_inertia[:5], robot.link_inertia[:5], atol=1e-15)
    assert float(back.link_mass[5]) == pytest.approx(float(robot.link_mass[5]) + PAYLOAD_MASS)
    np.testing.assert_array_equal([back.payload_mass, folded.payload_mass], 0.0)

    rng = np.random.default_rng(11)
    q = jnp.asarray(rng.uniform(robot.q_min, robot.q_max, (N_CONFIGS, 6)))
    qd, qdd = (jnp.asarray(rng.uniform(-3, 3, (N_CONFIGS, 6))) for _ in range(2))
    T_world_base = jnp.asarray(
        [[0.0, 1.0, 0.0, 0.3], [-1.0, 0.0, 0.0, -0.1], [0.0, 0.0, 1.0, 0.2], [0, 0, 0, 1.0]]
    )
    # the reference: the textbook product on the DH table of the original
    frames_ref = jax.jit(fk_frames_reference)(robot, q, T_world_base)
    T_ref = frames_ref[:, -1] @ robot.T_flange_tool
    tau_ref = _rnea(robot, q, qd, qdd, T_world_base)
    for label, other in (("to the flange", back), ("to the tool", folded)):
        other = _unlabelled(other)
        T, frames, _ = _kinematics(other, q, T_world_base)
        err_T = float(np.abs(T - T_ref).max())
        err_tau = float(np.abs(_rnea(other, q, qd, qdd, T_world_base) - tau_ref).max())
        assert err_T < 1e-12, f"{label}: fk off by {err_T:.2e}"
        assert err_tau < 1e-10, f"{label}: inverse dynamics off by {err_tau:.2e}"
        if label == "to the flange":
            err_frames = float(np.abs(frames - frames_ref).max())
            assert err_frames < 1e-12, f"frames off by {err_frames:.2e}"


def test_load_urdf_options():
    xml = _robot(
        _joint("j1", "continuous", "a", "b"),
        _joint("j2", "prismatic", "b", "c", axis="0 1 0"),
        links=("a", _link("b", _inertial(1.0)), _link("c", _inertial(2.0))),
    )
    robot = load_urdf(xml, name="slider", dtype=jnp.float32, continuous_range=4.0)
    assert robot.name == "slider" and robot.dtype == jnp.float32
    assert robot.joint_types == ("revolute", "prismatic") and robot.joint_names == ("j1", "j2")
    np.testing.assert_array_equal(robot.q_max, np.float32([4.0, 2.5]))
    assert load_urdf(xml).name == "test"
    with pytest.raises(ValueError, match="T_flange_tool"):
        load_urdf(xml, T_flange_tool=np.ones((4, 4)))
