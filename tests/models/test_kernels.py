"""Kernels: known values, positive semi-definiteness, composition, white noise, pytree use."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.gaussian_process.kernels import RBF, Matern, RationalQuadratic, WhiteKernel

from npimitate.models import kernels as K

LS = np.array([0.7, 1.3, 2.0])


def _sklearn_equivalent(cls):
    return {
        K.SquaredExponential: (K.SquaredExponential(1.0, LS), RBF(LS)),
        K.Matern32: (K.Matern32(1.0, LS), Matern(LS, nu=1.5)),
        K.Matern52: (K.Matern52(1.0, LS), Matern(LS, nu=2.5)),
        K.RationalQuadratic: (
            K.RationalQuadratic(1.0, 1.3, 0.8),
            RationalQuadratic(length_scale=1.3, alpha=0.8),
        ),
    }[cls]


@pytest.mark.parametrize("cls", K.stationary_kernels())
def test_stationary_kernels_match_sklearn(cls, rng):
    X1, X2 = rng.normal(size=(7, 3)), rng.normal(size=(5, 3))
    ours, theirs = _sklearn_equivalent(cls)
    np.testing.assert_allclose(ours(X1, X2), theirs(X1, X2), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ours.diag(X1), np.ones(7), rtol=1e-12)
    eig = np.linalg.eigvalsh(np.asarray(ours(X1, X1)))
    assert eig.min() > -1e-10


def test_variance_scales_and_composition(rng):
    X = rng.normal(size=(6, 2))
    se = K.SquaredExponential(2.5, 0.9)
    np.testing.assert_allclose(se(X, X), 2.5 * K.SquaredExponential(1.0, 0.9)(X, X))
    total = se + K.White(0.1)
    np.testing.assert_allclose(total(X, X), se(X, X) + 0.1 * np.eye(6), rtol=1e-12)
    prod = se * K.Constant(3.0)
    np.testing.assert_allclose(prod(X, X), 3.0 * se(X, X), rtol=1e-12)
    np.testing.assert_allclose(total.diag(X), np.full(6, 2.6))


def test_white_noise_is_zero_between_distinct_points(rng):
    X1, X2 = rng.normal(size=(4, 2)), rng.normal(size=(3, 2))
    w = K.White(0.3)
    np.testing.assert_array_equal(w(X1, X2), np.zeros((4, 3)))
    np.testing.assert_allclose(w(X1, X1), 0.3 * np.eye(4))
    np.testing.assert_allclose(WhiteKernel(0.3)(X1), w(X1, X1))  # sklearn's white kernel on k(X, X)


def test_matern_gradient_finite_on_the_diagonal(rng):
    X = jnp.asarray(rng.normal(size=(4, 2)))

    def total(ls):
        return jnp.sum(K.Matern32(1.0, ls)(X, X) + K.Matern52(1.0, ls)(X, X))

    g = jax.grad(total)(jnp.array([0.5, 2.0]))
    assert np.all(np.isfinite(g))


def test_kernels_are_pytrees_that_vmap_over_hyperparameters(rng):
    X = jnp.asarray(rng.normal(size=(5, 2)))
    variances = jnp.array([0.5, 1.0, 2.0])
    stacked = K.SquaredExponential(variances, jnp.ones(3))
    out = jax.vmap(lambda k: k(X, X), in_axes=(K.SquaredExponential(0, 0),))(stacked)
    assert out.shape == (3, 5, 5)
    np.testing.assert_allclose(out[2], 2.0 * out[1])
