"""How JAX runs here: 64-bit floats, the XLA flags and CPU-thread setting that keep it from
deadlocking, and the persistent compilation cache. ``configure()`` applies them; the command line
calls it when a command starts (not for ``--help``), the Gymnasium environment when it is made,
and scripts, notebooks and tests call it before their first JAX computation. Importing npimitate
changes none of JAX's settings.

Why 64-bit floats: the Gaussian-process algebra (Cholesky factors of kernel matrices) needs
them; every model here is written for them, and the inference entry points refuse to run
without them (``npimitate.inference.compiled.require_x64``).

Why the flags: XLA:CPU in jaxlib 0.10.2 intermittently deadlocks (every thread idle, the caller
blocked forever) in jitted, vmapped or scanned Cholesky factorisations and triangular solves, the
inner loop of every GP here, when its intra-op thread pool has more than one thread (seen on
2-core machines). The pool is sized from the CPUs the process may use when the CPU backend
starts, so the backend is started while the process is pinned to one CPU and the affinity is
then restored: JAX computes on one thread, MuJoCo's rollouts still use every core. The
concurrency-optimised scheduler, a second trigger of the same hang, is off too. A user's own
``XLA_FLAGS`` are kept. The flags change floating-point results, and the planner amplifies such
differences, so every entry point must see the same ones.

Why the cache: most of a planning trial's first run is compilation (the quick 0 kg plan of
``lift --quick``: 35 s with an empty cache, 10 s with the programs cached,
``docs/runs/profile/``). JAX's persistent cache keeps the compiled
programs in ``cache_folder()`` between processes; ``NPIMITATE_JAX_CACHE=off`` switches it off,
any other value is the folder to use. Compiled programs are the same programs, so results do not
change.

Why a fixed hash seed: NumPyro builds some of a traced program in the order of Python sets of
site and field names (a distribution's fields, for one), and that order changes with the
interpreter's string hash seed, which is random in every process. Each process would then trace
a differently laid out program, and the persistent cache, keyed by the program, would miss for
all of the large ones (a sensor-dynamics fit: 15 s in a second process with random seeds, 5 s
with the same seed). ``restart_with_fixed_hash_seed()`` restarts the process once with
``PYTHONHASHSEED=0`` where no seed is set; the command line does it first. A seed the user set is
kept. Results do not depend on the seed (two runs with random seeds give the same report).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

_XLA_FIX = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
CACHE_VARIABLE = "NPIMITATE_JAX_CACHE"
HASH_SEED_VARIABLE = "PYTHONHASHSEED"
_configured: list[bool] = []


def cache_folder() -> Path | None:
    """Where compiled JAX programs are kept: ``$NPIMITATE_JAX_CACHE``, else
    ``$XDG_CACHE_HOME/npimitate/jax`` (``~/.cache/npimitate/jax``); None when switched off."""
    chosen = os.environ.get(CACHE_VARIABLE, "").strip()
    if chosen.lower() == "off":
        return None
    if chosen:
        return Path(chosen).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "npimitate" / "jax"


def restart_with_fixed_hash_seed() -> None:
    """Re-execute this process, with the same interpreter and arguments, under
    ``PYTHONHASHSEED=0``, unless a hash seed is set already (the module docstring). Call it first
    thing in an entry point, before any work is done; where the process cannot be restarted it
    carries on as it is (only the compilation cache's reuse across processes is lost)."""
    argv = getattr(sys, "orig_argv", None)
    if os.environ.get(HASH_SEED_VARIABLE) is not None or not argv or not sys.executable:
        return
    os.environ[HASH_SEED_VARIABLE] = "0"
    try:
        os.execv(sys.executable, [sys.executable, *argv[1:]])
    except OSError:
        del os.environ[HASH_SEED_VARIABLE]


def configure(*, compilation_cache: bool = True) -> None:
    """Switch JAX to 64-bit floats, set the XLA flags, start JAX's CPU backend on one thread and,
    with ``compilation_cache``, turn on the persistent compilation cache (``cache_folder``). Call
    it before the first JAX computation; later calls do nothing."""
    if _configured:
        return
    if "xla_cpu_enable_concurrency_optimized_scheduler" not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_XLA_FIX}".strip()
    import jax

    jax.config.update("jax_enable_x64", True)

    folder = cache_folder() if compilation_cache else None
    if folder is not None:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            folder = None  # an unwritable cache is no cache, not an error
    if folder is not None:
        jax.config.update("jax_compilation_cache_dir", str(folder))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _start_cpu_backend_on_one_thread(jax)
    _configured.append(True)


def _start_cpu_backend_on_one_thread(jax) -> None:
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
