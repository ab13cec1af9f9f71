"""Static balance: the centre of mass over the feet, and the lean that brings a posture back."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.sim.balance import (
    SupportGeometry,
    balance_postures,
    lean_legs_back,
    static_support_positions,
)
from npimitate.sim.joints import JOINT_INDEX, JOINT_LIMITS
from npimitate.sim.lift_task import STAND_POSE, LiftTask, place_on_floor


def _posture(**angles: float) -> np.ndarray:
    q = STAND_POSE.copy()
    for name, value in angles.items():
        for side in "lr":
            key = f"{side}_{name}"
            q[JOINT_INDEX[key if key in JOINT_INDEX else name]] = value
    return q


# A bow with the arms reaching forward and down: the chest ahead of the toes.
BOW = _posture(waist_pitch=1.2, hip_pitch=0.9, knee_pitch=0.3, shoulder_pitch=1.2)


def _chest_axes(q: np.ndarray) -> np.ndarray:
    geometry = SupportGeometry()
    place_on_floor(geometry.model, geometry.data, geometry.kin, q)
    return geometry.data.xmat[geometry.model.body("chest").id].reshape(3, 3).copy()


def test_the_static_position_is_the_centre_of_pressure_of_the_robot_at_rest():
    # At rest the floor carries the weight under the centre of mass, so the settled robot's
    # normalised centre of pressure (its pressure sensors) must equal the static position of the
    # posture it settled in, computed from the kinematics alone.
    # (The settled joint angles are used: the servos give under the load.)
    for mass in (0.0, 0.2, 0.4):
        task = LiftTask()
        observation = task.reset(mass, _posture(shoulder_pitch=1.3, elbow=-0.3))
        assert abs(observation.pitch_rate) < 0.01  # at rest
        static = static_support_positions(observation.joint_angles[None], mass)[0]
        assert abs(static - observation.cop) < 0.04, (mass, static, observation.cop)


def test_a_heavier_object_held_in_front_moves_the_position_forward():
    reach = _posture(shoulder_pitch=1.4, elbow=-0.2)
    light = static_support_positions(reach[None], 0.0)[0]
    heavy = static_support_positions(reach[None], 1.0)[0]
    assert heavy > light + 0.1


def test_the_lean_turns_the_legs_back_and_keeps_the_chest():
    lean = 0.12
    leaned = lean_legs_back(BOW, lean)
    for side in "lr":
        assert leaned[JOINT_INDEX[f"{side}_ankle_pitch"]] == pytest.approx(
            BOW[JOINT_INDEX[f"{side}_ankle_pitch"]] - lean
        )
    hips = leaned[JOINT_INDEX["l_hip_pitch"]] - BOW[JOINT_INDEX["l_hip_pitch"]]
    waist = leaned[JOINT_INDEX["waist_pitch"]] - BOW[JOINT_INDEX["waist_pitch"]]
    assert hips + waist == pytest.approx(lean)
    np.testing.assert_allclose(_chest_axes(leaned), _chest_axes(BOW), atol=1e-9)
    before, after = static_support_positions(np.stack([BOW, leaned]))
    assert after < before


def test_the_waist_takes_the_lean_the_hips_have_no_room_for():
    q = BOW.copy()
    for side in "lr":
        q[JOINT_INDEX[f"{side}_hip_pitch"]] = JOINT_LIMITS[JOINT_INDEX["l_hip_pitch"], 1] - 0.02
    leaned = lean_legs_back(q, 0.1)
    hip_limit = JOINT_LIMITS[JOINT_INDEX["l_hip_pitch"], 1]
    assert leaned[JOINT_INDEX["l_hip_pitch"]] == pytest.approx(hip_limit)
    assert leaned[JOINT_INDEX["waist_pitch"]] - q[JOINT_INDEX["waist_pitch"]] == pytest.approx(0.08)
    np.testing.assert_allclose(_chest_axes(leaned), _chest_axes(q), atol=1e-9)


def test_balancing_brings_overhanging_postures_to_the_limit_and_leaves_the_rest_alone():
    poses = np.stack([STAND_POSE, BOW, STAND_POSE])
    before = static_support_positions(poses)
    assert before[1] > 0.5 and abs(before[0]) < 0.3
    balanced = balance_postures(poses, limit=0.0)
    assert balanced.lean[1] > 0.0 and balanced.after[1] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(balanced.before, before)
    # the standing pose is within the limit where it is already behind it
    for t in (0, 2):
        if before[t] <= 0.0:
            np.testing.assert_array_equal(balanced.joint_angles[t], poses[t])
            assert balanced.lean[t] == 0.0
    assert balanced.unbalanced_frames == 0
    within = np.stack([STAND_POSE, _posture(shoulder_pitch=1.0)])
    assert static_support_positions(within).max() < 0.5
    np.testing.assert_array_equal(balance_postures(within, limit=0.5).joint_angles, within)


def test_a_lean_the_joint_limits_stop_short_is_reported():
    q = BOW.copy()  # hips and waist 0.01 rad short of their limits: 0.01 rad of lean is left
    for side in "lr":
        q[JOINT_INDEX[f"{side}_hip_pitch"]] = JOINT_LIMITS[JOINT_INDEX["l_hip_pitch"], 1]
    q[JOINT_INDEX["waist_pitch"]] = JOINT_LIMITS[JOINT_INDEX["waist_pitch"], 1] - 0.01
    balanced = balance_postures(q[None], limit=0.0)
    assert balanced.unbalanced_frames == 1 and balanced.after[0] > 0.0
    assert balanced.lean[0] == pytest.approx(0.01)
    assert (balanced.joint_angles >= JOINT_LIMITS[:, 0] - 1e-12).all()
    assert (balanced.joint_angles <= JOINT_LIMITS[:, 1] + 1e-12).all()


@pytest.mark.parametrize(
    "poses, limit, match",
    [
        (np.zeros(25), 0.0, r"poses: expected shape \(T, 25\), got \(25,\)"),
        (np.zeros((3, 24)), 0.0, r"poses: expected shape \(T, 25\), got \(3, 24\)"),
        (np.full((2, 25), np.nan), 0.0, "poses: expected finite"),
        (np.zeros((2, 25)), 1.0, "limit: expected a position strictly between -1 and 1"),
    ],
)
def test_bad_input_is_refused_by_name(poses, limit, match):
    with pytest.raises(ValueError, match=match):
        balance_postures(poses, limit=limit)


def _bow_episode(target: np.ndarray) -> tuple[LiftTask, float]:
    """Bow smoothly from the standing pose into ``target`` over 60 steps and hold it for 40;
    returns the task and the largest chest tilt from vertical (rad)."""
    task = LiftTask()
    task.reset(0.0)
    chest = task.model.site("imu_site").id
    tilt = 0.0
    for k in range(100):
        s = min(1.0, k / 60)
        s = s * s * (3 - 2 * s)
        task.step((1 - s) * STAND_POSE + s * target)
        tilt = max(tilt, float(np.arccos(task.data.site_xmat[chest][8])))
    return task, tilt


def test_a_balanced_bow_past_horizontal_stands_and_the_unbalanced_one_falls():
    bow = _posture(waist_pitch=1.0, hip_pitch=0.8, knee_pitch=0.3, shoulder_pitch=1.2)
    balanced = balance_postures(bow[None], limit=0.0).joint_angles[0]
    task, tilt = _bow_episode(balanced)
    assert not task.failed and tilt > np.pi / 2  # the chest past horizontal is not a fall
    task, _ = _bow_episode(bow)
    assert task.failed  # over the toes: a heel lifts
