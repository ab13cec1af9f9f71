"""The robot's 25 joints: names, order and limits (from the published HOAP-2 figures).

This table is the single source of truth for the joint order used everywhere in the project:
joint-angle arrays of shape ``(..., 25)`` follow ``JOINT_NAMES``. The MJCF model in ``hoap2.xml``
names its hinge joints and position actuators after these entries.

Sign conventions (radians, robot frame: x forward, y left, z up):

- ``*_pitch`` of waist, hip and shoulder: positive flexes forward (bends the torso forward, swings
  the thigh or the arm forward and up);
- ``knee_pitch``: positive flexes the knee (shank swings back);
- ``elbow``: negative flexes the elbow (the published limit is -2.007 ... 0.017);
- ``ankle_pitch``: positive tilts the shank forward over the foot (dorsiflexion);
- ``*_roll``: positive abducts the left limb (moves it outward, to +y); the right side mirrors the
  published limits, so abduction of the right limb is negative;
- ``*_yaw``: positive turns the left limb outward (about +z); mirrored on the right;
- ``neck_tilt``: positive nods the head down; ``neck_pan``: positive turns it left;
- ``hand_grip``: 0 open, positive closed (the hands hold the object by a weld, so the grip joints
  only shape the fingers).
"""

from __future__ import annotations

import numpy as np

# (name, lower, upper) in radians.
# Order: waist, left leg, right leg, left arm, right arm, neck, hands.
_JOINTS: tuple[tuple[str, float, float], ...] = (
    ("waist_pitch", -0.017, 1.571),
    ("l_hip_yaw", -0.541, 1.588),
    ("l_hip_roll", -0.367, 0.541),
    ("l_hip_pitch", -1.431, 1.239),
    ("l_knee_pitch", -0.017, 2.269),
    ("l_ankle_pitch", -1.065, 1.065),
    ("l_ankle_roll", -0.436, 0.436),
    ("r_hip_yaw", -1.588, 0.541),
    ("r_hip_roll", -0.541, 0.367),
    ("r_hip_pitch", -1.431, 1.239),
    ("r_knee_pitch", -0.017, 2.269),
    ("r_ankle_pitch", -1.065, 1.065),
    ("r_ankle_roll", -0.436, 0.436),
    ("l_shoulder_pitch", -1.588, 2.635),
    ("l_shoulder_roll", -0.0175, 1.676),
    ("l_upperarm_yaw", -1.588, 1.588),
    ("l_elbow", -2.007, 0.017),
    ("r_shoulder_pitch", -1.588, 2.635),
    ("r_shoulder_roll", -1.676, 0.0175),
    ("r_upperarm_yaw", -1.588, 1.588),
    ("r_elbow", -2.007, 0.017),
    ("neck_pan", -1.047, 1.047),
    ("neck_tilt", -0.262, 1.047),
    ("l_hand_grip", 0.0, 1.0),
    ("r_hand_grip", 0.0, 1.0),
)

JOINT_NAMES: tuple[str, ...] = tuple(name for name, _, _ in _JOINTS)
"""The 25 joint names in the project's canonical order."""

N_JOINTS: int = len(JOINT_NAMES)

JOINT_LIMITS: np.ndarray = np.array([(lo, hi) for _, lo, hi in _JOINTS], dtype=np.float64)
"""Joint limits, shape ``(25, 2)``: column 0 lower, column 1 upper (radians)."""

JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}


def clip_to_limits(q: np.ndarray) -> np.ndarray:
    """Clip joint angles ``q: (..., 25)`` to ``JOINT_LIMITS``."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1] != N_JOINTS:
        raise ValueError(f"q: expected shape (..., {N_JOINTS}), got {q.shape}")
    return np.clip(q, JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])


assert N_JOINTS == 25


def lean_axis() -> np.ndarray:
    """``(25,)`` the lean of the legs about the ankles as a direction in joint space, per radian:
    the ankle pitches -1, the hip pitches +1 (the legs turn back as one rigid pair, the trunk
    keeps its angle to the world). Added to a latent posture space (``LatentSpace.with_axis``),
    it lets the planner lean the legs back to balance a motion (``npimitate.inference.balance``)."""
    axis = np.zeros(N_JOINTS)
    for side in "lr":
        axis[JOINT_INDEX[f"{side}_ankle_pitch"]] = -1.0
        axis[JOINT_INDEX[f"{side}_hip_pitch"]] = 1.0
    return axis
