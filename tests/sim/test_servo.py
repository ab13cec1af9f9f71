"""Servo gains as a setting: read from the model, set on compiled models, what stiffness does."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.sim import robot
from npimitate.sim.joints import JOINT_INDEX
from npimitate.sim.lift_task import STAND_POSE
from npimitate.sim.robot import (
    GRIP_SUFFIX,
    ServoGains,
    load_model,
    modelled_servo_gains,
    read_servo_gains,
    servo_gains,
    servo_gains_in_effect,
    set_servo_gains,
)
from npimitate.sim.rollout import rollout

STIFF = ServoGains(kp=150.0, kv=5.0)


def test_the_modelled_gains_are_those_written_in_the_model_file():
    assert modelled_servo_gains() == ServoGains(kp=40.0, kv=2.0)  # hoap2.xml, docs/robot.md
    assert servo_gains() == modelled_servo_gains()


def test_setting_gains_changes_the_joint_servos_and_leaves_the_grips():
    model = load_model()
    grips = [i for i in range(model.nu) if model.actuator(i).name.endswith(GRIP_SUFFIX)]
    before = model.actuator_gainprm[grips, 0].copy()
    set_servo_gains(model, STIFF)
    assert read_servo_gains(model) == STIFF
    np.testing.assert_array_equal(model.actuator_gainprm[grips, 0], before)
    # a position servo: force = kp (target - q) - kv qdot
    servo = model.actuator("l_knee_pitch").id
    np.testing.assert_array_equal(model.actuator_biasprm[servo, :3], [0.0, -150.0, -5.0])


def test_stiffer_servos_sag_less_under_the_same_load_in_proportion():
    # arms forward holding 0.4 kg: the ankles carry the load's moment and a position servo gives
    # way by torque / kp. The body is an inverted pendulum, so gravity adds a negative stiffness
    # (about M g h, 15 N m/rad here) that the sag itself feeds: the effective stiffness is
    # kp - M g h per share, and the soft servo sags *more* than in proportion to 1 / kp
    pose = STAND_POSE.copy()
    for side in "lr":
        pose[JOINT_INDEX[f"{side}_shoulder_pitch"]] = 1.4
        pose[JOINT_INDEX[f"{side}_elbow"]] = -0.3
        pose[JOINT_INDEX[f"{side}_ankle_pitch"]] = 0.16
    ankle = JOINT_INDEX["l_ankle_pitch"]

    def sag(gains):
        with servo_gains_in_effect(gains):
            held = rollout(np.broadcast_to(pose, (1, 40, pose.size)), np.array([0.4]), pose=pose)
        assert not held.failed[0]
        return abs(held.joint_angles[0, -1, ankle] - pose[ankle])

    soft, stiff = sag(None), sag(STIFF)
    assert soft > 0.01  # about 0.05 rad at kp 40
    assert 0.1 < stiff / soft < 40.0 / 150.0


def test_the_setting_is_scoped_and_rollouts_follow_it():
    pose = STAND_POSE.copy()
    actions = np.broadcast_to(pose, (1, 10, pose.size))
    default = rollout(actions, np.array([0.3]), pose=pose).joint_angles
    with servo_gains_in_effect(STIFF) as gains:
        assert gains == STIFF and servo_gains() == STIFF
        stiff = rollout(actions, np.array([0.3]), pose=pose).joint_angles
    assert servo_gains() == modelled_servo_gains()
    again = rollout(actions, np.array([0.3]), pose=pose).joint_angles
    np.testing.assert_array_equal(again, default)
    assert not np.allclose(stiff, default)


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [({"kp": 0.0, "kv": 2.0}, "kp"), ({"kp": 40.0, "kv": -1.0}, "kv"),
     ({"kp": float("nan"), "kv": 2.0}, "kp"), ({"kp": True, "kv": 2.0}, "kp")],
)  # fmt: skip
def test_bad_gains_are_refused_by_name(kwargs, named):
    with pytest.raises(ValueError, match=f"servo {named}"):
        ServoGains(**kwargs)
    with pytest.raises(TypeError, match="ServoGains"):
        robot.use_servo_gains((150.0, 5.0))
