"""Constrained exploration around the current plan (section II-C).

The planner learns its sensor dynamics from rollouts of perturbed plans. Perturbations are smooth
in time (white noise low-pass filtered by a Gaussian of ``correlation_steps`` control periods, so
the servos see motions they can follow), scaled per latent dimension, and bounded by a soft clip
``bound * tanh(x / bound)`` that keeps them smooth. Randomness comes from an explicit
``numpy.random.Generator``; the same seed gives the same perturbations.
"""

from __future__ import annotations

import numpy as np

from npimitate.inference.environment import LiftEnvironment
from npimitate.inference.joint_targets import joint_targets


def smooth_perturbations(
    rng: np.random.Generator,
    num: int,
    steps: int,
    scale: float | np.ndarray,
    *,
    correlation_steps: float | np.ndarray = 12.0,
    bound: float | np.ndarray | None = None,
) -> np.ndarray:
    """Smooth, time-correlated, bounded perturbations, shape ``(num, steps, d)``.

    Args:
        rng: the random generator (explicit, never global).
        num: number of perturbed sequences.
        steps: T, the number of control steps.
        scale: marginal standard deviation per dimension, ``(d,)`` (or a scalar for ``d = 1``).
        correlation_steps: width (standard deviation, in steps) of the Gaussian smoothing kernel,
            a scalar or one per dimension ``(d,)``.
        bound: largest absolute perturbation per dimension, ``(d,)`` or scalar;
            default ``3 * scale``.
    """
    scale = np.atleast_1d(np.asarray(scale, dtype=float))
    if scale.ndim != 1 or np.any(scale < 0):
        raise ValueError(f"scale must be non-negative with shape (d,), got {scale!r}")
    if num < 1 or steps < 1:
        raise ValueError(f"num and steps must be >= 1, got num={num}, steps={steps}")
    width = np.broadcast_to(np.asarray(correlation_steps, dtype=float), scale.shape)
    if np.any(width <= 0):
        raise ValueError(f"correlation_steps must be > 0, got {correlation_steps}")
    bound = 3.0 * scale if bound is None else np.broadcast_to(np.asarray(bound, float), scale.shape)
    if np.any(bound <= 0):
        raise ValueError(f"bound must be > 0, got {bound!r}")
    d = scale.shape[0]
    half = int(np.ceil(3 * width.max()))
    lags = np.arange(-half, half + 1)
    kernels = np.exp(-0.5 * (lags[None, :] / width[:, None]) ** 2)
    # unit marginal variance after filtering white noise
    kernels /= np.sqrt(np.sum(kernels**2, axis=1, keepdims=True))
    white = rng.standard_normal((num, steps + 2 * half, d))
    smooth = np.stack(
        [
            np.stack(
                [np.convolve(white[i, :, j], kernels[j], mode="valid") for j in range(d)], -1
            )
            for i in range(num)
        ]
    )
    raw = smooth * scale
    return bound * np.tanh(raw / bound)


def explore_around(
    plan: np.ndarray,
    rng: np.random.Generator,
    num: int,
    scale: float | np.ndarray,
    *,
    correlation_steps: float | np.ndarray = 12.0,
    bound: float | np.ndarray | None = None,
    ramp_steps: float | np.ndarray = 0.0,
) -> np.ndarray:
    """Perturbed copies of ``plan: (T, d_a)``, shape ``(num, T, d_a)``.

    ``ramp_steps``: the perturbations fade in from zero over this many control steps (a smooth
    step), so every copy starts where the plan starts instead of jumping off the start posture
    at its first step; a scalar or one per dimension ``(d_a,)``; 0: no ramp.
    """
    plan = np.asarray(plan, dtype=float)
    if plan.ndim != 2:
        raise ValueError(f"plan must have shape (T, d_a), got {plan.shape}")
    ramp = np.broadcast_to(np.asarray(ramp_steps, dtype=float), plan.shape[1:])
    if not np.all(ramp >= 0):
        raise ValueError(f"ramp_steps must be >= 0, got {ramp_steps!r}")
    scale = np.broadcast_to(np.asarray(scale, float), plan.shape[1:])
    perturbations = smooth_perturbations(
        rng, num, plan.shape[0], scale, correlation_steps=correlation_steps, bound=bound
    )
    if np.any(ramp > 0):
        steps = np.arange(plan.shape[0], dtype=float)[:, None]
        u = np.where(ramp > 0, np.minimum(steps / np.where(ramp > 0, ramp, 1.0), 1.0), 1.0)
        perturbations = perturbations * (u * u * (3.0 - 2.0 * u))[None]
    return plan[None] + perturbations


def rollout_latent_actions(latent_space, actions: np.ndarray, mass: float, *,
                           env: LiftEnvironment):  # fmt: skip
    """Decode latent actions ``(B, T, d_a)`` to joint targets (``joint_targets``: the lead-in out
    of ``env``'s start pose blended in) and roll them out in ``env`` at one mass.

    Returns ``env``'s ``BatchedRollout`` (arrays with leading batch ``B``).
    """
    actions = np.asarray(actions, dtype=float)
    if actions.ndim != 3:
        raise ValueError(f"actions must have shape (B, T, d_a), got {actions.shape}")
    targets = joint_targets(latent_space, actions, env.start_pose)
    masses = np.full(actions.shape[0], float(mass))
    return env.rollout(targets, masses)
