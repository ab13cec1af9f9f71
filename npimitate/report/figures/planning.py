"""The paper's figure 3: dynamics-sensor feedback of every trial of the planner.

Top: the pitch-rate gyro; bottom: the front-back centre of pressure. Executed plans that failed are
red, drawn up to the step where they fell (marked x), the stable one green; exploration rollouts
are thin grey;
the model's prediction for the final plan is blue with its 90 % band.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.figure import Figure

from npimitate.io.runfolder import atomic_path

_Z90 = 1.6448536269514722
_SIGNALS = (
    ("pitch_rate", -1, "pitch-rate gyro (rad/s)"),
    ("cop", -2, "front-back COP\n(-1 heel, +1 toe)"),
)


def plot_planning_trials(trials, *, dt: float = 0.032, title: str | None = None) -> Figure:
    """Figure 3 from an ``xr.Dataset`` of trials (``npimitate.io.plan_io.trials_dataset``).

    Args:
        trials: dataset with ``kind (trial,)``, ``states (trial, time, state)``, ``failed``,
            ``fail_step``, ``predicted_mean`` and ``predicted_var (trial, time, state)``.
        dt: control period (s) for the time axis.
    """
    fig = Figure(figsize=(8, 6), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    kinds = trials["kind"].values
    states = trials["states"].values
    failed = trials["failed"].values.astype(bool)
    fail_step = trials["fail_step"].values
    T = states.shape[1]
    time = np.arange(T) * dt
    plans = np.flatnonzero(kinds == "plan")
    for ax, (_name, index, label) in zip(axes, _SIGNALS, strict=True):
        for i in np.flatnonzero(kinds == "explore"):
            end = fail_step[i] + 1 if failed[i] and fail_step[i] >= 0 else T
            ax.plot(time[:end], states[i, :end, index], color="0.75", lw=0.5, zorder=1)
        for i in plans:
            end = fail_step[i] + 1 if failed[i] and fail_step[i] >= 0 else T
            colour = "tab:red" if failed[i] else "tab:green"
            ax.plot(time[:end], states[i, :end, index], color=colour, lw=1.2, zorder=2)
            if failed[i]:  # where it fell (visible even for a trial that falls at once)
                ax.plot(time[end - 1], states[i, end - 1, index], "x", color=colour, ms=6, zorder=2)
        if len(plans):
            last = plans[-1]
            mean = trials["predicted_mean"].values[last, :, index]
            sd = np.sqrt(trials["predicted_var"].values[last, :, index])
            ax.plot(time, mean, color="tab:blue", lw=1.5, zorder=3)
            ax.fill_between(
                time, mean - _Z90 * sd, mean + _Z90 * sd, color="tab:blue", alpha=0.2, lw=0,
                zorder=0,
            )  # fmt: skip
        # the band can explode where no trial has been (after every fall); keep the trials readable
        valid = states[:, :, index][np.isfinite(states[:, :, index])]
        if valid.size:
            span = max(float(np.max(np.abs(valid))), 1e-3)
            ax.set_ylim(-1.5 * span, 1.5 * span)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(label)
        ax.set_xlim(0.0, time[-1])  # the whole episode, however early the trials fell
    axes[-1].set_xlabel("time (s)")
    handles = [
        axes[0].plot([], [], color="tab:red", marker="x", label="unstable trial (x: fell)")[0],
        axes[0].plot([], [], color="tab:green", label="stable trial")[0],
        axes[0].plot([], [], color="tab:blue", label="model prediction, final plan (90 %)")[0],
        axes[0].plot([], [], color="0.75", label="exploration")[0],
    ]
    axes[0].legend(handles=handles, fontsize=8, loc="upper left")
    holds = int(trials.attrs.get("balance_holds", 0))
    after = (f", after {holds} static holds ({int(trials.attrs.get('balance_tipped', 0))} "
             "tipped) that learned the lean" if holds else "")  # fmt: skip
    mass = float(trials.attrs.get("mass_kg", np.nan))
    fig.suptitle(title or f"Planning trials at {mass:g} kg{after}")
    return fig


def save_planning_figure(trials, path: str | os.PathLike, **kwargs) -> None:
    """Draw figure 3 and save it atomically (PNG by the path's suffix)."""
    fig = plot_planning_trials(trials, **kwargs)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format=os.path.splitext(os.fspath(path))[1].lstrip(".") or "png")
