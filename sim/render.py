"""Offscreen pictures of lift episodes: frames from MuJoCo's renderer and a filmstrip PNG (fig. 7).

Import this module only to draw: it creates an OpenGL context. Headless Linux needs EGL (the
``libegl1`` and ``libgl1-mesa-dri`` Debian packages) or OSMesa; set ``MUJOCO_GL=egl`` before
``import mujoco`` or let ``offscreen_gl`` switch MuJoCo's renderer to EGL / OSMesa when no display
is set.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from npimitate.sim.joints import N_JOINTS
from npimitate.sim.lift_task import CONTROL_DT, TaskKinematics, place_on_floor
from npimitate.sim.robot import load_model, set_object_mass, validate_mass

CAMERAS = ("side", "front_left")


GL_BACKENDS = ("egl", "osmesa", "glfw")
"""The ``MUJOCO_GL`` values this module draws with (unset: whichever of them works)."""


class RenderingUnavailable(RuntimeError):
    """No OpenGL context can be made: ``MUJOCO_GL`` names no backend, or none of them works here.
    The message names ``MUJOCO_GL`` and what to set it to."""


def offscreen_gl() -> str:
    """Make ``mujoco.Renderer`` use an offscreen context; returns the backend's name.

    Raises:
        RenderingUnavailable: ``MUJOCO_GL`` is set to something other than ``GL_BACKENDS``, or
            no backend could make a context (EGL and OSMesa were tried).
    """
    chosen = os.environ.get("MUJOCO_GL", "").lower().strip()
    if chosen not in ("", *GL_BACKENDS):
        raise RenderingUnavailable(
            f"MUJOCO_GL={os.environ['MUJOCO_GL']!r} names no rendering backend; set it to one "
            f"of {', '.join(GL_BACKENDS)} or leave it unset"
        )
    if chosen in ("egl", "osmesa") or (chosen in ("", "glfw") and os.environ.get("DISPLAY")):
        return chosen or "glfw"
    from mujoco.rendering.classic import gl_context

    errors = []
    for backend in ("egl", "osmesa"):
        try:
            module = __import__(f"mujoco.{backend}", fromlist=["GLContext"])
            context = module.GLContext(16, 16)
            context.free()
        except Exception as err:  # noqa: BLE001 -- any failure means: try the next backend
            errors.append(f"{backend}: {err}")
            continue
        gl_context.GLContext = module.GLContext
        return backend
    raise RenderingUnavailable(
        "no offscreen OpenGL (tried " + "; ".join(errors) + "); install EGL or OSMesa and set "
        "MUJOCO_GL=egl or osmesa"
    )


def _frame_indices(times: Sequence[float], n_rows: int, dt: float) -> list[int]:
    """Row ``t`` of a history is the state at time ``(t + 1) * dt``."""
    return [int(np.clip(round(float(t) / dt) - 1, 0, n_rows - 1)) for t in times]


def render_frames(
    trajectory: np.ndarray,
    times: Sequence[float],
    *,
    mass: float = 0.0,
    camera: str = "side",
    width: int = 320,
    height: int = 240,
    dt: float = CONTROL_DT,
) -> list[np.ndarray]:
    """RGB frames ``(height, width, 3)`` uint8 of a history at the given ``times`` (seconds).

    ``trajectory``: either joint angles ``(T, 25)`` (the robot is drawn standing on level soles
    in that posture: kinematics only) or full MuJoCo states ``(T, nstate)`` such as
    ``RolloutResult.states[b]`` (drawn exactly as simulated, falls included).
    """
    validate_mass(mass)
    if camera not in CAMERAS:
        raise ValueError(f"camera: expected one of {CAMERAS}, got {camera!r}")
    model = load_model()
    set_object_mass(model, mass)
    kin = TaskKinematics(model)
    traj = np.asarray(trajectory, dtype=np.float64)
    if traj.ndim != 2 or traj.shape[1] not in (N_JOINTS, kin.nstate) or len(traj) == 0:
        raise ValueError(
            f"trajectory: expected shape (T, {N_JOINTS}) or (T, {kin.nstate}), got {traj.shape}"
        )
    offscreen_gl()
    data = mujoco.MjData(model)
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for i in _frame_indices(times, len(traj), dt):
            if traj.shape[1] == N_JOINTS:
                place_on_floor(model, data, kin, traj[i])
            else:
                mujoco.mj_setState(model, data, traj[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
                mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            frames.append(renderer.render().copy())
    return frames


def save_filmstrip(
    path: str | Path,
    rows: Sequence[tuple[str, Sequence[np.ndarray]]],
    *,
    times: Sequence[float] | None = None,
) -> Path:
    """Write a filmstrip PNG: one labelled row of frames per episode, like the paper's figure 7.

    ``rows``: ``(label, frames)`` pairs, every row with the same number of ``(H, W, 3)`` frames;
    ``times`` (seconds), if given, titles the columns.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not rows or any(len(frames) == 0 for _, frames in rows):
        raise ValueError("rows: expected at least one (label, frames) row with frames")
    n_cols = len(rows[0][1])
    if any(len(frames) != n_cols for _, frames in rows):
        raise ValueError(f"rows: expected {n_cols} frames in every row")
    h, w = rows[0][1][0].shape[:2]
    scale = 1.6 / w
    fig = Figure(figsize=(n_cols * w * scale, len(rows) * (h * scale + 0.3)), dpi=150)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(rows), n_cols, squeeze=False)
    for r, (label, frames) in enumerate(rows):
        for c, frame in enumerate(frames):
            ax = axes[r, c]
            ax.imshow(frame)
            ax.set_xticks([])
            ax.set_yticks([])
            if c == 0:
                ax.set_ylabel(label, fontsize=7)
            if r == 0 and times is not None:
                ax.set_title(f"{times[c]:.1f} s", fontsize=7)
    fig.tight_layout(pad=0.3)
    out = Path(path)
    fig.savefig(out)
    return out
