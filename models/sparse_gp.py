"""Inducing-point (sparse) GP regression: VFE (Titsias 2009) and FITC (Snelson & Ghahramani 2006).

For large histories the exact GP's O(n^3) cost (the paper's remark after eq. 8) is replaced by
O(n m^2) with ``m`` inducing inputs ``Z: (m, d)``. With ``Q = K_nm K_mm^-1 K_mn``:

- VFE: ``log N(y; 0, Q + s^2 I) - tr(K - Q) / (2 s^2)`` (a lower bound on the evidence);
- FITC: ``log N(y; 0, Q + diag(K - Q) + s^2 I)``.

Both share the predictive ``mu_* = K_*m B^-1 K_mn Lambda^-1 y`` with ``B = K_mm + K_mn Lambda^-1
K_nm`` (``Lambda = s^2 I`` for VFE). With ``Z = X`` both equal the exact GP. Everything is written
with Cholesky factors and triangular solves.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist
from jax.scipy.linalg import solve_triangular

from npimitate.models.gp import default_kernel_prior, default_noise_prior, sample_kernel
from npimitate.models.kernels import Kernel
from npimitate.models.pytree import pytree_dataclass

METHODS = ("vfe", "fitc")


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}; got {method!r}")


def _factors(kernel, noise_variance, X, y, Z, method, jitter):
    """Cholesky factors and the sums both likelihoods need.

    VFE never forms the ``(m, n)`` solve ``L_m^-1 K_mn``: it only needs ``K_mn K_nm`` and
    ``K_mn y``, two matrix products, which keeps a 100k-point fit fast.
    """
    m = Z.shape[0]
    eye = jnp.eye(m, dtype=Z.dtype)
    Lm = jnp.linalg.cholesky(kernel(Z, Z) + jitter * eye)
    Kmn = kernel(Z, X)
    k_diag_sum = jnp.sum(kernel.diag(X))
    if method == "fitc":
        V = solve_triangular(Lm, Kmn, lower=True)  # (m, n), Q = V^T V
        lam = noise_variance + jnp.maximum(kernel.diag(X) - jnp.sum(V**2, axis=0), 0.0)
        A = V / jnp.sqrt(lam)
        AAt = A @ A.T
        Ay = A @ (y / jnp.sqrt(lam))
        sum_log_lam, y2 = jnp.sum(jnp.log(lam)), jnp.sum(y**2 / lam)
        trace_gap = 0.0
    else:
        n = X.shape[0]
        W = solve_triangular(Lm, Kmn @ Kmn.T, lower=True)
        Qm = solve_triangular(Lm, W.T, lower=True)  # L_m^-1 K_mn K_nm L_m^-T
        AAt = Qm / noise_variance
        Ay = solve_triangular(Lm, Kmn @ y, lower=True) / noise_variance
        sum_log_lam, y2 = n * jnp.log(noise_variance), jnp.sum(y**2) / noise_variance
        trace_gap = k_diag_sum - jnp.trace(Qm)
    LB = jnp.linalg.cholesky(eye + AAt)
    c = solve_triangular(LB, Ay, lower=True)
    return Lm, LB, c, sum_log_lam, y2, trace_gap


def sparse_log_likelihood(
    kernel: Kernel, noise_variance, X, y, Z, *, method: str = "vfe", jitter: float = 1e-8
) -> jax.Array:
    """VFE bound or FITC log marginal likelihood of ``y: (n,)`` at ``X: (n, d)``, inducing
    inputs ``Z: (m, d)``; a scalar, O(n m^2)."""
    _check_method(method)
    Lm, LB, c, sum_log_lam, y2, trace_gap = _factors(
        kernel, noise_variance, X, y, Z, method, jitter
    )
    n = y.shape[0]
    value = (
        -0.5 * n * jnp.log(2.0 * jnp.pi)
        - jnp.sum(jnp.log(jnp.diag(LB)))
        - 0.5 * sum_log_lam
        - 0.5 * y2
        + 0.5 * jnp.sum(c**2)
    )
    if method == "vfe":
        value = value - 0.5 * trace_gap / noise_variance
    return value


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class SparsePosterior:
    """A sparse GP conditioned on data (build with ``condition_sparse``).

    Attributes:
        kernel, noise_variance: hyperparameters; Z: inducing inputs ``(m, d)``.
        chol_mm: Cholesky of ``K_mm + jitter I``; chol_b: Cholesky of ``I + A A^T``, ``(m, m)``.
        c: ``(m,)`` projected, whitened targets.
    """

    kernel: Kernel
    noise_variance: jax.Array
    Z: jax.Array
    chol_mm: jax.Array
    chol_b: jax.Array
    c: jax.Array

    def predict(self, X_test, *, include_noise: bool = False):
        """Predictive mean and variance at ``X_test: (t, d)``, each ``(t,)``."""
        Ksm = self.kernel(self.Z, X_test)
        t1 = solve_triangular(self.chol_mm, Ksm, lower=True)
        t2 = solve_triangular(self.chol_b, t1, lower=True)
        mean = t2.T @ self.c
        var = self.kernel.diag(X_test) - jnp.sum(t1**2, axis=0) + jnp.sum(t2**2, axis=0)
        var = jnp.maximum(var, 0.0)
        return mean, var + self.noise_variance if include_noise else var


def condition_sparse(
    kernel: Kernel, noise_variance, X, y, Z, *, method: str = "vfe", jitter: float = 1e-8
) -> SparsePosterior:
    """Condition a sparse GP on ``X: (n, d)``, ``y: (n,)`` with inducing inputs ``Z: (m, d)``."""
    _check_method(method)
    X, y, Z = jnp.asarray(X), jnp.asarray(y), jnp.asarray(Z)
    Lm, LB, c, *_ = _factors(kernel, noise_variance, X, y, Z, method, jitter)
    return SparsePosterior(kernel, jnp.asarray(noise_variance), Z, Lm, LB, c)


def sparse_gp_regression(
    X,
    y,
    Z,
    *,
    kernel_prior: Kernel | None = None,
    noise_prior: dist.Distribution | float | None = None,
    method: str = "vfe",
    jitter: float = 1e-8,
    prefix: str = "",
) -> None:
    """NumPyro model of sparse GP regression: priors as in ``gp_regression``, and the VFE bound
    or FITC likelihood of the observed ``y: (n,)`` as a factor ``prefix + "y"``.

    ``Z: (m, d)`` are fixed inducing inputs (e.g. a subset or k-means centres of ``X``).
    """
    _check_method(method)
    kernel_prior = default_kernel_prior(X.shape[-1]) if kernel_prior is None else kernel_prior
    noise_prior = default_noise_prior() if noise_prior is None else noise_prior
    kernel = sample_kernel(kernel_prior, prefix)
    if isinstance(noise_prior, dist.Distribution):
        noise = numpyro.sample(prefix + "noise_variance", noise_prior)
    else:
        noise = jnp.asarray(noise_prior, dtype=X.dtype)
    numpyro.factor(
        prefix + "y", sparse_log_likelihood(kernel, noise, X, y, Z, method=method, jitter=jitter)
    )
