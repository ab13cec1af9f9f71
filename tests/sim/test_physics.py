"""What the physics must show: the held mass changes the balance, and only the sensors see it.

Measured on this model (see docs/robot.md): standing at 0 kg the COP is about -0.03; in the
upright offering posture (balanced at 0 kg) the COP rises by about 0.65 per 0.5 kg and the robot
tips forward between 0.625 and 0.75 kg; hips 4 cm back hold up to 1.375 kg, hips 8 cm back (a
deep squat) up to 2.625 kg; nothing holds 3 kg.
"""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.sim.joints import JOINT_INDEX
from npimitate.sim.lift_task import EPISODE_STEPS, STAND_POSE
from npimitate.sim.rollout import rollout


def _posture(**angles: float) -> np.ndarray:
    q = STAND_POSE.copy()
    for name, value in angles.items():
        for side in "lr":
            q[JOINT_INDEX[f"{side}_{name}"]] = value
    return q


# arms forward at about shoulder height; the ankles lean the body so the COP is centred at 0 kg
OFFER_POSE = _posture(shoulder_pitch=1.4, elbow=-0.3, ankle_pitch=0.16)
# the same arms, hips pushed back about 4 cm behind the ankles with the torso upright
LEAN_BACK_POSE = _posture(
    shoulder_pitch=1.4, elbow=-0.3, hip_pitch=0.45, knee_pitch=0.5, ankle_pitch=0.05
)
DEEP_LEAN_POSE = _posture(
    shoulder_pitch=1.4, elbow=-0.3, hip_pitch=0.8, knee_pitch=0.8, ankle_pitch=0.0
)
OFFER_MASSES = np.array([0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 1.0, 3.0])
LEAN_MASSES = np.array([0.75, 1.0, 1.25, 3.0])


def _hold(pose: np.ndarray, masses: np.ndarray):
    actions = np.broadcast_to(pose, (len(masses), EPISODE_STEPS, pose.size))
    return rollout(actions, masses, pose=pose)


@pytest.fixture(scope="module")
def offer():
    return _hold(OFFER_POSE, OFFER_MASSES)


@pytest.fixture(scope="module")
def lean():
    return _hold(LEAN_BACK_POSE, LEAN_MASSES)


def test_standing_still_for_7_s_at_0_kg():
    r = _hold(STAND_POSE, np.array([0.0]))
    assert not r.failed[0] and r.reached_final_pose[0]
    assert np.abs(r.cop[0]).max() < 0.1
    assert np.abs(r.gyro[0]).max() < 0.01
    assert r.pressures[0].min() > 0.5  # every corner of both soles carries load


def test_cop_moves_monotonically_toward_the_toes_with_mass(offer):
    held = ~offer.failed
    assert list(held[:6]) == [True] * 6  # up to 0.625 kg
    cop = offer.cop[held, -1]
    assert np.all(np.diff(cop) > 0.1)
    # 0.5 kg moves the normalised COP by a substantial fraction of its range
    assert cop[4] - cop[0] > 0.4
    assert abs(cop[0]) < 0.1


def test_offering_posture_fails_past_about_0_7_kg(offer):
    heavy = OFFER_MASSES >= 0.75
    assert offer.failed[heavy].all()
    assert not offer.failed[~heavy].any()


def test_leaning_back_holds_more_than_upright_but_not_3_kg(lean, offer):
    assert not lean.failed[LEAN_MASSES <= 1.25].any()  # upright already fails at 0.75 kg
    assert offer.failed[OFFER_MASSES == 0.75].all()
    assert lean.failed[LEAN_MASSES == 3.0].all()
    assert offer.failed[OFFER_MASSES == 3.0].all()


def test_even_a_deep_squat_cannot_hold_3_kg():
    r = _hold(DEEP_LEAN_POSE, np.array([2.5, 3.0]))
    assert list(r.failed) == [False, True]
