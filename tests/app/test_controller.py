from __future__ import annotations

import numpy as np
import pytest

from npimitate.experiment.controller import PolicyController
from npimitate.inference.posture_fit import pca_latent_space
from npimitate.sim.joints import JOINT_LIMITS
from npimitate.sim.lift_task import STAND_POSE, Observation


@pytest.fixture
def latent():
    t = np.linspace(0.0, 1.0, 100)
    q = np.tile(np.asarray(STAND_POSE), (100, 1))
    q[:, 0] += 0.8 * t  # waist bends
    q[:, 13] += 1.0 * np.sin(3 * t)  # both shoulders rise, out of step with the waist
    q[:, 17] += 1.0 * np.sin(3 * t)
    return pca_latent_space(q, latent_dim=2, joint_limits=JOINT_LIMITS)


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
    # the episode's first target is the standing pose; the lead-in blends out of it over 16
    # steps: at step 1 the weight is 1 - smoothstep(1/16)
    decoded_first = np.asarray(latent.decode(np.array([0.1, 0.2])))
    np.testing.assert_allclose(first, STAND_POSE)
    weight = 1.0 - (3.0 / 16**2 - 2.0 / 16**3)
    np.testing.assert_allclose(  # unsure: the plan's step 2
        second, np.asarray(latent.decode(nominal[1])) + weight * (STAND_POSE - decoded_first)
    )
    np.testing.assert_array_equal(controller.gated, [False, True])
    np.testing.assert_allclose(controller.states[0], [*latent.encode(q), 0.25])
    controller.reset()
    assert controller.actions.shape == (0, 2)


def test_nominal_actions_must_be_a_matrix(latent):
    with pytest.raises(ValueError, match="nominal_actions"):
        PolicyController(latent, lambda s: (s, s), np.zeros(3))


def test_phase_input_counts_the_controllers_own_steps(latent):
    nominal = np.zeros((5, 2))
    seen = []

    def policy(state):
        seen.append(state.copy())
        return np.zeros(2), np.full(2, 1e-4)

    controller = PolicyController(latent, policy, nominal, entropy_threshold=0.0, phase_steps=5)
    assert controller.state_dim == 4
    q = np.asarray(STAND_POSE)
    for _ in range(7):  # past the end of the motion the phase stays at 1
        controller(observation(q))
    np.testing.assert_allclose([s[3] for s in seen], [0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.0])
    assert controller.states.shape == (7, 4)
    controller.reset()
    controller(observation(q))
    assert seen[-1][3] == 0.0
    with pytest.raises(ValueError, match="phase_steps"):
        PolicyController(latent, policy, nominal, phase_steps=1)


def test_history_phase_column_matches_the_controller():
    from npimitate.experiment import history_from_arrays

    plan = np.zeros((5, 2))
    observed = np.arange(20.0).reshape(5, 4)
    h = history_from_arrays(0.0, plan, observed, np.full(4, -1.0), 2, phase=True)
    assert h.states.shape == (5, 4)
    np.testing.assert_allclose(h.states[:, 3], [0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(h.states[1, :2], observed[0, :2])  # s_t is before a_t
    assert history_from_arrays(0.0, plan, observed, np.zeros(4), 2).states.shape == (5, 3)


def test_gate_threshold_is_the_largest_joint_entropy_plus_the_margin():
    from npimitate.experiment import gate_threshold

    variance = np.array([[1.0, 1.0], [4.0, 0.25], [9.0, 1.0]])  # row 2 is the most uncertain
    expected = 0.5 * np.log(2 * np.pi * np.e * 9.0) + 0.5 * np.log(2 * np.pi * np.e * 1.0)
    assert gate_threshold(variance, margin=0.5) == pytest.approx(expected + 0.5)
    assert gate_threshold(np.zeros((2, 2)), margin=0.0) < -600  # floored, finite


def test_load_feature_is_read_at_the_first_observation_and_held(latent):
    nominal = np.zeros((4, 2))
    weight = 68.0  # the force the feet sensed at rest, N
    controller = PolicyController(
        latent, lambda s: (np.zeros(2), np.full(2, 1e-4)), nominal, phase_steps=4,
        features=("cop", "load", "phase"), rest_force_n=weight,
    )  # fmt: skip
    assert controller.state_dim == 3
    q = np.asarray(STAND_POSE)
    pressures = [1.5 * weight / 8, weight / 8, 0.5 * weight / 8]  # the feet carry 1.5, 1, 0.5 W
    for p in pressures:
        controller(Observation(q, np.zeros(3), np.full(8, p), cop=0.2, pitch_rate=0.0))
    np.testing.assert_allclose(controller.states[:, 1], 0.5)  # the first reading, held
    np.testing.assert_allclose(controller.states[:, 0], 0.2)
    np.testing.assert_allclose(controller.states[:, 2], [0, 1 / 3, 2 / 3])
    controller.reset()
    controller(Observation(q, np.zeros(3), np.full(8, weight / 8), cop=0.0, pitch_rate=0.0))
    assert controller.states[0, 1] == pytest.approx(0.0)  # read again after a reset


def test_features_must_be_known_distinct_and_match_the_phase_steps(latent):
    nominal = np.zeros((4, 2))
    policy = lambda s: (np.zeros(2), np.ones(2))  # noqa: E731
    with pytest.raises(ValueError, match="features"):
        PolicyController(latent, policy, nominal, features=("cop", "speed"))
    with pytest.raises(ValueError, match="features"):
        PolicyController(latent, policy, nominal, features=("cop", "cop"))
    with pytest.raises(ValueError, match="phase_steps"):
        PolicyController(latent, policy, nominal, features=("cop", "phase"))
    with pytest.raises(ValueError, match="phase_steps"):
        PolicyController(latent, policy, nominal, phase_steps=4, features=("posture", "cop"))
    with pytest.raises(ValueError, match="rest_force_n"):
        PolicyController(latent, policy, nominal, features=("cop", "load"))
    with pytest.raises(ValueError, match="rest_force_n"):
        PolicyController(latent, policy, nominal, features=("cop",), rest_force_n=60.0)


def test_history_load_column_is_what_the_controller_reads_at_the_reset():
    from npimitate.experiment import History, history_from_arrays, start_load
    from npimitate.experiment.histories import rest_foot_force
    from npimitate.sim.lift_task import LiftTask
    from npimitate.sim.robot import robot_mass

    plan = np.zeros((5, 2))
    observed = np.arange(20.0).reshape(5, 4)
    h = history_from_arrays(0.5, plan, observed, np.full(4, -1.0), 2, inputs="cop+load+phase")
    assert h.states.shape == (5, 3) and h.policy_inputs == "cop+load+phase"
    task = LiftTask()
    # standing still at the reset, the feet carry the robot and the object: load = m / M (the
    # test reads the model's mass to check what the robot sensed)
    assert start_load(0.5) == pytest.approx(0.5 / robot_mass(task.model), rel=2e-3)
    assert rest_foot_force() == pytest.approx(robot_mass(task.model) * 9.81, rel=2e-3)
    assert start_load(0.0) == pytest.approx(0.0, abs=1e-3)
    np.testing.assert_allclose(h.states[:, 1], start_load(0.5))
    np.testing.assert_allclose(h.states[:, 2], [0, 0.25, 0.5, 0.75, 1.0])
    assert History(0.0, np.zeros((5, 4)), plan).policy_inputs == "posture+cop+phase"
    assert History(0.0, np.zeros((5, 3)), plan).policy_inputs == "posture+cop"
    with pytest.raises(ValueError, match="policy_inputs"):
        history_from_arrays(0.0, plan, observed, np.zeros(4), 2, inputs="posture+speed")


def test_state_names_follow_the_inputs():
    from npimitate.experiment import state_names

    assert state_names("posture+cop") == ["z1", "z2", "cop"]
    assert state_names("posture+cop+phase", latent_dim=3) == ["z1", "z2", "z3", "cop", "phase"]
    assert state_names("cop+load+phase") == ["cop", "load", "phase"]
    with pytest.raises(ValueError, match="policy_inputs"):
        state_names("cop+speed")


def test_prior_means_tried_follow_the_state():
    from npimitate.experiment import SELECTED_PRIOR_MEANS, History, prior_means_for

    plan = np.zeros((5, 2))
    with_posture = [History(0.0, np.zeros((5, 4)), plan)]
    without = [History(0.0, np.zeros((5, 3)), plan, inputs="cop+load+phase")]
    assert prior_means_for("select", with_posture) == SELECTED_PRIOR_MEANS
    assert "posture" in SELECTED_PRIOR_MEANS
    assert prior_means_for("select", without) == tuple(
        m for m in SELECTED_PRIOR_MEANS if m != "posture"
    )
    # an explicit choice is kept, so that fitting can name the mismatch
    assert prior_means_for("posture", without) == ("posture",)
    with pytest.raises(ValueError, match="policy_mean"):
        prior_means_for("linear", with_posture)
