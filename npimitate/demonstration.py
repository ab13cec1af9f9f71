"""The teacher's demonstration on the robot: load a BVH file, or the built-in synthetic lift.

``load_demonstration("builtin")`` generates the synthetic human "lift and offer"
(:mod:`npimitate.sim.synthetic_teacher`, SYNTHETIC: no person was recorded) and maps it onto the
robot through the same kinematic correspondence as a recorded file
(:mod:`npimitate.sim.retarget`). ``load_demonstration("path/to/file.bvh")`` reads a recording.
Either way the result is the robot's joint-angle path q_{1:T} at the 32 ms control period, which
the latent posture space turns into the teacher path e_{1:T} (paper, section II-B).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from npimitate.sim.bvh import read_bvh
from npimitate.sim.retarget import CONTROL_DT, Retargeted, retarget
from npimitate.sim.synthetic_teacher import synthetic_lift

BUILTIN = "builtin"


@dataclass(frozen=True)
class Demonstration:
    """A demonstration mapped onto the robot.

    Attributes:
        source: ``"builtin"`` or the BVH file's path as given.
        synthetic: True for the built-in demonstration (generated, not recorded).
        joint_angles: ``(T, 25)`` robot joint angles at ``CONTROL_DT``, within the joint limits.
        frames: T.
        duration_s: ``T * CONTROL_DT`` (each frame is one control period, as in an episode).
        clipped_joints: names of the joints whose mapped angles had to be clipped to the limits.
        human_positions: ``(T, J, 3)`` the human skeleton's joint positions in metres (Y up).
        human_parents: ``(J,)`` parent index of each human joint, -1 for the root.
        dropped_tpose: whether a calibration T-pose first frame was dropped.
    """

    source: str
    synthetic: bool
    joint_angles: np.ndarray
    frames: int
    duration_s: float
    clipped_joints: tuple[str, ...]
    human_positions: np.ndarray
    human_parents: np.ndarray
    dropped_tpose: bool = False

    @property
    def dt(self) -> float:
        return CONTROL_DT


def _from_retargeted(source: str, synthetic: bool, r: Retargeted, parents) -> Demonstration:
    q = np.array(r.joint_angles)
    q.setflags(write=False)
    return Demonstration(
        source=source,
        synthetic=synthetic,
        joint_angles=q,
        frames=r.frames,
        duration_s=r.duration_s,
        clipped_joints=r.clipped_joints,
        human_positions=r.human_positions,
        human_parents=np.asarray(parents),
        dropped_tpose=r.dropped_tpose,
    )


def load_demonstration(source: str | os.PathLike = BUILTIN, *, seed: int = 0) -> Demonstration:
    """Load the demonstration ``source``: ``"builtin"`` (synthetic, deterministic in ``seed``;
    219 frames = 7.008 s) or the path of a BVH file (``seed`` unused).

    Raises:
        FileNotFoundError: the file does not exist.
        npimitate.sim.bvh.BVHError: the file is malformed (the message names the file and line).
        ValueError: the skeleton lacks joints the correspondence needs (all listed).
    """
    if isinstance(source, str) and source == BUILTIN:
        motion = synthetic_lift(seed)
        return _from_retargeted(BUILTIN, True, retarget(motion), motion.parents)
    path = Path(source)
    motion = read_bvh(path)
    return _from_retargeted(os.fspath(source), False, retarget(motion), motion.parents)
