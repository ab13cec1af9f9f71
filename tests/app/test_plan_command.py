"""``npimitate plan``: bad input in one line, refusing a used folder, the files it writes."""

from __future__ import annotations

import json

import pytest

from npimitate.cli import main
from npimitate.sim.robot import COMPLIANT

PLAN_KEYS = {"mass_kg", "stable", "completes_lift", "trials", "seconds", "latent_rmse_to_teacher",
             "mean_abs_cop", "mean_abs_gyro", "ppc_coverage_90", "ppc_cop_bias_sd"}  # fmt: skip


def test_negative_mass_is_a_one_line_error(tmp_path, capsys):
    assert main(["plan", "--mass", "-1", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--mass" in err[0]


def test_missing_bvh_is_a_one_line_error(tmp_path, capsys):
    missing = tmp_path / "nope.bvh"
    assert main(["plan", "--mass", "0", "--demo", str(missing), "--out", str(tmp_path / "r")]) == 2
    assert "nope.bvh" in capsys.readouterr().err


def test_existing_non_empty_folder_is_refused_without_force(tmp_path, capsys):
    (tmp_path / "old.txt").write_text("keep me")
    assert main(["plan", "--mass", "0", "--out", str(tmp_path)]) == 2
    assert "--force" in capsys.readouterr().err
    assert (tmp_path / "old.txt").read_text() == "keep me"


@pytest.mark.slow
def test_quick_plan_writes_every_artifact(tmp_path):
    out = tmp_path / "plan"
    with_posterior = tmp_path / "posterior.toml"
    with_posterior.write_text("[planner]\nplan_posterior = true\n")  # --quick's has none
    argv = ["plan", "--mass", "0", "--quick", "--config", str(with_posterior), "--max-trials", "1"]
    assert main([*argv, "--out", str(out)]) == 0
    summary = json.loads((out / "plan.json").read_text())
    assert PLAN_KEYS <= set(summary)
    assert summary["mass_kg"] == 0.0 and summary["trials"] == 1
    assert summary["robot"] == COMPLIANT.as_dict()  # the default servos
    assert summary["demo_sha256"] and summary["demo"] == "pick-up"  # the shipped file, by hash
    assert isinstance(summary["completes_lift"], bool)
    assert summary["stable"] or not summary["completes_lift"]
    for name in ("plan.nc", "trials.nc", "figures/planning.png"):
        assert (out / name).is_file(), name
    assert (out / "plan_posterior.nc").is_file() == summary["stable"]
    assert not list(out.glob(".*tmp*"))  # atomic writes leave no temporaries
