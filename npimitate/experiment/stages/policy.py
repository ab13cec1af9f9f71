"""Stage 5: the GP policy, fitted as configured, and the linear baseline."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from npimitate.experiment.histories import History
from npimitate.experiment.policy_choice import (
    fit_policy_as_configured,
    noise_variances,
    policy_description,
)
from npimitate.experiment.stage_results import PolicyFit
from npimitate.inference.policy_gp import holdout_mse
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.robot import ServoProfile


@dataclasses.dataclass(frozen=True)
class PolicySettings:
    """How the policy is made (the run configuration's fields of these names): ``kernel``,
    type-II MAP ``restarts``, ``noise`` and ``mean`` (a choice or a value), every
    ``holdout_every``-th step held out, the gate's ``entropy_margin`` and the policy's
    ``inputs``."""

    kernel: str
    restarts: int
    noise: float | str
    mean: str
    holdout_every: int
    entropy_margin: float
    inputs: str


def policy_stage(
    histories: list[History], latent, teacher: np.ndarray, key: jax.Array,
    settings: PolicySettings, *, servo: ServoProfile, held_out: History | None = None,
    progress: ProgressCallback = silent, log=print,
) -> PolicyFit:  # fmt: skip
    """The GP policy of ``settings`` and the linear baseline; ``key`` draws the fit's restarts
    (``RunKeys.policy``). ``held_out``: a whole history the policy is not trained on (the
    comparison mass's plan), whose MSE joins the interleaved hold-out's as
    ``holdout_mse["gp_whole"]``, ``["linear_whole"]``."""
    progress("GP policy (type-II MAP)", 0, 1)
    (policy, linear, holdout), tried = fit_policy_as_configured(
        latent, teacher, histories, noise=settings.noise, policy_mean=settings.mean,
        margin=settings.entropy_margin, kernel=settings.kernel, key=key,
        restarts=settings.restarts, holdout_every=settings.holdout_every, servo=servo,
    )  # fmt: skip
    variances = noise_variances(policy)
    noise = f"{variances[0]:g}" if len(set(variances)) == 1 else " / ".join(
        f"{v:g}" for v in variances
    )
    if tried is not None:
        log(
            "policy: "
            + ", ".join(
                f"{t['prior_mean']} mean, noise {t['noise_variance']} "
                f"{'lifts' if all(t['lifts']) else 'fails'}"
                for t in tried
            )
            + f" at the training masses -> {policy.prior_mean} mean, noise {noise}"
        )
    else:
        how = "fitted (type-II MAP)" if settings.noise == "map" else "held"
        log(f"policy: {policy.prior_mean} mean, noise {how}: {noise}")
    progress("GP policy (type-II MAP)", 1, 1)
    log(
        f"policy: hold-out MSE GP {holdout['gp']:.4f} vs linear {holdout['linear']:.4f} "
        f"({holdout['n_test']} held-out steps); MAP restarts agree: {policy.restarts_agree}"
    )
    if held_out is not None:
        holdout = {
            **holdout,
            "gp_whole": holdout_mse(policy.predict, held_out.states, held_out.actions),
            "linear_whole": holdout_mse(linear.predict, held_out.states, held_out.actions),
            "whole_mass_kg": float(held_out.mass_kg),
        }
        log(
            f"policy: the {held_out.mass_kg:g} kg plan held out whole: MSE GP "
            f"{holdout['gp_whole']:.4f} vs linear {holdout['linear_whole']:.4f}"
        )
    description = policy_description(
        policy, trained_on_kg=[h.mass_kg for h in histories], kernel=settings.kernel,
        inputs=settings.inputs, mean=settings.mean, noise=settings.noise, noise_selection=tried,
    )  # fmt: skip
    return PolicyFit(policy, linear, holdout, tried, description)
