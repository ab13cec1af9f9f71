"""The sparse-GP sensor-dynamics model: exact-GP agreement, recovery of a known transition."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from npimitate.inference.planning import PlannerConfig, fit_sensor_dynamics
from npimitate.models.dynamics import (
    DYNAMICS_KERNELS,
    condition_sensor_dynamics,
    linear_prior_mean,
)


def _linear_data(rng, n):
    """delta = 0.3 (a - z) for the posture, and damped sensors driven by the action."""
    X = rng.normal(size=(n, 6))
    Y = np.column_stack([
        0.3 * (X[:, 4] - X[:, 0]), 0.3 * (X[:, 5] - X[:, 1]),
        0.2 * X[:, 4] - 0.5 * X[:, 2], -0.4 * X[:, 3] + 0.1 * X[:, 5],
    ]) + 0.01 * rng.normal(size=(n, 4))  # fmt: skip
    return X, Y


def _unscaled(X, Y, inducing, var, ls, noise, **options):
    """``condition_sensor_dynamics`` on data already in standardised units."""
    return condition_sensor_dynamics(
        X, Y, jnp.asarray(inducing), variance=var, lengthscale=ls, noise=noise,
        x_mean=jnp.zeros(6), x_scale=jnp.ones(6), y_mean=jnp.zeros(4), y_scale=jnp.ones(4),
        **options,
    )  # fmt: skip


@pytest.mark.parametrize("kernel", sorted(DYNAMICS_KERNELS))
def test_dtc_with_all_points_inducing_is_the_exact_gp(rng, kernel):
    X, Y = _linear_data(rng, 40)
    var, ls, noise = jnp.array([1.0, 0.5, 0.8, 1.2]), 1.5 * jnp.ones((4, 6)), 0.01 * jnp.ones(4)
    model = _unscaled(X, Y, np.arange(40), var, ls, noise, kernel=kernel)
    Xs = rng.normal(size=(7, 6))
    mean, latent_var = model.predict(Xs, include_noise=False)
    for j in range(4):
        k = DYNAMICS_KERNELS[kernel](var[j], ls[j])
        K = np.asarray(k(X, X)) + float(noise[j]) * np.eye(40)
        ks = np.asarray(k(Xs, X))
        np.testing.assert_allclose(mean[:, j], ks @ np.linalg.solve(K, Y[:, j]), atol=1e-5)
        exact = float(var[j]) - np.einsum("ij,ji->i", ks, np.linalg.solve(K, ks.T))
        np.testing.assert_allclose(latent_var[:, j], exact, atol=1e-5)


@pytest.mark.parametrize("kernel", ["se", "matern52"])
def test_fitted_model_recovers_a_linear_transition_and_grows_uncertain_away_from_data(rng, kernel):
    X, Y = _linear_data(rng, 300)
    priors = PlannerConfig(dynamics_kernel=kernel).dynamics_priors()
    model, hyper = fit_sensor_dynamics(
        X, Y, jax.random.PRNGKey(0), inducing_size=48, hyper_size=200, restarts=1,
        num_steps=120, learning_rate=0.05, **priors,
    )  # fmt: skip
    assert model.kernel == kernel
    near, _ = _linear_data(rng, 50)
    truth = _linear_data(np.random.default_rng(1), 1)  # only for the shape
    assert truth[0].shape == (1, 6)
    mean, var = model.predict(near)
    expected = np.column_stack([
        0.3 * (near[:, 4] - near[:, 0]), 0.3 * (near[:, 5] - near[:, 1]),
        0.2 * near[:, 4] - 0.5 * near[:, 2], -0.4 * near[:, 3] + 0.1 * near[:, 5],
    ])  # fmt: skip
    rmse = np.sqrt(np.mean((np.asarray(mean) - expected) ** 2, axis=0))
    assert np.all(rmse < 0.1 * expected.std(0)), rmse
    far = near + 8.0  # far outside the unit-normal inputs
    _, var_far = model.predict(far)
    assert np.all(np.median(var_far, 0) > 10 * np.median(var, 0))
    step_mean, step_var = model(jnp.zeros(4), jnp.zeros(2))
    assert step_mean.shape == step_var.shape == (4,)
    assert set(hyper) == {"variance", "lengthscale", "noise"}


def test_bad_shapes_are_value_errors(rng):
    X, Y = _linear_data(rng, 20)
    with pytest.raises(ValueError, match="deltas"):
        condition_sensor_dynamics(
            X, Y[:, 0], jnp.arange(5), variance=jnp.ones(4), lengthscale=jnp.ones((4, 6)),
            noise=jnp.ones(4), x_mean=0.0, x_scale=1.0, y_mean=0.0, y_scale=1.0,
        )  # fmt: skip
    with pytest.raises(ValueError, match="inducing_size"):
        fit_sensor_dynamics(X, Y, jax.random.PRNGKey(0), inducing_size=30)


def test_planner_config_names_the_dynamics_kernels_and_checks_priors():
    with pytest.raises(ValueError, match="matern32"):
        PlannerConfig(dynamics_kernel="periodic")
    with pytest.raises(ValueError, match="dynamics_noise_prior"):
        PlannerConfig(dynamics_noise_prior=(-3.0, 0.0))
    quick = PlannerConfig.quick(dynamics_kernel="matern32", dynamics_lengthscale_prior=(0.5, 0.3))
    priors = quick.dynamics_priors()
    assert priors["kernel"] == "matern32"
    assert float(priors["lengthscale_prior"].loc) == 0.5
    assert quick.max_trials == PlannerConfig.quick().max_trials
    assert priors["prior_mean"] == "zero"
    with pytest.raises(ValueError, match="dynamics_prior_mean"):
        PlannerConfig(dynamics_prior_mean="quadratic")


def test_linear_prior_mean_recovers_an_affine_map(rng):
    x = rng.normal(size=(50, 6))
    W = rng.normal(size=(7, 4))
    y = x @ W[:-1] + W[-1]
    np.testing.assert_allclose(linear_prior_mean(jnp.asarray(x), jnp.asarray(y)), W, atol=1e-4)
    with pytest.raises(ValueError, match="y must have shape"):
        linear_prior_mean(jnp.asarray(x), jnp.asarray(y[:, 0]))


def test_with_a_linear_prior_mean_the_model_extrapolates_the_linear_transition(rng):
    X, Y = _linear_data(rng, 300)
    truth = lambda x: np.column_stack([  # noqa: E731
        0.3 * (x[:, 4] - x[:, 0]), 0.3 * (x[:, 5] - x[:, 1]),
        0.2 * x[:, 4] - 0.5 * x[:, 2], -0.4 * x[:, 3] + 0.1 * x[:, 5],
    ])  # fmt: skip
    far = _linear_data(rng, 50)[0] + 4.0  # beyond the data, where the zero-mean GP reverts
    errors = {}
    for prior_mean in ("zero", "linear"):
        model, _ = fit_sensor_dynamics(
            X, Y, jax.random.PRNGKey(0), inducing_size=48, hyper_size=200, restarts=1,
            num_steps=120, prior_mean=prior_mean,
        )  # fmt: skip
        mean, _ = model.predict(far)
        errors[prior_mean] = np.sqrt(np.mean((np.asarray(mean) - truth(far)) ** 2))
    assert errors["linear"] < 0.05 * truth(far).std() < errors["zero"], errors
    with pytest.raises(ValueError, match="prior_mean"):
        fit_sensor_dynamics(X, Y, jax.random.PRNGKey(0), inducing_size=30, prior_mean="cubic")


@pytest.mark.parametrize("approximation", ["vfe", "fitc"])
def test_vfe_and_fitc_predict_as_the_sparse_gp_module_does(rng, approximation):
    """With fewer inducing inputs than training pairs, each approximation's predictions are those
    of ``models.sparse_gp`` (Titsias' VFE, Snelson and Ghahramani's FITC) for the same data."""
    from npimitate.models.sparse_gp import condition_sparse

    X, Y = _linear_data(rng, 40)
    var, ls, noise = jnp.array([1.0, 0.5, 0.8, 1.2]), 1.5 * jnp.ones((4, 6)), 0.05 * jnp.ones(4)
    inducing = np.arange(0, 40, 4)
    model = _unscaled(X, Y, inducing, var, ls, noise, approximation=approximation)
    Xs = rng.normal(size=(7, 6))
    mean, latent_var = model.predict(Xs, include_noise=False)
    for j in range(4):
        k = DYNAMICS_KERNELS["se"](var[j], ls[j])
        reference = condition_sparse(
            k, noise[j], X, Y[:, j], X[inducing], method=approximation, jitter=1e-6 * var[j]
        )
        ref_mean, ref_var = reference.predict(Xs)
        np.testing.assert_allclose(mean[:, j], ref_mean, atol=1e-6)
        np.testing.assert_allclose(latent_var[:, j], ref_var, atol=1e-6)
    dtc_mean, _ = _unscaled(X, Y, inducing, var, ls, noise).predict(Xs, include_noise=False)
    if approximation == "vfe":  # VFE changes the evidence, not the predictions
        np.testing.assert_allclose(mean, dtc_mean, atol=1e-10)
    else:
        assert not np.allclose(mean, dtc_mean, atol=1e-6)


@pytest.mark.parametrize("approximation", ["vfe", "fitc"])
def test_the_evidence_of_each_approximation_is_the_sparse_gp_modules(rng, approximation):
    """The likelihood terms of ``sensor_dynamics_model`` (its ``deltas`` site and VFE's trace
    factor) equal ``models.sparse_gp.sparse_log_likelihood`` summed over the outputs."""
    from numpyro import handlers

    from npimitate.models.dynamics import sensor_dynamics_model
    from npimitate.models.sparse_gp import sparse_log_likelihood

    X, Y = _linear_data(rng, 40)
    inducing = X[::4]
    params = {"variance": jnp.array([1.0, 0.5, 0.8, 1.2]), "noise": 0.05 * jnp.ones(4),
              "lengthscale": 1.5 * jnp.ones((4, 6))}  # fmt: skip
    model = handlers.substitute(sensor_dynamics_model, data=params)
    trace = handlers.trace(handlers.seed(model, 0)).get_trace(
        jnp.asarray(X), jnp.asarray(inducing), jnp.asarray(Y), approximation=approximation
    )
    terms = [name for name in ("deltas", "vfe_trace") if name in trace]
    value = sum(float(trace[n]["fn"].log_prob(trace[n]["value"]).sum()) for n in terms)
    expected = 0.0
    for j in range(4):
        var = params["variance"][j]
        k = DYNAMICS_KERNELS["se"](var, params["lengthscale"][j])
        expected += float(sparse_log_likelihood(
            k, params["noise"][j], X, Y[:, j], inducing, method=approximation, jitter=1e-6 * var
        ))  # fmt: skip
    assert value == pytest.approx(expected, rel=1e-8)


def test_an_unknown_approximation_is_named():
    with pytest.raises(ValueError, match="dynamics_approximation"):
        PlannerConfig(dynamics_approximation="sor")
