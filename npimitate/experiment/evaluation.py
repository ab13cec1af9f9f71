"""The evaluation: open-loop and closed-loop mass sweeps on the robot, and what they are measured
by: the share of steps the entropy gate handed to the plan, where a closed-loop path lies between
two histories, and the paper's figure-6 comparison of the policy with a plan for an untrained
mass (COP RMSE)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from npimitate.experiment.controller import PolicyController
from npimitate.experiment.histories import History
from npimitate.inference.joint_targets import joint_targets
from npimitate.sim.lift_task import STAND_POSE
from npimitate.sim.robot import COMPLIANT, ServoProfile
from npimitate.sim.rollout import closed_loop, rollout, run_episodes


def open_loop_sweep(latent_space, plan: np.ndarray, masses_kg: Sequence[float], *,
                    servo: ServoProfile = COMPLIANT):  # fmt: skip
    """Execute one latent plan ``(T, d_a)`` open loop at each mass on the robot with ``servo``;
    returns a ``RolloutResult``."""
    targets = joint_targets(latent_space, plan, STAND_POSE)
    masses = np.asarray(masses_kg, dtype=float)
    return rollout(
        np.broadcast_to(targets, (len(masses),) + targets.shape).copy(), masses, servo=servo
    )


def policy_sweep(controller: PolicyController, masses_kg: Sequence[float], steps: int, *,
                 servo: ServoProfile = COMPLIANT):  # fmt: skip
    """Run the closed-loop controller at each mass on the robot with ``servo``.

    Returns ``(RolloutResult, actions (B, T, d_a), states (B, T, d_s), gated (B, T))``; rows of
    the controller records after a failure are padded with NaN. The masses run on
    ``rollout_threads()`` threads (``run_episodes``), each with a copy of ``controller``.
    """

    def sweep(mass):
        def job(c):
            result = closed_loop(c, np.array([mass]), steps, servo=servo)
            a = np.full((steps, c.nominal_actions.shape[1]), np.nan)
            s = np.full((steps, c.state_dim), np.nan)
            g = np.zeros(steps, dtype=bool)
            n = len(c.actions)
            a[:n], s[:n], g[:n] = c.actions, c.states, c.gated
            return result, a, s, g

        return job

    runs = run_episodes(controller, [sweep(float(m)) for m in masses_kg])
    results, actions, states, gated = zip(*runs, strict=True)
    return concat_rollouts(results), np.stack(actions), np.stack(states), np.stack(gated)


def concat_rollouts(results):
    """``RolloutResult``s stacked along the batch, in order (one result of every row)."""
    return type(results[0])(
        *[
            None if values[0] is None else np.concatenate(values)
            for values in zip(*results, strict=True)
        ]
    )


def fallback_share(gated: np.ndarray, fail_step: int) -> float:
    """Share of the executed control steps (up to and including a fall) at which the entropy
    gate handed control to the nominal plan; ``gated (T,)``."""
    steps = int(fail_step) + 1 if fail_step >= 0 else len(gated)
    return float(np.mean(np.asarray(gated[:steps], dtype=bool))) if steps else 0.0


BLEND_MIN_GAP = 0.25
"""``history_blend`` ignores the steps where the two histories' postures are closer than this
share of their median distance: there the blend is ill-defined (0/0 where they meet)."""


def history_blend(path: np.ndarray, lighter: np.ndarray, heavier: np.ndarray, *,
                  min_gap: float = BLEND_MIN_GAP) -> np.ndarray:  # fmt: skip
    """Where a closed-loop latent path lies between two histories, step by step: ``(T,)``, the
    projection of ``path[t] - lighter[t]`` onto ``heavier[t] - lighter[t]`` (0: the lighter
    history's posture, 1: the heavier one's; NaN at the steps ``min_gap`` leaves out and where
    ``path`` is NaN, i.e. after a fall).

    A policy that interpolates between its histories by the object's mass blends in proportion
    to it (0.5 halfway between the training masses); one that follows a history whatever the mass
    does not.
    ``path, lighter, heavier: (T, d)``.
    """
    arrays = {"path": path, "lighter": lighter, "heavier": heavier}
    arrays = {k: np.asarray(v, dtype=float) for k, v in arrays.items()}
    shapes = {k: v.shape for k, v in arrays.items()}
    if len(set(shapes.values())) != 1 or arrays["path"].ndim != 2:
        raise ValueError(f"history_blend: expected three (T, d) arrays of one shape, got {shapes}")
    gap = arrays["heavier"] - arrays["lighter"]
    norm2 = np.sum(gap**2, axis=1)
    keep = (norm2 > 0) & (norm2 >= (min_gap * np.median(np.sqrt(norm2))) ** 2)
    blend = np.sum((arrays["path"] - arrays["lighter"]) * gap, axis=1) / np.where(keep, norm2, 1.0)
    return np.where(keep, blend, np.nan)


def history_separation(histories: Sequence[History], latent_dim: int) -> float | None:
    """RMS over the steps of the (Euclidean) latent-posture distance between the lightest and
    the heaviest of ``histories`` (``None`` with one mass); with 2 latent dimensions it is
    sqrt(2) times a per-coordinate RMSE such as ``plan.json``'s ``latent_rmse_to_teacher``.
    Of 17 different CMU lift runs (0 and 1.0 kg), the policy covered every mass between the two
    in 8 of the 12 whose histories lay at most 0.76 latent units apart, and in none of the 5 with
    them 0.78 or more apart."""
    ordered = sorted(histories, key=lambda h: h.mass_kg)
    if ordered[0].mass_kg == ordered[-1].mass_kg:
        return None
    lighter = ordered[0].latent_postures[:, :latent_dim]
    heavier = ordered[-1].latent_postures[:, :latent_dim]
    return float(np.sqrt(np.mean(np.sum((heavier - lighter) ** 2, axis=1))))


def mean_history_blend(path: np.ndarray, lighter: np.ndarray, heavier: np.ndarray) -> float | None:
    """The one blend ``w`` that best places the whole path, ``path ~ lighter + w (heavier -
    lighter)`` in least squares over the steps ``history_blend`` defines: its per-step values
    weighted by the histories' squared distance, so the steps where they nearly meet count
    little. None if it defines no step."""
    blend = history_blend(path, lighter, heavier)
    keep = np.isfinite(blend)
    if not np.any(keep):
        return None
    weight = np.sum((np.asarray(heavier, float) - np.asarray(lighter, float)) ** 2, axis=1)[keep]
    return float(np.sum(weight * blend[keep]) / np.sum(weight))


def policy_vs_plan(latent_space, controller: PolicyController, nominal_actions: np.ndarray,
                   plan_mass_kg: float, plan_states: np.ndarray,
                   training_states: Sequence[np.ndarray] = (),
                   heavier_actions: np.ndarray | None = None,
                   servo: ServoProfile = COMPLIANT):  # fmt: skip
    """The paper's figure-6 comparison at an untrained mass: run the closed-loop policy and the
    open-loop nominal plan ``(T, d_a)`` at ``plan_mass_kg`` and measure each one's COP trace
    against that of a plan made for the mass (its executed ``plan_states (T, d_s)``, COP in
    column ``d_a``).

    ``training_states``: the lightest and the heaviest training plans' executed states (two
    ``(T, d_s)`` arrays, lightest first); with them the record also places the comparison plan,
    the policy and the open loop between the two (``mean_history_blend``), which says how much
    the comparison can tell: where the plan lies near the open loop's 0, the open loop's COP is
    near the plan's whatever the policy does.

    ``heavier_actions``: the heaviest training plan ``(T, d_a)``; with it that plan is run open
    loop at the mass as well, and the record holds its COP RMSE (``cop_rmse_open_loop_heavier``)
    and, with ``training_states``, its blend (``history_blend["open_loop_heavier"]``): the second
    baseline that senses nothing, which on the CMU clip lifts the lighter masses too.

    Returns ``(record, runs)``: ``record`` has ``mass_kg``, ``cop_rmse_policy``,
    ``cop_rmse_open_loop`` and ``history_blend`` (``{plan, policy, open_loop}``, or None without
    two training plans); ``runs`` is a :class:`ComparisonRuns` of the rollouts behind it.
    """
    d = latent_space.latent_dim
    plan_states = np.asarray(plan_states, dtype=float)
    if plan_states.ndim != 2 or plan_states.shape[1] <= d:
        raise ValueError(
            f"plan_states: expected (T, d_s) with the COP in column {d}, got {plan_states.shape}"
        )
    mass = float(plan_mass_kg)
    policy_result, actions, *_ = policy_sweep(controller, [mass], len(nominal_actions), servo=servo)
    policy_actions = actions[0][np.all(np.isfinite(actions[0]), axis=1)]  # the steps it took
    open_result = open_loop_sweep(latent_space, nominal_actions, [mass], servo=servo)
    heavier_result = None
    if heavier_actions is not None:
        heavier_result = open_loop_sweep(
            latent_space, np.asarray(heavier_actions), [mass], servo=servo
        )
    blends = None
    if len(training_states) == 2:
        lighter, heavier = (np.asarray(s, dtype=float)[:, :d] for s in training_states)
        paths = {
            "plan": plan_states[:, :d],
            "policy": latent_space.encode(policy_result.joint_angles[0]),
            "open_loop": latent_space.encode(open_result.joint_angles[0]),
        }
        if heavier_result is not None:
            paths["open_loop_heavier"] = latent_space.encode(heavier_result.joint_angles[0])
        blends = {
            k: mean_history_blend(np.asarray(p, dtype=float)[:, :d], lighter, heavier)
            for k, p in paths.items()
        }
    record = {
        "mass_kg": mass,
        "cop_rmse_policy": cop_rmse(policy_result.cop[0], plan_states[:, d]),
        "cop_rmse_open_loop": cop_rmse(open_result.cop[0], plan_states[:, d]),
        "history_blend": blends,
    }
    if heavier_result is not None:
        record["cop_rmse_open_loop_heavier"] = cop_rmse(heavier_result.cop[0], plan_states[:, d])
    return record, ComparisonRuns(policy_result, open_result, policy_actions, heavier_result)


class ComparisonRuns(NamedTuple):
    """The rollouts of one ``policy_vs_plan`` comparison (each a one-mass sweep result)."""

    policy: object
    open_loop: object
    policy_actions: np.ndarray
    """``(T, d_a)`` the latent actions the closed loop took."""
    open_loop_heavier: object | None
    """The heaviest training plan open loop, or None where it was not given."""


def cop_rmse(a: np.ndarray, b: np.ndarray) -> float:
    """RMSE between two COP traces ``(T,)`` over their common length."""
    n = min(len(a), len(b))
    return float(np.sqrt(np.mean((np.asarray(a[:n]) - np.asarray(b[:n])) ** 2)))
