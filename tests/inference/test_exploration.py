"""Constrained exploration: smooth, bounded, seeded perturbations."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.inference.exploration import explore_around, smooth_perturbations


def test_perturbations_are_bounded_smooth_and_seeded():
    scale = np.array([0.2, 0.05])
    a = smooth_perturbations(np.random.default_rng(3), 64, 200, scale, correlation_steps=10)
    b = smooth_perturbations(np.random.default_rng(3), 64, 200, scale, correlation_steps=10)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (64, 200, 2)
    assert np.all(np.abs(a) <= 3 * scale)
    # marginal scale close to the requested one (soft clip shrinks it a little)
    np.testing.assert_allclose(a.std(axis=(0, 1)), scale, rtol=0.2)
    # time-correlated: neighbouring steps nearly equal, white noise would give ~0 correlation
    lag1 = np.corrcoef(a[:, :-1, 0].ravel(), a[:, 1:, 0].ravel())[0, 1]
    assert lag1 > 0.95


def test_explore_around_centres_on_the_plan():
    plan = np.column_stack([np.linspace(0, 1, 50), np.zeros(50)])
    batch = explore_around(plan, np.random.default_rng(0), 400, 0.1, bound=0.15)
    assert batch.shape == (400, 50, 2)
    assert np.all(np.abs(batch - plan) <= 0.15)
    np.testing.assert_allclose(batch.mean(0), plan, atol=0.04)


@pytest.mark.parametrize("bad", [{"scale": -1.0}, {"correlation_steps": 0.0}, {"bound": 0.0}])
def test_bad_settings_are_value_errors(bad):
    kwargs = {"scale": 0.1, "correlation_steps": 5.0, "bound": None, **bad}
    with pytest.raises(ValueError):
        smooth_perturbations(np.random.default_rng(0), 2, 10, **kwargs)


def test_explore_around_fades_the_perturbations_in_from_the_start():
    plan = np.column_stack([np.linspace(0, 1, 60), np.zeros(60)])
    ramped = explore_around(plan, np.random.default_rng(0), 200, 0.1, ramp_steps=16)
    free = explore_around(plan, np.random.default_rng(0), 200, 0.1)
    np.testing.assert_array_equal(ramped[:, 0], np.broadcast_to(plan[0], (200, 2)))  # starts on
    np.testing.assert_array_equal(ramped[:, 16:], free[:, 16:])  # the same draws after the ramp
    spread = np.abs(ramped - plan).mean(axis=(0, 2))
    assert np.all(np.diff(spread[:17]) > 0)  # grows over the ramp
    assert np.abs(free[:, 0] - plan[0]).mean() > 0.05  # without it, the first step jumps
    with pytest.raises(ValueError, match="ramp_steps"):
        explore_around(plan, np.random.default_rng(0), 2, 0.1, ramp_steps=-1)


def test_each_dimension_has_its_own_correlation_and_ramp():
    rng = np.random.default_rng(4)
    a = smooth_perturbations(rng, 200, 300, np.array([0.1, 0.1]), correlation_steps=[5.0, 100.0])

    def lag(k, j):
        return np.corrcoef(a[:, :-k, j].ravel(), a[:, k:, j].ravel())[0, 1]

    # a Gaussian filter of width w correlates steps k apart by exp(-k^2 / (4 w^2))
    assert lag(10, 0) == pytest.approx(np.exp(-100 / 100), abs=0.05)
    assert lag(10, 1) == pytest.approx(np.exp(-100 / 40000), abs=0.02)
    plan = np.zeros((40, 2))
    ramped = explore_around(plan, np.random.default_rng(0), 50, 0.1, ramp_steps=[0.0, 16.0])
    free = explore_around(plan, np.random.default_rng(0), 50, 0.1)
    np.testing.assert_array_equal(ramped[:, :, 0], free[:, :, 0])  # no ramp on the first
    np.testing.assert_array_equal(ramped[:, 0, 1], 0.0)  # the second starts on the plan
    np.testing.assert_array_equal(ramped[:, 16:, 1], free[:, 16:, 1])
