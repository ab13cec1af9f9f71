"""Closed-loop lifts on two threads (``sim.rollout.run_episodes``): each thread runs a copy of the
controller of its own, and every result equals the one-thread run's, row for row."""

from __future__ import annotations

import threading

import jax
import numpy as np
import pytest

from npimitate.experiment import History, fit_policies, policy_controller, policy_sweep
from npimitate.experiment.calibration import measured_success
from npimitate.inference.posture_fit import pca_latent_space
from npimitate.sim.joints import JOINT_LIMITS
from npimitate.sim.lift_task import STAND_POSE
from npimitate.sim.rollout import THREADS_VARIABLE, closed_loop, run_episodes

STEPS = 30


@pytest.fixture(scope="module")
def latent():
    t = np.linspace(0.0, 1.0, 60)
    q = np.tile(np.asarray(STAND_POSE), (60, 1))
    q[:, 0] += 0.3 * t  # the waist bends
    q[:, 13] += 0.5 * t  # both shoulders rise
    q[:, 17] += 0.5 * t
    return pca_latent_space(q, latent_dim=2, joint_limits=JOINT_LIMITS)


@pytest.fixture(scope="module")
def controller(latent):
    """A fitted GP policy's gated controller (state: posture, COP, phase) near the stand pose."""
    phase = np.linspace(0.0, 1.0, STEPS)
    z0 = np.asarray(latent.encode(np.asarray(STAND_POSE)[None]))[0]
    histories = []
    for mass in (0.0, 0.5):
        actions = z0 + np.column_stack([0.3 * phase, (0.1 + 0.1 * mass) * np.sin(3 * phase)])
        states = np.column_stack([actions - 0.01, 0.1 + 0.2 * mass + 0 * phase, phase])
        histories.append(History(mass, states, actions))
    fit, _, _ = fit_policies(histories, noise=0.01, restarts=1, key=jax.random.PRNGKey(0))
    return policy_controller(latent, fit, histories, histories[0].actions)


def test_jobs_run_on_two_threads_each_with_a_controller_of_its_own(controller):
    seen = []
    lock = threading.Lock()
    barrier = threading.Barrier(2, timeout=30)

    def job(c):
        with lock:
            seen.append((threading.get_ident(), id(c)))
        barrier.wait()  # both threads hold a job at once, or this times out
        return closed_loop(c, np.array([0.2]), 5).cop[0]

    results = run_episodes(controller, [job, job], nthread=2)
    threads = {t for t, _ in seen}
    copies = {c for _, c in seen}
    assert len(threads) == 2 and len(copies) == 2 and id(controller) not in copies
    np.testing.assert_array_equal(results[0], results[1])  # the same episode, reset for each


def test_a_sweep_on_two_threads_equals_the_one_thread_sweep(controller, monkeypatch):
    masses = [0.0, 0.3, 0.6, 0.9]
    runs = {}
    for threads in ("1", "2"):
        monkeypatch.setenv(THREADS_VARIABLE, threads)
        runs[threads] = policy_sweep(controller, masses, STEPS)
    (one, a1, s1, g1), (two, a2, s2, g2) = runs["1"], runs["2"]
    for field in ("joint_angles", "cop", "pitch_rate", "failed", "fail_step"):
        np.testing.assert_array_equal(getattr(one, field), getattr(two, field), err_msg=field)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(g1, g2)
    assert np.isfinite(a1).any() and g1.shape == (len(masses), STEPS)


def test_perturbed_lifts_on_two_threads_equal_the_one_thread_lifts(controller, latent, monkeypatch):
    teacher = np.asarray(controller.nominal_actions)
    outcomes = {}
    for threads in ("1", "2"):
        monkeypatch.setenv(THREADS_VARIABLE, threads)
        outcomes[threads] = measured_success(
            controller, [0.0, 0.5], latent, teacher, runs=3, scale=0.5, start_sigma_rad=0.05,
            key=jax.random.PRNGKey(3),
        )  # fmt: skip
    assert outcomes["1"].shape == (3, 2)
    np.testing.assert_array_equal(outcomes["1"], outcomes["2"])
