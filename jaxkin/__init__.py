"""jaxkin: differentiable, batched robot kinematics in JAX.

Layers, bottom-up (each imports only the ones below it): ``lie`` → ``robot`` →
``kinematics`` → ``ik`` → ``trajectory`` / ``dynamics`` → ``task`` → ``placement`` /
``singularity``; ``sharding`` runs sweeps across devices. ``viz``, ``cli`` and ``studies``
(I/O, figures, reports) sit on top and are never imported by the library.
"""

from jaxkin.kinematics import (
    fk,
    fk_and_jacobian,
    fk_frames,
    jacobian,
    jacobian_autodiff,
    jacobian_det,
    manipulability,
    singular_values,
)
from jaxkin.robot import PRESETS, Robot, make_robot, simplified_mass_model, ur3e, ur5e, ur10e, ur16e

__version__ = "0.1.0"

__all__ = [
    "PRESETS",
    "Robot",
    "fk",
    "fk_and_jacobian",
    "fk_frames",
    "jacobian",
    "jacobian_autodiff",
    "jacobian_det",
    "make_robot",
    "manipulability",
    "simplified_mass_model",
    "singular_values",
    "ur3e",
    "ur5e",
    "ur10e",
    "ur16e",
]
