"""What the planner and the exploration need of a robot and its task: ``LiftEnvironment``.

Inference knows no simulator. It resets an episode for a task parameter (the held mass) and
reads the sensors there, and it runs many joint-target sequences at once, all the rollouts of a
planning trial in one batched call, so that an implementation can spread them over the cores.
``npimitate.sim.environment.SimulatedLift`` is the MuJoCo implementation; the experiment makes
one and hands it to the planner, the exploration and the static holds.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class SensorReading(Protocol):
    """The sensors at one step: joint encoders, the centre of pressure the foot sensors give
    (-1 heels .. 1 toes) and the torso gyro's pitch rate (rad/s)."""

    joint_angles: np.ndarray
    cop: float
    pitch_rate: float


class BatchedRollout(Protocol):
    """Sensor traces of ``B`` episodes over ``T`` control steps, and how each ended:
    ``joint_angles (B, T, J)``, ``cop (B, T)``, ``pitch_rate (B, T)``, ``failed (B,)``,
    ``fail_step (B,)`` (-1 where none) and ``reached_final_pose (B,)``."""

    joint_angles: np.ndarray
    cop: np.ndarray
    pitch_rate: np.ndarray
    failed: np.ndarray
    fail_step: np.ndarray
    reached_final_pose: np.ndarray


class LiftEnvironment(Protocol):
    """A robot holding an object of a given mass, driven by joint targets."""

    @property
    def start_pose(self) -> np.ndarray:
        """``(J,)``: the joint angles every episode starts from."""
        ...

    def check_task(self, mass: float) -> float:
        """``mass`` (kg) as a float if the task accepts it, else a ``ValueError`` naming it."""
        ...

    def reset(self, mass: float) -> SensorReading:
        """Start an episode holding ``mass`` kg and read the sensors before the first action."""
        ...

    def rollout(self, targets: np.ndarray, masses: np.ndarray) -> BatchedRollout:
        """Run the joint targets ``(B, T, J)``, episode ``b`` holding ``masses[b]`` kg."""
        ...
