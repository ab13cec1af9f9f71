"""The lift task as a Gymnasium environment, ``npimitate/HumanoidLift-v0``.

``HumanoidLiftEnv`` drives ``LiftTask``, the episode ``SimulatedLift`` resets for the planner, so
a controller that runs here runs on the same robot, step for step, as in the experiment's closed
loops (``sim.rollout.closed_loop``):

- **observations** are the robot's sensors, a ``Dict`` of ``joint_angles (25,)`` rad (the joint
  encoders), ``gyro (3,)`` rad/s (the torso gyro), ``pressures (8,)`` N (the foot sensors) and
  ``cop (1,)``, the normalised centre of pressure they give (-1 heels .. 1 toes);
  ``observation_of`` turns one into the ``Observation`` the project's controllers read;
- **actions** are the 25 joint targets (rad; clipped to ``JOINT_LIMITS``, as the servos are),
  in the joints' own units and ranges rather than normalised to [-1, 1] (Gymnasium's checker
  recommends the latter; an RL user wraps it with ``gymnasium.wrappers.RescaleAction``);
- **the task parameter** is the object's mass: ``reset(options={"mass_kg": m})``, else drawn
  uniformly from ``mass_range_kg`` with the environment's generator (``reset(seed=...)``);
  ``options={"pose": q}`` starts from the joint angles ``q (25,)``;
- **the episode** ends ``terminated`` when the robot falls (``FailureBounds``: a tipped torso,
  a sole off the floor, or a simulation that diverged; ``info["reason"] == "fell"``) and
  ``truncated`` after ``max_steps`` control steps (``"time limit"``); ``info`` carries the mass,
  the step, and whether the joints are at the last target (``reached_final_pose``). The reward
  is 1 for each control step the robot stays up, 0 at the step it falls;
- **render_mode** ``"rgb_array"`` draws the robot from the side camera.

Import ``npimitate.sim`` (any module of it) to register the id with Gymnasium.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from npimitate.sim.joints import JOINT_LIMITS, N_JOINTS
from npimitate.sim.lift_task import EPISODE_STEPS, LiftTask
from npimitate.sim.robot import COMPLIANT, ServoProfile, validate_mass
from npimitate.sim.sensors import GYRO_PITCH_AXIS, Observation

ENV_ID = "npimitate/HumanoidLift-v0"
MASS_RANGE_KG = (0.0, 1.2)
"""The masses a reset draws from where none is given: the paper's feasible range."""
MAX_GYRO = 1e3
MAX_PRESSURE_N = 1e4
"""The observation space's bounds of the gyro (rad/s) and of each foot sensor (N): far beyond any
reading of a robot that has not fallen (a fall ends the episode at 100 rad/s of any joint; the
robot and a 5 kg object weigh about 120 N)."""


def observation_of(obs: dict) -> Observation:
    """The ``Observation`` (``sim.sensors``) of an observation of ``HumanoidLiftEnv``."""
    gyro = np.asarray(obs["gyro"], dtype=float)
    return Observation(
        joint_angles=np.asarray(obs["joint_angles"], dtype=float), gyro=gyro,
        pressures=np.asarray(obs["pressures"], dtype=float), cop=float(obs["cop"][0]),
        pitch_rate=float(gyro[GYRO_PITCH_AXIS]),
    )  # fmt: skip


class HumanoidLiftEnv(gym.Env):
    """The simulated robot lifting an object, driven by joint targets (the module docstring).

    Args:
        servo: the joint servos (``sim.robot.ServoProfile``, default ``COMPLIANT``).
        max_steps: control steps of an episode (default ``EPISODE_STEPS``, the motion's length).
        mass_range_kg: ``(low, high)`` of the masses drawn where a reset gives none.
        render_mode: None or ``"rgb_array"``.
        width, height: the rendered frames' size in pixels.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 31.25}  # the 32 ms control period

    def __init__(self, servo: ServoProfile = COMPLIANT, max_steps: int = EPISODE_STEPS,
                 mass_range_kg: tuple[float, float] = MASS_RANGE_KG,
                 render_mode: str | None = None, width: int = 320,
                 height: int = 240):  # fmt: skip
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        if not isinstance(max_steps, int) or isinstance(max_steps, bool) or max_steps < 1:
            raise ValueError(f"max_steps: expected a positive integer, got {max_steps!r}")
        low, high = (validate_mass(m, name="mass_range_kg") for m in mass_range_kg)
        if low > high:
            raise ValueError(f"mass_range_kg: expected low <= high, got {mass_range_kg!r}")
        self.task = LiftTask(servo=servo)
        self.max_steps, self.mass_range_kg = max_steps, (low, high)
        self.render_mode, self.width, self.height = render_mode, width, height
        self._renderer = None
        self.observation_space = spaces.Dict({
            "joint_angles": spaces.Box(-2 * np.pi, 2 * np.pi, (N_JOINTS,), np.float64),
            "gyro": spaces.Box(-MAX_GYRO, MAX_GYRO, (3,), np.float64),
            "pressures": spaces.Box(0.0, MAX_PRESSURE_N, (8,), np.float64),
            "cop": spaces.Box(-1.0, 1.0, (1,), np.float64),
        })  # fmt: skip
        self.action_space = spaces.Box(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], dtype=np.float64)

    def _obs(self, obs: Observation) -> dict:
        return {
            "joint_angles": np.clip(obs.joint_angles, -2 * np.pi, 2 * np.pi),
            "gyro": np.clip(obs.gyro, -MAX_GYRO, MAX_GYRO),
            "pressures": np.clip(obs.pressures, 0.0, MAX_PRESSURE_N),
            "cop": np.array([obs.cop], dtype=np.float64),
        }

    def _info(self, reason: str | None) -> dict:
        return {"mass_kg": self.task.mass, "step": self.task.steps, "reason": reason,
                "reached_final_pose": self.task.reached_final_pose}  # fmt: skip

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        if "mass_kg" in options:
            mass = validate_mass(options.pop("mass_kg"), name="options['mass_kg']")
        else:
            mass = float(self.np_random.uniform(*self.mass_range_kg))
        pose = options.pop("pose", None)
        if options:
            raise ValueError(f"options: unknown keys {sorted(options)}; expected mass_kg, pose")
        obs = self.task.reset(mass, pose)
        return self._obs(obs), self._info(None)

    def step(self, action):
        obs = self.task.step(np.asarray(action, dtype=np.float64))
        terminated = bool(self.task.failed)
        truncated = not terminated and self.task.steps >= self.max_steps
        reason = "fell" if terminated else ("time limit" if truncated else None)
        reward = 0.0 if terminated else 1.0
        return self._obs(obs), reward, terminated, truncated, self._info(reason)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from npimitate.sim.render import offscreen_gl

            offscreen_gl()
            self._renderer = mujoco.Renderer(self.task.model, self.height, self.width)
        self._renderer.update_scene(self.task.data, camera="side")
        return self._renderer.render().copy()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def register() -> None:
    """Register ``ENV_ID`` with Gymnasium (once; importing ``npimitate.sim`` does it)."""
    if ENV_ID not in gym.registry:
        gym.register(ENV_ID, entry_point=HumanoidLiftEnv, max_episode_steps=None)

