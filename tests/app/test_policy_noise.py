"""The GP policy's noise setting (``npimitate.experiment.policy_choice.POLICY_NOISE_VARIANCE``):
held
where it is given, fitted with ``"map"``, and bad values refused by name; and its prior mean
(``policy_mean``): the paper's first, the posture mean where the paper's lifts no training set."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest

from npimitate.experiment import (
    POLICY_NOISE_VARIANCE,
    History,
    LiftExperimentConfig,
    check_policy_mean,
    check_policy_noise,
    choose_noise,
    choose_policy,
    fit_policies,
    fit_policy_as_configured,
    noise_prior,
    noise_variances,
    prior_means_of,
)

KEY = jax.random.PRNGKey(0)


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
    fit, _, holdout = fit_policies(two_histories(), noise=0.02, restarts=1, key=KEY)
    assert noise_variances(fit) == [0.02, 0.02]
    assert all("noise_variance" not in h for h in fit.hyperparameters)
    assert math.isfinite(holdout["gp"])


def test_map_noise_is_fitted_and_the_default_is_held():
    fitted, _, _ = fit_policies(two_histories(), noise="map", restarts=1, key=KEY)
    values = noise_variances(fitted)
    assert all("noise_variance" in h for h in fitted.hyperparameters)
    # noiseless histories: type-II MAP takes the noise far below the held default
    assert all(0 < v < 0.1 * POLICY_NOISE_VARIANCE for v in values), values
    held, _, _ = fit_policies(two_histories(), restarts=1, key=KEY)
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
    from npimitate.experiment import policy_choice

    histories = two_histories()
    histories = [histories[0], histories[1], histories[1], histories[0]]
    swept, nominals = [], []

    def fake_controller(latent, gp, hist, nominal, margin, servo):
        nominals.append(nominal)
        return object()

    def fake_sweep(controller, masses, steps, **kwargs):
        swept.append(list(masses))
        return (masses,)

    monkeypatch.setattr(policy_choice, "fit_policies", lambda *a, **k: (object(), None, None))
    monkeypatch.setattr(policy_choice, "policy_controller", fake_controller)
    monkeypatch.setattr(policy_choice, "policy_sweep", fake_sweep)
    lifts_at_0kg_only = lambda result, *a: [m == 0.0 for m in result]  # noqa: E731
    monkeypatch.setattr(policy_choice, "completed_lifts", lifts_at_0kg_only)
    noise, tried, _ = policy_choice.select_policy_noise(
        None, None, histories, grid=(0.003, 0.03), key=KEY
    )
    assert swept == [[0.0, 0.5]] * 2  # each training mass once per grid value
    assert all(n is histories[0].actions for n in nominals)
    assert [t["lifts"] for t in tried] == [[True, False], [True, False]]
    assert noise == 0.03  # both fail at 0.5 kg: the larger of the two that lift 0 kg, not refitted
    swept.clear()
    lifts_none = lambda result, *a: [False for _ in result]  # noqa: E731
    monkeypatch.setattr(policy_choice, "completed_lifts", lifts_none)
    noise, tried, _ = policy_choice.select_policy_noise(
        None, None, histories, grid=(0.003, 0.03), key=KEY
    )
    assert noise == POLICY_NOISE_VARIANCE and swept == [[0.0, 0.5]] * 3  # the fallback, refitted


def test_the_first_prior_mean_that_lifts_every_training_mass_is_kept():
    asked = []

    def lifts(mean, noise):
        asked.append((mean, noise))
        return [True, mean == "posture" and noise <= 0.01]

    mean, noise, tried = choose_policy(("zero", "posture"), (0.001, 0.03, 0.01), lifts, 0.5)
    assert (mean, noise) == ("posture", 0.01)
    # the paper's mean over the whole grid first, largest noise first; no more once one lifts
    assert asked == [("zero", 0.03), ("zero", 0.01), ("zero", 0.001),
                     ("posture", 0.03), ("posture", 0.01)]  # fmt: skip
    assert tried[0] == {"prior_mean": "zero", "noise_variance": 0.03, "lifts": [True, False]}
    assert tried[-1] == {"prior_mean": "posture", "noise_variance": 0.01, "lifts": [True, True]}


def test_the_paper_mean_is_kept_when_it_lifts_and_the_posture_mean_is_not_tried():
    asked = []

    def lifts(mean, noise):
        asked.append(mean)
        return [True, True]

    assert choose_policy(("zero", "posture"), (0.01,), lifts)[:2] == ("zero", 0.01)
    assert asked == ["zero"]


def test_when_none_lifts_all_the_most_lifts_win_and_ties_keep_the_earlier_prior_mean():
    lifted = {("zero", 0.03): [True, False], ("zero", 0.01): [False, False],
              ("posture", 0.03): [False, True], ("posture", 0.01): [True, True, False]}  # fmt: skip
    mean, noise, _ = choose_policy(("zero", "posture"), (0.01, 0.03), lambda m, n: lifted[m, n])
    assert (mean, noise) == ("posture", 0.01)  # two lifts beat one
    del lifted["posture", 0.01]
    lifted["posture", 0.01] = [False, False]
    assert choose_policy(("zero", "posture"), (0.01, 0.03), lambda m, n: lifted[m, n])[:2] == (
        "zero", 0.03,
    )  # fmt: skip
    none = choose_policy(("zero", "posture"), (0.01,), lambda m, n: [False], default=0.5)
    assert none[:2] == ("zero", 0.5)
    with pytest.raises(ValueError, match="prior_means"):
        choose_policy((), (0.01,), lambda m, n: [True])


def test_policy_mean_settings_and_bad_values():
    assert LiftExperimentConfig().policy_mean == "select"
    assert prior_means_of("select") == ("zero", "posture")
    assert prior_means_of("posture") == ("posture",)
    for bad in ("linear", "Zero", ""):
        with pytest.raises(ValueError, match="policy_mean: expected one of"):
            check_policy_mean(bad)
        with pytest.raises(ValueError, match="policy_mean"):
            LiftExperimentConfig(policy_mean=bad)


def test_a_held_prior_mean_and_noise_fit_without_the_robot():
    histories = two_histories()
    (gp, _, holdout), tried = fit_policy_as_configured(
        None, None, histories, noise=0.01, policy_mean="posture", restarts=1, margin=2.0,
        key=KEY,
    )
    assert tried is None and gp.prior_mean == "posture"
    paper, _, paper_holdout = fit_policies(histories, noise=0.01, restarts=1, key=KEY)
    assert paper.prior_mean == "zero"
    # the hold-out MSE is of the actions themselves for either mean, so the two compare
    assert np.isfinite(holdout["gp"]) and np.isfinite(paper_holdout["gp"])
    assert holdout["linear"] == pytest.approx(paper_holdout["linear"])


def test_a_held_noise_with_select_tries_each_prior_mean_at_that_noise(monkeypatch):
    from npimitate.experiment import policy_choice

    fitted = []

    def fake_fit(histories, **settings):
        fitted.append((settings["prior_mean"], settings["noise"]))
        return (object(), None, None)

    monkeypatch.setattr(policy_choice, "fit_policies", fake_fit)
    monkeypatch.setattr(policy_choice, "policy_controller", lambda *a, **k: object())
    monkeypatch.setattr(
        policy_choice, "policy_sweep", lambda controller, masses, steps, **_: (masses,)
    )
    lifts_none = lambda result, *a: [False for _ in result]  # noqa: E731
    monkeypatch.setattr(policy_choice, "completed_lifts", lifts_none)
    _, tried = fit_policy_as_configured(None, None, two_histories(), noise=0.02,
                                        policy_mean="select", margin=2.0, key=KEY)  # fmt: skip
    assert [(t["prior_mean"], t["noise_variance"]) for t in tried] == [
        ("zero", 0.02), ("posture", 0.02),
    ]  # fmt: skip
    # nothing lifts: the paper's mean at the default noise is fitted last
    assert fitted[-1] == ("zero", policy_choice.POLICY_NOISE_VARIANCE)
