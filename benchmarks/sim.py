"""Simulation speed: real-time factor of one 7 s lift rollout on one core, and a batch of 64.

Usage: ``python benchmarks/sim.py --out FILE.json`` writes
``{"realtime_factor_one_core": x, "batch64_rollouts_per_s": y}`` (best of ``--repeats``).
Start states are settled once before timing (they are cached per mass), so the figures measure
stepping the physics, as the planner and the policy evaluation do.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from npimitate.sim.joints import JOINT_INDEX
from npimitate.sim.lift_task import CONTROL_DT, EPISODE_STEPS, STAND_POSE
from npimitate.sim.rollout import rollout


def lift_plan() -> np.ndarray:
    """A 7 s arm raise from the start pose to an offering pose, ``(EPISODE_STEPS, 25)``."""
    goal = STAND_POSE.copy()
    for side in "lr":
        goal[JOINT_INDEX[f"{side}_shoulder_pitch"]] = 1.4
        goal[JOINT_INDEX[f"{side}_elbow"]] = -0.3
    w = np.clip(np.arange(1, EPISODE_STEPS + 1) / (0.6 * EPISODE_STEPS), 0.0, 1.0)[:, None]
    return (1 - w) * STAND_POSE + w * goal


def best_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    plan = lift_plan()
    one_mass = np.array([0.3])
    batch_masses = np.linspace(0.0, 1.2, 64)
    batch = np.broadcast_to(plan, (64, *plan.shape))
    rollout(plan[None], one_mass, nthread=1)  # settle and cache the start states
    rollout(batch, batch_masses)

    one = best_time(lambda: rollout(plan[None], one_mass, nthread=1), args.repeats)
    many = best_time(lambda: rollout(batch, batch_masses), args.repeats)
    result = {
        "realtime_factor_one_core": EPISODE_STEPS * CONTROL_DT / one,
        "batch64_rollouts_per_s": 64 / many,
    }
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({**result, "cores": os.cpu_count()}))


if __name__ == "__main__":
    main()
