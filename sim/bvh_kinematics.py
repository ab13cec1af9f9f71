"""Forward kinematics of a BVH skeleton (``npimitate.sim.bvh.BVHMotion``), and the length unit
it implies: a joint's rotation channels compose in the order listed (``Zrotation Xrotation
Yrotation`` gives ``Rz @ Rx @ Ry``), position channels replace the joint's offset."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

# Plausible length units of a BVH file, in metres per unit: metres, centimetres, millimetres,
# inches, and the CMU conversion's "inches / 0.45".
_UNIT_CANDIDATES: tuple[float, ...] = (1.0, 0.01, 0.001, 0.0254, 0.0254 / 0.45)
_TYPICAL_HEIGHT_M = 1.6  # joint extent of an adult: ankle to head joint


def guess_unit_scale(motion) -> float:
    """Metres per file unit of a ``sim.bvh.BVHMotion``: the candidate unit that makes the
    skeleton about 1.6 m tall.

    The height is the largest vertical (file Y) extent of the joints over all frames, so it does not
    depend on the rest pose, which some files leave lying down (the Bandai-Namco set).
    """
    positions, _ = forward_kinematics(replace(motion, unit_scale=1.0))
    extent = float(np.max(positions[..., 1].max(axis=1) - positions[..., 1].min(axis=1)))
    if not (extent > 0 and math.isfinite(extent)):
        return 0.01
    errors = [abs(math.log(extent * c / _TYPICAL_HEIGHT_M)) for c in _UNIT_CANDIDATES]
    return _UNIT_CANDIDATES[int(np.argmin(errors))]


def _axis_rotations(axis: str, degrees: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(F, 3, 3)`` about x, y or z by ``degrees: (F,)``."""
    a = np.deg2rad(degrees)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    if axis == "X":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "Y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def forward_kinematics(motion) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions and orientations of every frame of a ``sim.bvh.BVHMotion``.

    Returns:
        positions: ``(F, J, 3)`` in metres, in the file's world frame (usually Y up).
        rotations: ``(F, J, 3, 3)`` global orientation of each joint's frame.
    """
    f = motion.n_frames
    n = len(motion.names)
    positions = np.zeros((f, n, 3))
    rotations = np.zeros((f, n, 3, 3))
    column = 0
    for j in range(n):
        local_t = np.broadcast_to(motion.offsets[j], (f, 3)).copy()
        local_r = np.broadcast_to(np.eye(3), (f, 3, 3)).copy()
        for chan in motion.channels[j]:
            v = motion.values[:, column]
            column += 1
            if chan.endswith("position"):
                local_t[:, "XYZ".index(chan[0])] = v
            else:
                local_r = local_r @ _axis_rotations(chan[0], v)
        p = motion.parents[j]
        if p < 0:
            positions[:, j] = local_t
            rotations[:, j] = local_r
        else:
            positions[:, j] = positions[:, p] + np.einsum("fij,fj->fi", rotations[:, p], local_t)
            rotations[:, j] = rotations[:, p] @ local_r
    return positions * motion.unit_scale, rotations
