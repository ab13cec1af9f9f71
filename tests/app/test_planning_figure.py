"""Figure 3 (``plot_planning_trials``) draws what the trials did, however early they fell."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from npimitate.report.figures.planning import plot_planning_trials  # noqa: E402


def trials(fail_steps, kinds, T=50):
    rng = np.random.default_rng(0)
    n = len(kinds)
    states = rng.normal(scale=0.3, size=(n, T, 4))
    failed = np.array([s >= 0 for s in fail_steps])
    return xr.Dataset(
        {
            "kind": ("trial", np.array(kinds)),
            "states": (("trial", "time", "state"), states),
            "failed": ("trial", failed),
            "fail_step": ("trial", np.array(fail_steps)),
            "predicted_mean": (("trial", "time", "state"), np.full((n, T, 4), np.nan)),
            "predicted_var": (("trial", "time", "state"), np.full((n, T, 4), np.nan)),
        },
        attrs={"mass_kg": 5.0},
    )


def fall_markers(ax):
    return [line for line in ax.lines if line.get_marker() == "x" and len(line.get_xdata())]


def test_trials_that_fall_at_once_are_still_drawn():
    fig = plot_planning_trials(trials([0, 0, 0], ["explore", "plan", "plan"]), dt=0.1)
    for ax in fig.axes:
        assert ax.get_xlim() == (0.0, 4.9)  # the whole episode
        assert len(fall_markers(ax)) == 2  # one per executed plan, at t = 0
        assert all(line.get_xdata()[0] == 0.0 for line in fall_markers(ax))


def test_a_stable_plan_has_no_fall_marker():
    fig = plot_planning_trials(trials([20, -1], ["plan", "plan"]), dt=0.1)
    for ax in fig.axes:
        markers = fall_markers(ax)
        assert len(markers) == 1 and np.isclose(markers[0].get_xdata()[0], 2.0)
