"""URDF in and out: the serial chain of a URDF as jaxkin's chain model, and a chain as a URDF.

:func:`parse_urdf` computes, with NumPy, the arguments of :func:`jaxkin.robot.make_chain` for the
actuated joints between two links; :func:`load_urdf` builds the :class:`~jaxkin.robot.Robot`.
Reading needs the optional parser ``yourdfpy`` (``pip install 'jaxkin[urdf]'``); meshes are never
loaded. :func:`write_urdf` needs only the standard library. The conventions (canonical joint
frames, folded fixed joints and inertials) and the errors are described in ``docs/robots.md``.

Why one module of about 700 lines: reading is one concern in four steps — the XML checks that
make every error name its element (yourdfpy recovers broken XML silently and defaults missing
inertia entries), the link tree, the chain geometry and the folded inertials — and writing is
its inverse, sharing the rigid-body helpers and the conventions.
"""

from __future__ import annotations

import io
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

_ACTUATED = ("revolute", "continuous", "prismatic")
_UNSUPPORTED = ("floating", "planar")
_STRING_LABEL = "<URDF string>"


class ChainSpec(NamedTuple):
    """The chain model of a URDF, as NumPy arrays: the arguments of ``make_chain``.

    ``make_chain(**spec._asdict())`` builds the robot (what :func:`load_urdf` does). The arrays
    are read-only. n is the number of actuated joints between the base and the tip link.

    Attributes:
        T_links: ``(n+1, 4, 4)`` fixed transforms: ``frame_0 = T_links[0]``,
            ``frame_i = frame_{i-1} · M_i(q_i) · T_links[i]`` with ``M_i`` a rotation about
            (revolute) or translation along (prismatic) the z-axis of frame i-1; frame n is
            the tip link's frame. Lengths in m.
        joint_types: ``n`` strings, ``"revolute"`` or ``"prismatic"`` (continuous joints are
            revolute with limits ``±continuous_range``).
        q_min, q_max: ``(n,)`` position limits [rad or m].
        qd_max: ``(n,)`` velocity limits [rad/s or m/s].
        tau_max: ``(n,)`` effort limits [N·m or N].
        link_mass: ``(n,)`` mass of each moving link [kg] (fixed descendants and off-chain
            subtrees, their joints at zero, included).
        link_com: ``(n, 3)`` centre of mass of link i in frame i [m].
        link_inertia: ``(n, 3, 3)`` inertia of link i about its centre of mass, frame-i axes
            [kg·m²].
        joint_names: ``n`` URDF joint names, base to tip.
        name: the URDF robot name.
    """

    T_links: np.ndarray
    joint_types: tuple[str, ...]
    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    tau_max: np.ndarray
    link_mass: np.ndarray
    link_com: np.ndarray
    link_inertia: np.ndarray
    joint_names: tuple[str, ...]
    name: str


# ---------------------------------------------------------------------------------------
# small rigid-body helpers (NumPy, float64)
# ---------------------------------------------------------------------------------------


def _rotation_z_to(axis: np.ndarray) -> np.ndarray:
    """The canonical rotation R with R·ẑ = axis (unit): identity for ẑ, Rx(π) for −ẑ, else the
    smallest rotation taking ẑ to the axis (for axis·ẑ < 0 composed with Rx(π), which keeps the
    formula well conditioned)."""
    flip = axis[2] < 0
    a = np.array([axis[0], -axis[1], -axis[2]]) if flip else axis
    # rotation about ẑ × a by the angle between them: I + K + K²/(1 + c), K = skew(ẑ × a)
    v = np.array([-a[1], a[0], 0.0])
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    R = np.eye(3) + K + (K @ K) / (1.0 + a[2])
    if flip:
        R = np.diag([1.0, -1.0, -1.0]) @ R
    return R


def _pose(R: np.ndarray | None = None, p: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def _inverse(T: np.ndarray) -> np.ndarray:
    R = T[:3, :3]
    return _pose(R.T, -R.T @ T[:3, 3])


def rpy_from_rotation(R: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw ``(3,)`` [rad] with ``R = Rz(yaw)·Ry(pitch)·Rx(roll)``.

    Accurate to rounding for every rotation, gimbal lock (pitch = ±π/2) included: roll comes
    from ``atan2(R21, R22)``, then pitch and yaw from ``R·Rx(roll)ᵀ = Rz(yaw)·Ry(pitch)``, whose
    entries are well conditioned whatever the pitch.
    """
    R = np.asarray(R, dtype=np.float64)
    roll = math.atan2(R[2, 1], R[2, 2]) if abs(R[2, 1]) + abs(R[2, 2]) > 1e-300 else 0.0
    c, s = math.cos(roll), math.sin(roll)
    M = R @ np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])  # R·Rx(roll)ᵀ
    pitch = math.atan2(-M[2, 0], M[2, 2])
    yaw = math.atan2(-M[0, 1], M[1, 1])
    return np.array([roll, pitch, yaw])


# ---------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------


def _read_source(source) -> tuple[bytes, str]:
    """(bytes of the URDF, label for messages): an XML string or a path to a file."""
    if isinstance(source, str) and source.lstrip().startswith("<"):
        return source.encode("utf-8"), _STRING_LABEL
    if isinstance(source, bytes) and source.lstrip().startswith(b"<"):
        return source, _STRING_LABEL
    try:
        path = os.fspath(source)
    except TypeError as err:
        raise ValueError(
            f"source must be a URDF file path or an XML string, got {type(source).__name__}"
        ) from err
    if not os.path.isfile(path):
        raise FileNotFoundError(f"URDF file {path!r} does not exist")
    with open(path, "rb") as f:
        return f.read(), os.fspath(path)


def _check_numbers(el, attrs, count: int, where: str, label: str, required=False) -> None:
    if el is None:
        return
    for attr in attrs:
        text = el.get(attr)
        if text is None:
            if required:
                raise ValueError(f"{label}: {where} has no '{attr}'")
            continue
        try:
            ok = len([float(x) for x in text.split()]) == count
        except ValueError:
            ok = False
        if not ok:
            what = "a number" if count == 1 else f"{count} numbers"
            raise ValueError(f"{label}: {where} {attr} must be {what}, got {text!r}")


_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _check_xml(root, label: str) -> None:
    """Names, link references and the form of every number, so that errors name the element
    (yourdfpy would fail with a bare KeyError or ValueError, or default a missing inertia
    entry to 1)."""
    if root.tag != "robot":
        raise ValueError(f"{label}: the root element must be <robot>, got <{root.tag}>")
    if not root.get("name"):
        raise ValueError(f"{label}: the <robot> element has no name")
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise ValueError(f"{label}: a <link> has no name")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"link '{name}' <inertial>"
        _check_numbers(inertial.find("origin"), ("xyz", "rpy"), 3, f"{where} <origin>", label)
        _check_numbers(inertial.find("mass"), ("value",), 1, f"{where} <mass>", label, True)
        _check_numbers(inertial.find("inertia"), _INERTIA, 1, f"{where} <inertia>", label, True)
    for joint in root.findall("joint"):
        name = joint.get("name")
        if not name:
            raise ValueError(f"{label}: a <joint> has no name")
        if not joint.get("type"):
            raise ValueError(f"{label}: joint '{name}' has no type")
        for tag in ("parent", "child"):
            el = joint.find(tag)
            if el is None or not el.get("link"):
                raise ValueError(f"{label}: joint '{name}' has no <{tag} link=...>")
        where = f"joint '{name}'"
        _check_numbers(joint.find("origin"), ("xyz", "rpy"), 3, f"{where} <origin>", label)
        _check_numbers(joint.find("axis"), ("xyz",), 3, f"{where} <axis>", label)
        limits = ("lower", "upper", "effort", "velocity")
        _check_numbers(joint.find("limit"), limits, 1, f"{where} <limit>", label)


def _parse_yourdfpy(data: bytes, label: str):
    """The yourdfpy robot description (links, joints), meshes and scene graph off."""
    # yourdfpy silently "recovers" broken XML (dropping what it cannot read), so the XML is
    # checked first with the standard library
    try:
        root = ET.fromstring(data)
    except ET.ParseError as err:
        raise ValueError(f"{label}: broken XML ({err})") from err
    _check_xml(root, label)
    try:
        import yourdfpy
    except ImportError as err:
        raise ImportError(
            "reading a URDF needs the yourdfpy parser: pip install 'jaxkin[urdf]'"
        ) from err
    try:
        urdf = yourdfpy.URDF.load(
            io.BytesIO(data),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as err:  # what the checks above did not foresee
        raise ValueError(f"{label}: not a valid URDF ({type(err).__name__}: {err})") from err
    return urdf.robot


def _finite(x, label: str, what: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{label}: {what} must be finite, got {arr.tolist()}")
    return arr


def _origin(joint, label: str) -> np.ndarray:
    if joint.origin is None:
        return np.eye(4)
    return _finite(joint.origin, label, f"joint '{joint.name}' <origin>")


class _Tree(NamedTuple):
    links: dict  # name -> yourdfpy Link
    joints: dict  # name -> yourdfpy Joint
    parent_joint: dict  # link name -> joint
    child_joints: dict  # link name -> [joints]


def _tree(robot, label: str) -> _Tree:
    """Index the links and joints; raise on duplicates, undeclared links, loops."""
    links, joints = {}, {}
    for link in robot.links:
        if link.name in links:
            raise ValueError(f"{label}: link '{link.name}' is declared twice")
        links[link.name] = link
    if not links:
        raise ValueError(f"{label}: the URDF declares no <link>")
    parent_joint, child_joints = {}, {name: [] for name in links}
    for joint in robot.joints:
        if joint.name in joints:
            raise ValueError(f"{label}: joint '{joint.name}' is declared twice")
        joints[joint.name] = joint
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in links:
                raise ValueError(
                    f"{label}: joint '{joint.name}' names {role} link '{link}', "
                    "which is not declared"
                )
        if joint.child in parent_joint:
            raise ValueError(
                f"{label}: link '{joint.child}' has two parent joints, "
                f"'{parent_joint[joint.child].name}' and '{joint.name}' "
                "(a kinematic loop or a second parent; a URDF must be a tree)"
            )
        parent_joint[joint.child] = joint
        child_joints[joint.parent].append(joint)
    # every link must reach a root by walking up; a cycle never does
    reaches_root: set[str] = set()
    for start in links:
        seen: list[str] = []
        link = start
        while link in parent_joint and link not in reaches_root:
            if link in seen:
                cycle = seen[seen.index(link) :]
                raise ValueError(f"{label}: kinematic loop through links {cycle}")
            seen.append(link)
            link = parent_joint[link].parent
        reaches_root.update(seen)
    return _Tree(links, joints, parent_joint, child_joints)


def _default_base(tree: _Tree, label: str) -> str:
    roots = [name for name in tree.links if name not in tree.parent_joint]
    if len(roots) != 1:
        raise ValueError(f"{label}: several root links {roots}; pass base_link=")
    return roots[0]


def _subtree(tree: _Tree, base: str) -> list[tuple[str, object]]:
    """(link, joint leading to it) for every link below ``base``, parents before children."""
    out, stack = [], [base]
    while stack:
        link = stack.pop()
        for joint in reversed(tree.child_joints[link]):
            out.append((joint.child, joint))
            stack.append(joint.child)
    return out


def _default_tip(tree: _Tree, base: str, label: str) -> str:
    """The unique leaf below ``base`` whose path from it crosses a non-fixed joint."""
    moving = {base: False}
    for link, joint in _subtree(tree, base):
        moving[link] = moving[joint.parent] or joint.type != "fixed"
    leaves = [k for k in tree.links if moving.get(k) and not tree.child_joints[k]]
    if not leaves:
        raise ValueError(f"{label}: no actuated joint below base_link '{base}'")
    if len(leaves) > 1:
        raise ValueError(
            f"{label}: several tip links below base_link '{base}': {leaves}; pass tip_link="
        )
    return leaves[0]


def _check_link(tree: _Tree, role: str, link: str, label: str) -> None:
    if link not in tree.links:
        names = list(tree.links)
        shown = names if len(names) <= 12 else names[:12] + ["..."]
        raise ValueError(f"{label}: {role} '{link}' is not a link of the URDF (links: {shown})")


def _path(tree: _Tree, base: str, tip: str, label: str) -> list:
    """The joints from ``base`` down to ``tip``, in order."""
    path, link = [], tip
    while link != base:
        if link not in tree.parent_joint:
            raise ValueError(f"{label}: tip_link '{tip}' is not below base_link '{base}'")
        joint = tree.parent_joint[link]
        path.append(joint)
        link = joint.parent
    return path[::-1]


def _limits(joint, label: str, continuous_range: float) -> tuple[float, float, float, float]:
    """(q_min, q_max, qd_max, tau_max) of an actuated joint, checked."""
    where = f"{label}: joint '{joint.name}' ({joint.type})"
    lim = joint.limit
    if lim is None:
        raise ValueError(f"{where} has no <limit> (an actuated joint needs effort and velocity)")
    for attr in ("effort", "velocity") + (() if joint.type == "continuous" else ("lower", "upper")):
        if getattr(lim, attr) is None:
            raise ValueError(f"{where}: <limit> has no '{attr}'")
    values = {a: getattr(lim, a) for a in ("lower", "upper", "effort", "velocity")}
    for attr, v in values.items():
        if v is not None and not math.isfinite(v):
            raise ValueError(f"{where}: <limit> {attr} must be finite, got {v}")
    for attr in ("effort", "velocity"):
        if not values[attr] > 0:
            raise ValueError(f"{where}: <limit> {attr} must be > 0, got {values[attr]}")
    if joint.type == "continuous":
        lo, hi = -continuous_range, continuous_range
    else:
        lo, hi = values["lower"], values["upper"]
        if not lo < hi:
            raise ValueError(f"{where}: <limit> lower must be < upper, got {lo} and {hi}")
    return lo, hi, values["velocity"], values["effort"]


def _axis(joint, label: str) -> np.ndarray:
    a = _finite(joint.axis, label, f"joint '{joint.name}' <axis>")
    norm = float(np.linalg.norm(a)) if a.shape == (3,) else 0.0
    if not norm > 1e-12:
        raise ValueError(f"{label}: joint '{joint.name}' ({joint.type}) has a zero <axis> {a}")
    return a / norm


def _link_inertial(link, label: str) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(mass, pose of the inertial frame in the link frame, inertia), or None without one."""
    inertial = link.inertial
    if inertial is None:
        return None
    where = f"link '{link.name}' <inertial>"
    mass = 0.0 if inertial.mass is None else float(inertial.mass)
    origin = np.eye(4) if inertial.origin is None else inertial.origin
    inertia = np.zeros((3, 3)) if inertial.inertia is None else inertial.inertia
    mass = float(_finite(mass, label, f"{where} mass"))
    origin = _finite(origin, label, f"{where} origin")
    inertia = _finite(inertia, label, f"{where} inertia")
    if mass < 0:
        raise ValueError(f"{label}: {where} mass must be >= 0, got {mass}")
    if np.min(np.linalg.eigvalsh(inertia)) < -1e-9:
        raise ValueError(
            f"{label}: {where} inertia must be positive semi-definite, eigenvalues "
            f"{np.linalg.eigvalsh(inertia).tolist()}"
        )
    return mass, origin, inertia


def _combine(parts: list[tuple[float, np.ndarray, np.ndarray]]):
    """Total mass, centre of mass and inertia about it of (mass, com, inertia) parts."""
    if not parts:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    m = sum(p[0] for p in parts)
    com = sum(p[0] * p[1] for p in parts) / m if m > 0 else np.zeros(3)
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in parts:
        d = ci - com
        inertia += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return m, com, 0.5 * (inertia + inertia.T)


def _readonly(x) -> np.ndarray:
    arr = np.array(x, dtype=np.float64)
    arr.setflags(write=False)
    return arr


def _chain_geometry(path: list, label: str, continuous_range: float):
    """(T_links (n+1, 4, 4), joint types, [(q_min, q_max, qd_max, tau_max)]) of the joints on
    ``path``: fixed joints folded, each joint frame turned so that its axis is z."""
    T_links, types, limits = [], [], []
    F, R_prev = np.eye(4), None  # F: fixed joints since the last actuated one
    for joint in path:
        where = f"{label}: joint '{joint.name}'"
        O = _origin(joint, label)
        if joint.type == "fixed":
            F = F @ O
            continue
        if joint.type in _UNSUPPORTED:
            raise ValueError(f"{where} is {joint.type}: only revolute, continuous, prismatic")
        if joint.type not in _ACTUATED:
            raise ValueError(f"{where} has unknown type {joint.type!r}")
        if joint.mimic is not None:
            raise ValueError(
                f"{where} ({joint.type}) mimics '{joint.mimic.joint}': mimic joints on the "
                "chain are not supported"
            )
        R = _pose(_rotation_z_to(_axis(joint, label)))
        T = F @ O @ R
        T_links.append(T if R_prev is None else R_prev.T @ T)
        limits.append(_limits(joint, label, continuous_range))
        types.append("prismatic" if joint.type == "prismatic" else "revolute")
        F, R_prev = np.eye(4), R
    T_links.append(R_prev.T @ F)
    return np.stack(T_links), tuple(types), limits


def _chain_inertials(tree: _Tree, base: str, chain: list, T_links: np.ndarray, label: str):
    """[(mass, com, inertia)] of links 1..n in frames 1..n: every URDF link below ``base``,
    posed at q = 0, added to the chain link it moves with (none: the fixed base, ignored)."""
    index = {j.name: i + 1 for i, j in enumerate(chain)}
    frames = [T_links[0]]  # frames 0..n at q = 0
    for T in T_links[1:]:
        frames.append(frames[-1] @ T)
    pose, body = {base: np.eye(4)}, {base: 0}
    parts: list[list] = [[] for _ in chain]
    for link, joint in _subtree(tree, base):
        pose[link] = pose[joint.parent] @ _origin(joint, label)
        body[link] = k = index.get(joint.name, body[joint.parent])
        if joint.name not in index and joint.mimic is not None and joint.mimic.joint in index:
            raise ValueError(
                f"{label}: joint '{joint.name}' mimics chain joint '{joint.mimic.joint}': its "
                "links would move relative to their chain link; not supported"
            )
        inertial = _link_inertial(tree.links[link], label) if k > 0 else None
        if inertial is None:
            continue
        mass, T_link_inertial, inertia = inertial
        T = _inverse(frames[k]) @ pose[link] @ T_link_inertial
        parts[k - 1].append((mass, T[:3, 3], T[:3, :3] @ inertia @ T[:3, :3].T))
    return [_combine(p) for p in parts]


def parse_urdf(
    source,
    base_link: str | None = None,
    tip_link: str | None = None,
    *,
    continuous_range: float = 2 * math.pi,
) -> ChainSpec:
    """The serial chain from ``base_link`` to ``tip_link`` of a URDF, in jaxkin's chain form.

    The chain is the actuated joints on the path from the base link down to the tip link, in
    order. Fixed joints on the path fold into the neighbouring ``T_links``; each joint frame is
    turned so that its axis is z (canonical form); each link's inertial collects the URDF
    links that move with that joint and no later one (fixed descendants and off-chain
    subtrees, their joints held at zero). Links before the first joint are the fixed base and
    are ignored.

    Args:
        source: path of a ``.urdf`` file, or the URDF XML itself as a string.
        base_link: the link the chain starts from (default: the URDF's root link).
        tip_link: the flange link the chain ends at (default: the one leaf link below the base
            reached through a non-fixed joint; an error lists the candidates when there are
            several).
        continuous_range: continuous joints become revolute joints with limits ±this [rad].
    Returns:
        A :class:`ChainSpec`.
    Raises:
        ValueError: one line naming the file and the link or joint: broken XML, a missing or
            undeclared link, a tip not below the base, a loop or a second parent, no actuated
            joint, a floating/planar or mimic joint on the chain (or a joint outside it that
            mimics one on it), an unknown joint type, a zero axis, a missing limit/effort/
            velocity, non-finite numbers, a negative mass or an indefinite inertia.
        FileNotFoundError: ``source`` is neither XML nor an existing file.
        ImportError: yourdfpy is not installed.
    """
    try:
        ok = 0 < float(continuous_range) < math.inf
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"continuous_range must be positive and finite, got {continuous_range!r}")
    continuous_range = float(continuous_range)
    data, label = _read_source(source)
    robot = _parse_yourdfpy(data, label)
    tree = _tree(robot, label)
    base = _default_base(tree, label) if base_link is None else base_link
    _check_link(tree, "base_link", base, label)
    tip = _default_tip(tree, base, label) if tip_link is None else tip_link
    _check_link(tree, "tip_link", tip, label)
    path = _path(tree, base, tip, label)

    chain = [j for j in path if j.type != "fixed"]
    if not chain:
        raise ValueError(f"{label}: no actuated joint between '{base}' and '{tip}'")
    T_links, types, limits = _chain_geometry(path, label, continuous_range)
    combined = _chain_inertials(tree, base, chain, T_links, label)
    lo, hi, qd, tau = (np.array(x) for x in zip(*limits, strict=True))
    return ChainSpec(
        T_links=_readonly(T_links),
        joint_types=types,
        q_min=_readonly(lo),
        q_max=_readonly(hi),
        qd_max=_readonly(qd),
        tau_max=_readonly(tau),
        link_mass=_readonly([c[0] for c in combined]),
        link_com=_readonly([c[1] for c in combined]),
        link_inertia=_readonly([c[2] for c in combined]),
        joint_names=tuple(j.name for j in chain),
        name=robot.name,
    )


def load_urdf(
    source,
    base_link: str | None = None,
    tip_link: str | None = None,
    *,
    T_flange_tool=None,
    payload_mass: float = 0.0,
    payload_com=None,
    continuous_range: float = 2 * math.pi,
    name: str | None = None,
    dtype=None,
):
    """A :class:`~jaxkin.robot.Robot` for the serial chain ``base_link → tip_link`` of a URDF.

    See :func:`parse_urdf` for the chain, its defaults and its errors. The tip link's frame is
    the flange (frame n).

    Args:
        source: path of a ``.urdf`` file, or the URDF XML itself as a string.
        base_link, tip_link: the chain's ends (defaults: the root link; the one leaf link).
        T_flange_tool: ``(4, 4)`` tool frame in the tip link's frame (default identity).
        payload_mass: payload rigidly attached at the tool [kg].
        payload_com: ``(3,)`` payload centre of mass in the tool frame [m] (default origin).
        continuous_range: continuous joints get limits ±this [rad] (default 2π).
        name: the robot's name (default the URDF's robot name).
        dtype: float32 or float64 (default: JAX's default float dtype).
    Returns:
        A validated ``Robot`` with ``robot.joint_names`` the URDF joint names.
    """
    from jaxkin.robot import make_chain

    spec = parse_urdf(source, base_link, tip_link, continuous_range=continuous_range)
    fields = spec._asdict()
    if name is not None:
        fields["name"] = name
    return make_chain(
        **fields,
        T_flange_tool=T_flange_tool,
        payload_mass=payload_mass,
        payload_com=payload_com,
        dtype=dtype,
    )


# ---------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------


def _num(x) -> str:
    return repr(float(x))


def _nums(xs: Sequence) -> str:
    return " ".join(_num(x) for x in xs)


def _origin_element(parent: ET.Element, T: np.ndarray) -> None:
    ET.SubElement(parent, "origin", xyz=_nums(T[:3, 3]), rpy=_nums(rpy_from_rotation(T[:3, :3])))


def _inertial_element(parent: ET.Element, T_link_com: np.ndarray, mass, inertia) -> None:
    el = ET.SubElement(parent, "inertial")
    _origin_element(el, T_link_com)
    ET.SubElement(el, "mass", value=_num(mass))
    I = np.asarray(inertia, dtype=np.float64)
    ET.SubElement(
        el,
        "inertia",
        ixx=_num(I[0, 0]),
        ixy=_num(I[0, 1]),
        ixz=_num(I[0, 2]),
        iyy=_num(I[1, 1]),
        iyz=_num(I[1, 2]),
        izz=_num(I[2, 2]),
    )


def _chain_fields(robot) -> dict:
    """The arrays of a Robot (or a ChainSpec) that a URDF holds, as float64 NumPy."""
    get = {k: getattr(robot, k) for k in ChainSpec._fields}
    arrays = {
        k: np.asarray(v, dtype=np.float64)
        for k, v in get.items()
        if k not in ("joint_types", "joint_names", "name")
    }
    n = arrays["T_links"].shape[0] - 1
    arrays["joint_types"] = tuple(get["joint_types"])
    names = get["joint_names"]
    arrays["joint_names"] = tuple(names) if names else tuple(f"joint{i + 1}" for i in range(n))
    arrays["name"] = str(get["name"])
    tool = getattr(robot, "T_flange_tool", None)
    arrays["T_flange_tool"] = np.eye(4) if tool is None else np.asarray(tool, np.float64)
    arrays["payload_mass"] = float(np.asarray(getattr(robot, "payload_mass", 0.0)))
    com = getattr(robot, "payload_com", None)
    arrays["payload_com"] = np.zeros(3) if com is None else np.asarray(com, np.float64)
    return arrays


def write_urdf(robot, path) -> None:
    """Write a chain robot as a URDF file (atomically: a temporary file, then a rename).

    Links ``base_link``, ``link1`` … ``link<n>``, ``flange``, ``tool``: link i's frame is
    ``frame_{i-1} · M_i(q_i)`` (it moves with joint i), joint i's origin is ``T_links[i-1]``
    and its axis ``0 0 1``; the fixed joint ``flange_joint`` places the flange (frame n) at
    ``T_links[n]``, the fixed joint ``tool_joint`` the tool at ``T_flange_tool``. Link i's
    inertial is written in the frame of link i, rotated to frame i's axes; a payload becomes
    a point mass on the tool link (read back, it folds into link n). Revolute joints carry
    their limits as type ``revolute``, prismatic ones as ``prismatic``.

    Args:
        robot: a chain :class:`~jaxkin.robot.Robot` (or a :class:`ChainSpec`).
        path: the file to write [str or path-like].
    """
    f = _chain_fields(robot)
    T_links, n = f["T_links"], f["T_links"].shape[0] - 1
    root = ET.Element("robot", name=f["name"])
    root.append(ET.Comment(" written by jaxkin.urdf.write_urdf "))
    ET.SubElement(root, "link", name="base_link")
    parent = "base_link"
    for i in range(n):
        link = ET.SubElement(root, "link", name=f"link{i + 1}")
        if f["link_mass"][i] > 0 or np.any(f["link_inertia"][i]):
            T_link_com = T_links[i + 1] @ _pose(p=f["link_com"][i])
            _inertial_element(link, T_link_com, f["link_mass"][i], f["link_inertia"][i])
        joint = ET.SubElement(root, "joint", name=f["joint_names"][i], type=f["joint_types"][i])
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=f"link{i + 1}")
        _origin_element(joint, T_links[i])
        ET.SubElement(joint, "axis", xyz="0 0 1")
        ET.SubElement(
            joint,
            "limit",
            lower=_num(f["q_min"][i]),
            upper=_num(f["q_max"][i]),
            effort=_num(f["tau_max"][i]),
            velocity=_num(f["qd_max"][i]),
        )
        parent = f"link{i + 1}"
    ET.SubElement(root, "link", name="flange")
    tool = ET.SubElement(root, "link", name="tool")
    if f["payload_mass"] > 0:
        _inertial_element(tool, _pose(p=f["payload_com"]), f["payload_mass"], np.zeros((3, 3)))
    for jname, jparent, jchild, T in (
        ("flange_joint", parent, "flange", T_links[n]),
        ("tool_joint", "flange", "tool", f["T_flange_tool"]),
    ):
        joint = ET.SubElement(root, "joint", name=jname, type="fixed")
        ET.SubElement(joint, "parent", link=jparent)
        ET.SubElement(joint, "child", link=jchild)
        _origin_element(joint, T)
    ET.indent(root)
    text = ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=".urdf")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
