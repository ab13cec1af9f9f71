"""The planning DBN against closed-form answers (linear transition, Gaussian terms)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from numpyro import handlers

from npimitate.inference.map import map_estimate
from npimitate.inference.svi import elbo_trend, fit_plan_posterior, plan_inference_data
from npimitate.models.dbn import (
    planning_dbn,
    rollout_gain,
    rollout_mean,
    sample_paths,
    state_space_dbn,
)
from npimitate.models.pytree import pytree_dataclass

T, D_S, D_A = 6, 4, 2
# a decaying step so Adam settles on the optimum instead of hovering around it
OPTIMIZER = optax.adam(optax.exponential_decay(0.05, 1000, 0.1))


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class LinearTransition:
    """delta = A s + B a with a constant predictive variance."""

    A: jax.Array
    B: jax.Array
    var: jax.Array

    def __call__(self, state, action):
        return self.A @ state + self.B @ action, self.var


def _system(seed=0, var=0.0):
    rng = np.random.default_rng(seed)
    A = 0.1 * rng.normal(size=(D_S, D_S))
    B = 0.5 * rng.normal(size=(D_S, D_A))
    s0 = rng.normal(size=D_S)
    teacher = np.cumsum(0.3 * rng.normal(size=(T, D_A)), axis=0)
    return LinearTransition(jnp.asarray(A), jnp.asarray(B), jnp.full(D_S, var)), s0, teacher


def _closed_form(
    transition, s0, teacher, sigma_e, sigma_c2, constrained=(2, 3), sigma_s2=None, *,
    covariance=False,
):  # fmt: skip
    """States are affine in the stacked actions: s = G a + g; the MAP solves a linear system.
    ``covariance``: also return the posterior covariance of the stacked actions."""
    A = np.asarray(transition.A)
    B = np.asarray(transition.B)
    step = np.eye(D_S) + A
    G = np.zeros((T, D_S, T * D_A))
    g = np.zeros((T, D_S))
    s_lin, s_aff = np.zeros((D_S, T * D_A)), s0.copy()
    for t in range(T):
        s_lin = step @ s_lin
        s_lin[:, t * D_A : (t + 1) * D_A] += B
        s_aff = step @ s_aff
        G[t], g[t] = s_lin, s_aff
    Gc = G[:, list(constrained)].reshape(-1, T * D_A)
    gc = g[:, list(constrained)].reshape(-1)
    precision = np.eye(T * D_A) / sigma_e**2 + Gc.T @ Gc / sigma_c2
    rhs = teacher.reshape(-1) / sigma_e**2 - Gc.T @ gc / sigma_c2
    if sigma_s2 is not None:
        # Random walk on the departure d = a - e from d_{-1} = z_0 - e_0 (z_0: the posture part
        # of s0): |D (a - e) - c|^2 / sigma_s2, D the step difference with d_0 - d_{-1} first.
        D = np.kron(np.eye(T) - np.eye(T, k=-1), np.eye(D_A))
        c = np.zeros(T * D_A)
        c[:D_A] = s0[:D_A] - teacher[0]
        precision = precision + D.T @ D / sigma_s2
        rhs = rhs + D.T @ (D @ teacher.reshape(-1) + c) / sigma_s2
    mean = np.linalg.solve(precision, rhs).reshape(T, D_A)
    return (mean, np.linalg.inv(precision)) if covariance else mean


def _map(transition, s0, teacher, **kwargs):
    fit = map_estimate(
        planning_dbn, jax.random.PRNGKey(0), jnp.asarray(teacher), jnp.asarray(s0), transition,
        restarts=2, num_steps=3000, optimizer=OPTIMIZER,
        init_values={"actions": jnp.asarray(teacher)}, **kwargs,
    )  # fmt: skip
    return fit.params["actions"]


def test_map_with_linear_transition_matches_closed_form():
    transition, s0, teacher = _system()
    found = _map(transition, s0, teacher, sigma_e=0.5, sigma_c=0.2)
    expected = _closed_form(transition, s0, teacher, 0.5, 0.2**2)
    # the peaked constraint must have pulled the plan well away from the teacher
    assert np.abs(expected - teacher).max() > 0.1
    np.testing.assert_allclose(found, expected, atol=2e-4)


def test_smoothness_objective_matches_closed_form_and_smooths_the_departure():
    transition, s0, teacher = _system()
    found = _map(transition, s0, teacher, sigma_e=0.5, sigma_c=0.2, sigma_smooth=0.05)
    expected = _closed_form(transition, s0, teacher, 0.5, 0.2**2, sigma_s2=0.05**2)
    np.testing.assert_allclose(found, expected, atol=2e-4)
    rough = _closed_form(transition, s0, teacher, 0.5, 0.2**2)
    jump = lambda plan: np.abs(np.diff(plan - teacher, axis=0)).max()  # noqa: E731
    assert jump(found) < 0.5 * jump(rough)
    # the first action stays near the start posture: no jump off the standing pose
    start = lambda plan: np.abs(plan[0] - s0[:D_A]).max()  # noqa: E731
    assert start(found) < 0.5 * start(rough)


def test_constant_model_variance_leaves_the_map_unchanged():
    # The expected constraint log-likelihood subtracts var / (2 sigma_c^2): a constant there
    # shifts the objective, not its optimum.
    transition, s0, teacher = _system(var=0.05)
    expected = _closed_form(transition, s0, teacher, 0.5, 0.2**2)
    found = _map(transition, s0, teacher, sigma_e=0.5, sigma_c=0.2)
    np.testing.assert_allclose(found, expected, atol=2e-4)
    ignored = _map(transition, s0, teacher, sigma_e=0.5, sigma_c=0.2, use_model_variance=False)
    np.testing.assert_allclose(ignored, expected, atol=2e-4)


class ConfidentNearZero(LinearTransition):
    """The linear system, but the model is unsure far from action 0 (variance ~ |a|^2)."""

    def __call__(self, state, action):
        mean, var = super().__call__(state, action)
        return mean, var + jnp.sum(action**2)


def test_model_variance_keeps_plans_where_the_model_is_confident():
    linear, s0, teacher = _system()
    unsure = ConfidentNearZero(linear.A, linear.B, linear.var)
    penalised = _map(unsure, s0, teacher, sigma_e=0.5, sigma_c=0.5)
    ignored = _map(unsure, s0, teacher, sigma_e=0.5, sigma_c=0.5, use_model_variance=False)
    assert np.abs(penalised).mean() < 0.8 * np.abs(ignored).mean()


def test_flat_constraint_gives_the_teacher_path():
    transition, s0, teacher = _system()
    found = _map(transition, s0, teacher, sigma_e=0.5, sigma_c=1e6)
    np.testing.assert_allclose(found, teacher, atol=1e-6)


def test_final_pose_objective_pulls_the_final_posture_to_the_teacher():
    transition, s0, teacher = _system()
    without = _map(transition, s0, teacher, sigma_e=0.5, sigma_c=1e6)
    with_final = _map(transition, s0, teacher, sigma_e=0.5, sigma_c=1e6, sigma_final=0.01)

    def gap(plan):
        final = np.asarray(rollout_mean(transition, jnp.asarray(s0), jnp.asarray(plan))[0])[-1]
        return np.abs(final[:D_A] - teacher[-1]).max()

    assert gap(with_final) < 0.05 < gap(without)


def test_low_rank_posterior_mean_is_near_the_map():
    transition, s0, teacher = _system()
    args = (jnp.asarray(teacher), jnp.asarray(s0), transition)
    kwargs = {"sigma_e": 0.5, "sigma_c": 0.2}
    best = _map(transition, s0, teacher, **kwargs)
    posterior = fit_plan_posterior(
        planning_dbn, jax.random.PRNGKey(1), *args, init_values={"actions": jnp.asarray(best)},
        rank=3, num_steps=1500, learning_rate=optax.exponential_decay(0.01, 500, 0.1),
        num_draws=400, **kwargs,
    )  # fmt: skip
    # Gaussian posterior: its mean is the MAP; posterior sd per entry is below sigma_e = 0.5
    np.testing.assert_allclose(posterior.mean["actions"], best, atol=0.03)
    assert posterior.draws["actions"].shape == (400, T, D_A)
    assert posterior.draws["state_mean"].shape == (400, T, D_S)
    idata = plan_inference_data(posterior)
    assert idata.posterior["actions"].shape == (1, 400, T, D_A)
    assert idata.sample_stats["loss"].shape == (1500,)
    # one fit: the ELBO has levelled off, but whether the width is learned is not checked
    assert posterior.diagnostics["elbo_level"] and posterior.diagnostics["converged"] is None
    assert idata.sample_stats.attrs["elbo_level"] == 1
    assert "converged" not in idata.sample_stats.attrs


def test_svi_posterior_recovers_the_exact_gaussian_posterior_of_a_linear_system():
    # linear transition, Gaussian terms: the posterior over plans is Gaussian with a known
    # covariance; a guide of (nearly) full rank with a constant step must find its width
    transition, s0, teacher = _system()
    args = (jnp.asarray(teacher), jnp.asarray(s0), transition)
    best, cov = _closed_form(transition, s0, teacher, 0.5, 0.04, covariance=True)
    posterior = fit_plan_posterior(
        planning_dbn, jax.random.PRNGKey(1), *args, init_values={"actions": jnp.asarray(best)},
        rank=T * D_A - 1, num_steps=3000, learning_rate=0.01, init_scale=0.01, num_draws=2000,
        check_scale=5.0, sigma_e=0.5, sigma_c=0.2,
    )  # fmt: skip
    exact_sd = np.sqrt(np.diag(cov)).reshape(T, D_A)
    ratio = posterior.draws["actions"].std(0) / exact_sd
    assert 0.9 < np.median(ratio) < 1.1 and 0.8 < ratio.min() and ratio.max() < 1.2, ratio
    # a constant step leaves the location jittering by a fraction of the posterior's width
    assert np.all(np.abs(posterior.mean["actions"] - best) < 0.3 * exact_sd)
    # both starts (0.01 and 0.05) find the same width, which is not where either started
    assert posterior.diagnostics["converged"]
    assert 0.9 < posterior.diagnostics["sd_ratio_between_starts"] < 1.1
    assert posterior.diagnostics["sd_over_init_scale"] > 10
    # the guide is nearly the exact posterior (its location jitters by a fraction of the width in
    # each of T x D_A dimensions): PSIS's k of its weights says it is usable
    assert posterior.diagnostics["khat"] <= 0.7 and posterior.diagnostics["khat_passes"]


def test_an_autonormal_guide_finds_the_mean_field_widths_of_a_linear_system():
    """The plan posterior's guide is an argument: ``AutoNormal`` on the linear system finds the
    mean-field answer, known in closed form for a Gaussian posterior: the exact mean, and each
    marginal's width ``1 / sqrt(precision_ii)``, narrower than the exact marginal's."""
    from numpyro.infer.autoguide import AutoNormal

    transition, s0, teacher = _system()
    args = (jnp.asarray(teacher), jnp.asarray(s0), transition)
    best, cov = _closed_form(transition, s0, teacher, 0.5, 0.04, covariance=True)
    posterior = fit_plan_posterior(
        planning_dbn, jax.random.PRNGKey(1), *args, init_values={"actions": jnp.asarray(best)},
        guide=AutoNormal, num_steps=3000, learning_rate=0.01, init_scale=0.01, num_draws=2000,
        sigma_e=0.5, sigma_c=0.2,
    )  # fmt: skip
    mean_field_sd = (1.0 / np.sqrt(np.diag(np.linalg.inv(cov)))).reshape(T, D_A)
    ratio = posterior.draws["actions"].std(0) / mean_field_sd
    assert 0.9 < np.median(ratio) < 1.1 and 0.8 < ratio.min() and ratio.max() < 1.2, ratio
    exact_sd = np.sqrt(np.diag(cov)).reshape(T, D_A)
    assert np.median(mean_field_sd / exact_sd) < 0.9  # the closed forms differ on this system
    # an AutoNormal is no single Gaussian over all sites: no Pareto k is computed
    assert posterior.diagnostics["khat"] is None
    assert np.all(np.abs(posterior.mean["actions"] - best) < 0.3 * mean_field_sd)


def test_posterior_check_flags_a_width_that_depends_on_the_start():
    transition, s0, teacher = _system()
    args = (jnp.asarray(teacher), jnp.asarray(s0), transition)
    best = _closed_form(transition, s0, teacher, 0.5, 0.04)
    # 20 steps at a small step size: each fit keeps roughly the width it started with
    posterior = fit_plan_posterior(
        planning_dbn, jax.random.PRNGKey(1), *args, init_values={"actions": jnp.asarray(best)},
        rank=2, num_steps=40, learning_rate=1e-3, init_scale=0.01, check_scale=5.0,
        sigma_e=0.5, sigma_c=0.2,
    )  # fmt: skip
    assert posterior.diagnostics["sd_ratio_between_starts"] > 3
    assert not posterior.diagnostics["converged"]
    # a guide far narrower than the posterior: heavy-tailed importance weights
    assert posterior.diagnostics["khat"] > 0.7 and not posterior.diagnostics["khat_passes"]
    with pytest.raises(ValueError, match="check_scale"):
        fit_plan_posterior(planning_dbn, jax.random.PRNGKey(1), *args, check_scale=1.0,
                           sigma_e=0.5, sigma_c=0.2)  # fmt: skip


def test_posterior_fits_reuse_one_compiled_program_and_match_a_fresh_one():
    from npimitate.inference import svi as svi_module

    transition, s0, teacher = _system()
    kwargs = {"rank": 2, "num_steps": 60, "learning_rate": 0.01, "num_draws": 50,
              "check_scale": 5.0, "sigma_e": 0.5, "sigma_c": 0.2}  # fmt: skip

    def fit(path, scale):
        args = (jnp.asarray(path), jnp.asarray(s0), transition)
        start = {"actions": jnp.asarray(path)}
        return fit_plan_posterior(planning_dbn, jax.random.PRNGKey(3), *args, init_values=start,
                                  init_scale=scale, **kwargs)  # fmt: skip

    fit(teacher, 0.01)
    n_compiled = len(svi_module._COMPILED)
    # another teacher path (new data, same shapes) and another starting width: no new program
    other = teacher + 0.3
    reused = fit(other, 0.02)
    assert len(svi_module._COMPILED) == n_compiled
    svi_module._COMPILED.clear()
    fresh = fit(other, 0.02)
    np.testing.assert_allclose(reused.losses, fresh.losses, rtol=1e-6)
    np.testing.assert_allclose(reused.mean["actions"], fresh.mean["actions"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(reused.draws["state_mean"], fresh.draws["state_mean"], rtol=1e-6,
                               atol=1e-9)  # fmt: skip
    # the compiled start puts the guide where it is told: at the path, with the given width
    start = fit_plan_posterior(
        planning_dbn, jax.random.PRNGKey(3), jnp.asarray(other), jnp.asarray(s0), transition,
        init_values={"actions": jnp.asarray(other)}, init_scale=0.02,
        **{**kwargs, "num_steps": 1, "learning_rate": 1e-9, "num_draws": 400},
    )  # fmt: skip
    np.testing.assert_allclose(start.mean["actions"], other, atol=1e-6)
    assert 0.9 < start.diagnostics["sd_over_init_scale"] < 1.1
    assert 0.9 < start.diagnostics["sd_ratio_between_starts"] / 5.0 < 1.1


def test_elbo_trend_tells_a_level_trace_from_a_falling_one():
    rng = np.random.default_rng(0)
    level = 100.0 + rng.normal(size=400)
    falling = np.linspace(200.0, 100.0, 400) + rng.normal(size=400)
    assert elbo_trend(level)["converged"]
    trend = elbo_trend(falling)
    assert not trend["converged"] and trend["change_se"] > 2 and trend["window"] == 40
    with pytest.raises(ValueError, match="losses"):
        elbo_trend(np.ones(15))


def test_rollout_gain_of_a_linear_transition_is_the_spectral_radius_of_its_step():
    transition, s0, teacher = _system()
    gain = np.asarray(rollout_gain(transition, jnp.asarray(s0), jnp.asarray(teacher)))
    step = np.eye(D_S) + np.asarray(transition.A)
    np.testing.assert_allclose(gain, np.full(T, np.abs(np.linalg.eigvals(step)).max()), rtol=1e-9)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Cliff:
    """A transition that returns NaN where the first action coordinate exceeds ``edge``."""

    edge: jax.Array

    def __call__(self, state, action):
        delta = jnp.where(action[0] > self.edge, jnp.nan, 0.1 * jnp.tanh(action[0]))
        return delta * jnp.ones(D_S), jnp.zeros(D_S)


def test_map_restarts_a_start_whose_loss_turns_non_finite():
    # random starts are uniform in (-2, 2): about a quarter put one of the T = 6 first
    # coordinates past the edge at 1.8
    fit = map_estimate(
        planning_dbn, jax.random.PRNGKey(0), jnp.zeros((T, D_A)), jnp.zeros(D_S), Cliff(1.8),
        restarts=16, num_steps=50, optimizer=OPTIMIZER, sigma_e=1.0,
    )  # fmt: skip
    assert fit.dropped >= 1
    assert fit.restart_losses.shape == (16,)
    assert np.all(np.isfinite(fit.params["actions"]))


def test_map_fails_loudly_when_every_start_turns_non_finite():
    from npimitate.inference.map import MapEstimateError

    # every start is a small perturbation of a plan beyond the edge
    with pytest.raises(MapEstimateError):
        map_estimate(
            planning_dbn, jax.random.PRNGKey(0), jnp.zeros((T, D_A)), jnp.zeros(D_S),
            Cliff(5.0), restarts=2, num_steps=20, optimizer=OPTIMIZER, sigma_e=1.0,
            init_values={"actions": jnp.full((T, D_A), 8.0)}, init_scale=0.01,
        )  # fmt: skip


def test_sample_paths_with_zero_variance_equal_the_mean():
    transition, s0, teacher = _system()
    mean, _ = rollout_mean(transition, jnp.asarray(s0), jnp.asarray(teacher))
    key = jax.random.PRNGKey(0)
    paths = sample_paths(transition, jnp.asarray(s0), jnp.asarray(teacher), key, 3)
    np.testing.assert_allclose(paths, np.broadcast_to(mean, paths.shape), atol=1e-12)


def test_bad_teacher_shape_is_a_value_error():
    transition, s0, _ = _system()
    with pytest.raises(ValueError, match="teacher"):
        handlers.seed(planning_dbn, 0)(jnp.zeros(T), jnp.asarray(s0), transition)


def test_state_space_dbn_has_latent_actions_and_states_and_observed_constraints():
    transition, s0, teacher = _system(var=0.01)
    tr = handlers.trace(handlers.seed(state_space_dbn, 0)).get_trace(
        jnp.asarray(teacher), jnp.asarray(s0), transition, sigma_final=0.1, sigma_smooth=0.1
    )
    latent = {n: s["value"].shape for n, s in tr.items()
              if s["type"] == "sample" and not s["is_observed"]}  # fmt: skip
    observed = {n for n, s in tr.items() if s["type"] == "sample" and s["is_observed"]}
    assert latent == {"actions": (T, D_A), "states": (T, D_S)}
    assert observed == {"constraints", "final_pose", "smoothness"}
    assert tr["constraints"]["value"].shape == (T, 2)


def test_state_space_dbn_map_is_the_joint_least_squares_solution():
    """Linear transition, constant variance: the joint MAP of (actions, states) solves the normal
    equations of imitation, transition and constraint residuals."""
    var, sigma_e, sigma_c = 0.05, 0.5, 0.2
    transition, s0, teacher = _system(var=var)
    A, B = np.asarray(transition.A), np.asarray(transition.B)
    na, ns = T * D_A, T * D_S
    rows, targets, weights = [], [], []

    def residual(row, target, weight):
        rows.append(row), targets.append(target), weights.append(weight)

    for t in range(T):
        for i in range(D_A):  # a_t ~ N(e_t, sigma_e^2)
            row = np.zeros(na + ns)
            row[t * D_A + i] = 1.0
            residual(row, teacher[t, i], 1 / sigma_e**2)
        for i in range(D_S):  # s_t - (I + A) s_{t-1} - B a_t ~ N(0, var + floor)
            row = np.zeros(na + ns)
            row[na + t * D_S + i] = 1.0
            row[t * D_A : (t + 1) * D_A] = -B[i]
            step = np.eye(D_S)[i] + A[i]
            target = 0.0
            if t == 0:
                target = step @ s0
            else:
                row[na + (t - 1) * D_S : na + t * D_S] -= step
            residual(row, target, 1 / (var + 1e-6))
        for i in (2, 3):  # constraints observed at zero
            row = np.zeros(na + ns)
            row[na + t * D_S + i] = 1.0
            residual(row, 0.0, 1 / sigma_c**2)
    J, c, w = np.array(rows), np.array(targets), np.array(weights)
    x = np.linalg.solve(J.T @ (w[:, None] * J), J.T @ (w * c))

    fit = map_estimate(
        state_space_dbn, jax.random.PRNGKey(0), jnp.asarray(teacher), jnp.asarray(s0),
        transition, restarts=2, num_steps=10000,
        optimizer=optax.adam(optax.exponential_decay(0.05, 10000, 1e-3)),
        sigma_e=sigma_e, sigma_c=sigma_c,
    )  # fmt: skip
    np.testing.assert_allclose(fit.params["actions"], x[:na].reshape(T, D_A), atol=1e-4)
    np.testing.assert_allclose(fit.params["states"], x[na:].reshape(T, D_S), atol=1e-4)


def test_final_pose_objective_observes_only_the_leading_final_dims():
    transition, s0, teacher = _system()
    trace = handlers.trace(handlers.seed(planning_dbn, 0)).get_trace(
        jnp.asarray(teacher), jnp.asarray(s0), transition, sigma_final=0.1, final_dims=1
    )
    site = trace["final_pose"]
    np.testing.assert_array_equal(site["value"], teacher[-1, :1])
    assert site["fn"].event_shape == (1,)
