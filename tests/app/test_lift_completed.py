"""``lift_completed``: what counts as doing the demonstrated lift (used by plans and sweeps)."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.experiment import lift_completed, lift_gap, load_teacher
from npimitate.sim.lift_task import STAND_POSE


@pytest.fixture(scope="module")
def teacher():
    return load_teacher("synthetic", seed=0, lean_axis=False)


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


def test_lift_gap_measures_the_distance_to_the_lift_in_radii(teacher):
    path = teacher.path
    spread = float(np.linalg.norm(path.std(0)))
    direction = np.array([1.0, 0.0])
    # shifted by k times the radius (0.5 spread), the whole path misses both key poses by k radii
    for k in (0.4, 1.6):
        shifted = decoded(teacher, path + k * 0.5 * spread * direction)
        assert lift_gap(shifted, teacher.latent, path, tolerance=0.5) == pytest.approx(k, rel=0.05)
        assert lift_completed(shifted, teacher.latent, path, tolerance=0.5) == (k < 1)
    # stopping at the bottom: the deepest pose is met, the end is far from the offering pose
    bottom = int(np.argmax(np.linalg.norm(path - path[0], axis=1)))
    stalled = np.concatenate([path[: bottom + 1], np.repeat(path[bottom : bottom + 1], 20, 0)])
    radius = 0.5 * spread
    expected = np.linalg.norm(path[bottom] - path[-1]) / radius
    gap = lift_gap(decoded(teacher, stalled), teacher.latent, path, tolerance=0.5)
    assert gap == pytest.approx(expected, rel=0.05) and gap > 1
    diverged = decoded(teacher, path).copy()
    diverged[-1] = np.nan  # a run that passed the bottom and then diverged
    assert np.isnan(lift_gap(diverged, teacher.latent, path))
    assert not lift_completed(diverged, teacher.latent, path)


def test_history_blend_recovers_the_mixture_of_two_histories():
    from npimitate.experiment import history_blend, mean_history_blend

    rng = np.random.default_rng(3)
    lighter = rng.normal(size=(50, 2))
    heavier = lighter + rng.normal(size=(50, 2))
    heavier[10] = lighter[10]  # the histories meet: the blend is undefined there
    path = 0.3 * lighter + 0.7 * heavier
    # a component across the histories' difference does not move the blend
    across = np.stack([-(heavier - lighter)[:, 1], (heavier - lighter)[:, 0]], axis=1)
    blend = history_blend(path + 0.5 * across, lighter, heavier)
    assert np.isnan(blend[10])
    np.testing.assert_allclose(np.delete(blend, 10), 0.7, atol=1e-12)
    assert mean_history_blend(path, lighter, heavier) == pytest.approx(0.7, abs=1e-12)
    np.testing.assert_allclose(np.delete(history_blend(lighter, lighter, heavier), 10), 0.0)
    fallen = path.copy()
    fallen[30:] = np.nan  # after a fall the controller's records are NaN
    assert np.isnan(history_blend(fallen, lighter, heavier)[30:]).all()
    assert mean_history_blend(fallen, lighter, heavier) == pytest.approx(0.7, abs=1e-12)
    assert mean_history_blend(path, lighter, lighter) is None  # the histories never differ


def test_history_blend_names_mismatched_shapes():
    from npimitate.experiment import history_blend

    with pytest.raises(ValueError, match=r"history_blend: .*'lighter': \(40, 2\)"):
        history_blend(np.zeros((50, 2)), np.zeros((40, 2)), np.zeros((50, 2)))


def test_history_separation_is_the_rms_posture_distance_of_the_extreme_masses():
    from npimitate.experiment import History, history_separation

    rng = np.random.default_rng(5)
    states = rng.normal(size=(30, 4))  # z1, z2, cop, phase
    offset = np.zeros_like(states)
    offset[:, :2] = [0.3, 0.4]  # 0.5 latent units at every step
    offset[:, 2] = 9.0  # the COP does not count
    actions = rng.normal(size=(30, 2))
    heavy = History(1.0, states + offset, actions)
    middle = History(0.5, states + 10.0, actions)  # neither extreme: ignored
    light = History(0.0, states, actions)
    assert history_separation([heavy, middle, light], 2) == pytest.approx(0.5, abs=1e-12)
    steps = np.zeros_like(states)
    steps[::2, :2] = [0.6, 0.8]  # 1.0 apart on half the steps: RMS sqrt(0.5)
    assert history_separation([light, History(1.0, states + steps, actions)], 2) == pytest.approx(
        np.sqrt(0.5), abs=1e-12
    )
    assert history_separation([light, History(0.0, states + offset, actions)], 2) is None


def test_a_lean_of_the_legs_is_no_part_of_the_lift():
    leaning = load_teacher("synthetic", seed=0, lean_axis=True)
    path, latent = leaning.path, leaning.latent
    assert latent.posture_dim == 2 and np.all(path[:, 2] == 0.0)
    assert leaning.balance_record()["lean_axis"] is True
    leaned = path.copy()
    leaned[:, 2] = 0.3  # the legs turned back 0.3 rad at every step, the posture the teacher's
    as_run = np.asarray(latent.decode_unclipped(leaned))
    assert lift_completed(as_run, latent, path)
    assert lift_gap(as_run, latent, path) == pytest.approx(
        lift_gap(np.asarray(latent.decode_unclipped(path)), latent, path), abs=1e-9
    )
