import numpy as np
import pytest

from npimitate.experiment.calibration import Calibration, brier_score, start_offsets, thinned_draws


def test_brier_score_closed_forms():
    outcomes = np.array([[1, 0, 1], [1, 0, 0]])
    # a sure forecast that is right scores 0, one that is wrong 1
    assert brier_score([1.0, 0.0, 1.0], [[1, 0, 1]]) == 0.0
    assert brier_score([0.0, 1.0, 0.0], [[1, 0, 1]]) == pytest.approx(1.0)
    # a constant 0.5 scores 0.25 whatever happens
    assert brier_score([0.5, 0.5, 0.5], outcomes) == pytest.approx(0.25)
    # by hand: (0.8-1)^2, (0.2-0)^2, (0.6-1)^2 ; (0.8-1)^2, (0.2-0)^2, (0.6-0)^2
    by_hand = (0.04 + 0.04 + 0.16 + 0.04 + 0.04 + 0.36) / 6
    assert brier_score([0.8, 0.2, 0.6], outcomes) == pytest.approx(by_hand)


def test_brier_score_rejects_mismatched_input():
    with pytest.raises(ValueError, match=r"outcomes: expected shape \(runs, 2\)"):
        brier_score([0.5, 0.5], [[1, 0, 1]])
    with pytest.raises(ValueError, match=r"probability: expected values in \[0, 1\]"):
        brier_score([1.5], [[1]])


def test_thinned_draws_spread_over_the_chains():
    assert thinned_draws(400, 5) == [0, 99, 199, 299, 399]
    assert thinned_draws(3, 8) == [0, 1, 2]
    with pytest.raises(ValueError, match="at least 1 draw"):
        thinned_draws(10, 0)


def test_record_carries_rates_and_brier():
    predicted = np.array([[1, 1, 0], [1, 0, 0]], dtype=bool)
    measured = np.array([[1, 1, 0], [1, 1, 1], [1, 0, 0], [1, 1, 0]], dtype=bool)
    unperturbed = np.array([True, True, False])
    cal = Calibration([0.0, 0.5, 1.0], predicted, measured, unperturbed, [0, 9], 0.1, 0.02)
    record = cal.record()
    assert record["predicted_probability"] == [1.0, 0.5, 0.0]
    assert record["measured_rate"] == [1.0, 0.75, 0.25]
    assert record["brier"] == pytest.approx(brier_score([1.0, 0.5, 0.0], measured))
    assert record["runs"] == 4 and record["draws"] == [0, 9]
    # one try's forecast: 1, 1, 0 against rates 1, 0.75, 0.25
    assert record["brier_unperturbed"] == pytest.approx((0 + 0.25 + 0.25) / 3)


def test_start_offsets_have_the_asked_spread():
    offsets = start_offsets(4000, 0.02, np.random.default_rng(0))
    assert offsets.shape == (4000, 25)
    assert offsets.std() == pytest.approx(0.02, rel=0.02)
