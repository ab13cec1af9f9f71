"""Stage 8: the paper's figure-6 comparison of the policy with the plan for an untrained mass."""

from __future__ import annotations

import numpy as np

from npimitate.experiment.controller import PolicyController
from npimitate.experiment.evaluation import policy_vs_plan
from npimitate.experiment.stage_results import Comparison
from npimitate.sim.robot import ServoProfile


def comparison_stage(
    latent, controller: PolicyController, nominal_plan: np.ndarray, *, mass_kg: float,
    plan_states: np.ndarray, plan_stable: bool, training_states=(),
    heavier_plan: np.ndarray | None = None, servo: ServoProfile,
) -> Comparison:  # fmt: skip
    """The policy closed loop and ``nominal_plan`` open loop at ``mass_kg`` against that mass's
    own plan's executed ``plan_states`` (``policy_vs_plan``), placed between the lightest and
    the heaviest training histories' ``training_states`` (empty: one training mass);
    ``heavier_plan``: the heaviest training plan, run open loop there too."""
    record, runs = policy_vs_plan(
        latent, controller, nominal_plan, mass_kg, plan_states, training_states,
        heavier_actions=heavier_plan, servo=servo,
    )  # fmt: skip
    record = {"mass_kg": record["mass_kg"], "plan_stable": bool(plan_stable), **record}
    return Comparison(record, runs)
