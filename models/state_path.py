"""``TransitionPath``: the distribution of a whole sensor-state path under a learned transition.

A path ``s_{1:T}`` driven by actions ``a_{1:T}`` from ``s_0`` is Markov,

    s_{t+1} ~ N(s_t + f(s_t, a_t), diag(v(s_t, a_t) + min_step_var)),

so drawing it is sequential (each step's predictive is evaluated at the state just drawn), while
its density, given the whole path, factorises over the steps and is evaluated at all of them at
once: ``log p(s_{1:T}) = sum_t log N(s_{t+1}; s_t + f(s_t, a_t), ...)`` with every ``s_t`` known.
That is the same density ``numpyro.contrib.control_flow.scan`` builds step by step, without a
sequential loop in the gradient of a MAP or SVI objective.

``transition`` is any callable pytree ``(state (d_s,), action (d_a,)) -> (delta_mean (d_s,),
delta_var (d_s,))``, such as ``npimitate.models.dynamics.SensorDynamics``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpyro.distributions as dist
from numpyro.distributions import constraints


class TransitionPath(dist.Distribution):
    """States ``(T, d_s)`` after each of ``actions (T, d_a)``, started at ``initial_state (d_s,)``.

    One event of shape ``(T, d_s)``, no batch dimensions. ``min_step_var`` is added to every
    step's predictive variance.
    """

    support = constraints.independent(constraints.real, 2)
    pytree_data_fields = ("initial_state", "actions", "transition", "min_step_var")

    def __init__(
        self,
        initial_state: jax.Array,
        actions: jax.Array,
        transition: Callable,
        min_step_var: float | jax.Array = 0.0,
        *,
        validate_args: bool | None = None,
    ):
        self.initial_state = jnp.asarray(initial_state)
        self.actions = jnp.asarray(actions)
        self.transition = transition
        self.min_step_var = min_step_var
        if self.initial_state.ndim != 1 or self.actions.ndim != 2:
            raise ValueError(
                f"TransitionPath: expected initial_state (d_s,) and actions (T, d_a), got "
                f"{self.initial_state.shape} and {self.actions.shape}"
            )
        event_shape = (self.actions.shape[0], self.initial_state.shape[0])
        super().__init__(batch_shape=(), event_shape=event_shape, validate_args=validate_args)

    def step_distribution(self, previous: jax.Array) -> dist.Normal:
        """The Normal of every step ``(T, d_s)`` given the states before them, ``previous``."""
        delta, var = jax.vmap(self.transition)(previous, self.actions)
        return dist.Normal(previous + delta, jnp.sqrt(var + self.min_step_var))

    def sample(self, key: jax.Array, sample_shape: tuple[int, ...] = ()) -> jax.Array:
        """Paths ``sample_shape + (T, d_s)``, one PRNG key per path."""
        count = math.prod(sample_shape)
        paths = jax.vmap(self._one_path)(jax.random.split(key, count))
        return paths.reshape(tuple(sample_shape) + self.event_shape)

    def _one_path(self, key: jax.Array) -> jax.Array:
        noise = jax.random.normal(key, self.event_shape)

        def step(state, inputs):
            action, eps = inputs
            delta, var = self.transition(state, action)
            nxt = state + delta + jnp.sqrt(var + self.min_step_var) * eps
            return nxt, nxt

        return jax.lax.scan(step, self.initial_state, (self.actions, noise))[1]

    def log_prob(self, value: jax.Array) -> jax.Array:
        """Log density of paths ``(..., T, d_s)``: every step at once."""
        if value.ndim > 2:
            return jax.vmap(self.log_prob)(value.reshape((-1,) + value.shape[-2:])).reshape(
                value.shape[:-2]
            )
        previous = jnp.concatenate([self.initial_state[None], value[:-1]], axis=0)
        return self.step_distribution(previous).log_prob(value).sum()
