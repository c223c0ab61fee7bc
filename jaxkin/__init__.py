"""jaxkin: differentiable, batched robot kinematics in JAX.

The scene-free library — arrays in, arrays out, no files, no plotting. Layers, bottom-up (each
imports only the ones below it): ``lie`` and ``angles`` → ``robot`` → ``kinematics`` →
``inverse`` (IK) → ``dynamics`` → ``limits``, ``clearance``, ``trajectory`` → ``singularity``;
``sharding`` runs sweeps across devices.

* robots: :func:`ur3e`, :func:`ur5e`, :func:`ur10e`, :func:`ur16e`, :func:`make_robot` (a DH
  table), :func:`make_chain` (any serial chain), :class:`Robot`; from a URDF
  :func:`load_urdf` (and :func:`parse_urdf`, :func:`write_urdf`); the shipped URDF arms
  :func:`panda`, :func:`xarm7`, :func:`ur5`, :func:`kinova_j2s6s200` (:mod:`jaxkin.models`);
* kinematics: :func:`fk`, :func:`fk_frames`, :func:`jacobian`, :func:`manipulability`, ...;
* inverse kinematics: :func:`ik` (Levenberg–Marquardt), :func:`ik_analytic` (the UR closed
  form), :func:`ik_path`, :class:`IKConfig`, :class:`IKResult`, :class:`PathResult`;
* dynamics: :func:`inverse_dynamics`, :func:`mass_matrix`, :func:`gravity_torques`, ...;
* modules: :mod:`jaxkin.lie`, :mod:`jaxkin.angles`, :mod:`jaxkin.trajectory`,
  :mod:`jaxkin.limits`, :mod:`jaxkin.clearance`, :mod:`jaxkin.singularity`,
  :mod:`jaxkin.sharding`.

The painting job built on it is :mod:`jaxkin.painting` (scene, task, plan, verify, placement);
the ``jaxkin`` command and its studies (files, figures, reports) are :mod:`jaxkin.studies`.
"""

from jaxkin import angles as angles
from jaxkin import clearance as clearance
from jaxkin import lie as lie
from jaxkin import limits as limits
from jaxkin import models as models
from jaxkin import sharding as sharding
from jaxkin import singularity as singularity
from jaxkin import trajectory as trajectory
from jaxkin.dynamics import bias_torques as bias_torques
from jaxkin.dynamics import forward_dynamics as forward_dynamics
from jaxkin.dynamics import gravity_torques as gravity_torques
from jaxkin.dynamics import inverse_dynamics as inverse_dynamics
from jaxkin.dynamics import mass_matrix as mass_matrix
from jaxkin.inverse import BRANCH_LABELS as BRANCH_LABELS
from jaxkin.inverse import IKConfig as IKConfig
from jaxkin.inverse import IKResult as IKResult
from jaxkin.inverse import PathResult as PathResult
from jaxkin.inverse import branch_index as branch_index
from jaxkin.inverse import ik as ik
from jaxkin.inverse import ik_analytic as ik_analytic
from jaxkin.inverse import ik_analytic_branch as ik_analytic_branch
from jaxkin.inverse import ik_path as ik_path
from jaxkin.kinematics import fk as fk
from jaxkin.kinematics import fk_and_jacobian as fk_and_jacobian
from jaxkin.kinematics import fk_frames as fk_frames
from jaxkin.kinematics import fk_points as fk_points
from jaxkin.kinematics import fk_reference as fk_reference
from jaxkin.kinematics import jacobian as jacobian
from jaxkin.kinematics import jacobian_autodiff as jacobian_autodiff
from jaxkin.kinematics import jacobian_det as jacobian_det
from jaxkin.kinematics import manipulability as manipulability
from jaxkin.kinematics import singular_values as singular_values
from jaxkin.models import URDF_PRESETS as URDF_PRESETS
from jaxkin.models import kinova_j2s6s200 as kinova_j2s6s200
from jaxkin.models import panda as panda
from jaxkin.models import ur5 as ur5
from jaxkin.models import xarm7 as xarm7
from jaxkin.models.ur import PRESETS as PRESETS
from jaxkin.models.ur import simplified_mass_model as simplified_mass_model
from jaxkin.models.ur import ur3e as ur3e
from jaxkin.models.ur import ur5e as ur5e
from jaxkin.models.ur import ur10e as ur10e
from jaxkin.models.ur import ur16e as ur16e
from jaxkin.robot import Robot as Robot
from jaxkin.robot import make_chain as make_chain
from jaxkin.robot import make_robot as make_robot
from jaxkin.urdf import load_urdf as load_urdf
from jaxkin.urdf import parse_urdf as parse_urdf
from jaxkin.urdf import write_urdf as write_urdf

__version__ = "0.1.0"

__all__ = [
    "BRANCH_LABELS",
    "PRESETS",
    "IKConfig",
    "IKResult",
    "PathResult",
    "URDF_PRESETS",
    "Robot",
    "angles",
    "bias_torques",
    "branch_index",
    "clearance",
    "fk",
    "fk_and_jacobian",
    "fk_frames",
    "fk_points",
    "fk_reference",
    "forward_dynamics",
    "gravity_torques",
    "ik",
    "ik_analytic",
    "ik_analytic_branch",
    "ik_path",
    "inverse_dynamics",
    "jacobian",
    "jacobian_autodiff",
    "jacobian_det",
    "kinova_j2s6s200",
    "lie",
    "limits",
    "load_urdf",
    "make_chain",
    "make_robot",
    "manipulability",
    "mass_matrix",
    "models",
    "panda",
    "parse_urdf",
    "sharding",
    "simplified_mass_model",
    "singular_values",
    "singularity",
    "trajectory",
    "ur3e",
    "ur5",
    "ur5e",
    "ur10e",
    "ur16e",
    "write_urdf",
    "xarm7",
]
