"""Latent actions as the joint targets of an episode.

An episode starts in its start pose (``LiftEnvironment.start_pose``), and a latent
space reconstructs that pose only approximately: the 2-D space of the CMU pick-up decodes the
standing pose with the waist and the neck 0.2 rad off. Sent at the first step, that difference
is a jolt of every servo at once, and with the lean of the legs that balances the first posture
it tips the robot. So the first ``LEAD_IN_STEPS`` targets blend out of the start pose: target
``t`` is ``decode(a_t) + w_t (start - decode(a_0))``, ``w_t`` falling smoothly from 1 at the
first step to 0 at ``LEAD_IN_STEPS`` (the demonstration's own lead-in from the standing pose is
as long). Open-loop rollouts and the closed-loop controller use the same rule, so a plan run
either way sends the same targets.
"""

from __future__ import annotations

import numpy as np

LEAD_IN_STEPS = 16
"""Control steps over which an episode's targets blend out of its start pose (0.512 s)."""


def lead_in_weight(t) -> np.ndarray:
    """``w_t``: 1 at step 0, falling as a smoothstep to 0 at ``LEAD_IN_STEPS`` (array or int)."""
    u = np.minimum(np.asarray(t, dtype=float) / LEAD_IN_STEPS, 1.0)
    return 1.0 - u * u * (3.0 - 2.0 * u)


def joint_targets(latent_space, actions: np.ndarray, start_pose: np.ndarray):
    """Joint targets ``(..., T, J)`` of latent actions ``(..., T, d_a)`` for episodes that start
    in ``start_pose (J,)``, the lead-in blended in."""
    decoded = np.asarray(latent_space.decode(np.asarray(actions, dtype=float)), dtype=float)
    start = np.asarray(start_pose, dtype=float)
    w = lead_in_weight(np.arange(decoded.shape[-2]))[:, None]
    return decoded + w * (start - decoded[..., :1, :])


def joint_target_at(decoded: np.ndarray, first: np.ndarray, t: int,
                    start_pose: np.ndarray) -> np.ndarray:  # fmt: skip
    """The target ``(J,)`` at step ``t`` of an episode that started in ``start_pose (J,)``, whose
    action at ``t`` decodes to ``decoded (J,)`` and whose first action decoded to ``first
    (J,)``: ``joint_targets``'s rule one step at a time, for a controller."""
    start = np.asarray(start_pose, dtype=float)
    return np.asarray(decoded, dtype=float) + lead_in_weight(t) * (start - first)
