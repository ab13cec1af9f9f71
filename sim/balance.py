"""The centre-of-mass comparison (``balance_limit``; never in the default run, which learns its
balance from the feet's sensors, ``npimitate.inference.balance``). Static balance of a posture:
where the robot's centre of mass falls over its feet, and the
lean that brings a retargeted posture's centre of mass back over them.

A person and this robot have different proportions (the robot's trunk and arms are a larger share
of its length and mass), so the same segment directions can put the robot's centre of mass beyond
its toes where the person's was over the feet. ``balance_postures`` is the retargeting step that
corrects it, the way a person shifts the hips back while the trunk goes down: the legs turn back
about the ankles as one rigid pair, and the chest keeps its orientation in the world, so the arms,
the head and the trunk's bend are the demonstration's. Turning the legs back by ``lean`` lowers
each ankle pitch by ``lean`` and raises the hip flexion by ``lean``; where the hip reaches its
limit, the waist takes the rest (the pelvis then tilts back, the chest does not).

Positions over the feet are on the pressure sensors' span: -1 over the line of the heel pads, +1
over the line of the toe pads, 0 midway (the same scale as the normalised centre of pressure, which
the static centre of mass is for a robot at rest).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from npimitate.sim.joints import JOINT_INDEX, JOINT_LIMITS, N_JOINTS
from npimitate.sim.lift_task import TaskKinematics, place_on_floor
from npimitate.sim.robot import ROBOT_ROOT_BODY, load_model, set_object_mass, validate_mass
from npimitate.sim.sensors import FRONT, PRESSURE_SENSORS

_ANKLES = (JOINT_INDEX["l_ankle_pitch"], JOINT_INDEX["r_ankle_pitch"])
_HIPS = (JOINT_INDEX["l_hip_pitch"], JOINT_INDEX["r_hip_pitch"])
_WAIST = JOINT_INDEX["waist_pitch"]
_BISECTIONS = 40


class SupportGeometry:
    """Evaluates where a posture's static centre of mass falls over the feet, on one model."""

    def __init__(self, mass: float = 0.0):
        self.model = load_model()
        set_object_mass(self.model, validate_mass(mass))
        self.data = mujoco.MjData(self.model)
        self.kin = TaskKinematics(self.model)
        self._root = self.model.body(ROBOT_ROOT_BODY).id
        sites = [self.model.sensor(name).objid[0] for name in PRESSURE_SENSORS]
        self._front = np.array([s for s, f in zip(sites, FRONT, strict=True) if f])
        self._back = np.array([s for s, f in zip(sites, FRONT, strict=True) if not f])

    def position(self, pose: np.ndarray) -> float:
        """The static centre of mass of ``pose (25,)`` placed rigidly on the floor, soles level:
        -1 over the heel pads, +1 over the toe pads."""
        place_on_floor(self.model, self.data, self.kin, pose)
        # the soles are level, so a sole's x axis is the feet's horizontal forward direction
        forward = self.data.site_xmat[self.kin.index.sole_sites[0]].reshape(3, 3)[:, 0]
        front = self.data.site_xpos[self._front].mean(axis=0) @ forward
        back = self.data.site_xpos[self._back].mean(axis=0) @ forward
        com = self.data.subtree_com[self._root] @ forward
        return float((2.0 * com - front - back) / (front - back))


def lean_legs_back(pose: np.ndarray, lean: float) -> np.ndarray:
    """``pose (25,)`` with the legs turned back about the ankles by ``lean`` rad, chest kept.

    The ankle pitches fall by ``lean``; the hip flexion rises by ``lean`` up to the hip limit and
    the waist takes what is left (up to its own limit). Returns a new array.
    """
    q = np.array(pose, dtype=float)
    q[list(_ANKLES)] -= lean
    hip_room = JOINT_LIMITS[_HIPS[0], 1] - q[list(_HIPS)].max()
    to_hips = float(np.clip(lean, 0.0, max(hip_room, 0.0)))
    q[list(_HIPS)] += to_hips
    q[_WAIST] += lean - to_hips
    return q


def _max_lean(pose: np.ndarray) -> float:
    """The largest lean the joint limits allow for ``pose`` (ankles down, hips then waist up)."""
    ankle = min(pose[i] - JOINT_LIMITS[i, 0] for i in _ANKLES)
    hips = max(JOINT_LIMITS[_HIPS[0], 1] - pose[list(_HIPS)].max(), 0.0)
    waist = max(JOINT_LIMITS[_WAIST, 1] - pose[_WAIST], 0.0)
    return float(max(min(ankle, hips + waist), 0.0))


@dataclass(frozen=True)
class Balanced:
    """Postures after ``balance_postures``.

    Attributes:
        joint_angles: ``(T, 25)`` the corrected postures.
        lean: ``(T,)`` the lean applied to each frame (rad, 0 where none was needed).
        before: ``(T,)`` the static centre of mass over the feet before (-1 heels .. +1 toes).
        after: ``(T,)`` the same after.
        limit: the bound asked for.
        mass_kg: the held mass the positions were computed with.
    """

    joint_angles: np.ndarray
    lean: np.ndarray
    before: np.ndarray
    after: np.ndarray
    limit: float
    mass_kg: float

    @property
    def unbalanced_frames(self) -> int:
        """Frames still beyond the bound (the joint limits stopped the lean)."""
        return int(np.count_nonzero(self.after > self.limit + 1e-6))


def static_support_positions(poses: np.ndarray, mass: float = 0.0) -> np.ndarray:
    """``(T,)`` static centre of mass over the feet of each posture in ``poses (T, 25)``."""
    poses = _validate_poses(poses)
    geometry = SupportGeometry(mass)
    return np.array([geometry.position(p) for p in poses])


def balance_postures(poses: np.ndarray, *, limit: float, mass: float = 0.0) -> Balanced:
    """Lean each posture of ``poses (T, 25)`` back just enough that its static centre of mass,
    holding ``mass`` kg, is at most ``limit`` over the feet (-1 heels .. +1 toes); postures
    already within it are returned unchanged, bit for bit.

    The lean (see :func:`lean_legs_back`) is found by bisection for each frame; where the joint
    limits stop it short, the frame keeps the largest lean they allow (``Balanced.after`` then
    exceeds ``limit``; ``Balanced.unbalanced_frames`` counts them). Only forward overhangs are
    corrected: a person leaning back over the heels is not a lift.
    """
    poses = _validate_poses(poses)
    limit = float(limit)
    if not -1.0 < limit < 1.0:
        raise ValueError(f"limit: expected a position strictly between -1 and 1, got {limit}")
    geometry = SupportGeometry(mass)
    out = poses.copy()
    lean = np.zeros(len(poses))
    before = np.array([geometry.position(p) for p in poses])
    after = before.copy()
    for t in np.flatnonzero(before > limit):
        hi = _max_lean(poses[t])
        if geometry.position(lean_legs_back(poses[t], hi)) > limit:
            lean[t] = hi
        else:
            lo = 0.0
            for _ in range(_BISECTIONS):
                mid = 0.5 * (lo + hi)
                if geometry.position(lean_legs_back(poses[t], mid)) > limit:
                    lo = mid
                else:
                    hi = mid
            lean[t] = hi
        out[t] = lean_legs_back(poses[t], lean[t])
        after[t] = geometry.position(out[t])
    return Balanced(out, lean, before, after, limit, float(mass))


def _validate_poses(poses: np.ndarray) -> np.ndarray:
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != N_JOINTS:
        raise ValueError(f"poses: expected shape (T, {N_JOINTS}), got {poses.shape}")
    if not np.isfinite(poses).all():
        raise ValueError("poses: expected finite joint angles, got non-finite values")
    return poses
