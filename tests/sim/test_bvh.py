"""The BVH reader: the three skeleton families, forward kinematics, and every kind of bad input."""

from __future__ import annotations

import re

import numpy as np
import pytest
import text_mutations
from hypothesis import HealthCheck, given, settings

from npimitate.sim.bvh import (
    BVHError,
    BVHMotion,
    format_bvh,
    parse_bvh,
    read_bvh,
)
from npimitate.sim.bvh_kinematics import forward_kinematics
from npimitate.sim.synthetic_teacher import synthetic_lift

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Arm
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 0 10
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 100 0 0 0 0 0 0 0
1 100 0 90 0 0 90 90 0
"""
# Line numbers in SMALL (1-based): CHANNELS of Arm on 9, the frames on 19 and 20.


def line_of(exc: BaseException) -> int:
    match = re.search(r"line (\d+)", str(exc))
    assert match, f"no line number in {exc}"
    return int(match.group(1))


def test_small_file_structure():
    m = parse_bvh(SMALL, source="small.bvh", unit_scale=0.01)
    assert m.names == ("Hips", "Arm", "Arm_end")
    assert list(m.parents) == [-1, 0, 1]
    assert m.channels[1] == ("Zrotation", "Xrotation", "Yrotation")
    assert m.values.shape == (2, 9)
    assert m.frame_time == 0.5 and m.n_frames == 2 and m.duration_s == 0.5


def test_forward_kinematics_known_answer():
    p, r = forward_kinematics(parse_bvh(SMALL, unit_scale=0.01))
    # Frame 0: rest pose lifted 1 m.
    np.testing.assert_allclose(p[0], [[0, 1, 0], [0, 1.1, 0], [0, 1.1, 0.1]], atol=1e-12)
    # Frame 1: root Z 90 moves the arm to -x; the arm's Zrot 90 then Xrot 90 (Rz @ Rx) turns its
    # (0, 0, 10) offset first to (0, -10, 0), then to (10, 0, 0), then the root's Rz to (0, 10, 0).
    np.testing.assert_allclose(p[1, 0], [0.01, 1, 0], atol=1e-12)
    np.testing.assert_allclose(p[1, 1], [0.01 - 0.1, 1, 0], atol=1e-12)
    np.testing.assert_allclose(p[1, 2], [0.01 - 0.1, 1.1, 0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0)


def test_channel_order_is_respected():
    swapped = SMALL.replace(
        "CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Xrotation Zrotation Yrotation"
    )
    a = forward_kinematics(parse_bvh(SMALL, unit_scale=0.01))[0][1, 2]
    b = forward_kinematics(parse_bvh(swapped, unit_scale=0.01))[0][1, 2]
    # Swapping channel names also swaps which value is which angle: both are 90 here, but the
    # composition order differs, so the end site lands elsewhere.
    assert not np.allclose(a, b)


def test_crlf_and_mixed_line_endings_read_the_same():
    lf = parse_bvh(SMALL)
    crlf = parse_bvh(SMALL.replace("\n", "\r\n"))
    lines = SMALL.split("\n")
    mixed = parse_bvh("\r\n".join(lines[:10]) + "\n" + "\n".join(lines[10:]))
    for other in (crlf, mixed):
        assert other.names == lf.names
        np.testing.assert_array_equal(other.values, lf.values)


def test_round_trip_of_the_synthetic_teacher():
    m = synthetic_lift(0)
    back = parse_bvh(format_bvh(m))
    assert back.names == m.names and back.channels == m.channels
    np.testing.assert_allclose(back.values, m.values, atol=1e-6)
    assert back.unit_scale == 0.01  # guessed from the skeleton's height (cm)


@pytest.mark.mocap
@pytest.mark.parametrize(
    ("name", "frames", "frame_time", "joints", "unit"),
    [
        ("cmu-115-01-pick-up-box-bend-waist.bvh", 236, 1 / 60, 16, 0.01),
        ("cmu-111-36-walk-and-carry.bvh", 1466, 1 / 120, 31, 0.0254 / 0.45),
        ("bandai-raise-up-both-hands-001.bvh", 51, 1 / 30, 22, 0.01),
    ],
)
def test_the_three_families(mocap_dir, name, frames, frame_time, joints, unit):
    m = read_bvh(mocap_dir / name)
    assert m.n_frames == frames
    assert m.frame_time == pytest.approx(frame_time, rel=1e-4)
    assert sum(1 for c in m.channels if c) == joints
    assert m.unit_scale == pytest.approx(unit)
    p, _ = forward_kinematics(m)
    height = np.max(p[..., 1].max(axis=1) - p[..., 1].min(axis=1))
    assert 1.2 < height < 2.0, "a human, in metres"


BAD = {
    "truncated": (lambda t: t.rsplit("\n", 2)[0] + "\n", "truncated", 20),
    "wrong count": (
        lambda t: t.replace("1 100 0 90 0 0 90 90 0", "1 100 0 90 0 0 90 90"),
        "has 8 values, expected 9",
        20,
    ),
    "non-numeric": (
        lambda t: t.replace("1 100 0 90 0 0 90 90 0", "1 100 0 90 x 0 90 90 0"),
        "non-numeric value 'x'",
        20,
    ),
    "no motion": (lambda t: t.split("MOTION")[0], "no MOTION", None),
    "zero frames": (lambda t: t.replace("Frames: 2", "Frames: 0"), "zero frames", 17),
    "unknown channel": (
        lambda t: t.replace("CHANNELS 3 Zrotation", "CHANNELS 3 Wrotation"),
        "unknown channel 'Wrotation'",
        9,
    ),
    "bad offset": (lambda t: t.replace("OFFSET 0 10 0", "OFFSET 0 ten 0"), "not a number", 8),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_names_file_and_line(case):
    mutate, message, line = BAD[case]
    with pytest.raises(BVHError) as info:
        parse_bvh(mutate(SMALL), source="bad.bvh")
    assert str(info.value).startswith("bad.bvh, line ")
    assert message in str(info.value)
    if line is not None:
        assert line_of(info.value) == line


def test_read_bvh_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.bvh"):
        read_bvh(tmp_path / "nope.bvh")


def test_read_bvh_error_names_the_file(tmp_path):
    path = tmp_path / "broken.bvh"
    path.write_text(SMALL.replace("Frames: 2", "Frames: 3"))
    with pytest.raises(BVHError, match=r"broken\.bvh, line \d+: truncated"):
        read_bvh(path)


def _valid(m: BVHMotion) -> None:
    n = len(m.names)
    assert m.parents.shape == (n,) and m.offsets.shape == (n, 3)
    assert m.values.shape == (m.n_frames, sum(len(c) for c in m.channels))
    assert m.n_frames >= 1 and m.frame_time > 0 and m.unit_scale > 0
    assert np.all(np.isfinite(m.values)) and np.all(np.isfinite(m.offsets))
    p, _ = forward_kinematics(m)
    assert np.all(np.isfinite(p))


_TOKENS = [
    "{",
    "}",
    "JOINT",
    "End",
    "Site",
    "OFFSET",
    "CHANNELS",
    "MOTION",
    "Frames:",
    "3",
    "-1",
    "nan",
    "1e400",
    "Xrotation",
    "Wrotation",
    "\r\n",
    "\n",
    " ",
    "x",
    "0.5",
    "",
]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edits=text_mutations.edits(_TOKENS))
def test_mutated_files_give_a_valid_motion_or_a_bvh_error(edits):
    text = text_mutations.mutate(SMALL, edits)
    try:
        m = parse_bvh(text, source="mutated.bvh")
    except BVHError as exc:
        assert str(exc).startswith("mutated.bvh")
        return
    _valid(m)
