"""``lift``'s planning attempts: a mass whose plan does not do the lift within the planner's budget
is planned again from the teacher with a fresh planning key; which plan is kept, and what is
recorded.

The planner is replaced by a stand-in that returns prescribed outcomes, so these tests check the
run's bookkeeping (keys tried, plan kept, ``plan.json``), not planning itself."""

from __future__ import annotations

import dataclasses
import json
import types

import jax
import numpy as np
import pytest

from npimitate.experiment import LiftExperimentConfig, planning_runs
from npimitate.experiment.holding import HoldingMap
from npimitate.experiment.lift_result import PROBE_INDEX
from npimitate.experiment.run_keys import RunKeys
from npimitate.experiment.run_writer import write_plans
from npimitate.experiment.stage_results import HoldingStage
from npimitate.experiment.stages.probe import probe_stage


def key_id(key) -> tuple:
    return tuple(int(v) for v in jax.random.key_data(key))


def planning_key(seed: int, index: int, attempt: int) -> tuple:
    """The key of the ``attempt``-th planning run of the ``index``-th mass of a run's ``seed``."""
    return key_id(jax.random.fold_in(RunKeys.from_seed(seed).plan(index), attempt))


@dataclasses.dataclass
class Outcome:
    """What the stand-in planner returns: only the fields planning reads."""

    mass_kg: float
    stable: bool
    lifts: bool
    key: tuple
    plan_trials: int = 10
    seconds: float = 2.0
    reason: str = "stable, not accepted"

    def metrics(self) -> dict:
        return {"mass_kg": self.mass_kg, "stable": self.stable, "trials": self.plan_trials}


class Demonstration:
    def balance_record(self):
        return None

    def pace_record(self):
        return None


class Teacher(types.SimpleNamespace):
    def balance_record(self):
        return None


def plan_with(monkeypatch, tmp_path, outcomes, attempts, seed=3, holding=None):
    """Plan 1.0 kg (mass index 1) in a fresh run whose planner yields ``outcomes`` in turn, as
    ``(stable, lifts)`` pairs; returns the kept result, the planning keys and ``plan.json``."""
    seeds = []

    def planner(mass, teacher, latent, *, key, config, progress, accept, env, balance=None):
        stable, lifts = outcomes[len(seeds)]
        seeds.append(key_id(key))
        return Outcome(mass, stable, lifts, key_id(key))

    monkeypatch.setattr(planning_runs, "plan_for_mass", planner)
    written = {}  # plan folder -> the planning key of the result written there

    def write(folder, result):
        written[folder.relative_to(tmp_path / "run" / "plans")] = result.key
        return {}

    monkeypatch.setattr("npimitate.io.plan_io.write_planning_result", write)
    monkeypatch.setattr(planning_runs, "plan_completes_lift", lambda r, z, t: r.stable and r.lifts)
    monkeypatch.setattr(planning_runs, "lift_test", lambda latent, teacher: None)
    config = LiftExperimentConfig(seed=seed, plan_attempts=attempts)
    run = types.SimpleNamespace(config=config, written={}, seeds=seeds,
                                teacher=Teacher(demo=Demonstration()))  # fmt: skip
    held = None if holding is None else holding.maps["offering"].holds(1.0)
    planned = planning_runs.plan_mass(
        1.0, np.zeros((5, 2)), None, RunKeys.from_seed(seed).plan(1), planner=config.planner,
        attempts=attempts, servo=config.servo, held=held, log=lambda message: None,
    )  # fmt: skip
    write_plans(tmp_path / "run", {1.0: planned}, run.teacher, config)
    summary = json.loads((tmp_path / "run" / "plans" / "1p00kg" / "plan.json").read_text())
    run.written = {str(folder): seed for folder, seed in written.items()}
    return planned, seeds, summary, run


def test_a_plan_that_does_not_lift_is_planned_again_with_a_fresh_seed(monkeypatch, tmp_path):
    planned, seeds, summary, run = plan_with(
        monkeypatch, tmp_path, [(True, False), (True, True)], attempts=2
    )
    assert seeds == [planning_key(3, 1, 0), planning_key(3, 1, 1)]  # a fresh key per attempt
    result = planned.result
    assert result.key == planning_key(3, 1, 1) and result.lifts  # the lifting plan is kept
    assert summary["attempt"] == 1 and summary["attempts"] == 2
    assert planned.completes_lift is True
    assert len(planned.runs) == 2 and planned.seconds == 4.0  # both attempts' seconds
    # the attempt not kept is a plan folder of its own, with its attempt and the attempt count
    assert run.written == {
        "1p00kg": planning_key(3, 1, 1),
        "1p00kg/attempt-1": planning_key(3, 1, 0),
    }
    first = json.loads((tmp_path / "run/plans/1p00kg/attempt-1/plan.json").read_text())
    assert first["attempt"] == 0 and first["completes_lift"] is False
    assert first["attempts"] == 2


def test_a_plan_that_lifts_at_once_is_planned_once(monkeypatch, tmp_path):
    _, seeds, summary, run = plan_with(monkeypatch, tmp_path, [(True, True)], attempts=3)
    assert seeds == [planning_key(3, 1, 0)] and summary["attempts"] == 1
    assert run.written == {"1p00kg": planning_key(3, 1, 0)}


def test_without_a_lift_the_first_stable_plan_is_kept(monkeypatch, tmp_path):
    outcomes = [(False, False), (True, False), (True, False)]
    planned, seeds, summary, run = plan_with(monkeypatch, tmp_path, outcomes, attempts=3)
    assert len(seeds) == 3 and summary["attempts"] == 3
    result = planned.result
    assert result.key == seeds[1] and result.stable and not result.lifts
    assert planned.completes_lift is False
    assert sorted(run.written) == ["1p00kg", "1p00kg/attempt-1", "1p00kg/attempt-3"]


def test_one_attempt_plans_once_even_without_a_lift(monkeypatch, tmp_path):
    planned, seeds, _, _ = plan_with(monkeypatch, tmp_path, [(True, False)], attempts=1)
    assert seeds == [planning_key(3, 1, 0)] and not planned.result.lifts


def holding_at_offer(held_kg):
    """A holding map near the offering pose in which the one posture holds ``held_kg`` of the
    masses 0, 0.5 and 1.0 kg."""
    masses = np.array([0.0, 0.5, 1.0])
    held = np.isin(masses, held_kg)[None]
    maps = {"offering": HoldingMap(np.zeros((1, 2)), masses, held, np.zeros(2), 0.5, 90)}
    return HoldingStage(maps, {})


def test_a_mass_no_posture_holds_at_the_offer_is_planned_once(monkeypatch, tmp_path):
    outcomes = [(True, False), (True, True)]
    _, seeds, summary, _ = plan_with(
        monkeypatch, tmp_path, outcomes, attempts=2, holding=holding_at_offer([0.0, 0.5])
    )
    assert seeds == [planning_key(3, 1, 0)] and summary["attempts"] == 1
    # held there: planned again as usual
    _, seeds, summary, _ = plan_with(
        monkeypatch, tmp_path / "held", outcomes, attempts=2, holding=holding_at_offer([1.0])
    )
    assert seeds == [planning_key(3, 1, 0), planning_key(3, 1, 1)] and summary["attempts"] == 2


def test_holding_map_holds_answers_only_for_masses_tried():
    offer = holding_at_offer([0.5]).maps["offering"]
    assert offer.holds(0.5) is True and offer.holds(1.0) is False and offer.holds(0.7) is None


@pytest.mark.parametrize("attempts", [0, 11, True, 1.5])
def test_plan_attempts_out_of_range_is_refused(attempts):
    with pytest.raises(ValueError, match="plan_attempts"):
        LiftExperimentConfig(plan_attempts=attempts)


def test_the_limit_probe_reuses_a_plan_the_run_made(monkeypatch, tmp_path):
    """Where the policy fails at its own training mass, the probe's mass is that mass: the
    training plan answers, and nothing is planned again."""
    outcomes = [(True, True), (True, False)]  # the training plan's, then a probe's
    trained, seeds, _, run = plan_with(monkeypatch, tmp_path, outcomes, attempts=1)
    policy_run = {"stable_range_kg": [0.0, 0.9], "masses_kg": [0.0, 0.5, 0.9, 1.0, 1.1]}
    plans = {0.0: None, 1.0: trained}
    teacher = np.zeros((5, 2))
    probe_key = RunKeys.from_seed(3).plan(PROBE_INDEX)
    probe = probe_stage(
        policy_run, teacher, None, plans, probe_key, planner=run.config.planner,
        attempts=run.config.plan_attempts, servo=run.config.servo, log=lambda message: None,
    )
    assert probe.record == {"mass_kg": 1.0, "stable_plan_exists": True,
                            "plan_completes_lift": True, "verdict": "policy's limit",
                            "planned": False, "planning_runs": None}  # fmt: skip
    assert probe.planned is None and seeds == [
        planning_key(3, 1, 0)
    ]  # no planning run beyond the training's
    # a mass the run has not planned is planned for the probe
    policy_run = {**policy_run, "stable_range_kg": [0.0, 1.0]}
    probe = probe_stage(
        policy_run, teacher, None, plans, probe_key, planner=run.config.planner,
        attempts=run.config.plan_attempts, servo=run.config.servo, log=lambda message: None,
    )
    assert probe.record["mass_kg"] == 1.1 and probe.record["planned"] is True
    assert probe.record["verdict"].startswith("robot's limit")  # it stood without lifting
    assert probe.planned.mass_kg == 1.1 and probe.record["planning_runs"] == 1
    assert seeds == [planning_key(3, 1, 0), planning_key(3, PROBE_INDEX, 0)]  # the probe's key
    # two attempts: the probe plans again from the teacher, as a training mass would
    outcomes.extend([(True, False), (True, False)])
    probe = probe_stage(
        policy_run, teacher, None, plans, probe_key, planner=run.config.planner, attempts=2,
        servo=run.config.servo, log=lambda message: None,
    )
    assert probe.record["planning_runs"] == 2
    assert seeds[-2:] == [planning_key(3, PROBE_INDEX, 0), planning_key(3, PROBE_INDEX, 1)]


def test_the_run_plans_the_probe_with_its_own_attempts():
    assert LiftExperimentConfig().probe_attempts == 1
    assert LiftExperimentConfig().plan_attempts == 3
    with pytest.raises(ValueError, match="probe_attempts"):
        LiftExperimentConfig(probe_attempts=0)


def test_the_plan_command_plans_again_and_keeps_the_lifting_run(monkeypatch, tmp_path):
    """``npimitate plan --plan-attempts 3``: the same attempt rule as ``lift``'s, from the
    command's own seed (the planning keys of a run's first mass); the kept plan in ``--out``, the
    other runs in ``attempt-K``."""
    from npimitate.cli import main

    seeds, outcomes = [], [(True, False), (True, True)]

    def planner(mass, teacher, latent, *, key, config, progress, accept, env, balance=None):
        stable, lifts = outcomes[len(seeds)]
        seeds.append(key_id(key))
        return Outcome(mass, stable, lifts, key_id(key))

    teacher = Teacher(demo=Demonstration(), latent=None, path=np.zeros((5, 2)))
    monkeypatch.setattr(planning_runs, "plan_for_mass", planner)
    monkeypatch.setattr("npimitate.experiment.teacher.load_teacher",
                        lambda demo, seed, **rules: teacher)  # fmt: skip
    monkeypatch.setattr(planning_runs, "plan_completes_lift", lambda r, z, t: r.stable and r.lifts)
    monkeypatch.setattr(planning_runs, "lift_test", lambda latent, teacher: None)
    monkeypatch.setattr("npimitate.io.plan_io.write_planning_result", lambda folder, result: {})
    monkeypatch.setattr("npimitate.io.plan_io.trials_dataset", lambda result: None)
    monkeypatch.setattr("npimitate.report.figures.planning.save_planning_figure",
                        lambda ds, path: None)  # fmt: skip
    out = tmp_path / "plan"
    args = ["plan", "--mass", "1.0", "--seed", "7", "--demo", "synthetic", "--plan-attempts", "3",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    assert seeds == [planning_key(7, 0, 0), planning_key(7, 0, 1)]  # stops at the first lift
    kept = json.loads((out / "plan.json").read_text())
    assert kept["attempt"] == 1 and kept["completes_lift"] is True
    assert kept["attempts"] == 2 and kept["demo"] == "synthetic"
    first = json.loads((out / "attempt-1" / "plan.json").read_text())
    assert first["attempt"] == 0 and first["completes_lift"] is False
    assert not (out / "attempt-2").exists()


def test_a_mass_no_lean_balances_is_planned_once_without_a_lean_prior(monkeypatch):
    from npimitate.inference.balance import UnbalancedDemonstrationError
    from npimitate.inference.planner_config import PlannerConfig

    class Leaning:
        added_axes = 1

    def refuse(*args, **kwargs):
        raise UnbalancedDemonstrationError("at frame 0 (every hold tipped over), no lean ...")

    seen = []

    def planner(mass, teacher, latent, *, key, config, progress, accept, env, balance=None):
        seen.append((config.balance_phases, balance))
        return Outcome(mass, False, False, key_id(key))

    monkeypatch.setattr(planning_runs, "learn_balance", refuse)
    monkeypatch.setattr(planning_runs, "plan_for_mass", planner)
    monkeypatch.setattr(planning_runs, "plan_completes_lift", lambda result, *a: False)
    logged = []
    runs, kept = planning_runs.plan_until_lift(
        2.0, np.zeros((3, 3)), Leaning(), key=jax.random.PRNGKey(0), attempts=3,
        config=PlannerConfig.quick(), log=logged.append,
    )  # fmt: skip
    assert seen == [(0, None)]  # once, no holds, no lean prior
    assert len(runs) == 1 and "every hold tipped over" in runs[0].result.reason
    assert any("planning once without a lean prior" in line for line in logged)
