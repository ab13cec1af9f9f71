"""The HOAP-2-class humanoid model (``hoap2.xml``): loading, named indices, the held object's mass.

Everything is looked up by name; the joint order is ``npimitate.sim.joints.JOINT_NAMES``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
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
class ServoGains:
    """Position-servo gains of every joint but the hand grips.

    Attributes:
        kp: stiffness, N m/rad (``hoap2.xml``: 40).
        kv: velocity gain (damping), N m s/rad (``hoap2.xml``: 2).

    The torque limit (+-9 N m) is not a gain and stays as modelled.
    """

    kp: float
    kv: float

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


_servo_override: ServoGains | None = None


def use_servo_gains(gains: ServoGains | None) -> None:
    """Simulate every joint servo with ``gains`` from now on, in this process (``None``: as
    modelled in ``hoap2.xml``). Models compiled afterwards (``load_model``, and the rollouts' and
    settled starts' caches, which are keyed by the gains) use them; a ``LiftTask`` made earlier
    keeps its own. Servo stiffness is the one robot figure the published HOAP-2 data leave open
    (``docs/robot.md``), so it is a setting, reported with every result."""
    global _servo_override
    if gains is not None and not isinstance(gains, ServoGains):
        raise TypeError(f"gains: expected ServoGains or None, got {type(gains).__name__}")
    _servo_override = gains


@contextmanager
def servo_gains_in_effect(gains: ServoGains | None) -> Iterator[ServoGains]:
    """``use_servo_gains(gains)`` inside a ``with`` block, the previous setting restored after;
    yields the gains in effect (``None``: the setting in effect stays)."""
    previous = _servo_override
    if gains is not None:
        use_servo_gains(gains)
    try:
        yield servo_gains()
    finally:
        use_servo_gains(previous)


def servo_gains() -> ServoGains:
    """The joint servo gains the simulator uses now (``use_servo_gains``, else the model's)."""
    return _servo_override if _servo_override is not None else modelled_servo_gains()


def servo_gains_from(kp: float | None = None, kv: float | None = None) -> ServoGains | None:
    """``ServoGains`` with ``kp`` and ``kv`` where given and the model's values where not; None
    when neither is given (command-line options that leave the model as it is)."""
    if kp is None and kv is None:
        return None
    modelled = modelled_servo_gains()
    return ServoGains(kp=modelled.kp if kp is None else kp, kv=modelled.kv if kv is None else kv)


def robot_settings() -> dict:
    """The simulated robot's settings as written into result files: ``{servo_kp, servo_kv}``."""
    gains = servo_gains()
    return {"servo_kp": float(gains.kp), "servo_kv": float(gains.kv)}


def _compile() -> mujoco.MjModel:
    xml = resources.files("npimitate.sim").joinpath(MODEL_FILE).read_text()
    return mujoco.MjModel.from_xml_string(xml)


def _joint_servos(model: mujoco.MjModel) -> list[int]:
    return [i for i in range(model.nu) if not model.actuator(i).name.endswith(GRIP_SUFFIX)]


def read_servo_gains(model: mujoco.MjModel) -> ServoGains:
    """The gains of a compiled model's joint servos (they must all be the same)."""
    servos = _joint_servos(model)
    kp = {float(model.actuator_gainprm[i, 0]) for i in servos}
    kv = {float(-model.actuator_biasprm[i, 2]) for i in servos}
    if len(kp) != 1 or len(kv) != 1:
        raise ValueError(f"model: the joint servos have different gains (kp {kp}, kv {kv})")
    return ServoGains(kp=kp.pop(), kv=kv.pop())


_modelled: list[ServoGains] = []


def modelled_servo_gains() -> ServoGains:
    """The joint servo gains written in ``hoap2.xml``."""
    if not _modelled:
        _modelled.append(read_servo_gains(_compile()))
    return _modelled[0]


def set_servo_gains(model: mujoco.MjModel, gains: ServoGains) -> None:
    """Set the joint servos' gains in place on a compiled position-actuator model
    (force ``kp (target - q) - kv qdot``); the grips keep theirs."""
    for i in _joint_servos(model):
        model.actuator_gainprm[i, 0] = gains.kp
        model.actuator_biasprm[i, 1] = -gains.kp
        model.actuator_biasprm[i, 2] = -gains.kv


def load_model(gains: ServoGains | None = None) -> mujoco.MjModel:
    """Compile ``hoap2.xml`` (object mass 0 kg) with the servo ``gains`` (default: the current
    ones, ``servo_gains``)."""
    model = _compile()
    set_servo_gains(model, servo_gains() if gains is None else gains)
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


def validate_mass(mass: float, name: str = "mass") -> float:
    """A held-object mass must be a finite, non-negative number of kilograms."""
    try:
        value = float(mass)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: expected a finite mass >= 0 kg, got {mass!r}") from err
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name}: expected a finite mass >= 0 kg, got {value}")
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


def robot_weight_n(model: mujoco.MjModel | None = None) -> float:
    """The robot's own weight (N) under the model's gravity, excluding the held object
    (``model`` default: ``hoap2.xml``); what the feet carry standing still with nothing held."""
    if model is None:
        return _default_robot_weight_n()
    return robot_mass(model) * float(np.linalg.norm(model.opt.gravity))


@lru_cache(maxsize=1)
def _default_robot_weight_n() -> float:
    return robot_weight_n(_compile())
