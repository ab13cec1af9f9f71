"""The teacher in latent posture space (the paper's figure 2) and a filmstrip of the demonstration.

``plot_latent_path`` draws the teacher path e_{1:T} in the first two latent dimensions, coloured by
time from blue to red as in the paper, with numbered key frames; above it, the robot postures
*decoded from those latent points* are drawn as side-view stick figures, so the figure shows what
the two coordinates mean. ``plot_filmstrip`` puts the human skeleton (3-D) above the robot's
posture (side view, kinematic playback of the joint angles) at the same key frames.

The robot is drawn by a sagittal forward kinematics written from the MJCF conventions of
``npimitate.sim.joints`` (link lengths from the published HOAP-2 figures), with the feet flat on
the floor: it shows the posture, not the dynamics. Figures are built on ``matplotlib.figure.Figure``
(no pyplot state) and saved atomically.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from npimitate.io.runfolder import atomic_path
from npimitate.sim.joints import JOINT_INDEX, N_JOINTS

# Link geometry (m), robot frame x forward, z up: hoap2.md and the MJCF.
_ANKLE_HEIGHT = 0.031
_SHANK = _THIGH = 0.1
_HIP_FROM_PELVIS = np.array([-0.034, -0.055])  # (x, z)
_WAIST_FROM_PELVIS = np.array([-0.034, 0.02])
_SHOULDER_FROM_WAIST = np.array([0.0, 0.09])
_NECK_FROM_WAIST = np.array([0.0, 0.09])
_HEAD = 0.081
_UPPER_ARM, _FOREARM = 0.101, 0.1
_SOLE_BACK, _SOLE_FRONT = -0.04, 0.06


def _rot2(phi: float, v: np.ndarray) -> np.ndarray:
    """Rotate the (x, z) vector ``v`` by ``phi`` about +y (positive tips +z toward +x)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def robot_side_view(q: np.ndarray, side: str = "l") -> dict[str, np.ndarray]:
    """Side-view points ``(x, z)`` in metres of one side of the robot at posture ``q (25,)``.

    The foot is flat on the floor with the ankle at x = 0. Pitch joints compose about the lateral
    axis (waist and knee about +y, hip and ankle pitch about -y, as in the MJCF); the arm chain is
    shoulder pitch (about -y), roll (x), upper-arm yaw (z), elbow (y), projected on the x-z plane.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (N_JOINTS,):
        raise ValueError(f"q: expected shape ({N_JOINTS},), got {q.shape}")

    def a(name: str) -> float:
        return float(q[JOINT_INDEX[name]])

    ankle = np.array([0.0, _ANKLE_HEIGHT])
    shank_phi = a(f"{side}_ankle_pitch")
    knee = ankle + _rot2(shank_phi, np.array([0.0, _SHANK]))
    thigh_phi = shank_phi - a(f"{side}_knee_pitch")
    hip = knee + _rot2(thigh_phi, np.array([0.0, _THIGH]))
    pelvis_phi = thigh_phi + a(f"{side}_hip_pitch")
    pelvis = hip - _rot2(pelvis_phi, _HIP_FROM_PELVIS)
    waist = pelvis + _rot2(pelvis_phi, _WAIST_FROM_PELVIS)
    chest_phi = pelvis_phi + a("waist_pitch")
    shoulder = waist + _rot2(chest_phi, _SHOULDER_FROM_WAIST)
    neck = waist + _rot2(chest_phi, _NECK_FROM_WAIST)
    head = neck + _rot2(chest_phi + a("neck_tilt"), np.array([0.0, _HEAD]))
    arm = (
        _ry(-a(f"{side}_shoulder_pitch"))
        @ _rx(a(f"{side}_shoulder_roll"))
        @ _rz(a(f"{side}_upperarm_yaw"))
    )
    upper = arm @ np.array([0.0, 0.0, -_UPPER_ARM])
    fore = arm @ _ry(a(f"{side}_elbow")) @ np.array([0.0, 0.0, -_FOREARM])
    elbow = shoulder + _rot2(chest_phi, upper[[0, 2]])
    hand = elbow + _rot2(chest_phi, fore[[0, 2]])
    return {
        "toe": np.array([_SOLE_FRONT, 0.0]),
        "heel": np.array([_SOLE_BACK, 0.0]),
        "ankle": ankle,
        "knee": knee,
        "hip": hip,
        "pelvis": pelvis,
        "waist": waist,
        "neck": neck,
        "head": head,
        "shoulder": shoulder,
        "elbow": elbow,
        "hand": hand,
    }


_ROBOT_BONES = (
    ("heel", "toe"),
    ("ankle", "knee"),
    ("knee", "hip"),
    ("hip", "waist"),
    ("waist", "neck"),
    ("neck", "head"),
    ("shoulder", "elbow"),
    ("elbow", "hand"),
)


def draw_robot(ax, q: np.ndarray, *, color: str = "0.2", linewidth: float = 2.0) -> None:
    """Draw the robot at ``q (25,)`` as a side-view stick figure on a 2-D axes (x forward)."""
    p = robot_side_view(q)
    for a, b in _ROBOT_BONES:
        ax.plot(*np.stack([p[a], p[b]]).T, color=color, lw=linewidth, solid_capstyle="round")
    ax.plot(*p["head"], "o", color=color, ms=4 * linewidth)
    ax.plot(*p["hand"], "o", color="tab:orange", ms=3 * linewidth)
    ax.plot([-0.12, 0.2], [0.0, 0.0], color="0.6", lw=1)
    ax.set_xlim(-0.13, 0.22)
    ax.set_ylim(-0.01, 0.5)
    ax.set_aspect("equal")
    ax.set_axis_off()


def draw_human(ax3d, positions: np.ndarray, parents: np.ndarray, *, color: str = "tab:blue"):
    """Draw a human skeleton ``positions (J, 3)`` (metres, x forward, y left, z up) on 3-D axes,
    seen from the person's right side."""
    p = np.asarray(positions)
    for j, parent in enumerate(parents):
        if parent >= 0:
            seg = p[[parent, j]]
            ax3d.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=color, lw=1.5)
    centre = p.mean(axis=0)
    half = 0.6
    ax3d.set_xlim(centre[0] - half, centre[0] + half)
    ax3d.set_ylim(centre[1] - half, centre[1] + half)
    ax3d.set_zlim(0.0, 2 * half)
    ax3d.set_box_aspect((1, 1, 1))
    ax3d.view_init(elev=10, azim=-75)
    ax3d.set_axis_off()


def key_frames(n_frames: int, count: int = 6) -> np.ndarray:
    """``count`` evenly spaced frame indices from the first to the last."""
    if n_frames < 1 or count < 1:
        raise ValueError(f"n_frames, count: expected >= 1, got {n_frames}, {count}")
    return np.unique(np.round(np.linspace(0, n_frames - 1, count)).astype(int))


def plot_latent_path(
    z: np.ndarray,
    latent,
    *,
    dt: float,
    frames: Sequence[int] | None = None,
    title: str = "Teacher path in latent posture space",
) -> Figure:
    """Figure 2 of the paper: the path ``z (T, d)`` (first two dims), blue -> red with time, and
    robot postures decoded from the latent points at ``frames`` (numbered on the path)."""
    z = np.asarray(z)
    if z.ndim != 2 or z.shape[1] < 1:
        raise ValueError(f"z: expected shape (T, d), got {z.shape}")
    frames = key_frames(len(z)) if frames is None else np.asarray(frames)
    xy = z[:, :2] if z.shape[1] >= 2 else np.column_stack([z[:, 0], np.zeros(len(z))])
    t = np.arange(len(z)) * dt
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    grid = fig.add_gridspec(2, len(frames), height_ratios=[1, 2.6])
    for i, k in enumerate(frames):
        ax = fig.add_subplot(grid[0, i])
        draw_robot(ax, np.asarray(latent.decode(z[k])), linewidth=1.5)
        ax.set_title(f"{i + 1}: {t[k]:.1f} s", fontsize=9)
    ax = fig.add_subplot(grid[1, :])
    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    lines = LineCollection(segments, cmap="coolwarm", linewidths=2.5)
    lines.set_array(t[:-1])
    ax.add_collection(lines)
    ax.autoscale()
    ax.margins(0.1)
    for i, k in enumerate(frames):
        ax.plot(*xy[k], "o", color="k", ms=5)
        ax.annotate(str(i + 1), xy[k], textcoords="offset points", xytext=(6, 6), fontsize=11)
    ev = np.asarray(latent.explained_variance)
    ax.set_xlabel(f"z1 ({100 * ev[0]:.1f} % of variance)")
    if len(ev) > 1:
        ax.set_ylabel(f"z2 ({100 * ev[1]:.1f} % of variance)")
    fig.colorbar(lines, ax=ax, label="time (s)")
    fig.suptitle(title)
    return fig


def plot_filmstrip(
    joint_angles: np.ndarray,
    human_positions: np.ndarray,
    human_parents: np.ndarray,
    *,
    dt: float,
    frames: Sequence[int] | None = None,
    title: str = "Demonstration: human (top) and robot, kinematic playback (bottom)",
) -> Figure:
    """The human skeleton ``(T, J, 3)`` above the robot posture ``joint_angles (T, 25)`` at
    ``frames``."""
    q = np.asarray(joint_angles)
    frames = key_frames(len(q)) if frames is None else np.asarray(frames)
    fig = Figure(figsize=(2.2 * len(frames), 5.2), layout="constrained")
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3-D projection)

    for i, k in enumerate(frames):
        ax3 = fig.add_subplot(2, len(frames), i + 1, projection="3d")
        draw_human(ax3, human_positions[k], human_parents)
        ax3.set_title(f"{k * dt:.1f} s", fontsize=9)
        ax = fig.add_subplot(2, len(frames), len(frames) + i + 1)
        draw_robot(ax, q[k])
    fig.suptitle(title)
    return fig


def plot_rendered_filmstrip(
    joint_angles: np.ndarray,
    human_positions: np.ndarray,
    human_parents: np.ndarray,
    *,
    dt: float,
    frames: Sequence[int] | None = None,
    title: str = "Demonstration: human, robot side and front views (MuJoCo, kinematic playback)",
) -> Figure:
    """Like :func:`plot_filmstrip` with the robot rendered by ``npimitate.sim.render`` (needs an
    offscreen OpenGL context: EGL or OSMesa on a headless machine)."""
    from npimitate.sim.render import render_frames

    q = np.asarray(joint_angles)
    frames = key_frames(len(q)) if frames is None else np.asarray(frames)
    # The renderer reads row t of a history as the posture at time (t + 1) * dt.
    times = [(int(k) + 1) * dt for k in frames]
    views = [render_frames(q, times, camera=c, dt=dt) for c in ("side", "front_left")]
    fig = Figure(figsize=(2.2 * len(frames), 6.0), layout="constrained")
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3-D projection)

    n = len(frames)
    for i, k in enumerate(frames):
        ax3 = fig.add_subplot(3, n, i + 1, projection="3d")
        draw_human(ax3, human_positions[k], human_parents)
        ax3.set_title(f"{k * dt:.1f} s", fontsize=9)
        for row, view in enumerate(views, start=1):
            ax = fig.add_subplot(3, n, row * n + i + 1)
            ax.imshow(view[i])
            ax.set_axis_off()
    fig.suptitle(title)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike, *, dpi: int = 120) -> None:
    """Save ``fig`` as PNG atomically."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
