"""The synthetic lift's design: key postures and tracks as a value, changed a channel at a time."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from npimitate.sim.synthetic_teacher import CHANNELS, DESIGN, LiftDesign, lift_postures

ANKLE = CHANNELS.index("ankle")
SHOULDER = CHANNELS.index("shoulder")


def test_changing_one_channel_of_one_pose_changes_only_that_channel_after_its_transition():
    t, shipped = lift_postures(0)
    _, leaning = lift_postures(0, DESIGN.with_channels("offer", ankle=0.0))
    others = [i for i in range(len(CHANNELS)) if i != ANKLE]
    np.testing.assert_array_equal(leaning[:, others], shipped[:, others])  # same random draws
    start = DESIGN.body_track[-1][0]  # the transition into the offer, jittered by about 0.08 s
    np.testing.assert_array_equal(leaning[t < start - 0.5, ANKLE], shipped[t < start - 0.5, ANKLE])
    held = t > DESIGN.body_track[-1][1] + 0.5
    assert abs(leaning[held, ANKLE].mean()) < 0.2  # 0 deg, with 0.3 deg of noise
    assert shipped[held, ANKLE].mean() == pytest.approx(11.5, rel=0.15)  # 4 % jitter, noise


def test_a_knot_added_to_the_arm_track_brings_the_arms_back_to_the_standing_pose():
    back = dataclasses.replace(DESIGN, arm_track=DESIGN.arm_track + ((5.4, 6.6, "stand"),))
    t, postures = lift_postures(1, back)
    assert postures[t > 6.9, SHOULDER].mean() == pytest.approx(17.0, rel=0.15)
    assert lift_postures(1)[1][t > 6.9, SHOULDER].mean() == pytest.approx(80.0, rel=0.15)


def test_bad_designs_are_named():
    with pytest.raises(ValueError, match="no key posture 'hand'"):
        DESIGN.with_channels("hand", ankle=0.0)
    with pytest.raises(ValueError, match=r"unknown \['wrist'\]"):
        DESIGN.with_channels("offer", wrist=3.0)
    with pytest.raises(ValueError, match="'offer' has 8 angles, expected 9"):
        LiftDesign((("stand", (0.0,) * 9), ("offer", (0.0,) * 8)), (), ())
    with pytest.raises(ValueError, match=r"no key posture named \['bottom'\]"):
        LiftDesign((("stand", (0.0,) * 9),), ((0.1, 1.0, "bottom"),), ())
