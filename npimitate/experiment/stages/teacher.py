"""Stage 1: the demonstration, retargeted, and its latent space."""

from __future__ import annotations

import numpy as np

from npimitate.experiment.teacher import Teacher, load_teacher
from npimitate.progress import ProgressCallback, silent


def teacher_stage(
    demo: str, *, latent_dim: int, seed: int, retargeting: dict,
    progress: ProgressCallback = silent, log=print,
) -> Teacher:  # fmt: skip
    """The demonstration ``demo`` retargeted with the ``retargeting`` options and its latent space
    of ``latent_dim`` dimensions (``load_teacher``), seeded by ``seed``."""
    progress("teacher and latent space", 0, 1)
    teacher = load_teacher(demo, latent_dim=latent_dim, seed=seed, **retargeting)
    demonstration, latent = teacher.demo, teacher.latent
    progress("teacher and latent space", 1, 1)
    log(
        f"teacher: {demonstration.source} ({demonstration.frames} frames"
        + (", synthetic" if demonstration.synthetic else "")
        + f"), {100 * float(np.sum(latent.explained_variance)):.1f} % variance in "
        f"{latent.posture_dim} latent dims"
        + (" (and the lean of the legs)" if latent.added_axes else "")
    )
    return teacher
