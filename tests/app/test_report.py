from __future__ import annotations

import pytest

from npimitate.report import max_stable_mass, stable_range


def test_max_stable_mass_is_contiguous_from_the_lightest():
    masses = [0.0, 0.1, 0.2, 0.3, 0.4]
    assert max_stable_mass(masses, [True, True, False, True, True]) == 0.1
    assert max_stable_mass(masses, [False, True, True, True, True]) is None
    assert max_stable_mass(masses[::-1], [True, True, False, True, True][::-1]) == 0.1


@pytest.mark.parametrize(
    ("stable", "expected"),
    [
        ([True] * 6, [0.0, 1.0]),
        # two runs holding one trained mass each: the lighter run is reported
        ([True, True, False, True, True, True], [0.0, 0.2]),
        ([False, True, True, True, True, True], [0.2, 1.0]),
        ([False] * 6, None),
    ],
)
def test_stable_range_holds_the_trained_masses(stable, expected):
    masses = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    assert stable_range(masses, stable, trained_on_kg=[0.0, 1.0]) == expected


def test_stable_range_prefers_the_run_holding_both_trained_masses():
    masses = [0.0, 0.5, 1.0, 1.5]
    assert stable_range(masses, [True, True, True, False], [0.0, 1.0]) == [0.0, 1.0]
    assert stable_range(masses, [True, False, True, True], [0.0, 1.0]) == [0.0, 0.0]


def test_fallback_share_counts_the_executed_steps_only():
    import numpy as np

    from npimitate.experiment import fallback_share

    gated = np.array([True, False, True, False, False, False])
    assert fallback_share(gated, -1) == pytest.approx(2 / 6)  # no fall: all six steps
    assert fallback_share(gated, 2) == pytest.approx(2 / 3)  # fell at step 2: steps 0-2
    assert fallback_share(gated, 0) == 1.0
