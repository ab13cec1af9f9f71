"""NUTS over the GP policy's hyperparameters: ``sample_gp_policy`` runs several chains and
returns a ``GPPolicyPosterior`` whose predictions integrate over the posterior draws."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist

from npimitate.inference.policy_gp import (
    GPPolicyFit,
    PolicyProblem,
    Standardizer,
    check_policy_data,
    condition_jitted,
    residual_actions,
)
from npimitate.models.gp import (
    condition_traced,
    fill_kernel,
)
from npimitate.models.gp_policy import action_prefix, gp_policy, policy_prior_mean
from npimitate.models.kernels import Kernel


@dataclasses.dataclass(frozen=True)
class GPPolicyPosterior:
    """A GP policy with hyperparameters drawn by NUTS; predictions integrate over the draws.

    Attributes:
        state_scaler, action_scaler: the standardisation applied before sampling.
        states, actions: the standardised training data ``(n, d_s)``, ``(n, d_a)`` (the actions
            as residuals of the prior mean, ``a - m(s)``).
        samples: site -> draws ``(draws, ...)`` (chains flattened).
        kernel_prior, noise_prior, jitter: as passed to the model.
        idata: ArviZ ``InferenceData`` (posterior, sample_stats, observed_data, log_likelihood).
        prior_mean: the prior mean function (``POLICY_PRIOR_MEANS``).
    """

    state_scaler: Standardizer
    action_scaler: Standardizer
    states: np.ndarray
    actions: np.ndarray
    samples: dict
    kernel_prior: Kernel
    noise_prior: object
    jitter: float
    idata: object
    prior_mean: str = "zero"

    @property
    def num_draws(self) -> int:
        """Number of posterior draws (all chains)."""
        return int(next(iter(self.samples.values())).shape[0])

    def policy_from_draw(self, draw: int, states=None, actions=None) -> GPPolicyFit:
        """The GP policy with the hyperparameters of posterior draw ``draw`` (chains flattened).

        The returned ``GPPolicyFit`` is conditioned on training data like a MAP fit, so it runs
        wherever one does (``RuntimePolicy``, ``PolicyController``): rolling out policies drawn
        this way estimates the posterior probability that a lift succeeds. By default it is
        conditioned on the steps NUTS saw; ``states (n, d_s)`` and ``actions (n, d_a)`` (raw, as
        given to ``sample_gp_policy``) condition it on others instead, e.g. every training step
        of the MAP fit where NUTS saw a thinned subset. Its ``restarts`` is empty (nothing was
        optimised).
        """
        if not 0 <= draw < self.num_draws:
            raise IndexError(f"draw must be in [0, {self.num_draws}); got {draw}")
        if (states is None) != (actions is None):
            raise ValueError("policy_from_draw: give both states and actions, or neither")
        if states is None:
            X, Y = self.states, self.actions
        else:
            S, A = check_policy_data(states, actions)
            if S.shape[1] != self.states.shape[1] or A.shape[1] != self.actions.shape[1]:
                raise ValueError(
                    f"policy_from_draw: expected states (n, {self.states.shape[1]}) and actions "
                    f"(n, {self.actions.shape[1]}), got {S.shape} and {A.shape}"
                )
            X = self.state_scaler.forward(S)
            Y = self.action_scaler.forward(residual_actions(S, A, self.prior_mean))
        hypers, posts = [], []
        X = jnp.asarray(X)
        for j in range(Y.shape[1]):
            params = {k: np.asarray(v) for k, v in _draw_params(self, j, draw).items()}
            noise = params.get("noise_variance", self.noise_prior)
            kernel = fill_kernel(self.kernel_prior, params)
            y = jnp.asarray(Y[:, j])
            posts.append(condition_jitted(kernel, float(noise), X, y, self.jitter))
            hypers.append(params)
        return GPPolicyFit(
            self.state_scaler, self.action_scaler, self.kernel_prior, self.noise_prior,
            tuple(hypers), tuple(posts), (), self.prior_mean,
        )  # fmt: skip

    def predict(self, states, *, max_draws: int = 200, include_noise: bool = False):
        """Posterior-predictive mean and variance at ``states: (m, d_s)``, each ``(m, d_a)``.

        Each of up to ``max_draws`` (evenly thinned) draws gives a Gaussian (eq. 6-7); the mixture
        has mean ``E[mu]`` and variance ``E[var] + Var[mu]`` (law of total variance).
        """
        states = np.asarray(states, dtype=float)
        Xs = jnp.asarray(self.state_scaler.forward(states))
        idx = np.linspace(0, self.num_draws - 1, min(max_draws, self.num_draws)).astype(int)
        means, variances = [], []
        for j in range(self.actions.shape[1]):
            mu, var = self._draw_predictor(j, include_noise)(_draw_params(self, j, idx), Xs)
            mu, var = np.asarray(mu), np.asarray(var)
            means.append(mu.mean(0))
            variances.append(var.mean(0) + mu.var(0))
        mean = np.stack(means, axis=1)
        var = np.stack(variances, axis=1)
        prior = policy_prior_mean(states, self.prior_mean, mean.shape[1])
        return self.action_scaler.inverse(mean) + prior, var * self.action_scaler.scale**2

    @functools.cached_property
    def _predictors(self) -> dict:
        return {}

    def _draw_predictor(self, j: int, include_noise: bool):
        """Jitted ``(draw params, Xs) -> (mu, var)`` per draw, compiled once per posterior."""
        key = (j, include_noise)
        if key not in self._predictors:
            X = jnp.asarray(self.states)
            y = jnp.asarray(self.actions[:, j])

            def one(params, Xs):
                kernel = fill_kernel(self.kernel_prior, params)
                noise = params.get("noise_variance", self.noise_prior)
                return condition_traced(kernel, noise, X, y, jitter=self.jitter).predict(
                    Xs, include_noise=include_noise
                )

            self._predictors[key] = jax.jit(jax.vmap(one, in_axes=(0, None)))
        return self._predictors[key]


def _draw_params(post: GPPolicyPosterior, j: int, idx) -> dict:
    prefix = action_prefix(j)
    return {
        k[len(prefix) :]: jnp.asarray(v[idx])
        for k, v in post.samples.items()
        if k.startswith(prefix) and not k.endswith(".y")
    }


def sample_gp_policy(
    states,
    actions,
    *,
    rng_key: jax.Array,
    kernel_prior: Kernel | None = None,
    noise_prior: dist.Distribution | float | None = None,
    num_chains: int = 4,
    num_warmup: int = 500,
    num_samples: int = 500,
    jitter: float = 1e-10,
    target_accept_prob: float = 0.9,
    prior_mean: str = "zero",
) -> GPPolicyPosterior:
    """NUTS over the GP policy's hyperparameters (all action dimensions jointly), ``num_chains``
    chains; returns a ``GPPolicyPosterior`` with its ``InferenceData``.

    The ``log_likelihood`` group holds, per action dimension, the exact leave-one-out predictive
    log density of every training step given each draw (``npimitate.inference.diagnostics``),
    so ``az.loo`` works although the GP likelihood does not factorise over steps.
    ``prior_mean`` as ``fit_gp_policy``'s: the model then sees the residuals ``a - m(s)``.
    """
    # ArviZ (of the diagnostics) and NUTS are imported only where a posterior is sampled
    from npimitate.inference.diagnostics import gp_loo_log_likelihood, idata_from_mcmc
    from npimitate.inference.mcmc import run_nuts

    S, A = check_policy_data(states, actions)
    problem = PolicyProblem.of(S, A, kernel_prior, noise_prior, prior_mean)
    kernel_prior, noise_prior = problem.kernel_prior, problem.noise_prior
    s_scaler, a_scaler, X, Y = problem.state_scaler, problem.action_scaler, problem.X, problem.Y
    mcmc = run_nuts(
        gp_policy,
        rng_key,
        jnp.asarray(X),
        jnp.asarray(Y),
        num_chains=num_chains,
        num_warmup=num_warmup,
        num_samples=num_samples,
        target_accept_prob=target_accept_prob,
        kernel_prior=kernel_prior,
        noise_prior=noise_prior,
        jitter=jitter,
    )
    samples = {k: np.asarray(v) for k, v in mcmc.get_samples().items()}
    post = GPPolicyPosterior(
        s_scaler, a_scaler, X, Y, samples, kernel_prior, noise_prior, jitter, None, prior_mean
    )
    grouped = {k: np.asarray(v) for k, v in mcmc.get_samples(group_by_chain=True).items()}
    log_lik = {}
    for j in range(Y.shape[1]):
        log_lik[action_prefix(j) + "y"] = gp_loo_log_likelihood(
            grouped,
            X,
            Y[:, j],
            kernel_prior=kernel_prior,
            noise_prior=noise_prior,
            prefix=action_prefix(j),
            jitter=jitter,
        )
    idata = idata_from_mcmc(
        mcmc,
        log_likelihood=log_lik,
        observed={action_prefix(j) + "y": Y[:, j] for j in range(Y.shape[1])},
    )
    return dataclasses.replace(post, idata=idata)
