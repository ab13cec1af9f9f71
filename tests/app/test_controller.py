from __future__ import annotations

import numpy as np
import pytest

from npimitate.controller import PolicyController
from npimitate.inference.posture_fit import pca_latent_space
from npimitate.sim.lift_task import STAND_POSE, Observation


@pytest.fixture
def latent():
    t = np.linspace(0.0, 1.0, 100)
    q = np.tile(np.asarray(STAND_POSE), (100, 1))
    q[:, 0] += 0.8 * t  # waist bends
    q[:, 13] += 1.0 * np.sin(3 * t)  # both shoulders rise, out of step with the waist
    q[:, 17] += 1.0 * np.sin(3 * t)
    return pca_latent_space(q, latent_dim=2)


def observation(q, cop=0.1):
    return Observation(
        joint_angles=np.asarray(q), gyro=np.zeros(3), pressures=np.ones(8), cop=cop, pitch_rate=0.0
    )


def test_confident_policy_is_decoded_and_unsure_policy_falls_back_to_the_plan(latent):
    nominal = np.array([[0.3, -0.2], [0.4, -0.1]])
    calls = []

    def policy(state):
        calls.append(state)
        variance = np.full(2, 1e-4) if len(calls) == 1 else np.full(2, 10.0)
        return np.array([0.1, 0.2]), variance

    controller = PolicyController(latent, policy, nominal, entropy_threshold=0.0)
    q = np.asarray(STAND_POSE)
    first = controller(observation(q, cop=0.25))
    second = controller(observation(q))
    np.testing.assert_allclose(first, latent.decode(np.array([0.1, 0.2])))
    np.testing.assert_allclose(second, latent.decode(nominal[1]))  # unsure: the plan's step 2
    np.testing.assert_array_equal(controller.gated, [False, True])
    np.testing.assert_allclose(controller.states[0], [*latent.encode(q), 0.25])
    controller.reset()
    assert controller.actions.shape == (0, 2)


def test_nominal_actions_must_be_a_matrix(latent):
    with pytest.raises(ValueError, match="nominal_actions"):
        PolicyController(latent, lambda s: (s, s), np.zeros(3))
