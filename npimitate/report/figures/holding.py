"""The holding maps (``npimitate.experiment.holding``): the heaviest mass each posture near the
lift's key poses holds still, drawn in latent space over the teacher path and the lift test's
discs."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

MARKERS = {"deepest": "v", "offering": "*"}


def plot_holding_map(maps: dict, teacher: np.ndarray, *, title: str | None = None) -> Figure:
    """Scatter of each map's postures coloured by the heaviest mass held (red crosses: none),
    over the teacher path ``(T, 2)`` and the discs of the lift test. ``maps``: pose name ->
    ``HoldingMap`` (``lift_pose_holding``). Where a posture was tried at several leans of the legs
    (a third coordinate), its colour is the heaviest mass any of them held."""
    teacher = np.asarray(teacher, dtype=float)
    fig = Figure(figsize=(6.5, 5.0))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(teacher[:, 0], teacher[:, 1], color="0.6", lw=1.0, label="teacher path")
    masses = np.concatenate([h.masses_kg for h in maps.values()])
    angle = np.linspace(0.0, 2.0 * np.pi, 200)
    scatter, limits, crossed = None, [], False
    for i, (name, holding) in enumerate(maps.items()):
        ax.plot(*holding.centre, marker=MARKERS.get(name, "o"), ms=12, color="k", ls="none",
                label=f"{name} pose")  # fmt: skip
        if np.isfinite(holding.radius):
            ax.plot(
                holding.centre[0] + holding.radius * np.cos(angle),
                holding.centre[1] + holding.radius * np.sin(angle),
                color="k", ls="--", lw=0.8, label="lift test radius" if i == 0 else None,
            )  # fmt: skip
        points, heaviest = _best_over_leans(holding.points, holding.heaviest_held())
        some = np.isfinite(heaviest)
        scatter = ax.scatter(
            points[some, 0], points[some, 1], c=heaviest[some], cmap="viridis",
            vmin=float(masses.min()), vmax=float(masses.max()), s=60, edgecolors="k", zorder=3,
        )  # fmt: skip
        if (~some).any():
            ax.scatter(
                points[~some, 0], points[~some, 1], marker="x", color="r", s=45,
                zorder=3, label=None if crossed else "holds no tried mass",
            )  # fmt: skip
            crossed = True
        limit = holding.max_held_kg()
        limits.append(f"{name}: {'none' if limit is None else f'{limit:g} kg'}")
    fig.colorbar(scatter, ax=ax, label="heaviest mass held still (kg)")
    ax.set_xlabel("z1")
    ax.set_ylabel("z2")
    ax.set_aspect("equal", adjustable="datalim")
    hold_s = next(iter(maps.values())).hold_s
    summary = "; ".join(limits)
    ax.set_title(title or f"Heaviest mass held still for {hold_s:.0f} s ({summary})", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return fig


def _best_over_leans(points: np.ndarray, heaviest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct postures ``(K, 2)`` of ``points (N, d)`` and, for each, the heaviest of
    ``heaviest (N,)`` over the rows that share it (NaN where none held any mass)."""
    xy, inverse = np.unique(np.asarray(points)[:, :2], axis=0, return_inverse=True)
    best = np.full(len(xy), np.nan)
    for k in range(len(xy)):
        held = heaviest[inverse.ravel() == k]
        if np.isfinite(held).any():
            best[k] = np.nanmax(held)
    return xy, best
