"""Figures 4 and 5: the policy field draws arrows only where the entropy is below threshold."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from npimitate.report.figures.policy import (  # noqa: E402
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
    from npimitate.report.figures.traces import (
        HEAVIER_TRACE,
        TRACE_COLOURS,
        legend_name,
        plot_policy_vs_plan,
    )

    t = np.linspace(0, 1, 40)
    labels = ("open loop", "plan", "policy", HEAVIER_TRACE)
    runs = {
        label: {key: np.sin(t + i) for key in ("z1", "action_z1", "pitch_rate", "cop")}
        for i, label in enumerate(labels)
    }
    fig = plot_policy_vs_plan(runs, mass_kg=0.5)
    assert len(fig.axes) == 4
    for ax in fig.axes:
        names = {legend_name(label, 0.5): label for label in labels}
        assert "baseline" in legend_name("open loop", 0.5)  # the caption names the baseline
        lines = {names[line.get_label()]: line for line in ax.lines}
        assert set(lines) == set(labels)
        for label in labels:
            assert matplotlib.colors.same_color(lines[label].get_color(), TRACE_COLOURS[label])
        assert lines[HEAVIER_TRACE].get_linestyle() == "--"
        assert lines["policy"].get_linestyle() == "-"
    fig.savefig(tmp_path / "fig6.png")
    plt.close(fig)


def load_policy(states):
    """Mean: the posture (phase * (1 + load), cop); summed entropy: 40 load + 4 phase + const."""
    s = np.asarray(states)
    mean = np.column_stack([s[:, 2] * (1.0 + s[:, 1]), s[:, 0]])
    var = np.repeat(0.01 * np.exp(40.0 * s[:, 1:2] + 4.0 * s[:, 2:3]), 2, axis=1)
    return mean, var


def _load_histories():
    phase = np.linspace(0.0, 1.0, 31)  # holds every point of an 11- or 61-point lattice
    return {
        f"{m:g} kg plan": np.column_stack([cop * np.sin(np.pi * phase), np.full(31, load), phase])
        for m, load, cop in ((0.0, 0.0, 0.2), (1.0, 0.136, 0.8))
    }


def test_load_field_interpolates_the_cop_in_load_and_gates_by_entropy(tmp_path):
    from npimitate.report.figures.policy import load_policy_field, plot_load_policy_field

    hist = _load_histories()
    field = load_policy_field(load_policy, hist, [-0.05, 0.0, 0.068, 0.136, 0.3], phases=11)
    assert field["entropy"].shape == (5, 11) and field["mean"].shape == (5, 11, 2)
    peak = np.sin(np.pi * field["phase"])
    # at the histories' loads their own COP; half-way between, the mean of both; held beyond
    np.testing.assert_allclose(field["cop"][1], 0.2 * peak, atol=1e-12)
    np.testing.assert_allclose(field["cop"][2], 0.5 * peak, atol=1e-12)
    np.testing.assert_allclose(field["cop"][3], 0.8 * peak, atol=1e-12)
    np.testing.assert_allclose(field["cop"][0], field["cop"][1])
    np.testing.assert_allclose(field["cop"][4], field["cop"][3])
    np.testing.assert_allclose(field["mean"][..., 1], field["cop"])  # the policy saw that COP
    # sure over the whole motion at load 0, until phase 0.23 at 0.102, nowhere at 0.204
    threshold = float(field["entropy"][1, 0]) + 5.0
    fig = plot_load_policy_field(
        load_policy, hist, {k: v[:, :2] for k, v in hist.items()}, threshold=threshold, paths=3
    )
    left, right = fig.axes[0], fig.axes[1]
    assert len(left.lines) == 2 + 2 * 3  # two posture paths, each load's path thin and thick
    assert len(right.lines) == 2  # the histories' loads
    thick = [line for line in left.lines if line.get_label().startswith("policy at load")]
    drawn = load_policy_field(load_policy, hist, [0.0, 0.102, 0.204], phases=61)
    for line, entropy in zip(thick, drawn["entropy"], strict=True):
        sure = np.isfinite(np.asarray(line.get_ydata(), dtype=float))
        np.testing.assert_array_equal(sure, entropy < threshold)
    sure = [np.isfinite(np.asarray(line.get_ydata(), dtype=float)) for line in thick]
    assert sure[0].all() and not sure[2].any()
    assert sure[1].sum() == np.sum(drawn["phase"] < 0.23) > 0
    fig.savefig(tmp_path / "fig4_load.png")
    plt.close(fig)


def test_load_field_names_a_state_of_the_wrong_width():
    import pytest

    from npimitate.report.figures.policy import load_policy_field, plot_load_policy_field

    with pytest.raises(ValueError, match=r"histories: expected states of shape \(T, 3\)"):
        load_policy_field(load_policy, {"0 kg": np.zeros((5, 4))}, [0.0])
    hist = _load_histories()
    with pytest.raises(ValueError, match="postures: expected the labels"):
        plot_load_policy_field(load_policy, hist, {"other": np.zeros((31, 2))}, threshold=0.0)
