"""What the lift experiment's stages return (``npimitate.experiment.stages``): frozen results that
the later stages read and that ``npimitate.experiment.lift_report`` turns into ``report.json``.
None of them writes a file or builds a record of its own."""

from __future__ import annotations

import dataclasses

from npimitate.inference.planning_result import PlanningResult


@dataclasses.dataclass(frozen=True)
class HoldingStage:
    """The holding maps near the lift test's key poses (pose -> ``HoldingMap``) and their
    ``holding_map.json`` record (``holding.holding_record``)."""

    maps: dict
    record: dict

    @property
    def robot_limit(self) -> dict:
        """``report.json``'s ``robot_limit``."""
        return self.record["robot_limit"]


@dataclasses.dataclass(frozen=True)
class PlannedMass:
    """Every planning run of one mass (``planning_runs.plan_until_lift``) and the index of the
    one kept."""

    mass_kg: float
    runs: tuple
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


@dataclasses.dataclass(frozen=True)
class PolicyFit:
    """The GP policy as configured (``policy_choice.fit_policy_as_configured``), the linear
    baseline, their hold-out MSEs, the closed-loop noise selection's candidates (None: not
    selected) and how the policy was made (``policy_choice.policy_description``)."""

    policy: object
    linear: object
    holdout_mse: dict
    noise_selection: list | None
    description: dict


@dataclasses.dataclass(frozen=True)
class NutsStage:
    """NUTS over the policy's hyperparameters (``GPPolicyPosterior``) and its ArviZ checks."""

    posterior: object
    checks: dict


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """The evaluation sweeps (``sweeps.MassSweeps``), the policy's controller and its
    ``report.json`` record (``policy``: how it was made, its gate and its sweep)."""

    sweeps: object
    controller: object
    policy: dict


@dataclasses.dataclass(frozen=True)
class Comparison:
    """The paper's figure-6 comparison at an untrained mass (``evaluation.policy_vs_plan``): its
    ``report.json`` record and its rollouts (``evaluation.ComparisonRuns``)."""

    record: dict
    runs: object


@dataclasses.dataclass(frozen=True)
class LimitProbe:
    """The limit probe's ``report.json`` record and the plan it made (None: the run had planned
    that mass already)."""

    record: dict
    planned: PlannedMass | None
