"""Stage 9: a plan at the first swept mass above the policy's stable range: whose limit is it?"""

from __future__ import annotations

import jax
import numpy as np

from npimitate.experiment.planning_runs import plan_mass
from npimitate.experiment.stage_results import HoldingStage, LimitProbe, PlannedMass
from npimitate.inference.planner_config import PlannerConfig
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.robot import ServoProfile


def probe_stage(
    policy_run: dict, teacher: np.ndarray, latent, plans: dict[float, PlannedMass],
    key: jax.Array, *, planner: PlannerConfig, attempts: int, servo: ServoProfile,
    holding: HoldingStage | None = None, progress: ProgressCallback = silent, log=print,
) -> LimitProbe | None:  # fmt: skip
    """Plan at the first swept mass of ``policy_run`` (the evaluation's ``policy`` record) above
    its stable range.

    Where the run has planned that mass already (a training mass the policy fails at, or the
    comparison mass), its plan answers and nothing is planned again: planning it again would
    replace the plan the run trained on or compared with. The record's ``planned`` says which it
    was. ``key``: the planning key of a mass planned here (``RunKeys.plan(PROBE_INDEX)``)."""
    rng = policy_run["stable_range_kg"]
    if rng is None:
        return None
    above = [m for m in policy_run["masses_kg"] if m > rng[1] + 1e-9]
    if not above:
        return None
    mass = above[0]
    known = [m for m in plans if abs(m - mass) < 1e-9]
    planned = None
    if known:
        answer = plans[known[0]]
    else:
        held = None if holding is None else holding.maps["offering"].holds(mass)
        answer = planned = plan_mass(
            mass, teacher, latent, key, attempts=attempts, planner=planner, servo=servo,
            held=held, progress=progress, log=log,
        )  # fmt: skip
    # a plan that stands without doing the lift is no lift the policy failed to find
    if answer.completes_lift:
        verdict = "policy's limit"
    elif answer.result.stable:
        verdict = "robot's limit (a stable plan, but it does not complete the lift)"
    else:
        verdict = "robot's limit (no stable plan found)"
    record = {"mass_kg": float(mass), "stable_plan_exists": bool(answer.result.stable),
              "plan_completes_lift": answer.completes_lift, "verdict": verdict,
              "planned": planned is not None,
              "planning_runs": None if planned is None else len(planned.runs)}  # fmt: skip
    return LimitProbe(record, planned)
