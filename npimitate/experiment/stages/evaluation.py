"""Stage 7: the training plans open loop and the policy closed loop over the swept masses."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from npimitate.experiment.histories import History
from npimitate.experiment.policy_choice import policy_controller
from npimitate.experiment.stage_results import Evaluation, PolicyFit
from npimitate.experiment.sweeps import run_sweeps
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.robot import ServoProfile


def evaluation_stage(
    latent, teacher: np.ndarray, nominal_plan: np.ndarray, fit: PolicyFit,
    histories: list[History], *,
    masses_kg: Sequence[float], entropy_margin: float, entropy_threshold: float | None,
    servo: ServoProfile, progress: ProgressCallback = silent, log=print,
) -> Evaluation:  # fmt: skip
    """The nominal (first training) plan ``nominal_plan (T, d_a)`` and the heaviest training
    history's plan open loop and the policy
    closed loop, gated at ``entropy_threshold`` (None: the histories' largest entropy plus
    ``entropy_margin``), over ``masses_kg`` (``npimitate.experiment.sweeps.run_sweeps``)."""
    controller = policy_controller(
        latent, fit.policy, histories, nominal_plan, margin=entropy_margin,
        threshold=entropy_threshold, servo=servo,
    )  # fmt: skip
    sweeps = run_sweeps(
        latent, teacher, controller, histories, masses_kg, servo=servo,
        progress=progress,
    )  # fmt: skip
    policy = {
        **fit.description,
        "entropy_threshold_nats": float(controller.entropy_threshold),
        **sweeps.policy_record(),
    }
    log(f"open loop (0 kg plan) stable up to {sweeps.open_loop_record()['max_stable_mass_kg']} kg")
    heavier = sweeps.heavier_record()
    if heavier is not None:
        log(
            f"open loop ({heavier['plan_mass_kg']:g} kg plan) stable up to "
            f"{heavier['max_stable_mass_kg']} kg"
        )
    log(f"policy stable over {policy['stable_range_kg']} kg")
    return Evaluation(sweeps, controller, policy)
