"""The baselines the GP policy is compared with: each runs as the policy does, a plan replayed
open loop sends what a batched rollout of it sends, and the lookups read only the sensed load."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.experiment.baselines import (
    BaselineRuns,
    FrozenCopController,
    PlanController,
    nearest_by_load,
    open_loop_outcomes,
)
from npimitate.experiment.controller import PolicyController
from npimitate.experiment.histories import History, rest_foot_force, start_load
from npimitate.inference.joint_targets import LEAD_IN_STEPS, joint_targets
from npimitate.inference.posture_fit import pca_latent_space
from npimitate.sim.joints import JOINT_LIMITS
from npimitate.sim.lift_task import STAND_POSE, LiftTask, Observation
from npimitate.sim.rollout import closed_loop, rollout

STEPS = 24


@pytest.fixture(scope="module")
def latent():
    t = np.linspace(0.0, 1.0, 60)
    q = np.tile(np.asarray(STAND_POSE), (60, 1))
    q[:, 13] += 0.6 * t  # both shoulders rise a little
    q[:, 17] += 0.6 * t
    q[:, 0] += 0.2 * np.sin(2 * t)
    return pca_latent_space(q, latent_dim=2, joint_limits=JOINT_LIMITS)


def _plan(latent, shift=0.0):
    z = np.asarray(latent.encode(np.asarray(STAND_POSE)[None]))[0]
    return np.tile(z, (STEPS, 1)) + np.linspace(0.0, shift, STEPS)[:, None]


def test_a_replayed_plan_sends_the_targets_of_its_batched_rollout(latent):
    plan = _plan(latent, 0.3)
    masses = np.array([0.0, 0.5])
    batched = rollout(joint_targets(latent, plan[None].repeat(2, 0), STAND_POSE), masses)
    controller = PlanController(latent, [plan])
    for i, mass in enumerate(masses):  # one episode at a time, as the baselines run them
        controller.reset()
        replayed = closed_loop(controller, np.array([mass]), STEPS)
        np.testing.assert_array_equal(replayed.joint_angles[0], batched.joint_angles[i])
        np.testing.assert_array_equal(replayed.cop[0], batched.cop[i])
    # the first target is the standing pose: the lead-in blends out of it
    assert LEAD_IN_STEPS > 1
    np.testing.assert_allclose(joint_targets(latent, plan, STAND_POSE)[0], STAND_POSE)


def test_open_loop_outcomes_are_the_closed_loop_replay_s(latent):
    from npimitate.experiment.lift_criterion import completed_lifts

    plans = [_plan(latent, 0.0), _plan(latent, 0.4)]
    controller = PlanController(latent, plans, nearest_by_load(
        [History(0.0, np.zeros((STEPS, 1)), plans[0]), History(1.0, np.zeros((STEPS, 1)),
                                                                plans[1])]))  # fmt: skip
    teacher = plans[1]
    offsets = np.full((STEPS, 2), 0.01)
    start = STAND_POSE + 0.005
    batched = open_loop_outcomes(controller, [0.0, 1.0], latent, teacher, offsets=offsets,
                                 pose=start)  # fmt: skip
    from npimitate.experiment.perturbation import PerturbedController

    one_by_one = []
    for mass in (0.0, 1.0):
        controller.reset()
        result = closed_loop(PerturbedController(controller, offsets), np.array([mass]), STEPS,
                             pose=start)  # fmt: skip
        one_by_one.append(completed_lifts(result, latent, teacher)[0])
    np.testing.assert_array_equal(batched, one_by_one)


def test_the_nearest_plan_is_chosen_by_the_load_the_feet_sense():
    histories = [History(m, np.zeros((3, 1)), np.zeros((3, 2))) for m in (0.0, 1.0)]
    choose = nearest_by_load(histories)
    task = LiftTask()
    assert [choose(task.reset(m)) for m in (0.0, 0.4, 0.6, 1.5)] == [0, 0, 1, 1]
    # the lookup is of sensed quantities: the loads the feet felt at the training masses' resets
    assert start_load(1.0) > start_load(0.0) == pytest.approx(0.0, abs=1e-3)
    assert rest_foot_force() > 0


def test_a_frozen_cop_input_is_the_nearest_history_s_whatever_the_feet_sense(latent):
    steps = 4
    cop_light, cop_heavy = np.array([0.1, 0.2, 0.3, 0.4]), np.array([-0.1, -0.2, -0.3, -0.4])
    phase = np.arange(steps) / (steps - 1)

    def history(mass, cop):
        states = np.column_stack([cop, np.full(steps, start_load(mass)), phase])
        return History(mass, states, np.zeros((steps, 2)), inputs="cop+load+phase",
                       postures=np.zeros((steps, 2)))  # fmt: skip

    histories = [history(0.0, cop_light), history(1.0, cop_heavy)]
    policy = PolicyController(
        latent, lambda s: (np.zeros(2), np.full(2, 1e-4)), np.zeros((steps, 2)),
        phase_steps=steps, features=("cop", "load", "phase"), rest_force_n=rest_foot_force(),
    )  # fmt: skip
    frozen = FrozenCopController(policy, histories)
    heavy = LiftTask().reset(1.0)
    for _t in range(steps):
        obs = Observation(heavy.joint_angles, heavy.gyro, heavy.pressures, cop=0.9,
                          pitch_rate=0.0)  # fmt: skip
        frozen(obs)
    np.testing.assert_allclose(frozen.states[:, 0], cop_heavy)  # not the sensed 0.9
    np.testing.assert_allclose(frozen.states[:, 2], phase)


def test_a_range_that_reaches_the_sweep_s_top_is_censored():
    runs = BaselineRuns(
        masses_kg=[0.0, 0.5, 1.0], perturbed_masses_kg=[0.0], trained_on_kg=[0.0, 1.0],
        lifted={"a": np.array([True, True, True]), "b": np.array([True, False, True])},
        perturbed={"a": np.array([[True], [False]]), "b": np.array([[False], [False]])},
        scale=0.1, start_sigma_rad=0.02,
    )  # fmt: skip
    record = runs.record()
    a, b = record["controllers"]["a"], record["controllers"]["b"]
    assert a["censored"] and a["max_stable_mass_kg"] == 1.0 and a["perturbed_total"] == 1
    assert not b["censored"] and b["max_stable_mass_kg"] == 0.0 and b["perturbed_completed"] == [0]
    assert record["perturbed_runs"] == 2
