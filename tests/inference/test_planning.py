"""The planning loop on the real simulator, with tiny settings."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from npimitate.experiment.demonstration import load_demonstration
from npimitate.inference.planning import (
    COP,
    PlannerConfig,
    TrialRecord,
    best_actions,
    final_plan_trial,
    plan_basis,
    plan_for_mass,
    predictive_bias,
    predictive_coverage,
    smooth_plan_dbn,
)
from npimitate.inference.posture_fit import fit_latent_space
from npimitate.io.plan_io import read_history, read_trials, write_planning_result
from npimitate.sim.environment import SimulatedLift
from npimitate.sim.joints import JOINT_LIMITS

ENV = SimulatedLift()  # the MuJoCo robot, compliant servos, standing start
TINY = dataclasses.replace(
    PlannerConfig.quick(), max_trials=2, explore_rollouts=2, train_size=200, hyper_size=100,
    inducing_size=32, dynamics_steps=30, map_steps=60, posterior_steps=30, posterior_draws=10,
    predictive_paths=8, posterior_check_scale=5.0, plan_posterior=True,
)  # fmt: skip


@pytest.fixture(scope="module")
def teacher():
    demo = load_demonstration("synthetic")
    latent = fit_latent_space(demo.joint_angles, 2, rng_key=jax.random.PRNGKey(0), num_steps=300,
                              joint_limits=JOINT_LIMITS)
    return np.asarray(latent.encode(demo.joint_angles)), latent


@pytest.mark.slow
def test_loop_terminates_records_every_trial_and_round_trips(teacher, tmp_path):
    path, latent = teacher
    events = []
    result = plan_for_mass(0.0, path, latent, key=jax.random.PRNGKey(0), env=ENV, config=TINY,
                           progress=lambda *e: events.append(e))  # fmt: skip
    assert 1 <= result.plan_trials <= TINY.max_trials
    kinds = [t.kind for t in result.trials]
    assert kinds.count("explore") == TINY.explore_rollouts * result.plan_trials
    for trial in result.trials:
        assert trial.actions.shape == path.shape
        assert trial.states.shape == (path.shape[0], 4)
        assert trial.failed == (trial.fail_step >= 0)
    final = result.final_trial
    assert np.all(np.isfinite(final.predicted_mean)) and np.all(final.predicted_var >= 0)
    assert events[-1][1] == events[-1][2]  # progress ends complete
    metrics = result.metrics()
    assert metrics["trials"] == result.plan_trials and metrics["stable"] == result.stable
    if result.stable:  # the posterior's convergence checks travel with the plan
        checks = metrics["posterior"]
        assert set(checks) >= {"converged", "elbo_level", "sd_ratio_between_starts",
                               "model_gain_log10"}  # fmt: skip
        assert isinstance(checks["converged"], bool) and np.isfinite(checks["model_gain_log10"])
    else:
        assert metrics["posterior"] is None
    write_planning_result(tmp_path, result)
    actions, states, mass = read_history(tmp_path)
    np.testing.assert_allclose(actions, result.plan)
    np.testing.assert_allclose(states, result.history_states)
    assert mass == 0.0
    assert read_trials(tmp_path).sizes["trial"] == len(result.trials)


@pytest.mark.slow
def test_the_same_seed_gives_the_same_plan_bit_for_bit_and_another_seed_does_not(teacher):
    path, latent = teacher
    config = dataclasses.replace(TINY, max_trials=1)
    first, again, other = (
        plan_for_mass(0.0, path, latent, key=jax.random.PRNGKey(seed), env=ENV, config=config)
        for seed in (3, 3, 4)
    )
    np.testing.assert_array_equal(first.plan, again.plan)
    np.testing.assert_array_equal(first.history_states, again.history_states)
    for a, b in zip(first.trials, again.trials, strict=True):
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.states, b.states)
    assert np.max(np.abs(first.trials[0].actions - other.trials[0].actions)) > 1e-3


@pytest.mark.slow
def test_a_plan_that_stands_but_fails_the_accept_test_does_not_end_the_search(teacher):
    path, latent = teacher
    seen = []

    def reject(trial):
        seen.append(trial.index)
        return False

    result = plan_for_mass(0.0, path, latent, key=jax.random.PRNGKey(0), env=ENV, config=TINY,
                           accept=reject)
    standing = [t for t in result.trials if t.kind == "plan" and not t.failed]
    assert result.plan_trials == TINY.max_trials  # nothing was accepted, so the budget is spent
    assert seen == [t.index for t in standing]  # asked about every plan that stood, no other
    assert standing, "at 0 kg the planner's plans stand (the accept test had nothing to judge)"
    assert result.stable and result.reason == "stable, not accepted"
    assert result.final_trial is standing[-1]
    np.testing.assert_array_equal(result.plan, standing[-1].actions)
    np.testing.assert_array_equal(result.history_states, standing[-1].states)
    assert result.posterior is not None  # the kept plan gets its posterior as an accepted one


def _plan_record(index, kind, failed):
    T = 3
    return TrialRecord(
        index=index, kind=kind, actions=np.full((T, 2), index), states=np.zeros((T, 4)),
        joint_angles=np.zeros((T, 25)), failed=failed, fail_step=1 if failed else -1,
        predicted_mean=np.zeros((T, 4)), predicted_var=np.zeros((T, 4)),
    )  # fmt: skip


def test_final_plan_trial_is_the_last_standing_plan_when_stable():
    trials = [_plan_record(0, "plan", False), _plan_record(1, "explore", False),
              _plan_record(2, "plan", True)]  # fmt: skip
    assert final_plan_trial(trials, stable=True).index == 0  # a later fall does not replace it
    assert final_plan_trial(trials, stable=False).index == 2  # else the last executed plan
    assert final_plan_trial([_plan_record(0, "explore", False)], stable=False) is None


@pytest.mark.slow
def test_impossible_mass_gives_no_stable_plan_in_bounded_time(teacher):
    path, latent = teacher
    config = dataclasses.replace(TINY, max_trials=2, time_limit_s=120.0)
    result = plan_for_mass(5.0, path, latent, key=jax.random.PRNGKey(1), env=ENV, config=config)
    assert not result.stable
    assert result.reason in ("trial budget spent", "time limit")
    assert result.plan_trials <= 2 and result.posterior is None
    assert all(t.failed for t in result.trials if t.kind == "plan")
    assert result.seconds < 240


def test_bad_mass_and_teacher_are_value_errors(teacher):
    path, latent = teacher
    with pytest.raises(ValueError, match="mass"):
        plan_for_mass(-1.0, path, latent, key=jax.random.PRNGKey(0), env=ENV, config=TINY)
    with pytest.raises(ValueError, match="teacher"):
        plan_for_mass(0.0, path[:, 0], latent, key=jax.random.PRNGKey(0), env=ENV, config=TINY)
    with pytest.raises(ValueError, match="inducing_size"):
        PlannerConfig(inducing_size=500, hyper_size=200)


def _trial(observed, mean, var, fail_step=-1):
    """A plan trial whose COP column is ``observed`` against a prediction ``(mean, var)``."""
    T = len(observed)
    states, pm, pv = np.zeros((T, 4)), np.zeros((T, 4)), np.ones((T, 4))
    states[:, COP], pm[:, COP], pv[:, COP] = observed, mean, var
    return TrialRecord(0, "plan", np.zeros((T, 2)), states, np.zeros((T, 25)), fail_step >= 0,
                       fail_step, pm, pv)  # fmt: skip


def test_predictive_check_counts_the_band_and_measures_the_bias_in_band_units():
    # Residuals 0, 1, 2, 3 against sd 2: within the 90 % band (1.645 sd = 3.29) all four; the
    # mean residual 1.5 is 0.75 sd.
    trial = _trial(np.array([0.0, 1.0, 2.0, 3.0]), np.zeros(4), np.full(4, 4.0))
    assert predictive_coverage(trial) == 1.0
    assert predictive_bias(trial) == pytest.approx(0.75)
    # sd 1: residuals 2 and 3 lie outside the band; the bias is 1.5 sd.
    narrow = _trial(np.array([0.0, 1.0, 2.0, 3.0]), np.zeros(4), np.ones(4))
    assert predictive_coverage(narrow) == 0.5
    assert predictive_bias(narrow) == pytest.approx(1.5)
    # Steps from the failure on do not count: only residuals 0 and 1 remain.
    failed = _trial(np.array([0.0, 1.0, 9.0, 9.0]), np.zeros(4), np.ones(4), fail_step=2)
    assert predictive_coverage(failed) == 1.0 and predictive_bias(failed) == pytest.approx(0.5)


def test_predictive_check_of_an_unpredicted_rollout_is_nan():
    trial = _trial(np.zeros(3), np.full(3, np.nan), np.ones(3))
    assert np.isnan(predictive_coverage(trial)) and np.isnan(predictive_bias(trial))


def test_plan_basis_is_a_smooth_partition_of_unity():
    basis = plan_basis(219, 6.0)
    assert basis.shape == (219, 38)  # centres 0, 5.9, ..., 218: ceil(218 / 6) + 1
    np.testing.assert_allclose(basis.sum(axis=1), 1.0)
    # a constant departure is a plan of the basis, exactly
    np.testing.assert_allclose(basis @ np.full((38, 2), 0.3), 0.3)
    # weights alternating by the MAP's largest move (+-0.4) blend into steps far below it
    alternating = 0.4 * (-1.0) ** np.arange(38)
    assert np.abs(np.diff(basis @ alternating)).max() < 0.05
    with pytest.raises(ValueError, match="spacing"):
        plan_basis(219, 0.0)


@pytest.mark.parametrize("model", ["mean_rollout", "state_space"])
def test_smooth_plan_dbn_scores_a_plan_as_the_dbn_does(model):
    """The smooth search changes which plans are searched, not how a plan is scored, for either
    planning DBN."""
    import jax.numpy as jnp
    from numpyro.infer.util import log_density

    from npimitate.inference.planning_steps import PLAN_MODELS

    dbn = PLAN_MODELS[model]
    rng = np.random.default_rng(0)
    T = 20
    teacher = jnp.asarray(np.cumsum(0.1 * rng.normal(size=(T, 2)), axis=0))
    s0 = jnp.asarray(rng.normal(size=4))
    A, B = 0.1 * rng.normal(size=(4, 4)), 0.5 * rng.normal(size=(4, 2))

    def transition(state, action):
        return jnp.asarray(A) @ state + jnp.asarray(B) @ action, jnp.full(4, 0.01)

    basis = jnp.asarray(plan_basis(T, 4.0))
    weights = jnp.asarray(rng.normal(size=(basis.shape[1], 2)))
    actions = teacher + basis @ weights
    states = {} if model == "mean_rollout" else {"states": jnp.asarray(rng.normal(size=(T, 4)))}
    kwargs = dict(sigma_e=0.3, sigma_c=(0.05, 0.05), sigma_final=0.1, sigma_smooth=0.05)
    smooth, trace = log_density(
        smooth_plan_dbn, (teacher, s0, transition), dict(basis=basis, dbn=dbn, **kwargs),
        {"departure_weights": weights, **states},
    )  # fmt: skip
    plain, _ = log_density(dbn, (teacher, s0, transition), kwargs, {"actions": actions, **states})
    assert float(smooth) == pytest.approx(float(plain), rel=1e-10)
    np.testing.assert_allclose(trace["plan"]["value"], actions)


def test_the_state_space_plan_is_the_joint_map_of_actions_and_states():
    """``plan_model="state_space"``: on a linear transition the plan is a smooth plan, and
    ``state_space_dbn`` scores it (with its states at their mean rollout) above the teacher it
    started from."""
    import jax
    import jax.numpy as jnp
    from numpyro.infer.util import log_density

    from npimitate.inference.planning_steps import infer_plan, plan_basis
    from npimitate.models.dbn import rollout_mean, state_space_dbn

    rng = np.random.default_rng(1)
    T = 30
    teacher = np.cumsum(0.1 * rng.normal(size=(T, 2)), axis=0)
    s0 = np.zeros(4)
    A, B = 0.2 * rng.normal(size=(4, 4)), 0.5 * rng.normal(size=(4, 2))

    def transition(state, action):
        return jnp.asarray(A) @ state + jnp.asarray(B) @ action, jnp.full(4, 1e-3)

    config = PlannerConfig(plan_model="state_space", map_steps=300, map_learning_rate=0.01,
                           map_tolerance=None, plan_reach=None, map_restarts=1,
                           plan_basis_steps=5.0)  # fmt: skip
    fit = infer_plan(teacher, s0, transition, jax.random.PRNGKey(0), config=config,
                     init_plan=teacher)  # fmt: skip
    plan = fit.plan
    assert plan.shape == (T, 2) and np.all(np.isfinite(plan))
    assert fit.converged is None and fit.steps == 300  # no tolerance: the steps asked for
    basis = plan_basis(T, 5.0)
    weights = np.linalg.lstsq(basis, plan - teacher, rcond=None)[0]
    np.testing.assert_allclose(basis @ weights + teacher, plan, atol=1e-8)  # a smooth plan
    from npimitate.inference.planning_steps import dbn_kwargs

    kwargs = dbn_kwargs(config, teacher)

    def joint(actions):
        states = rollout_mean(transition, jnp.asarray(s0), jnp.asarray(actions))[0]
        value, _ = log_density(state_space_dbn, (jnp.asarray(teacher), jnp.asarray(s0),
                                                 transition), kwargs,
                               {"actions": jnp.asarray(actions), "states": states})  # fmt: skip
        return float(value)

    assert joint(plan) > joint(teacher)


def _rollout(actions, *, failed=False, fail_step=-1):
    T = len(actions)
    return TrialRecord(
        index=0, kind="explore", actions=actions, states=np.zeros((T, 4)),
        joint_angles=np.zeros((T, 25)), failed=failed, fail_step=fail_step,
        predicted_mean=np.zeros((T, 4)), predicted_var=np.zeros((T, 4)),
    )  # fmt: skip


def test_best_actions_prefers_surviving_then_nearest_the_teacher():
    teacher = np.zeros((10, 2))
    near = _rollout(np.full((10, 2), 0.1))  # stands, nearest the teacher
    far = _rollout(np.full((10, 2), 0.5))  # stands, further from it
    fell = _rollout(np.zeros((10, 2)), failed=True, fail_step=4)  # on the teacher, but falls
    fell_later = _rollout(np.full((10, 2), 0.7), failed=True, fail_step=8)

    def best(trials):
        return float(best_actions(trials, teacher, teacher)[0, 0])

    assert best([far, near, fell]) == 0.1  # of those that stood, the nearest the teacher
    assert best([fell, far]) == 0.5  # a fall is worse than standing, however near the teacher
    assert best([fell, fell_later]) == 0.7  # of falls, the one that stayed up longest
    assert best([]) == 0.0  # nothing tried yet: the fallback


def test_the_lean_axes_take_the_lean_scale():
    from npimitate.inference.planning_result import latent_scales, lean_axes, posture_dims
    from npimitate.inference.planning_steps import dbn_kwargs

    rng = np.random.default_rng(2)
    # the lean axis moves (the learned lean prior); it is a lean by position, not by stillness
    teacher = np.column_stack([rng.normal(0.0, [2.0, 0.5], size=(50, 2)), rng.normal(0.2, 0.05,
                                                                                        50)])
    config = PlannerConfig(lean_scale=0.25)
    np.testing.assert_array_equal(lean_axes(teacher, 1), [False, False, True])
    np.testing.assert_allclose(latent_scales(teacher, config, 1), [*teacher[:, :2].std(0), 0.25])
    np.testing.assert_allclose(latent_scales(teacher, config), teacher.std(0))
    assert posture_dims(teacher, 1) == 2 and posture_dims(teacher) == 3
    kwargs = dbn_kwargs(config, teacher, 1)
    np.testing.assert_allclose(kwargs["sigma_e"],
                               config.sigma_e * latent_scales(teacher, config, 1))  # fmt: skip
    assert kwargs["final_dims"] == 2 and kwargs["constrained"] == (-2, -1)
    with pytest.raises(ValueError, match="lean_dims"):
        lean_axes(teacher, 3)


def test_the_reach_prior_makes_the_plan_the_models_optimum_whatever_the_steps():
    """``plan_reach``: the departure weights' prior ``Normal(executed, reach)``. On a model whose
    log joint is a quadratic in the weights (no transition, a fixed final-pose target), the plan
    run to ``map_tolerance`` is the closed-form mode, the same from two step sizes, and the
    report says it converged; with no reach and no tolerance the plan depends on the steps."""
    import jax
    import jax.numpy as jnp
    from numpyro.infer.util import log_density

    from npimitate.inference.planning_steps import (
        dbn_kwargs,
        infer_plan,
        plan_basis,
        smooth_plan_dbn,
    )

    rng = np.random.default_rng(2)
    T = 24
    teacher = np.cumsum(0.1 * rng.normal(size=(T, 2)), axis=0)
    s0 = np.zeros(4)

    def transition(state, action):
        return jnp.zeros(4), jnp.full(4, 1e-2)

    executed = teacher + 0.3
    plans = []
    for rate in (0.01, 0.03):
        config = PlannerConfig(plan_model="mean_rollout", map_steps=20_000, map_restarts=1,
                               map_learning_rate=rate, map_halflife=400, map_tolerance=1e-9,
                               plan_basis_steps=6.0, plan_reach=0.1)  # fmt: skip
        fit = infer_plan(teacher, s0, transition, jax.random.PRNGKey(0), config=config,
                         init_plan=executed)  # fmt: skip
        assert fit.converged is True and 0 < fit.steps < 20_000
        plans.append(fit.plan)
    np.testing.assert_allclose(plans[0], plans[1], atol=1e-4)
    # the mode: the gradient of the log joint in the weights vanishes there
    basis = plan_basis(T, 6.0)
    start = np.linalg.lstsq(basis, executed - teacher, rcond=None)[0]
    weights = np.linalg.lstsq(basis, plans[0] - teacher, rcond=None)[0]
    kwargs = {**dbn_kwargs(config, teacher), "basis": jnp.asarray(basis),
              "executed_weights": jnp.asarray(start), "reach": 0.1}  # fmt: skip

    def joint(w):
        return log_density(smooth_plan_dbn, (jnp.asarray(teacher), jnp.asarray(s0), transition),
                           kwargs, {"departure_weights": w})[0]  # fmt: skip

    gradient = np.asarray(jax.grad(joint)(jnp.asarray(weights)))
    assert np.abs(gradient).max() < 1e-2 * np.abs(jax.grad(joint)(jnp.asarray(start))).max()
    assert not np.allclose(weights, start, atol=1e-3)  # it moved, and stopped at the mode
    with pytest.raises(ValueError, match="plan_reach needs plan_basis_steps"):
        PlannerConfig(plan_reach=0.1, plan_basis_steps=None)
