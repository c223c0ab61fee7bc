"""Inverse kinematics: the UR closed form, batched Levenberg–Marquardt, paths, implicit gradients.

Conventions are those of :mod:`jaxkin.kinematics`: targets are tool poses ``(..., 4, 4)`` in the
world, the base placement is the separate argument ``T_world_base`` (``(4, 4)`` or broadcastable
``(..., 4, 4)``), joint angles ``(..., 6)`` [rad], errors in metres and radians.

* :mod:`~jaxkin.inverse.closed_form` — :func:`ik_analytic`, every closed-form solution of the UR
  family (non-spherical wrist, up to 8) with a validity mask; :func:`ik_analytic_branch`, one of
  the eight from the same derivation; :func:`branch_index`, :data:`BRANCH_LABELS`;
* :mod:`~jaxkin.inverse.lm` — :func:`ik`, Levenberg–Marquardt over any batch (and an optional
  seed axis), full pose (``mode="pose"``) or position + tool z-axis (``mode="axis"``, the spin
  about the nozzle free), hard joint limits, per-element stopping, best-seed selection, and
  gradients of the solution by the implicit function theorem; :class:`IKConfig`,
  :class:`IKResult`;
* :mod:`~jaxkin.inverse.path` — :func:`ik_path`, an ordered sequence of targets as one
  consistent, unwrapped joint path; :class:`PathResult`.

What each does with bad values (eagerly, under ``jit``, under ``jvp``/``grad``) is the
"Inverse kinematics" section of ``docs/failure-contract.md``.
"""

from jaxkin.inverse.closed_form import BRANCH_LABELS as BRANCH_LABELS
from jaxkin.inverse.closed_form import branch_index as branch_index
from jaxkin.inverse.closed_form import ik_analytic as ik_analytic
from jaxkin.inverse.closed_form import ik_analytic_branch as ik_analytic_branch
from jaxkin.inverse.lm import IKConfig as IKConfig
from jaxkin.inverse.lm import IKResult as IKResult
from jaxkin.inverse.lm import ik as ik
from jaxkin.inverse.path import PathResult as PathResult
from jaxkin.inverse.path import ik_path as ik_path

__all__ = [
    "BRANCH_LABELS",
    "IKConfig",
    "IKResult",
    "PathResult",
    "branch_index",
    "ik",
    "ik_analytic",
    "ik_analytic_branch",
    "ik_path",
]
