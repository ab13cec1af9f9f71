"""npimitate: nonparametric policies by imitation for a simulated humanoid.

The library follows Grimes & Rao, "Learning Nonparametric Policies by Imitation" (IROS 2008):
a human demonstration becomes a latent teacher path, an inference-based planner finds stable action
plans for a few object masses, and a Gaussian-process policy learned from their histories lifts
objects of unseen mass in closed loop.

Subpackages: ``npimitate.sim`` (MuJoCo robot and task), ``npimitate.models`` (NumPyro models),
``npimitate.inference`` (MAP / SVI / NUTS, planning loop, diagnostics). Call
``npimitate.configure()`` before the first JAX computation (``npimitate.runtime``).
"""

from __future__ import annotations

import jax

from npimitate.runtime import configure

# Gaussian-process algebra (Cholesky factors of kernel matrices) needs float64; every model here
# is written for it.
jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

__all__ = ["__version__", "configure"]
