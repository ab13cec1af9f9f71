"""The GP policy's noise setting (``npimitate.experiment.POLICY_NOISE_VARIANCE``): held where it is
given, fitted with ``"map"``, and bad values refused by name."""

from __future__ import annotations

import math

import numpy as np
import pytest

from npimitate.experiment import (
    POLICY_NOISE_VARIANCE,
    History,
    LiftExperimentConfig,
    check_policy_noise,
    choose_noise,
    fit_policies,
    noise_prior,
    noise_variances,
)


def two_histories(steps: int = 40) -> list[History]:
    """Two deterministic histories, as a simulator gives them: actions a smooth function of the
    phase, shifted with the mass, states (z1, z2, cop, phase)."""
    phase = np.linspace(0.0, 1.0, steps)
    histories = []
    for mass in (0.0, 0.5):
        actions = np.column_stack([np.sin(3 * phase) + mass, np.cos(2 * phase) - 0.5 * mass])
        states = np.column_stack(
            [actions[:, 0] - 0.05, actions[:, 1], 0.2 + mass + 0 * phase, phase]
        )
        histories.append(History(mass, states, actions))
    return histories


def test_fit_policies_holds_the_noise_it_is_given():
    fit, _, holdout = fit_policies(two_histories(), noise=0.02, restarts=1)
    assert noise_variances(fit) == [0.02, 0.02]
    assert all("noise_variance" not in h for h in fit.hyperparameters)
    assert math.isfinite(holdout["gp"])


def test_map_noise_is_fitted_and_the_default_is_held():
    fitted, _, _ = fit_policies(two_histories(), noise="map", restarts=1)
    values = noise_variances(fitted)
    assert all("noise_variance" in h for h in fitted.hyperparameters)
    # noiseless histories: type-II MAP takes the noise far below the held default
    assert all(0 < v < 0.1 * POLICY_NOISE_VARIANCE for v in values), values
    held, _, _ = fit_policies(two_histories(), restarts=1)
    assert noise_variances(held) == [POLICY_NOISE_VARIANCE] * 2


@pytest.mark.parametrize("bad", [0.0, -1e-3, float("nan"), float("inf"), "mle", "MAP"])
def test_bad_noise_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="policy_noise"):
        check_policy_noise(bad)
    with pytest.raises(ValueError, match="policy_noise"):
        LiftExperimentConfig(policy_noise=bad)


def test_choose_noise_takes_the_largest_that_lifts_every_training_mass():
    asked = []

    def lifts(noise):
        asked.append(noise)
        return [True, noise <= 0.01]  # too smooth a policy stops lifting the heavy mass

    noise, tried = choose_noise([0.001, 0.03, 0.01], lifts, default=0.5)
    assert noise == 0.01
    assert asked == [0.03, 0.01]  # largest first, and no further once one passes
    assert tried == [{"noise_variance": 0.03, "lifts": [True, False]},
                     {"noise_variance": 0.01, "lifts": [True, True]}]  # fmt: skip


def test_choose_noise_keeps_the_one_that_lifts_the_most_training_masses_when_none_lifts_all():
    lifted = {0.03: [True, False, False], 0.01: [True, True, False], 0.003: [False, True, True],
              0.001: [False, False, False]}  # fmt: skip
    noise, tried = choose_noise(list(lifted), lambda noise: lifted[noise], default=0.5)
    assert noise == 0.01  # two of three, the larger of the two that do
    assert [t["noise_variance"] for t in tried] == [0.03, 0.01, 0.003, 0.001]


def test_choose_noise_falls_back_to_the_default_when_none_lifts_any():
    noise, tried = choose_noise([0.001, 0.01], lambda noise: [False, False], default=0.5)
    assert noise == 0.5 and [t["noise_variance"] for t in tried] == [0.01, 0.001]
    assert choose_noise([], lambda noise: [True], default=0.5) == (0.5, [])


def test_select_is_a_setting_not_a_prior():
    assert check_policy_noise("select") == "select"
    assert LiftExperimentConfig().policy_noise == "select"  # the experiment's default
    with pytest.raises(ValueError, match="select_policy_noise"):
        noise_prior("select")


def test_selection_runs_each_training_mass_once_with_the_first_plan_as_nominal(monkeypatch):
    """Histories that share a mass (noise-injected ones) add training data, not closed-loop
    checks; the closed loop itself is stubbed here (the lift tests run it for real)."""
    from npimitate import experiment

    histories = two_histories()
    histories = [histories[0], histories[1], histories[1], histories[0]]
    swept, nominals = [], []

    def fake_controller(latent, gp, hist, nominal, margin):
        nominals.append(nominal)
        return object()

    def fake_sweep(controller, masses, steps):
        swept.append(list(masses))
        return (masses,)

    monkeypatch.setattr(experiment, "fit_policies", lambda *a, **k: (object(), None, None))
    monkeypatch.setattr(experiment, "policy_controller", fake_controller)
    monkeypatch.setattr(experiment, "policy_sweep", fake_sweep)
    lifts_at_0kg_only = lambda result, *a: [m == 0.0 for m in result]  # noqa: E731
    monkeypatch.setattr(experiment, "completed_lifts", lifts_at_0kg_only)
    noise, tried, _ = experiment.select_policy_noise(None, None, histories, grid=(0.003, 0.03))
    assert swept == [[0.0, 0.5]] * 2  # each training mass once per grid value
    assert all(n is histories[0].actions for n in nominals)
    assert [t["lifts"] for t in tried] == [[True, False], [True, False]]
    assert noise == 0.03  # both fail at 0.5 kg: the larger of the two that lift 0 kg, not refitted
    swept.clear()
    monkeypatch.setattr(experiment, "completed_lifts", lambda result, *a: [False for _ in result])
    noise, tried, _ = experiment.select_policy_noise(None, None, histories, grid=(0.003, 0.03))
    assert noise == POLICY_NOISE_VARIANCE and swept == [[0.0, 0.5]] * 3  # the fallback, refitted
