"""Stage 3: a plan for each training mass and the comparison mass."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from npimitate.experiment.planning_runs import plan_mass
from npimitate.experiment.run_keys import RunKeys
from npimitate.experiment.stage_results import HoldingStage, PlannedMass
from npimitate.inference.planner_config import PlannerConfig
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.robot import ServoProfile


def plans_stage(
    masses_kg: Sequence[float], teacher: np.ndarray, latent, keys: RunKeys, *,
    planner: PlannerConfig, attempts: int, servo: ServoProfile,
    holding: HoldingStage | None = None, progress: ProgressCallback = silent, log=print,
) -> dict[float, PlannedMass]:  # fmt: skip
    """Mass i of ``masses_kg`` planned from the planning key ``keys.plan(i)`` with ``attempts``
    planning runs (``planning_runs.plan_mass``); a mass no posture near the offering pose holds
    (``holding``) is planned once."""
    plans = {}
    for i, m in enumerate(masses_kg):
        held = None if holding is None else holding.maps["offering"].holds(m)
        plans[float(m)] = plan_mass(
            m, teacher, latent, keys.plan(i), attempts=attempts, planner=planner, servo=servo,
            held=held, progress=progress, log=log,
        )  # fmt: skip
    return plans
