"""The HOAP-2-class humanoid model (``hoap2.xml``): loading, named indices, the held object's mass.

Everything is looked up by name; the joint order is ``npimitate.sim.joints.JOINT_NAMES``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

from npimitate.sim.joints import JOINT_NAMES, N_JOINTS

MODEL_FILE = "hoap2.xml"
OBJECT_BODY = "object"
OBJECT_GEOM = "object_geom"
ROOT_JOINT = "root"
ROBOT_ROOT_BODY = "pelvis"
SOLE_SITES = ("l_sole_site", "r_sole_site")
PAD_GEOM_SUFFIX = "_pad"


GRIP_SUFFIX = "_hand_grip"


@dataclass(frozen=True)
class ServoProfile:
    """How the robot's joint servos are simulated: every joint but the hand grips.

    Attributes:
        kp: stiffness, N m/rad.
        kv: velocity gain (damping), N m s/rad.
        interpolate: ramp each control step's target linearly from the previous one across the
            physics substeps, as a position loop with its own faster clock does; without it the
            target jumps once per 32 ms control step.

    The torque limit (+-9 N m, ``hoap2.xml``) is not part of the profile and stays as modelled.
    The profiles the project measures are ``SERVO_PROFILES``; ``docs/robot.md`` says what each
    one holds.
    """

    kp: float
    kv: float
    interpolate: bool = False

    def __post_init__(self):
        for name, positive in (("kp", True), ("kv", False)):
            value = getattr(self, name)
            ok = (
                isinstance(value, int | float) and not isinstance(value, bool)
                and math.isfinite(value) and (value > 0 if positive else value >= 0)
            )  # fmt: skip
            if not ok:
                bound = "> 0" if positive else ">= 0"
                raise ValueError(f"servo {name}: expected a finite number {bound}, got {value!r}")
        if not isinstance(self.interpolate, bool):
            raise ValueError(f"servo interpolate: expected true or false, got {self.interpolate!r}")

    @property
    def name(self) -> str:
        """The ``SERVO_PROFILES`` name of this profile, or ``"custom"``."""
        return next((k for k, v in SERVO_PROFILES.items() if v == self), "custom")

    def as_dict(self) -> dict:
        """The profile as written into result files (``robot`` of plan.json and report.json)."""
        return {
            "servo_profile": self.name,
            "servo_kp": float(self.kp),
            "servo_kv": float(self.kv),
            "servo_interpolate": bool(self.interpolate),
        }

    @classmethod
    def from_dict(cls, robot: dict) -> ServoProfile:
        """Inverse of ``as_dict`` (a file without ``servo_interpolate`` did not interpolate)."""
        return cls(
            kp=robot["servo_kp"], kv=robot["servo_kv"],
            interpolate=robot.get("servo_interpolate", False),
        )  # fmt: skip


COMPLIANT = ServoProfile(kp=40.0, kv=2.0)
"""The servos written in ``hoap2.xml``: a soft position spring whose target jumps once per control
step. The default: it is the model on which the paper's gap between plan and policy exists."""

RIGID = ServoProfile(kp=600.0, kv=6.0, interpolate=True)
"""The paper's simulator (Webots' HOAP-2): a position loop that is practically rigid below the
servos' 9 N m, its target interpolated across the physics substeps (``docs/robot.md``)."""

SERVO_PROFILES: dict[str, ServoProfile] = {"compliant": COMPLIANT, "rigid": RIGID}


def _compile() -> mujoco.MjModel:
    xml = resources.files("npimitate.sim").joinpath(MODEL_FILE).read_text()
    return mujoco.MjModel.from_xml_string(xml)


def _joint_servos(model: mujoco.MjModel) -> list[int]:
    return [i for i in range(model.nu) if not model.actuator(i).name.endswith(GRIP_SUFFIX)]


def read_servo_gains(model: mujoco.MjModel) -> ServoProfile:
    """The gains of a compiled model's joint servos (they must all be the same)."""
    servos = _joint_servos(model)
    kp = {float(model.actuator_gainprm[i, 0]) for i in servos}
    kv = {float(-model.actuator_biasprm[i, 2]) for i in servos}
    if len(kp) != 1 or len(kv) != 1:
        raise ValueError(f"model: the joint servos have different gains (kp {kp}, kv {kv})")
    return ServoProfile(kp=kp.pop(), kv=kv.pop())


def set_servo_gains(model: mujoco.MjModel, gains: ServoProfile) -> None:
    """Set the joint servos' gains in place on a compiled position-actuator model
    (force ``kp (target - q) - kv qdot``); the grips keep theirs."""
    for i in _joint_servos(model):
        model.actuator_gainprm[i, 0] = gains.kp
        model.actuator_biasprm[i, 1] = -gains.kp
        model.actuator_biasprm[i, 2] = -gains.kv


def load_model(servo: ServoProfile = COMPLIANT) -> mujoco.MjModel:
    """Compile ``hoap2.xml`` (object mass 0 kg) with the joint servos' gains of ``servo``."""
    model = _compile()
    set_servo_gains(model, servo)
    return model


@dataclass(frozen=True)
class RobotIndex:
    """Addresses into ``qpos``/``qvel``/``ctrl`` for the 25 named joints, by ``JOINT_NAMES`` order.

    ``qpos_adr (25,)``, ``dof_adr (25,)``, ``actuator_ids (25,)``; ``root_qpos_adr`` is the first of
    the 7 free-joint coordinates (position, then quaternion w x y z).
    """

    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    root_qpos_adr: int
    root_dof_adr: int
    object_body: int
    sole_sites: tuple[int, int]
    pad_geoms: np.ndarray

    @classmethod
    def of(cls, model: mujoco.MjModel) -> RobotIndex:
        joints = [model.joint(name) for name in JOINT_NAMES]
        for name, joint in zip(JOINT_NAMES, joints, strict=True):
            if joint.type[0] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"joint {name!r}: expected a hinge in the model")
        root = model.joint(ROOT_JOINT)
        pads = [g for g in range(model.ngeom) if model.geom(g).name.endswith(PAD_GEOM_SUFFIX)]
        return cls(
            qpos_adr=np.array([int(j.qposadr[0]) for j in joints]),
            dof_adr=np.array([int(j.dofadr[0]) for j in joints]),
            actuator_ids=np.array([model.actuator(name).id for name in JOINT_NAMES]),
            root_qpos_adr=int(root.qposadr[0]),
            root_dof_adr=int(root.dofadr[0]),
            object_body=model.body(OBJECT_BODY).id,
            sole_sites=(model.site(SOLE_SITES[0]).id, model.site(SOLE_SITES[1]).id),
            pad_geoms=np.array(pads),
        )


def check_actuator_order(model: mujoco.MjModel) -> None:
    """The actuators must come in ``JOINT_NAMES`` order, so ``ctrl (25,)`` is a target vector."""
    names = tuple(model.actuator(i).name for i in range(model.nu))
    if names != JOINT_NAMES:
        raise ValueError(f"model actuators: expected {JOINT_NAMES}, got {names}")
    if model.nu != N_JOINTS:
        raise ValueError(f"model: expected {N_JOINTS} actuators, got {model.nu}")


MAX_MASS_KG = 5.0
"""The heaviest object the task accepts (kg): 70 % of the robot's own 7 kg, twice what any
posture near the lift's final pose holds still. Training, comparison, planned and swept masses
are all bounded by it."""


def validate_mass(mass: float, name: str = "mass") -> float:
    """A held-object mass must be a finite number of kilograms in [0, ``MAX_MASS_KG``]."""
    if isinstance(mass, bool):
        raise ValueError(f"{name}: expected a finite mass 0-{MAX_MASS_KG:g} kg, got {mass!r}")
    try:
        value = float(mass)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"{name}: expected a finite mass 0-{MAX_MASS_KG:g} kg, got {mass!r}"
        ) from err
    if not math.isfinite(value) or not 0.0 <= value <= MAX_MASS_KG:
        raise ValueError(f"{name}: expected a finite mass 0-{MAX_MASS_KG:g} kg, got {value}")
    return value


def set_object_mass(model: mujoco.MjModel, mass: float) -> None:
    """Set the held object's mass (kg) in place on a compiled model, with a solid-sphere inertia.

    The object is modelled as a uniform ball of the visual geom's radius, so its inertia is
    ``2/5 m r^2`` about each axis; 0 kg is valid (the body then only carries the weld).
    Derived constants (``mj_setConst``) are refreshed so the model equals one compiled at this mass.
    """
    value = validate_mass(mass)
    body = model.body(OBJECT_BODY).id
    radius = float(model.geom(OBJECT_GEOM).size[0])
    model.body_mass[body] = value
    model.body_inertia[body] = 0.4 * value * radius**2
    mujoco.mj_setConst(model, mujoco.MjData(model))


def robot_mass(model: mujoco.MjModel) -> float:
    """Total mass of the robot alone (kg), excluding the held object."""
    body = model.body(OBJECT_BODY).id
    return float(model.body_subtreemass[model.body(ROBOT_ROOT_BODY).id] - model.body_mass[body])

