"""The synthetic demonstration: a generated human "lift and offer", about 7 s, as a BVH motion.

SYNTHETIC: no person was recorded. The motion is generated as joint rotations of a 16-joint human
skeleton (the joint names of the CMU re-fit family, centimetres, Y up, facing +Z) and returned as a
:class:`npimitate.sim.bvh.BVHMotion`, so the synthetic path goes through the same forward kinematics
and kinematic correspondence as a recorded BVH file.

The motion, at 120 Hz: stand with the knees slightly bent (as the robot's ``STAND_POSE``) holding
the object in front of the thighs (upper arms down, elbows bent, forearms turned in); bend forward
from the hips and the lower back and bend the knees, arms reaching down towards the floor; without
a pause, come back up bringing the object in towards the body; extend the arms forward to offer it
(the offer starts before the rise ends); hold. The key postures are a design (``DESIGN``, a
:class:`LiftDesign`, which ``with_channels`` varies for probes), not a measurement:
with them two principal components hold about 98 % of the joint-angle variance, the figure the
paper reports for its recorded teacher. Each transition follows a minimum-jerk profile (Flash &
Hogan 1985), the usual model of unhurried human point-to-point movement. The seed jitters the
timing (about 0.08 s), the amplitudes (about 4 %) and adds mocap-like noise (0.3 deg) that the
retargeting's smoothing removes; the same seed gives the same motion.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from npimitate.sim.bvh import BVHMotion
from npimitate.sim.bvh_kinematics import forward_kinematics

FRAME_RATE_HZ = 120.0
DURATION_S = 7.0
SOURCE = "builtin:synthetic-lift-and-offer"

# Skeleton: (name, parent, offset in cm). Left is +X, forward +Z, up +Y; rest pose arms hanging.
_SKELETON: tuple[tuple[str, int, tuple[float, float, float]], ...] = (
    ("Hips", -1, (0.0, 0.0, 0.0)),
    ("Spine", 0, (0.0, 10.0, 0.0)),
    ("Neck", 1, (0.0, 40.0, 0.0)),
    ("Head", 2, (0.0, 9.0, 0.0)),
    ("Head_end", 3, (0.0, 14.0, 0.0)),
    ("LeftArm", 1, (17.0, 37.0, 0.0)),
    ("LeftForeArm", 5, (0.0, -29.0, 0.0)),
    ("LeftHand", 6, (0.0, -26.0, 0.0)),
    ("LeftHand_end", 7, (0.0, -8.0, 0.0)),
    ("RightArm", 1, (-17.0, 37.0, 0.0)),
    ("RightForeArm", 9, (0.0, -29.0, 0.0)),
    ("RightHand", 10, (0.0, -26.0, 0.0)),
    ("RightHand_end", 11, (0.0, -8.0, 0.0)),
    ("LeftUpLeg", 0, (9.0, -5.0, 0.0)),
    ("LeftLeg", 13, (0.0, -43.0, 0.0)),
    ("LeftFoot", 14, (0.0, -42.0, 0.0)),
    ("LeftFoot_end", 15, (0.0, -6.0, 14.0)),
    ("RightUpLeg", 0, (-9.0, -5.0, 0.0)),
    ("RightLeg", 17, (0.0, -43.0, 0.0)),
    ("RightFoot", 18, (0.0, -42.0, 0.0)),
    ("RightFoot_end", 19, (0.0, -6.0, 14.0)),
)
_ROOT_HEIGHT_CM = 95.0
_ROTATION = ("Zrotation", "Xrotation", "Yrotation")

# Key postures (degrees). pelvis: forward tilt of the pelvis; lumbar: spine flexion; neck: nod;
# ankle: shank tilt forward over the flat foot; knee: flexion; shoulder: flexion (arm forward);
# abduct: arm out to the side; elbow: flexion; inward: internal rotation of the upper arm (turns
# the bent forearms towards each other).
CHANNELS = ("pelvis", "lumbar", "neck", "ankle", "knee", "shoulder", "abduct", "elbow", "inward")
"""The channels of a key posture, in order (degrees)."""
_BODY = slice(0, 5)
_ARMS = slice(5, 9)


@dataclasses.dataclass(frozen=True)
class LiftDesign:
    """The key postures and the timing of the synthetic lift; ``DESIGN`` is the shipped one.

    Attributes:
        poses: key postures by name, each nine angles in degrees, in the order of ``CHANNELS``;
            ``"stand"`` is where the motion starts.
        body_track, arm_track: ``(start s, end s, pose name)`` of each minimum-jerk transition
            of the body's channels (pelvis to knee) and of the arms' (shoulder to inward).

    ``with_channels`` changes some channels of one key posture, for probes of the demonstration
    (docs/robot.md measures several).
    """

    poses: tuple[tuple[str, tuple[float, ...]], ...]
    body_track: tuple[tuple[float, float, str], ...]
    arm_track: tuple[tuple[float, float, str], ...]

    def __post_init__(self):
        names = [name for name, _ in self.poses]
        for name, pose in self.poses:
            if len(pose) != len(CHANNELS):
                raise ValueError(
                    f"poses: {name!r} has {len(pose)} angles, expected {len(CHANNELS)} "
                    f"({', '.join(CHANNELS)})"
                )
        needed = {"stand"} | {name for *_, name in self.body_track + self.arm_track}
        missing = sorted(needed - set(names))
        if missing:
            raise ValueError(f"poses: no key posture named {missing}; the design has {names}")

    def pose(self, name: str) -> np.ndarray:
        """The key posture ``name`` ``(9,)`` in degrees."""
        return np.asarray(dict(self.poses)[name], dtype=np.float64)

    def with_channels(self, name: str, **degrees: float) -> LiftDesign:
        """A copy with the channels given (names of ``CHANNELS``) of key posture ``name``
        replaced, e.g. ``DESIGN.with_channels("offer", ankle=0.0)``."""
        if name not in dict(self.poses):
            raise ValueError(
                f"name: no key posture {name!r}; the design has {list(dict(self.poses))}"
            )
        unknown = sorted(set(degrees) - set(CHANNELS))
        if unknown:
            raise ValueError(f"channels: unknown {unknown}; expected names of {list(CHANNELS)}")
        poses = tuple(
            (n, tuple(float(degrees.get(c, v)) for c, v in zip(CHANNELS, pose, strict=True)))
            if n == name
            else (n, pose)
            for n, pose in self.poses
        )
        return dataclasses.replace(self, poses=poses)


DESIGN = LiftDesign(
    poses=(
        ("stand", (0.0, 2.0, 5.0, 11.5, 23.0, 17.0, 4.0, 40.0, 20.0)),
        # The bottom of the pick is a squat with the hips back (knees 72 deg), as people lift
        # from the floor: a stiff-legged waist bend (knees 55 deg, pelvis 30 deg) put the robot's
        # centre of mass at its toes (it fell forward at 1.4 s with no load). The shanks tilt
        # 22 deg over the feet and the pelvis 12 deg, which keeps the robot's pressure near
        # mid-foot at the bottom, as a person's is (front-back COP 0.10-0.35 at 0 kg over seeds
        # 0-7, played open loop). An earlier design (shanks 28 deg, pelvis 18 deg) reached
        # 0.66-1.00, the toe edge, so the seed's 4 % amplitude jitter decided whether the robot
        # could do the lift at all.
        ("bottom", (12.0, 30.0, -12.0, 22.0, 72.0, 60.0, 4.0, 20.0, 15.0)),
        ("chest", (3.0, 3.0, 3.0, 11.5, 23.0, 50.0, 4.0, 45.0, 30.0)),
        ("offer", (2.0, 2.0, 5.0, 11.5, 23.0, 80.0, 4.0, 20.0, 30.0)),
    ),
    # Body and arms have separate tracks so the offer can begin before the body is fully
    # upright, as people do. The motion starts at once and the arms start drawing the object in
    # while the body is still at the bottom of the bend, so the latent path never stands still
    # until the final hold: a policy whose state is the posture (and COP) alone cannot tell how
    # long to wait in a pause, and would stall there (section III).
    body_track=((0.1, 2.3, "bottom"), (2.5, 4.5, "offer")),
    arm_track=((0.1, 2.0, "bottom"), (1.9, 3.6, "chest"), (3.4, 5.2, "offer")),
)
"""The synthetic lift and offer."""


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``, tau in [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def _track(t: np.ndarray, start: np.ndarray, knots, rng: np.random.Generator) -> np.ndarray:
    """Posture channels ``(F, k)`` through the minimum-jerk transitions ``knots``."""
    value = np.broadcast_to(start, (len(t), len(start))).copy()
    previous = np.asarray(start, dtype=np.float64)
    for t0, t1, target in knots:
        t0, t1 = t0 + rng.normal(0.0, 0.08), t1 + rng.normal(0.0, 0.08)
        target = np.asarray(target) * (1.0 + rng.normal(0.0, 0.04, size=len(target)))
        s = minimum_jerk((t - t0) / (t1 - t0))[:, None]
        value += s * (target - previous)
        previous = target
    return value


def lift_postures(seed: int = 0, design: LiftDesign = DESIGN) -> tuple[np.ndarray, np.ndarray]:
    """Times ``(F,)`` in s and posture channels ``(F, 9)`` in degrees (order ``CHANNELS``)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(DURATION_S * FRAME_RATE_HZ)) + 1) / FRAME_RATE_HZ
    stand = design.pose("stand")
    knots = [(a, b, design.pose(name)[_BODY]) for a, b, name in design.body_track]
    body = _track(t, stand[_BODY], knots, rng)
    knots = [(a, b, design.pose(name)[_ARMS]) for a, b, name in design.arm_track]
    arms = _track(t, stand[_ARMS], knots, rng)
    postures = np.concatenate([body, arms], axis=1)
    postures += rng.normal(0.0, 0.3, size=postures.shape)
    return t, postures


def synthetic_lift(seed: int = 0, design: LiftDesign = DESIGN) -> BVHMotion:
    """The synthetic demonstration as a BVH motion (120 Hz, 841 frames, 7.0 s), deterministic in
    ``seed``; ``design`` its key postures and timing. Root position channels keep the left foot
    planted."""
    _, p = lift_postures(seed, design)
    c = dict(zip(CHANNELS, p.T, strict=True))
    n = len(_SKELETON)
    rot = {name: np.zeros((len(p), 3)) for name, _, _ in _SKELETON}  # (Z, X, Y) per joint
    # Sagittal angles about +X (left): positive tips an upward segment forward and swings a
    # downward one backward.
    shank = c["ankle"]
    thigh = c["ankle"] - c["knee"]
    rot["Hips"][:, 1] = c["pelvis"]
    rot["Spine"][:, 1] = c["lumbar"]
    rot["Neck"][:, 1] = c["neck"]
    for side, out in (("Left", 1.0), ("Right", -1.0)):
        rot[f"{side}UpLeg"][:, 1] = thigh - c["pelvis"]
        rot[f"{side}Leg"][:, 1] = c["knee"]
        rot[f"{side}Foot"][:, 1] = -shank
        # Z then X then Y: abduct, flex forward, then turn the arm about its own long axis.
        rot[f"{side}Arm"][:, 0] = out * c["abduct"]
        rot[f"{side}Arm"][:, 1] = -c["shoulder"]
        rot[f"{side}Arm"][:, 2] = -out * c["inward"]
        rot[f"{side}ForeArm"][:, 1] = -c["elbow"]
    names = tuple(name for name, _, _ in _SKELETON)
    parents = np.array([parent for _, parent, _ in _SKELETON], dtype=np.int64)
    offsets = np.array([off for _, _, off in _SKELETON], dtype=np.float64)
    channels = tuple(
        ()
        if name.endswith("_end")
        else (("Xposition", "Yposition", "Zposition") + _ROTATION if parent < 0 else _ROTATION)
        for name, parent, _ in _SKELETON
    )
    columns = []
    root = np.zeros((len(p), 3))
    root[:, 1] = _ROOT_HEIGHT_CM
    for j in range(n):
        if channels[j]:
            if parents[j] < 0:
                columns.append(root)
            columns.append(rot[names[j]])
    values = np.concatenate(columns, axis=1)
    motion = BVHMotion(SOURCE, names, parents, offsets, channels, 1.0 / FRAME_RATE_HZ, values, 0.01)
    # Shift the root so the left ankle stays where it stands in the first frame.
    ankle = forward_kinematics(motion)[0][:, names.index("LeftFoot")] / motion.unit_scale
    values = values.copy()
    values[:, :3] -= ankle - ankle[0]
    values.setflags(write=False)
    parents.setflags(write=False)
    offsets.setflags(write=False)
    return BVHMotion(SOURCE, names, parents, offsets, channels, 1.0 / FRAME_RATE_HZ, values, 0.01)
