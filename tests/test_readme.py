"""The README's Python example runs as written: it plans one mass with the quick planner, fits
the GP policy with a Matern 5/2 kernel and predicts the held-out steps (about 40 s)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.slow
def test_readme_python_example_runs_and_predicts_the_held_out_steps():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    assert len(blocks) == 2, f"expected two python blocks in README.md, found {len(blocks)}"
    namespace: dict = {}  # the first; the second (Gymnasium) runs in tests/app/test_lift.py
    exec(compile(blocks[0], str(README), "exec"), namespace)
    mean, variance, test_a = namespace["mean"], namespace["variance"], namespace["test_a"]
    assert mean.shape == variance.shape == test_a.shape
    assert np.all(np.isfinite(mean)) and np.all(variance >= 0)
    # a fitted policy predicts held-out actions far better than their mean does
    assert np.mean((mean - test_a) ** 2) < 0.01 * np.mean(np.var(test_a, axis=0))
