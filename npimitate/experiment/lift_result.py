"""The whole lift experiment in memory: ``run_lift(config)`` runs every stage and returns one
``LiftResult``; ``LiftResult.report()`` is ``report.json``'s dict. Writing it to a run folder is
``npimitate.experiment.run_writer``'s job.

teacher -> holding maps -> plans -> histories -> policy (MAP, NUTS) -> sweeps -> comparison ->
limit probe -> perturbed runs -> calibration.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

from npimitate.errors import NoStablePlanError
from npimitate.experiment.evaluation import ComparisonRuns
from npimitate.experiment.histories import History, history_from_plan
from npimitate.experiment.lift_config import LiftExperimentConfig
from npimitate.experiment.lift_stages import (
    PROBE_INDEX,
    HoldingStage,
    LimitProbe,
    PlannedMass,
    holding_stage,
    plan_stage,
    planned_masses,
    probe_stage,
)
from npimitate.experiment.policy_stages import (
    Evaluation,
    NutsStage,
    PolicyFit,
    baselines_stage,
    calibration_stage,
    comparison_stage,
    evaluation_stage,
    fit_policy_stage,
    nuts_stage,
    robustness_stage,
)
from npimitate.experiment.run_keys import RunKeys
from npimitate.experiment.teacher import Teacher, load_teacher
from npimitate.inference.balance import UNBALANCED
from npimitate.progress import ProgressCallback, silent
from npimitate.report.posteriors import plan_posterior_checks
from npimitate.report.schema import SCHEMA, versions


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
    comparison: dict
    comparison_runs: ComparisonRuns
    probe: LimitProbe | None
    robustness: dict | None
    calibration: dict | None
    baselines: dict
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
        """``report.json`` (schema ``npimitate.lift/5``, see ``npimitate.report.schema``)."""
        demo, latent = self.teacher.demo, self.teacher.latent
        return {
            "schema": SCHEMA,
            "demo": {
                "source": str(demo.source),
                "frames": int(demo.frames),
                "synthetic": bool(demo.synthetic),
                "balance": self.teacher.balance_record(),
                "pace": demo.pace_record(),
            },
            "latent": {
                "dim": int(latent.latent_dim),
                "explained_variance": [float(v) for v in latent.explained_variance],
            },
            "plans": [planned.record() for planned in self.plans.values()],
            "open_loop": self.evaluation.open_loop,
            "open_loop_heavier": self.evaluation.heavier,
            "policy": self.evaluation.policy,
            "holdout_mse": self.fit.holdout_mse,
            "policy_vs_plan": self.comparison,
            "limit_probe": None if self.probe is None else self.probe.record,
            "robustness": self.robustness,
            "calibration": self.calibration,
            "baselines": self.baselines,
            "posterior_checks": {
                "policy_nuts": None if self.nuts is None else self.nuts.checks,
                "plans": [
                    plan_posterior_checks(m, planned.result.posterior)
                    for m, planned in self.plans.items()
                ],
            },
            "robot_limit": None if self.holding is None else self.holding.robot_limit,
            "robot": self.config.servo.as_dict(),
            "seed": int(self.config.seed),
            "config": dataclasses.asdict(self.config),
            "seconds_total": float(self.seconds),
            "versions": versions(),
        }


def run_lift(
    config: LiftExperimentConfig, *, progress: ProgressCallback = silent, log=print
) -> LiftResult:
    """Run every stage of the lift experiment (the module docstring) and return its result.

    Raises:
        TrainingPlanError: a training mass has no stable plan within the planner's budget.
    """
    started = time.perf_counter()
    keys = RunKeys.from_seed(config.seed)
    teacher = teacher_stage(config, progress=progress, log=log)
    latent, path = teacher.latent, teacher.path
    holding = holding_stage(config, latent, path, progress=progress, log=log)
    plans = {}
    for i, m in enumerate(planned_masses(config)):
        plans[m] = plan_stage(
            config, m, path, latent, keys.plan(i), holding=holding, progress=progress, log=log
        )
    for m in config.train_masses_kg:
        reason = plans[m].result.reason
        if plans[m].result.reason.startswith(UNBALANCED):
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
    histories = [
        history_from_plan(
            plans[m].result, latent.latent_dim, inputs=config.policy_inputs, servo=config.servo
        )
        for m in config.train_masses_kg
    ]
    staged = dict(progress=progress, log=log)
    compare = plans.get(config.compare_mass_kg)
    held_out = None
    if compare is not None and compare.result.stable and \
            config.compare_mass_kg not in config.train_masses_kg:  # fmt: skip
        held_out = history_from_plan(
            compare.result, latent.latent_dim, inputs=config.policy_inputs, servo=config.servo
        )
    fit = fit_policy_stage(
        config, histories, latent, path, keys.policy, held_out=held_out, **staged
    )
    nuts = nuts_stage(config, histories, keys.nuts, fit, **staged)
    nominal = plans[config.train_masses_kg[0]]
    heaviest = plans[max(config.train_masses_kg)]
    evaluation = evaluation_stage(config, latent, nominal, fit, histories, **staged)
    controller = evaluation.controller
    comparison, comparison_runs = comparison_stage(config, latent, plans, nominal, controller)
    probe = None
    if config.probe_limit:
        probe = probe_stage(config, evaluation.policy, path, latent, plans,
                            keys.plan(PROBE_INDEX), holding=holding, **staged)  # fmt: skip
    robustness = robustness_stage(
        config, latent, path, heaviest, controller, keys.perturbations, **staged
    )
    calibration = calibration_stage(
        config, latent, path, nominal, controller, histories, nuts, keys.calibration, **staged
    )
    # the perturbations of every baseline: a key of their own, folded from the robustness key
    baselines = baselines_stage(
        config, latent, path, evaluation, fit, histories,
        jax.random.fold_in(keys.perturbations, 1), **staged,
    )  # fmt: skip
    return LiftResult(
        config, teacher, holding, plans, histories, fit, nuts, evaluation, comparison,
        comparison_runs, probe, robustness, calibration, baselines, time.perf_counter() - started,
    )  # fmt: skip


def teacher_stage(
    config: LiftExperimentConfig, *, progress: ProgressCallback = silent, log=print
) -> Teacher:
    """The demonstration, retargeted as configured, and its latent space (``load_teacher``)."""
    progress("teacher and latent space", 0, 1)
    teacher = load_teacher(
        config.demo, latent_dim=config.latent_dim, seed=config.seed, **config.retargeting
    )
    demo, latent = teacher.demo, teacher.latent
    progress("teacher and latent space", 1, 1)
    log(
        f"teacher: {demo.source} ({demo.frames} frames"
        + (", synthetic" if demo.synthetic else "")
        + f"), {100 * float(np.sum(latent.explained_variance)):.1f} % variance in "
        f"{latent.posture_dim} latent dims"
        + (" (and the lean of the legs)" if latent.added_axes else "")
    )
    return teacher
