"""The planner learns where the robot balances from its feet's sensors: a robot whose torso
carries its mass further forward (changed in the simulator alone) learns to lean further back."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from npimitate.experiment.teacher import load_teacher
from npimitate.inference.balance import (
    BalanceSettings,
    UnbalancedDemonstrationError,
    learn_balance,
    with_lean,
)
from npimitate.models.balance import HELD
from npimitate.sim import lift_task, robot
from npimitate.sim.environment import SimulatedLift

FEW = BalanceSettings(phases=4)


@pytest.fixture(scope="module")
def teacher():
    return load_teacher("pick-up", seed=0)


def _clear_simulator_caches():
    lift_task.shared_model.cache_clear()
    lift_task._cached_start.cache_clear()


@pytest.fixture
def chest_shifted(monkeypatch):
    """Build the simulated robot with its chest's centre of mass moved by ``dx`` m (+x: towards
    the toe pads); the simulator's caches are emptied before and after."""
    original = robot._compile

    def shift(dx: float) -> None:
        def compile_shifted():
            model = original()
            model.body_ipos[model.body("chest").id][0] += dx  # the test changes the sim only
            return model

        monkeypatch.setattr(robot, "_compile", compile_shifted)
        _clear_simulator_caches()

    yield shift
    monkeypatch.undo()
    _clear_simulator_caches()


def test_the_learned_lean_follows_the_robot_s_mass_forward_and_back(teacher, chest_shifted):
    leans = {}
    for dx in (-0.03, 0.0, 0.03):
        chest_shifted(dx)
        balance = learn_balance(teacher.latent, teacher.path, 0.0, key=jax.random.PRNGKey(0),
                                env=SimulatedLift(), settings=FEW)  # fmt: skip
        leans[dx] = balance.lean_path.mean()
    assert leans[-0.03] + 0.01 < leans[0.0] < leans[0.03] - 0.01


def test_the_holds_find_a_lean_that_balances_each_held_posture(teacher):
    balance = learn_balance(teacher.latent, teacher.path, 0.0, key=jax.random.PRNGKey(0),
                            env=SimulatedLift(), settings=FEW)  # fmt: skip
    assert balance.holds == 4 * len(FEW.leans) and 0 < balance.tipped < balance.holds
    # leaning back moves the COP towards the heels, about 5 per rad on this robot
    assert np.all(balance.beta < -2.0)
    # at the lean found, the held readings on either side of it straddle the target
    for k, lean in enumerate(balance.knot_lean):
        held = balance.outcome[k] == HELD
        below, above = balance.leans < lean, balance.leans > lean
        assert np.any(held & below) and np.all(balance.cop[k][held & below] > 0.0)
        assert np.all(balance.cop[k][held & above] < 0.0)
    path = with_lean(teacher.path, balance)
    np.testing.assert_array_equal(path[:, :-1], teacher.path[:, :-1])
    np.testing.assert_allclose(path[balance.frames, -1], balance.knot_lean)


def test_a_motion_no_lean_tried_balances_is_refused_naming_frames_and_cop(teacher):
    settings = BalanceSettings(phases=3, leans=(0.0, 0.01), lean_margin=0.02)
    refused = r"cannot be balanced.*frame 0 \((COP [+-]\d\.\d\d to|every hold tipped)"
    with pytest.raises(UnbalancedDemonstrationError, match=refused):
        learn_balance(teacher.latent, teacher.path, 0.0, key=jax.random.PRNGKey(0),
                      env=SimulatedLift(), settings=settings)  # fmt: skip


def test_the_settings_are_checked():
    for bad in ({"phases": 1}, {"leans": (0.1,)}, {"leans": (0.2, 0.1)}, {"target_cop": 1.0},
                {"hold_steps": 0}):  # fmt: skip
        with pytest.raises(ValueError, match="BalanceSettings"):
            BalanceSettings(**bad)
