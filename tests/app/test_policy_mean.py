"""The GP policy's prior mean (``policy_mean``): the paper's first, the posture mean where the
paper's lifts no training mass set; records, settings and bad values named."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.experiment import (
    LiftExperimentConfig,
    check_policy_mean,
    choose_policy,
    fit_policies,
    fit_policy_as_configured,
    prior_means_of,
)
from tests.app.test_policy_noise import two_histories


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
    assert "--policy-mean" not in LiftExperimentConfig().command_line()
    assert "--policy-mean zero" in LiftExperimentConfig(policy_mean="zero").command_line()
    for bad in ("linear", "Zero", ""):
        with pytest.raises(ValueError, match="policy_mean: expected one of"):
            check_policy_mean(bad)
        with pytest.raises(ValueError, match="policy_mean"):
            LiftExperimentConfig(policy_mean=bad)


def test_a_held_prior_mean_and_noise_fit_without_the_robot():
    histories = two_histories()
    (gp, _, holdout), tried = fit_policy_as_configured(
        None, None, histories, noise=0.01, policy_mean="posture", restarts=1, margin=2.0
    )
    assert tried is None and gp.prior_mean == "posture"
    paper, _, paper_holdout = fit_policies(histories, noise=0.01, restarts=1)
    assert paper.prior_mean == "zero"
    # the hold-out MSE is of the actions themselves for either mean, so the two compare
    assert np.isfinite(holdout["gp"]) and np.isfinite(paper_holdout["gp"])
    assert holdout["linear"] == pytest.approx(paper_holdout["linear"])


def test_a_held_noise_with_select_tries_each_prior_mean_at_that_noise(monkeypatch):
    from npimitate import experiment

    fitted = []

    def fake_fit(histories, **settings):
        fitted.append((settings["prior_mean"], settings["noise"]))
        return (object(), None, None)

    monkeypatch.setattr(experiment, "fit_policies", fake_fit)
    monkeypatch.setattr(experiment, "policy_controller", lambda *a, **k: object())
    monkeypatch.setattr(experiment, "policy_sweep", lambda controller, masses, steps: (masses,))
    monkeypatch.setattr(experiment, "completed_lifts", lambda result, *a: [False for _ in result])
    _, tried = fit_policy_as_configured(None, None, two_histories(), noise=0.02,
                                        policy_mean="select", margin=2.0)  # fmt: skip
    assert [(t["prior_mean"], t["noise_variance"]) for t in tried] == [
        ("zero", 0.02), ("posture", 0.02),
    ]  # fmt: skip
    # nothing lifts: the paper's mean at the default noise is fitted last
    assert fitted[-1] == ("zero", experiment.POLICY_NOISE_VARIANCE)
