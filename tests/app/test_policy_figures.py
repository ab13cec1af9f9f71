"""Figures 4 and 5: the policy field draws arrows only where the entropy is below threshold."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from npimitate.figures.policy import (  # noqa: E402
    plot_policy_field,
    plot_state_sequences,
    policy_field,
)


def toy_policy(states):
    """Mean: a rotation; variance grows with distance from the origin."""
    s = np.asarray(states)
    mean = s[:, :2] @ np.array([[0.9, -0.2], [0.2, 0.9]])
    var = np.repeat(0.01 * (1 + np.sum(s[:, :2] ** 2, axis=1, keepdims=True) ** 2), 2, axis=1)
    return mean, var


def test_field_entropy_and_arrows_follow_threshold(tmp_path):
    field = policy_field(toy_policy, (-2, 2), (-2, 2), grid=11)
    assert field["mean"].shape == (11, 11, 2) and field["entropy"].shape == (11, 11)
    centre, corner = field["entropy"][5, 5], field["entropy"][0, 0]
    assert centre < corner
    threshold = 0.5 * (centre + corner)
    t = np.linspace(0, np.pi, 50)
    hist = {"0 kg": np.column_stack([np.cos(t), np.sin(t), 0.1 * np.sin(t)])}
    fig = plot_policy_field(toy_policy, hist, threshold=threshold, grid=11)
    quiver = next(c for c in fig.axes[0].collections if type(c).__name__ == "Quiver")
    sure = (
        policy_field(toy_policy, *_ranges(hist), cop=float(np.median(hist["0 kg"][:, 2])), grid=11)[
            "entropy"
        ]
        < threshold
    )
    assert 0 < quiver.N == int(sure.sum()) < sure.size
    fig.savefig(tmp_path / "fig4.png")
    plt.close(fig)
    fig5 = plot_state_sequences(hist, {"policy 0.5 kg": hist["0 kg"] * 1.1})
    assert len(fig5.axes[0].lines) == 2
    fig5.savefig(tmp_path / "fig5.png")
    plt.close(fig5)


def _ranges(hist, margin=0.3):
    s = np.vstack(list(hist.values()))
    lo, hi = s[:, :2].min(0) - margin, s[:, :2].max(0) + margin
    return (lo[0], hi[0]), (lo[1], hi[1])


def test_policy_vs_plan_draws_each_run_in_its_colour_and_the_heavier_plan_dashed(tmp_path):
    from npimitate.figures.traces import HEAVIER_TRACE, TRACE_COLOURS, plot_policy_vs_plan

    t = np.linspace(0, 1, 40)
    labels = ("open loop", "plan", "policy", HEAVIER_TRACE)
    runs = {
        label: {key: np.sin(t + i) for key in ("z1", "action_z1", "pitch_rate", "cop")}
        for i, label in enumerate(labels)
    }
    fig = plot_policy_vs_plan(runs, mass_kg=0.5)
    assert len(fig.axes) == 4
    for ax in fig.axes:
        lines = {line.get_label(): line for line in ax.lines}
        assert set(lines) == set(labels)
        for label in labels:
            assert matplotlib.colors.same_color(lines[label].get_color(), TRACE_COLOURS[label])
        assert lines[HEAVIER_TRACE].get_linestyle() == "--"
        assert lines["policy"].get_linestyle() == "-"
    fig.savefig(tmp_path / "fig6.png")
    plt.close(fig)
