"""The mass sweeps of an evaluation, one function for ``lift`` and ``evaluate``: the nominal
(lightest) training plan and the heaviest one open loop, and the GP policy closed loop, at each
swept mass, with the verdicts and records report.json and evaluation.json carry."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from npimitate.experiment.controller import PolicyController
from npimitate.experiment.evaluation import (
    concat_rollouts,
    fallback_share,
    history_separation,
    mean_history_blend,
    open_loop_sweep,
    policy_sweep,
)
from npimitate.experiment.histories import History
from npimitate.experiment.lift_criterion import completed_lifts
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.robot import COMPLIANT, ServoProfile


def max_stable_mass(masses_kg: Sequence[float], stable: Sequence[bool]) -> float | None:
    """Largest mass up to which every swept mass, from the lightest, was stable (None if none)."""
    order = np.argsort(masses_kg)
    best = None
    for i in order:
        if not stable[i]:
            break
        best = float(masses_kg[i])
    return best


def stable_range(
    masses_kg: Sequence[float], stable: Sequence[bool], trained_on_kg: Sequence[float]
) -> list[float] | None:
    """The contiguous run of stable swept masses that holds the most trained masses.

    A run is a maximal block of neighbouring swept masses that were all stable. Returns
    ``[lo, hi]`` of the run containing the most training masses (ties: the lighter run), or None
    when no training mass lies in any stable run.
    """
    order = np.argsort(masses_kg)
    m = np.asarray(masses_kg, dtype=float)[order]
    s = np.asarray(stable, dtype=bool)[order]
    runs, start = [], None
    for i, ok in enumerate(s):
        if ok and start is None:
            start = i
        if (not ok or i == len(s) - 1) and start is not None:
            end = i if ok else i - 1
            runs.append((m[start], m[end]))
            start = None
    best, best_count = None, 0
    tol = 1e-9
    for lo, hi in runs:
        count = sum(lo - tol <= t <= hi + tol for t in trained_on_kg)
        if count > best_count:
            best, best_count = [float(lo), float(hi)], count
    return best


def open_loop_record(plan_mass_kg: float, masses: list[float], lifted: list[bool], result) -> dict:
    """The record of one plan's open-loop sweep (``open_loop``, ``open_loop_heavier``): ``stable``
    is the completed lift, ``upright`` that it did not fall, from a ``RolloutResult``."""
    return {
        "plan_mass_kg": float(plan_mass_kg),
        "masses_kg": masses,
        "stable": lifted,
        "upright": [not bool(f) for f in result.failed],
        "max_stable_mass_kg": max_stable_mass(masses, lifted),
        "mean_abs_cop": [float(np.mean(np.abs(c))) for c in result.cop],
    }


@dataclasses.dataclass(frozen=True)
class MassSweeps:
    """The sweeps' rollouts and verdicts (``run_sweeps``); lists run over ``masses_kg``.

    Attributes:
        nominal_mass_kg, heavier_mass_kg: the masses of the plans swept open loop (the second
            None with one training mass, or none heavier than the nominal one).
        open_loop, heavier, policy: ``RolloutResult`` of each sweep (``heavier`` None as above).
        open_loop_lifted, heavier_lifted, policy_lifted: ``completed_lifts`` of each.
        gated: ``(M, T)`` the steps at which the entropy gate fell back to the nominal plan.
        history_blend: per mass, where the closed-loop posture lay between the lightest and the
            heaviest training histories (None with one training mass).
        history_separation: how far apart those two histories lie (None with one).
    """

    masses_kg: list[float]
    trained_on_kg: list[float]
    nominal_mass_kg: float
    open_loop: object
    open_loop_lifted: list[bool]
    heavier_mass_kg: float | None
    heavier: object | None
    heavier_lifted: list[bool] | None
    policy: object
    policy_lifted: list[bool]
    gated: np.ndarray
    history_blend: list[float | None]
    history_separation: float | None

    def open_loop_record(self) -> dict:
        return open_loop_record(
            self.nominal_mass_kg, self.masses_kg, self.open_loop_lifted, self.open_loop
        )

    def heavier_record(self) -> dict | None:
        if self.heavier is None:
            return None
        return open_loop_record(
            self.heavier_mass_kg, self.masses_kg, self.heavier_lifted, self.heavier
        )

    def policy_record(self) -> dict:
        """The closed-loop sweep's verdicts (report.json's and evaluation.json's ``policy`` holds
        these beside the policy's description)."""
        return {
            "masses_kg": self.masses_kg,
            "stable": self.policy_lifted,
            "upright": [not bool(f) for f in self.policy.failed],
            "fallback_share": [
                fallback_share(g, f)
                for g, f in zip(self.gated, self.policy.fail_step, strict=True)
            ],
            "stable_range_kg": stable_range(
                self.masses_kg, self.policy_lifted, self.trained_on_kg
            ),
            "mean_abs_cop": [float(np.mean(np.abs(c))) for c in self.policy.cop],
            # where the closed-loop posture lies between the lightest (0) and heaviest (1)
            # training histories, averaged over the motion (evaluation.history_blend)
            "history_blend": self.history_blend,
            "history_separation": self.history_separation,
        }


def run_sweeps(
    latent_space, teacher: np.ndarray, controller: PolicyController, histories: list[History],
    masses_kg: Sequence[float], *, servo: ServoProfile = COMPLIANT,
    progress: ProgressCallback = silent,
) -> MassSweeps:  # fmt: skip
    """Sweep ``masses_kg``: the first history's plan (the nominal one, which the controller falls
    back to) open loop, the heaviest history's plan open loop where it is heavier, and the
    ``controller`` closed loop, on the robot with ``servo``; every verdict is ``completed_lifts``
    against the ``teacher (T, d_a)`` latent path. ``progress`` hears each sweep and each mass."""
    masses = [float(m) for m in masses_kg]
    nominal = histories[0]
    steps = nominal.actions.shape[0]
    label = f"open-loop sweep of the {nominal.mass_kg:g} kg plan"
    progress(label, 0, 1)
    open_loop = open_loop_sweep(latent_space, nominal.actions, masses, servo=servo)
    progress(label, 1, 1)

    ordered = sorted(histories, key=lambda h: h.mass_kg)
    d = latent_space.latent_dim
    results, gated, blends = [], [], []
    for i, m in enumerate(masses):
        progress("closed-loop policy sweep", i, len(masses))
        result, _, _, gated_steps = policy_sweep(controller, [m], steps, servo=servo)
        results.append(result)
        gated.append(gated_steps[0])
        postures = np.full((steps, d), np.nan)  # NaN after a fall, as policy_sweep's states
        postures[: len(controller.postures)] = controller.postures
        blends.append(
            None if len(ordered) < 2 else mean_history_blend(
                postures, ordered[0].latent_postures, ordered[-1].latent_postures
            )
        )  # fmt: skip
    progress("closed-loop policy sweep", len(masses), len(masses))
    policy = concat_rollouts(results)

    heaviest = ordered[-1]
    heavier = heavier_lifted = None
    if heaviest.mass_kg > nominal.mass_kg:
        label = f"open-loop sweep of the {heaviest.mass_kg:g} kg plan"
        progress(label, 0, 1)
        heavier = open_loop_sweep(latent_space, heaviest.actions, masses, servo=servo)
        progress(label, 1, 1)
        heavier_lifted = completed_lifts(heavier, latent_space, teacher)
    return MassSweeps(
        masses_kg=masses,
        trained_on_kg=[float(h.mass_kg) for h in histories],
        nominal_mass_kg=float(nominal.mass_kg),
        open_loop=open_loop,
        open_loop_lifted=completed_lifts(open_loop, latent_space, teacher),
        heavier_mass_kg=float(heaviest.mass_kg) if heavier is not None else None,
        heavier=heavier,
        heavier_lifted=heavier_lifted,
        policy=policy,
        policy_lifted=completed_lifts(policy, latent_space, teacher),
        gated=np.stack(gated),
        history_blend=blends,
        history_separation=history_separation(ordered, d),
    )
