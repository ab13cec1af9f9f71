"""GP policy: every kernel fits and predicts, swapping a prior is one argument, model sites."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
import pytest
from numpyro import handlers

from npimitate.inference.policy_fit import fit_gp_policy, fit_linear_policy, holdout_mse
from npimitate.models import kernels as K
from npimitate.models.gp_policy import gp_policy


def histories(rng, steps=60):
    """Two small synthetic histories: state (z1, z2, cop) -> next latent posture."""
    S, A = [], []
    phase = np.pi * np.arange(steps) / steps
    for m in (0.0, 1.0):
        cop = 0.35 * m * np.sin(phase) ** 2 + 0.08 * np.sin(6 * phase)
        act = np.stack([1.5 * np.cos(phase), 0.8 * np.sin(phase)], 1)
        act = act + np.stack([-0.5 * np.tanh(5 * cop), 0.9 * np.sin(4 * phase) * cop], 1)
        z = np.vstack([act[:1], act[:-1]])
        S.append(np.column_stack([z, cop]))
        A.append(act + 0.01 * rng.normal(size=act.shape))
    return np.vstack(S), np.vstack(A)


def ls_prior(d=3):
    return dist.LogNormal(jnp.zeros(d), 1.0).to_event(1)


KERNEL_PRIORS = {
    "se": K.SquaredExponential(dist.LogNormal(0.0, 1.0), ls_prior()),
    "matern32": K.Matern32(dist.LogNormal(0.0, 1.0), ls_prior()),
    "matern52": K.Matern52(dist.LogNormal(0.0, 1.0), ls_prior()),
    "rq": K.RationalQuadratic(dist.LogNormal(0.0, 1.0), ls_prior(), dist.LogNormal(0.0, 1.0)),
    "se+white": K.SquaredExponential(dist.LogNormal(0.0, 1.0), ls_prior())
    + K.White(dist.LogNormal(-4.0, 1.0)),
    "se*const": K.SquaredExponential(1.0, ls_prior()) * K.Constant(dist.LogNormal(0.0, 1.0)),
}


@pytest.mark.parametrize("name", list(KERNEL_PRIORS))
def test_every_kernel_fits_and_predicts(name, rng):
    S, A = histories(rng)
    test = np.arange(2, len(S), 5)
    train = np.setdiff1d(np.arange(len(S)), test)
    fit = fit_gp_policy(
        S[train],
        A[train],
        rng_key=jax.random.PRNGKey(0),
        kernel_prior=KERNEL_PRIORS[name],
        restarts=2,
        max_iter=100,
    )
    mean, var = fit.predict(S[test])
    assert mean.shape == var.shape == (len(test), 2)
    assert np.all(np.isfinite(mean)) and np.all(var >= 0)
    gp_mse = holdout_mse(fit.predict, S[test], A[test])
    lin_mse = holdout_mse(fit_linear_policy(S[train], A[train]).predict, S[test], A[test])
    assert gp_mse < 0.5 * lin_mse, (gp_mse, lin_mse)


def test_fixed_noise_is_one_argument(rng):
    S, A = histories(rng, steps=30)
    fit = fit_gp_policy(S, A, rng_key=jax.random.PRNGKey(0), noise_prior=0.05, restarts=1)
    assert "noise_variance" not in fit.hyperparameters[0]
    assert float(fit.posteriors[0].noise_variance) == pytest.approx(0.05, rel=1e-6)


def test_model_has_one_gp_per_action_dimension(rng):
    S = jnp.asarray(rng.normal(size=(8, 3)))
    tr = handlers.trace(handlers.seed(gp_policy, 0)).get_trace(S, action_dim=2)
    names = [n for n, s in tr.items() if s["type"] == "sample"]
    assert names == [
        "a0.variance",
        "a0.lengthscale",
        "a0.noise_variance",
        "a0.y",
        "a1.variance",
        "a1.lengthscale",
        "a1.noise_variance",
        "a1.y",
    ]
    assert tr["a0.lengthscale"]["value"].shape == (3,)
    with pytest.raises(ValueError, match="needs actions"):
        gp_policy(S)


def test_posture_prior_mean_is_the_states_posture_and_bad_choices_are_named():
    from npimitate.models.gp_policy import policy_prior_mean

    states = np.array([[0.5, -1.0, 0.2, 0.0], [1.5, 2.0, -0.3, 1.0]])
    np.testing.assert_array_equal(policy_prior_mean(states, "posture", 2), states[:, :2])
    np.testing.assert_array_equal(policy_prior_mean(states, "zero", 2), np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"prior_mean: expected one of \('zero', 'posture'\)"):
        policy_prior_mean(states, "linear", 2)
    with pytest.raises(ValueError, match=r"fewer columns than the 5 action dimensions"):
        policy_prior_mean(states, "posture", 5)
    with pytest.raises(ValueError, match=r"states: expected shape \(n, d_s\), got \(4,\)"):
        policy_prior_mean(states[0], "posture", 2)
