"""Figure 7, the filmstrip of ``lift`` (which ``lift --quick --no-filmstrip`` in test_lift skips):
drawn from the comparison's rollouts (skipped where no offscreen OpenGL exists)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from npimitate.experiment import ComparisonRuns, open_loop_sweep
from npimitate.experiment.run_figures import draw_filmstrip, filmstrip_or_warning
from npimitate.sim.lift_task import STAND_POSE


class StandingLatent:
    """A latent space whose every action decodes to the standing pose."""

    def decode(self, actions):
        return np.tile(STAND_POSE, (len(np.asarray(actions)), 1))


def test_filmstrip_draws_four_rows_from_the_comparison_runs(render, tmp_path):
    latent, plan = StandingLatent(), np.zeros((220, 2))  # 7 s of control steps
    held = open_loop_sweep(latent, plan, [0.25])
    runs = ComparisonRuns(held, held, plan, None)
    nominal = SimpleNamespace(plan=plan)
    png = draw_filmstrip(tmp_path / "run", latent, nominal, 0.0, plan, 0.25, runs)
    assert png == tmp_path / "run" / "figures" / "fig7_filmstrip.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_mujoco_gl_that_names_no_backend_skips_the_filmstrip_with_one_warning(
    tmp_path, monkeypatch
):
    monkeypatch.setenv("MUJOCO_GL", "badvalue")
    latent, plan = StandingLatent(), np.zeros((40, 2))
    held = open_loop_sweep(latent, plan, [0.25])
    runs = ComparisonRuns(held, held, plan, None)
    warnings = []
    png = filmstrip_or_warning(warnings.append, tmp_path / "run", latent,
                               SimpleNamespace(plan=plan), 0.0, plan, 0.25, runs)  # fmt: skip
    assert png is None and not (tmp_path / "run" / "figures" / "fig7_filmstrip.png").exists()
    assert len(warnings) == 1 and "MUJOCO_GL='badvalue'" in warnings[0]
