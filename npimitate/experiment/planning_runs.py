"""Planning runs of the lift: each mass planned (``plan_for_mass``) until a plan does the
demonstrated lift or the attempts are spent, each attempt from the teacher with a planning key of
its own."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import numpy as np

from npimitate.experiment.lift_criterion import lift_test, plan_completes_lift
from npimitate.experiment.run_keys import RunKeys
from npimitate.experiment.stage_results import PlannedMass
from npimitate.experiment.teacher import Teacher
from npimitate.inference.balance import UnbalancedDemonstrationError, learn_balance
from npimitate.inference.planner_config import PlannerConfig
from npimitate.inference.planning import plan_for_mass
from npimitate.inference.planning_result import PlanningResult
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.environment import SimulatedLift
from npimitate.sim.robot import COMPLIANT, ServoProfile


@dataclasses.dataclass(frozen=True)
class PlanningRun:
    """One planning run of a mass (``plan_until_lift``): its result, its attempt (0, 1, ...:
    the planning key ``fold_in(key, attempt)``), and whether its plan does the demonstrated
    lift (``plan_completes_lift``)."""

    result: PlanningResult
    attempt: int
    completes_lift: bool


def plan_until_lift(
    mass: float, teacher_path: np.ndarray, latent_space, *, key: jax.Array, attempts: int = 1,
    config: PlannerConfig | None = None, progress: ProgressCallback = silent, log=None,
    servo: ServoProfile = COMPLIANT,
) -> tuple[list[PlanningRun], int]:  # fmt: skip
    """Plan ``mass`` (``plan_for_mass`` with the lift test as ``accept``) until a plan does the
    lift or ``attempts`` runs are spent, each from the teacher, run k with the planning key
    ``fold_in(key, k)`` (``LiftExperimentConfig.plan_attempts``). Returns the runs and the index of
    the one kept: the first that lifts, else the first that stood, else the first. ``log``
    (a ``str -> None``) hears of each run planned again.

    Where the latent space has a lean axis, the robot first learns where it balances at this mass
    (``learn_balance``, from the key ``fold_in(key, attempts)``), once: every run plans with that
    lean prior."""
    config = config or PlannerConfig()
    env = SimulatedLift(servo=servo)
    balance = unbalanced = None
    if getattr(latent_space, "added_axes", 0) and config.balance_phases:
        progress(f"plan {mass:g} kg: learning where the robot balances "
                 f"({config.balance_settings().holds} static holds)", 0, 1)  # fmt: skip
        try:
            balance = learn_balance(
                latent_space, teacher_path, float(mass), key=jax.random.fold_in(key, attempts),
                env=env, settings=config.balance_settings(),
            )  # fmt: skip
        except UnbalancedDemonstrationError as error:
            # a measured outcome at this mass, not a crash: the planner tries once without a
            # lean prior, and the result says why it found no stable plan
            unbalanced = str(error)
            config, attempts = dataclasses.replace(config, balance_phases=0), 1
            if log is not None:
                log(f"plan {mass:g} kg: {unbalanced}; planning once without a lean prior")
    runs, kept = [], None
    for attempt in range(attempts):
        result = plan_for_mass(
            float(mass), teacher_path, latent_space, key=jax.random.fold_in(key, attempt),
            config=config, balance=balance,
            progress=progress, accept=lift_test(latent_space, teacher_path), env=env,
        )  # fmt: skip
        if unbalanced is not None and not result.stable:
            result = dataclasses.replace(result, reason=unbalanced)
        lifts = plan_completes_lift(result, latent_space, teacher_path)
        runs.append(PlanningRun(result, attempt, lifts))
        if kept is None or (result.stable and not runs[kept].result.stable):
            kept = attempt
        if lifts:
            return runs, attempt
        if attempt + 1 < attempts and log is not None:
            log(
                f"plan {mass:g} kg: no plan that does the lift after {result.plan_trials} "
                f"trials; planning again from the teacher (attempt {attempt + 2} of {attempts})"
            )
    return runs, kept


def plan_mass(
    mass: float, teacher_path: np.ndarray, latent_space, key: jax.Array, *, attempts: int,
    planner: PlannerConfig, servo: ServoProfile, held: bool | None = None,
    progress: ProgressCallback = silent, log=print,
) -> PlannedMass:  # fmt: skip
    """Plan ``mass`` with ``attempts`` planning runs (``plan_until_lift``), logging the outcome. A
    mass that no posture near the offering pose holds still (``held`` False, from the run's
    holding map) is planned once: no plan of it can end the lift."""
    if attempts > 1 and held is False:
        log(
            f"plan {mass:g} kg: planned once, not {attempts} times: no posture near "
            "the offering pose holds it still (holding map)"
        )
        attempts = 1  # no plan of it can end the lift: a second planning run is time lost
    runs, kept = plan_until_lift(
        mass, teacher_path, latent_space, key=key, attempts=attempts, config=planner,
        progress=progress, log=log, servo=servo,
    )  # fmt: skip
    planned = PlannedMass(float(mass), tuple(runs), kept)
    result = planned.result
    log(
        f"plan {mass:g} kg: {'stable' if result.stable else 'NOT stable'} after "
        f"{result.plan_trials} trials, {result.seconds:.1f} s"
        + (f" (planning run {kept + 1} of {len(runs)})" if len(runs) > 1 else "")
    )
    if result.stable and not planned.completes_lift:
        log(
            f"plan {mass:g} kg: warning: stable but it does not do the demonstrated lift "
            "(it never nears the teacher's deepest or final posture); see report.json plans"
        )
    return planned


def plan_masses(
    teacher: Teacher,
    masses_kg: Sequence[float],
    *,
    config: PlannerConfig | None = None,
    seed: int = 0,
    progress: ProgressCallback = silent,
    attempts: int = 1,
    servo: ServoProfile = COMPLIANT,
) -> dict[float, PlanningResult]:
    """Plan for each mass (section II-C) as ``npimitate lift`` does (``plan_until_lift``, mass i
    from the planning key ``RunKeys.from_seed(seed).plan(i)``, ``lift`` with
    ``LiftExperimentConfig.plan_attempts`` attempts); returns mass -> the kept
    ``PlanningResult``."""
    keys = RunKeys.from_seed(seed)
    plans = {}
    for i, m in enumerate(masses_kg):
        runs, kept = plan_until_lift(
            m, teacher.path, teacher.latent, key=keys.plan(i), attempts=attempts,
            config=config, progress=progress, servo=servo,
        )  # fmt: skip
        plans[float(m)] = runs[kept].result
    return plans
