"""Stage 6: NUTS over the policy's hyperparameters, with its ArviZ checks."""

from __future__ import annotations

import dataclasses

import numpy as np

from npimitate.experiment.histories import History, stack_histories, state_names
from npimitate.experiment.stage_results import NutsStage, PolicyFit
from npimitate.inference.diagnostics import posterior_checks
from npimitate.inference.policy_nuts import sample_gp_policy
from npimitate.models.kernels import kernel_prior
from npimitate.progress import ProgressCallback, silent


@dataclasses.dataclass(frozen=True)
class NutsSettings:
    """NUTS's ``chains``, ``warmup`` and ``samples`` (0: skipped) on an evenly thinned subset of
    at most ``points`` training steps (every ``holdout_every``-th held out, as the MAP fit's), for
    the policy's ``kernel`` over its ``inputs``."""

    chains: int
    warmup: int
    samples: int
    points: int
    holdout_every: int
    kernel: str
    inputs: str


def nuts_stage(
    histories: list[History], key, fit: PolicyFit, settings: NutsSettings, *,
    progress: ProgressCallback = silent, log=print,
) -> NutsStage | None:  # fmt: skip
    """NUTS over the policy's hyperparameters with the MAP fit's noise prior and prior mean; None
    where ``settings.samples`` is 0."""
    if settings.samples <= 0:
        return None
    progress("GP policy (NUTS over hyperparameters)", 0, 1)
    train_s, train_a, _, _ = stack_histories(histories, settings.holdout_every)
    keep = np.unique(np.linspace(0, len(train_s) - 1, settings.points).astype(int))
    train_s, train_a = train_s[keep], train_a[keep]
    posterior = sample_gp_policy(
        train_s, train_a, rng_key=key,
        kernel_prior=kernel_prior(settings.kernel, train_s.shape[1]),
        noise_prior=fit.policy.noise_prior,  # the MAP fit's: a fixed variance or the prior
        prior_mean=fit.policy.prior_mean, num_chains=settings.chains,
        num_warmup=settings.warmup, num_samples=settings.samples,
    )  # fmt: skip
    posterior.idata.posterior.attrs["policy_state"] = ", ".join(
        state_names(settings.inputs, histories[0].actions.shape[1])
    )  # the order of the length scales' last dimension
    checks = posterior_checks(posterior.idata)
    verdict = "passes" if checks["passes"] else "fails: " + "; ".join(checks["failures"])
    log(f"policy NUTS posterior {verdict}")
    progress("GP policy (NUTS over hyperparameters)", 1, 1)
    return NutsStage(posterior, checks)
