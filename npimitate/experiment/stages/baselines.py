"""Stage 12: every controller the policy must beat, unperturbed and perturbed."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import numpy as np

from npimitate.experiment.baselines import BaselineRuns, baseline_controllers, run_baselines
from npimitate.experiment.histories import History
from npimitate.experiment.stage_results import Evaluation, PolicyFit
from npimitate.experiment.sweeps import max_stable_mass
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.robot import ServoProfile


def baselines_stage(
    latent, teacher: np.ndarray, evaluation: Evaluation, fit: PolicyFit,
    histories: list[History], key: jax.Array, *, masses_kg: Sequence[float], runs: int,
    scale: float, start_sigma_rad: float, train_masses_kg: Sequence[float], servo: ServoProfile,
    progress: ProgressCallback = silent, log=print,
) -> BaselineRuns:  # fmt: skip
    """Every controller of ``npimitate.experiment.baselines``, unperturbed over the evaluation's
    sweep and under ``runs`` perturbations (``scale``, ``start_sigma_rad``) at ``masses_kg``,
    drawn from ``key``; the evaluation's sweeps serve the rows they already ran."""
    controllers = baseline_controllers(
        latent, histories, evaluation.controller, fit.linear, servo=servo
    )
    sweeps = evaluation.sweeps
    known = {"lightest_plan": sweeps.open_loop_lifted, "gp_policy": sweeps.policy_lifted}
    if sweeps.heavier_lifted is not None:
        known["heaviest_plan"] = sweeps.heavier_lifted
    result = run_baselines(
        controllers, sweeps.masses_kg, masses_kg, latent, teacher, runs=runs, scale=scale,
        start_sigma_rad=start_sigma_rad, key=key, steps=len(teacher),
        trained_on_kg=train_masses_kg, known=known, servo=servo, progress=progress,
    )  # fmt: skip
    log(
        "baselines, heaviest lifted unperturbed / perturbed lifts completed: "
        + ", ".join(
            f"{name} {max_stable_mass(result.masses_kg, [bool(v) for v in lifted])} kg / "
            f"{None if name not in result.perturbed else int(result.perturbed[name].sum())}"
            for name, lifted in result.lifted.items()
        )
    )
    return result
