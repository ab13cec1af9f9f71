"""The lift task in MuJoCo as the planner sees it: ``SimulatedLift`` implements
``npimitate.inference.environment.LiftEnvironment`` with ``LiftTask`` (one episode's reset) and
``rollout`` (many episodes at once, on ``nthread`` threads)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from npimitate.sim.lift_task import STAND_POSE, LiftTask, Observation, validate_pose
from npimitate.sim.robot import COMPLIANT, ServoProfile, validate_mass
from npimitate.sim.rollout import RolloutResult, rollout


@dataclass(frozen=True)
class SimulatedLift:
    """The simulated robot lifting an object.

    Attributes:
        servo: the joint servos simulated (``sim.robot.ServoProfile``, default ``COMPLIANT``).
        pose: ``(25,)`` the joint angles every episode starts from (default ``STAND_POSE``).
        nthread: threads of the batched rollouts (default every core).
    """

    servo: ServoProfile = COMPLIANT
    pose: np.ndarray | None = field(default=None, compare=False)
    nthread: int | None = None

    def __post_init__(self):
        if not isinstance(self.servo, ServoProfile):
            raise TypeError(f"servo: expected a ServoProfile, got {type(self.servo).__name__}")
        if self.pose is not None:
            object.__setattr__(self, "pose", validate_pose(self.pose))

    @property
    def start_pose(self) -> np.ndarray:
        return STAND_POSE if self.pose is None else self.pose

    def check_task(self, mass: float) -> float:
        return validate_mass(mass)

    def reset(self, mass: float) -> Observation:
        return LiftTask(servo=self.servo).reset(float(mass), self.pose)

    def rollout(self, targets: np.ndarray, masses: np.ndarray) -> RolloutResult:
        return rollout(targets, masses, nthread=self.nthread, pose=self.pose, servo=self.servo)
