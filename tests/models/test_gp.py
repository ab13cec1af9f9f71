"""Exact GP: equality with scikit-learn, marginal likelihood gradient, bad input, jitter."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C

from npimitate.models import gp
from npimitate.models.kernels import SquaredExponential

VARIANCE, LENGTHSCALE, NOISE = 1.7, np.array([0.6, 1.4, 2.2]), 0.04


@pytest.fixture
def data(rng):
    X = rng.normal(size=(60, 3))
    y = np.sin(2.0 * X[:, 0]) + 0.3 * X[:, 1] + 0.2 * rng.normal(size=60)
    return X, y, rng.normal(size=(25, 3))


def test_predictions_equal_sklearn_with_white_kernel(data):
    X, y, Xs = data
    # sklearn: ConstantKernel * RBF + WhiteKernel; alpha is an extra diagonal on K(X, X) only.
    alpha = 1e-10
    sk = GaussianProcessRegressor(
        C(VARIANCE) * RBF(LENGTHSCALE) + WhiteKernel(NOISE), optimizer=None, alpha=alpha
    ).fit(X, y)
    mean_sk, std_sk = sk.predict(Xs, return_std=True)
    post = gp.condition(SquaredExponential(VARIANCE, LENGTHSCALE), NOISE + alpha, X, y)
    mean, var = post.predict(Xs, include_noise=True)
    # sklearn's predictive variance includes the WhiteKernel level but not alpha.
    np.testing.assert_allclose(mean, mean_sk, atol=1e-6, rtol=0)
    np.testing.assert_allclose(var - alpha, std_sk**2, atol=1e-6, rtol=0)
    assert float(post.log_marginal_likelihood(jnp.asarray(y))) == pytest.approx(
        sk.log_marginal_likelihood_value_, abs=1e-6
    )


def test_predictions_equal_sklearn_with_alpha_noise(data):
    X, y, Xs = data
    sk = GaussianProcessRegressor(C(VARIANCE) * RBF(LENGTHSCALE), optimizer=None, alpha=NOISE).fit(
        X, y
    )
    mean_sk, std_sk = sk.predict(Xs, return_std=True)
    mean, var = gp.condition(SquaredExponential(VARIANCE, LENGTHSCALE), NOISE, X, y).predict(Xs)
    np.testing.assert_allclose(mean, mean_sk, atol=1e-6, rtol=0)
    np.testing.assert_allclose(var, std_sk**2, atol=1e-6, rtol=0)


def test_custom_gradient_matches_autodiff_of_multivariate_normal(data):
    X, y, _ = data
    X, y = jnp.asarray(X), jnp.asarray(y)

    def ours(p):
        k = SquaredExponential(jnp.exp(p[0]), jnp.exp(p[1:4]))
        return gp.log_marginal_likelihood(k, jnp.exp(p[4]), X, y, jitter=0.0)

    def reference(p):
        k = SquaredExponential(jnp.exp(p[0]), jnp.exp(p[1:4]))
        cov = k(X, X) + jnp.exp(p[4]) * jnp.eye(X.shape[0])
        return dist.MultivariateNormal(jnp.zeros(X.shape[0]), cov).log_prob(y)

    p = jnp.array([0.2, -0.3, 0.1, 0.5, -2.0])
    assert float(ours(p)) == pytest.approx(float(reference(p)), rel=1e-12)
    np.testing.assert_allclose(jax.grad(ours)(p), jax.grad(reference)(p), rtol=1e-8)


def test_loo_matches_refitting(data):
    X, y, _ = data
    k = SquaredExponential(VARIANCE, LENGTHSCALE)
    mu, var = gp.condition(k, NOISE, X, y).loo(jnp.asarray(y))
    for i in (0, 17):
        keep = np.arange(len(y)) != i
        m_i, v_i = gp.condition(k, NOISE, X[keep], y[keep]).predict(
            X[i : i + 1], include_noise=True
        )
        assert float(mu[i]) == pytest.approx(float(m_i[0]), abs=1e-8)
        assert float(var[i]) == pytest.approx(float(v_i[0]), abs=1e-8)


def test_nonfinite_rows_are_named(data):
    X, y, _ = data
    X = X.copy()
    X[[3, 11]] = np.nan
    with pytest.raises(ValueError, match=r"X has non-finite .* 2 row\(s\): 3, 11"):
        gp.condition(SquaredExponential(1.0, 1.0), NOISE, X, y)
    y = y.copy()
    y[5] = np.inf
    with pytest.raises(ValueError, match=r"y has non-finite .* 5"):
        gp.check_training_data(data[0], y)


def test_mismatched_shapes_name_both(data):
    X, y, _ = data
    with pytest.raises(ValueError, match=r"X has shape \(60, 3\), y has shape \(59,\)"):
        gp.condition(SquaredExponential(1.0, 1.0), NOISE, X, y[:-1])
    with pytest.raises(ValueError, match=r"X must have shape \(n, d\); got shape \(60,\)"):
        gp.check_training_data(X[:, 0], y)


def test_jitter_escalation_warns_then_errors(rng):
    X = np.repeat(rng.normal(size=(5, 2)), 2, axis=0)  # duplicated inputs, zero noise: singular
    y = rng.normal(size=10)
    k = SquaredExponential(1.0, 1.0)
    with pytest.warns(gp.JitterWarning, match="added jitter"):
        post = gp.condition(k, 0.0, X, y)
    assert float(post.noise_variance) > 0.0
    broken = np.eye(4)
    broken[0, 0] = -1.0  # not PD however much jitter (within bound) is added
    with pytest.raises(ValueError, match="not positive definite even with jitter"):
        gp.cholesky_with_jitter(jnp.asarray(broken))


def test_model_samples_named_sites_and_swaps_priors(data):
    from numpyro import handlers

    X, y, _ = data
    prior = SquaredExponential(dist.LogNormal(0.0, 1.0), 2.0)  # length scale fixed
    tr = handlers.trace(handlers.seed(gp.gp_regression, 0)).get_trace(
        jnp.asarray(X), jnp.asarray(y), kernel_prior=prior, noise_prior=0.1, prefix="a0."
    )
    latent = [n for n, s in tr.items() if s["type"] == "sample" and not s["is_observed"]]
    assert latent == ["a0.variance"]
    assert gp.kernel_sites(gp.default_kernel_prior(3)) == ["variance", "lengthscale"]
