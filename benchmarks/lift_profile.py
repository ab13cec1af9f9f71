"""Benchmark: where the minutes of ``npimitate lift`` go, stage by stage, and how much is JAX
compilation.

    python benchmarks/lift_profile.py --out FILE.json [--only quick|default] [--demo pick-up]
        [--runs 1]

Runs ``lift --quick`` and the default ``lift`` (``--only`` picks one) ``--runs`` times each, in
this process, into temporary folders, and writes seconds per stage: the wall time between the
run's progress reports, grouped into the stages below, and beside it the part of that time JAX
spent tracing, lowering and compiling (``jax.monitoring``'s compile events). With the persistent
compilation cache warm (``NPIMITATE_JAX_CACHE``, ``npimitate.runtime``) most compilation is a
cache read; run once with ``NPIMITATE_JAX_CACHE=off`` for a cold profile, and once more with the
cache on for a second run in the same user environment.

Stages: ``teacher`` (loading, retargeting and the latent fit), ``holding map``, ``plan M kg:
explore|fit|plan|execute|posterior`` per planned mass, ``policy`` (MAP fits and the closed-loop
selection), ``nuts``, ``sweeps`` (open and closed loop), ``comparison and robustness``,
``calibration`` (the posterior draws' and the perturbed lifts' rollouts), ``baselines`` (every
baseline controller's lifts, unperturbed and perturbed), ``figures`` (with the filmstrip), and
``other`` (histories, writing files).
"""

from __future__ import annotations

import argparse
import collections
import os
import platform
import re
import tempfile
import time
from pathlib import Path

COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)


def stage_of(label: str) -> str:
    """The profile stage a progress label belongs to."""
    planned = re.match(r"plan ([\d.]+) kg: (?:trial \d+/\d+ )?(\w+)", label)
    if planned:
        mass, step = planned.groups()
        step = "posterior" if step == "plan" and "posterior" in label else step
        if step not in ("explore", "fit", "plan", "execute", "posterior"):
            step = "result"  # the planner's verdict, then the plan folder written
        return f"plan {mass} kg: {step}"
    for prefix, stage in (("teacher", "teacher"), ("holding", "holding map"),
                          ("GP policy (type-II", "policy"), ("GP policy (NUTS", "nuts"),
                          ("open-loop", "sweeps"), ("closed-loop", "sweeps"),
                          ("robustness", "comparison and robustness"),
                          ("calibration", "calibration"), ("baselines", "baselines"),
                          ("figures", "figures")):
        if label.startswith(prefix):
            return stage
    return "other"


class StageClock:
    """A progress callback that charges the time since the previous report, and the JAX compile
    time within it, to the stage of the previous report's label."""

    def __init__(self):
        self.wall = collections.defaultdict(float)
        self.compile = collections.defaultdict(float)
        self.stage = "other"
        self.last = time.perf_counter()
        self._compile_since = 0.0

    def on_compile(self, event: str, duration: float, **_) -> None:
        if event in COMPILE_EVENTS:
            self._compile_since += duration

    def __call__(self, label: str, done: int, total: int) -> None:
        now = time.perf_counter()
        self.wall[self.stage] += now - self.last
        self.compile[self.stage] += self._compile_since
        self.last, self._compile_since = now, 0.0
        self.stage = stage_of(label)

    def close(self) -> None:
        self("other", 0, 0)


_ACTIVE: list[StageClock] = []


def _on_compile(event: str, duration: float, **_) -> None:
    if _ACTIVE:
        _ACTIVE[-1].on_compile(event, duration)


def profile(config, label: str) -> dict:
    from npimitate.experiment import run_lift_experiment

    clock = StageClock()
    _ACTIVE.append(clock)
    started = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory() as folder:
            report = run_lift_experiment(config, Path(folder) / "run", progress=clock,
                                         log=lambda *_: None)  # fmt: skip
    finally:
        _ACTIVE.pop()
    clock.close()
    total = time.perf_counter() - started
    stages = {k: {"seconds": round(v, 2), "compile_seconds": round(clock.compile[k], 2)}
              for k, v in sorted(clock.wall.items())}  # fmt: skip
    print(f"{label}: {total:.0f} s, of which JAX compilation {sum(clock.compile.values()):.0f} s",
          flush=True)  # fmt: skip
    return {"seconds": round(total, 2), "compile_seconds": round(sum(clock.compile.values()), 2),
            "stages": stages, "plans": report["plans"]}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--only", choices=("quick", "default"), default=None)
    parser.add_argument("--demo", default="pick-up")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from npimitate.runtime import restart_with_fixed_hash_seed

    restart_with_fixed_hash_seed()  # as the command line does: the cache then serves a 2nd run

    import jax

    import npimitate
    from npimitate.experiment import LiftExperimentConfig
    from npimitate.io.runfolder import write_json
    from npimitate.runtime import cache_folder

    npimitate.configure()
    jax.monitoring.register_event_duration_secs_listener(_on_compile)
    kinds = [args.only] if args.only else ["quick", "default"]
    folder = cache_folder()
    result = {
        "benchmark": "lift_profile",
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "hash_seed": os.environ.get("PYTHONHASHSEED"),
        # whether the persistent cache was on and how many programs it held at the start (0: a
        # fresh cache); never its path, which belongs to this machine
        "compilation_cache": None if folder is None else {
            "programs_at_start": sum(1 for p in folder.iterdir() if p.is_file())
            if folder.is_dir() else 0
        },
        "demo": args.demo,
        "runs": {},
    }
    for kind in kinds:
        make = LiftExperimentConfig.quick if kind == "quick" else LiftExperimentConfig
        config = make(demo=args.demo, seed=args.seed, filmstrip=True)
        for run in range(args.runs):
            result["runs"][f"{kind}-{run + 1}"] = profile(config, f"{kind} run {run + 1}")
    write_json(args.out, result)


if __name__ == "__main__":
    main()
