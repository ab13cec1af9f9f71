"""The lift task: reset, step, observation shapes, failure bookkeeping and input checks."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.sim.joints import JOINT_INDEX
from npimitate.sim.lift_task import (
    CONTROL_DT,
    EPISODE_STEPS,
    STAND_POSE,
    FailureBounds,
    LiftTask,
    Observation,
    pose_reached,
)
from npimitate.sim.sensors import center_of_pressure


@pytest.fixture(scope="module")
def task() -> LiftTask:
    return LiftTask()


def test_episode_timing_is_the_papers():
    assert CONTROL_DT == 0.032
    assert EPISODE_STEPS == 219
    assert EPISODE_STEPS * CONTROL_DT == pytest.approx(7.008)


def test_reset_starts_at_rest_in_the_pose(task):
    obs = task.reset(0.5)
    assert isinstance(obs, Observation)
    assert obs.joint_angles.shape == (25,)
    assert obs.gyro.shape == (3,)
    assert obs.pressures.shape == (8,)
    assert isinstance(obs.cop, float) and isinstance(obs.pitch_rate, float)
    np.testing.assert_allclose(obs.joint_angles, STAND_POSE, atol=0.05)
    assert np.abs(obs.gyro).max() < 0.01
    # the soles carry the robot plus the object: 7.16 + 0.5 kg
    assert obs.pressures.sum() == pytest.approx(7.658 * 9.81, rel=0.01)
    assert task.mass == 0.5 and not task.failed and task.fail_step == -1


def test_step_tracks_targets_and_reports_reaching_the_final_pose(task):
    task.reset(0.0)
    goal = STAND_POSE.copy()
    goal[JOINT_INDEX["neck_pan"]] = 0.5
    for _ in range(30):
        obs = task.step(goal)
    assert obs.joint_angles[JOINT_INDEX["neck_pan"]] == pytest.approx(0.5, abs=0.02)
    assert task.reached_final_pose and task.steps == 30


def test_tipping_is_a_failure_and_the_episode_freezes(task):
    task.reset(0.0)
    lean = STAND_POSE.copy()
    for side in "lr":
        lean[JOINT_INDEX[f"{side}_ankle_pitch"]] = (
            0.8  # a hard ankle swing rocks the soles off flat contact
        )
    observations = [task.step(lean) for _ in range(60)]
    assert task.failed and 0 <= task.fail_step < 60
    assert not task.reached_final_pose
    frozen = observations[task.fail_step]
    for later in observations[task.fail_step :]:
        np.testing.assert_array_equal(later.joint_angles, frozen.joint_angles)
        assert later.cop == frozen.cop


def test_a_tighter_bound_fails_sooner():
    lean = STAND_POSE.copy()
    for side in "lr":
        lean[JOINT_INDEX[f"{side}_ankle_pitch"]] = 0.3
    strict = LiftTask(FailureBounds(foot_tilt=0.01))
    loose = LiftTask(FailureBounds(foot_tilt=1.0, torso_tilt=2.5, sole_height=1.0))
    for t in (strict, loose):
        t.reset(0.0)
        for _ in range(40):
            t.step(lean)
    assert strict.failed
    assert not loose.failed or loose.fail_step > strict.fail_step


@pytest.mark.parametrize(
    "targets, match",
    [
        (np.zeros(24), r"targets: expected shape \(25,\)"),
        (np.zeros((1, 25)), r"targets: expected shape \(25,\)"),
        (np.full(25, np.nan), "targets: expected finite"),
    ],
)
def test_bad_targets_raise(task, targets, match):
    task.reset(0.0)
    with pytest.raises(ValueError, match=match):
        task.step(targets)


@pytest.mark.parametrize("mass", [-1.0, float("nan"), float("inf")])
def test_bad_mass_raises(task, mass):
    with pytest.raises(ValueError, match="mass: expected a finite mass 0-5 kg"):
        task.reset(mass)


def test_bad_pose_raises(task):
    with pytest.raises(ValueError, match=r"pose: expected shape \(25,\)"):
        task.reset(0.0, np.zeros(3))


def test_center_of_pressure_is_front_minus_back_over_total():
    front_only = np.array([1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0])
    assert center_of_pressure(front_only) == 1.0
    assert center_of_pressure(front_only[::-1].copy()) == -1.0
    assert center_of_pressure(np.array([3.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 1.0])) == pytest.approx(
        1 / 3
    )
    assert center_of_pressure(np.zeros(8)) == 0.0
    with pytest.raises(ValueError, match="pressures"):
        center_of_pressure(np.zeros(7))


def test_pose_reached_uses_the_clipped_target():
    q = STAND_POSE.copy()
    far = q.copy()
    far[JOINT_INDEX["neck_pan"]] = 5.0  # beyond the limit: the servo can only reach 1.047
    q[JOINT_INDEX["neck_pan"]] = 1.0
    assert pose_reached(q, far)
    q[JOINT_INDEX["neck_pan"]] = 0.5
    assert not pose_reached(q, far)
