"""The whole lift experiment in memory: ``run_lift(config)`` runs every stage
(``npimitate.experiment.stages``) and returns one ``LiftResult``; ``LiftResult.report()`` is
``report.json``'s dict (``npimitate.experiment.lift_report``). Writing it to a run folder is
``npimitate.experiment.run_writer``'s job.
"""

from __future__ import annotations

import dataclasses
import time

import jax

from npimitate.errors import NoStablePlanError
from npimitate.experiment.baselines import BaselineRuns
from npimitate.experiment.calibration import Calibration
from npimitate.experiment.histories import History
from npimitate.experiment.lift_config import LiftExperimentConfig
from npimitate.experiment.lift_report import lift_report
from npimitate.experiment.perturbation import Robustness
from npimitate.experiment.run_keys import RunKeys
from npimitate.experiment.stage_results import (
    Comparison,
    Evaluation,
    HoldingStage,
    LimitProbe,
    NutsStage,
    PlannedMass,
    PolicyFit,
)
from npimitate.experiment.stages.baselines import baselines_stage
from npimitate.experiment.stages.calibration import calibration_stage
from npimitate.experiment.stages.comparison import comparison_stage
from npimitate.experiment.stages.evaluation import evaluation_stage
from npimitate.experiment.stages.histories import histories_stage
from npimitate.experiment.stages.holding import holding_stage
from npimitate.experiment.stages.nuts import NutsSettings, nuts_stage
from npimitate.experiment.stages.plans import plans_stage
from npimitate.experiment.stages.policy import PolicySettings, policy_stage
from npimitate.experiment.stages.probe import probe_stage
from npimitate.experiment.stages.robustness import robustness_stage
from npimitate.experiment.stages.teacher import teacher_stage
from npimitate.experiment.teacher import Teacher
from npimitate.inference.balance import UNBALANCED
from npimitate.progress import ProgressCallback, silent

# The limit probe's planning key is ``RunKeys.plan(PROBE_INDEX)``, apart from the masses'.
PROBE_INDEX = 99


class TrainingPlanError(NoStablePlanError):
    """A training mass without a stable plan; ``plans`` holds every mass planned so far, so that
    the trials can still be written."""

    def __init__(self, message: str, teacher: Teacher, plans: dict[float, PlannedMass], *,
                 unbalanced: bool = False):  # fmt: skip
        super().__init__(message, unbalanced=unbalanced)
        self.teacher = teacher
        self.plans = plans


@dataclasses.dataclass(frozen=True)
class LiftResult:
    """Everything one lift run made, stage by stage (``run_lift``)."""

    config: LiftExperimentConfig
    teacher: Teacher
    holding: HoldingStage | None
    plans: dict[float, PlannedMass]  # the training masses and the comparison mass
    histories: list[History]
    fit: PolicyFit
    nuts: NutsStage | None
    evaluation: Evaluation
    comparison: Comparison
    probe: LimitProbe | None
    robustness: Robustness | None
    calibration: Calibration | None
    baselines: BaselineRuns
    seconds: float

    @property
    def nominal(self) -> PlannedMass:
        """The first training mass's planning (the paper's 0 kg plan)."""
        return self.plans[self.config.train_masses_kg[0]]

    @property
    def heaviest(self) -> PlannedMass:
        return self.plans[max(self.config.train_masses_kg)]

    def all_plans(self) -> dict[float, PlannedMass]:
        """Every planned mass, the limit probe's among them."""
        probe = self.probe.planned if self.probe is not None else None
        return {**self.plans, **({} if probe is None else {probe.mass_kg: probe})}

    def report(self) -> dict:
        """``report.json`` (``lift_report``)."""
        return lift_report(self)


def require_training_plans(plans: dict[float, PlannedMass], train_masses_kg, teacher: Teacher):
    """Raise ``TrainingPlanError`` where a training mass has no stable plan."""
    for m in train_masses_kg:
        reason = plans[m].result.reason
        if reason.startswith(UNBALANCED):
            raise TrainingPlanError(
                f"the training mass {m:g} kg: {reason}; the policy cannot be trained", teacher,
                plans, unbalanced=True,
            )  # fmt: skip
        if not plans[m].result.stable:
            raise TrainingPlanError(
                f"no stable plan for the training mass {m} kg within the planner's budget "
                f"({reason}); the policy cannot be trained",
                teacher, plans,
            )  # fmt: skip


def run_lift(
    config: LiftExperimentConfig, *, progress: ProgressCallback = silent, log=print
) -> LiftResult:
    """Run every stage of the lift experiment, in order, and return its result. This is the one
    reader of ``config``: each stage gets the settings it needs and nothing else.

    Raises:
        TrainingPlanError: a training mass has no stable plan within the planner's budget.
    """
    started = time.perf_counter()
    keys = RunKeys.from_seed(config.seed)
    staged = dict(progress=progress, log=log)
    servo, trained = config.servo, config.train_masses_kg

    teacher = teacher_stage(config.demo, latent_dim=config.latent_dim, seed=config.seed,
                            retargeting=config.retargeting, **staged)  # fmt: skip
    latent, path = teacher.latent, teacher.path
    holding = holding_stage(
        latent, path, masses_kg=config.holding_masses(), train_masses_kg=trained,
        grid=config.holding_grid, servo=servo, **staged,
    )  # fmt: skip
    plans = plans_stage(
        config.planned_masses(), path, latent, keys, planner=config.planner,
        attempts=config.plan_attempts, servo=servo, holding=holding, **staged,
    )  # fmt: skip
    require_training_plans(plans, trained, teacher)
    nominal, heaviest = plans[trained[0]], plans[max(trained)]
    histories, held_out = histories_stage(
        plans, train_masses_kg=trained, compare_mass_kg=config.compare_mass_kg,
        latent_dim=latent.latent_dim, inputs=config.policy_inputs, servo=servo,
    )  # fmt: skip
    fit = policy_stage(histories, latent, path, keys.policy, policy_settings(config), servo=servo,
                       held_out=held_out, **staged)  # fmt: skip
    nuts = nuts_stage(histories, keys.nuts, fit, nuts_settings(config), **staged)
    gate = dict(entropy_margin=config.entropy_margin, entropy_threshold=config.entropy_threshold)
    evaluation = evaluation_stage(latent, path, nominal.result.plan, fit, histories,
                                  masses_kg=config.swept_masses(), servo=servo, **gate,
                                  **staged)  # fmt: skip
    controller = evaluation.controller
    compared = plans[config.compare_mass_kg].result
    lightest = plans[min(trained)].result
    comparison = comparison_stage(
        latent, controller, nominal.result.plan, mass_kg=config.compare_mass_kg,
        plan_states=compared.history_states, plan_stable=compared.stable,
        training_states=() if len(trained) < 2 else
        (lightest.history_states, heaviest.result.history_states),
        heavier_plan=heaviest.result.plan if heaviest.mass_kg > nominal.mass_kg else None,
        servo=servo,
    )  # fmt: skip
    probe = None
    if config.probe_limit:
        probe = probe_stage(
            evaluation.policy, path, latent, plans, keys.plan(PROBE_INDEX),
            planner=config.planner, attempts=config.probe_attempts, servo=servo,
            holding=holding, **staged,
        )  # fmt: skip
    robustness = robustness_stage(
        latent, path, heaviest.result.plan, heaviest.mass_kg, controller, keys.perturbations,
        runs=config.perturbed_runs,
        scale=config.perturbation_scale, servo=servo, **staged,
    )  # fmt: skip
    perturbations = dict(scale=config.perturbation_scale, start_sigma_rad=config.start_sigma_rad)
    calibration = calibration_stage(
        latent, path, nominal, controller, histories, nuts, keys.calibration,
        masses_kg=config.calibration_masses_kg, draws=config.calibration_draws,
        runs=config.calibration_runs, holdout_every=config.holdout_every, servo=servo,
        **perturbations, **gate, **staged,
    )  # fmt: skip
    # the perturbations of every baseline: a key of their own, folded from the robustness key
    baselines = baselines_stage(
        latent, path, evaluation, fit, histories, jax.random.fold_in(keys.perturbations, 1),
        masses_kg=config.baseline_masses_kg, runs=config.baseline_runs,
        train_masses_kg=trained, servo=servo, **perturbations, **staged,
    )  # fmt: skip
    return LiftResult(
        config, teacher, holding, plans, histories, fit, nuts, evaluation, comparison, probe,
        robustness, calibration, baselines, time.perf_counter() - started,
    )  # fmt: skip


def policy_settings(config: LiftExperimentConfig) -> PolicySettings:
    """The policy stage's settings of ``config``."""
    return PolicySettings(
        kernel=config.kernel, restarts=config.policy_restarts, noise=config.policy_noise,
        mean=config.policy_mean, holdout_every=config.holdout_every,
        entropy_margin=config.entropy_margin, inputs=config.policy_inputs,
    )  # fmt: skip


def nuts_settings(config: LiftExperimentConfig) -> NutsSettings:
    """The NUTS stage's settings of ``config``."""
    return NutsSettings(
        chains=config.nuts_chains, warmup=config.nuts_warmup, samples=config.nuts_samples,
        points=config.nuts_points, holdout_every=config.holdout_every, kernel=config.kernel,
        inputs=config.policy_inputs,
    )  # fmt: skip
