"""Generic MAP: known optimum, restarts, non-finite restarts replaced, failure, compile reuse."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pytest

from npimitate.inference import map as map_module
from npimitate.inference.map import MapEstimateError, map_estimate


def normal_model(y, prior_scale=10.0):
    mu = numpyro.sample("mu", dist.Normal(0.0, prior_scale))
    sigma = numpyro.sample("sigma", dist.HalfNormal(5.0))
    numpyro.deterministic("two_mu", 2.0 * mu)
    numpyro.sample("y", dist.Normal(mu, sigma), obs=y)


def test_recovers_closed_form_mode_and_reuses_compilation(rng):
    y = rng.normal(3.0, 2.0, size=200)
    first = map_estimate(normal_model, jax.random.PRNGKey(0), y, num_steps=1500)
    # With a flat-ish prior the mode is close to the sample mean and (biased) std.
    assert first.params["mu"] == pytest.approx(y.mean(), abs=0.02)
    assert first.params["sigma"] == pytest.approx(y.std(), rel=0.01)
    assert first.deterministic["two_mu"] == pytest.approx(2 * first.params["mu"])
    assert first.losses.shape == (4, 1500) and first.restart_losses.shape == (4,)
    assert first.loss == pytest.approx(first.restart_losses.min())
    n_compiled = len(map_module._COMPILED)
    again = map_estimate(normal_model, jax.random.PRNGKey(1), y + 1.0, num_steps=1500)
    assert len(map_module._COMPILED) == n_compiled  # same shapes: no new compilation
    assert again.params["mu"] == pytest.approx(y.mean() + 1.0, abs=0.02)


@pytest.mark.parametrize("name", ["delta", "normal", "lowrank"])
def test_every_plan_guide_runs_and_finds_the_posterior_of_a_known_model(name, rng):
    """``PlannerConfig.plan_guide``'s guides: on a Gaussian mean with a flat prior the MAP, the
    Gaussian's median and the low-rank Gaussian's median are all the sample mean."""
    from npimitate.inference.planner_config import PLAN_GUIDES, PlannerConfig
    from npimitate.inference.planning_steps import PLAN_GUIDE_CLASSES

    assert set(PLAN_GUIDE_CLASSES) == set(PLAN_GUIDES)
    y = rng.normal(3.0, 2.0, size=200)

    def model(y):
        mu = numpyro.sample("mu", dist.Normal(jnp.zeros(2), 10.0).to_event(1))
        numpyro.sample("y", dist.Normal(mu[0] + mu[1], 2.0), obs=y)
        numpyro.sample("z", dist.Normal(mu[0] - mu[1], 2.0), obs=y[::-1] - 3.0)

    fit = map_estimate(model, jax.random.PRNGKey(0), jnp.asarray(y), num_steps=3000,
                       restarts=2, guide=PLAN_GUIDE_CLASSES[PlannerConfig(plan_guide=name)
                                                            .plan_guide])  # fmt: skip
    expected = np.array([(y.mean() + y.mean() - 3.0) / 2, (y.mean() - y.mean() + 3.0) / 2])
    np.testing.assert_allclose(fit.params["mu"], expected, atol=0.05)
    with pytest.raises(ValueError, match="plan_guide"):
        PlannerConfig(plan_guide="laplace")


def test_a_tolerance_runs_until_the_loss_settles_and_says_so(rng):
    """With ``tolerance`` the SVI stops once a block's mean loss settles: at the closed-form
    mode, in fewer steps than allowed, with the losses after the stop NaN; with too few steps
    allowed it says it did not converge; without one it runs every step and says nothing."""
    import optax

    y = rng.normal(3.0, 2.0, size=200)
    decaying = optax.adam(optax.exponential_decay(0.05, 200, 0.5))
    fit = map_estimate(normal_model, jax.random.PRNGKey(0), y, num_steps=20_000, restarts=2,
                       optimizer=decaying, tolerance=1e-8, check_every=50)  # fmt: skip
    assert fit.converged is True and 0 < fit.steps < 20_000 and fit.steps % 50 == 0
    assert fit.params["mu"] == pytest.approx(y.mean(), abs=1e-3)
    assert fit.params["sigma"] == pytest.approx(y.std(), rel=1e-3)
    best = fit.losses[fit.best]
    assert np.isfinite(best[: fit.steps]).all() and np.isnan(best[fit.steps :]).all()
    short = map_estimate(normal_model, jax.random.PRNGKey(0), y, num_steps=100, restarts=2,
                         optimizer=decaying, tolerance=1e-8, check_every=50)  # fmt: skip
    assert short.converged is False and short.steps == 100
    fixed = map_estimate(normal_model, jax.random.PRNGKey(0), y, num_steps=100, restarts=2)
    assert fixed.converged is None and fixed.steps == 100
    with pytest.raises(ValueError, match="tolerance"):
        map_estimate(normal_model, jax.random.PRNGKey(0), y, tolerance=0.0)


def test_init_values_start_restart_zero_exactly(rng):
    y = rng.normal(size=20)
    res = map_estimate(
        normal_model,
        jax.random.PRNGKey(0),
        y,
        num_steps=1,
        restarts=2,
        init_values={"mu": 0.5, "sigma": 1.0},
    )
    # one Adam step of size 0.02 from the given start
    assert abs(res.restart_params["mu"][0] - 0.5) <= 0.0201
    with pytest.raises(ValueError, match="unknown latent sites"):
        map_estimate(normal_model, jax.random.PRNGKey(0), y, init_values={"nu": 1.0})


def half_nan_model():
    x = numpyro.sample("x", dist.Normal(0.0, 1.0))
    numpyro.factor("f", jnp.where(x > 0.0, -((x - 1.0) ** 2), jnp.nan))


def test_nonfinite_restarts_are_dropped_and_replaced():
    res = map_estimate(half_nan_model, jax.random.PRNGKey(3), restarts=4, num_steps=300)
    assert res.dropped > 0
    assert res.restart_losses.shape == (4,) and np.all(np.isfinite(res.restart_losses))
    # prior N(0,1) times exp(-(x-1)^2): mode at x = 2/3
    assert res.params["x"] == pytest.approx(2.0 / 3.0, abs=1e-3)


def always_nan_model():
    x = numpyro.sample("x", dist.Normal(0.0, 1.0))
    numpyro.factor("f", jnp.nan * x)


def test_all_failing_raises():
    with pytest.raises(MapEstimateError, match="non-finite loss"):
        map_estimate(always_nan_model, jax.random.PRNGKey(0), restarts=2, num_steps=5)


def test_model_without_latents_is_rejected():
    def observed_only(y):
        numpyro.sample("y", dist.Normal(0.0, 1.0), obs=y)

    with pytest.raises(ValueError, match="no latent sample sites"):
        map_estimate(observed_only, jax.random.PRNGKey(0), np.zeros(3))


# ---- a linear-Gaussian state-space model: its MAP states are the Kalman (RTS) smoother's means

A = np.array([[1.0, 0.1], [-0.2, 0.95]])
B = np.array([[0.0], [0.1]])
C = np.array([[1.0, 0.0]])
Q = np.diag([0.02, 0.05])
R = np.array([[0.1]])
P0 = np.eye(2)


def linear_gaussian_dbn(actions, observations):
    """s_0 ~ N(0, P0); s_{t+1} ~ N(A s_t + B a_t, Q); y_t ~ N(C s_t, R), as NumPyro sample sites."""
    from numpyro.contrib.control_flow import scan

    s0 = numpyro.sample("s0", dist.MultivariateNormal(jnp.zeros(2), jnp.asarray(P0)))
    numpyro.sample("y0", dist.Normal(jnp.asarray(C) @ s0, np.sqrt(R[0, 0])), obs=observations[0])

    def step(s, inputs):
        a, y = inputs
        s = numpyro.sample("s", dist.MultivariateNormal(A @ s + B @ a, jnp.asarray(Q)))
        numpyro.sample("y", dist.Normal(jnp.asarray(C) @ s, np.sqrt(R[0, 0])), obs=y)
        return s, None

    scan(step, s0, (actions[:-1], observations[1:]))


def rts_smoother(actions, observations):
    """Kalman filter and Rauch-Tung-Striebel smoother means, the closed-form answer."""
    T = len(observations)
    m, P = np.zeros(2), P0.copy()
    filt_m, filt_P, pred_m, pred_P = [], [], [], []
    for t in range(T):
        if t > 0:
            m, P = A @ m + B @ actions[t - 1], A @ P @ A.T + Q
        pred_m.append(m), pred_P.append(P)
        gain = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
        m, P = m + gain @ (observations[t] - C @ m), (np.eye(2) - gain @ C) @ P
        filt_m.append(m), filt_P.append(P)
    smooth = [filt_m[-1]]
    for t in range(T - 2, -1, -1):
        J = filt_P[t] @ A.T @ np.linalg.inv(pred_P[t + 1])
        smooth.insert(0, filt_m[t] + J @ (smooth[0] - pred_m[t + 1]))
    return np.stack(smooth)


def test_svi_autodelta_recovers_the_kalman_smoother(rng):
    import optax

    T = 25
    actions = rng.normal(size=(T, 1))
    s = rng.multivariate_normal(np.zeros(2), P0)
    observations = []
    for t in range(T):
        if t > 0:
            s = A @ s + B @ actions[t - 1] + rng.multivariate_normal(np.zeros(2), Q)
        observations.append(C @ s + rng.normal(0.0, np.sqrt(R[0, 0]), size=1))
    observations = np.stack(observations)

    res = map_estimate(
        linear_gaussian_dbn, jax.random.PRNGKey(0), actions, observations,
        restarts=2, num_steps=8000, optimizer=optax.adam(optax.exponential_decay(0.05, 8000, 1e-3)),
    )  # fmt: skip
    states = np.concatenate([res.params["s0"][None], res.params["s"]])
    np.testing.assert_allclose(states, rts_smoother(actions, observations), atol=1e-4)


def test_call_signatures_of_other_shapes_key_other_programs():
    # what is built beside a compiled program (an autoguide's structure) holds its shapes
    from npimitate.inference.compiled import CallSignature

    def key(*args, **kwargs):
        return CallSignature.of(args, kwargs).key()

    assert key(np.zeros((4, 2)), 3) == key(np.ones((4, 2)), 3)  # new values, same program
    assert key(np.zeros((4, 2)), 3) != key(np.zeros((5, 2)), 3)
    assert key(np.zeros((4, 2)), 3) != key(np.zeros((4, 3)), 3)
    assert key(np.zeros((4, 2)), 3) != key(np.zeros((4, 2)), 4)


def test_programs_are_keyed_by_settings_and_the_cache_is_bounded(rng):
    import optax
    from numpyro.infer import Trace_ELBO

    from npimitate.inference.compiled import ProgramCache, hashable

    assert hashable(Trace_ELBO()) == hashable(Trace_ELBO())
    assert hashable(Trace_ELBO(num_particles=2)) != hashable(Trace_ELBO())
    assert hashable(optax.adam(0.01)) == hashable(optax.adam(0.01))
    assert hashable(optax.adam(0.01)) != hashable(optax.adam(0.02))
    y = rng.normal(size=30)
    map_estimate(normal_model, jax.random.PRNGKey(0), y, num_steps=20, elbo=Trace_ELBO())
    n_compiled = len(map_module._COMPILED)
    map_estimate(normal_model, jax.random.PRNGKey(0), y, num_steps=20, elbo=Trace_ELBO())
    assert len(map_module._COMPILED) == n_compiled  # a new ELBO of the same settings: reused
    cache = ProgramCache(maxsize=2)
    for key in "abc":
        cache.put(key, key.upper())
    assert len(cache) == 2 and cache.get("a") is None and cache.get("c") == "C"
