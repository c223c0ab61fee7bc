"""Shipped arms: vendored URDFs (origins and licences in ``NOTICE`` beside them) and presets.

Each preset loads its URDF with :func:`jaxkin.urdf.load_urdf` between the links named in
:data:`ARMS`, so it needs the optional parser (``pip install 'jaxkin[urdf]'``).
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import resources
from typing import NamedTuple


class Arm(NamedTuple):
    """Where a shipped arm's chain is: URDF file (in this package) and its two ends."""

    file: str
    base_link: str
    tip_link: str
    description: str


#: name -> the shipped URDF and the chain a preset loads from it
ARMS: dict[str, Arm] = {
    "panda": Arm(
        "panda.urdf",
        "panda_link0",
        "panda_link8",
        "Franka Emika Panda (7 joints); tip panda_link8, the flange (hand and fingers, the "
        "fingers closed, count as part of link 7)",
    ),
    "xarm7": Arm(
        "xarm7.urdf",
        "link_base",
        "link_eef",
        "UFACTORY xArm7 (7 joints); tip link_eef, the flange (coincides with link7)",
    ),
    "ur5": Arm(
        "ur5_robot.urdf",
        "base_link",
        "tool0",
        "Universal Robots UR5, CB series (6 joints), ROS-Industrial description; base "
        "base_link (ROS convention: rotated by π about z from UR's DH base frame), tip tool0, "
        "the flange",
    ),
    "kinova_j2s6s200": Arm(
        "kinova_j2s6s200.urdf",
        "j2s6s200_link_base",
        "j2s6s200_end_effector",
        "Kinova Jaco Gen2 j2s6s200 (6 joints, spherical wrist; joints 1, 4, 6 continuous, "
        "limits ±2π); tip j2s6s200_end_effector (the two fixed fingers count as part of link 6)",
    ),
}


def urdf_path(name: str) -> str:
    """File system path of the shipped URDF of arm ``name`` (a key of :data:`ARMS`)."""
    if name not in ARMS:
        raise ValueError(f"arm must be one of {sorted(ARMS)}, got {name!r}")
    return str(resources.files("jaxkin.models").joinpath(ARMS[name].file))


def load_arm(name: str, *, T_flange_tool=None, payload_mass=0.0, payload_com=None, dtype=None):
    """The shipped arm ``name`` (a key of :data:`ARMS`) as a chain ``Robot``.

    Args:
        name: ``"panda"``, ``"xarm7"``, ``"ur5"`` or ``"kinova_j2s6s200"``.
        T_flange_tool: ``(4, 4)`` tool frame in the flange (tip link) frame (default identity).
        payload_mass: payload at the tool [kg].
        payload_com: ``(3,)`` payload centre of mass in the tool frame [m] (default origin).
        dtype: float32 or float64 (default: JAX's default float dtype).
    """
    from jaxkin.urdf import load_urdf

    arm = ARMS[name] if name in ARMS else None
    if arm is None:
        raise ValueError(f"arm must be one of {sorted(ARMS)}, got {name!r}")
    return load_urdf(
        urdf_path(name),
        arm.base_link,
        arm.tip_link,
        T_flange_tool=T_flange_tool,
        payload_mass=payload_mass,
        payload_com=payload_com,
        name=name,
        dtype=dtype,
    )


def _preset(name: str) -> Callable:
    def preset(*, T_flange_tool=None, payload_mass=0.0, payload_com=None, dtype=None):
        return load_arm(
            name,
            T_flange_tool=T_flange_tool,
            payload_mass=payload_mass,
            payload_com=payload_com,
            dtype=dtype,
        )

    arm = ARMS[name]
    preset.__name__ = preset.__qualname__ = name
    preset.__doc__ = f"""{arm.description}.

    Loaded from the shipped ``{arm.file}``, chain ``{arm.base_link}`` → ``{arm.tip_link}``.

    Args:
        T_flange_tool: ``(4, 4)`` tool frame in the ``{arm.tip_link}`` frame (default identity).
        payload_mass: payload at the tool [kg].
        payload_com: ``(3,)`` payload centre of mass in the tool frame [m] (default origin).
        dtype: float32 or float64 (default: JAX's default float dtype).
    Returns:
        A validated chain ``Robot``.
    """
    return preset


panda = _preset("panda")
xarm7 = _preset("xarm7")
ur5 = _preset("ur5")
kinova_j2s6s200 = _preset("kinova_j2s6s200")

#: name -> preset function of the shipped arms
URDF_PRESETS: dict[str, Callable] = {
    "panda": panda,
    "xarm7": xarm7,
    "ur5": ur5,
    "kinova_j2s6s200": kinova_j2s6s200,
}
