"""Test setup: float64 for the whole suite (float32 cases cast explicitly), set once at start."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
