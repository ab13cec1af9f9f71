"""``lift_completed``: what counts as doing the demonstrated lift (used by plans and sweeps)."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.experiment import lift_completed, load_teacher
from npimitate.sim.lift_task import STAND_POSE


@pytest.fixture(scope="module")
def teacher():
    return load_teacher("builtin", seed=0)


def decoded(teacher, path):
    return np.asarray(teacher.latent.decode(np.asarray(path)))


def test_the_teacher_path_is_a_lift(teacher):
    assert lift_completed(decoded(teacher, teacher.path), teacher.latent, teacher.path)


def test_standing_still_is_not_a_lift(teacher):
    still = np.repeat(STAND_POSE[None], len(teacher.path), axis=0)
    assert not lift_completed(still, teacher.latent, teacher.path)


def test_stopping_at_the_bottom_is_not_a_lift(teacher):
    path = teacher.path
    bottom = int(np.argmax(np.linalg.norm(path - path[0], axis=1)))
    held = np.repeat(path[bottom : bottom + 1], len(path) - bottom - 1, axis=0)
    stalled = np.concatenate([path[: bottom + 1], held])
    assert not lift_completed(decoded(teacher, stalled), teacher.latent, path)


def test_tolerance_is_relative_to_the_teachers_spread(teacher):
    path = teacher.path
    spread = float(np.linalg.norm(path.std(0)))
    direction = np.array([1.0, 0.0])
    near = path + 0.2 * spread * direction
    far = path + 0.8 * spread * direction
    assert lift_completed(decoded(teacher, near), teacher.latent, path, tolerance=0.5)
    assert not lift_completed(decoded(teacher, far), teacher.latent, path, tolerance=0.5)
