"""Servo profiles: set on compiled models, passed explicitly, and what each one holds."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.experiment.demonstration import load_demonstration
from npimitate.sim.joints import JOINT_INDEX
from npimitate.sim.lift_task import CONTROL_DT, STAND_POSE, LiftTask, substep_targets
from npimitate.sim.robot import (
    COMPLIANT,
    GRIP_SUFFIX,
    RIGID,
    SERVO_PROFILES,
    ServoProfile,
    load_model,
    read_servo_gains,
    set_servo_gains,
)
from npimitate.sim.rollout import rollout

STIFF = ServoProfile(kp=150.0, kv=5.0)


def test_the_compliant_profile_is_the_one_written_in_the_model_file():
    model = load_model()
    assert read_servo_gains(model) == COMPLIANT == ServoProfile(kp=40.0, kv=2.0)
    assert COMPLIANT.name == "compliant" and RIGID.name == "rigid" and STIFF.name == "custom"
    assert set(SERVO_PROFILES) == {"compliant", "rigid"}


def test_a_profile_round_trips_through_its_record():
    for servo in (COMPLIANT, RIGID, STIFF):
        record = servo.as_dict()
        assert record["servo_profile"] == servo.name
        assert ServoProfile.from_dict(record) == servo
    # a record without the interpolation key is of a servo that did not interpolate
    assert ServoProfile.from_dict({"servo_kp": 40.0, "servo_kv": 2.0}) == COMPLIANT


def test_setting_gains_changes_the_joint_servos_and_leaves_the_grips():
    model = load_model()
    grips = [i for i in range(model.nu) if model.actuator(i).name.endswith(GRIP_SUFFIX)]
    before = model.actuator_gainprm[grips, 0].copy()
    set_servo_gains(model, STIFF)
    assert read_servo_gains(model) == ServoProfile(kp=150.0, kv=5.0)
    np.testing.assert_array_equal(model.actuator_gainprm[grips, 0], before)
    # a position servo: force = kp (target - q) - kv qdot
    servo = model.actuator("l_knee_pitch").id
    np.testing.assert_array_equal(model.actuator_biasprm[servo, :3], [0.0, -150.0, -5.0])


def test_substep_targets_hold_or_ramp_to_the_new_target():
    previous, target = np.zeros(3), np.array([8.0, -4.0, 0.0])
    held = substep_targets(previous, target, 8, COMPLIANT)
    np.testing.assert_array_equal(held, np.broadcast_to(target, (8, 3)))
    ramp = substep_targets(previous, target, 8, RIGID)
    np.testing.assert_allclose(ramp[:, 0], np.arange(1.0, 9.0))  # linear, ends on the target
    np.testing.assert_array_equal(ramp[-1], target)


def test_batched_and_stepwise_episodes_agree_with_interpolated_targets():
    # the rollout's per-substep control and LiftTask.step ramp the same way
    rng = np.random.default_rng(0)
    actions = STAND_POSE + 0.05 * np.cumsum(rng.normal(size=(12, STAND_POSE.size)), axis=0) / 4
    batched = rollout(actions[None], np.array([0.2]), servo=RIGID)
    task = LiftTask(servo=RIGID)
    task.reset(0.2)
    stepped = np.array([task.step(a).joint_angles for a in actions])
    np.testing.assert_allclose(batched.joint_angles[0], stepped, atol=1e-9)


def test_stiffer_servos_sag_less_under_the_same_load():
    # arms forward holding 0.4 kg: the ankles carry the load's moment and a position servo gives
    # way by about torque / kp (less the negative stiffness of the inverted pendulum)
    pose = STAND_POSE.copy()
    for side in "lr":
        pose[JOINT_INDEX[f"{side}_shoulder_pitch"]] = 1.4
        pose[JOINT_INDEX[f"{side}_elbow"]] = -0.3
        pose[JOINT_INDEX[f"{side}_ankle_pitch"]] = 0.16
    ankle = JOINT_INDEX["l_ankle_pitch"]

    def sag(servo):
        held = rollout(np.broadcast_to(pose, (1, 40, pose.size)), np.array([0.4]), pose=pose,
                       servo=servo)  # fmt: skip
        assert not held.failed[0]
        return abs(held.joint_angles[0, -1, ankle] - pose[ankle])

    soft, stiff = sag(COMPLIANT), sag(STIFF)
    assert soft > 0.01
    assert 0.1 < stiff / soft < 40.0 / 150.0


def test_rollouts_follow_the_profile_they_are_given():
    actions = np.broadcast_to(STAND_POSE, (1, 10, STAND_POSE.size))
    default = rollout(actions, np.array([0.3])).joint_angles
    stiff = rollout(actions, np.array([0.3]), servo=STIFF).joint_angles
    again = rollout(actions, np.array([0.3]), servo=COMPLIANT).joint_angles
    np.testing.assert_array_equal(again, default)
    assert not np.allclose(stiff, default)


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [({"kp": 0.0, "kv": 2.0}, "kp"), ({"kp": 40.0, "kv": -1.0}, "kv"),
     ({"kp": float("nan"), "kv": 2.0}, "kp"), ({"kp": True, "kv": 2.0}, "kp"),
     ({"kp": 40.0, "kv": 2.0, "interpolate": 1}, "interpolate")],
)  # fmt: skip
def test_bad_profiles_are_refused_by_name(kwargs, named):
    with pytest.raises(ValueError, match=f"servo {named}"):
        ServoProfile(**kwargs)


def test_the_rigid_robot_standing_at_0_kg_keeps_its_cop_near_mid_foot():
    steps = int(round(2.0 / CONTROL_DT))
    standing = rollout(np.broadcast_to(STAND_POSE, (1, steps, STAND_POSE.size)), np.array([0.0]),
                       servo=RIGID)  # fmt: skip
    assert not standing.failed[0]
    assert np.abs(standing.cop[0]).max() <= 0.2


def test_the_rigid_offering_pose_holds_1_kg_and_not_1_6_kg():
    # the synthetic lift's final pose: arms straight forward, the object well in front of the
    # ankles, held 3 s. The paper's robot holds 1.2 kg there and no more; compliant servos sag
    # and tip over much earlier
    offer = np.asarray(load_demonstration("synthetic").joint_angles[-1])
    masses = np.array([1.0, 1.6])
    steps = int(round(3.0 / CONTROL_DT))
    rigid = rollout(np.broadcast_to(offer, (2, steps, offer.size)), masses, pose=offer,
                    servo=RIGID)  # fmt: skip
    assert rigid.failed.tolist() == [False, True]
    compliant = rollout(np.broadcast_to(offer, (1, steps, offer.size)), np.array([1.0]),
                        pose=offer)  # fmt: skip
    assert compliant.failed[0]
