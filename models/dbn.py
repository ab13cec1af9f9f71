"""The planning dynamic Bayesian network (section II-C, eq. 1 and 3) as one NumPyro model.

Over t = 1..T:

* imitation prior ``a_t ~ N(e_t, sigma_e^2)`` ties the latent action to the teacher path ``e_t``;
* the learned transition ``s_{t+1} = s_t + f(s_t, a_t)`` is rolled forward with ``lax.scan``,
  propagating the predictive mean;
* constraint targets ``c_t = 0`` are observed through a highly peaked likelihood on the dynamics
  sensors (COP, pitch rate): ``c_t ~ N(h(s_{t+1}), sigma_c^2 + v_t)`` where ``v_t`` is the
  transition's predictive variance of those sensors, so that steps the model is unsure about
  constrain the plan less (the product over t is eq. 1);
* optional extra objective ``P(c' | s)``: the final latent posture observed at the teacher's
  final posture ``e_T`` with scale ``sigma_final``;
* optional smoothness objective: the plan's departure from the teacher,
  ``d_t = a_t - e_t``, changes by ``d_t - d_{t-1} ~ N(0, sigma_smooth^2)`` per step (a Gaussian
  random walk observed at zero). Eq. 3 alone ties each a_t to e_t independently, so nothing stops
  the MAP plan from jumping between neighbouring steps where the constraints pull them apart;
  servos cannot follow such jumps, and a policy learned from the plan cannot reproduce them. The
  walk starts where the robot stands: ``d_{-1} = z_0 - e_0`` with ``z_0`` the posture part of
  ``initial_state``, so the first step scores the jump ``a_0 - z_0`` from the start posture.

The MAP of ``actions`` under this model is eq. 3, ``argmax_a P(a_{1:T} | e_{1:T}, c_{1:T})``.

``state_space_dbn`` is the same network with the states as latent sample sites drawn from the
transition's predictive distribution, the constraints observed on them (its MAP is the joint MAP
of actions and states). The planner runs either (``PlannerConfig.plan_model``); the state-space
network is its default.

``transition`` is any callable pytree ``(state (d_s,), action (d_a,)) -> (delta_mean (d_s,),
delta_var (d_s,))`` such as ``npimitate.models.dynamics.SensorDynamics``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist

from npimitate.models.state_path import TransitionPath

# Indices of (cop, pitch_rate) in the state (z_1 .. z_d, cop, pitch_rate): its last two.
DEFAULT_CONSTRAINED = (-2, -1)


def rollout_mean(transition: Callable, initial_state: jax.Array, actions: jax.Array):
    """Propagate the mean through the transition.

    Args:
        initial_state: ``(d_s,)`` state before the first action.
        actions: ``(T, d_a)``.

    Returns:
        ``(states (T, d_s), step_var (T, d_s))``: ``states[t]`` is the predicted state after
        ``actions[t]``; ``step_var[t]`` the one-step predictive variance of that transition.
    """

    def step(state, action):
        delta, var = transition(state, action)
        nxt = state + delta
        return nxt, (nxt, var)

    _, (states, step_var) = jax.lax.scan(step, initial_state, actions)
    return states, step_var


def rollout_gain(transition: Callable, initial_state: jax.Array, actions: jax.Array) -> jax.Array:
    """How strongly the learned mean dynamics amplify a perturbation of the state, per step.

    Returns ``(T,)``: the spectral radius of the Jacobian ``d s_{t+1} / d s_t`` of the mean
    transition ``s + delta(s, a_t)``, at each state of the mean rollout of ``actions (T, d_a)``.
    Above 1, the model lets a small error grow at that step. The sum of their logarithms bounds
    how steep the planning DBN's log density is in the early actions: where it is large, the
    posterior over plans is badly conditioned (its curvature spans many orders of magnitude).
    """
    states, _ = rollout_mean(transition, initial_state, actions)
    previous = jnp.concatenate([jnp.asarray(initial_state)[None], states[:-1]], axis=0)

    def step_map(state, action):
        return state + transition(state, action)[0]

    jacobians = jax.vmap(jax.jacfwd(step_map, argnums=0))(previous, jnp.asarray(actions))
    return jnp.max(jnp.abs(jnp.linalg.eigvals(jacobians)), axis=-1)


def planning_dbn(
    teacher: jax.Array,
    initial_state: jax.Array,
    transition: Callable,
    *,
    sigma_e: float | jax.Array = 0.1,
    sigma_c: float | jax.Array = (0.02, 0.02),
    constrained: Sequence[int] = DEFAULT_CONSTRAINED,
    constraint_targets: jax.Array | None = None,
    sigma_final: float | None = None,
    sigma_smooth: float | jax.Array | None = None,
    final_dims: int | None = None,
    use_model_variance: bool = True,
) -> None:
    """The planning DBN: sites ``actions (T, d_a)``, ``constraints (T, k)``, ``final_pose``.

    Args:
        teacher: ``(T, d_a)`` teacher path e_{1:T} in latent posture space.
        initial_state: ``(d_s,)`` state before the first action.
        transition: learned dynamics, see the module docstring.
        sigma_e: imitation prior scale, scalar or ``(d_a,)``.
        sigma_c: constraint likelihood scale, scalar or ``(k,)`` for the ``k`` constrained sensors;
            small values make the likelihood highly peaked.
        constrained: indices of the state entries observed as constraints (default COP, pitch rate).
        constraint_targets: ``(T, k)`` targets c_t, default zeros (upright, centred pressure).
        sigma_final: scale of the extra objective "final posture near e_T"; ``None`` leaves it out.
        sigma_smooth: per-step scale of changes in the plan's departure from the teacher, scalar
            or ``(d_a,)``; ``None`` leaves the smoothness objective out.
        final_dims: the leading latent coordinates the final-pose objective observes (default
            all ``d_a``); an axis the teacher holds still, such as an added lean, is no part of
            the pose it ends in.
        use_model_variance: penalise the transition's predictive variance on the constrained
            sensors (the expected constraint log-likelihood), so plans stay where the model knows.

    Deterministic sites: ``state_mean (T, d_s)``, ``state_step_var (T, d_s)``.
    """
    teacher, initial_state, idx, constraint_targets = _checked_inputs(
        teacher, initial_state, constrained, constraint_targets
    )
    actions = numpyro.sample("actions", dist.Normal(teacher, sigma_e).to_event(2))
    states, step_var = rollout_mean(transition, initial_state, actions)
    numpyro.deterministic("state_mean", states)
    numpyro.deterministic("state_step_var", step_var)

    scale2 = _observe_constraints(states, idx, sigma_c, constraint_targets)
    if use_model_variance:
        # Expected constraint log-likelihood under the model's predictive distribution,
        # E[log N(c | s, sigma_c^2)] = log N(c | mean, sigma_c^2) - var / (2 sigma_c^2): plans
        # where the learned dynamics are unsure cost more. (Adding the variance to the likelihood's
        # scale instead would reward uncertainty wherever the predicted COP is off target, and the
        # MAP plan would run off the explored region, where the model is wrong.)
        numpyro.factor("model_uncertainty", -0.5 * jnp.sum(step_var[:, idx] / scale2))
    _extra_objectives(
        actions, states, teacher, initial_state, sigma_final, sigma_smooth, final_dims
    )


def state_space_dbn(
    teacher: jax.Array,
    initial_state: jax.Array,
    transition: Callable,
    *,
    sigma_e: float | jax.Array = 0.1,
    sigma_c: float | jax.Array = (0.02, 0.02),
    constrained: Sequence[int] = DEFAULT_CONSTRAINED,
    constraint_targets: jax.Array | None = None,
    sigma_final: float | None = None,
    sigma_smooth: float | jax.Array | None = None,
    final_dims: int | None = None,
    min_step_var: float = 1e-6,
) -> None:
    """The planning DBN with the sensor states as latent variables: sites ``actions (T, d_a)``,
    ``states (T, d_s)``, ``constraints (T, k)``, ``final_pose``, ``smoothness``.

    Each state is drawn from the learned transition's predictive distribution,
    ``s_{t+1} ~ N(s_t + f(s_t, a_t), diag(v(s_t, a_t) + min_step_var))``: ``states`` is one site
    of ``T`` steps, a ``TransitionPath`` (drawn step by step, scored at every step at once), and the
    constraint targets are observed on the states themselves: the model's uncertainty enters as
    transition noise, where ``planning_dbn`` rolls the mean forward and penalises the variance.
    The MAP is the joint MAP of the actions and the states. Arguments as ``planning_dbn``;
    ``min_step_var`` floors the transition variance, so that a near-deterministic model does not
    make the joint density arbitrarily steep.
    """
    teacher, initial_state, idx, constraint_targets = _checked_inputs(
        teacher, initial_state, constrained, constraint_targets
    )
    actions = numpyro.sample("actions", dist.Normal(teacher, sigma_e).to_event(2))
    states = numpyro.sample(
        "states", TransitionPath(initial_state, actions, transition, min_step_var)
    )
    _observe_constraints(states, idx, sigma_c, constraint_targets)
    _extra_objectives(
        actions, states, teacher, initial_state, sigma_final, sigma_smooth, final_dims
    )


def _checked_inputs(teacher, initial_state, constrained, constraint_targets):
    teacher = jnp.asarray(teacher)
    if teacher.ndim != 2:
        raise ValueError(f"teacher must have shape (T, d_a), got {tuple(teacher.shape)}")
    initial_state = jnp.asarray(initial_state)
    if initial_state.ndim != 1:
        raise ValueError(f"initial_state must have shape (d_s,), got {tuple(initial_state.shape)}")
    idx = jnp.asarray(tuple(constrained))
    T = teacher.shape[0]
    if constraint_targets is None:
        constraint_targets = jnp.zeros((T, idx.shape[0]))
    elif jnp.shape(constraint_targets) != (T, idx.shape[0]):
        raise ValueError(
            f"constraint_targets must have shape {(T, idx.shape[0])}, "
            f"got {tuple(jnp.shape(constraint_targets))}"
        )
    return teacher, initial_state, idx, constraint_targets


def _observe_constraints(states, idx, sigma_c, constraint_targets) -> jax.Array:
    """The constraint targets observed on ``states[:, idx]``; returns the squared scales."""
    scale2 = jnp.square(jnp.broadcast_to(jnp.asarray(sigma_c), (idx.shape[0],)))
    numpyro.sample(
        "constraints",
        dist.Normal(states[:, idx], jnp.sqrt(scale2)).to_event(2),
        obs=constraint_targets,
    )
    return scale2


def _extra_objectives(
    actions, states, teacher, initial_state, sigma_final, sigma_smooth, final_dims=None
):
    """The optional smoothness and final-pose likelihood terms (module docstring)."""
    T, d_a = teacher.shape
    if sigma_smooth is not None:
        departure = actions - teacher
        # the departure before the first action: where the robot stands, against e_0
        before = (initial_state[:d_a] - teacher[0])[None]
        numpyro.sample(
            "smoothness",
            dist.Normal(jnp.diff(departure, axis=0, prepend=before), sigma_smooth).to_event(2),
            obs=jnp.zeros((T, d_a)),
        )
    if sigma_final is not None:
        k = d_a if final_dims is None else int(final_dims)
        scale = jnp.broadcast_to(jnp.asarray(sigma_final), (d_a,))[:k]
        numpyro.sample(
            "final_pose",
            dist.Normal(states[-1, :k], scale).to_event(1),
            obs=teacher[-1, :k],
        )


def sample_paths(
    transition: Callable,
    initial_state: jax.Array,
    actions: jax.Array,
    rng_key: jax.Array,
    num_paths: int,
) -> jax.Array:
    """Sample state paths from the learned transition, drawing each step from its predictive.

    Unlike ``rollout_mean`` this carries the uncertainty forward (each step's Gaussian predictive is
    evaluated at the sampled state), giving the predictive band of a plan.

    Args:
        initial_state: ``(d_s,)``; actions: ``(T, d_a)``; rng_key: a JAX PRNG key.

    Returns:
        ``(num_paths, T, d_s)`` sampled states after each action.
    """

    return TransitionPath(initial_state, actions, transition).sample(rng_key, (num_paths,))
