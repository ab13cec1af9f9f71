"""``npimitate lift --quick`` end to end: the report's contract and properties that hold whatever
the seed's research outcome (which changes from one CPU to another)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from npimitate.cli import main

# one worker runs every test of this module: the module's run fixture is made once
pytestmark = pytest.mark.xdist_group("lift_run")

REPORT_KEYS = {
    "schema", "demo", "latent", "plans", "open_loop", "open_loop_heavier", "policy", "holdout_mse",
    "policy_vs_plan", "limit_probe", "robustness", "calibration", "posterior_checks", "robot_limit",
    "robot", "config", "seed", "seconds_total", "versions", "baselines",
}  # fmt: skip


# --quick, smaller still where the contract does not depend on the size: a coarser holding map
# and sweep, fewer perturbed baseline lifts (the fast tier's budget)
SMALLER = """
sweep_masses_kg = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]
holding_grid = 3
baseline_masses_kg = [0.0, 1.0]
baseline_runs = 2
perturbed_runs = 2
"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lift")
    out, config = folder / "run", folder / "smaller.toml"
    config.write_text(SMALLER)
    argv = ["lift", "--quick", "--config", str(config), "--no-filmstrip", "--out", str(out)]
    assert main(argv) == 0  # the default demonstration
    return json.loads((out / "report.json").read_text()), out


GOLDEN_KEYS = Path(__file__).parent / "golden" / "report_keys.json"


def key_types(value):
    """The keys and value types of a JSON document: a dict's keys with theirs, a list as the
    types of its elements (one entry where they agree), a leaf as its JSON type."""
    if isinstance(value, dict):
        return {k: key_types(v) for k, v in value.items()}
    if isinstance(value, list):
        kinds = [key_types(v) for v in value]
        unique = [k for i, k in enumerate(kinds) if k not in kinds[:i]]
        return unique[:1] if len(unique) == 1 else unique
    if value is None:
        return "null"
    return {bool: "boolean", int: "number", float: "number", str: "string"}[type(value)]


def type_differences(got, want, path="report") -> list[str]:
    """Where ``got`` and ``want`` (``key_types``) differ: a key missing or added, or a type
    changed. A null on either side matches any type (a value the run's outcome may leave out),
    and so does an empty list."""
    if "null" in (got, want) or [] in (got, want):
        return []
    if isinstance(got, dict) and isinstance(want, dict):
        out = [f"{path}.{k}: missing" for k in want.keys() - got.keys()]
        out += [f"{path}.{k}: not in the golden keys" for k in got.keys() - want.keys()]
        for k in got.keys() & want.keys():
            out += type_differences(got[k], want[k], f"{path}.{k}")
        return out
    if isinstance(got, list) and isinstance(want, list):
        return [d for g in got for d in
                min((type_differences(g, w, f"{path}[]") for w in want), key=len)]  # fmt: skip
    return [] if got == want else [f"{path}: {got} where the golden keys have {want}"]


def test_report_json_has_the_golden_keys_and_types(report, request):
    """The report builder (``npimitate.experiment.lift_report``) against its golden file; after
    an intended change to report.json rewrite it with ``--update-golden`` and read the diff."""
    data, _ = report
    data = {k: v for k, v in data.items() if k not in ("config", "versions")}  # their own tests
    got = key_types(data)
    if request.config.getoption("--update-golden"):
        GOLDEN_KEYS.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
    differences = type_differences(got, json.loads(GOLDEN_KEYS.read_text()))
    assert not differences, "\n".join(differences[:20])


def test_report_has_the_contract_keys(report):
    data, out = report
    assert REPORT_KEYS <= set(data)
    assert data["schema"] == "npimitate.lift/6"
    assert set(data["demo"]) >= {"source", "frames", "synthetic"} and not data["demo"]["synthetic"]
    assert set(data["open_loop"]) >= {"plan_mass_kg", "masses_kg", "stable", "max_stable_mass_kg"}
    assert set(data["policy"]) >= {
        "trained_on_kg", "kernel", "mean", "prior_mean", "noise", "noise_variance", "masses_kg",
        "stable", "stable_range_kg", "fallback_share",
    }  # fmt: skip
    assert data["policy"]["mean"] == "select"  # the default: the paper's, unless it lifts none
    assert data["policy"]["prior_mean"] in ("zero", "posture")
    assert set(data["holdout_mse"]) >= {"gp", "linear"}
    offering = data["robot_limit"]["poses"]["offering"]
    held = dict(zip(data["robot_limit"]["masses_kg"], offering["share_held"], strict=True))
    for plan in data["plans"]:
        assert isinstance(plan["completes_lift"], bool) and plan["stable"] >= plan["completes_lift"]
        # planned again only when a run did not lift and some posture near the offering pose
        # holds the mass: one run if the plan kept lifts or nothing can end the lift, else all
        holdable = held.get(plan["mass_kg"], 1.0) > 0
        again = not plan["completes_lift"] and holdable
        assert plan["attempts"] == (data["config"]["plan_attempts"] if again else 1)
        # with the plan posterior on, every stable plan's is fitted from two starting widths
        # and checked; --quick fits none
        if plan["stable"] and data["config"]["planner"]["plan_posterior"]:
            assert isinstance(plan["posterior_converged"], bool)
        else:
            assert plan["posterior_converged"] is None
    # every posterior's checks, the plans' agreeing with their verdicts above
    checks = data["posterior_checks"]
    verdicts = [p["posterior_converged"] for p in data["plans"]]
    assert [p["passes"] for p in checks["plans"]] == verdicts
    nuts = checks["policy_nuts"]
    assert {"r_hat_max", "ess_bulk_min", "ess_tail_min", "divergences", "loo"} <= set(nuts)
    assert nuts["passes"] == (nuts["failures"] == [])
    # one output per latent action: the two posture axes and the lean of the legs
    assert set(nuts["loo"]) == {f"a{j}.y" for j in range(data["latent"]["dim"])} and len(
        nuts["loo"]) == 3  # fmt: skip
    # the calibration: a probability and a rate per mass, scored against each other
    # where NUTS passes its checks; a posterior that fails them predicts nothing
    cal, config = data["calibration"], data["config"]
    if not nuts["passes"]:
        assert cal is None and not (out / "figures" / "calibration.png").exists()
    else:
        assert cal["masses_kg"] == config["calibration_masses_kg"]
        assert len(cal["draws"]) == config["calibration_draws"]
        assert cal["runs"] == config["calibration_runs"] == len(cal["measured"])
        for name in ("predicted_probability", "measured_rate"):
            assert all(0.0 <= v <= 1.0 for v in cal[name])
            assert len(cal[name]) == len(cal["masses_kg"])
        measured = [sum(run[i] for run in cal["measured"]) / cal["runs"]
                    for i in range(len(cal["masses_kg"]))]
        assert cal["measured_rate"] == pytest.approx(measured)
        squared = [(p - y) ** 2 for run in cal["measured"]
                   for p, y in zip(cal["predicted_probability"], run, strict=True)]  # fmt: skip
        assert cal["brier"] == pytest.approx(sum(squared) / len(squared))
        one_try = [(float(p) - y) ** 2 for run in cal["measured"]
                   for p, y in zip(cal["unperturbed"], run, strict=True)]  # fmt: skip
        assert cal["brier_unperturbed"] == pytest.approx(sum(one_try) / len(one_try))
        assert (out / "figures" / "calibration.png").is_file()
    # every baseline beside the GP, run over the same sweep and the same perturbed masses
    baselines = data["baselines"]
    assert set(baselines["controllers"]) == {
        "lightest_plan", "heaviest_plan", "nearest_plan", "linear_policy", "gp_cop_frozen",
        "gp_policy",
    }  # fmt: skip
    assert baselines["perturbed_masses_kg"] == config["baseline_masses_kg"]
    assert baselines["perturbed_runs"] == config["baseline_runs"]
    swept = len(baselines["masses_kg"])
    for row in baselines["controllers"].values():
        assert len(row["stable"]) == swept
        assert len(row["perturbed_completed"]) == len(config["baseline_masses_kg"])
        assert row["perturbed_total"] == sum(row["perturbed_completed"])
        assert 0 <= row["perturbed_total"] <= baselines["perturbed_runs"] * swept
    gp = baselines["controllers"]["gp_policy"]
    assert gp["stable"] == data["policy"]["stable"]  # the evaluation's own sweep
    # every plan learned its lean from static holds first, and reports them
    for plan in data["plans"]:
        assert plan["balance_holds"] == plan["lean"]["prior"]["holds"] > 0
    # where the closed-loop posture lay between the lightest and heaviest training histories
    policy = data["policy"]
    blends = dict(zip(policy["masses_kg"], policy["history_blend"], strict=True))
    assert all(b is None or math.isfinite(b) for b in blends.values())
    light, heavy = min(policy["trained_on_kg"]), max(policy["trained_on_kg"])
    lifted = dict(zip(policy["masses_kg"], policy["stable"], strict=True))
    if lifted[light] and lifted[heavy]:  # lifting each, it is nearer each one's history
        assert blends[light] < blends[heavy], blends
    assert math.isfinite(policy["history_separation"]) and policy["history_separation"] > 0
    # the sweeps always include the training masses, so holding them is measured
    assert set(data["policy"]["trained_on_kg"]) <= set(data["policy"]["masses_kg"])
    compare = data["policy_vs_plan"]
    assert set(compare) >= {"mass_kg", "cop_rmse_policy", "cop_rmse_open_loop", "history_blend",
                            "cop_rmse_open_loop_heavier"}  # fmt: skip
    assert math.isfinite(compare["cop_rmse_open_loop_heavier"])
    # the open loop executes the lightest training plan: it lies on that history, nearer it than
    # to the heaviest one; the heavier open loop lies on the heaviest
    placed = compare["history_blend"]
    assert set(placed) == {"plan", "policy", "open_loop", "open_loop_heavier"}
    assert all(math.isfinite(v) for v in placed.values()), placed
    assert abs(placed["open_loop"]) < 0.5 and abs(placed["open_loop_heavier"] - 1) < 0.5, placed
    assert set(data["versions"]) == {"npimitate", "jax", "numpyro", "mujoco", "arviz"}
    limit = data["robot_limit"]
    assert set(limit) >= {"max_held_kg", "hold_s", "masses_kg", "poses"}
    # the holding map's masses: its grid up to the sweep's top, and every planned mass
    from npimitate.experiment.holding import HOLDING_KG

    top = max(data["policy"]["masses_kg"])
    planned = {p["mass_kg"] for p in data["plans"]}
    expected = {m for m in HOLDING_KG if m <= top} | {top} | {m for m in planned if m <= top}
    assert set(limit["masses_kg"]) == expected
    assert set(limit["poses"]) == {"deepest", "offering"}
    for pose in limit["poses"].values():
        assert set(pose) >= {"centre", "radius", "postures", "share_held", "max_held_kg"}
        assert len(pose["share_held"]) == len(limit["masses_kg"])
    assert limit["max_held_kg"] == limit["poses"]["offering"]["max_held_kg"]
    for run in ("open_loop", "policy"):
        upright, stable = data[run]["upright"], data[run]["stable"]
        assert len(upright) == len(data[run]["masses_kg"])
        assert all(up or not ok for up, ok in zip(upright, stable, strict=True))
    for name in ("report.md", "demo.json", "latent_path.nc", "policy/policy_nuts.nc",
                 "evaluation.nc", "holding_map.json", "figures/holding_map.png"):  # fmt: skip
        assert (out / name).is_file(), name
    assert len(list((out / "figures").glob("*.png"))) >= 5
    import xarray as xr

    nuts = out / "policy" / "policy_nuts.nc"
    with xr.open_dataset(nuts, group="posterior", engine="h5netcdf") as posterior:
        assert posterior.attrs["policy_state"] == "cop, load, phase"
    # every plan folder says what it was made from, so that `npimitate evaluate` rebuilds it
    summaries = [json.loads(p.read_text()) for p in sorted(out.glob("plans/*/plan.json"))]
    assert len(summaries) == len(list(out.glob("plans/*/plan.nc"))) >= 2
    for summary in summaries:
        assert summary["demo"] == data["config"]["demo"] and summary["seed"] == data["seed"]
        assert summary["robot"] == data["robot"]
        assert summary["balance"] == data["demo"]["balance"]
        assert summary["pace"] == data["demo"]["pace"]
        assert summary["attempts"] in (1, data["config"]["plan_attempts"])


def test_evaluation_holds_the_traces_of_every_sweep(report):
    import xarray as xr

    data, out = report
    with xr.open_dataset(out / "evaluation.nc", engine="h5netcdf") as ds:
        assert list(ds["mass"].values) == data["policy"]["masses_kg"]
        for run, key in (
            ("open_loop",) * 2,
            ("policy",) * 2,
            ("heavier_plan", "open_loop_heavier"),
        ):
            assert ds[f"{run}_cop"].dims == ("mass", "time")
            assert ds[f"{run}_joint_angles"].shape[-1] == 25
            assert list(ds[f"{run}_completed_lift"].values.astype(bool)) == data[key]["stable"]
            fell = ds[f"{run}_fail_step"].values >= 0
            assert list(~fell) == data[key]["upright"]
        # the gate's fallback share is the gated share of the steps each run executed
        gated, fail_step = ds["policy_gated"].values, ds["policy_fail_step"].values
        for share, row, fell in zip(data["policy"]["fallback_share"], gated, fail_step,
                                    strict=True):  # fmt: skip
            steps = fell + 1 if fell >= 0 else row.shape[0]
            assert share == pytest.approx(row[:steps].mean()) and not row[steps:].any()


def test_policy_record_holds_the_fits_evidence(report):
    _, out = report
    record = json.loads((out / "policy" / "policy_map.json").read_text())
    assert record["inputs"] == "cop+load+phase"
    assert record["state"] == ["cop", "load", "phase"]  # the length scales' order
    assert all(len(h["lengthscale"]) == 3 for h in record["hyperparameters"])
    evidence = record["evidence"]
    assert set(evidence) == {"log_marginal_likelihood", "loo_log_density"}
    for values in evidence.values():
        # one per latent action: the two posture axes and the lean of the legs
        assert len(values) == len(record["hyperparameters"]) == 3
        assert all(math.isfinite(v) for v in values)


def test_heavier_plan_open_loop_replays_its_own_lift(report):
    data, _ = report
    heavier, heaviest = data["open_loop_heavier"], max(data["policy"]["trained_on_kg"])
    assert heavier["plan_mass_kg"] == heaviest
    assert heavier["masses_kg"] == data["open_loop"]["masses_kg"]
    lifted = dict(zip(heavier["masses_kg"], heavier["stable"], strict=True))
    # the sweep executes the plan as planning did: at its own mass it does what its plan did
    completes = {p["mass_kg"]: p["completes_lift"] for p in data["plans"]}
    assert lifted[heaviest] == completes[heaviest]
    top = heavier["max_stable_mass_kg"]
    assert top is None or all(lifted[m] for m in heavier["masses_kg"] if m <= top)


def test_the_robustness_record_counts_its_runs(report):
    data, _ = report
    robust = data["robustness"]
    assert robust["runs"] == data["config"]["perturbed_runs"] == len(robust["policy"])
    assert robust["mass_kg"] == max(data["policy"]["trained_on_kg"])
    assert robust["policy_completed"] == sum(robust["policy"])
    assert robust["plan_completed"] == sum(robust["plan"])


def test_the_run_folder_is_complete_and_its_manifest_lists_every_file(report):
    from npimitate.io.runfolder import MANIFEST

    _, out = report
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["status"] == "complete"
    listed = {f["path"] for f in manifest["files"]}
    present = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert listed == present - {MANIFEST}


def test_existing_run_folder_is_refused(report, capsys):
    _, out = report
    assert main(["lift", "--quick", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err


def test_the_policy_file_plays_the_runs_policy_again(report, capsys):
    """Known answer: the policy reloaded from policy/policy.nc, closed loop at a swept mass,
    does step for step what the run's sweep recorded there (evaluation.nc)."""
    import numpy as np
    import xarray as xr

    from npimitate.experiment.playback import play
    from npimitate.io.datasets import qpos_of
    from npimitate.io.policy_file import read_policy_file

    _, out = report
    policy = read_policy_file(out / "policy" / "policy.nc")
    with xr.open_dataset(out / "evaluation.nc", engine="h5netcdf") as ds:
        swept = ds.sel(mass=0.5).load()
    result, lifted = play(policy, 0.5)
    np.testing.assert_array_equal(result.joint_angles[0], swept["policy_joint_angles"].values)
    assert lifted == bool(swept["policy_completed_lift"])
    np.testing.assert_array_equal(swept["policy_qpos"].values, qpos_of(result.states[0]))
    assert main(["play", str(out), "--mass", "0.5"]) == 0
    said = capsys.readouterr().out
    assert said.startswith("0.5 kg: ") and ("completed the lift" in said) == lifted


def test_a_changed_or_foreign_policy_file_is_refused(report, tmp_path, capsys):
    import xarray as xr

    from npimitate.io.policy_file import read_policy_file

    _, out = report
    with xr.open_dataset(out / "policy" / "policy.nc", engine="h5netcdf") as ds:
        ds = ds.load()
    changed = ds.copy(deep=True)
    changed["nominal_actions"].values[0, 0] += 1e-9
    changed.to_netcdf(tmp_path / "changed.nc", engine="h5netcdf")
    with pytest.raises(ValueError, match="does not match its sha256"):
        read_policy_file(tmp_path / "changed.nc")
    ds.assign_attrs(format="npimitate.policy/0").to_netcdf(tmp_path / "old.nc", engine="h5netcdf")
    with pytest.raises(ValueError, match="not a policy file of format npimitate.policy/1"):
        read_policy_file(tmp_path / "old.nc")
    # through the command: a folder whose policy.nc changed is refused by its manifest, exit 2
    (tmp_path / "run").mkdir()
    assert main(["play", str(tmp_path / "run"), "--mass", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "RUN" in err[0]


def test_play_writes_its_video_from_the_lifts_states(report, tmp_path, render, monkeypatch):
    """The command hands the lift's physics states to the writer; the writer makes a gif of one
    frame per state (here on the first ten, to keep the test short)."""
    import imageio.v3 as iio

    from npimitate.commands import play

    _, out = report
    handed = {}
    monkeypatch.setattr(play, "write_video", lambda path, states, mass: handed.update(
        path=path, states=states, mass=mass))  # fmt: skip
    video = tmp_path / "lift.gif"
    assert main(["play", str(out), "--mass", "0.25", "--video", str(video)]) == 0
    assert handed["path"] == video and handed["mass"] == 0.25 and handed["states"].ndim == 2
    monkeypatch.undo()
    play.write_video(video, handed["states"][:10], 0.25)
    frames = iio.imread(video)
    assert frames.shape[0] == 10 and frames.ndim == 4 and frames.shape[-1] in (3, 4)
    assert main(["play", str(out), "--mass", "0.0", "--video", str(video)]) == 2  # no --force


def test_a_video_the_command_cannot_write_is_refused_before_the_lift(report, tmp_path, capsys,
                                                                     monkeypatch):  # fmt: skip
    _, out = report
    assert main(["play", str(out), "--mass", "0", "--video", str(tmp_path / "x.avi")]) == 2
    assert ".mp4 or .gif" in capsys.readouterr().err
    monkeypatch.setenv("MUJOCO_GL", "nonsense")
    assert main(["play", str(out), "--mass", "0", "--video", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "MUJOCO_GL" in err[0]


def test_the_readmes_gymnasium_snippet_drives_the_environment_with_the_runs_policy(report):
    import re

    _, out = report
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    snippet = re.findall(r"```python\n(.*?)```", readme, re.S)[1]
    policy = '"runs/lift/policy/policy.nc"'
    assert policy in snippet
    namespace: dict = {}
    exec(snippet.replace(policy, repr(str(out / "policy" / "policy.nc"))), namespace)
    assert namespace["info"]["reason"] in ("fell", "time limit") and namespace["done"]
    assert namespace["info"]["mass_kg"] == 0.7
