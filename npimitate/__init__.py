"""npimitate: nonparametric policies by imitation for a simulated humanoid.

The library follows Grimes & Rao, "Learning Nonparametric Policies by Imitation" (IROS 2008):
a human demonstration becomes a latent teacher path, an inference-based planner finds stable action
plans for a few object masses, and a Gaussian-process policy learned from their histories lifts
objects of unseen mass in closed loop.

Subpackages: ``npimitate.sim`` (MuJoCo robot and task), ``npimitate.models`` (NumPyro models),
``npimitate.inference`` (MAP / SVI / NUTS, planning loop, diagnostics).
"""

from __future__ import annotations

import os

# XLA:CPU in jaxlib 0.10.2 intermittently deadlocks (every thread idle, the caller blocked forever)
# in jitted scans over Cholesky factorisations and triangular solves -- the GP models' inner loop --
# when its concurrency-optimised scheduler is on. Turning that scheduler off costs nothing
# measurable here and removes the hang. Set before JAX starts its CPU backend; a user's own
# XLA_FLAGS are kept.
_XLA_FIX = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
if "xla_cpu_enable_concurrency_optimized_scheduler" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_XLA_FIX}".strip()

import jax  # noqa: E402

# Gaussian-process algebra (Cholesky factors of kernel matrices) needs float64; all models and
# tests are written for it.
jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

__all__ = ["__version__"]
