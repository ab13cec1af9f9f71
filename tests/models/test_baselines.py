"""Linear policy baseline: recovers a linear map, sites, and the paper's GP-vs-linear contrast."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from numpyro import handlers

from npimitate.inference.policy_fit import fit_linear_policy
from npimitate.models.baselines import design_matrix, linear_policy


def test_recovers_linear_map_with_calibrated_variance(rng):
    S = rng.normal(size=(400, 3))
    W = np.array([[1.0, -0.5], [0.2, 0.3], [0.0, 2.0], [0.5, -1.0]])
    A = design_matrix(S) @ W + 0.1 * rng.normal(size=(400, 2))
    lin = fit_linear_policy(S, A)
    np.testing.assert_allclose(lin.weights, W, atol=0.03)
    np.testing.assert_allclose(lin.noise_variance, [0.01, 0.01], rtol=0.2)
    mean, var = lin.predict(S[:5], include_noise=True)
    assert mean.shape == var.shape == (5, 2)
    assert np.all(var > lin.noise_variance)  # parameter uncertainty adds to the noise


def test_model_sites_and_shapes(rng):
    S = jnp.asarray(rng.normal(size=(10, 3)))
    tr = handlers.trace(handlers.seed(linear_policy, 0)).get_trace(S, action_dim=2)
    assert tr["weights"]["value"].shape == (4, 2)
    assert tr["actions"]["value"].shape == (10, 2)


def test_bad_input_names_rows_and_shapes(rng):
    S, A = rng.normal(size=(10, 3)), rng.normal(size=(9, 2))
    with pytest.raises(ValueError, match=r"states has shape \(10, 3\), actions has shape \(9, 2\)"):
        fit_linear_policy(S, A)
    A = rng.normal(size=(10, 2))
    A[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"actions has non-finite .* 4"):
        fit_linear_policy(S, A)
