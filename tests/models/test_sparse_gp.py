"""Sparse GP: with Z = X it is the exact GP; with fewer inducing points it degrades gracefully."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from npimitate.models.gp import condition, log_marginal_likelihood
from npimitate.models.kernels import SquaredExponential
from npimitate.models.sparse_gp import condition_sparse, sparse_log_likelihood

KERNEL = SquaredExponential(1.0, jnp.array([0.8, 1.2]))
NOISE = 0.01


@pytest.fixture
def data(rng):
    X = rng.uniform(-2, 2, size=(120, 2))
    y = np.sin(2 * X[:, 0]) * np.cos(X[:, 1]) + 0.1 * rng.normal(size=120)
    Xs = rng.uniform(-2, 2, size=(60, 2))
    ys = np.sin(2 * Xs[:, 0]) * np.cos(Xs[:, 1])
    return jnp.asarray(X), jnp.asarray(y), jnp.asarray(Xs), ys


@pytest.mark.parametrize("method", ["vfe", "fitc"])
def test_inducing_at_all_inputs_equals_exact(data, method):
    X, y, Xs, _ = data
    X, y = X[:40], y[:40]
    mean, var = condition(KERNEL, NOISE, X, y).predict(Xs)
    sp = condition_sparse(KERNEL, NOISE, X, y, X, method=method, jitter=1e-12)
    mean_s, var_s = sp.predict(Xs)
    np.testing.assert_allclose(mean_s, mean, atol=1e-6)
    np.testing.assert_allclose(var_s, var, atol=1e-6)
    exact = float(log_marginal_likelihood(KERNEL, NOISE, X, y, jitter=0.0))
    sparse = float(sparse_log_likelihood(KERNEL, NOISE, X, y, X, method=method, jitter=1e-12))
    assert sparse == pytest.approx(exact, abs=1e-5)


def test_fewer_inducing_points_degrade_gracefully(data):
    X, y, Xs, ys = data
    exact_mse = float(
        np.mean((np.asarray(condition(KERNEL, NOISE, X, y).predict(Xs)[0]) - ys) ** 2)
    )
    mse = {}
    for m in (4, 16, 64):
        Z = X[np.linspace(0, len(X) - 1, m).astype(int)]
        mean = condition_sparse(KERNEL, NOISE, X, y, Z).predict(Xs)[0]
        mse[m] = float(np.mean((np.asarray(mean) - ys) ** 2))
    assert mse[4] > mse[16] > exact_mse * 0.99
    assert mse[64] < 1.2 * exact_mse  # 64 of 120 points: close to exact
    # The VFE bound lies below the exact evidence and tightens with more inducing points.
    exact = float(log_marginal_likelihood(KERNEL, NOISE, X, y))
    bounds = [
        float(sparse_log_likelihood(KERNEL, NOISE, X, y, X[: m * 2 : 2])) for m in (4, 16, 60)
    ]
    assert bounds[0] < bounds[1] < bounds[2] <= exact + 1e-6


def test_unknown_method_is_rejected(data):
    X, y, _, _ = data
    with pytest.raises(ValueError, match="method must be one of"):
        condition_sparse(KERNEL, NOISE, X, y, X[:5], method="dtc")
