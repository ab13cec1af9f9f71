"""Stage 11: the NUTS posterior's predicted lift rate per mass against the measured one."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import numpy as np

from npimitate.experiment.calibration import Calibration, calibrate
from npimitate.experiment.controller import PolicyController
from npimitate.experiment.histories import History, stack_histories
from npimitate.experiment.policy_choice import policy_controller
from npimitate.experiment.stage_results import NutsStage, PlannedMass
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.robot import ServoProfile


def calibration_stage(
    latent, teacher: np.ndarray, nominal: PlannedMass, controller: PolicyController,
    histories: list[History], nuts: NutsStage | None, key: jax.Array, *,
    masses_kg: Sequence[float], draws: int, runs: int, scale: float, start_sigma_rad: float,
    holdout_every: int, entropy_margin: float, entropy_threshold: float | None,
    servo: ServoProfile, progress: ProgressCallback = silent, log=print,
) -> Calibration | None:  # fmt: skip
    """Per mass, the share of ``draws`` NUTS draws whose policy (gated as the MAP policy's
    controller) completes the lift against the share of ``runs`` perturbed lifts the MAP policy
    completes, and the Brier score (``npimitate.experiment.calibration``), its perturbations drawn
    from ``key`` (``RunKeys.calibration``); None without NUTS, without draws, or where the NUTS
    posterior fails its checks (a posterior that failed them predicts nothing)."""
    if nuts is None or not draws:
        return None
    if not nuts.checks["passes"]:
        log("calibration: not run: the policy's NUTS posterior fails its checks ("
            + "; ".join(nuts.checks["failures"]) + ")")  # fmt: skip
        return None
    train_s, train_a, _, _ = stack_histories(histories, holdout_every)

    def controller_of(fit):
        return policy_controller(
            latent, fit, histories, nominal.result.plan, margin=entropy_margin,
            threshold=entropy_threshold, servo=servo,
        )  # fmt: skip

    result = calibrate(
        controller, controller_of, nuts.posterior, train_s, train_a, masses_kg, latent, teacher,
        draws=draws, runs=runs, scale=scale, start_sigma_rad=start_sigma_rad, key=key,
        servo=servo, progress=progress,
    )  # fmt: skip
    rates = zip(result.masses_kg, result.predicted_probability, result.measured_rate, strict=True)
    log(
        "calibration: predicted / measured lift rate "
        + ", ".join(f"{m:g} kg {p:.2f}/{r:.2f}" for m, p, r in rates)
        + f"; Brier score {result.brier:.3f} (the MAP policy's unperturbed outcome as the "
        f"forecast: {result.brier_unperturbed:.3f})"
    )
    return result
