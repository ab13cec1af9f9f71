"""Fitting the GP policy (section III): type-II MAP with restarts, NUTS, and predictions.

``fit_gp_policy(states, actions, rng_key=...)`` standardises the data, then for each action
dimension maximises ``log p(y | X, theta) + log p(theta)`` over the kernel and noise
hyperparameters (type-II MAP; with flat priors, the paper's maximum marginal likelihood) from
several starts, with L-BFGS on a jitted objective whose gradient is the closed form of
``npimitate.models.gp.gaussian_logpdf_cov``. It reports whether the restarts agree (the paper
found that they did) and returns a ``GPPolicyFit`` that predicts in the original units. With
``prior_mean="posture"`` the GP is fitted to the residuals ``a - m(s)`` of its prior mean
function (``npimitate.models.gp_policy.POLICY_PRIOR_MEANS``), and predictions add ``m`` back.

``sample_gp_policy(...)`` runs NUTS over the same hyperparameters (several chains) and returns a
``GPPolicyPosterior`` whose predictions integrate over the posterior draws.

The pieces live in their own modules and are importable from here as well: the data and the
fitted policy in ``npimitate.inference.policy_gp``, the hyperparameter search in
``npimitate.inference.policy_search``, NUTS in ``npimitate.inference.policy_nuts``.
"""

from __future__ import annotations

import dataclasses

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
    holdout_mse,
    holdout_split,
    residual_actions,
)
from npimitate.inference.policy_nuts import GPPolicyPosterior, sample_gp_policy
from npimitate.inference.policy_search import RestartReport, optimise_hyperparameters
from npimitate.models.baselines import design_matrix
from npimitate.models.gp import fill_kernel
from npimitate.models.kernels import Kernel
from npimitate.models.sparse_gp import condition_sparse

__all__ = [
    "GPPolicyFit", "GPPolicyPosterior", "LinearPolicy", "RestartReport", "Standardizer",
    "check_policy_data", "fit_gp_policy", "fit_linear_policy", "fit_sparse_gp_policy",
    "holdout_mse", "holdout_split", "inducing_subset", "residual_actions", "sample_gp_policy",
]  # fmt: skip


def fit_gp_policy(
    states,
    actions,
    *,
    rng_key: jax.Array,
    kernel_prior: Kernel | None = None,
    noise_prior: dist.Distribution | float | None = None,
    restarts: int = 2,
    max_iter: int = 200,
    jitter: float = 1e-10,
    loss_tol: float = 1e-2,
    param_tol: float = 0.1,
    hop_rounds: int = 2,
    hop_lengthscale: float = 0.3,
    prior_mean: str = "zero",
) -> GPPolicyFit:
    """Type-II MAP fit of the GP policy ``states: (n, d_s) -> actions: (n, d_a)`` (eq. 4-8).

    Args:
        states, actions: the histories' states and the actions taken in them.
        rng_key: PRNG key for the restarts' starting points.
        kernel_prior: kernel template with distribution leaves (default ARD squared exponential,
            ``default_kernel_prior``); a different kernel or prior is this one argument.
        noise_prior: prior of each dimension's noise variance, or a fixed float.
        restarts: starts per action dimension (restart 0 at the prior medians, the rest at
            prior draws); the length-scale hops below do more for the same cost than more
            random starts.
        max_iter: L-BFGS iterations per start.
        loss_tol, param_tol: a restart *agrees* with the best when its final loss is within
            ``loss_tol`` nats and every unconstrained (log) hyperparameter within ``param_tol``.
        hop_rounds: rounds of length-scale hops after the restarts. A hop restarts L-BFGS
            from an optimum with one length scale set to ``hop_lengthscale``; every length
            scale longer than twice that is hopped in turn, from every distinct restart
            optimum in the first round and from the best so far in later ones. The lowest
            result is kept if it improves the loss by more than ``loss_tol``; a round that
            improves nothing ends the search. 0 turns hops off.
        hop_lengthscale: the short length scale a hop tries, in standardised input units.
        prior_mean: the GP's prior mean function, ``"zero"`` (the paper's) or ``"posture"``
            (``npimitate.models.gp_policy.POLICY_PRIOR_MEANS``).

    Returns:
        ``GPPolicyFit``; ``fit.restarts_agree`` says whether all restarts reached one optimum
        and no hop found a better one.
    """
    S, A = check_policy_data(states, actions)
    if restarts < 1:
        raise ValueError(f"restarts must be >= 1; got {restarts}")
    if hop_rounds < 0 or not hop_lengthscale > 0.0:
        raise ValueError(
            f"hop_rounds must be >= 0 and hop_lengthscale > 0; got {hop_rounds} and "
            f"{hop_lengthscale}"
        )
    problem = PolicyProblem.of(S, A, kernel_prior, noise_prior, prior_mean)
    kernel_prior, noise_prior = problem.kernel_prior, problem.noise_prior
    s_scaler, a_scaler, X, Y = problem.state_scaler, problem.action_scaler, problem.X, problem.Y
    hypers, posts, reports = [], [], []
    for j in range(A.shape[1]):
        params, report = optimise_hyperparameters(
            X,
            Y[:, j],
            kernel_prior,
            noise_prior,
            jitter,
            jax.random.fold_in(rng_key, j),
            restarts,
            max_iter,
            loss_tol,
            param_tol,
            hop_rounds=hop_rounds,
            hop_lengthscale=hop_lengthscale,
        )
        params = {k: np.asarray(v) for k, v in params.items()}
        noise = params.get("noise_variance", noise_prior)
        kernel = fill_kernel(kernel_prior, params)
        posts.append(
            condition_jitted(kernel, float(noise), jnp.asarray(X), jnp.asarray(Y[:, j]), jitter)
        )
        hypers.append(params)
        reports.append(report)
    return GPPolicyFit(
        s_scaler, a_scaler, kernel_prior, noise_prior, tuple(hypers), tuple(posts), tuple(reports),
        prior_mean,
    )  # fmt: skip


def inducing_subset(X, num_inducing: int, *, rng_key: jax.Array) -> np.ndarray:
    """``num_inducing`` distinct rows of ``X: (n, d)`` chosen at random, ``(m, d)``."""
    X = np.asarray(X)
    if num_inducing >= len(X):
        return X.copy()
    idx = np.asarray(jax.random.choice(rng_key, len(X), (num_inducing,), replace=False))
    return X[np.sort(idx)]


def fit_sparse_gp_policy(
    states,
    actions,
    *,
    rng_key: jax.Array,
    num_inducing: int = 64,
    inducing: np.ndarray | None = None,
    method: str = "vfe",
    kernel_prior: Kernel | None = None,
    noise_prior: dist.Distribution | float | None = None,
    restarts: int = 1,
    max_iter: int = 60,
    jitter: float = 1e-8,
    prior_mean: str = "zero",
) -> GPPolicyFit:
    """Type-II MAP fit of the sparse (VFE or FITC) GP policy, O(n m^2) per evaluation.

    Args:
        inducing: inducing states ``(m, d_s)`` in original units; default a random subset of
            ``num_inducing`` training states. They are held fixed (only hyperparameters are fit).
        method: ``"vfe"`` or ``"fitc"``.
        Other arguments as ``fit_gp_policy``.

    Returns a ``GPPolicyFit`` whose ``posteriors`` are ``SparsePosterior`` objects.
    """
    S, A = check_policy_data(states, actions)
    problem = PolicyProblem.of(S, A, kernel_prior, noise_prior, prior_mean)
    kernel_prior, noise_prior = problem.kernel_prior, problem.noise_prior
    s_scaler, a_scaler, X, Y = problem.state_scaler, problem.action_scaler, problem.X, problem.Y
    k_z, k_fit = jax.random.split(rng_key)
    Z = inducing_subset(S, num_inducing, rng_key=k_z) if inducing is None else inducing
    Z = jnp.asarray(s_scaler.forward(np.asarray(Z, dtype=float)))
    hypers, posts, reports = [], [], []
    for j in range(A.shape[1]):
        params, report = optimise_hyperparameters(
            X,
            Y[:, j],
            kernel_prior,
            noise_prior,
            jitter,
            jax.random.fold_in(k_fit, j),
            restarts,
            max_iter,
            1e-2,
            0.1,
            Z,
            method,
        )
        params = {k: np.asarray(v) for k, v in params.items()}
        noise = params.get("noise_variance", noise_prior)
        kernel = fill_kernel(kernel_prior, params)
        posts.append(
            condition_sparse(kernel, float(noise), X, Y[:, j], Z, method=method, jitter=jitter)
        )
        hypers.append(params)
        reports.append(report)
    return GPPolicyFit(
        s_scaler, a_scaler, kernel_prior, noise_prior, tuple(hypers), tuple(posts), tuple(reports),
        prior_mean,
    )  # fmt: skip


# --------------------------------------------------------------------------- linear baseline
@dataclasses.dataclass(frozen=True)
class LinearPolicy:
    """Closed-form posterior of the Bayesian linear policy (conjugate in ``W`` given sigma^2).

    Attributes:
        weights: posterior mean of ``W``, ``(d_s + 1, d_a)``.
        covariance: posterior covariance of each column of ``W`` divided by its noise,
            ``(d_s + 1, d_s + 1)`` (shared by all action dimensions).
        noise_variance: per-dimension noise variance ``(d_a,)``.
    """

    weights: np.ndarray
    covariance: np.ndarray
    noise_variance: np.ndarray

    def predict(self, states, *, include_noise: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Predictive mean and variance at ``states: (m, d_s)``, each ``(m, d_a)``."""
        Phi = design_matrix(states)
        if Phi.shape[1] != self.weights.shape[0]:
            raise ValueError(
                f"states must have shape (m, {self.weights.shape[0] - 1}); got {np.shape(states)}"
            )
        mean = Phi @ self.weights
        lev = np.einsum("ij,jk,ik->i", Phi, self.covariance, Phi)
        var = lev[:, None] * self.noise_variance[None, :]
        return mean, var + self.noise_variance if include_noise else var


def fit_linear_policy(states, actions, *, weight_scale: float = 10.0) -> LinearPolicy:
    """The paper's linear least-squares baseline: posterior of ``linear_policy``.

    The noise variance sigma^2 is set to the residual variance (empirical Bayes).

    ``states: (n, d_s)``, ``actions: (n, d_a)``; the prior precision on ``W`` is
    ``sigma^2 / weight_scale^2`` relative to the data term (ridge regression).
    """
    S, A = check_policy_data(states, actions)
    Phi = design_matrix(S)
    n, p = Phi.shape
    W_ls, *_ = np.linalg.lstsq(Phi, A, rcond=None)
    resid = A - Phi @ W_ls
    noise = np.maximum(np.sum(resid**2, axis=0) / max(n - p, 1), 1e-12)
    # One shared ridge strength from the mean noise keeps a single (p, p) covariance.
    ridge = float(np.mean(noise)) / weight_scale**2
    G = Phi.T @ Phi + ridge * np.eye(p)
    L = np.linalg.cholesky(G)
    W = np.linalg.solve(L.T, np.linalg.solve(L, Phi.T @ A))
    L_inv = np.linalg.solve(L, np.eye(p))
    return LinearPolicy(W, L_inv.T @ L_inv, noise)

