"""How robust a lift is: the same small, smooth perturbations of the latent actions applied to the
closed-loop policy and to a plan run open loop, counting the runs that still complete the lift.

A perturbation is a smooth random offset of every latent action (``explore_around`` of a zero
path: ``scale`` times the teacher path's standard deviation per latent dimension, correlated over
``CORRELATION_STEPS`` control steps, fading in over ``RAMP_STEPS``), drawn from a NumPy
generator seeded by the caller's key (``numpy_generator``). The policy acts on what its sensors
show after the offset; the plan cannot. Both get the same offsets, so the comparison is paired.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from npimitate.experiment.controller import PolicyController
from npimitate.experiment.lift_criterion import completed_lifts
from npimitate.inference.exploration import explore_around, rollout_latent_actions
from npimitate.inference.keys import numpy_generator
from npimitate.sim.environment import SimulatedLift
from npimitate.sim.robot import COMPLIANT, ServoProfile
from npimitate.sim.rollout import closed_loop, run_episodes

CORRELATION_STEPS = 30.0
RAMP_STEPS = 20.0


def action_offsets(teacher: np.ndarray, runs: int, scale: float,
                   rng: np.random.Generator) -> np.ndarray:  # fmt: skip
    """``runs`` smooth offsets ``(runs, T, d_a)`` of latent actions for the teacher path
    ``(T, d_a)``: ``scale`` times its standard deviation per latent dimension; an axis the
    teacher path holds still (the lean of the legs) is not offset."""
    teacher = np.asarray(teacher, dtype=float)
    moves = teacher.std(0) > 0
    offsets = np.zeros((runs,) + teacher.shape)
    offsets[..., moves] = explore_around(
        np.zeros_like(teacher[:, moves]), rng, runs, scale * teacher.std(0)[moves],
        correlation_steps=CORRELATION_STEPS, ramp_steps=RAMP_STEPS,
    )  # fmt: skip
    return offsets


class PerturbedController:
    """A policy controller whose latent action at step t is offset by ``offsets[t]`` before it is
    decoded; the policy still records its own action and sees what the offset did."""

    def __init__(self, controller: PolicyController, offsets: np.ndarray):
        self.controller, self.offsets = controller, np.asarray(offsets, dtype=float)

    def __call__(self, obs) -> np.ndarray:
        action = self.controller.act(obs)
        t = min(self.controller.steps - 1, len(self.offsets) - 1)
        return self.controller.targets(action + self.offsets[t])


@dataclasses.dataclass(frozen=True)
class Robustness:
    """Lifts completed under ``runs`` perturbations at ``mass_kg``, by the policy closed loop and
    by the plan open loop (each a list of booleans, paired run by run)."""

    mass_kg: float
    scale: float
    policy: list[bool]
    plan: list[bool]

    def record(self) -> dict:
        """JSON-ready: counts and per-run outcomes."""
        return {
            "mass_kg": self.mass_kg,
            "scale": self.scale,
            "runs": len(self.policy),
            "policy_completed": int(sum(self.policy)),
            "plan_completed": int(sum(self.plan)),
            "policy": [bool(v) for v in self.policy],
            "plan": [bool(v) for v in self.plan],
        }


def perturbed_lifts(latent_space, teacher: np.ndarray, controller: PolicyController,
                    plan_actions: np.ndarray, mass_kg: float, *, runs: int, scale: float,
                    key: jax.Array, servo: ServoProfile = COMPLIANT) -> Robustness:  # fmt: skip
    """Run the policy closed loop and ``plan_actions (T, d_a)`` open loop at ``mass_kg`` with each
    of ``runs`` offsets (``action_offsets``, drawn from ``numpy_generator(key)``; the commands
    pass ``RunKeys.perturbations``, so every command draws the same ones for a seed) added to
    their latent actions; which runs complete the lift."""
    rng = numpy_generator(key)
    offsets = action_offsets(teacher, runs, scale, rng)
    plan_actions = np.asarray(plan_actions, dtype=float)
    steps = len(plan_actions)
    opened = rollout_latent_actions(
        latent_space, plan_actions[None] + offsets, mass_kg, env=SimulatedLift(servo=servo)
    )
    plan_ok = completed_lifts(opened, latent_space, teacher)

    def lift(offset):
        def job(c):
            result = closed_loop(PerturbedController(c, offset), np.array([mass_kg]), steps,
                                 servo=servo)  # fmt: skip
            return bool(completed_lifts(result, latent_space, teacher)[0])

        return job

    policy_ok = run_episodes(controller, [lift(offset) for offset in offsets])
    return Robustness(float(mass_kg), float(scale), policy_ok, [bool(v) for v in plan_ok])
