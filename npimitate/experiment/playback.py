"""A policy file (``npimitate.io.policy_file``) run again: its controller rebuilt and its lift
at any mass, closed loop on the robot it was fitted on (``npimitate play``)."""

from __future__ import annotations

import numpy as np

from npimitate.experiment.controller import PolicyController
from npimitate.experiment.lift_criterion import completed_lifts
from npimitate.inference.runtime_policy import RuntimePolicy
from npimitate.sim.rollout import RolloutResult, closed_loop


def controller_of(policy) -> PolicyController:
    """The closed-loop controller of a ``PolicyFile``, as the run that wrote it ran it."""
    return PolicyController(
        policy.latent, RuntimePolicy(policy.fit), policy.nominal_actions,
        policy.entropy_threshold, cop_filter=policy.cop_filter, phase_steps=policy.phase_steps,
        features=policy.features, rest_force_n=policy.rest_force_n,
    )  # fmt: skip


def play(policy, mass_kg: float, *, steps: int | None = None) -> tuple[RolloutResult, bool]:
    """Lift ``mass_kg`` with a ``PolicyFile``'s policy, closed loop, for ``steps`` control steps
    (default the nominal plan's); the rollout (its ``states`` replay it) and whether it completed
    the lift (``completed_lifts`` against the file's teacher path)."""
    controller = controller_of(policy)
    steps = len(policy.nominal_actions) if steps is None else steps
    result = closed_loop(controller, np.array([float(mass_kg)]), steps, servo=policy.servo)
    return result, bool(completed_lifts(result, policy.latent, policy.teacher)[0])
