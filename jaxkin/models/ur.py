"""Universal Robots presets (e-Series): published DH tables, limits, masses and inertias.

Sources: Universal Robots, "DH parameters for calculations of kinematics and dynamics" (DH
table, masses, centres of mass in DH frames); joint limits and link inertias from Universal
Robots' ROS 2 description (config/<model>/joint_limits.yaml and physical_parameters.yaml,
whose inertias are given in URDF link frames and are rotated into the DH frames here).
Each preset is a standard-DH :class:`~jaxkin.robot.Robot` of ``family="ur"``, so the UR
fast paths (closed-form IK, factorised det J, singularity factors) apply.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from jaxkin.robot import _UR_ALPHA, Robot, make_robot

_TWO_PI = 2 * math.pi
# the elbow is physically limited to about ±π (the upper arm is in the way); the others ±2π
_UR_Q_MAX = (_TWO_PI, _TWO_PI, math.pi, _TWO_PI, _TWO_PI, _TWO_PI)

# rotation taking DH-frame coordinates to URDF-link-frame coordinates, per link
# (UR's description: shoulder and wrist 1 (x, -z, y); wrist 2 (x, z, -y); others identity)
_R_X_NEG = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # (x, y, z) -> (x, -z, y)
_R_X_POS = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # (x, y, z) -> (x, z, -y)
_R_DH_TO_URDF = (_R_X_NEG, np.eye(3), np.eye(3), _R_X_NEG, _R_X_POS, np.eye(3))


def _inertia(ixx, ixy, ixz, iyy, iyz, izz) -> np.ndarray:
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _urdf_to_dh_inertia(tensors) -> np.ndarray:
    return np.stack([R.T @ _inertia(*t) @ R for R, t in zip(_R_DH_TO_URDF, tensors, strict=True)])


def _cylinder_inertias(mass, d, a) -> np.ndarray:
    """Rough inertias (solid cylinders of radius 0.05 m along each link) where UR publishes none."""
    out = []
    for m, length in zip(mass, np.maximum(np.abs(a), np.abs(d)), strict=True):
        r = 0.05
        ixx = m * r * r / 2
        iyy = m * (3 * r * r + length * length) / 12
        out.append(np.diag([ixx, iyy, iyy]))
    return np.stack(out)


_UR_DATA = {
    "ur3e": dict(
        d=(0.15185, 0, 0, 0.13105, 0.08535, 0.0921),
        a=(0, -0.24355, -0.2132, 0, 0, 0),
        link_mass=(1.98, 3.4445, 1.437, 0.871, 0.805, 0.261),
        link_com=(
            (0, -0.02, 0),
            (0.13, 0, 0.1157),
            (0.05, 0, 0.0238),
            (0, 0, 0.01),
            (0, 0, 0.01),
            (0, 0, -0.02),
        ),
        tensors=(
            (0.0027657, 0.0000096, -0.0000149, 0.0021501, 0.0001873, 0.0025626),
            (0.0042623, -0.0000409, -0.0014960, 0.0460284, -0.0000129, 0.0448947),
            (0.0010511, 0.0, -0.0000331, 0.0113396, 0.0000022, 0.0110895),
            (0.0008174, -0.0000005, 0.0000021, 0.0006844, 0.0000617, 0.0005497),
            (0.0006059, -0.0000006, -0.0000006, 0.0005837, -0.0000271, 0.0003831),
            (0.0001080, -0.0000001, -0.0000001, 0.0001086, -0.0000002, 0.0001371),
        ),
        qd_max=(math.pi, math.pi, math.pi, _TWO_PI, _TWO_PI, _TWO_PI),
        tau_max=(56, 56, 28, 12, 12, 12),
        payload=3.0,
    ),
    "ur5e": dict(
        d=(0.1625, 0, 0, 0.1333, 0.0997, 0.0996),
        a=(0, -0.425, -0.3922, 0, 0, 0),
        link_mass=(3.761, 8.058, 2.846, 1.37, 1.3, 0.365),
        link_com=(
            (0, -0.02561, 0.00193),
            (0.2125, 0, 0.11336),
            (0.15, 0, 0.0265),
            (0, -0.0018, 0.01634),
            (0, 0.0018, 0.01634),
            (0, 0, -0.001159),
        ),
        tensors=(
            (0.00700210, 0.00000073, -0.00001053, 0.00648091, 0.00049994, 0.00657286),
            (0.01505885, -0.00005400, 0.00000563, 0.33388086, -0.00000181, 0.33247207),
            (0.00399632, -0.00001365, 0.00137272, 0.07879254, -0.00000660, 0.07848510),
            (0.00165491, -0.00000282, -0.00000438, 0.00135962, 0.00010157, 0.00126279),
            (0.00135617, -0.00000274, 0.00000444, 0.00127827, -0.00005048, 0.00096614),
            (0.00018694, 0.00000006, -0.00000017, 0.00018908, -0.00000092, 0.00025756),
        ),
        qd_max=(math.pi,) * 6,
        tau_max=(150, 150, 150, 28, 28, 28),
        payload=5.0,
    ),
    "ur10e": dict(
        d=(0.1807, 0, 0, 0.17415, 0.11985, 0.11655),
        a=(0, -0.6127, -0.57155, 0, 0, 0),
        link_mass=(7.369, 13.051, 3.989, 2.1, 1.98, 0.615),
        link_com=(
            (0.021, -0.027, 0),
            (0.38, 0, 0.158),
            (0.24, 0, 0.068),
            (0, 0.007, 0.018),
            (0, 0.007, 0.018),
            (0, 0, -0.026),
        ),
        tensors=None,  # not published in a form we could verify: cylinder approximation
        qd_max=(2 * math.pi / 3, 2 * math.pi / 3, math.pi, math.pi, math.pi, math.pi),
        tau_max=(330, 330, 150, 56, 56, 56),
        payload=12.5,
    ),
    "ur16e": dict(
        d=(0.1807, 0, 0, 0.17415, 0.11985, 0.11655),
        a=(0, -0.4784, -0.36, 0, 0, 0),
        link_mass=(7.369, 10.45, 4.321, 2.18, 2.033, 0.907),
        link_com=(
            (0, -0.016, 0.030),
            (0.302, 0, 0.160),
            (0.194, 0, 0.065),
            (0, -0.009, 0.011),
            (0, 0.018, 0.012),
            (0, 0, -0.044),
        ),
        tensors=(
            (0.03351, 0.00002, -0.00001, 0.03374, 0.00374, 0.02100),
            (0.02796, -0.00010, -0.00720, 0.47558, 0.00003, 0.47635),
            (0.01091, 0.00006, 0.01012, 0.12060, 0.00001, 0.11714),
            (0.00609, -0.00001, 0.0, 0.00245, 0.00083, 0.00579),
            (0.00389, -0.00001, 0.0, 0.00219, -0.00045, 0.00363),
            (0.00117, 0.0, 0.0, 0.00118, 0.0, 0.00084),
        ),
        qd_max=(2 * math.pi / 3, 2 * math.pi / 3, math.pi, math.pi, math.pi, math.pi),
        tau_max=(330, 330, 150, 54, 54, 54),
        payload=16.0,
    ),
}

#: rated payload [kg] of each preset, for reports
RATED_PAYLOAD = {name: data["payload"] for name, data in _UR_DATA.items()}


def _ur_preset(name: str, *, T_flange_tool=None, payload_mass=0.0, payload_com=None, dtype=None):
    data = _UR_DATA[name]
    inertia = (
        _urdf_to_dh_inertia(data["tensors"])
        if data["tensors"] is not None
        else _cylinder_inertias(
            np.asarray(data["link_mass"]), np.asarray(data["d"]), np.asarray(data["a"])
        )
    )
    return make_robot(
        d=data["d"],
        a=data["a"],
        alpha=_UR_ALPHA,
        q_min=tuple(-x for x in _UR_Q_MAX),
        q_max=_UR_Q_MAX,
        qd_max=data["qd_max"],
        tau_max=data["tau_max"],
        link_mass=data["link_mass"],
        link_com=data["link_com"],
        link_inertia=inertia,
        T_flange_tool=T_flange_tool,
        payload_mass=payload_mass,
        payload_com=payload_com,
        name=name,
        family="ur",
        dtype=dtype,
    )


def _preset_doc(name: str) -> Callable[..., Robot]:
    def preset(*, T_flange_tool=None, payload_mass=0.0, payload_com=None, dtype=None) -> Robot:
        return _ur_preset(
            name,
            T_flange_tool=T_flange_tool,
            payload_mass=payload_mass,
            payload_com=payload_com,
            dtype=dtype,
        )

    preset.__name__ = name
    preset.__qualname__ = name
    preset.__doc__ = f"""Universal Robots {name.upper()}: published DH table, limits and inertias.

    Args:
        T_flange_tool: ``(4, 4)`` tool frame in the flange frame (default identity).
        payload_mass: payload at the tool [kg] (rated: {RATED_PAYLOAD[name]} kg).
        payload_com: ``(3,)`` payload centre of mass in the tool frame [m] (default origin).
        dtype: float32 or float64 (default: JAX's default float dtype).
    Returns:
        A validated :class:`Robot`.
    """
    return preset


ur3e = _preset_doc("ur3e")
ur5e = _preset_doc("ur5e")
ur10e = _preset_doc("ur10e")
ur16e = _preset_doc("ur16e")

PRESETS: dict[str, Callable[..., Robot]] = {
    "ur3e": ur3e,
    "ur5e": ur5e,
    "ur10e": ur10e,
    "ur16e": ur16e,
}


def simplified_mass_model(robot: Robot, link_mass: float | None = None) -> Robot:
    """The seed's mass model: equal link masses, each centre of mass halfway between joint origins.

    The centre of mass of link ``i`` is the midpoint of the origins of DH frames ``i-1`` and
    ``i``, which in frame ``i`` is ``½·Rx(α_i)ᵀ·(−a_i, 0, −d_i)`` (independent of θ_i).
    Inertias become zero (point masses).

    Args:
        robot: the model whose geometry is kept.
        link_mass: mass of every link [kg]; default the robot's total link mass / 6.
    """
    a = np.asarray(robot.a, np.float64)
    d = np.asarray(robot.d, np.float64)
    alpha = np.asarray(robot.alpha, np.float64)
    m = (
        float(np.sum(np.asarray(robot.link_mass))) / robot.n_joints
        if link_mass is None
        else float(link_mass)
    )
    # Rx(α)ᵀ · (−a, 0, −d) = (−a, −d·sin α, −d·cos α)
    com = 0.5 * np.stack([-a, -d * np.sin(alpha), -d * np.cos(alpha)], axis=-1)
    return robot.replace(
        link_mass=np.full(robot.n_joints, m),
        link_com=com,
        link_inertia=np.zeros((robot.n_joints, 3, 3)),
        dtype=robot.dtype,
    )
