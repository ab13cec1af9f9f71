"""The paper's figures 4 and 5: the policy field over states, and state sequences over time."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from npimitate.sim.lift_task import CONTROL_DT


def policy_field(
    policy: Callable, z1_range, z2_range, *, cop: float = 0.0, grid: int = 21
) -> dict[str, np.ndarray]:
    """Evaluate a policy on a ``grid x grid`` lattice of latent postures at one COP value.

    Args:
        policy: batch callable ``states (m, 3) -> (mean (m, 2), variance (m, 2))``
            (e.g. ``RuntimePolicy.batch`` or ``GPPolicyFit.predict``).
        z1_range, z2_range: ``(low, high)`` of the lattice.
        cop: the COP value of the slice (the state's third coordinate).

    Returns ``{"z1", "z2": (grid, grid), "mean", "variance": (grid, grid, 2),
    "entropy": (grid, grid)}``; entropy is summed over action dimensions (nats).
    """
    g1, g2 = np.meshgrid(np.linspace(*z1_range, grid), np.linspace(*z2_range, grid))
    states = np.column_stack([g1.ravel(), g2.ravel(), np.full(g1.size, float(cop))])
    mean, var = (np.asarray(v) for v in policy(states))
    entropy = 0.5 * np.log(2 * np.pi * np.e * np.maximum(var, 1e-300)).sum(axis=1)
    return {
        "z1": g1,
        "z2": g2,
        "mean": mean.reshape(grid, grid, -1),
        "variance": var.reshape(grid, grid, -1),
        "entropy": entropy.reshape(grid, grid),
    }


def plot_policy_field(
    policy: Callable,
    histories: Mapping[str, np.ndarray],
    *,
    threshold: float,
    cop: float | None = None,
    grid: int = 21,
    margin: float = 0.3,
):
    """Figure 4: arrows from each state to the policy's next posture where entropy < threshold.

    Args:
        policy: batch callable ``states (m, d_s) -> (mean, variance)``.
        histories: label -> states ``(T, d_s)`` of the training histories (drawn as paths).
            Inputs after (z1, z2, cop), such as the phase, are taken at each lattice point from
            the nearest history state in (z1, z2): the field shows what the policy does at the
            moment of the motion when the robot would be there.
        threshold: entropy threshold (nats, summed over action dimensions); arrows are drawn
            only below it, the shading shows the entropy everywhere.
        cop: COP value of the slice (default: median COP of the histories).
        grid: lattice size per axis; margin: padding around the histories' range.

    Returns the matplotlib figure.
    """
    import matplotlib.pyplot as plt

    seen = np.vstack([np.asarray(s, dtype=float) for s in histories.values()])
    cop = float(np.median(seen[:, 2])) if cop is None else float(cop)
    lo, hi = seen[:, :2].min(0) - margin, seen[:, :2].max(0) + margin
    if seen.shape[1] > 3:
        extra = seen[:, 3:]
        inner = policy

        def policy(states):  # noqa: F811  (the field's 3-D states, completed from the histories)
            nearest = np.argmin(
                np.sum((states[:, None, :2] - seen[None, :, :2]) ** 2, axis=-1), axis=1
            )
            return inner(np.column_stack([states, extra[nearest]]))

    field = policy_field(policy, (lo[0], hi[0]), (lo[1], hi[1]), cop=cop, grid=grid)
    fig, ax = plt.subplots(figsize=(7, 5.8))
    shade = ax.pcolormesh(field["z1"], field["z2"], field["entropy"], cmap="Greys", shading="auto")
    bar = fig.colorbar(shade, ax=ax, label="predictive entropy (nats, summed over z1, z2)")
    bar.ax.axhline(threshold, color="tab:blue", lw=2)
    sure = field["entropy"] < threshold
    d = field["mean"] - np.stack([field["z1"], field["z2"]], axis=-1)
    ax.quiver(
        field["z1"][sure],
        field["z2"][sure],
        d[..., 0][sure],
        d[..., 1][sure],
        color="tab:blue",
        angles="xy",
        scale_units="xy",
        scale=1.0,
        width=0.004,
        label=f"policy: step to the next posture (entropy < {threshold:.2f} nats)",
    )
    for label, states in histories.items():
        s = np.asarray(states)
        ax.plot(s[:, 0], s[:, 1], lw=1.5, label=label)
    ax.set_xlabel("latent z1 (latent units)")
    ax.set_ylabel("latent z2 (latent units)")
    ax.set_title(
        f"Policy field at front-back COP = {cop:.2f} (normalised, -1 heel to +1 toe)\n"
        "shading: predictive entropy; blue mark on the colour bar: the gate threshold",
        fontsize=10,
    )
    ax.legend(loc="best", fontsize=8, framealpha=0.9)
    fig.tight_layout()
    return fig


def plot_state_sequences(
    histories: Mapping[str, np.ndarray], policy_run: Mapping[str, np.ndarray] | None = None
):
    """Figure 5: the state sequences (z1, z2, COP over time) of the histories and a policy run.

    Args:
        histories: label -> states ``(T, 3)`` (e.g. ``{"0.0 kg plan": ..., "1.0 kg plan": ...}``).
        policy_run: label -> states ``(T, 3)`` of closed-loop policy runs (dashed).

    Returns the matplotlib figure.
    """
    import matplotlib.pyplot as plt

    names = ("latent z1", "latent z2", "front-back COP\n(-1 heel, +1 toe)")
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7), sharex=True)
    runs = [(k, v, "-") for k, v in histories.items()]
    runs += [(k, v, "--") for k, v in (policy_run or {}).items()]
    for label, states, style in runs:
        s = np.asarray(states, dtype=float)
        t = np.arange(len(s)) * CONTROL_DT
        for i, ax in enumerate(axes):
            ax.plot(t, s[:, i], style, lw=1.4, label=label if i == 0 else None)
    for ax, name in zip(axes, names, strict=True):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig
