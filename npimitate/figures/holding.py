"""The holding map (``npimitate.holding``): the heaviest mass each posture near the offering pose
holds still, drawn in latent space beside the teacher path and the lift test's disc."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure


def plot_holding_map(holding, teacher: np.ndarray, *, title: str | None = None) -> Figure:
    """Scatter of ``holding.points`` coloured by the heaviest mass held (crosses: none held),
    over the teacher path ``(T, 2)`` and the circle of the lift test."""
    teacher = np.asarray(teacher, dtype=float)
    fig = Figure(figsize=(6.0, 5.0))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(teacher[:, 0], teacher[:, 1], color="0.6", lw=1.0, label="teacher path")
    ax.plot(*teacher[-1], marker="*", ms=12, color="k", ls="none", label="offering pose")
    if np.isfinite(holding.radius):
        angle = np.linspace(0.0, 2.0 * np.pi, 200)
        ax.plot(
            holding.centre[0] + holding.radius * np.cos(angle),
            holding.centre[1] + holding.radius * np.sin(angle),
            color="k", ls="--", lw=0.8, label="lift test radius",
        )  # fmt: skip
    heaviest = holding.heaviest_held()
    some = np.isfinite(heaviest)
    masses = holding.masses_kg
    scatter = ax.scatter(
        holding.points[some, 0], holding.points[some, 1], c=heaviest[some], cmap="viridis",
        vmin=float(masses.min()), vmax=float(masses.max()), s=70, edgecolors="k", zorder=3,
    )  # fmt: skip
    if (~some).any():
        ax.scatter(
            holding.points[~some, 0], holding.points[~some, 1], marker="x", color="r", s=50,
            zorder=3, label="holds no tried mass",
        )  # fmt: skip
    fig.colorbar(scatter, ax=ax, label="heaviest mass held still (kg)")
    ax.set_xlabel("z1")
    ax.set_ylabel("z2")
    ax.set_aspect("equal", adjustable="datalim")
    limit = holding.max_held_kg()
    ax.set_title(
        title
        or "Postures near the offering pose: heaviest mass held still "
        f"{holding.hold_s:.0f} s (max {'none' if limit is None else f'{limit:g} kg'})",
        fontsize=9,
    )
    ax.legend(fontsize=7, loc="best")
    return fig
