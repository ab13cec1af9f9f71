"""Sensors of the humanoid, read from MuJoCo by name, and the features the learner sees.

The learner sees joint angles, the torso gyro (3 axes, rad/s), the eight sole pressures (N) and the
front-back centre of pressure (section II-B of the paper: front four minus back four). The frame
sensors (torso, pelvis and foot orientation, sole positions) are for failure detection only.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

GYRO = "torso_gyro"
PRESSURE_SENSORS: tuple[str, ...] = tuple(
    f"{side}_{fb}_{io}_touch"
    for side in "lr"
    for fb in ("front", "back")
    for io in ("outer", "inner")
)
"""The eight sole pressure (touch) sensors, left foot first; per foot front-outer, front-inner,
back-outer, back-inner."""
FRONT = np.array(["_front_" in name for name in PRESSURE_SENSORS])
TORSO_ZAXIS = "torso_zaxis"
PELVIS_ZAXIS = "pelvis_zaxis"
FOOT_ZAXES = ("l_foot_zaxis", "r_foot_zaxis")
SOLE_POSITIONS = ("l_sole_pos", "r_sole_pos")
GYRO_PITCH_AXIS = 1
"""Gyro component about the robot's lateral (+y, left) axis: positive = torso pitching forward."""
MIN_TOTAL_FORCE = 1e-6
"""Below this total sole force (N) the robot is airborne and the COP is reported as 0."""


class Observation(NamedTuple):
    """What the robot senses after one control period.

    ``joint_angles (25,)`` rad in ``JOINT_NAMES`` order; ``gyro (3,)`` rad/s in the torso frame;
    ``pressures (8,)`` N in ``PRESSURE_SENSORS`` order; ``cop`` the normalised front-back centre of
    pressure in [-1, 1], + toward the toes; ``pitch_rate`` = ``gyro[1]`` rad/s, + pitching forward.
    """

    joint_angles: np.ndarray
    gyro: np.ndarray
    pressures: np.ndarray
    cop: float
    pitch_rate: float


def sensor_slice(model: mujoco.MjModel, name: str) -> slice:
    """The slice of ``sensordata`` holding sensor ``name``; unknown names raise ``ValueError``."""
    sensor_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
    if sensor_id < 0:
        known = [model.sensor(i).name for i in range(model.nsensor)]
        raise ValueError(f"sensor name: expected one of {known}, got {name!r}")
    start = int(model.sensor_adr[sensor_id])
    return slice(start, start + int(model.sensor_dim[sensor_id]))


def read_sensor(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    """A copy of the current reading of sensor ``name``, shape ``(dim,)``."""
    return np.array(data.sensordata[sensor_slice(model, name)])


class SensorLayout:
    """Column indices of the named sensors in ``sensordata``, for batched reads ``(..., nsens)``."""

    def __init__(self, model: mujoco.MjModel):
        self.gyro = _indices(model, GYRO)
        self.pressures = np.concatenate([_indices(model, n) for n in PRESSURE_SENSORS])
        self.torso_zaxis = _indices(model, TORSO_ZAXIS)
        self.pelvis_zaxis = _indices(model, PELVIS_ZAXIS)
        self.foot_zaxes = np.stack([_indices(model, n) for n in FOOT_ZAXES])
        self.sole_positions = np.stack([_indices(model, n) for n in SOLE_POSITIONS])


def _indices(model: mujoco.MjModel, name: str) -> np.ndarray:
    s = sensor_slice(model, name)
    return np.arange(s.start, s.stop)


def center_of_pressure(pressures: np.ndarray) -> np.ndarray:
    """Normalised front-back COP ``(front four - back four) / total``: ``(..., 8) -> (...)``.

    In [-1, 1], + toward the toes; 0 where the feet carry no load (less than ``MIN_TOTAL_FORCE``).
    """
    pressures = np.asarray(pressures, dtype=np.float64)
    if pressures.shape[-1] != len(PRESSURE_SENSORS):
        raise ValueError(f"pressures: expected shape (..., 8), got {pressures.shape}")
    # explicit, fixed-order sums: a row gives bitwise the same COP alone or inside a batch
    front = [pressures[..., i] for i in np.flatnonzero(FRONT)]
    back = [pressures[..., i] for i in np.flatnonzero(~FRONT)]
    front_sum = ((front[0] + front[1]) + front[2]) + front[3]
    back_sum = ((back[0] + back[1]) + back[2]) + back[3]
    total = front_sum + back_sum
    diff = front_sum - back_sum
    safe = np.where(total > MIN_TOTAL_FORCE, total, 1.0)
    return np.where(total > MIN_TOTAL_FORCE, diff / safe, 0.0)


def total_foot_force(pressures: np.ndarray) -> np.ndarray:
    """The total force (N) of the eight foot pressure sensors, ``(..., 8) -> (...)``, summed in a
    fixed order (so that a batch row equals the same reading taken alone)."""
    pressures = np.asarray(pressures, dtype=np.float64)
    if pressures.shape[-1] != len(PRESSURE_SENSORS):
        raise ValueError(f"pressures: expected shape (..., 8), got {pressures.shape}")
    total = ((pressures[..., 0] + pressures[..., 1]) + pressures[..., 2]) + pressures[..., 3]
    return total + (
        ((pressures[..., 4] + pressures[..., 5]) + pressures[..., 6]) + pressures[..., 7]
    )


def foot_load(pressures: np.ndarray, rest_force_n: float) -> np.ndarray:
    """The load on the feet: the total sole force over ``rest_force_n``, the force the feet
    sensed standing at rest with nothing held, minus one, ``(..., 8) -> (...)``.

    Standing still it is about the held mass over the robot's mass (0 empty-handed); the
    motion's own accelerations move it too (by 0.1-0.14 during the CMU lift), which is why a
    policy reads it once, at rest (``npimitate.experiment.histories.POLICY_INPUTS``).
    """
    if not rest_force_n > 0:
        raise ValueError(f"rest_force_n: expected a force > 0 N, got {rest_force_n!r}")
    return total_foot_force(pressures) / rest_force_n - 1.0
