"""Figure 7, the filmstrip of ``lift`` (which ``lift --quick --no-filmstrip`` in test_lift skips):
drawn from the comparison's rollouts (skipped where no offscreen OpenGL exists)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from npimitate.experiment import ComparisonRuns, LiftExperimentConfig, open_loop_sweep
from npimitate.lift_run import LiftRun
from npimitate.sim.lift_task import STAND_POSE


class StandingLatent:
    """A latent space whose every action decodes to the standing pose."""

    def decode(self, actions):
        return np.tile(STAND_POSE, (len(np.asarray(actions)), 1))


def test_filmstrip_draws_four_rows_from_the_comparison_runs(render, tmp_path):
    latent, plan = StandingLatent(), np.zeros((220, 2))  # 7 s of control steps
    run = LiftRun(LiftExperimentConfig(compare_mass_kg=0.25), tmp_path / "run", log=lambda *a: None)
    held = open_loop_sweep(latent, plan, [0.25])
    run._compare_runs = ComparisonRuns(held, held, plan, None)
    nominal = SimpleNamespace(mass_kg=0.0, plan=plan)
    run.filmstrip(latent, {0.25: SimpleNamespace(plan=plan)}, nominal)
    png = tmp_path / "run" / "figures" / "fig7_filmstrip.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert run.figures["Fig. 7: filmstrip"] == "figures/fig7_filmstrip.png"
