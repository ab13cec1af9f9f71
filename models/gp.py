"""Exact Gaussian-process regression: conditioning, marginal likelihood, and a NumPyro model.

The predictive equations are the paper's eq. 6-8, written with a Cholesky factor instead of the
explicit inverse ``Psi = [K + sigma_n^2 I]^-1``:

    L L^T = K(X, X) + sigma_n^2 I,   alpha = L^-T L^-1 (y - m)
    mu_*  = m + K(x_*, X) alpha                              (eq. 6)
    var_* = k(x_*, x_*) - |L^-1 K(X, x_*)|^2                 (eq. 7)

Hyperparameter priors are expressed as a *kernel template*: a kernel whose fields hold NumPyro
distributions (``SquaredExponential(variance=dist.LogNormal(0, 1), lengthscale=...)``). The model
samples each distribution leaf as a site named after its field path (``"variance"``,
``"k1.lengthscale"``, with an optional prefix), so swapping the kernel or one prior is one argument.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
from jax.scipy.linalg import cho_solve, solve_triangular
from numpyro.distributions import constraints

from npimitate.models.kernels import Kernel, SquaredExponential
from npimitate.models.pytree import pytree_dataclass


class JitterWarning(UserWarning):
    """A kernel matrix needed extra diagonal jitter before its Cholesky factor existed."""


# --------------------------------------------------------------------------- input validation
def check_finite_rows(name: str, a: np.ndarray) -> None:
    """Raise ``ValueError`` naming the rows of ``a: (n, ...)`` that hold NaN or infinite values."""
    bad = ~np.isfinite(np.asarray(a, dtype=float).reshape(len(a), -1)).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        shown = ", ".join(str(r) for r in rows[:10]) + (" ..." if rows.size > 10 else "")
        raise ValueError(
            f"{name} has non-finite (NaN or inf) values in {rows.size} row(s): {shown}; "
            "drop or impute those rows before fitting"
        )


def check_training_data(
    X, y, *, x_name: str = "X", y_name: str = "y", y_ndim: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``X: (n, d)`` and ``y: (n,)`` (``(n, m)`` if ``y_ndim=2``); return float arrays.

    Raises ``ValueError`` naming the argument and both shapes when lengths or ranks disagree, and
    naming the rows when any value is NaN or infinite.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    if X.ndim != 2:
        raise ValueError(f"{x_name} must have shape (n, d); got shape {X.shape}")
    if y.ndim != y_ndim:
        want = "(n,)" if y_ndim == 1 else "(n, m)"
        raise ValueError(f"{y_name} must have shape {want}; got shape {y.shape}")
    if X.shape[0] != y.shape[0]:
        raise ValueError(
            f"{x_name} and {y_name} disagree in length: {x_name} has shape {X.shape}, "
            f"{y_name} has shape {y.shape} (both need n rows)"
        )
    if X.shape[0] == 0:
        raise ValueError(f"{x_name} is empty (shape {X.shape}); need at least one training row")
    check_finite_rows(x_name, X)
    check_finite_rows(y_name, y)
    return X, y


# --------------------------------------------------------------------------- Cholesky, jitter
def cholesky_with_jitter(
    K, *, jitter: float = 1e-10, max_jitter: float = 1e-2, what: str = "kernel matrix"
) -> tuple[jax.Array, float]:
    """Cholesky factor of ``K: (n, n)``, adding diagonal jitter only when the plain factor fails.

    Jitter starts at ``jitter * mean(diag K)`` and grows tenfold up to
    ``max_jitter * mean(diag K)``; a ``JitterWarning`` reports the amount that was needed.
    Returns ``(L, added)``.
    Raises ``ValueError`` when even the largest jitter leaves the matrix non positive definite.
    Runs eagerly (it inspects the result), so use it outside ``jit``; traced code uses
    ``log_marginal_likelihood`` whose failures surface as a non-finite value.
    """
    K = jnp.asarray(K)
    L = jnp.linalg.cholesky(K)
    if bool(jnp.all(jnp.isfinite(L))):
        return L, 0.0
    scale = float(jnp.mean(jnp.diag(K)))
    if not math.isfinite(scale) or scale <= 0.0:
        raise ValueError(
            f"{what} is not positive definite: its diagonal mean is {scale}; "
            "check the kernel's variance and the inputs"
        )
    eye = jnp.eye(K.shape[0], dtype=K.dtype)
    added = jitter * scale
    while added <= max_jitter * scale * (1 + 1e-12):
        L = jnp.linalg.cholesky(K + added * eye)
        if bool(jnp.all(jnp.isfinite(L))):
            warnings.warn(
                f"{what} was not numerically positive definite; added jitter {added:.3g} "
                f"({added / scale:.1e} x its mean diagonal) to factor it",
                JitterWarning,
                stacklevel=2,
            )
            return L, added
        added *= 10.0
    raise ValueError(
        f"{what} is not positive definite even with jitter {max_jitter:.1e} x its mean diagonal "
        f"({max_jitter * scale:.3g}); duplicated inputs with zero noise or a broken kernel? "
        "Increase the noise variance or check the kernel hyperparameters"
    )


# --------------------------------------------------------------------------- marginal likelihood
@jax.custom_vjp
def gaussian_logpdf_cov(y: jax.Array, K: jax.Array) -> jax.Array:
    """``log N(y; 0, K)`` for ``y: (n,)``, ``K: (n, n)``, via Cholesky.

    The custom gradient is the closed form ``dK = (alpha alpha^T - K^-1) / 2`` (Rasmussen &
    Williams eq. 5.9), about half the work of differentiating through the factorisation.
    """
    return _logpdf_fwd(y, K)[0]


def _logpdf_fwd(y, K):
    L = jnp.linalg.cholesky(K)
    alpha = cho_solve((L, True), y)
    n = y.shape[-1]
    value = -0.5 * y @ alpha - jnp.sum(jnp.log(jnp.diag(L))) - 0.5 * n * jnp.log(2.0 * jnp.pi)
    return value, (L, alpha)


def _logpdf_bwd(res, g):
    L, alpha = res
    K_inv = cho_solve((L, True), jnp.eye(L.shape[0], dtype=L.dtype))
    dK = 0.5 * (jnp.outer(alpha, alpha) - K_inv)
    return (-g * alpha, g * dK)


gaussian_logpdf_cov.defvjp(_logpdf_fwd, _logpdf_bwd)


def log_marginal_likelihood(
    kernel: Kernel, noise_variance, X: jax.Array, y: jax.Array, *, mean=0.0, jitter: float = 1e-10
) -> jax.Array:
    """``log p(y | X, theta) = log N(y; m, K(X, X) + (sigma_n^2 + jitter) I)``, a scalar.

    Args:
        kernel: covariance function (eq. 5 without the noise term, or any ``Kernel``).
        noise_variance: sigma_n^2, scalar.
        X: inputs ``(n, d)``; y: targets ``(n,)``; mean: constant prior mean m.
        jitter: fixed extra diagonal for numerical safety (traceable; no escalation here).
    """
    K = kernel(X, X) + (noise_variance + jitter) * jnp.eye(X.shape[0], dtype=X.dtype)
    return gaussian_logpdf_cov(y - mean, K)


class GaussianFromCovariance(dist.Distribution):
    """``N(loc, covariance)`` over ``(n,)`` whose ``log_prob`` uses ``gaussian_logpdf_cov``.

    It is NumPyro's multivariate normal with a cheaper gradient of the marginal likelihood.
    """

    arg_constraints = {"loc": constraints.real_vector, "covariance": constraints.positive_definite}
    support = constraints.real_vector
    reparametrized_params = ["loc", "covariance"]

    def __init__(self, loc, covariance, *, validate_args=None):
        self.loc = jnp.broadcast_to(loc, covariance.shape[:-1])
        self.covariance = covariance
        super().__init__(
            batch_shape=(), event_shape=covariance.shape[-1:], validate_args=validate_args
        )

    def sample(self, key, sample_shape=()):
        L = jnp.linalg.cholesky(self.covariance)
        eps = jax.random.normal(key, sample_shape + self.event_shape, dtype=self.covariance.dtype)
        return self.loc + eps @ L.T

    def log_prob(self, value):
        return gaussian_logpdf_cov(value - self.loc, self.covariance)


# --------------------------------------------------------------------------- conditioning
@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class GPPosterior:
    """A GP conditioned on data (immutable; build with ``condition``).

    Attributes:
        kernel: the covariance function.
        noise_variance: sigma_n^2 (plus any jitter that factoring needed), scalar.
        X: training inputs ``(n, d)``.
        mean: constant prior mean, scalar.
        chol: lower Cholesky factor of ``K(X, X) + noise I``, ``(n, n)``.
        alpha: ``(K + noise I)^-1 (y - mean)``, ``(n,)``.
    """

    kernel: Kernel
    noise_variance: jax.Array
    X: jax.Array
    mean: jax.Array
    chol: jax.Array
    alpha: jax.Array

    def predict(
        self, X_test: jax.Array, *, include_noise: bool = False
    ) -> tuple[jax.Array, jax.Array]:
        """Predictive mean and variance at ``X_test: (m, d)``, each ``(m,)`` (eq. 6 and 7).

        ``include_noise`` adds sigma_n^2: the variance of a new observation, not of the function.
        """
        Ks = self.kernel(X_test, self.X)
        mu = self.mean + Ks @ self.alpha
        V = solve_triangular(self.chol, Ks.T, lower=True)
        var = self.kernel.diag(X_test) - jnp.sum(V**2, axis=0)
        var = jnp.maximum(var, 0.0)
        if include_noise:
            var = var + self.noise_variance
        return mu, var

    def log_marginal_likelihood(self, y: jax.Array) -> jax.Array:
        """``log p(y | X)`` reusing the stored factor; ``y: (n,)`` must be the conditioning data."""
        r = y - self.mean
        n = r.shape[0]
        return (
            -0.5 * r @ self.alpha
            - jnp.sum(jnp.log(jnp.diag(self.chol)))
            - 0.5 * n * jnp.log(2.0 * jnp.pi)
        )

    def loo(self, y: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Exact leave-one-out predictive mean and variance of each ``y_i``, each ``(n,)``.

        ``var_i = 1 / [K^-1]_ii`` and ``mu_i = y_i - alpha_i var_i`` (R&W eq. 5.12), from the
        stored Cholesky factor.
        """
        L_inv = solve_triangular(
            self.chol, jnp.eye(self.chol.shape[0], dtype=self.chol.dtype), lower=True
        )
        K_inv_diag = jnp.sum(L_inv**2, axis=0)
        var = 1.0 / K_inv_diag
        return y - self.alpha * var, var

    def loo_log_density(self, y: jax.Array) -> jax.Array:
        """Exact leave-one-out predictive log density ``log p(y_i | y_-i)`` of each ``y_i``,
        ``(n,)`` (R&W eq. 5.10); ``y`` must be the conditioning data."""
        mu, var = self.loo(y)
        return -0.5 * (jnp.log(2 * jnp.pi * var) + (y - mu) ** 2 / var)


def condition(
    kernel: Kernel,
    noise_variance,
    X,
    y,
    *,
    mean=0.0,
    jitter: float = 1e-10,
    max_jitter: float = 1e-2,
    check: bool = True,
) -> GPPosterior:
    """Condition a zero-mean (or constant-mean) GP on ``X: (n, d)``, ``y: (n,)`` (eq. 6-8).

    Validates the data (``check``), factors ``K + noise I`` with jitter escalation
    (``cholesky_with_jitter``: a ``JitterWarning``, then ``ValueError``) and returns a
    ``GPPosterior``. Eager; to condition inside ``jit``/``vmap`` use ``condition_traced``.
    """
    if check:
        X, y = check_training_data(X, y)
    X = jnp.asarray(X)
    y = jnp.asarray(y)
    noise_variance = jnp.asarray(noise_variance, dtype=X.dtype)
    K = kernel(X, X) + noise_variance * jnp.eye(X.shape[0], dtype=X.dtype)
    L, added = cholesky_with_jitter(K, jitter=jitter, max_jitter=max_jitter)
    mean = jnp.asarray(mean, dtype=X.dtype)
    alpha = cho_solve((L, True), y - mean)
    return GPPosterior(kernel, noise_variance + added, X, mean, L, alpha)


def condition_traced(kernel: Kernel, noise_variance, X, y, *, mean=0.0, jitter: float = 1e-10):
    """``condition`` without checks or escalation, safe under ``jit``/``vmap`` (fixed jitter)."""
    noise_variance = noise_variance + jitter
    K = kernel(X, X) + noise_variance * jnp.eye(X.shape[0], dtype=X.dtype)
    L = jnp.linalg.cholesky(K)
    mean = jnp.asarray(mean, dtype=X.dtype)
    return GPPosterior(kernel, noise_variance, X, mean, L, cho_solve((L, True), y - mean))


# --------------------------------------------------------------------------- priors and the model
def _is_distribution(x) -> bool:
    return isinstance(x, dist.Distribution)


def prior_leaves(kernel_prior: Kernel) -> dict[str, dist.Distribution]:
    """Site name (without prefix) -> distribution, for each distribution leaf of a template."""
    flat = jax.tree_util.tree_flatten_with_path(kernel_prior, is_leaf=_is_distribution)[0]
    return {
        jax.tree_util.keystr(path, simple=True, separator="."): leaf
        for path, leaf in flat
        if _is_distribution(leaf)
    }


def kernel_sites(kernel_prior: Kernel) -> list[str]:
    """Site names (without prefix) of the distribution leaves of a kernel template."""
    return list(prior_leaves(kernel_prior))


def fill_kernel(kernel_prior: Kernel, values: dict, prefix: str = "") -> Kernel:
    """Replace each distribution leaf of a kernel template by ``values[prefix + field path]``.

    The inverse of sampling: turns MAP values or one posterior draw back into a ``Kernel``.
    """
    def value(name, leaf):
        if name not in values:
            raise ValueError(f"no value for kernel site {name!r}; got {sorted(values)}")
        return values[name]

    return _replace_distributions(kernel_prior, prefix, value)


def sample_kernel(kernel_prior: Kernel, prefix: str = "") -> Kernel:
    """Sample every distribution leaf of ``kernel_prior`` as site ``prefix + field path``.

    Numeric leaves stay fixed. Returns a concrete ``Kernel`` of the same structure.
    """
    return _replace_distributions(kernel_prior, prefix, numpyro.sample)


def _replace_distributions(kernel_prior: Kernel, prefix: str, replace) -> Kernel:
    """``kernel_prior`` with each distribution leaf ``d`` at field path ``p`` replaced by
    ``replace(prefix + p, d)``."""
    flat, treedef = jax.tree_util.tree_flatten_with_path(kernel_prior, is_leaf=_is_distribution)
    return jax.tree_util.tree_unflatten(treedef, [
        replace(prefix + jax.tree_util.keystr(path, simple=True, separator="."), leaf)
        if _is_distribution(leaf) else leaf
        for path, leaf in flat
    ])  # fmt: skip


def default_kernel_prior(input_dim: int) -> SquaredExponential:
    """The paper's ARD squared exponential with weakly informative priors on standardised data.

    For inputs scaled to unit standard deviation and outputs to unit variance: ``variance ~
    LogNormal(0, 1)`` (median 1, 95 % within [0.14, 7]) and each ``lengthscale ~ LogNormal(0,
    1)`` (median one input standard deviation; below 0.14 or above 7 unlikely but allowed)."""
    return SquaredExponential(
        variance=dist.LogNormal(0.0, 1.0),
        lengthscale=dist.LogNormal(jnp.zeros(input_dim), 1.0).to_event(1),
    )


def default_noise_prior() -> dist.Distribution:
    """``sigma_n^2 ~ LogNormal(log 0.01, 1.5)``: median 1 % of the output variance, 95 % in
    [5e-4, 0.19], weakly informative for standardised outputs."""
    return dist.LogNormal(math.log(0.01), 1.5)


def gp_regression(
    X: jax.Array,
    y: jax.Array | None = None,
    *,
    kernel_prior: Kernel | None = None,
    noise_prior: dist.Distribution | float | None = None,
    mean: float = 0.0,
    jitter: float = 1e-10,
    prefix: str = "",
) -> None:
    """NumPyro model of GP regression, ``y ~ N(mean, K_theta(X, X) + sigma_n^2 I)`` (eq. 4-5, 8).

    Args:
        X: inputs ``(n, d)``.
        y: observations ``(n,)``, or None to sample from the prior predictive.
        kernel_prior: a kernel template whose distribution leaves are sampled
            (default ``default_kernel_prior(d)``).
        noise_prior: distribution of sigma_n^2, or a fixed float
            (default ``default_noise_prior()``).
        mean: constant prior mean.
        jitter: fixed diagonal jitter added inside the likelihood.
        prefix: prepended to every site name (``"a0."`` for one output of a multi-output model).

    Sites: the kernel template's leaves, ``prefix + "noise_variance"`` and ``prefix + "y"``.
    """
    kernel_prior = default_kernel_prior(X.shape[-1]) if kernel_prior is None else kernel_prior
    noise_prior = default_noise_prior() if noise_prior is None else noise_prior
    kernel = sample_kernel(kernel_prior, prefix)
    if _is_distribution(noise_prior):
        noise = numpyro.sample(prefix + "noise_variance", noise_prior)
    else:
        noise = jnp.asarray(noise_prior, dtype=X.dtype)
    K = kernel(X, X) + (noise + jitter) * jnp.eye(X.shape[0], dtype=X.dtype)
    numpyro.sample(prefix + "y", GaussianFromCovariance(jnp.asarray(mean, X.dtype), K), obs=y)
