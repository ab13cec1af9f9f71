"""Batched rollouts: shapes, determinism, batch = one by one = LiftTask, failures, input checks."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.sim.joints import JOINT_INDEX
from npimitate.sim.lift_task import STAND_POSE, FailureBounds, LiftTask, TaskKinematics
from npimitate.sim.robot import load_model
from npimitate.sim.rollout import RolloutResult, closed_loop, rollout

T = 40


def _lift_plan(steps: int = T) -> np.ndarray:
    """Arms from the start pose up to the front, ``(steps, 25)``."""
    goal = STAND_POSE.copy()
    for side in "lr":
        goal[JOINT_INDEX[f"{side}_shoulder_pitch"]] = 1.4
        goal[JOINT_INDEX[f"{side}_elbow"]] = -0.3
    w = np.clip(np.arange(1, steps + 1) / (0.7 * steps), 0.0, 1.0)[:, None]
    return (1 - w) * STAND_POSE + w * goal


def _tip_plan(steps: int = T) -> np.ndarray:
    plan = np.repeat(STAND_POSE[None], steps, axis=0)
    for side in "lr":
        plan[steps // 4 :, JOINT_INDEX[f"{side}_ankle_pitch"]] = 0.8
    return plan


@pytest.fixture(scope="module")
def batch() -> tuple[np.ndarray, np.ndarray, RolloutResult]:
    actions = np.stack([_lift_plan(), _lift_plan(), _tip_plan()])
    masses = np.array([0.0, 0.3, 0.3])
    return actions, masses, rollout(actions, masses, nthread=2)


def test_shapes(batch):
    _, _, r = batch
    assert r.joint_angles.shape == (3, T, 25)
    assert r.gyro.shape == (3, T, 3)
    assert r.pressures.shape == (3, T, 8)
    for name in ("pitch_rate", "cop"):
        assert getattr(r, name).shape == (3, T)
    assert r.failed.dtype == bool and r.reached_final_pose.dtype == bool
    assert r.fail_step.shape == (3,)
    np.testing.assert_array_equal(r.pitch_rate, r.gyro[..., 1])


def test_outcomes(batch):
    _, _, r = batch
    assert list(r.failed) == [False, False, True]
    assert list(r.reached_final_pose) == [True, True, False]
    assert r.fail_step[0] == r.fail_step[1] == -1 and r.fail_step[2] >= T // 4
    # after the failure the row repeats the failing step
    s = r.fail_step[2]
    frozen = np.repeat(r.joint_angles[2, s : s + 1], T - s, axis=0)
    np.testing.assert_array_equal(r.joint_angles[2, s:], frozen)
    # the heavier object loads the soles more and pushes the COP toward the toes
    assert r.pressures[1, -1].sum() > r.pressures[0, -1].sum() + 0.25 * 9.81
    assert r.cop[1, -1] > r.cop[0, -1] + 0.2


def test_same_inputs_same_outputs_and_batch_equals_one_by_one(batch):
    actions, masses, r = batch
    again = rollout(actions, masses, nthread=1)
    for name in RolloutResult._fields:
        np.testing.assert_array_equal(getattr(again, name), getattr(r, name), err_msg=name)
    for b in range(len(masses)):
        one = rollout(actions[b : b + 1], masses[b : b + 1])
        for name in RolloutResult._fields:
            np.testing.assert_array_equal(getattr(one, name)[0], getattr(r, name)[b], err_msg=name)


def test_rollout_equals_stepping_the_task(batch):
    actions, masses, r = batch
    task = LiftTask()
    task.reset(masses[1])
    observations = [task.step(a) for a in actions[1]]
    np.testing.assert_array_equal([o.joint_angles for o in observations], r.joint_angles[1])
    np.testing.assert_array_equal([o.cop for o in observations], r.cop[1])
    np.testing.assert_array_equal([o.gyro for o in observations], r.gyro[1])


def test_closed_loop_replays_an_open_loop_plan_exactly(batch):
    actions, masses, r = batch
    counter = {"t": 0}

    def replay(obs):
        a = actions[2][counter["t"] % T]
        counter["t"] += 1
        return a

    c = closed_loop(replay, masses[2:], steps=T)
    for name in RolloutResult._fields:
        np.testing.assert_array_equal(getattr(c, name)[0], getattr(r, name)[2], err_msg=name)
    # a failed row stops calling the controller
    assert counter["t"] == r.fail_step[2] + 1


def test_diverged_state_is_a_failure_not_an_exception():
    model = load_model()
    kin = TaskKinematics(model)
    state = np.zeros((2, kin.nstate))
    sensordata = np.zeros((2, model.nsensordata))
    sensordata[:, kin.sensors.torso_zaxis[2]] = 1.0
    sensordata[:, kin.sensors.foot_zaxes[:, 2]] = 1.0
    sensordata[:, kin.sensors.sole_positions[:, 2]] = kin.sole_rest_height
    state[1, kin.qpos_start] = np.nan
    np.testing.assert_array_equal(kin.failure(state, sensordata, FailureBounds()), [False, True])


@pytest.mark.parametrize(
    "actions, masses, match",
    [
        (np.zeros((2, 5, 24)), [0.0, 0.0], r"actions: expected shape \(2, T, 25\)"),
        (np.zeros((1, 5, 25)), [0.0, 0.0], r"actions: expected shape \(2, T, 25\)"),
        (np.full((1, 5, 25), np.nan), [0.0], "actions: expected finite"),
        (np.zeros((1, 5, 25)), [-0.5], r"masses\[0\]: expected a finite mass 0-5 kg"),
        (np.zeros((1, 5, 25)), [np.nan], r"masses\[0\]: expected a finite mass 0-5 kg"),
        (np.zeros((1, 5, 25)), [[0.0]], r"masses: expected shape \(B,\)"),
    ],
)
def test_bad_input_raises(actions, masses, match):
    with pytest.raises(ValueError, match=match):
        rollout(actions, np.asarray(masses, dtype=float))


def test_closed_loop_rejects_a_bad_controller_output():
    with pytest.raises(ValueError, match="controller output"):
        closed_loop(lambda obs: np.zeros(3), [0.0], steps=2)
