"""The lift experiment's stages before the policy: the robot's holding maps, the planned masses and
the limit probe. Each is a function of plain values that returns a plain result; none writes a
file (``npimitate.experiment.run_writer`` does)."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from npimitate.experiment.holding import HoldingMap, holding_record, lift_pose_holding
from npimitate.experiment.lift_config import LiftExperimentConfig
from npimitate.experiment.planning_runs import PlanningRun, plan_until_lift
from npimitate.inference.planning_result import PlanningResult
from npimitate.progress import ProgressCallback, silent

# The limit probe's planning key is ``RunKeys.plan(PROBE_INDEX)``, apart from the masses'.
PROBE_INDEX = 99


def swept_masses(config: LiftExperimentConfig) -> list[float]:
    """The evaluation sweeps' masses. The training masses are always swept: "does the policy hold
    what it was trained on" must be measured, not inferred from the neighbouring masses of a
    coarse sweep."""
    return sorted({float(m) for m in (*config.sweep_masses_kg, *config.train_masses_kg)})


HOLDING_KG = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5)
"""The holding map's masses, with the planned ones: every 0.25 kg up to 1.5 kg and 0.5 kg steps
beyond (each posture is held at every lean of the lean axis too, so a finer grid costs
minutes)."""


def holding_masses(config: LiftExperimentConfig) -> list[float]:
    """The masses the holding map holds: ``HOLDING_KG`` up to the heaviest swept mass, that one,
    and every planned mass."""
    top = max(swept_masses(config))
    return sorted({float(m) for m in (*HOLDING_KG, top, *planned_masses(config)) if m <= top})


def planned_masses(config: LiftExperimentConfig) -> list[float]:
    """The masses a run plans, in planning order: the training masses, then the comparison
    mass."""
    return list(dict.fromkeys([*config.train_masses_kg, config.compare_mass_kg]))


@dataclasses.dataclass(frozen=True)
class HoldingStage:
    """The holding maps near the lift test's key poses (pose -> ``HoldingMap``) and their
    ``holding_map.json`` record."""

    maps: dict[str, HoldingMap]
    record: dict

    @property
    def robot_limit(self) -> dict:
        """``report.json``'s ``robot_limit``."""
        return self.record["robot_limit"]


def holding_stage(
    config: LiftExperimentConfig, latent, teacher: np.ndarray, *,
    progress: ProgressCallback = silent, log=print,
) -> HoldingStage | None:  # fmt: skip
    """Which masses (``holding_masses``) postures that pass the lift test can hold still
    (``npimitate.experiment.holding``); None where ``config.holding_grid`` is 0."""
    if not config.holding_grid:
        return None
    maps = lift_pose_holding(
        latent, teacher, holding_masses(config), per_axis=config.holding_grid, progress=progress,
        servo=config.servo,
    )  # fmt: skip
    stage = HoldingStage(maps, holding_record(maps, config.servo))
    limit = stage.robot_limit["max_held_kg"]
    log(
        "holding map: "
        + ("no posture near the offering pose holds any swept mass" if limit is None else
           f"the heaviest mass a posture near the offering pose holds still is {limit:g} kg")
    )  # fmt: skip

    def above(held):
        heavier = [m for m in config.train_masses_kg if held is None or m > held + 1e-9]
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


@dataclasses.dataclass(frozen=True)
class PlannedMass:
    """Every planning run of one mass (``plan_until_lift``) and the index of the one kept."""

    mass_kg: float
    runs: tuple[PlanningRun, ...]
    kept: int

    @property
    def result(self) -> PlanningResult:
        return self.runs[self.kept].result

    @property
    def completes_lift(self) -> bool:
        return bool(self.runs[self.kept].completes_lift)

    @property
    def seconds(self) -> float:
        """Every planning run's seconds."""
        return float(sum(run.result.seconds for run in self.runs))

    def record(self) -> dict:
        """``report.json``'s entry of the mass in ``plans``."""
        result = self.result
        return {
            "mass_kg": float(self.mass_kg),
            "stable": bool(result.stable),
            "completes_lift": self.completes_lift,
            "trials": int(result.plan_trials),  # of the attempt kept
            "attempts": len(self.runs),
            "exploration_rollouts": int(sum(t.kind == "explore" for t in result.trials)),
            # the static holds that learned where the robot balances (once per mass), and the
            # lean they gave as the plan's prior beside the plan's own
            "balance_holds": 0 if result.balance is None else result.balance.holds,
            "lean": result.lean_record(),
            "seconds": self.seconds,
            # the low-rank SVI posterior's checks (inference.svi.fit_plan_posterior)
            "posterior_converged": (  # None: no posterior, or not checked
                None if result.posterior is None else result.posterior.diagnostics["converged"]
            ),
        }


def plan_stage(
    config: LiftExperimentConfig, mass: float, teacher: np.ndarray, latent, key: jax.Array, *,
    holding: HoldingStage | None = None, progress: ProgressCallback = silent, log=print,
) -> PlannedMass:  # fmt: skip
    """Plan ``mass`` from the planning ``key`` (``RunKeys.plan``) with ``config.plan_attempts``
    attempts; a mass that no posture near the offering pose holds still (``holding``) is planned
    once: no plan of it can end the lift."""
    attempts = config.plan_attempts
    held = None if holding is None else holding.maps["offering"].holds(mass)
    if attempts > 1 and held is False:
        attempts = 1  # no plan of it can end the lift: a second planning run is time lost
        log(
            f"plan {mass:g} kg: planned once, not {config.plan_attempts} times: no posture near "
            "the offering pose holds it still (holding map)"
        )
    runs, kept = plan_until_lift(
        mass, teacher, latent, key=key, attempts=attempts,
        config=config.planner, progress=progress, log=log, servo=config.servo,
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


@dataclasses.dataclass(frozen=True)
class LimitProbe:
    """The limit probe's ``report.json`` record and the plan it made (None: the run had planned
    that mass already)."""

    record: dict
    planned: PlannedMass | None


def probe_stage(
    config: LiftExperimentConfig, policy_run: dict, teacher: np.ndarray, latent,
    plans: dict[float, PlannedMass], key: jax.Array, *, holding: HoldingStage | None = None,
    progress: ProgressCallback = silent, log=print,
) -> LimitProbe | None:  # fmt: skip
    """Plan at the first swept mass above the policy's stable range: whose limit is it?

    Where the run has planned that mass already (a training mass the policy fails at, or the
    comparison mass), its plan answers and nothing is planned again: planning it again would
    replace the plan the run trained on or compared with. The record's ``planned`` says which it
    was. ``key``: the planning key of a mass planned here (``RunKeys.plan(PROBE_INDEX)``)."""
    rng = policy_run["stable_range_kg"]
    if rng is None:
        return None
    above = [m for m in policy_run["masses_kg"] if m > rng[1] + 1e-9]
    if not above:
        return None
    mass = above[0]
    known = [m for m in plans if abs(m - mass) < 1e-9]
    planned = None
    if known:
        answer = plans[known[0]]
    else:
        answer = planned = plan_stage(
            config, mass, teacher, latent, key, holding=holding, progress=progress,
            log=log,
        )
    # a plan that stands without doing the lift is no lift the policy failed to find
    if answer.completes_lift:
        verdict = "policy's limit"
    elif answer.result.stable:
        verdict = "robot's limit (a stable plan, but it does not complete the lift)"
    else:
        verdict = "robot's limit (no stable plan found)"
    record = {"mass_kg": float(mass), "stable_plan_exists": bool(answer.result.stable),
              "plan_completes_lift": answer.completes_lift, "verdict": verdict,
              "planned": planned is not None}  # fmt: skip
    return LimitProbe(record, planned)
