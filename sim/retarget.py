"""Kinematic correspondence: a human BVH skeleton's motion -> the robot's 25 joint angles.

The human and the robot have different proportions and different joint axes, so angles are not
copied channel by channel. Instead each frame's global joint positions (from
:func:`npimitate.sim.bvh.forward_kinematics`) are expressed in a *heading frame* H that follows the
person (x forward, y to the person's left, z up, like the robot frame; the forward direction is
``left x up``, the left direction is the horizontal line from the right hip to the left hip), and
the robot angles are read off the directions of body segments:

=================  ====================================================  ======  ======  =====
robot joint        human quantity (segment directions in H)              sign    offset  scale
=================  ====================================================  ======  ======  =====
waist_pitch        lean(spine->neck) - lean(pelvis->spine)               +1      0       1
*_hip_pitch        lean(pelvis->spine) + swing(hip->knee)                +1      0       1
*_knee_pitch       angle between thigh (hip->knee) and shank (knee->ankle) +1    0       1
*_ankle_pitch      swing(knee->ankle)  (feet flat: shank tilt over foot) -1      0       1
*_hip_roll         side(hip->knee) = atan2(d_y, -d_z)                    +1      0       1
*_ankle_roll       -(hip roll), which keeps the soles level              -1      0       1
*_shoulder_pitch   atan2(u_x, -u_z), u = shoulder->elbow in chest frame  +1      0       1
*_shoulder_roll    asin(u_y)                                             +1      0       1
*_upperarm_yaw     azimuth of the forearm about the upper arm, faded to  +1      0       1
                   0 as the elbow straightens (it is undefined there)
*_elbow            -(angle between upper arm and forearm)                -1      0       1
neck_tilt          lean(neck->head) - lean(spine->neck)                  +1      0       1
=================  ====================================================  ======  ======  =====

``lean(d) = atan2(d_x, d_z)`` is a segment's forward tilt from the vertical, ``swing(d) =
atan2(d_x, -d_z)`` a downward segment's forward swing. The chest frame is H pitched forward by
``lean(spine->neck)``. Because the robot's right-side roll and yaw limits mirror the left ones,
the same formulas give the right signs on both sides (right abduction comes out negative). The
joints a human does not move meaningfully in a lift are held at constants (``HELD_CONSTANT``):
hip yaw 0, neck pan 0, hand grip 0.5 (closed around the object, which the simulation welds to the
hands anyway).

Holding the object (``hold_object=True``, the default, as in the lift task): the object is welded
between the hands at the robot's shoulder width, so the two hands must move as one rigid pair.
The shoulder roll and upper-arm yaw, which would change the distance between the hands, are then
held at 0 (``HELD_WHILE_HOLDING``), and the left and right shoulder pitch and elbow are replaced by
their mean, so the arms move in parallel planes. With ``hold_object=False`` every arm joint is
mapped as in the table.

Both feet planted (``feet_planted=True``, the default): the robot's feet do not move in a lift, so
the legs are made a mirror pair (``plant_feet``: left-right mean of the leg pitch joints, leg rolls
held at 0); otherwise a person's uneven stance lifts one of the robot's feet.

The series is smoothed (Gaussian, ``smooth_s`` seconds, at the file's rate), resampled to the
control period ``CONTROL_DT`` by linear interpolation and clipped to
:data:`npimitate.sim.joints.JOINT_LIMITS`; the joints that had to be clipped are reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from npimitate.sim.bvh import BVHMotion
from npimitate.sim.bvh_kinematics import forward_kinematics
from npimitate.sim.joints import JOINT_INDEX, JOINT_LIMITS, N_JOINTS

CONTROL_DT = 0.032
"""Control period in seconds (equal to ``npimitate.sim.lift_task.CONTROL_DT``)."""

# Body landmarks the correspondence needs -> the joint names the known BVH families use for them
# (the CMU re-fit and the synthetic teacher, the CMU 31-joint conversion, Bandai-Namco).
LANDMARKS: dict[str, tuple[str, ...]] = {
    "pelvis": ("Hips",),
    "spine": ("Spine", "Spine1", "Chest"),
    "neck": ("Neck", "Neck1"),
    "head": ("Head",),
    "l_shoulder": ("LeftArm", "UpperArm_L", "LeftShoulder"),
    "l_elbow": ("LeftForeArm", "LowerArm_L"),
    "l_wrist": ("LeftHand", "Hand_L"),
    "r_shoulder": ("RightArm", "UpperArm_R", "RightShoulder"),
    "r_elbow": ("RightForeArm", "LowerArm_R"),
    "r_wrist": ("RightHand", "Hand_R"),
    "l_hip": ("LeftUpLeg", "UpperLeg_L"),
    "l_knee": ("LeftLeg", "LowerLeg_L"),
    "l_ankle": ("LeftFoot", "Foot_L"),
    "r_hip": ("RightUpLeg", "UpperLeg_R"),
    "r_knee": ("RightLeg", "LowerLeg_R"),
    "r_ankle": ("RightFoot", "Foot_R"),
}

LEG_PITCH_JOINTS = ("hip_pitch", "knee_pitch", "ankle_pitch")
LEG_ROLL_JOINTS = ("hip_roll", "ankle_roll")
"""Leg joints that ``plant_feet`` mirrors (pitch: left-right mean) or holds at 0 (roll)."""

HELD_CONSTANT: dict[str, float] = {
    "l_hip_yaw": 0.0,
    "r_hip_yaw": 0.0,
    "neck_pan": 0.0,
    "l_hand_grip": 0.5,
    "r_hand_grip": 0.5,
}
"""Joints the human does not drive, held at these angles (radians; grip 0 open .. 1 closed)."""

HELD_WHILE_HOLDING: dict[str, float] = {
    "l_shoulder_roll": 0.0,
    "r_shoulder_roll": 0.0,
    "l_upperarm_yaw": 0.0,
    "r_upperarm_yaw": 0.0,
}
"""Arm joints held when the hands hold the object (they would change the hands' spacing)."""

# Below this elbow flexion (rad) the upper-arm yaw is undefined; it fades in up to _YAW_FULL.
_YAW_FADE, _YAW_FULL = 0.15, 0.5
# A first frame whose both upper arms point this close to sideways is a calibration T-pose.
_TPOSE_COS = np.cos(np.deg2rad(30.0))


@dataclass(frozen=True)
class Retargeted:
    """A demonstration on the robot.

    Attributes:
        joint_angles: ``(T, 25)`` robot joint angles at ``CONTROL_DT``, within the joint limits.
        unclipped: ``(T, 25)`` the same before clipping.
        clipped_joints: names of the joints that had to be clipped (in canonical order).
        dropped_tpose: whether the file's first frame was a T-pose and was dropped.
        human_positions: ``(T, J, 3)`` the human's joint positions (m) at the same times, for
            figures, in the person's heading frame at the first frame (x forward, y left, z up).
    """

    joint_angles: np.ndarray
    unclipped: np.ndarray
    clipped_joints: tuple[str, ...]
    dropped_tpose: bool
    human_positions: np.ndarray

    @property
    def frames(self) -> int:
        return int(self.joint_angles.shape[0])

    @property
    def duration_s(self) -> float:
        """``frames * CONTROL_DT``: each frame is one control period, as in an episode."""
        return self.frames * CONTROL_DT


def find_landmarks(motion: BVHMotion) -> dict[str, int]:
    """Joint index of every landmark; raises ``ValueError`` listing all the missing ones."""
    found, missing = {}, []
    for landmark, candidates in LANDMARKS.items():
        index = next((motion.names.index(c) for c in candidates if c in motion.names), None)
        if index is None:
            missing.append(f"{landmark} (one of {', '.join(candidates)})")
        else:
            found[landmark] = index
    if missing:
        raise ValueError(
            f"{motion.source}: skeleton lacks joints the correspondence needs: "
            + "; ".join(missing)
        )
    return found


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def heading_frame(positions: np.ndarray, marks: dict[str, int]) -> np.ndarray:
    """Rows (forward, left, up) of the heading frame per frame, ``(F, 3, 3)``; file Y is up."""
    up = np.broadcast_to(np.array([0.0, 1.0, 0.0]), positions.shape[:1] + (3,))
    left = positions[:, marks["l_hip"]] - positions[:, marks["r_hip"]]
    left = _unit(left - np.sum(left * up, axis=-1, keepdims=True) * up)
    forward = np.cross(left, up)
    return np.stack([forward, left, up], axis=1)


def _lean(d: np.ndarray) -> np.ndarray:
    return np.arctan2(d[..., 0], d[..., 2])


def _swing(d: np.ndarray) -> np.ndarray:
    return np.arctan2(d[..., 0], -d[..., 2])


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.sum(_unit(a) * _unit(b), axis=-1)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def _arm_angles(u: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, ...]:
    """Shoulder pitch, shoulder roll, upper-arm yaw, elbow from upper arm ``u`` and forearm ``f``
    directions ``(F, 3)`` in the chest frame.

    The arm chain is pitch about the lateral axis, then roll, then yaw about the upper arm, then
    the elbow, which at zero yaw flexes the forearm forward: the upper arm points along
    ``(sin p cos r, sin r, -cos p cos r)``.
    """
    u, f = _unit(u), _unit(f)
    pitch = np.arctan2(u[:, 0], -u[:, 2])
    roll = np.arcsin(np.clip(u[:, 1], -1.0, 1.0))
    flex = _angle_between(u, f)
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    # Columns of R_arm = Ry(-pitch) @ Rx(roll): the upper-arm frame's axes in the chest frame.
    ax = np.stack([cp, np.zeros_like(cp), -sp], axis=-1)
    ay = np.stack([sp * sr, cr, cp * sr], axis=-1)
    local_x, local_y = np.sum(f * ax, axis=-1), np.sum(f * ay, axis=-1)
    fade = np.clip((flex - _YAW_FADE) / (_YAW_FULL - _YAW_FADE), 0.0, 1.0)
    yaw = np.arctan2(local_y, local_x) * fade
    return pitch, roll, yaw, -flex


def robot_angles(positions: np.ndarray, marks: dict[str, int]) -> np.ndarray:
    """Robot joint angles ``(F, 25)`` (unclipped) from human joint positions ``(F, J, 3)``."""
    frame = heading_frame(positions, marks)

    def seg(a: str, b: str) -> np.ndarray:
        d = positions[:, marks[b]] - positions[:, marks[a]]
        return np.einsum("fij,fj->fi", frame, d)

    q = np.zeros((positions.shape[0], N_JOINTS))
    pelvis_lean = _lean(seg("pelvis", "spine"))
    chest_lean = _lean(seg("spine", "neck"))
    q[:, JOINT_INDEX["waist_pitch"]] = chest_lean - pelvis_lean
    q[:, JOINT_INDEX["neck_tilt"]] = _lean(seg("neck", "head")) - chest_lean
    for side in ("l", "r"):
        thigh, shank = seg(f"{side}_hip", f"{side}_knee"), seg(f"{side}_knee", f"{side}_ankle")
        hip_roll = np.arctan2(thigh[:, 1], -thigh[:, 2])
        q[:, JOINT_INDEX[f"{side}_hip_pitch"]] = pelvis_lean + _swing(thigh)
        q[:, JOINT_INDEX[f"{side}_knee_pitch"]] = _angle_between(thigh, shank)
        q[:, JOINT_INDEX[f"{side}_ankle_pitch"]] = -_swing(shank)
        q[:, JOINT_INDEX[f"{side}_hip_roll"]] = hip_roll
        q[:, JOINT_INDEX[f"{side}_ankle_roll"]] = -hip_roll
        # Chest frame: H pitched forward by the chest lean (rows: forward, left, up).
        c, s = np.cos(chest_lean), np.sin(chest_lean)
        to_chest = np.zeros((len(c), 3, 3))
        to_chest[:, 0] = np.stack([c, np.zeros_like(c), -s], axis=-1)
        to_chest[:, 1, 1] = 1.0
        to_chest[:, 2] = np.stack([s, np.zeros_like(c), c], axis=-1)
        upper = np.einsum("fij,fj->fi", to_chest, seg(f"{side}_shoulder", f"{side}_elbow"))
        fore = np.einsum("fij,fj->fi", to_chest, seg(f"{side}_elbow", f"{side}_wrist"))
        pitch, roll, yaw, elbow = _arm_angles(upper, fore)
        q[:, JOINT_INDEX[f"{side}_shoulder_pitch"]] = pitch
        q[:, JOINT_INDEX[f"{side}_shoulder_roll"]] = roll
        q[:, JOINT_INDEX[f"{side}_upperarm_yaw"]] = yaw
        q[:, JOINT_INDEX[f"{side}_elbow"]] = elbow
    for name, value in HELD_CONSTANT.items():
        q[:, JOINT_INDEX[name]] = value
    return q


def _pair_sides(q: np.ndarray, averaged: tuple[str, ...], held: dict[str, float]) -> np.ndarray:
    """``q (F, 25)`` with each joint of ``averaged`` (name without ``l_``/``r_``) set to its
    left-right mean on both sides and the joints of ``held`` set to their values."""
    q = np.array(q, dtype=np.float64)
    for joint in averaged:
        both = [JOINT_INDEX[f"l_{joint}"], JOINT_INDEX[f"r_{joint}"]]
        q[:, both] = q[:, both].mean(axis=1, keepdims=True)
    for name, value in held.items():
        q[:, JOINT_INDEX[name]] = value
    return q


def hold_object_pose(q: np.ndarray) -> np.ndarray:
    """Make the arms of ``q (F, 25)`` a rigid pair: roll and yaw held, pitch and elbow averaged."""
    return _pair_sides(q, ("shoulder_pitch", "elbow"), HELD_WHILE_HOLDING)


def plant_feet(q: np.ndarray) -> np.ndarray:
    """Make the legs of ``q (F, 25)`` a mirror pair so that both soles can rest flat at once.

    The leg pitch joints (hip, knee, ankle) take the mean of the left and right angles and the leg
    rolls are held at 0. A person standing at ease carries the weight unevenly (one knee bent, the
    pelvis tilted sideways); on a robot whose feet stay where they are, two legs of unequal length
    cannot both stand flat, and one foot lifts within the first steps.
    """
    rolls = {f"{side}_{joint}": 0.0 for side in "lr" for joint in LEG_ROLL_JOINTS}
    return _pair_sides(q, LEG_PITCH_JOINTS, rolls)


def lead_in(q: np.ndarray, start_pose: np.ndarray, frames: int) -> np.ndarray:
    """``q (F, 25)`` preceded by ``frames`` steps of a minimum-jerk move from ``start_pose (25,)``.

    The returned ``(frames + F, 25)`` series starts exactly at ``start_pose`` and reaches ``q[0]``
    on the step after the lead-in, with zero velocity and acceleration at both ends.
    """
    q = np.asarray(q, dtype=np.float64)
    start = np.asarray(start_pose, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != N_JOINTS:
        raise ValueError(f"q: expected shape (F, {N_JOINTS}), got {q.shape}")
    if start.shape != (N_JOINTS,):
        raise ValueError(f"start_pose: expected shape ({N_JOINTS},), got {start.shape}")
    if frames < 0:
        raise ValueError(f"frames: expected an integer >= 0, got {frames}")
    s = np.arange(frames) / max(frames, 1)
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    return np.concatenate([start + blend[:, None] * (q[0] - start), q])


def joint_speed(q: np.ndarray, dt: float = CONTROL_DT) -> float:
    """The fastest joint speed (rad/s) of the series ``q (F, 25)`` sampled every ``dt`` s."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != N_JOINTS:
        raise ValueError(f"q: expected shape (F, {N_JOINTS}), got {q.shape}")
    return float(np.abs(np.diff(q, axis=0)).max() / dt) if len(q) > 1 else 0.0


def pace(series: np.ndarray, speed: float, max_speed: float) -> tuple[np.ndarray, float]:
    """Slow ``series (F, ...)`` down uniformly so that a motion whose fastest joint moves at
    ``speed`` rad/s moves at most at ``max_speed``: linear resampling onto
    ``ceil((F - 1) * speed / max_speed) + 1`` frames, same first and last frame.

    Returns ``(series, factor)``: ``factor`` is the ratio of the new duration to the old (>= 1);
    a motion already within ``max_speed`` is returned as it is, with factor 1.0. Linear
    interpolation divides every frame-to-frame step by at least ``factor``, so no speed grows.
    """
    series = np.asarray(series, dtype=np.float64)
    if not (np.isfinite(max_speed) and max_speed > 0):
        raise ValueError(f"max_speed: expected a positive speed in rad/s, got {max_speed}")
    frames = series.shape[0]
    if speed <= max_speed or frames < 2:
        return series, 1.0
    new_frames = int(np.ceil((frames - 1) * speed / max_speed)) + 1
    t = np.linspace(0.0, frames - 1, new_frames)
    left = np.minimum(np.floor(t).astype(int), frames - 2)
    w = (t - left).reshape((-1,) + (1,) * (series.ndim - 1))
    paced = (1 - w) * series[left] + w * series[left + 1]
    return paced, (new_frames - 1) / (frames - 1)


def is_tpose(positions: np.ndarray, marks: dict[str, int]) -> bool:
    """Whether one frame's positions ``(J, 3)`` show both upper arms held out sideways."""
    frame = heading_frame(positions[None], marks)[0]
    lateral = []
    for side in ("l", "r"):
        d = positions[marks[f"{side}_elbow"]] - positions[marks[f"{side}_shoulder"]]
        lateral.append(abs(frame[1] @ _unit(d)))
    return bool(min(lateral) > _TPOSE_COS)


def retarget(
    motion: BVHMotion,
    *,
    dt: float = CONTROL_DT,
    smooth_s: float = 0.05,
    drop_tpose: bool | None = None,
    hold_object: bool = True,
    feet_planted: bool = True,
) -> Retargeted:
    """Map a human motion onto the robot (see the module docstring for the table).

    Args:
        motion: a parsed BVH motion.
        dt: output sampling period in seconds.
        smooth_s: standard deviation in seconds of the Gaussian smoothing (0 disables it).
        drop_tpose: drop the first frame; None drops it when it is a T-pose and others follow.
        hold_object: keep the hands a rigid pair around the held object (see the module
            docstring); False maps each arm on its own.
        feet_planted: make the legs a mirror pair (``plant_feet``), so that both soles stay flat
            on the floor, as in a lift; False maps each leg on its own.
    """
    if not dt > 0:
        raise ValueError(f"dt: expected a positive period in seconds, got {dt}")
    if not smooth_s >= 0:
        raise ValueError(f"smooth_s: expected >= 0 seconds, got {smooth_s}")
    marks = find_landmarks(motion)
    positions, _ = forward_kinematics(motion)
    if drop_tpose is None:
        drop_tpose = motion.n_frames > 1 and is_tpose(positions[0], marks)
    if drop_tpose:
        if motion.n_frames < 2:
            raise ValueError(f"{motion.source}: nothing left after dropping the T-pose frame")
        positions = positions[1:]
    q = np.unwrap(robot_angles(positions, marks), axis=0)
    if hold_object:
        q = hold_object_pose(q)
    if feet_planted:
        q = plant_feet(q)
    if smooth_s > 0 and q.shape[0] > 1:
        sigma = smooth_s / motion.frame_time
        q = gaussian_filter1d(q, sigma, axis=0, mode="nearest")
        positions = gaussian_filter1d(positions, sigma, axis=0, mode="nearest")
    # An upper-arm yaw past +-pi is the same posture as one inside; bring it back before clipping.
    yaw = [JOINT_INDEX["l_upperarm_yaw"], JOINT_INDEX["r_upperarm_yaw"]]
    q[:, yaw] = np.angle(np.exp(1j * q[:, yaw]))
    start = heading_frame(positions[:1], marks)[0]
    origin = positions[0, marks["pelvis"]].copy()
    origin[1] = positions[0, :, 1].min()
    positions = np.einsum("ij,fkj->fki", start, positions - origin)
    source_t = np.arange(q.shape[0]) * motion.frame_time
    n_out = int(np.floor(source_t[-1] / dt + 1e-9)) + 1
    t = np.arange(n_out) * dt
    resampled = np.stack([np.interp(t, source_t, q[:, j]) for j in range(N_JOINTS)], axis=1)
    flat = positions.reshape(positions.shape[0], -1)
    human = np.stack([np.interp(t, source_t, flat[:, k]) for k in range(flat.shape[1])], axis=1)
    lo, hi = JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1]
    clipped = np.clip(resampled, lo, hi)
    over = np.any(np.abs(clipped - resampled) > 1e-9, axis=0)
    names = tuple(name for name, i in JOINT_INDEX.items() if over[i])
    return Retargeted(
        joint_angles=clipped,
        unclipped=resampled,
        clipped_joints=names,
        dropped_tpose=bool(drop_tpose),
        human_positions=human.reshape(n_out, *positions.shape[1:]),
    )
