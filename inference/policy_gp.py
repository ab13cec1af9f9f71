"""The GP policy's training data (checks, standardisation, the hold-out split) and the fitted
policy, ``GPPolicyFit``: what ``npimitate.inference.policy_fit`` returns and what a NUTS draw
(``npimitate.inference.policy_nuts``) is made into."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from npimitate.inference.policy_search import RestartReport
from npimitate.models.gp import (
    GPPosterior,
    check_training_data,
    condition,
    condition_traced,
    default_kernel_prior,
    default_noise_prior,
)
from npimitate.models.gp_policy import policy_prior_mean
from npimitate.models.kernels import Kernel


# --------------------------------------------------------------------------- data and scaling
@dataclasses.dataclass(frozen=True)
class Standardizer:
    """Per-column affine scaling ``(x - mean) / scale``; ``mean, scale: (d,)``."""

    mean: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray) -> Standardizer:
        scale = x.std(axis=0)
        # A constant column carries no information; scale 1 keeps it finite.
        return cls(x.mean(axis=0), np.where(scale > 1e-12, scale, 1.0))

    def forward(self, x):
        return (x - self.mean) / self.scale

    def inverse(self, x):
        return x * self.scale + self.mean


def check_policy_data(states, actions) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``states: (n, d_s)`` and ``actions: (n, d_a)``; NaN/inf rows and shapes named."""
    return check_training_data(states, actions, x_name="states", y_name="actions", y_ndim=2)


def holdout_split(n: int, *, every: int = 5, offset: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(train, test)`` holding out every ``every``-th time step (from ``offset``)."""
    if every < 2:
        raise ValueError(f"every must be >= 2 to leave training steps; got {every}")
    test = np.arange(offset % every, n, every)
    return np.setdiff1d(np.arange(n), test), test


def holdout_mse(predict, states_test, actions_test) -> float:
    """Mean squared error of ``predict(states_test)[0]`` against ``actions_test: (m, d_a)``."""
    mean = np.asarray(predict(np.asarray(states_test, dtype=float))[0])
    return float(np.mean((mean - np.asarray(actions_test, dtype=float)) ** 2))


def residual_actions(states: np.ndarray, actions: np.ndarray, prior_mean: str) -> np.ndarray:
    """``actions - m(states)``: the targets a GP with prior mean function ``prior_mean`` is
    conditioned on (``policy_prior_mean``), ``(n, d_a)``."""
    return actions - policy_prior_mean(states, prior_mean, actions.shape[1])


@dataclasses.dataclass(frozen=True)
class PolicyProblem:
    """What every GP policy fit (MAP, sparse MAP, NUTS) fits: the priors (defaults filled in) and
    the standardised states ``X (n, d_s)`` and targets ``Y (n, d_a)`` (the actions less the
    prior mean function), with the two scalers that undo the standardisation."""

    kernel_prior: Kernel
    noise_prior: object
    state_scaler: Standardizer
    action_scaler: Standardizer
    X: np.ndarray
    Y: np.ndarray

    @classmethod
    def of(cls, states, actions, kernel_prior, noise_prior, prior_mean: str) -> PolicyProblem:
        """Checked data (``check_policy_data``), default priors where None, standardised."""
        S, A = check_policy_data(states, actions)
        kernel_prior = default_kernel_prior(S.shape[1]) if kernel_prior is None else kernel_prior
        noise_prior = default_noise_prior() if noise_prior is None else noise_prior
        R = residual_actions(S, A, prior_mean)
        s_scaler, a_scaler = Standardizer.fit(S), Standardizer.fit(R)
        return cls(kernel_prior, noise_prior, s_scaler, a_scaler, s_scaler.forward(S),
                   a_scaler.forward(R))  # fmt: skip


_condition_jit = jax.jit(condition_traced)


def condition_jitted(kernel, noise, X, y, jitter):
    """Jitted conditioning; the eager path with jitter escalation only if the factor fails."""
    post = _condition_jit(kernel, noise, X, y, jitter=jitter)
    if bool(jnp.all(jnp.isfinite(post.chol))):
        return post
    return condition(kernel, noise + jitter, X, y, check=False)


# --------------------------------------------------------------------------- the fitted policy
@dataclasses.dataclass(frozen=True)
class GPPolicyFit:
    """A GP policy with point-estimate hyperparameters (type-II MAP).

    Attributes:
        state_scaler, action_scaler: the standardisation applied before fitting.
        kernel_prior, noise_prior: the priors used (kernel template and noise prior).
        hyperparameters: one dict per action dimension, site -> constrained value.
        posteriors: one ``GPPosterior`` per action dimension, in standardised units.
        restarts: one ``RestartReport`` per action dimension.
        prior_mean: the prior mean function (``POLICY_PRIOR_MEANS``); ``action_scaler`` and
            ``posteriors`` are those of the residuals ``a - m(s)``.
    """

    state_scaler: Standardizer
    action_scaler: Standardizer
    kernel_prior: Kernel
    noise_prior: object
    hyperparameters: tuple[dict, ...]
    posteriors: tuple[GPPosterior, ...]
    restarts: tuple[RestartReport, ...]
    prior_mean: str = "zero"

    @property
    def restarts_agree(self) -> bool:
        """Whether every restart of every action dimension reached the same optimum."""
        return all(r.all_agree for r in self.restarts)

    @property
    def kernels(self) -> tuple[Kernel, ...]:
        return tuple(p.kernel for p in self.posteriors)

    def evidence(self) -> dict[str, np.ndarray]:
        """How well each action dimension's GP explains its own training data, at the fitted
        hyperparameters, in standardised action units (so the figures of two fits on the same
        histories and prior mean compare, whatever their kernels; with a prior mean function the
        data are the residuals ``a - m(s)``):

        - ``log_marginal_likelihood``: ``log p(y_j | X, theta_j)`` (R&W eq. 2.30), ``(d_a,)``;
        - ``loo_log_density``: ``sum_i log p(y_ij | y_-i,j, theta_j)``, the exact leave-one-out
          predictive log density (R&W eq. 5.10-5.12), ``(d_a,)``.
        """
        lml, loo = [], []
        for post in self.posteriors:
            # The conditioning targets, recovered from the stored factor: y = mean + L L^T alpha.
            y = post.mean + post.chol @ (post.chol.T @ post.alpha)
            lml.append(float(post.log_marginal_likelihood(y)))
            loo.append(float(jnp.sum(post.loo_log_density(y))))
        return {"log_marginal_likelihood": np.asarray(lml), "loo_log_density": np.asarray(loo)}

    def predict(self, states, *, include_noise: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Predictive mean and variance of the actions at ``states: (m, d_s)``, each ``(m, d_a)``,
        in the original units (eq. 6-7)."""
        s = np.asarray(states, dtype=float)
        if s.ndim != 2 or s.shape[1] != self.state_scaler.mean.shape[0]:
            raise ValueError(
                f"states must have shape (m, {self.state_scaler.mean.shape[0]}); got {s.shape}"
            )
        Xs = jnp.asarray(self.state_scaler.forward(s))
        means, variances = [], []
        for post in self.posteriors:
            mu, var = post.predict(Xs, include_noise=include_noise)
            means.append(mu)
            variances.append(var)
        mean = np.stack([np.asarray(m) for m in means], axis=1)
        var = np.stack([np.asarray(v) for v in variances], axis=1)
        prior = policy_prior_mean(s, self.prior_mean, mean.shape[1])
        return self.action_scaler.inverse(mean) + prior, var * self.action_scaler.scale**2

