"""npimitate: nonparametric policies by imitation for a simulated humanoid.

The library follows Grimes & Rao, "Learning Nonparametric Policies by Imitation" (IROS 2008):
a human demonstration becomes a latent teacher path, an inference-based planner finds stable action
plans for a few object masses, and a Gaussian-process policy learned from their histories lifts
objects of unseen mass in closed loop.

Subpackages: ``npimitate.sim`` (MuJoCo robot and task), ``npimitate.models`` (NumPyro models),
``npimitate.inference`` (MAP / SVI / NUTS, planning loop, diagnostics). Call
``npimitate.configure()`` before the first JAX computation: it switches JAX to the 64-bit floats
every model here is written for (``npimitate.runtime``). Importing the package changes nothing.
"""

from __future__ import annotations

from npimitate.runtime import configure

__version__ = "0.1.0"

__all__ = ["__version__", "configure"]
