"""The lift task: the humanoid stands holding an object of a given mass and follows joint targets.

One control step applies 25 position targets for ``CONTROL_DT`` (32 ms, as in the paper's
section IV) as 8 physics steps of 4 ms; an episode is ``EPISODE_STEPS`` = 219 steps (7.008 s). The
mass is the task parameter theta: it is set on the compiled model, never observed by the learner.

Reset: the joints are put at the pose, the pelvis is turned and lifted so that both soles lie flat
on the floor with zero penetration, and the robot settles for ``SETTLE_S`` holding the pose while
gravity is ramped smoothly from 0 to g over ``GRAVITY_RAMP_S`` (so robot and object weight come on
quasi-statically), with ``SETTLE_DAMPING`` added to every hinge until ``SETTLE_FREE_STEPS`` steps
after the ramp (damping moves no equilibrium, it only removes the sway); the settled state (clock
reset to 0) and the solver warm start are the start, cached per (mass, pose, servo gains).

Failure (``FailureBounds``), checked after every control step: torso tilt past a bound, a sole
off flat contact (foot tilt or sole height past a bound), or a non-finite / diverging state. After
a failure the episode stops: later steps repeat the observation of the failing step.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from npimitate.sim.joints import JOINT_INDEX, JOINT_LIMITS, N_JOINTS
from npimitate.sim.robot import (
    COMPLIANT,
    RobotIndex,
    ServoProfile,
    check_actuator_order,
    load_model,
    set_object_mass,
    validate_mass,
)
from npimitate.sim.sensors import (
    GYRO_PITCH_AXIS,
    Observation,
    SensorLayout,
    center_of_pressure,
)

__all__ = [
    "CONTROL_DT",
    "EPISODE_STEPS",
    "STAND_POSE",
    "FailureBounds",
    "LiftTask",
    "Observation",
]

CONTROL_DT = 0.032
EPISODE_STEPS = 219
SETTLE_S = 2.0
GRAVITY_RAMP_S = 1.0
SETTLE_DAMPING = 3.0
SETTLE_FREE_STEPS = 125
POSE_TOLERANCE = 0.2
"""Success needs every final joint angle within this many radians of its (clipped) final target."""


def _pose(**angles: float) -> np.ndarray:
    q = np.zeros(N_JOINTS)
    for name, value in angles.items():
        q[JOINT_INDEX[name]] = value
    return q


def _both(**angles: float) -> dict[str, float]:
    return {f"{side}_{name}": value for side in "lr" for name, value in angles.items()}


STAND_POSE: np.ndarray = _pose(
    **_both(
        hip_pitch=0.2,
        knee_pitch=0.4,
        ankle_pitch=0.2,
        shoulder_pitch=0.3,
        elbow=-0.6,
        hand_grip=0.5,
    )
)
"""Standing start, ``(25,)`` rad: knees slightly bent (hip, knee, ankle 0.2, 0.4, 0.2 keep the hips
over the ankles), forearms forward holding the object in front of the thighs."""


@dataclass(frozen=True)
class FailureBounds:
    """When the robot counts as fallen (all angles in rad, lengths in m, speeds in rad/s or m/s).

    ``torso_tilt``: angle of the chest's z axis from vertical (126 degrees). A lift's deliberate
    bow stays below it: the CMU pick-up clip bows the chest to 1.84 rad (105 degrees, past
    horizontal), which the earlier bound of 1.4 rad (80 degrees) counted as a fall. A robot that
    tips over with its feet planted lifts a heel or a toe first, which ``foot_tilt`` catches.
    ``foot_tilt``: angle of either sole from horizontal (0.05 rad lifts a heel or toe by about
    5 mm); ``sole_height``: height of either sole above its resting height; ``max_speed``: any
    generalised velocity beyond it means MuJoCo diverged.
    """

    torso_tilt: float = 2.2
    foot_tilt: float = 0.05
    sole_height: float = 0.01
    max_speed: float = 100.0


class TaskKinematics:
    """Per-model indices shared by ``LiftTask`` and the batched rollouts."""

    def __init__(self, model: mujoco.MjModel):
        check_actuator_order(model)
        self.index = RobotIndex.of(model)
        self.sensors = SensorLayout(model)
        self.substeps = int(round(CONTROL_DT / model.opt.timestep))
        if not np.isclose(self.substeps * model.opt.timestep, CONTROL_DT):
            raise ValueError(
                f"model timestep: expected a divisor of {CONTROL_DT} s, got {model.opt.timestep}"
            )
        self.nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        self.qpos_start = 1  # FULLPHYSICS state = time, qpos, qvel, ...
        self.qvel_start = 1 + model.nq
        self.nq, self.nv = model.nq, model.nv
        # resting height of the sole site: the pads' radius above the floor
        self.sole_rest_height = float(model.geom_size[self.index.pad_geoms[0], 0])

    def observe(self, state: np.ndarray, sensordata: np.ndarray) -> dict[str, np.ndarray]:
        """Observation arrays from ``state (..., nstate)`` and ``sensordata (..., nsensordata)``."""
        qpos = state[..., self.qpos_start : self.qpos_start + self.nq]
        pressures = sensordata[..., self.sensors.pressures]
        gyro = sensordata[..., self.sensors.gyro]
        return {
            "joint_angles": qpos[..., self.index.qpos_adr],
            "gyro": gyro,
            "pitch_rate": gyro[..., GYRO_PITCH_AXIS],
            "pressures": pressures,
            "cop": center_of_pressure(pressures),
        }

    def failure(
        self, state: np.ndarray, sensordata: np.ndarray, bounds: FailureBounds
    ) -> np.ndarray:
        """Failure flags ``(...)`` from ``state (..., nstate)`` and ``sensordata (..., nsens)``."""
        qvel = state[..., self.qvel_start : self.qvel_start + self.nv]
        finite = np.isfinite(state).all(axis=-1) & np.isfinite(sensordata).all(axis=-1)
        with np.errstate(invalid="ignore"):
            diverged = ~finite | (np.abs(qvel).max(axis=-1) > bounds.max_speed)
            torso_up = sensordata[..., self.sensors.torso_zaxis[2]]
            feet_up = sensordata[..., self.sensors.foot_zaxes[:, 2]]
            sole_z = sensordata[..., self.sensors.sole_positions[:, 2]]
            tipped = torso_up < np.cos(bounds.torso_tilt)
            foot_off = (feet_up < np.cos(bounds.foot_tilt)).any(axis=-1)
            lifted = (sole_z - self.sole_rest_height > bounds.sole_height).any(axis=-1)
        return diverged | tipped | foot_off | lifted


def validate_pose(pose: np.ndarray | None, name: str = "pose") -> np.ndarray:
    """A joint-angle vector ``(25,)`` of finite values (``None`` means ``STAND_POSE``)."""
    if pose is None:
        return STAND_POSE.copy()
    q = np.asarray(pose, dtype=np.float64)
    if q.shape != (N_JOINTS,):
        raise ValueError(f"{name}: expected shape ({N_JOINTS},), got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError(f"{name}: expected finite joint angles, got non-finite values")
    return q


def place_on_floor(
    model: mujoco.MjModel, data: mujoco.MjData, kin: TaskKinematics, pose: np.ndarray
) -> None:
    """Set ``data`` to ``pose`` with both soles level and just touching the floor, at rest."""
    idx = kin.index
    mujoco.mj_resetData(model, data)
    data.qpos[idx.qpos_adr] = np.clip(pose, JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
    mujoco.mj_kinematics(model, data)
    # turn the pelvis by the inverse of the mean sole orientation, so the soles come out level
    quats = []
    for site in idx.sole_sites:
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, data.site_xmat[site])
        quats.append(q)
    mean = quats[0] + quats[1] * np.sign(quats[0] @ quats[1])
    mean /= np.linalg.norm(mean)
    inv = np.zeros(4)
    mujoco.mju_negQuat(inv, mean)
    root = slice(idx.root_qpos_adr + 3, idx.root_qpos_adr + 7)
    pelvis = np.zeros(4)
    mujoco.mju_mulQuat(pelvis, inv, data.qpos[root].copy())
    data.qpos[root] = pelvis
    mujoco.mj_kinematics(model, data)
    lowest = min(data.site_xpos[s, 2] for s in idx.sole_sites)
    data.qpos[idx.root_qpos_adr + 2] += kin.sole_rest_height - lowest
    mujoco.mj_forward(model, data)


def settled_start(
    model: mujoco.MjModel, kin: TaskKinematics, pose: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Start for ``pose`` on ``model`` (mass set): ``(state (nstate,), warmstart (nv,))``.

    The robot is placed on the floor and held at the pose for ``SETTLE_S``; the clock is then reset
    to 0. The solver warm start is returned too, so every path that starts here steps identically.
    """
    data = mujoco.MjData(model)
    place_on_floor(model, data, kin, pose)
    data.ctrl[kin.index.actuator_ids] = pose
    gravity = model.opt.gravity.copy()
    damping = model.dof_damping.copy()
    n_ramp = int(round(GRAVITY_RAMP_S / model.opt.timestep))
    try:
        # extra joint damping only while settling: it changes no equilibrium, it kills the sway
        model.dof_damping[kin.index.dof_adr] += SETTLE_DAMPING
        for i in range(int(round(SETTLE_S / model.opt.timestep))):
            # weight comes on smoothly, so the start is the static equilibrium, not a drop
            s = min(1.0, (i + 1) / n_ramp)
            model.opt.gravity[:] = gravity * (s * s * (3.0 - 2.0 * s))
            if i == n_ramp + SETTLE_FREE_STEPS:
                model.dof_damping[:] = damping
            mujoco.mj_step(model, data)
    finally:
        model.opt.gravity[:] = gravity
        model.dof_damping[:] = damping
    data.time = 0.0
    state = np.empty(kin.nstate)
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return state, data.qacc_warmstart.copy()


_START_CACHE_SIZE = 256


@lru_cache(maxsize=4)
def shared_model(servo: ServoProfile) -> tuple[mujoco.MjModel, TaskKinematics]:
    """The compiled model of ``servo`` and its kinematics, shared between callers, which copy
    the model (``copy.copy``) before they change it."""
    model = load_model(servo)
    return model, TaskKinematics(model)


@lru_cache(maxsize=_START_CACHE_SIZE)
def _cached_start(
    mass: float, pose_bytes: bytes, servo: ServoProfile
) -> tuple[np.ndarray, np.ndarray]:
    base, kin = shared_model(servo)
    model = copy.copy(base)  # the shared model keeps its 0 kg object
    set_object_mass(model, mass)
    return settled_start(model, kin, np.frombuffer(pose_bytes, dtype=np.float64))


def start_state(
    mass: float, pose: np.ndarray | None = None, servo: ServoProfile = COMPLIANT
) -> tuple[np.ndarray, np.ndarray]:
    """Settled start of ``hoap2.xml`` holding ``mass`` kg at ``pose (25,)`` with the ``servo``
    profile, cached.

    Returns copies of ``(state (nstate,), warmstart (nv,))``; see ``settled_start``.
    """
    q = validate_pose(pose)
    state, warmstart = _cached_start(validate_mass(mass), q.tobytes(), servo)
    return state.copy(), warmstart.copy()


def validate_targets(targets: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    """Joint targets of exactly ``shape`` with finite values, as float64."""
    a = np.asarray(targets, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape} joint targets, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: expected finite joint targets, got NaN or inf")
    return a


def substep_targets(previous: np.ndarray, targets: np.ndarray, substeps: int,
                    servo: ServoProfile) -> np.ndarray:
    """The servo targets of each physics substep of one control step, ``(substeps, ..., 25)``:
    ``targets`` held, or ramped linearly from ``previous`` where ``servo.interpolate``."""
    if not servo.interpolate:
        return np.broadcast_to(targets, (substeps,) + np.shape(targets))
    u = (np.arange(1, substeps + 1) / substeps).reshape((substeps,) + (1,) * np.ndim(targets))
    return previous + u * (targets - previous)


def pose_reached(joint_angles: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Whether ``joint_angles (..., 25)`` lie within ``POSE_TOLERANCE`` of clipped ``targets``."""
    goal = np.clip(targets, JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
    with np.errstate(invalid="ignore"):
        return np.abs(joint_angles - goal).max(axis=-1) <= POSE_TOLERANCE


class LiftTask:
    """One simulated lift episode at a time; the model is compiled once.

    ``reset(mass, pose)`` starts an episode; ``step(targets (25,))`` advances one control period and
    returns the ``Observation``. ``failed`` / ``fail_step`` (0-based index of the step after which
    the failure was seen; -1 if none) and ``reached_final_pose`` describe the episode so far.
    """

    def __init__(self, bounds: FailureBounds | None = None, servo: ServoProfile = COMPLIANT):
        self.servo = servo
        self.model = load_model(servo)
        self.data = mujoco.MjData(self.model)
        self.kin = TaskKinematics(self.model)
        self.bounds = bounds or FailureBounds()
        self._state = np.empty(self.kin.nstate)
        self.reset(0.0)

    @property
    def mass(self) -> float:
        return float(self.model.body_mass[self.kin.index.object_body])

    def reset(self, mass: float, pose: np.ndarray | None = None) -> Observation:
        """Start an episode holding ``mass`` kg at ``pose (25,)`` (default ``STAND_POSE``)."""
        mass = validate_mass(mass)
        q = validate_pose(pose)
        set_object_mass(self.model, mass)
        state, warmstart = start_state(mass, q, self.servo)
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        self.data.ctrl[self.kin.index.actuator_ids] = q
        self.data.qacc_warmstart[:] = warmstart
        mujoco.mj_forward(self.model, self.data)
        self.data.qacc_warmstart[:] = warmstart
        self.steps = 0
        self.failed = False
        self.fail_step = -1
        self._last_target = q
        self._obs = self._observe()
        return self._obs

    def step(self, targets: np.ndarray) -> Observation:
        """Hold ``targets (25,)`` (rad, clipped to the joint limits) for one control period."""
        a = validate_targets(targets, (N_JOINTS,), "targets")
        previous, self._last_target = self._last_target, a
        if self.failed:
            self.steps += 1
            return self._obs
        ids = self.kin.index.actuator_ids
        for target in substep_targets(previous, a, self.kin.substeps, self.servo):
            self.data.ctrl[ids] = target
            mujoco.mj_step(self.model, self.data)
        self._obs = self._observe()
        mujoco.mj_getState(self.model, self.data, self._state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        if self.kin.failure(self._state, self.data.sensordata, self.bounds):
            self.failed = True
            self.fail_step = self.steps
        self.steps += 1
        return self._obs

    @property
    def state(self) -> np.ndarray:
        """Full physics state ``(nstate,)`` after the last step (for evaluation and rendering)."""
        return self._state.copy()

    @property
    def reached_final_pose(self) -> bool:
        """No failure so far and the joints are at the last target (within ``POSE_TOLERANCE``)."""
        return (not self.failed) and bool(pose_reached(self._obs.joint_angles, self._last_target))

    def _observe(self) -> Observation:
        mujoco.mj_getState(self.model, self.data, self._state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        o = self.kin.observe(self._state, np.array(self.data.sensordata))
        return Observation(
            joint_angles=o["joint_angles"].copy(),
            gyro=o["gyro"].copy(),
            pressures=o["pressures"].copy(),
            cop=float(o["cop"]),
            pitch_rate=float(o["pitch_rate"]),
        )
