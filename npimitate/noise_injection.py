"""Noise-injected histories: perturbed executions of a plan, labelled with the plan's actions.

A history of one plan execution shows the GP policy one state per time step. Executing the plan
again with smooth perturbations of its actions (``explore_around``, as the planner's exploration
does) shows it other states at the same load, and labelling each with the action the plan takes
at that step teaches it to steer back to the plan from there: noise injection, as in DART
(Laskey et al., 2017), with the open-loop plan as the expert. Runs that fell are dropped.

``benchmarks/perturbed_histories.py`` measures what this does to the lift experiment's policy
(docs/results.md, "Noise-injected histories").
"""

from __future__ import annotations

import numpy as np

from npimitate.experiment import History, history_from_arrays


def perturbed_histories(
    latent_space, mass_kg: float, plan: np.ndarray, initial_state: np.ndarray,
    teacher_path: np.ndarray, *, runs: int, scale: float, rng: np.random.Generator,
    thin: int = 1, correlation_steps: float = 30.0, ramp_steps: float = 20.0,
    phase: bool = False,
) -> list[History]:  # fmt: skip
    """Histories of ``runs`` perturbed executions of ``plan (T, d_a)`` at ``mass_kg`` that stood.

    Args:
        latent_space: decodes the perturbed actions and encodes the observed postures.
        initial_state: the plan's state before its first action ``(d_s,)`` (its reset
            observation, ``PlanningResult.initial_state``).
        teacher_path: ``(T, d_a)``; the perturbations' std per latent dimension is ``scale``
            times its std.
        rng: the perturbations' random generator (the same generator state, the same runs).
        thin: each history keeps every ``thin``-th step, the k-th history starting at step
            ``k mod thin``, so that together they cover every step.
        correlation_steps, ramp_steps: as ``explore_around``'s (time correlation; fade-in).
        phase: append the motion's phase to the states, as the policy's histories do.

    Each history's states are those observed before each kept action, as ``history_from_arrays``
    builds them, and its actions are the plan's own at those steps.
    """
    from npimitate.inference.exploration import explore_around, rollout_latent_actions
    from npimitate.inference.planning import observed_states

    plan = np.asarray(plan, dtype=float)
    teacher_path = np.asarray(teacher_path, dtype=float)
    if plan.ndim != 2 or teacher_path.shape[1:] != plan.shape[1:]:
        raise ValueError(
            f"plan and teacher_path: expected shapes (T, d_a) with the same d_a, got "
            f"{plan.shape} and {teacher_path.shape}"
        )
    if int(runs) != runs or runs < 0 or int(thin) != thin or thin < 1:
        raise ValueError(f"runs and thin: expected integers >= 0 and >= 1, got {runs}, {thin}")
    if not scale > 0:
        raise ValueError(f"scale: expected a fraction of the teacher path's std > 0, got {scale}")
    if runs == 0:
        return []
    std = np.maximum(teacher_path.std(0), 1e-3)
    perturbed = explore_around(
        plan, rng, int(runs), scale * std, correlation_steps=correlation_steps,
        ramp_steps=ramp_steps,
    )  # fmt: skip
    result = rollout_latent_actions(latent_space, perturbed, float(mass_kg))
    steps = np.arange(len(plan))
    out: list[History] = []
    for row in np.flatnonzero(~np.asarray(result.failed)):
        states = observed_states(latent_space, result, int(row))
        if not np.all(np.isfinite(states)):
            continue
        full = history_from_arrays(
            mass_kg, plan, states, initial_state, latent_space.latent_dim, phase=phase
        )
        keep = steps % thin == len(out) % thin
        out.append(History(full.mass_kg, full.states[keep], full.actions[keep]))
    return out
