"""JAX PRNG keys for the steps that also draw with NumPy (exploration, perturbations)."""

from __future__ import annotations

import jax
import numpy as np


def numpy_generator(key: jax.Array) -> np.random.Generator:
    """A NumPy generator seeded by the bits of the JAX PRNG ``key``: the same key, the same
    draws, and keys split apart give independent streams."""
    return np.random.default_rng(np.asarray(jax.random.key_data(key)).ravel().tolist())


def numpy_seed(key: jax.Array) -> int:
    """One 32-bit NumPy seed drawn from ``key``, for a function that takes an integer seed."""
    return int(jax.random.bits(key, dtype=np.uint32))
