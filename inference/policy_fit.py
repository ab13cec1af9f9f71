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
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
import scipy.optimize
from jax.flatten_util import ravel_pytree
from numpyro.distributions.transforms import biject_to

from npimitate.models.baselines import design_matrix
from npimitate.models.gp import (
    GPPosterior,
    check_training_data,
    condition,
    condition_traced,
    default_kernel_prior,
    default_noise_prior,
    fill_kernel,
    log_marginal_likelihood,
    prior_leaves,
)
from npimitate.models.gp_policy import action_prefix, gp_policy, policy_prior_mean
from npimitate.models.kernels import Kernel
from npimitate.models.sparse_gp import condition_sparse, sparse_log_likelihood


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


# --------------------------------------------------------------------------- objective
def residual_actions(states: np.ndarray, actions: np.ndarray, prior_mean: str) -> np.ndarray:
    """``actions - m(states)``: the targets a GP with prior mean function ``prior_mean`` is
    conditioned on (``policy_prior_mean``), ``(n, d_a)``."""
    return actions - policy_prior_mean(states, prior_mean, actions.shape[1])


def _priors(kernel_prior, noise_prior) -> dict[str, dist.Distribution]:
    """Site -> prior of one action dimension's hyperparameters (the model's latent sites)."""
    priors = prior_leaves(kernel_prior)
    if isinstance(noise_prior, dist.Distribution):
        priors["noise_variance"] = noise_prior
    return priors


def _constrain(u: dict, kernel_prior, noise_prior) -> dict:
    priors = _priors(kernel_prior, noise_prior)
    return {name: biject_to(priors[name].support)(u[name]) for name in priors}


def _neg_log_posterior(u, X, y, kernel_prior, noise_prior, jitter, Z=None, method="exact"):
    """``-log p(theta) - log p(y | X, theta)``: the density of ``gp_regression`` (eq. 5, 8), or of
    ``sparse_gp_regression`` when ``Z`` is given, with ``theta`` constrained (MAP, no Jacobian)."""
    priors = _priors(kernel_prior, noise_prior)
    values = _constrain(u, kernel_prior, noise_prior)
    log_prior = sum(jnp.sum(priors[k].log_prob(v)) for k, v in values.items())
    kernel = fill_kernel(kernel_prior, values)
    noise = values.get("noise_variance", noise_prior)
    if method == "exact":
        log_lik = log_marginal_likelihood(kernel, noise, X, y, jitter=jitter)
    else:
        log_lik = sparse_log_likelihood(kernel, noise, X, y, Z, method=method)
    return -(log_prior + log_lik)


_value_and_grad = jax.jit(jax.value_and_grad(_neg_log_posterior), static_argnames=("method",))


def _unconstrained_normal(prior: dist.Distribution) -> tuple[np.ndarray, np.ndarray] | None:
    """``(loc, scale)`` if the prior is Gaussian in its unconstrained space, else None.

    True for ``Normal`` and ``LogNormal`` (and their ``.to_event``), the usual hyperparameter
    priors; their starts are then drawn with NumPy, sparing a compilation on every cold fit.
    """
    base = prior.base_dist if isinstance(prior, dist.Independent) else prior
    if type(base) is dist.Normal:
        normal = base
    elif type(base) is dist.LogNormal:
        normal = base.base_dist
    else:
        return None
    shape = tuple(base.batch_shape)
    return (
        np.broadcast_to(np.asarray(normal.loc, dtype=float), shape),
        np.broadcast_to(np.asarray(normal.scale, dtype=float), shape),
    )


@functools.partial(jax.jit, static_argnames=("restarts",))
def _draw_starts(prior: dist.Distribution, rng_key, restarts: int) -> jax.Array:
    median = jnp.median(prior.sample(rng_key, (101,)), axis=0)
    draws = prior.sample(jax.random.fold_in(rng_key, 1), (restarts - 1,))
    values = jnp.concatenate([median[None], draws], axis=0)
    return jnp.clip(biject_to(prior.support).inv(values), -8.0, 8.0)


def _starts(priors, rng_key, restarts) -> list[dict]:
    """Restart 0 at the prior medians, the others at prior draws, in unconstrained space."""
    rng = np.random.default_rng(np.asarray(jax.random.key_data(rng_key)))
    columns = {}
    for i, name in enumerate(sorted(priors)):
        gaussian = _unconstrained_normal(priors[name])
        if gaussian is None:
            columns[name] = np.asarray(
                _draw_starts(priors[name], jax.random.fold_in(rng_key, i), restarts)
            )
            continue
        loc, scale = gaussian
        draws = loc + scale * rng.standard_normal((restarts - 1, *loc.shape))
        columns[name] = np.clip(np.concatenate([loc[None], draws]), -8.0, 8.0)
    return [{name: columns[name][r] for name in priors} for r in range(restarts)]


_condition_jit = jax.jit(condition_traced)


def _condition(kernel, noise, X, y, jitter):
    """Jitted conditioning; the eager path with jitter escalation only if the factor fails."""
    post = _condition_jit(kernel, noise, X, y, jitter=jitter)
    if bool(jnp.all(jnp.isfinite(post.chol))):
        return post
    return condition(kernel, noise + jitter, X, y, check=False)


@dataclasses.dataclass(frozen=True)
class RestartReport:
    """How the type-II MAP restarts (and length-scale hops) of one action dimension ended.

    Attributes:
        losses: final negative log posterior of every restart ``(restarts,)`` (inf if failed).
        unconstrained: final unconstrained hyperparameters ``(restarts, p)``.
        best: index of the best restart.
        agree: indices of restarts within ``loss_tol`` and ``param_tol`` of the best.
        hop_losses: final loss of every length-scale hop ``(hops,)``, in the order they ran.
        loss: loss of the chosen hyperparameters (the best restart's, or a hop's if one was lower).
        hopped: whether a hop found a lower optimum than every restart.
    """

    losses: np.ndarray
    unconstrained: np.ndarray
    best: int
    agree: np.ndarray
    hop_losses: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    loss: float = math.nan
    hopped: bool = False

    @property
    def restarts_agree(self) -> bool:
        """Every restart reached the best restart's optimum."""
        return len(self.agree) == len(self.losses)

    @property
    def all_agree(self) -> bool:
        """Every restart reached the optimum that was chosen (no hop had to improve on it)."""
        return self.restarts_agree and not self.hopped

    def to_dict(self) -> dict:
        """JSON-ready summary: final losses of restarts and hops (None where one failed)."""

        def finite(values):
            return [float(v) if np.isfinite(v) else None for v in np.asarray(values, dtype=float)]

        return {
            "restart_losses": finite(self.losses),
            "hop_losses": finite(self.hop_losses),
            "loss": finite([self.loss])[0],
            "restarts_agree": self.restarts_agree,
            "hopped": bool(self.hopped),
        }


def _distinct(finals: np.ndarray, losses: np.ndarray, param_tol: float) -> list[np.ndarray]:
    """The finite rows of ``finals`` (sorted best first) that differ from every earlier kept row
    by more than ``param_tol`` in some coordinate."""
    kept: list[np.ndarray] = []
    for v, loss in zip(finals, losses, strict=True):
        if np.isfinite(loss) and all(np.max(np.abs(v - k)) > param_tol for k in kept):
            kept.append(v)
    return kept


def _lengthscale_coordinates(template: dict) -> np.ndarray:
    """Flat indices of the length-scale entries of an unconstrained-parameter dict."""
    mask = {k: np.full(np.shape(v), "lengthscale" in k, dtype=float) for k, v in template.items()}
    return np.flatnonzero(np.asarray(ravel_pytree(mask)[0]) > 0.5)


def _optimise(
    X,
    y,
    kernel_prior,
    noise_prior,
    jitter,
    rng_key,
    restarts,
    max_iter,
    loss_tol,
    param_tol,
    Z=None,
    method="exact",
    hop_rounds=0,
    hop_lengthscale=0.3,
):
    starts = _starts(_priors(kernel_prior, noise_prior), rng_key, restarts)
    _, unravel = ravel_pytree(starts[0])
    X, y = jnp.asarray(X), jnp.asarray(y)

    def fun(v):
        value, grad = _value_and_grad(
            unravel(jnp.asarray(v)), X, y, kernel_prior, noise_prior, jitter, Z, method=method
        )
        value = float(value)
        grad = np.asarray(ravel_pytree(grad)[0])
        if not (math.isfinite(value) and np.all(np.isfinite(grad))):
            return np.inf, np.zeros_like(grad)
        return value, grad

    def minimise(v0):
        res = scipy.optimize.minimize(
            fun, v0, jac=True, method="L-BFGS-B", options={"maxiter": max_iter}
        )
        return (float(res.fun) if np.isfinite(res.fun) else np.inf), np.asarray(res.x)

    runs = [minimise(np.asarray(ravel_pytree(u0)[0])) for u0 in starts]
    losses = np.asarray([loss for loss, _ in runs])
    finals = np.stack([v for _, v in runs])
    if not np.isfinite(losses).any():
        raise RuntimeError(
            f"all {restarts} type-II MAP restarts failed (non-finite marginal likelihood); "
            "check the data scale and the priors"
        )
    best = int(np.argmin(losses))
    close = (np.abs(losses - losses[best]) <= loss_tol) & (
        np.max(np.abs(finals - finals[best]), axis=1) <= param_tol
    )
    # Length-scale hops. The marginal likelihood of smooth, near-noiseless histories has broad
    # optima that explain an input by a long length scale (its effect becomes noise or a slow
    # trend) beside narrower, much higher ones that resolve it; random starts rarely land in
    # the latter, a short length scale from a broad optimum often does. The first round hops
    # from every distinct restart optimum (the best one's neighbours need not be the best).
    loss, v_best, hopped, hop_losses = float(losses[best]), finals[best], False, []
    coordinates = _lengthscale_coordinates(starts[0])
    order = np.argsort(losses)
    origins = _distinct(finals[order], losses[order], param_tol)
    for _ in range(hop_rounds if len(coordinates) else 0):
        tries = []
        for origin in origins:
            for i in coordinates[origin[coordinates] > math.log(2 * hop_lengthscale)]:
                v0 = origin.copy()
                v0[i] = math.log(hop_lengthscale)
                tries.append(minimise(v0))
                hop_losses.append(tries[-1][0])
        if not tries:
            break
        hop_loss, hop_v = min(tries, key=lambda t: t[0])
        if not hop_loss < loss - loss_tol:
            break
        loss, v_best, hopped = hop_loss, hop_v, True
        origins = [v_best]
    report = RestartReport(
        losses, finals, best, np.flatnonzero(close), np.asarray(hop_losses), loss, hopped
    )
    params = _constrain(unravel(jnp.asarray(v_best)), kernel_prior, noise_prior)
    return params, report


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
    kernel_prior = default_kernel_prior(S.shape[1]) if kernel_prior is None else kernel_prior
    noise_prior = default_noise_prior() if noise_prior is None else noise_prior
    R = residual_actions(S, A, prior_mean)
    s_scaler, a_scaler = Standardizer.fit(S), Standardizer.fit(R)
    X, Y = s_scaler.forward(S), a_scaler.forward(R)
    hypers, posts, reports = [], [], []
    for j in range(A.shape[1]):
        params, report = _optimise(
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
        posts.append(_condition(kernel, float(noise), jnp.asarray(X), jnp.asarray(Y[:, j]), jitter))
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
    kernel_prior = default_kernel_prior(S.shape[1]) if kernel_prior is None else kernel_prior
    noise_prior = default_noise_prior() if noise_prior is None else noise_prior
    R = residual_actions(S, A, prior_mean)
    s_scaler, a_scaler = Standardizer.fit(S), Standardizer.fit(R)
    X, Y = s_scaler.forward(S), a_scaler.forward(R)
    k_z, k_fit = jax.random.split(rng_key)
    Z = inducing_subset(S, num_inducing, rng_key=k_z) if inducing is None else inducing
    Z = jnp.asarray(s_scaler.forward(np.asarray(Z, dtype=float)))
    hypers, posts, reports = [], [], []
    for j in range(A.shape[1]):
        params, report = _optimise(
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


# --------------------------------------------------------------------------- NUTS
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

    def policy_from_draw(self, draw: int) -> GPPolicyFit:
        """The GP policy with the hyperparameters of posterior draw ``draw`` (chains flattened).

        The returned ``GPPolicyFit`` is conditioned on the training data like a MAP fit, so it
        runs wherever one does (``RuntimePolicy``, ``PolicyController``): rolling out policies
        drawn this way estimates the posterior probability that a lift succeeds. Its
        ``restarts`` is empty (nothing was optimised).
        """
        if not 0 <= draw < self.num_draws:
            raise IndexError(f"draw must be in [0, {self.num_draws}); got {draw}")
        hypers, posts = [], []
        X = jnp.asarray(self.states)
        for j in range(self.actions.shape[1]):
            params = {k: np.asarray(v) for k, v in _draw_params(self, j, draw).items()}
            noise = params.get("noise_variance", self.noise_prior)
            kernel = fill_kernel(self.kernel_prior, params)
            posts.append(
                _condition(kernel, float(noise), X, jnp.asarray(self.actions[:, j]), self.jitter)
            )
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
    from npimitate.inference.diagnostics import gp_loo_log_likelihood, idata_from_mcmc
    from npimitate.inference.mcmc import run_nuts

    S, A = check_policy_data(states, actions)
    kernel_prior = default_kernel_prior(S.shape[1]) if kernel_prior is None else kernel_prior
    noise_prior = default_noise_prior() if noise_prior is None else noise_prior
    R = residual_actions(S, A, prior_mean)
    s_scaler, a_scaler = Standardizer.fit(S), Standardizer.fit(R)
    X, Y = s_scaler.forward(S), a_scaler.forward(R)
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
