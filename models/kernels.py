"""Covariance functions as small immutable pytrees that compose with ``+`` and ``*``.

A kernel is called on two sets of points, ``k(X1, X2)`` with ``X1: (n1, d)`` and ``X2: (n2, d)``,
and returns the ``(n1, n2)`` covariance matrix. Kernels are frozen dataclasses registered as JAX
pytrees, so their hyperparameters can be traced, vmapped over posterior draws and jitted.

Only ``SquaredExponential`` (the paper's eq. 5, without its noise term) lives here for now; the GP
policy issue extends this module with Matern, rational quadratic, white noise, sums and products.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp


class Kernel:
    """Base class: subclasses implement ``__call__(X1, X2) -> (n1, n2)``."""

    def __call__(self, X1: jax.Array, X2: jax.Array) -> jax.Array:  # pragma: no cover
        raise NotImplementedError

    def diag(self, X: jax.Array) -> jax.Array:
        """Diagonal ``k(x_i, x_i)`` for ``X: (n, d)``, shape ``(n,)``."""
        return jax.vmap(lambda x: self(x[None, :], x[None, :])[0, 0])(X)


def _scaled_sqdist(X1: jax.Array, X2: jax.Array, lengthscale: jax.Array) -> jax.Array:
    """Squared distance after dividing each input dimension by its length scale, ``(n1, n2)``."""
    A = X1 / lengthscale
    B = X2 / lengthscale
    d2 = jnp.sum(A**2, -1)[:, None] + jnp.sum(B**2, -1)[None, :] - 2.0 * A @ B.T
    return jnp.maximum(d2, 0.0)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SquaredExponential(Kernel):
    """ARD squared exponential, ``variance * exp(-0.5 * sum_i ((x_i - x'_i) / l_i)^2)`` (eq. 5).

    Attributes:
        variance: signal variance sigma_f^2, scalar.
        lengthscale: length scales, scalar or shape ``(d,)`` (one per input dimension, ARD).
    """

    variance: jax.Array
    lengthscale: jax.Array

    def __call__(self, X1, X2):
        return self.variance * jnp.exp(-0.5 * _scaled_sqdist(X1, X2, self.lengthscale))

    def diag(self, X):
        return jnp.full(X.shape[:1], self.variance, dtype=jnp.result_type(X, self.variance))
