"""Stage 10: the heaviest training mass under small perturbations, by the policy closed loop and by
its plan open loop."""

from __future__ import annotations

import jax
import numpy as np

from npimitate.experiment.controller import PolicyController
from npimitate.experiment.perturbation import Robustness, perturbed_lifts
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.robot import ServoProfile


def robustness_stage(
    latent, teacher: np.ndarray, plan: np.ndarray, mass_kg: float, controller: PolicyController,
    key: jax.Array, *, runs: int, scale: float, servo: ServoProfile,
    progress: ProgressCallback = silent, log=print,
) -> Robustness | None:  # fmt: skip
    """``mass_kg`` (the heaviest training mass) under ``runs`` perturbations of the latent
    actions of ``scale`` teacher-path standard deviations, drawn from ``key``
    (``RunKeys.perturbations``): which lifts the policy closed loop and ``plan (T, d_a)`` open
    loop complete (``npimitate.experiment.perturbation``); None with no runs."""
    if not runs:
        return None
    label = f"robustness: {runs} perturbed runs at {mass_kg:g} kg"
    progress(label, 0, 1)
    result = perturbed_lifts(
        latent, teacher, controller, plan, mass_kg, runs=runs,
        scale=scale, key=key, servo=servo,
    )  # fmt: skip
    log(
        f"robustness at {mass_kg:g} kg: the policy completes {sum(result.policy)} of "
        f"{runs} perturbed lifts, the plan open loop {sum(result.plan)}"
    )
    progress(label, 1, 1)
    return result
