"""The paper's figures 4 and 5: the policy field over states, and state sequences over time.

Figure 4 is the paper's field over latent postures (``plot_policy_field``) for a state that
begins with the posture. A state of the COP, the load at the start and the phase
(``policy_inputs = "cop+load+phase"``) has no posture to draw a field over; its figure 4
(``plot_load_policy_field``) draws the same policy quantities over what that state holds: the
entropy over phase and load, and the postures the policy steps to at each load.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from npimitate.inference.runtime_policy import gaussian_entropy
from npimitate.sim.lift_task import CONTROL_DT


def _entropy(variance: np.ndarray) -> np.ndarray:
    """Gaussian entropy (nats) of ``variance (m, d_a)``, summed over the action dimensions, as
    the controller's gate measures it."""
    return gaussian_entropy(np.maximum(variance, 1e-300)).sum(axis=1)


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
    entropy = _entropy(var)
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
    latent_dim: int = 2,
):
    """Figure 4: arrows from each state to the policy's next posture where entropy < threshold.

    Args:
        policy: batch callable ``states (m, d_s) -> (mean, variance)``.
        histories: label -> states ``(T, d_s)`` of the training histories (drawn as paths),
            ``latent_dim`` latent coordinates, then the COP, then any other inputs. Inputs other
            than (z1, z2) and the COP, such as an added lean axis or the phase, are taken at each
            lattice point from the nearest history state in (z1, z2): the field shows what the
            policy does at the moment of the motion when the robot would be there.
        threshold: entropy threshold (nats, summed over action dimensions); arrows are drawn
            only below it, the shading shows the entropy everywhere.
        cop: COP value of the slice (default: median COP of the histories).
        grid: lattice size per axis; margin: padding around the histories' range.

    Returns the matplotlib figure.
    """
    import matplotlib.pyplot as plt

    seen = np.vstack([np.asarray(s, dtype=float) for s in histories.values()])
    cop_at = latent_dim
    cop = float(np.median(seen[:, cop_at])) if cop is None else float(cop)
    lo, hi = seen[:, :2].min(0) - margin, seen[:, :2].max(0) + margin
    if seen.shape[1] > 3:
        inner = policy

        def policy(states):  # noqa: F811  (the field's (z1, z2, cop), completed from histories)
            nearest = np.argmin(
                np.sum((states[:, None, :2] - seen[None, :, :2]) ** 2, axis=-1), axis=1
            )
            full = seen[nearest].copy()
            full[:, :2], full[:, cop_at] = states[:, :2], states[:, 2]
            return inner(full)

    field = policy_field(policy, (lo[0], hi[0]), (lo[1], hi[1]), cop=cop, grid=grid)
    fig, ax = plt.subplots(figsize=(7, 5.8))
    shade = ax.pcolormesh(field["z1"], field["z2"], field["entropy"], cmap="Greys", shading="auto")
    bar = fig.colorbar(shade, ax=ax, label="predictive entropy (nats, summed over z1, z2)")
    bar.ax.axhline(threshold, color="tab:blue", lw=2)
    sure = field["entropy"] < threshold
    d = field["mean"][..., :2] - np.stack([field["z1"], field["z2"]], axis=-1)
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


def load_policy_field(
    policy: Callable, histories: Mapping[str, np.ndarray], loads, *, phases: int = 61
) -> dict[str, np.ndarray]:
    """Evaluate a policy of state (cop, load, phase) on a lattice of phases and loads.

    The COP at each lattice point is the histories' filtered COP at that phase, interpolated
    linearly in load between the histories (held at the nearest one outside their loads), so
    the field shows what the policy does where the robot reads what its histories read.

    Args:
        policy: batch callable ``states (m, 3) -> (mean (m, d_a), variance (m, d_a))``.
        histories: label -> states ``(T, 3)`` (cop, load, phase) of the training histories;
            each history's load is constant.
        loads: ``(L,)`` the loads of the lattice.
        phases: lattice size along the phase, 0 to 1.

    Returns ``{"phase": (phases,), "load": (L,), "cop", "entropy": (L, phases), "mean",
    "variance": (L, phases, d_a)}``; entropy is summed over action dimensions (nats).
    """
    states = [np.asarray(v, dtype=float) for v in histories.values()]
    if not states or any(h.ndim != 2 or h.shape[1] != 3 for h in states):
        shapes = [np.shape(h) for h in states]
        raise ValueError(
            f"histories: expected states of shape (T, 3) (cop, load, phase), got {shapes}"
        )
    order = np.argsort([h[0, 1] for h in states])
    history_loads = np.array([states[i][0, 1] for i in order])
    phase = np.linspace(0.0, 1.0, phases)
    cop_of = np.array([np.interp(phase, states[i][:, 2], states[i][:, 0]) for i in order])
    loads = np.asarray(loads, dtype=float)
    cop = np.array([[np.interp(load, history_loads, cop_of[:, k]) for k in range(phases)]
                    for load in loads])  # fmt: skip
    grid = np.column_stack([
        cop.ravel(), np.repeat(loads, phases), np.tile(phase, len(loads))
    ])  # fmt: skip
    mean, var = (np.asarray(v) for v in policy(grid))
    entropy = _entropy(var)
    shape = (len(loads), phases)
    return {
        "phase": phase,
        "load": loads,
        "cop": cop,
        "entropy": entropy.reshape(shape),
        "mean": mean.reshape(shape + (-1,)),
        "variance": var.reshape(shape + (-1,)),
    }


def plot_load_policy_field(
    policy: Callable,
    histories: Mapping[str, np.ndarray],
    postures: Mapping[str, np.ndarray],
    *,
    threshold: float,
    paths: int = 5,
    phases: int = 61,
):
    """Figure 4 for a state of (cop, load, phase): where the gate lets the policy act, and where
    it steps to.

    Left: the postures the policy steps to over the motion (its mean action, in latent space) at
    ``paths`` loads from the lightest history's to beyond the heaviest's (by half their span: for
    histories of 0 and 1.0 kg, up to 1.5 kg), beside the histories' own posture paths; drawn thick
    where the entropy is below the gate's threshold, thin where the gate would hand the step to
    the nominal plan. Right: the entropy over phase and load (from half the span below the
    lightest history's load to a whole span above the heaviest's), the threshold as a contour, the
    histories' loads as lines.

    Args:
        policy: batch callable ``states (m, 3) -> (mean, variance)``.
        histories: label -> states ``(T, 3)`` (cop, load, phase) of the training histories.
        postures: label -> ``(T, 2)`` latent postures of the same histories (same labels).
        threshold: entropy threshold (nats, summed over action dimensions).
        paths: number of loads whose action paths are drawn.
        phases: lattice size along the phase.

    Returns the matplotlib figure.
    """
    import matplotlib.pyplot as plt

    if set(postures) != set(histories):
        raise ValueError(
            f"postures: expected the labels of histories {sorted(histories)}, "
            f"got {sorted(postures)}"
        )
    known = np.array([np.asarray(v, dtype=float)[0, 1] for v in histories.values()])
    lo, hi = known.min(), known.max()
    span = max(hi - lo, 1e-6)
    image = load_policy_field(
        policy, histories, np.linspace(lo - 0.5 * span, hi + span, 61), phases=phases
    )
    drawn = load_policy_field(
        policy, histories, np.linspace(lo, hi + 0.5 * span, paths), phases=phases
    )
    fig, (left, right) = plt.subplots(1, 2, figsize=(11.5, 5))
    shades = plt.get_cmap("autumn")(np.linspace(0.0, 0.7, len(postures)))
    for (label, z), shade in zip(postures.items(), shades, strict=True):
        z = np.asarray(z, dtype=float)
        left.plot(z[:, 0], z[:, 1], color=shade, lw=4, alpha=0.45, label=f"{label} (postures)")
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, paths))
    for load, mean, entropy, colour in zip(
        drawn["load"], drawn["mean"], drawn["entropy"], colours, strict=True
    ):
        left.plot(mean[:, 0], mean[:, 1], color=colour, lw=0.8)
        sure = np.where(entropy < threshold, mean[:, 1], np.nan)
        left.plot(
            mean[:, 0],
            sure,
            color=colour,
            lw=2.2,
            label=f"policy at load {np.round(load, 3) + 0.0:.3f}",
        )
    left.set_xlabel("latent z1 (latent units)")
    left.set_ylabel("latent z2 (latent units)")
    left.set_title("The postures the policy steps to over the motion\n"
                   "thick: below the gate's threshold; thin: the gate hands the step back",
                   fontsize=10)  # fmt: skip
    left.legend(loc="best", fontsize=7, framealpha=0.9)
    shade = right.pcolormesh(
        image["phase"], image["load"], image["entropy"], cmap="Greys", shading="auto"
    )
    bar = fig.colorbar(shade, ax=right, label="predictive entropy (nats, summed over z1, z2)")
    bar.ax.axhline(threshold, color="tab:blue", lw=2)
    right.contour(image["phase"], image["load"], image["entropy"], levels=[threshold],
                  colors="tab:blue", linewidths=1.5)  # fmt: skip
    for label, load in zip(histories, known, strict=True):
        right.axhline(load, color="tab:orange", lw=1, ls="--")
        right.annotate(label, (0.01, load), fontsize=7, va="bottom", color="tab:orange")
    right.set_xlabel("phase of the motion, t / (T - 1)")
    right.set_ylabel("load at the start (sole force over the robot's weight, minus 1)")
    right.set_title("Entropy over phase and load at the histories' COP\n"
                    f"blue: the gate's threshold, {threshold:.2f} nats", fontsize=10)  # fmt: skip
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
