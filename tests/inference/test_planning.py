"""The planning loop on the real simulator, with tiny settings."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from npimitate.demonstration import load_demonstration
from npimitate.inference.planning import PlannerConfig, plan_for_mass
from npimitate.inference.posture_fit import fit_latent_space
from npimitate.plan_io import read_history, read_trials, write_planning_result

TINY = dataclasses.replace(
    PlannerConfig.quick(), max_trials=2, explore_rollouts=2, train_size=200, hyper_size=100,
    inducing_size=32, dynamics_steps=30, map_steps=60, posterior_steps=30, posterior_draws=10,
    predictive_paths=8,
)  # fmt: skip


@pytest.fixture(scope="module")
def teacher():
    demo = load_demonstration("builtin")
    latent = fit_latent_space(demo.joint_angles, 2, rng_key=jax.random.PRNGKey(0), num_steps=300)
    return np.asarray(latent.encode(demo.joint_angles)), latent


@pytest.mark.slow
def test_loop_terminates_records_every_trial_and_round_trips(teacher, tmp_path):
    path, latent = teacher
    events = []
    result = plan_for_mass(0.0, path, latent, seed=0, config=TINY,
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
    write_planning_result(tmp_path, result)
    actions, states, mass = read_history(tmp_path)
    np.testing.assert_allclose(actions, result.plan)
    np.testing.assert_allclose(states, result.history_states)
    assert mass == 0.0
    assert read_trials(tmp_path).sizes["trial"] == len(result.trials)


@pytest.mark.slow
def test_impossible_mass_gives_no_stable_plan_in_bounded_time(teacher):
    path, latent = teacher
    config = dataclasses.replace(TINY, max_trials=2, time_limit_s=120.0)
    result = plan_for_mass(5.0, path, latent, seed=1, config=config)
    assert not result.stable
    assert result.reason in ("trial budget spent", "time limit")
    assert result.plan_trials <= 2 and result.posterior is None
    assert all(t.failed for t in result.trials if t.kind == "plan")
    assert result.seconds < 240


def test_bad_mass_and_teacher_are_value_errors(teacher):
    path, latent = teacher
    with pytest.raises(ValueError, match="mass"):
        plan_for_mass(-1.0, path, latent, config=TINY)
    with pytest.raises(ValueError, match="teacher"):
        plan_for_mass(0.0, path[:, 0], latent, config=TINY)
    with pytest.raises(ValueError, match="inducing_size"):
        PlannerConfig(inducing_size=500, hyper_size=200)
