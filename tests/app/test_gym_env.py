"""``npimitate/HumanoidLift-v0``: it passes Gymnasium's checker, and a plan open loop and the GP
policy closed loop do through it exactly what they do through the task's own rollouts."""

from __future__ import annotations

import gymnasium as gym
import jax
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import npimitate.sim  # noqa: F401  -- registers the environment
from npimitate.experiment.controller import PolicyController
from npimitate.inference.joint_targets import joint_targets
from npimitate.inference.policy_fit import fit_gp_policy
from npimitate.inference.posture_fit import pca_latent_space
from npimitate.inference.runtime_policy import RuntimePolicy
from npimitate.sim.gym_env import ENV_ID, HumanoidLiftEnv, observation_of
from npimitate.sim.joints import JOINT_INDEX, JOINT_LIMITS, lean_axis
from npimitate.sim.lift_task import STAND_POSE
from npimitate.sim.rollout import closed_loop, rollout

STEPS = 30


@pytest.fixture(scope="module")
def latent():
    t = np.linspace(0.0, 1.0, 60)
    q = np.tile(np.asarray(STAND_POSE), (60, 1))
    q[:, JOINT_INDEX["l_shoulder_pitch"]] += 0.6 * t
    q[:, JOINT_INDEX["r_shoulder_pitch"]] += 0.6 * t
    q[:, 0] += 0.2 * np.sin(2 * t)
    return pca_latent_space(q, latent_dim=2, joint_limits=JOINT_LIMITS)


def run_env(env, mass, act):
    """Step ``env`` from a reset at ``mass`` with ``act(step, observation) -> targets`` until it
    ends or ``STEPS`` pass; the joint angles and COP after each step, and the last info."""
    obs, info = env.reset(options={"mass_kg": mass})
    angles, cops = [], []
    for t in range(STEPS):
        obs, _, terminated, truncated, info = env.step(act(t, obs))
        angles.append(obs["joint_angles"])
        cops.append(obs["cop"][0])
        if terminated or truncated:
            break
    return np.array(angles), np.array(cops), info


# the actions are joint targets in radians by design (sim.gym_env): the checker's advice to
# normalise them is a recommendation, not a failure
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
def test_the_environment_passes_gymnasiums_checker():
    env = gym.make(ENV_ID)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.observation_space["pressures"].shape == (8,)
    env.close()


def test_a_plan_open_loop_through_the_environment_is_the_batched_rollout(latent):
    z = np.asarray(latent.encode(np.asarray(STAND_POSE)[None]))[0]
    plan = z + np.linspace(0.0, 0.4, STEPS)[:, None]
    targets = joint_targets(latent, plan, STAND_POSE)
    batched = rollout(targets[None], np.array([0.5]))
    angles, cops, _ = run_env(HumanoidLiftEnv(), 0.5, lambda t, obs: targets[t])
    np.testing.assert_array_equal(angles, batched.joint_angles[0])
    np.testing.assert_array_equal(cops, batched.cop[0])


def test_the_gp_policy_closed_loop_through_the_environment_is_the_tasks(latent):
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.normal(size=(40, 2)), rng.uniform(-0.3, 0.3, 40)])
    actions = states[:, :2] + 0.05 * rng.normal(size=(40, 2))
    fit = fit_gp_policy(states, actions, rng_key=jax.random.PRNGKey(0), noise_prior=0.01,
                        restarts=1)  # fmt: skip
    nominal = np.zeros((STEPS, 2))
    controller = PolicyController(latent, RuntimePolicy(fit), nominal, entropy_threshold=10.0)
    task = closed_loop(controller, np.array([0.7]), STEPS)
    controller.reset()
    angles, cops, _ = run_env(HumanoidLiftEnv(), 0.7,
                              lambda t, obs: controller(observation_of(obs)))  # fmt: skip
    assert len(controller.actions) == STEPS  # the policy acted at every step
    np.testing.assert_array_equal(angles, task.joint_angles[0])
    np.testing.assert_array_equal(cops, task.cop[0])


def test_a_fall_terminates_with_its_reason_and_the_horizon_truncates():
    env = HumanoidLiftEnv(max_steps=STEPS)
    toppling = np.asarray(STAND_POSE) + 0.6 * lean_axis()  # lean back far past the heels
    _, _, info = run_env(env, 1.0, lambda t, obs: toppling)
    assert info["reason"] == "fell" and info["step"] < STEPS
    _, rewards = None, []
    env.reset(options={"mass_kg": 0.0})
    for _ in range(STEPS):
        _, reward, terminated, truncated, info = env.step(STAND_POSE)
        rewards.append(reward)
    assert truncated and not terminated and info["reason"] == "time limit"
    assert rewards == [1.0] * STEPS


def test_a_reset_draws_its_mass_from_the_seed_and_refuses_unknown_options():
    env = HumanoidLiftEnv(mass_range_kg=(0.2, 0.9))
    drawn = [env.reset(seed=3)[1]["mass_kg"], env.reset(seed=3)[1]["mass_kg"]]
    assert drawn[0] == drawn[1] and 0.2 <= drawn[0] <= 0.9
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"mass": 1.0})
    with pytest.raises(ValueError, match="mass_kg"):
        env.reset(options={"mass_kg": -1.0})
    with pytest.raises(ValueError, match="render_mode"):
        HumanoidLiftEnv(render_mode="human")


def test_an_rgb_array_render_is_a_frame(render):
    env = gym.make(ENV_ID, render_mode="rgb_array", width=64, height=48)
    env.reset(options={"mass_kg": 0.0})
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()
