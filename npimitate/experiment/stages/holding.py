"""Stage 2: which masses postures that pass the lift test can hold still."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from npimitate.experiment.holding import holding_record, lift_pose_holding
from npimitate.experiment.stage_results import HoldingStage
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.robot import ServoProfile


def holding_stage(
    latent, teacher: np.ndarray, *, masses_kg: Sequence[float], train_masses_kg: Sequence[float],
    grid: int, servo: ServoProfile, progress: ProgressCallback = silent, log=print,
) -> HoldingStage | None:  # fmt: skip
    """The holding maps of ``masses_kg`` on a ``grid`` per axis around the lift's key poses
    (``npimitate.experiment.holding``), warning of training masses no posture holds; None where
    ``grid`` is 0."""
    if not grid:
        return None
    maps = lift_pose_holding(
        latent, teacher, masses_kg, per_axis=grid, progress=progress, servo=servo
    )
    stage = HoldingStage(maps, holding_record(maps, servo))
    limit = stage.robot_limit["max_held_kg"]
    log(
        "holding map: "
        + ("no posture near the offering pose holds any swept mass" if limit is None else
           f"the heaviest mass a posture near the offering pose holds still is {limit:g} kg")
    )  # fmt: skip

    def above(held):
        heavier = [m for m in train_masses_kg if held is None or m > held + 1e-9]
        return ", ".join(f"{m:g}" for m in heavier)

    if above(limit):
        log(
            f"holding map: warning: no posture near the offering pose holds the training "
            f"mass(es) {above(limit)} kg still, so no plan for them can complete the lift"
        )
    deepest = maps["deepest"].max_held_kg()
    if above(deepest):
        log(
            f"holding map: warning: no posture near the deepest pose holds {above(deepest)} kg "
            "still; a lift must pass through it without stopping"
        )
    return stage
