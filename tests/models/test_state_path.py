"""``TransitionPath`` against the step-by-step density and the linear-Gaussian closed form."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from numpyro import handlers
from scipy.stats import norm

from npimitate.models.pytree import pytree_dataclass
from npimitate.models.state_path import TransitionPath

T, D_S, D_A = 5, 3, 2


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Linear:
    """delta = A s + B a, with a variance that grows with the state's size."""

    A: jax.Array
    B: jax.Array
    var: jax.Array

    def __call__(self, state, action):
        return self.A @ state + self.B @ action, self.var * (1.0 + state**2)


def _path(seed=0, scale=0.05):
    rng = np.random.default_rng(seed)
    transition = Linear(
        jnp.asarray(0.2 * rng.normal(size=(D_S, D_S))),
        jnp.asarray(0.5 * rng.normal(size=(D_S, D_A))),
        jnp.full(D_S, scale),
    )
    return transition, rng.normal(size=D_S), rng.normal(size=(T, D_A))


def test_log_prob_is_the_sum_of_the_steps_taken_one_at_a_time():
    transition, s0, actions = _path()
    states = np.random.default_rng(1).normal(size=(T, D_S))
    expected, previous = 0.0, s0
    for t in range(T):
        delta, var = (np.asarray(v) for v in transition(jnp.asarray(previous), actions[t]))
        expected += norm.logpdf(states[t], previous + delta, np.sqrt(var + 1e-3)).sum()
        previous = states[t]
    path = TransitionPath(s0, actions, transition, 1e-3)
    np.testing.assert_allclose(path.log_prob(jnp.asarray(states)), expected, rtol=1e-10)
    batch = jnp.stack([jnp.asarray(states), jnp.asarray(states) + 0.1])
    assert path.log_prob(batch).shape == (2,)
    np.testing.assert_allclose(path.log_prob(batch)[0], expected, rtol=1e-10)


def test_draws_have_the_linear_gaussian_mean_and_covariance():
    """Constant variance: s_{t+1} = (I + A) s_t + B a_t + noise, so the mean and covariance of
    every step follow in closed form."""
    rng = np.random.default_rng(2)
    A, B = 0.2 * rng.normal(size=(D_S, D_S)), 0.5 * rng.normal(size=(D_S, D_A))
    s0, actions, var = rng.normal(size=D_S), rng.normal(size=(T, D_A)), 0.04

    def constant(state, action):
        return jnp.asarray(A) @ state + jnp.asarray(B) @ action, jnp.full(D_S, var)

    path = TransitionPath(s0, actions, constant)
    draws = np.asarray(path.sample(jax.random.PRNGKey(0), (20000,)))
    assert draws.shape == (20000, T, D_S)
    mean, cov, step = s0, np.zeros((D_S, D_S)), np.eye(D_S) + A
    for t in range(T):
        mean = step @ mean + B @ actions[t]
        cov = step @ cov @ step.T + var * np.eye(D_S)
        np.testing.assert_allclose(draws[:, t].mean(0), mean, atol=4 * np.sqrt(cov.max() / 2e4))
        np.testing.assert_allclose(np.cov(draws[:, t].T), cov, atol=0.1 * cov.max())


def test_a_model_site_traces_as_one_path_of_t_steps():
    transition, s0, actions = _path()

    def model():
        import numpyro

        numpyro.sample("states", TransitionPath(s0, actions, transition))

    site = handlers.trace(handlers.seed(model, 0)).get_trace()["states"]
    assert site["value"].shape == (T, D_S)
    assert site["fn"].event_shape == (T, D_S) and site["fn"].batch_shape == ()
