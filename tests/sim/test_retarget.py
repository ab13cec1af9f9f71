"""Kinematic correspondence human -> robot, and the synthetic teacher."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.sim.bvh import BVHMotion, parse_bvh, read_bvh
from npimitate.sim.bvh_kinematics import forward_kinematics
from npimitate.sim.joints import JOINT_INDEX, JOINT_LIMITS
from npimitate.sim.retarget import (
    CONTROL_DT,
    HELD_CONSTANT,
    find_landmarks,
    joint_speed,
    lead_in,
    pace,
    plant_feet,
    retarget,
    robot_angles,
)
from npimitate.sim.synthetic_teacher import lift_postures, synthetic_lift

MOCAP = (
    "cmu-115-01-pick-up-box-bend-waist.bvh",
    "cmu-111-36-walk-and-carry.bvh",
    "bandai-raise-up-both-hands-001.bvh",
)


def within_limits(q: np.ndarray) -> bool:
    return bool(np.all(q >= JOINT_LIMITS[:, 0] - 1e-12) and np.all(q <= JOINT_LIMITS[:, 1] + 1e-12))


@pytest.fixture(scope="module")
def builtin():
    return retarget(synthetic_lift(0))


def test_control_period_matches_the_task():
    lift_task = pytest.importorskip("npimitate.sim.lift_task")
    assert CONTROL_DT == lift_task.CONTROL_DT


def test_builtin_is_seven_seconds_at_the_control_period(builtin):
    assert builtin.joint_angles.shape == (219, 25)
    assert builtin.duration_s == pytest.approx(7.008)
    assert within_limits(builtin.joint_angles)
    assert builtin.clipped_joints == ()
    assert not builtin.dropped_tpose


def test_builtin_is_deterministic_and_seeded():
    a, b = retarget(synthetic_lift(3)).joint_angles, retarget(synthetic_lift(3)).joint_angles
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - retarget(synthetic_lift(4)).joint_angles)) > 1e-3


def test_correspondence_known_answers():
    """On the synthetic skeleton the human joint angles are known, so the table can be checked:
    waist = lumbar flexion, knee = knee flexion, ankle = shank tilt, hip = pelvis tilt + knee -
    ankle, elbow = -elbow flexion (sagittal motion only, so these hold exactly)."""
    motion = synthetic_lift(1)
    _, p = lift_postures(1)
    deg = np.deg2rad(p)
    pelvis, lumbar, _, ankle, knee, _, _, elbow, _ = deg.T
    q = robot_angles(forward_kinematics(motion)[0], find_landmarks(motion))
    for side in "lr":
        np.testing.assert_allclose(q[:, JOINT_INDEX[f"{side}_knee_pitch"]], knee, atol=1e-9)
        np.testing.assert_allclose(q[:, JOINT_INDEX[f"{side}_ankle_pitch"]], ankle, atol=1e-9)
        np.testing.assert_allclose(
            q[:, JOINT_INDEX[f"{side}_hip_pitch"]], pelvis + knee - ankle, atol=1e-9
        )
        np.testing.assert_allclose(q[:, JOINT_INDEX[f"{side}_elbow"]], -elbow, atol=1e-9)
        np.testing.assert_allclose(q[:, JOINT_INDEX[f"{side}_hip_roll"]], 0.0, atol=1e-9)
    np.testing.assert_allclose(q[:, JOINT_INDEX["waist_pitch"]], lumbar, atol=1e-9)
    for name, value in HELD_CONSTANT.items():
        np.testing.assert_array_equal(q[:, JOINT_INDEX[name]], value)


def test_builtin_starts_near_the_stand_pose(builtin):
    lift_task = pytest.importorskip("npimitate.sim.lift_task")
    assert np.max(np.abs(builtin.joint_angles[0] - lift_task.STAND_POSE)) < 0.15


def test_builtin_has_the_lift_shape(builtin):
    q = builtin.joint_angles
    t = np.arange(len(q)) * CONTROL_DT
    waist, shoulder = q[:, JOINT_INDEX["waist_pitch"]], q[:, JOINT_INDEX["l_shoulder_pitch"]]
    knee = q[:, JOINT_INDEX["l_knee_pitch"]]
    # Down: the deepest bend (waist and knees) comes mid-way, then up again.
    assert 2.0 < t[np.argmax(waist)] < 4.0 and 2.0 < t[np.argmax(knee)] < 4.0
    assert waist.max() - waist[0] > 0.4 and abs(waist[-1] - waist[0]) < 0.1
    # ... and forward: the arms end raised in front (offer), held still over the last second.
    assert shoulder[-1] - shoulder[0] > 0.8
    assert np.ptp(q[t > 6.0], axis=0).max() < 0.02
    # Human-like timing: minimum-jerk transitions start from rest and peak well below the servos'
    # 5 rad/s; the motion never pauses before the final hold (a posture-driven policy would stall).
    speed = np.abs(np.diff(q, axis=0)).max(axis=1) / CONTROL_DT
    assert speed[0] < 0.15 < 0.5 < speed.max() < 2.0
    moving = (t[1:] > 0.4) & (t[1:] < 4.8)
    assert speed[moving].min() > 0.05


def test_hands_move_as_a_rigid_pair(builtin):
    q = builtin.joint_angles
    for joint in ("shoulder_pitch", "elbow"):
        left, right = JOINT_INDEX[f"l_{joint}"], JOINT_INDEX[f"r_{joint}"]
        np.testing.assert_array_equal(q[:, left], q[:, right])
    for joint in ("l_shoulder_roll", "r_shoulder_roll", "l_upperarm_yaw", "r_upperarm_yaw"):
        np.testing.assert_array_equal(q[:, JOINT_INDEX[joint]], 0.0)


def test_free_arms_map_roll_and_yaw():
    q = retarget(synthetic_lift(0), hold_object=False).joint_angles
    # The synthetic arms abduct 4 degrees and turn in with bent elbows.
    assert q[0, JOINT_INDEX["l_shoulder_roll"]] == pytest.approx(np.deg2rad(4), abs=0.02)
    assert q[0, JOINT_INDEX["r_shoulder_roll"]] == pytest.approx(-np.deg2rad(4), abs=0.02)
    assert q[0, JOINT_INDEX["l_upperarm_yaw"]] < -0.1 < 0.1 < q[0, JOINT_INDEX["r_upperarm_yaw"]]


def test_resampling_is_rate_independent():
    fine = synthetic_lift(0)
    coarse = fine.with_frames(slice(None, None, 2))
    coarse = BVHMotion(
        coarse.source,
        coarse.names,
        coarse.parents,
        coarse.offsets,
        coarse.channels,
        2 * fine.frame_time,
        coarse.values,
        coarse.unit_scale,
    )
    a, b = retarget(fine).joint_angles, retarget(coarse).joint_angles
    assert a.shape == b.shape
    assert np.max(np.abs(a - b)) < 0.01


def test_clipping_is_reported():
    motion = synthetic_lift(0)
    values = np.array(motion.values)
    neck_x = 6 + 3 + 1  # root 6 channels, Spine 3, then the Neck's (Z, X, Y)
    assert motion.names[2] == "Neck"
    values[:, neck_x] = -60.0  # head thrown far back: beyond the neck-tilt limit
    bent = BVHMotion(
        motion.source,
        motion.names,
        motion.parents,
        motion.offsets,
        motion.channels,
        motion.frame_time,
        values,
        motion.unit_scale,
    )
    r = retarget(bent)
    assert r.clipped_joints == ("neck_tilt",)
    assert within_limits(r.joint_angles)
    neck = JOINT_INDEX["neck_tilt"]
    assert r.unclipped[:, neck].min() < JOINT_LIMITS[neck, 0]


def test_missing_joints_are_all_listed():
    text = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Head
    {
      OFFSET 0 50 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 10 0
      }
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.01
0 90 0 0 0 0 0 0 0 0 0 0
"""
    with pytest.raises(ValueError, match="lacks joints") as info:
        retarget(parse_bvh(text, source="torso.bvh"))
    message = str(info.value)
    assert message.startswith("torso.bvh")
    for landmark in ("neck", "l_elbow", "r_wrist", "l_knee", "r_ankle"):
        assert landmark in message
    assert "pelvis" not in message and "head (" not in message


@pytest.mark.mocap
@pytest.mark.parametrize("name", MOCAP)
def test_the_three_families_map_within_limits(mocap_dir, name):
    r = retarget(read_bvh(mocap_dir / name))
    assert r.frames > 40
    assert within_limits(r.joint_angles)
    assert np.all(np.isfinite(r.joint_angles))
    # The CMU files start with a calibration T-pose; the Bandai one does not.
    assert r.dropped_tpose == name.startswith("cmu")


@pytest.mark.mocap
def test_pick_up_clip_bends_down_then_comes_up(mocap_dir):
    r = retarget(read_bvh(mocap_dir / MOCAP[0]))
    # 235 frames after the T-pose at 60 Hz = 3.9 s.
    assert r.frames == 122
    waist = r.joint_angles[:, JOINT_INDEX["waist_pitch"]]
    hip = r.joint_angles[:, JOINT_INDEX["l_hip_pitch"]]
    peak = int(np.argmax(waist + hip))
    assert 0.15 * r.frames < peak < 0.85 * r.frames
    assert (waist + hip)[peak] - (waist + hip)[0] > 1.0
    assert (waist + hip)[-1] - (waist + hip)[0] < 0.3


def test_plant_feet_mirrors_the_legs_and_keeps_the_rest(rng):
    q = rng.uniform(-0.3, 0.3, size=(6, 25))
    planted = plant_feet(q)
    for joint in ("hip_pitch", "knee_pitch", "ankle_pitch"):
        left, right = JOINT_INDEX[f"l_{joint}"], JOINT_INDEX[f"r_{joint}"]
        np.testing.assert_allclose(planted[:, left], planted[:, right])
        np.testing.assert_allclose(planted[:, left], 0.5 * (q[:, left] + q[:, right]))
    for joint in ("l_hip_roll", "r_hip_roll", "l_ankle_roll", "r_ankle_roll"):
        np.testing.assert_array_equal(planted[:, JOINT_INDEX[joint]], 0.0)
    legs = {JOINT_INDEX[f"{s}_{j}"] for s in "lr" for j in
            ("hip_pitch", "knee_pitch", "ankle_pitch", "hip_roll", "ankle_roll")}  # fmt: skip
    rest = [i for i in range(25) if i not in legs]
    np.testing.assert_array_equal(planted[:, rest], q[:, rest])


def test_lead_in_moves_smoothly_from_the_start_pose(rng):
    q = rng.uniform(-0.3, 0.3, size=(5, 25))
    start = np.zeros(25)
    out = lead_in(q, start, 16)
    assert out.shape == (21, 25)
    np.testing.assert_array_equal(out[0], start)
    np.testing.assert_array_equal(out[16:], q)
    # monotone (minimum-jerk) from the start pose to the first frame, smallest steps at the ends
    step = np.diff(out[:17], axis=0) * np.sign(q[0] - start)
    assert np.all(step >= -1e-12)
    assert np.all(np.abs(step[0]) < np.abs(step[8])) and np.all(np.abs(step[-1]) < np.abs(step[8]))
    np.testing.assert_array_equal(lead_in(q, start, 0), q)
    with pytest.raises(ValueError, match="start_pose"):
        lead_in(q, np.zeros(24), 4)


def test_pace_slows_a_fast_motion_to_the_limit_and_keeps_its_path():
    t = np.linspace(0.0, 1.0, 41)
    q = np.zeros((41, 25))
    q[:, 3] = np.sin(np.pi * t)  # one joint out and back: a known fastest step
    speed = joint_speed(q)
    assert speed == pytest.approx(np.abs(np.diff(q[:, 3])).max() / CONTROL_DT)
    paced, factor = pace(q, speed, speed / 2.5)
    assert factor >= 2.5 and paced.shape[0] == int(np.ceil(40 * 2.5)) + 1
    assert joint_speed(paced) <= speed / 2.5 + 1e-12
    np.testing.assert_array_equal(paced[[0, -1]], q[[0, -1]])
    # the same path: every paced frame lies on the original polyline (here, the sine's range)
    assert paced[:, 3].max() <= 1.0 and paced[:, 3].max() > 0.99
    np.testing.assert_array_equal(np.delete(paced, 3, axis=1), 0.0)
    # within the limit: the same array, factor 1
    same, one = pace(q, speed, speed)
    assert one == 1.0
    np.testing.assert_array_equal(same, q)
    with pytest.raises(ValueError, match="max_speed: expected a positive speed"):
        pace(q, speed, 0.0)


def test_builtin_needs_no_pacing(builtin):
    assert joint_speed(builtin.joint_angles) < 1.0  # rad/s; MAX_JOINT_SPEED is 2.5


@pytest.mark.mocap
def test_pick_up_clip_plants_both_feet(mocap_dir):
    raw = retarget(read_bvh(mocap_dir / MOCAP[0]), feet_planted=False).joint_angles
    planted = retarget(read_bvh(mocap_dir / MOCAP[0])).joint_angles
    knees = [JOINT_INDEX["l_knee_pitch"], JOINT_INDEX["r_knee_pitch"]]
    assert np.ptp(raw[:, knees], axis=1).max() > 0.1  # the person stands unevenly
    np.testing.assert_allclose(planted[:, knees[0]], planted[:, knees[1]])
