"""The lift test: whether a run did the demonstrated lift, i.e. passed near the teacher's deepest
posture and ended near its final (offering) one in latent space. Standing still is not a lift;
the planner's ``accept`` test, the sweeps' verdicts and the holding maps all use it."""

from __future__ import annotations

import numpy as np

from npimitate.inference.planning_result import PlanningResult

LIFT_TOLERANCE = 0.5
"""Radius of the lift test (``lift_completed``) around the teacher's deepest and final postures,
in units of the teacher path's spread in latent space."""


def lift_completed(
    joint_angles: np.ndarray, latent_space, teacher: np.ndarray, *,
    tolerance: float = LIFT_TOLERANCE,
) -> bool:  # fmt: skip
    """Whether a run ``joint_angles (T, 25)`` did the lift: it passed near the teacher's deepest
    point and ended near its final (offering) posture, both within ``tolerance`` times the teacher
    path's spread in latent space. Standing still is not a lift, even if nothing fell."""
    return lift_gap(joint_angles, latent_space, teacher, tolerance=tolerance) < 1.0


def lift_gap(
    joint_angles: np.ndarray, latent_space, teacher: np.ndarray, *,
    tolerance: float = LIFT_TOLERANCE,
) -> float:  # fmt: skip
    """How far a run ``joint_angles (T, 25)`` is from doing the lift, in units of the lift test's
    radius: the larger of its closest approach to the teacher's deepest posture and its final
    distance from the offering posture. Below 1 the run did the lift (``lift_completed``); NaN
    where the run's postures hold NaN (a simulation that diverged), which is no lift either.
    Only the principal axes count (``LatentSpace.posture_dim``): an added lean of the legs is
    how the robot balances, not part of the demonstrated posture."""
    z = posture_axes(latent_space.encode(np.asarray(joint_angles)), latent_space)
    teacher = posture_axes(teacher, latent_space)
    radius = lift_radius(teacher, tolerance)
    poses = lift_key_poses(teacher)
    to_bottom = np.min(np.linalg.norm(z - poses["deepest"], axis=1))
    to_end = np.linalg.norm(z[-1] - poses["offering"])
    return float(np.maximum(to_bottom, to_end) / radius)  # NaN propagates, unlike max()


def posture_axes(path, latent_space) -> np.ndarray:
    """The principal-axis coordinates ``(T, posture_dim)`` of a latent ``path (T, d)``, without
    an added lean axis (``LatentSpace.posture_dim``): what the lift test reads."""
    return np.asarray(path, dtype=float)[:, : latent_space.posture_dim]


def lift_key_poses(teacher: np.ndarray) -> dict[str, np.ndarray]:
    """The two latent postures of the lift test: ``"deepest"``, the teacher's point farthest from
    its start, and ``"offering"``, its final point."""
    teacher = np.asarray(teacher, dtype=float)
    deepest = teacher[np.argmax(np.linalg.norm(teacher - teacher[0], axis=1))]
    return {"deepest": deepest, "offering": teacher[-1]}


def lift_radius(teacher: np.ndarray, tolerance: float = LIFT_TOLERANCE) -> float:
    """The lift test's radius in latent space: ``tolerance`` times the teacher path's spread."""
    return tolerance * float(np.linalg.norm(np.asarray(teacher, dtype=float).std(0)))


def lift_test(latent_space, teacher: np.ndarray):
    """The planner's ``accept`` test (``plan_for_mass``): an executed plan that stood must also
    have done the demonstrated lift (``lift_completed``), or planning goes on."""
    return lambda trial: lift_completed(trial.joint_angles, latent_space, teacher)


def completed_lifts(result, latent_space, teacher: np.ndarray) -> list[bool]:
    """Per row of a ``RolloutResult``: no failure, final pose reached, and a real lift
    (``lift_completed``)."""
    return [
        bool(reached) and lift_completed(angles, latent_space, teacher)
        for reached, angles in zip(result.reached_final_pose, result.joint_angles, strict=True)
    ]


def plan_completes_lift(result: PlanningResult, latent_space, teacher: np.ndarray) -> bool:
    """Whether a planning result is a stable plan that does the demonstrated lift: a stable plan
    that stands still or draws the object in is stable, and imitates nothing."""
    return bool(result.stable) and lift_completed(
        result.final_trial.joint_angles, latent_space, teacher
    )
