"""npimitate: nonparametric policies by imitation for a simulated humanoid.

The library follows Grimes & Rao, "Learning Nonparametric Policies by Imitation" (IROS 2008):
a human demonstration becomes a latent teacher path, an inference-based planner finds stable action
plans for a few object masses, and a Gaussian-process policy learned from their histories lifts
objects of unseen mass in closed loop.

Subpackages: ``npimitate.sim`` (MuJoCo robot and task), ``npimitate.models`` (NumPyro models),
``npimitate.inference`` (MAP / SVI / NUTS, planning loop, diagnostics).
"""

from __future__ import annotations

import jax

# Gaussian-process algebra (Cholesky factors of kernel matrices) needs float64; all models and
# tests are written for it.
jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

__all__ = ["__version__"]
