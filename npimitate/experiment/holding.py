"""Which masses the robot can hold still, at postures of the latent plane near the lift's key poses.

A lift is complete when the motion passes within the lift tolerance of the teacher's deepest
posture and ends within it of the teacher's final (offering) posture
(``npimitate.experiment.lift_criterion.lift_completed``). A mass that no posture in the offering
disc can hold still is a mass no plan and no policy can lift: the robot's limit, not the learner's.
Near the deepest posture the motion only has to pass, so a disc there that holds nothing says the
motion must go through it without stopping. ``holding_map`` measures this with the simulator
alone: each posture of a grid over a disc is decoded to joint targets, placed on the floor holding
the object
(``sim.lift_task.settled_start``) and held for ``hold_steps`` control steps; it holds if nothing
fails (``FailureBounds``).

Holding still is necessary for ending a lift there, not sufficient: the motion must also get there
without falling, which is what the planner searches for.

Where the latent space has the lean of the legs as an added axis (``LatentSpace.with_axis``), each
posture of the disc is tried at each lean of ``HOLDING_LEANS_RAD``: the lift test reads the
posture, and the robot may end it leaning back.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from npimitate.experiment.lift_criterion import (
    LIFT_TOLERANCE,
    lift_key_poses,
    lift_radius,
    posture_axes,
)
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.lift_task import CONTROL_DT
from npimitate.sim.robot import COMPLIANT, ServoProfile
from npimitate.sim.rollout import rollout

HOLDING_KG = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5)
"""The holding map's masses, with the planned ones: every 0.25 kg up to 1.5 kg and 0.5 kg steps
beyond (each posture is held at every lean of the lean axis too, so a finer grid costs
minutes)."""

HOLD_STEPS = 94  # control steps held still (3 s at the 32 ms control period)
HOLDING_LEANS_RAD = (0.1, 0.2)
"""The leans of the legs each disc posture is tried at, where the latent space has a lean axis:
about the leans the static holds find for the pick-up clip's final postures (0.12 rad at 0 kg,
0.16 rad at 1.0 kg)."""


@dataclasses.dataclass(frozen=True)
class HoldingMap:
    """Result of ``holding_map``.

    Attributes:
        points: ``(N, d)`` latent postures tried.
        masses_kg: ``(M,)`` object masses tried, ascending.
        held: ``(N, M)`` whether posture n held mass m still for ``hold_steps``.
        centre: the disc's centre (the offering pose) in the posture coordinates; radius: its
            radius.
        hold_steps: control steps each posture was held.
    """

    points: np.ndarray
    masses_kg: np.ndarray
    held: np.ndarray
    centre: np.ndarray
    radius: float
    hold_steps: int

    @property
    def hold_s(self) -> float:
        """Seconds each posture was held."""
        return float(self.hold_steps * CONTROL_DT)

    def share_held(self) -> np.ndarray:
        """``(M,)`` share of the postures that hold each mass."""
        return self.held.mean(axis=0)

    def heaviest_held(self) -> np.ndarray:
        """``(N,)`` heaviest tried mass each posture holds; NaN where it holds none."""
        heaviest = np.full(len(self.points), np.nan)
        for n, row in enumerate(self.held):
            if row.any():
                heaviest[n] = self.masses_kg[row].max()
        return heaviest

    def holds(self, mass_kg: float) -> bool | None:
        """Whether some posture holds ``mass_kg`` still; None where that mass was not tried."""
        tried = np.isclose(self.masses_kg, float(mass_kg), rtol=0.0, atol=1e-9)
        return bool(self.held[:, tried].any()) if tried.any() else None

    def max_held_kg(self) -> float | None:
        """The heaviest tried mass that some posture holds (None: none holds any)."""
        held = self.held.any(axis=0)
        return float(self.masses_kg[held].max()) if held.any() else None

    def summary(self) -> dict:
        """JSON-ready summary (one pose of ``robot_limit``)."""
        return {
            "centre": [float(v) for v in self.centre],
            "radius": float(self.radius),
            "postures": int(len(self.points)),
            "hold_s": self.hold_s,
            "masses_kg": [float(m) for m in self.masses_kg],
            "share_held": [float(s) for s in self.share_held()],
            "max_held_kg": self.max_held_kg(),
        }


def disc_grid(centre: np.ndarray, radius: float, per_axis: int) -> np.ndarray:
    """Points of a square grid with ``per_axis`` points per axis, inside the disc (2-D latent).

    Returns ``(N, 2)``; the centre is included when ``per_axis`` is odd.
    """
    centre = np.asarray(centre, dtype=float)
    if centre.shape != (2,):
        raise ValueError(f"centre: expected shape (2,) (a 2-D latent point), got {centre.shape}")
    if not radius > 0:
        raise ValueError(f"radius: expected a positive radius, got {radius!r}")
    if per_axis < 2:
        raise ValueError(f"per_axis: expected at least 2 points per axis, got {per_axis}")
    axis = np.linspace(-1.0, 1.0, per_axis)
    unit = np.array([(a, b) for a in axis for b in axis if a * a + b * b <= 1.0 + 1e-9])
    if len(unit) == 0:
        raise ValueError(f"per_axis: a grid of {per_axis} per axis has no point inside the disc")
    return centre + radius * unit


def holding_map(
    latent_space,
    points: np.ndarray,
    masses_kg: Sequence[float],
    *,
    centre: np.ndarray | None = None,
    radius: float = np.nan,
    hold_steps: int = HOLD_STEPS,
    nthread: int | None = None,
    progress: ProgressCallback = silent,
    label: str = "holding map",
    servo: ServoProfile = COMPLIANT,
) -> HoldingMap:
    """Hold each latent posture ``points (N, d)`` still with each mass; see the module docstring.

    ``centre`` and ``radius`` only describe where the points came from (``disc_grid``);
    ``servo``: the robot's ``ServoProfile`` (default ``COMPLIANT``).
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != latent_space.latent_dim or len(points) == 0:
        raise ValueError(
            f"points: expected shape (N, {latent_space.latent_dim}) with N >= 1, got {points.shape}"
        )
    masses = np.asarray(sorted(float(m) for m in masses_kg))
    if masses.size == 0:
        raise ValueError("masses_kg: expected at least one mass")
    if hold_steps < 1:
        raise ValueError(f"hold_steps: expected a positive number of steps, got {hold_steps}")
    poses = np.asarray(latent_space.decode(points), dtype=float)
    held = np.zeros((len(points), masses.size), dtype=bool)
    for n, pose in enumerate(poses):
        progress(label, n, len(points))
        targets = np.broadcast_to(pose, (masses.size, hold_steps, pose.shape[0]))
        result = rollout(targets, masses, nthread=nthread, pose=pose, servo=servo)
        held[n] = ~np.asarray(result.failed)
    progress(label, len(points), len(points))
    return HoldingMap(
        points=points, masses_kg=masses, held=held,
        centre=points.mean(axis=0) if centre is None else np.asarray(centre, dtype=float),
        radius=float(radius), hold_steps=int(hold_steps),
    )  # fmt: skip


def lift_pose_holding(
    latent_space, teacher: np.ndarray, masses_kg: Sequence[float], *, per_axis: int = 7,
    tolerance: float = LIFT_TOLERANCE, **kwargs,
) -> dict[str, HoldingMap]:  # fmt: skip
    """``holding_map`` over the lift test's discs around the teacher's ``"deepest"`` and
    ``"offering"`` postures (``npimitate.experiment.lift_criterion.lift_key_poses``; radius
    ``tolerance`` times the teacher path's spread, as ``lift_completed``), each posture at each of
    ``HOLDING_LEANS_RAD`` where the space has a lean axis."""
    teacher = posture_axes(teacher, latent_space)
    radius = lift_radius(teacher, tolerance)

    def points(centre):
        disc = disc_grid(centre, radius, per_axis)
        if latent_space.added_axes == 0:
            return disc
        leans = np.repeat(np.asarray(HOLDING_LEANS_RAD), len(disc))
        return np.column_stack([np.tile(disc, (len(HOLDING_LEANS_RAD), 1)), leans])

    return {
        name: holding_map(
            latent_space,
            points(centre),
            masses_kg,
            centre=centre,
            radius=radius,
            **kwargs,
        )  # fmt: skip
        for name, centre in lift_key_poses(teacher).items()
    }


def holding_record(maps: dict[str, HoldingMap], servo) -> dict:
    """``holding_map.json``: ``robot_limit``, the ``servo`` profile the maps were measured with
    (``robot``) and, per pose, every posture's latent point and which masses it held
    (``postures {pose: {points (N, d), held (N, M)}}``)."""
    return {
        "robot_limit": robot_limit(maps),
        "robot": servo.as_dict(),
        "postures": {
            name: {"points": hmap.points.tolist(), "held": hmap.held.tolist()}
            for name, hmap in maps.items()
        },
    }


def robot_limit(maps: dict[str, HoldingMap]) -> dict:
    """``report.json``'s ``robot_limit`` from ``lift_pose_holding``: ``max_held_kg`` is the
    heaviest mass some posture near the offering pose holds still (the most a lift can end with),
    ``poses`` the summary of every disc."""
    first = next(iter(maps.values()))
    return {
        "max_held_kg": maps["offering"].max_held_kg(),
        "hold_s": first.hold_s,
        "masses_kg": [float(m) for m in first.masses_kg],
        "poses": {
            name: {k: v for k, v in hmap.summary().items() if k not in ("hold_s", "masses_kg")}
            for name, hmap in maps.items()
        },
    }
