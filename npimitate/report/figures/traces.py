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


def legend_name(label: str, mass_kg: float) -> str:
    """The legend's name of a run ``label`` of figure 6 at ``mass_kg``: each names its
    controller, the 0 kg plan as the paper's baseline."""
    names = {"open loop": "0 kg plan, open loop (the paper's baseline)",
             "plan": f"plan for {mass_kg:g} kg", "policy": "GP policy"}  # fmt: skip
    return names.get(label, label)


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
                    label=legend_name(label, mass_kg), lw=1.4)  # fmt: skip
        ax.set_ylabel(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"The GP policy vs the {mass_kg:g} kg plan, beside the training plans run open "
                 "loop", fontsize=11)
    fig.tight_layout()
    return fig
