"""Offscreen frames and the filmstrip PNG (skipped where no offscreen OpenGL exists)."""

from __future__ import annotations

import numpy as np
import pytest

from npimitate.sim.lift_task import STAND_POSE


def test_frames_and_filmstrip(render, tmp_path):
    poses = np.repeat(STAND_POSE[None], 5, axis=0)
    frames = render.render_frames(poses, [0.032, 0.16], width=64, height=48)
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3) and frames[0].dtype == np.uint8
    assert frames[0].std() > 5  # a picture, not a blank
    out = render.save_filmstrip(tmp_path / "strip.png", [("0 kg", frames)], times=[0.0, 0.1])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="trajectory"):
        render.render_frames(np.zeros((3, 7)), [0.0])
