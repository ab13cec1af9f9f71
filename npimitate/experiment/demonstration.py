"""The teacher's demonstration on the robot: the shipped recording, a BVH file, or a synthetic lift.

``load_demonstration("pick-up")`` (``PICK_UP``, the default) reads the recording that ships with
the package: CMU subject 115, trial 1, a person picking a box up from the floor, bending from the
waist (``npimitate/data/``, with its attribution). ``load_demonstration("path/to/file.bvh")``
reads any other recording. ``load_demonstration("synthetic")`` generates a synthetic human "lift
and offer" (:mod:`npimitate.sim.synthetic_teacher`: no person was recorded). All three are mapped
onto the robot through the same kinematic correspondence (:mod:`npimitate.sim.retarget`).
Either way the result is the robot's joint-angle path q_{1:T} at the 32 ms control period, which
the latent posture space turns into the teacher path e_{1:T} (paper, section II-B).

Every episode starts in the robot's standing pose (``npimitate.sim.lift_task.STAND_POSE``). The
synthetic lift is generated to start there; a recording starts wherever the person stood, so its
path is preceded by a ``LEAD_IN_S`` minimum-jerk move from the standing pose into its first frame
(the robot would otherwise jump into it in one control step and fall).

The correspondence is kinematic: joint angles only, no masses and no centre of mass. A person's
proportions are not the robot's, so the same segment directions can put the robot's weight over
its toes where the person's was over the feet (the CMU pick-up clip tips the robot within ten
control steps as retargeted). Making the imitated motion stable is the planner's job, from what
the robot's feet sense (:mod:`npimitate.inference.balance`). A centre-of-mass correction computed
from the simulator's model (:func:`npimitate.sim.balance.balance_postures`) remains as a named
comparison, ``balance_limit``: where a posture's static centre of mass at 0 kg lies more than
that over the feet (-1 heel pads .. +1 toe pads, ``COM_BALANCE_LIMIT`` in the docs' comparison),
its legs are turned back about the ankles just enough. The default run never uses it.

A person also moves faster than this robot's servos can follow with torque to spare: the servos
are rated 5 rad/s, and at speed their velocity gain uses up torque (2 N m s/rad of a 9 N m
rating), so that at 2.5 rad/s about half is left. A demonstration whose fastest joint moves faster
than ``MAX_JOINT_SPEED`` is slowed down uniformly until it does not
(:func:`npimitate.sim.retarget.pace`; the CMU pick-up clip's shoulders reach 6.3 rad/s, so it is
played 2.5 times slower; the synthetic lift's fastest joint moves at 0.92 rad/s and is unchanged).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from npimitate.sim.balance import balance_postures
from npimitate.sim.bvh import read_bvh
from npimitate.sim.lift_task import STAND_POSE
from npimitate.sim.retarget import CONTROL_DT, Retargeted, joint_speed, lead_in, pace, retarget
from npimitate.sim.synthetic_teacher import synthetic_lift

SYNTHETIC = "synthetic"
"""``--demo`` of the synthetic lift and offer."""
PICK_UP = "pick-up"
"""``--demo`` of the shipped recording (CMU subject 115, trial 1), the default demonstration."""
PICK_UP_FILE = "cmu-115-01-pick-up-box-bend-waist.bvh"
DEFAULT_DEMO = PICK_UP
LEAD_IN_S = 0.5
"""Seconds of the move from the standing pose into a recording's first frame."""
COM_BALANCE_LIMIT = 0.0
"""The centre-of-mass comparison's bound on a posture's static centre of mass at 0 kg over the
feet (-1 heels .. +1 toes): the middle of the feet (``balance_limit``; off by default)."""
MAX_JOINT_SPEED = 2.5
"""Fastest joint speed (rad/s) a demonstration may ask of the robot; faster ones are slowed."""


@dataclass(frozen=True)
class Demonstration:
    """A demonstration mapped onto the robot.

    Attributes:
        source: ``"synthetic"`` or the BVH file's path as given.
        synthetic: True for the synthetic demonstration (generated, not recorded).
        joint_angles: ``(T, 25)`` robot joint angles at ``CONTROL_DT``, within the joint limits.
        frames: T.
        duration_s: ``T * CONTROL_DT`` (each frame is one control period, as in an episode).
        clipped_joints: names of the joints whose mapped angles had to be clipped to the limits.
        human_positions: ``(T, J, 3)`` the human skeleton's joint positions in metres (Y up).
        human_parents: ``(J,)`` parent index of each human joint, -1 for the root.
        dropped_tpose: whether a calibration T-pose first frame was dropped.
        lead_in_frames: frames of the move from the standing pose that precede the recording
            (0 for the synthetic demonstration); the human is shown still in its first pose there.
        balance_limit: the bound the postures were balanced to, or None where they were not.
        balance_lean: ``(T,)`` the lean of the legs applied to each frame (rad; 0 where none was,
            and in the lead-in).
        speed_limit: the fastest joint speed (rad/s) the motion was paced to, or None.
        time_scale: how many times slower than demonstrated the motion is played (1.0: as
            demonstrated).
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
    lead_in_frames: int = 0
    balance_limit: float | None = None
    balance_lean: np.ndarray | None = None
    speed_limit: float | None = None
    time_scale: float = 1.0

    @property
    def dt(self) -> float:
        return CONTROL_DT

    @property
    def balanced_frames(self) -> int:
        """Frames whose legs ``balance_postures`` turned back."""
        return 0 if self.balance_lean is None else int(np.count_nonzero(self.balance_lean))

    def pace_record(self) -> dict:
        """``{speed_limit_rad_s, time_scale}`` for result files."""
        return {"speed_limit_rad_s": self.speed_limit, "time_scale": self.time_scale}

    def balance_record(self) -> dict:
        """``{limit, frames, max_lean_rad}`` for result files (``limit`` None: not balanced)."""
        lean = np.zeros(1) if self.balance_lean is None else self.balance_lean
        return {
            "limit": self.balance_limit,
            "frames": self.balanced_frames,
            "max_lean_rad": float(lean.max()),
        }


def _from_retargeted(
    source: str,
    synthetic: bool,
    r: Retargeted,
    parents,
    lead_in_frames: int = 0,
    balance_limit: float | None = None,
    speed_limit: float | None = MAX_JOINT_SPEED,
) -> Demonstration:
    q, human, lean, time_scale = r.joint_angles, r.human_positions, None, 1.0
    check_motion(q, source)
    if speed_limit is not None:
        speed = joint_speed(q)
        q, time_scale = pace(q, speed, speed_limit)
        human, _ = pace(human, speed, speed_limit)
    if balance_limit is not None:
        balanced = balance_postures(q, limit=balance_limit)
        q = balanced.joint_angles
        lean = np.concatenate([np.zeros(lead_in_frames), balanced.lean])
        lean.setflags(write=False)
    q = lead_in(q, STAND_POSE, lead_in_frames)
    q.setflags(write=False)
    still = np.repeat(human[:1], lead_in_frames, axis=0)
    return Demonstration(
        source=source,
        synthetic=synthetic,
        joint_angles=q,
        frames=int(q.shape[0]),
        duration_s=q.shape[0] * CONTROL_DT,
        clipped_joints=r.clipped_joints,
        human_positions=np.concatenate([still, human]),
        human_parents=np.asarray(parents),
        dropped_tpose=r.dropped_tpose,
        lead_in_frames=lead_in_frames,
        balance_limit=balance_limit,
        balance_lean=lean,
        speed_limit=speed_limit,
        time_scale=float(time_scale),
    )


MIN_MOTION_FRAMES = 10
"""Fewest control periods (0.32 s) a demonstration must last."""
MIN_MOTION_RAD = 0.05
"""Least range some robot joint must move through in a demonstration."""


def check_motion(joint_angles: np.ndarray, source: str) -> None:
    """Refuse a degenerate demonstration: too short, or no joint moving.

    Raises:
        ValueError: naming ``source`` and the reason.
    """
    q = np.asarray(joint_angles)
    if q.shape[0] < MIN_MOTION_FRAMES:
        raise ValueError(
            f"{source}: {q.shape[0]} frames at the 32 ms control period; a demonstration needs "
            f"at least {MIN_MOTION_FRAMES}"
        )
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{source}: the retargeted joint angles are not all finite")
    moved = float(np.max(q.max(axis=0) - q.min(axis=0)))
    if moved < MIN_MOTION_RAD:
        raise ValueError(
            f"{source}: no joint moves more than {moved:.3g} rad; a demonstration must move "
            f"(at least {MIN_MOTION_RAD} rad)"
        )


def check_retargeting(balance_limit=None, speed_limit=None, lean_axis=False) -> None:
    """Raise ``ValueError`` naming the option unless ``balance_limit`` is None or strictly
    between -1 and 1, ``speed_limit`` is None or a finite speed > 0 rad/s, and ``lean_axis``
    (the planner's lean, ``npimitate.experiment.teacher.load_teacher``) is a bool."""
    if not isinstance(lean_axis, bool):
        raise ValueError(f"lean_axis: expected true or false, got {lean_axis!r}")
    if balance_limit is not None and not (
        isinstance(balance_limit, int | float) and -1.0 < balance_limit < 1.0
    ):
        raise ValueError(
            f"balance_limit: expected None or a position strictly between -1 (heels) and 1 "
            f"(toes), got {balance_limit!r}"
        )
    if speed_limit is not None and not (
        isinstance(speed_limit, int | float) and np.isfinite(speed_limit) and speed_limit > 0
    ):
        raise ValueError(
            f"speed_limit: expected None or a finite speed > 0 rad/s, got {speed_limit!r}"
        )


def retargeting_from_records(balance: dict | None, pace: dict | None) -> dict:
    """``load_demonstration`` options from a result file's ``balance`` and ``pace`` records
    (``Teacher.balance_record``, ``Demonstration.pace_record``); an absent record leaves its
    option out (the default)."""
    options = {}
    if balance is not None:
        options["balance_limit"] = balance["limit"]
        if "lean_axis" in balance:
            options["lean_axis"] = bool(balance["lean_axis"])
    if pace is not None:
        options["speed_limit"] = pace["speed_limit_rad_s"]
    return options


def shipped_recording() -> Path:
    """The path of the shipped recording (``PICK_UP``) inside the installed package."""
    return Path(str(resources.files("npimitate").joinpath("data", PICK_UP_FILE)))


def demo_file(source: str | os.PathLike) -> Path | None:
    """The BVH file a demonstration source reads (None for ``"synthetic"``)."""
    if isinstance(source, str) and source == SYNTHETIC:
        return None
    if isinstance(source, str) and source == PICK_UP:
        return shipped_recording()
    return Path(source)


def require_demo_source(source: str | os.PathLike, option: str = "--demo") -> None:
    """Raise ``FileNotFoundError`` naming ``option`` unless ``source`` is ``"synthetic"``,
    ``"pick-up"`` or an existing file (``ValueError`` where the path is a folder, a device or a
    pipe): commands call it before they create their output folder."""
    path = demo_file(source)
    if path is not None and path.exists() and not path.is_file():
        kind = "a folder" if path.is_dir() else "not a regular file (a device, pipe or socket)"
        raise ValueError(f"{option}: {source} is {kind}, not a BVH file")
    if path is not None and not path.is_file():
        raise FileNotFoundError(
            f"{option}: no such BVH file: {source} (or '{PICK_UP}', '{SYNTHETIC}')"
        )


def load_demonstration(
    source: str | os.PathLike = DEFAULT_DEMO,
    *,
    seed: int = 0,
    balance_limit: float | None = None,
    speed_limit: float | None = MAX_JOINT_SPEED,
) -> Demonstration:
    """Load the demonstration ``source``: ``"pick-up"`` (the shipped recording), ``"synthetic"``
    (deterministic in ``seed``; 219 frames = 7.008 s) or the path of a BVH file (``seed`` unused
    for recordings; a recording is preceded by ``LEAD_IN_S`` of lead-in from the standing pose).

    ``balance_limit``: the centre-of-mass comparison (it reads the simulator's masses): balance
    the retargeted postures to this bound (a float in (-1, 1), ``COM_BALANCE_LIMIT`` in the
    docs); None (the default): kinematics only. ``speed_limit``: slow the motion down until no
    joint moves faster (rad/s; None: as demonstrated).

    Raises:
        FileNotFoundError: the file does not exist.
        npimitate.sim.bvh.BVHError: the file is malformed (the message names the file and line).
        ValueError: the skeleton lacks joints the correspondence needs (all listed).
        ValueError: ``balance_limit`` is not strictly between -1 and 1, or ``speed_limit`` is
            not a positive speed.
    """
    check_retargeting(balance_limit, speed_limit)
    path = demo_file(source)
    if path is None:
        motion = synthetic_lift(seed)
        return _from_retargeted(
            SYNTHETIC, True, retarget(motion), motion.parents, 0, balance_limit, speed_limit
        )
    motion = read_bvh(path)
    frames = int(round(LEAD_IN_S / CONTROL_DT))
    return _from_retargeted(
        os.fspath(source), False, retarget(motion), motion.parents, frames, balance_limit,
        speed_limit,
    )
