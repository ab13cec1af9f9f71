"""The paper's figure 6: the online policy against the planned actions and sensor readings."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from npimitate.sim.lift_task import CONTROL_DT

HEAVIER_TRACE = "heavier plan, open loop"
"""Label of the heaviest training plan run open loop at the mass (not in the paper's figure)."""

# Colours of the paper's figure 6: 0 kg plan red, offline plan for the test mass blue, policy
# green; the heavier training plan, which the paper does not draw, grey and dashed.
TRACE_COLOURS = {
    "open loop": "tab:red", "plan": "tab:blue", "policy": "tab:green", HEAVIER_TRACE: "tab:gray",
}  # fmt: skip
TRACE_STYLES = {HEAVIER_TRACE: "--"}


def plot_policy_vs_plan(runs: Mapping[str, Mapping[str, np.ndarray]], *, mass_kg: float):
    """Four panels over time: latent state z1, action z1, pitch-rate gyro, COP.

    Args:
        runs: label -> {"z1": (T,), "action_z1": (T,), "pitch_rate": (T,), "cop": (T,)}; labels
            "open loop" (the 0 kg plan executed at ``mass_kg``), "plan" (the offline plan for
            ``mass_kg``) and "policy" (the learned policy at ``mass_kg``) get the paper's colours.
        mass_kg: the evaluated mass, for the title.
    """
    import matplotlib.pyplot as plt

    panels = (
        ("z1", "(a) latent state z1"),
        ("action_z1", "(b) action z1"),
        ("pitch_rate", "(c) pitch-rate gyro (rad/s)"),
        ("cop", "(d) front-back COP (normalised)"),
    )
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 8.5), sharex=True)
    for ax, (key, title) in zip(axes, panels, strict=True):
        for label, run in runs.items():
            values = np.asarray(run[key], dtype=float)
            t = np.arange(len(values)) * CONTROL_DT
            ax.plot(t, values, TRACE_STYLES.get(label, "-"), color=TRACE_COLOURS.get(label),
                    label=label, lw=1.4)  # fmt: skip
        ax.set_ylabel(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Policy vs planned actions and sensor readings at {mass_kg:g} kg")
    fig.tight_layout()
    return fig
