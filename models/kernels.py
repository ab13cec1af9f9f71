"""Covariance functions as small immutable pytrees that compose with ``+`` and ``*``.

A kernel is called on two sets of points, ``k(X1, X2)`` with ``X1: (n1, d)`` and ``X2: (n2, d)``,
and returns the ``(n1, n2)`` covariance matrix; ``k.diag(X)`` returns ``(n,)``. Kernels are frozen
dataclasses registered as JAX pytrees, so their hyperparameters can be traced, vmapped over
posterior draws and jitted.

The stationary kernels take a ``lengthscale`` that is a scalar or one value per input dimension
(ARD, the paper's ``Sigma_l`` in eq. 5). ``White`` is the ``sigma_n^2 delta_pq`` term of eq. 5: it
adds ``variance`` where two inputs are identical, so ``k(X, X)`` carries the noise while
``k(X_test, X_train)`` does not (for distinct points).

Because the fields are plain pytree leaves, a kernel whose fields hold NumPyro distributions
instead of numbers is a *prior over kernels*; ``npimitate.models.gp`` samples such leaves.

A kernel of your own is a frozen dataclass subclassing ``Kernel`` and decorated with
``npimitate.models.pytree.pytree_dataclass``, not ``jax.tree_util.register_dataclass``: with the
latter, jit may run another kernel's compiled program on it (``npimitate.models.pytree``).

The kernels are also known by name (``KERNEL_TERMS``): the GP policy's ``--kernel`` choices
(``KERNELS``, templates with priors from ``kernel_prior``) and the sensor-dynamics GP's
(``ARD_KERNELS``) are names of that one registry.
"""

from __future__ import annotations

import dataclasses
import functools
import operator

import jax
import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist

from npimitate.models.pytree import pytree_dataclass


class Kernel:
    """Base class: subclasses implement ``__call__(X1, X2) -> (n1, n2)``."""

    def __call__(self, X1: jax.Array, X2: jax.Array) -> jax.Array:  # pragma: no cover
        raise NotImplementedError

    def diag(self, X: jax.Array) -> jax.Array:
        """Diagonal ``k(x_i, x_i)`` for ``X: (n, d)``, shape ``(n,)``."""
        return jax.vmap(lambda x: self(x[None, :], x[None, :])[0, 0])(X)

    def __add__(self, other: Kernel) -> Sum:
        return Sum(self, other)

    def __mul__(self, other: Kernel) -> Product:
        return Product(self, other)


def _scaled_sqdist(X1: jax.Array, X2: jax.Array, lengthscale: jax.Array) -> jax.Array:
    """Squared distance after dividing each input dimension by its length scale, ``(n1, n2)``."""
    A = X1 / lengthscale
    B = X2 / lengthscale
    d2 = jnp.sum(A**2, -1)[:, None] + jnp.sum(B**2, -1)[None, :] - 2.0 * A @ B.T
    return jnp.maximum(d2, 0.0)


def _scaled_dist(X1: jax.Array, X2: jax.Array, lengthscale: jax.Array) -> jax.Array:
    """Euclidean distance of length-scaled inputs, ``(n1, n2)``.

    The square root has an infinite derivative at 0; the ``where`` keeps gradients finite on the
    diagonal, where the Matern kernels are flat anyway.
    """
    d2 = _scaled_sqdist(X1, X2, lengthscale)
    positive = d2 > 1e-30
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, d2, 1.0)), 0.0)


def _constant_diag(X: jax.Array, variance) -> jax.Array:
    return jnp.full(X.shape[:1], variance, dtype=jnp.result_type(X, variance))


@pytree_dataclass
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
        return _constant_diag(X, self.variance)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Matern32(Kernel):
    """Matern nu = 3/2, ``variance * (1 + sqrt(3) r) * exp(-sqrt(3) r)``, r the scaled distance.

    Attributes:
        variance: signal variance, scalar.
        lengthscale: scalar or ``(d,)`` (ARD).
    """

    variance: jax.Array
    lengthscale: jax.Array

    def __call__(self, X1, X2):
        r = jnp.sqrt(3.0) * _scaled_dist(X1, X2, self.lengthscale)
        return self.variance * (1.0 + r) * jnp.exp(-r)

    def diag(self, X):
        return _constant_diag(X, self.variance)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Matern52(Kernel):
    """Matern nu = 5/2, ``variance * (1 + sqrt(5) r + 5 r^2 / 3) * exp(-sqrt(5) r)``.

    Attributes:
        variance: signal variance, scalar.
        lengthscale: scalar or ``(d,)`` (ARD).
    """

    variance: jax.Array
    lengthscale: jax.Array

    def __call__(self, X1, X2):
        d2 = _scaled_sqdist(X1, X2, self.lengthscale)
        r = jnp.sqrt(5.0) * _scaled_dist(X1, X2, self.lengthscale)
        return self.variance * (1.0 + r + 5.0 / 3.0 * d2) * jnp.exp(-r)

    def diag(self, X):
        return _constant_diag(X, self.variance)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class RationalQuadratic(Kernel):
    """Rational quadratic, ``variance * (1 + r^2 / (2 alpha))^(-alpha)``: a scale mixture of SEs.

    Attributes:
        variance: signal variance, scalar.
        lengthscale: scalar or ``(d,)`` (ARD).
        alpha: shape parameter > 0; alpha -> infinity recovers the squared exponential.
    """

    variance: jax.Array
    lengthscale: jax.Array
    alpha: jax.Array

    def __call__(self, X1, X2):
        d2 = _scaled_sqdist(X1, X2, self.lengthscale)
        return self.variance * (1.0 + d2 / (2.0 * self.alpha)) ** (-self.alpha)

    def diag(self, X):
        return _constant_diag(X, self.variance)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Constant(Kernel):
    """Constant covariance ``variance`` between every pair of points (an unknown offset)."""

    variance: jax.Array

    def __call__(self, X1, X2):
        return jnp.full(
            (X1.shape[0], X2.shape[0]), self.variance, jnp.result_type(X1, self.variance)
        )

    def diag(self, X):
        return _constant_diag(X, self.variance)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class White(Kernel):
    """White noise ``variance * delta(x, x')``: the ``sigma_n^2 delta_pq`` term of eq. 5.

    ``delta`` is 1 where the two input rows are exactly equal, so it acts on ``k(X, X)`` only.
    """

    variance: jax.Array

    def __call__(self, X1, X2):
        same = jnp.all(X1[:, None, :] == X2[None, :, :], axis=-1)
        return jnp.where(same, self.variance, 0.0).astype(jnp.result_type(X1, self.variance))

    def diag(self, X):
        return _constant_diag(X, self.variance)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Sum(Kernel):
    """``k1 + k2`` (built by ``k1 + k2``)."""

    k1: Kernel
    k2: Kernel

    def __call__(self, X1, X2):
        return self.k1(X1, X2) + self.k2(X1, X2)

    def diag(self, X):
        return self.k1.diag(X) + self.k2.diag(X)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Product(Kernel):
    """``k1 * k2`` (built by ``k1 * k2``), e.g. a per-dimension structure."""

    k1: Kernel
    k2: Kernel

    def __call__(self, X1, X2):
        return self.k1(X1, X2) * self.k2(X1, X2)

    def diag(self, X):
        return self.k1.diag(X) * self.k2.diag(X)


def stationary_kernels() -> tuple[type[Kernel], ...]:
    """The stationary kernel families with ``(variance, lengthscale, ...)`` fields, for sweeps."""
    return (SquaredExponential, Matern32, Matern52, RationalQuadratic)


KERNEL_TERMS: dict[str, tuple[type[Kernel], ...]] = {
    "se": (SquaredExponential,),
    "matern32": (Matern32,),
    "matern52": (Matern52,),
    "rq": (RationalQuadratic,),
    "se+matern32": (SquaredExponential, Matern32),
}
"""The kernels by name, each as the stationary kernels it sums: ARD squared exponential (the
paper's eq. 5), Matern 3/2 and 5/2, rational quadratic, and the sum of SE and Matern 3/2."""

KERNELS: tuple[str, ...] = tuple(KERNEL_TERMS)
"""Kernel names of the GP policy's ``--kernel``: every name of ``KERNEL_TERMS`` (SE the
default); all with LogNormal priors on standardised data (``kernel_prior``)."""

ARD_KERNELS: dict[str, type[Kernel]] = {
    name: KERNEL_TERMS[name][0] for name in ("se", "matern32", "matern52")
}
"""The kernels of ``KERNEL_TERMS`` built as ``cls(variance, lengthscale)`` alone (ARD), by name:
the sensor-dynamics GP's choices (``npimitate.models.dynamics``)."""


def kernel_prior(name: str, input_dim: int) -> Kernel:
    """A GP-policy kernel template (with hyperparameter priors) by name; see ``KERNELS``.

    Every signal variance, each of the ``input_dim`` length scales and the rational quadratic's
    ``alpha`` get a LogNormal(0, 1) prior (standardised data)."""
    if name not in KERNELS:
        raise ValueError(f"kernel: expected one of {sorted(KERNELS)}, got {name!r}")

    def prior(cls):
        extra = {"alpha": dist.LogNormal(0.0, 1.0)} if cls is RationalQuadratic else {}
        return cls(
            variance=dist.LogNormal(0.0, 1.0),
            lengthscale=dist.LogNormal(np.zeros(input_dim), 1.0).to_event(1),
            **extra,
        )

    return functools.reduce(operator.add, (prior(cls) for cls in KERNEL_TERMS[name]))


def parse_kernel_names(text: str) -> list[str]:
    """The kernel names of a comma-separated list such as ``"se,matern52"``, in its order.

    Raises ValueError naming the unknown ones (or an empty list) and the names of ``KERNELS``.
    """
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = sorted(set(names) - set(KERNELS)) if names else ["(none given)"]
    if unknown:
        raise ValueError(f"unknown kernels {unknown}; expected names of {list(KERNELS)}")
    return names
