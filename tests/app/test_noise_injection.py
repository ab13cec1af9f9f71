"""``npimitate.noise_injection``: perturbed executions of a plan labelled with the plan's own
actions."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.controller import motion_phase
from npimitate.experiment import load_teacher
from npimitate.inference.planning import initial_state_for
from npimitate.noise_injection import perturbed_histories


@pytest.fixture(scope="module")
def teacher():
    loaded = load_teacher("builtin")
    return loaded.latent, loaded.path, initial_state_for(loaded.latent, 0.0)


def run(teacher, seed=0, **options):
    latent, path, initial = teacher
    settings = dict(runs=3, scale=0.05, thin=2, phase=True)
    settings.update(options)
    return perturbed_histories(
        latent, 0.0, path, initial, path, rng=np.random.default_rng(seed), **settings
    )


def test_states_are_observed_off_the_plan_and_labelled_with_its_actions(teacher):
    latent, path, _ = teacher
    histories = run(teacher)
    assert 2 <= len(histories) <= 3  # small perturbations of the teacher path at 0 kg stand
    steps = np.arange(len(path))
    for k, history in enumerate(histories):
        kept = steps[steps % 2 == k % 2]  # the k-th history starts at step k mod thin
        assert history.mass_kg == 0.0
        np.testing.assert_array_equal(history.actions, path[kept])
        assert history.states.shape == (len(kept), latent.latent_dim + 2)
        np.testing.assert_allclose(history.states[:, -1], motion_phase(kept, len(path)))
    # together the first two cover every step once
    assert len(histories[0].actions) + len(histories[1].actions) == len(path)
    # the perturbed runs went elsewhere than one another: they are not the plan's own history
    shared = min(len(h.states) for h in histories[:2])
    gap = np.abs(histories[0].states[:shared, :2] - histories[1].states[:shared, :2]).max()
    assert gap > 1e-3


def test_the_same_generator_state_gives_the_same_runs(teacher):
    first, again, other = run(teacher, seed=3), run(teacher, seed=3), run(teacher, seed=4)
    assert len(first) == len(again)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(first[0].states, other[0].states)


def test_runs_that_fall_are_dropped(teacher):
    # perturbations three times the teacher path's own spread throw the robot over
    assert len(run(teacher, runs=2, scale=3.0, thin=1)) < 2


def test_no_runs_give_no_histories(teacher):
    assert run(teacher, runs=0) == []


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"runs": -1}, "runs and thin"),
        ({"thin": 0}, "runs and thin"),
        ({"runs": 1.5}, "runs and thin"),
        ({"scale": 0.0}, "scale"),
    ],
)
def test_bad_settings_are_named(teacher, options, message):
    with pytest.raises(ValueError, match=message):
        run(teacher, **options)


def test_a_plan_of_another_shape_is_named(teacher):
    latent, path, initial = teacher
    with pytest.raises(ValueError, match=r"plan and teacher_path.*\(219, 3\)"):
        perturbed_histories(latent, 0.0, np.zeros((219, 3)), initial, path, runs=1, scale=0.1,
                            rng=np.random.default_rng(0))  # fmt: skip
