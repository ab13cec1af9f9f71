"""Simulation speed: real-time factor of one 7 s lift rollout on one core, and a batch of 64.

Usage: ``python benchmarks/sim.py --out FILE.json`` writes (best of ``--repeats``):

- ``realtime_factor_one_core``, ``batch64_rollouts_per_s``: ``mujoco.rollout``, start states
  settled once before timing (they are cached per mass), so the figures measure stepping the
  physics, as the planner and the open-loop sweeps do;
- ``control_step_us``: one ``LiftTask.step``, the closed loop's physics per control period;
- ``settle_ms``: settling one start (``sim.lift_task.settled_start``), as every new start pose
  and mass costs;
- ``gil``: ``mj_step`` on two ``MjData`` one after the other against two threads at once; equal
  times say the Python binding holds the GIL while it steps.
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time
from pathlib import Path

import mujoco
import numpy as np

from npimitate.sim.joints import JOINT_INDEX
from npimitate.sim.lift_task import (
    CONTROL_DT,
    EPISODE_STEPS,
    STAND_POSE,
    LiftTask,
    TaskKinematics,
    settled_start,
)
from npimitate.sim.robot import load_model, set_object_mass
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


def two_datas(model: mujoco.MjModel, repeats: int, steps: int = 3000) -> dict[str, float]:
    """Seconds for ``steps`` ``mj_step`` calls on each of two ``MjData``: in turn, and at once on
    two threads."""
    datas = [mujoco.MjData(model) for _ in range(2)]

    def run(data):
        for _ in range(steps):
            mujoco.mj_step(model, data)

    def threaded():
        threads = [threading.Thread(target=run, args=(d,)) for d in datas]
        for t in threads:
            t.start()
        for t in threads:
            t.join()

    return {
        "in_turn_s": best_time(lambda: [run(d) for d in datas], repeats),
        "two_threads_s": best_time(threaded, repeats),
    }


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
    task = LiftTask()
    task.reset(0.3)
    step = best_time(lambda: [task.step(STAND_POSE) for _ in range(100)], args.repeats) / 100
    model = load_model()
    set_object_mass(model, 0.3)
    kin = TaskKinematics(model)
    settle = best_time(lambda: settled_start(model, kin, STAND_POSE), args.repeats)
    result = {
        "realtime_factor_one_core": EPISODE_STEPS * CONTROL_DT / one,
        "batch64_rollouts_per_s": 64 / many,
        "control_step_us": step * 1e6,
        "settle_ms": settle * 1e3,
        "gil": two_datas(task.model, args.repeats),
    }
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({**result, "cores": os.cpu_count()}))


if __name__ == "__main__":
    main()
