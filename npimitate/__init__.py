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
# in jitted, vmapped or scanned Cholesky factorisations and triangular solves -- the inner loop of
# every GP here -- when its intra-op thread pool has more than one thread (seen on 2-core machines
# in most runs of a small vmapped-Cholesky script; never with one thread). The pool is sized from
# the CPUs the process may use when the CPU backend starts, so the backend is started while the
# process is pinned to one CPU and the affinity is then restored: JAX computes on one thread,
# MuJoCo's rollouts still use every core. The concurrency-optimised scheduler, a second trigger of
# the same hang, is off too. A user's own XLA_FLAGS are kept. This is the only place that sets XLA
# flags: they change floating-point results, and the planner's loop amplifies such differences
# into different plans (a benchmark that also turned off the multithreaded Eigen pool planned
# 1.0 kg differently from `npimitate plan`), so every entry point must see the same flags.
_XLA_FIX = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
if "xla_cpu_enable_concurrency_optimized_scheduler" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_XLA_FIX}".strip()

import jax  # noqa: E402

# Gaussian-process algebra (Cholesky factors of kernel matrices) needs float64; all models and
# tests are written for it.
jax.config.update("jax_enable_x64", True)


def _start_cpu_backend_on_one_thread() -> None:
    if not hasattr(os, "sched_getaffinity"):
        return
    cpus = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, {min(cpus)})
        jax.devices("cpu")
    except RuntimeError:  # no CPU backend in this configuration (JAX_PLATFORMS excludes it)
        pass
    finally:
        os.sched_setaffinity(0, cpus)


_start_cpu_backend_on_one_thread()

__version__ = "0.1.0"

__all__ = ["__version__"]
