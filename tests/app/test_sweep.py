"""``npimitate sweep``: the grid of runs, and the bookkeeping of running it on Dask (resumed runs
skipped, a failure kept with its traceback while the others complete, one table over all). The
lifts themselves are replaced by a task that writes a finished run folder, so these tests check
the sweep, not the experiment."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from npimitate.cli import main
from npimitate.experiment.lift_config import LiftExperimentConfig
from npimitate.experiment.sweep_runs import parse_setting, run_sweep, sweep_runs
from npimitate.io.config_file import config_from_toml
from npimitate.sim.robot import RIGID

GOLDEN_REPORT = Path(__file__).parent / "golden" / "report.json"
CALLS = []


def finished_run(config: str, folder: str) -> dict:
    """What a lift leaves: a complete run folder with its report.json (the golden one, with the
    run's seed and configuration); the seed 1 run fails."""
    from npimitate.io.runfolder import open_run_folder, write_json

    parsed = config_from_toml(config)
    CALLS.append(Path(folder).name)
    if parsed.seed == 1:
        raise RuntimeError("the planner found no stable plan (a stand-in failure)")
    report = json.loads(GOLDEN_REPORT.read_text())
    report["seed"] = parsed.seed
    report["config"]["seed"] = parsed.seed
    report["robot"]["servo_profile"] = parsed.servo.name
    with open_run_folder(folder, force=True, command="test") as staging:
        write_json(staging / "report.json", report)
    return {}


def test_the_grid_is_every_seed_with_every_combination_of_values():
    base = LiftExperimentConfig.quick()
    grid = [parse_setting("servo=rigid,compliant"), parse_setting("planner.max_trials=3,5")]
    runs = sweep_runs(base, [0, 4], grid)
    assert [r.name for r in runs][:3] == ["seed0-servo=rigid-planner.max_trials=3",
                                          "seed0-servo=rigid-planner.max_trials=5",
                                          "seed0-servo=compliant-planner.max_trials=3"]
    assert len(runs) == 8
    first = config_from_toml(runs[0].config)
    assert first.seed == 0 and first.servo == RIGID and first.planner.max_trials == 3
    assert first.nuts_samples == base.nuts_samples  # the base's other settings kept
    with pytest.raises(ValueError, match="--set"):
        sweep_runs(base, [0], [parse_setting("nonsense=1")])
    with pytest.raises(ValueError, match="FIELD=VALUE"):
        parse_setting("servo")


def test_a_sweep_resumes_keeps_failures_and_goes_on(tmp_path):
    from distributed import Client

    runs = sweep_runs(LiftExperimentConfig.quick(), [0, 1, 2], [])
    CALLS.clear()
    with Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None) as c:
        status = run_sweep(runs, tmp_path, c, task=finished_run, log=lambda message: None)
        assert status == {"seed0": "done", "seed1": "failed", "seed2": "done"}
        text = (tmp_path / "failed" / "seed1.txt").read_text()
        assert "Traceback" in text and "stand-in failure" in text
        assert json.loads((tmp_path / "sweep.json").read_text())["runs"] == status
        # again: the complete runs are skipped, the failed one is run once more
        status = run_sweep(runs, tmp_path, c, task=finished_run, log=lambda message: None)
    assert status == {"seed0": "complete", "seed1": "failed", "seed2": "complete"}
    assert sorted(CALLS) == ["seed0", "seed1", "seed1", "seed2"]
    from npimitate.commands.table import run_reports, table_text

    table = table_text(run_reports(tmp_path))
    assert "runs (2 runs)" in table and table.startswith("| result | paper |")


def test_the_command_lists_its_runs_and_refuses_a_bad_setting(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", str(out), "--seeds", "0-1", "--set", "servo=rigid", "--dry-run"]) == 0
    assert capsys.readouterr().out.splitlines() == ["seed0-servo=rigid: to run",
                                                    "seed1-servo=rigid: to run"]  # fmt: skip
    for argv in (["--set", "servo=soft"], ["--set", "nuts_samples=-1"], ["--seeds", "3-1"]):
        assert main(["sweep", str(out), *argv, "--dry-run"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and ("--set" in err[0] or "--seeds" in err[0]), err
    assert not out.exists()
