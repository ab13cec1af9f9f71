"""The paper's baseline policy: (Bayesian) linear least squares, ``a = W^T [s, 1] + noise``.

Section IV compares the GP policy against a linear least-squares fit (hold-out MSE 0.339 vs the
GP's 0.023). Here the weights get a Gaussian prior, so the baseline also has a predictive
variance; with a broad prior its mean is the ordinary least-squares fit. The closed-form
posterior is ``npimitate.inference.policy_fit.fit_linear_policy``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist


def design_matrix(states) -> np.ndarray:
    """``[states, 1]``: ``states: (n, d_s)`` -> ``(n, d_s + 1)`` (a bias column last)."""
    s = np.asarray(states, dtype=float)
    return np.concatenate([s, np.ones((s.shape[0], 1))], axis=1)


def linear_policy(
    states: jax.Array,
    actions: jax.Array | None = None,
    *,
    action_dim: int | None = None,
    weight_scale: float = 10.0,
    noise_prior: dist.Distribution | None = None,
) -> None:
    """NumPyro model: ``W ~ N(0, weight_scale^2)``, ``actions ~ N([s, 1] W, sigma^2)`` per dim.

    Args:
        states: ``(n, d_s)``; actions: ``(n, d_a)`` or None (then ``action_dim``).
        weight_scale: prior standard deviation of every weight (broad: least squares).
        noise_prior: prior of the noise variance (default ``LogNormal(log 0.1, 2)``).

    Sites: ``"weights" (d_s + 1, d_a)``, ``"noise_variance" (d_a,)``, observed ``"actions"``.
    """
    d_a = actions.shape[1] if actions is not None else action_dim
    noise_prior = dist.LogNormal(jnp.log(0.1), 2.0) if noise_prior is None else noise_prior
    Phi = jnp.concatenate([states, jnp.ones((states.shape[0], 1), states.dtype)], axis=1)
    W = numpyro.sample(
        "weights", dist.Normal(jnp.zeros((Phi.shape[1], d_a)), weight_scale).to_event(2)
    )
    noise = numpyro.sample("noise_variance", noise_prior.expand([d_a]).to_event(1))
    numpyro.sample("actions", dist.Normal(Phi @ W, jnp.sqrt(noise)).to_event(2), obs=actions)
