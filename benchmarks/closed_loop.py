"""Closed-loop lifts on one thread and on two: the seconds of a sweep of the shipped policy.

Usage: ``python benchmarks/closed_loop.py --out FILE.json [--plans F ...] [--masses 8]
[--repeats 3]``

Fits lift's default GP policy (``LiftExperimentConfig``'s state, kernel, noise and prior mean) on
the histories of the plan folders (default: the two in ``notebooks/plans/``), then times
``policy_sweep`` over ``--masses`` masses from 0 to 1.5 kg with ``NPIMITATE_THREADS`` 1 and 2
(best of ``--repeats``), and checks that both give the same lifts. Each lift runs the whole
motion unless it falls: the physics (``LiftTask.step``) and the controller (the GP query, the
gate, the latent decoding) per control period.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

PLANS = [Path(__file__).resolve().parents[1] / "notebooks" / "plans" / name
         for name in ("0kg", "1kg")]  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    parser.add_argument("--plans", type=Path, nargs="+", default=PLANS)
    parser.add_argument("--masses", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    import jax

    import npimitate

    npimitate.configure()
    from npimitate.experiment import (
        LiftExperimentConfig,
        fit_policy_as_configured,
        load_histories,
        load_teacher,
        policy_controller,
        policy_sweep,
    )
    from npimitate.io.plan_io import read_plan
    from npimitate.sim.rollout import THREADS_VARIABLE

    config = LiftExperimentConfig()
    teacher = load_teacher(latent_dim=config.latent_dim, seed=config.seed)
    histories = load_histories(args.plans, inputs=config.policy_inputs)
    nominal = read_plan(args.plans[0])["plan"].values
    (fit, _, _), _ = fit_policy_as_configured(
        teacher.latent, teacher.path, histories, noise=config.policy_noise,
        policy_mean=config.policy_mean, margin=config.entropy_margin, kernel=config.kernel,
        key=jax.random.PRNGKey(0), restarts=config.policy_restarts,
        holdout_every=config.holdout_every, servo=config.servo,
    )  # fmt: skip
    controller = policy_controller(teacher.latent, fit, histories, nominal)
    masses = np.linspace(0.0, 1.5, args.masses)
    seconds, lifts = {}, {}
    for threads in (1, 2):
        os.environ[THREADS_VARIABLE] = str(threads)
        policy_sweep(controller, masses[:2], len(nominal))  # warm: compiled decoders, caches
        best = float("inf")
        for _ in range(args.repeats):
            start = time.perf_counter()
            result, *_ = policy_sweep(controller, masses, len(nominal))
            best = min(best, time.perf_counter() - start)
        seconds[threads], lifts[threads] = best, result
    same = all(
        np.array_equal(getattr(lifts[1], f), getattr(lifts[2], f))
        for f in ("joint_angles", "cop", "fail_step")
    )
    steps = int(sum(len(nominal) if s < 0 else s + 1 for s in lifts[1].fail_step))
    record = {
        "benchmark": "closed_loop",
        "masses": [float(m) for m in masses],
        "control_steps": steps,
        "one_thread_s": seconds[1],
        "two_threads_s": seconds[2],
        "speedup": seconds[1] / seconds[2],
        "control_step_us_one_thread": 1e6 * seconds[1] / steps,
        "same_results": bool(same),
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
        "plans": [p.name for p in args.plans],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
