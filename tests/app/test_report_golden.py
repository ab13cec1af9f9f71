"""report.md rendered from a fixed report.json equals the golden file, line for line.

After an intended change to report.md, rewrite it with ``pytest tests/app/test_report_golden.py
--update-golden`` and read the diff.
"""

from __future__ import annotations

import json
from pathlib import Path

from npimitate.report.markdown import render_markdown

GOLDEN = Path(__file__).parent / "golden"
FIGURES = {
    "Fig. 2: latent posture space": "figures/fig2_latent_path.png",
    "Fig. 5: state sequences": "figures/fig5_state_sequences.png",
    "Fig. 6: policy vs plan": "figures/fig6_policy_vs_plan.png",
    "Fig. 7: filmstrip": "figures/fig7_filmstrip.png",
}


def test_report_md_matches_the_golden_file(request):
    report = json.loads((GOLDEN / "report.json").read_text())
    rendered = render_markdown(report, FIGURES, "npimitate lift --seed 0", "2026-01-01")
    golden = GOLDEN / "report.md"
    if request.config.getoption("--update-golden"):
        golden.write_text(rendered)
    assert rendered.splitlines() == golden.read_text().splitlines()
