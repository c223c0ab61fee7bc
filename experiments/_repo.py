"""Lets the experiments run from a clone without installing jaxkin; names their output folder.

Importing it puts the repository root first on ``sys.path`` (so ``import jaxkin`` finds this
clone) and defines :data:`OUT`, the git-ignored folder ``experiments/out/`` where every script
writes its JSON and its figure, and :func:`environment`, the few facts each JSON records.
"""

from __future__ import annotations

import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

OUT = ROOT / "experiments" / "out"


def environment() -> dict:
    """Python, JAX and NumPy versions, the device and whether float64 is on."""
    import jax
    import numpy as np

    return dict(
        python=platform.python_version(),
        jax=jax.__version__,
        numpy=np.__version__,
        device=str(jax.devices()[0]),
        x64=bool(jax.config.jax_enable_x64),
    )
