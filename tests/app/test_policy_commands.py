"""``npimitate fit-policy`` and ``npimitate evaluate``: bad input in one line, refusing a used
folder, and the files they write from real (quick) plan folders."""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest
import xarray as xr
from plan_folders import mark_complete, rewrite_summary, summary, write_fake_plan

from npimitate.cli import main
from npimitate.experiment import (
    DEFAULT_POLICY_INPUTS,
    POLICY_NOISE_GRID,
    POLICY_NOISE_VARIANCE,
    parse_kernel_names,
)
from npimitate.experiment.demonstration import DEFAULT_DEMO
from npimitate.sim.robot import COMPLIANT

# one worker runs every test of this module: the module's run fixture is made once
pytestmark = pytest.mark.xdist_group("plan_folder")

COMMANDS = ("fit-policy", "evaluate")
POLICY_KEYS = {"trained_on_kg", "kernel", "inputs", "mean", "prior_mean", "noise",
               "noise_variance", "noise_selection", "state", "restarts_agree", "evidence",
               "optimisation", "hyperparameters", "holdout_mse"}  # fmt: skip
HOLDOUT_KEYS = {"gp", "linear", "n_train", "n_test"}


def one_line_error(capsys) -> str:
    """The single line a bad-input run printed on stderr."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("npimitate: error: "), err[0]
    return err[0]


@pytest.mark.parametrize("command", COMMANDS)
def test_missing_plan_folder_is_a_one_line_error(command, tmp_path, capsys):
    missing = tmp_path / "no-such-plan"
    assert main([command, "--plan", str(missing), "--out", str(tmp_path / "out")]) == 2
    err = one_line_error(capsys)
    assert "--plan" in err and "no-such-plan" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_folder_without_plan_nc_names_the_folder(command, tmp_path, capsys):
    empty = tmp_path / "empty-plan"
    empty.mkdir()
    (empty / "plan.json").write_text(json.dumps(summary()))
    mark_complete(empty)
    assert main([command, "--plan", str(empty), "--out", str(tmp_path / "out")]) == 2
    err = one_line_error(capsys)
    assert str(empty) in err and "plan.nc" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_unreadable_plan_nc_names_the_file(command, tmp_path, capsys):
    garbage = tmp_path / "garbage-plan"
    garbage.mkdir()
    (garbage / "plan.json").write_text(json.dumps(summary()))
    (garbage / "plan.nc").write_text("not a netCDF file\n")
    mark_complete(garbage)
    assert main([command, "--plan", str(garbage), "--out", str(tmp_path / "out")]) == 2
    err = one_line_error(capsys)
    assert str(garbage / "plan.nc") in err and "not a readable plan file" in err
    assert not (tmp_path / "out").exists()


def test_netcdf_that_is_not_a_plan_names_what_is_missing(tmp_path, capsys):
    other = tmp_path / "other"
    other.mkdir()
    (other / "plan.json").write_text(json.dumps(summary()))
    xr.Dataset({"x": (("t",), np.zeros(3))}).to_netcdf(other / "plan.nc", engine="h5netcdf")
    mark_complete(other)
    assert main(["fit-policy", "--plan", str(other), "--out", str(tmp_path / "out")]) == 2
    err = one_line_error(capsys)
    assert str(other / "plan.nc") in err
    for name in ("history_states", "initial_state", "mass_kg", "stable"):
        assert name in err


@pytest.mark.parametrize("command", COMMANDS)
def test_unstable_plan_is_refused(command, tmp_path, capsys):
    good = write_fake_plan(tmp_path / "good", mass_kg=0.0)
    bad = write_fake_plan(tmp_path / "shaky", mass_kg=0.5, stable=False)
    argv = [command, "--plan", str(good), "--plan", str(bad), "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = one_line_error(capsys)
    assert str(bad) in err and "not stable" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_existing_non_empty_out_folder_is_refused_without_force(command, tmp_path, capsys):
    plan = write_fake_plan(tmp_path / "plan")
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("keep me")
    assert main([command, "--plan", str(plan), "--out", str(out)]) == 2
    assert "--force" in one_line_error(capsys)
    assert [p.name for p in out.iterdir()] == ["old.txt"]
    assert (out / "old.txt").read_text() == "keep me"


def test_evaluate_refuses_to_compare_at_a_training_mass(tmp_path, capsys):
    light = write_fake_plan(tmp_path / "light", mass_kg=0.0)
    heavy = write_fake_plan(tmp_path / "heavy", mass_kg=1.0)
    again = write_fake_plan(tmp_path / "again", mass_kg=1.0)
    argv = ["evaluate", "--plan", str(light), "--plan", str(heavy), "--compare-plan", str(again),
            "--out", str(tmp_path / "out")]  # fmt: skip
    assert main(argv) == 2
    err = one_line_error(capsys)
    assert "--compare-plan" in err and "1 kg" in err and "training mass" in err
    assert not (tmp_path / "out").exists()


def test_evaluate_refuses_plans_made_with_different_servo_gains(tmp_path, capsys):
    soft = write_fake_plan(tmp_path / "soft")
    stiff = write_fake_plan(tmp_path / "stiff", mass_kg=1.0)
    rewrite_summary(soft, robot={"servo_kp": 40.0, "servo_kv": 2.0})
    rewrite_summary(stiff, robot={"servo_kp": 600.0, "servo_kv": 6.0, "servo_interpolate": True})
    argv = ["evaluate", "--plan", str(soft), "--plan", str(stiff), "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = one_line_error(capsys)
    assert "--plan" in err and "servo profiles" in err and "rigid (kp 600" in err
    assert not (tmp_path / "out").exists()


def test_evaluate_refuses_plans_of_different_retargeting_rules(tmp_path, capsys):
    paced = write_fake_plan(tmp_path / "paced")
    raw = write_fake_plan(tmp_path / "raw", mass_kg=1.0)
    for folder, speed in ((paced, 2.5), (raw, None)):
        rewrite_summary(folder, pace={"speed_limit_rad_s": speed, "time_scale": 1.0})
    argv = ["evaluate", "--plan", str(paced), "--plan", str(raw), "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = one_line_error(capsys)
    assert "--plan" in err and "retargeting rules" in err and "speed_limit None" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("option", "given", "recorded"), [("--seed", "3", 0), ("--demo", "synthetic", "clip.bvh")]
)
def test_evaluate_refuses_a_teacher_the_plans_were_not_made_with(
    option, given, recorded, tmp_path, capsys, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "clip.bvh").write_text("")
    plan = write_fake_plan(tmp_path / "plan")
    key = option.lstrip("-")
    changes = {key: recorded}
    if key == "demo":
        changes["demo_sha256"] = hashlib.sha256(b"").hexdigest()
    rewrite_summary(plan, **changes)
    argv = ["evaluate", "--plan", str(plan), option, given, "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = one_line_error(capsys)
    assert option in err and str(recorded) in err and "plan.json" in err
    assert not (tmp_path / "out").exists()


def test_evaluate_names_a_recorded_demonstration_it_cannot_find(tmp_path, capsys):
    plan = write_fake_plan(tmp_path / "plan")
    rewrite_summary(plan, demo=str(tmp_path / "gone.bvh"), demo_sha256="0" * 64)
    assert main(["evaluate", "--plan", str(plan), "--out", str(tmp_path / "out")]) == 2
    err = one_line_error(capsys)
    assert "plan.json: demo" in err and "gone.bvh" in err and "not a file here" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("masses", ["a,b", "-0.5", "0,-1", "0,nan", "inf", ","])
def test_bad_masses_is_a_one_line_error(masses, tmp_path, capsys):
    plan = tmp_path / "plan"
    plan.mkdir()
    out = tmp_path / "out"
    assert main(["evaluate", "--plan", str(plan), "--sweep-masses", masses, "--out", str(out)]) == 2
    err = one_line_error(capsys)
    assert "--sweep-masses" in err
    assert not out.exists()


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("noise", ["0", "-1e-3", "nan", "inf", "fit"])
def test_bad_policy_noise_is_a_one_line_error(command, noise, tmp_path, capsys):
    plan = write_fake_plan(tmp_path / "plan")
    out = tmp_path / "out"
    argv = [command, "--policy-noise", noise, "--out", str(out)]
    assert main([*argv, "--plan", str(plan)]) == 2
    err = one_line_error(capsys)
    assert "--policy-noise" in err and noise in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("command", "option", "value"),
    [("lift", "--servo", "soft"), ("plan", "--servo", "40"), ("lift", "--sweep-masses", "0,-0.5")],
)  # fmt: skip
def test_bad_servo_gains_and_sweep_are_one_line_errors(command, option, value, tmp_path, capsys):
    out = tmp_path / "out"
    argv = [command, option, value, "--out", str(out)] + (
        ["--mass", "0"] if command == "plan" else []
    )
    assert main(argv) == 2
    err = one_line_error(capsys)
    assert option.split("-")[-1] in err and ("servo" in err or "masses" in err)
    assert not out.exists()


def test_kernel_lists_parse_in_order_and_unknown_names_are_named():
    # the benchmarks' --kernels option
    assert parse_kernel_names(" se, matern52 ,") == ["se", "matern52"]
    with pytest.raises(ValueError, match=r"unknown kernels \['foo'\]; expected names of \['se'"):
        parse_kernel_names("se,foo")
    with pytest.raises(ValueError, match="none given"):
        parse_kernel_names(" , ")


@pytest.mark.parametrize("command", COMMANDS)
def test_plans_in_other_latent_dimensions_than_their_teacher_are_refused(command, tmp_path,
                                                                         capsys):  # fmt: skip
    """The fake plan acts in 2 latent dimensions; the synthetic lift's latent space, rebuilt
    from its plan.json, has 3 (the lean of the legs added)."""
    plan = write_fake_plan(tmp_path / "plan")
    out = tmp_path / "out"
    assert main([command, "--plan", str(plan), "--out", str(out)]) == 2
    err = one_line_error(capsys)
    assert "--plan" in err and "2 latent dimensions" in err and "in 3" in err
    assert not out.exists()


# --- the happy path, on a real plan folder ----------------------------------------------------
# One quick one-trial 0 kg plan (one to two and a half minutes on 2 loaded cores) serves every
# test below. A second training mass would cost as much again and, with one trial, does not come
# out stable (0.25 kg did not, 2026-12), so the two-plan cases above use written plan files.


NOTEBOOK_PLANS = Path(__file__).resolve().parents[2] / "notebooks" / "plans"


@pytest.fixture(scope="module")
def plan_folder(tmp_path_factory):
    """The default planner's 0 kg plan that the notebooks read (``npimitate plan --mass 0
    --seed 0``, a complete run folder), copied once for this module."""
    out = tmp_path_factory.mktemp("plans") / "plan-0kg"
    shutil.copytree(NOTEBOOK_PLANS / "0kg", out)
    assert json.loads((out / "plan.json").read_text())["stable"], "the 0 kg plan is not stable"
    with xr.open_dataset(out / "plan.nc", engine="h5netcdf") as ds:
        steps = ds.sizes["time"]
    return out, steps


def summary_description(summary: dict) -> dict:
    """The keys of ``policy_map.json`` that say how the policy was made (the policy file's
    ``description``)."""
    keys = ("trained_on_kg", "kernel", "inputs", "mean", "prior_mean", "noise", "noise_variance",
            "noise_selection")  # fmt: skip
    return {k: summary[k] for k in keys}


def check_holdout(holdout, total_steps):
    assert set(holdout) == HOLDOUT_KEYS
    for key in ("gp", "linear"):
        assert math.isfinite(holdout[key]) and holdout[key] >= 0, (key, holdout[key])
    assert 0 < holdout["n_test"] < holdout["n_train"]
    assert holdout["n_train"] + holdout["n_test"] == total_steps


@pytest.mark.slow
def test_fit_policy_writes_policy_map_json_with_the_options_given(plan_folder, tmp_path, capsys):
    plan, steps = plan_folder
    out = tmp_path / "policy"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    argv = ["fit-policy", "--plan", str(plan), "--kernel", "matern52",
            "--policy-inputs", "posture+cop", "--policy-noise", "map", "--policy-mean", "posture",
            "--out", str(out), "--force"]  # fmt: skip
    assert main(argv) == 0
    assert str(out / "policy_map.json") in capsys.readouterr().out
    assert not (out / "notes.txt").exists()  # --force replaces the folder as a whole
    summary = json.loads((out / "policy_map.json").read_text())
    assert set(summary) == POLICY_KEYS
    from npimitate.io.policy_file import read_policy_file

    policy = read_policy_file(out / "policy.nc")  # the policy to play again
    assert policy.description == summary_description(summary) and policy.fit.prior_mean == "posture"
    assert summary["trained_on_kg"] == [0.0]
    assert summary["kernel"] == "matern52"
    assert summary["inputs"] == "posture+cop"
    assert summary["noise"] == "map"
    assert summary["prior_mean"] == "posture"
    assert isinstance(summary["restarts_agree"], bool)
    d_a = xr.open_dataset(plan / "plan.nc", engine="h5netcdf")["plan"].shape[1]  # with the lean
    assert len(summary["optimisation"]) == d_a  # one record per action dimension
    for record in summary["optimisation"]:
        assert len(record["restart_losses"]) == 2  # lift's policy_restarts, 2
        assert record["loss"] <= min(v for v in record["restart_losses"] if v is not None)
    hyperparameters = summary["hyperparameters"]
    assert len(hyperparameters) == d_a  # one GP per latent action dimension
    for h in hyperparameters:
        assert len(h["lengthscale"]) == d_a + 1  # ARD over the state (the posture, cop): no phase
        assert all(v > 0 for v in h["lengthscale"]) and h["variance"] > 0, h
        assert h["noise_variance"] > 0, h  # fitted (--policy-noise map)
    assert summary["noise_variance"] == [h["noise_variance"] for h in hyperparameters]
    check_holdout(summary["holdout_mse"], steps)
    assert not list(out.glob(".*tmp*"))  # atomic writes leave no temporaries


@pytest.mark.slow
def test_evaluate_writes_evaluation_json(plan_folder, tmp_path, capsys):
    plan, steps = plan_folder
    out = tmp_path / "evaluation"
    sweep = [0.0, 0.25]
    argv = ["evaluate", "--plan", str(plan), "--sweep-masses", "0,0.25", "--perturbed-runs", "2",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert str(out / "evaluation.json") in capsys.readouterr().out
    result = json.loads((out / "evaluation.json").read_text())
    assert set(result) == {
        "masses_kg", "open_loop", "policy", "holdout_mse", "teacher", "robot", "robustness"
    }
    assert result["masses_kg"] == sweep
    # every sweep's traces, as lift writes them, agreeing with the verdicts
    with xr.open_dataset(out / "evaluation.nc", engine="h5netcdf") as ds:
        assert list(ds["mass"].values) == sweep
        assert list(ds["policy_completed_lift"].values) == result["policy"]["stable"]
        assert list(ds["open_loop_completed_lift"].values) == result["open_loop"]["stable"]
    # the teacher and the robot the plan was made with (its plan.json): the default
    # demonstration, seed 0, the model's servos
    recorded = json.loads((plan / "plan.json").read_text())
    assert result["teacher"] == {k: recorded[k] for k in ("demo", "seed", "balance", "pace")}
    assert result["teacher"]["demo"] == DEFAULT_DEMO and result["teacher"]["seed"] == 0
    assert result["robot"] == recorded["robot"] == COMPLIANT.as_dict()

    open_loop, policy = result["open_loop"], result["policy"]
    assert open_loop["plan_mass_kg"] == 0.0
    assert policy["trained_on_kg"] == [0.0]
    assert policy["history_separation"] is None  # one training mass: nothing to be apart from
    assert policy["kernel"] == "se" and policy["inputs"] == DEFAULT_POLICY_INPUTS  # the defaults
    # the default picks the noise from the grid by a closed-loop check at the training mass
    assert policy["noise"] == "select"
    last = policy["noise_selection"][-1]
    expected = last["noise_variance"] if all(last["lifts"]) else POLICY_NOISE_VARIANCE
    assert policy["noise_variance"] == [expected] * len(policy["noise_variance"])  # held
    assert len(policy["noise_variance"]) == len(recorded_dims(plan_folder[0]))
    # the paper's prior mean first over the grid, largest noise first; the posture mean only
    # where no noise lifts the training mass with the paper's (npimitate.experiment.choose_policy)
    assert policy["mean"] == "select" and policy["prior_mean"] in ("zero", "posture")
    by_mean = {}
    for t in policy["noise_selection"]:
        by_mean.setdefault(t["prior_mean"], []).append(t)
    assert list(by_mean) == ["zero", "posture"][: len(by_mean)]
    for records in by_mean.values():
        tried = [t["noise_variance"] for t in records]
        assert tried == sorted(POLICY_NOISE_GRID, reverse=True)[: len(tried)]
    if "posture" in by_mean:
        assert not any(all(t["lifts"]) for t in by_mean["zero"])
    for part in (open_loop, policy):
        assert len(part["stable"]) == len(sweep)
        assert all(isinstance(ok, bool) for ok in part["stable"])
        assert len(part["mean_abs_cop"]) == len(sweep)
        assert all(math.isfinite(c) and c >= 0 for c in part["mean_abs_cop"])
    assert len(policy["fallback_share"]) == len(sweep)
    d_a = len(recorded_dims(plan))  # one GP per latent action dimension
    assert {k: len(v) for k, v in policy["evidence"].items()} == {
        "log_marginal_likelihood": d_a, "loo_log_density": d_a
    }  # fmt: skip
    assert all(0.0 <= share <= 1.0 for share in policy["fallback_share"])

    best = open_loop["max_stable_mass_kg"]
    if open_loop["stable"][0]:  # the largest mass up to which every lighter one was stable
        n = sweep.index(best) + 1
        assert all(open_loop["stable"][:n]) and (n == len(sweep) or not open_loop["stable"][n])
    else:
        assert best is None

    stable_range = policy["stable_range_kg"]
    if stable_range is None:  # the trained mass (0 kg, swept first) was not lifted closed loop
        assert not policy["stable"][0]
    else:
        lo, hi = stable_range
        assert lo in sweep and hi in sweep and lo <= hi
        inside = [ok for m, ok in zip(sweep, policy["stable"], strict=True) if lo <= m <= hi]
        assert inside and all(inside)
        assert lo <= 0.0 <= hi  # the run holds the trained mass
    check_holdout(result["holdout_mse"], steps)


def recorded_dims(plan) -> list[str]:
    """The latent dimensions a plan folder's plan acts in."""
    with xr.open_dataset(plan / "plan.nc", engine="h5netcdf") as ds:
        return list(ds["latent_dim"].values)


def relabelled_plan(folder, destination, mass_kg: float):
    """A copy of a plan folder whose plan.nc and plan.json claim another mass (its states are the
    original's), with its manifest rewritten to match, as a run for that mass would have written
    it."""
    shutil.copytree(folder, destination)
    with xr.open_dataset(folder / "plan.nc", engine="h5netcdf") as ds:
        ds.load().assign_attrs(mass_kg=float(mass_kg)).to_netcdf(
            destination / "plan.nc", engine="h5netcdf"
        )
    rewrite_summary(destination, mass_kg=float(mass_kg))
    return destination


@pytest.mark.slow
def test_evaluate_compares_the_policy_with_a_plan_for_an_untrained_mass(
    plan_folder, tmp_path, capsys
):
    plan, _ = plan_folder
    other = relabelled_plan(plan, tmp_path / "plan-0.25kg", 0.25)
    out = tmp_path / "evaluation"
    argv = ["evaluate", "--plan", str(plan), "--compare-plan", str(other), "--sweep-masses", "0",
            "--perturbed-runs", "0",
            "--policy-noise", "0.01", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert "COP RMSE to the 0.25 kg plan" in capsys.readouterr().out
    versus = json.loads((out / "evaluation.json").read_text())["policy_vs_plan"]
    assert set(versus) == {"mass_kg", "plan_stable", "cop_rmse_policy", "cop_rmse_open_loop",
                           "history_blend"}  # fmt: skip
    assert versus["mass_kg"] == 0.25 and versus["plan_stable"] is True
    assert all(math.isfinite(versus[k]) and versus[k] >= 0 for k in
               ("cop_rmse_policy", "cop_rmse_open_loop"))  # fmt: skip
    assert versus["history_blend"] is None  # one training mass: no line to place them on


@pytest.mark.slow
def test_evaluate_sweeps_the_heavier_plan_open_loop(plan_folder, tmp_path, capsys):
    """Known answer: the "heavier" plan is the same plan relabelled, so its open-loop sweep
    lifts exactly where the nominal plan's does."""
    plan, _ = plan_folder
    other = relabelled_plan(plan, tmp_path / "plan-0.25kg", 0.25)
    out = tmp_path / "evaluation"
    argv = ["evaluate", "--plan", str(plan), "--plan", str(other), "--sweep-masses", "0,0.25",
            "--perturbed-runs", "0",
            "--policy-noise", "0.01", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    result = json.loads((out / "evaluation.json").read_text())
    heavier, open_loop = result["open_loop_heavier"], result["open_loop"]
    assert heavier["plan_mass_kg"] == 0.25 and open_loop["plan_mass_kg"] == 0.0
    assert heavier["stable"] == open_loop["stable"] and len(heavier["stable"]) == 2
    assert heavier["max_stable_mass_kg"] == open_loop["max_stable_mass_kg"]
    assert heavier["mean_abs_cop"] == pytest.approx(open_loop["mean_abs_cop"], abs=1e-12)
    assert f"the 0.25 kg plan up to {heavier['max_stable_mass_kg']} kg" in capsys.readouterr().out


@pytest.mark.slow
def test_evaluate_with_the_load_input_replays_a_plan_given_at_two_loads(plan_folder, tmp_path,
                                                                        capsys):  # fmt: skip
    """Known answer: with the state (cop, load, phase) and the same plan as the 0 and the 0.5 kg
    history, the policy's action at any load and phase is that plan's, so closed loop it does
    what the plan does open loop."""
    plan, steps = plan_folder
    other = relabelled_plan(plan, tmp_path / "plan-0.5kg", 0.5)
    out = tmp_path / "evaluation"
    argv = ["evaluate", "--plan", str(plan), "--plan", str(other), "--sweep-masses", "0,0.25",
            "--perturbed-runs", "0",
            "--policy-inputs", "cop+load+phase", "--policy-noise", "0.001",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    result = json.loads((out / "evaluation.json").read_text())
    policy, open_loop = result["policy"], result["open_loop"]
    assert policy["inputs"] == "cop+load+phase"
    assert policy["prior_mean"] == "zero"  # 'select' leaves out the posture mean: no posture
    assert policy["history_separation"] == pytest.approx(0.0, abs=1e-12)  # the same postures
    assert policy["stable"] == open_loop["stable"]
    assert policy["mean_abs_cop"] == pytest.approx(open_loop["mean_abs_cop"], abs=0.02)
    check_holdout(result["holdout_mse"], 2 * steps)
    assert result["holdout_mse"]["gp"] < 1e-3  # one action per (load, phase): an exact fit
    capsys.readouterr()
    argv[-1] = str(tmp_path / "again")
    assert main([*argv, "--policy-mean", "posture"]) != 0
    assert "'posture' reads the state's latent posture" in capsys.readouterr().err


@pytest.mark.slow
def test_policy_vs_plan_of_the_nominal_plan_at_its_own_mass_is_zero_for_the_open_loop(plan_folder):
    """Known answer: the simulator is deterministic, so the open-loop plan re-run at the mass
    it was planned for repeats its executed COP trace exactly; the blends place the plan and
    the open loop on the lighter history (0)."""
    from npimitate.experiment import (
        fit_policies,
        load_teacher,
        policy_controller,
        policy_vs_plan,
    )
    from npimitate.experiment.plan_records import load_histories
    from npimitate.io.plan_io import read_plan
    from npimitate.io.provenance import plan_origin

    plan, steps = plan_folder
    origin = plan_origin(plan)  # the teacher the plan was made with
    teacher = load_teacher(origin.demo, seed=origin.seed, **origin.retargeting_options)
    histories = load_histories([plan], phase=True)
    gp, _, _ = fit_policies(histories, noise=0.01, key=jax.random.PRNGKey(0))
    controller = policy_controller(teacher.latent, gp, histories, histories[0].actions)
    states = read_plan(plan)["history_states"].values
    shifted = states + np.eye(states.shape[1])[0]  # a heavier "history" one unit along z1
    record, runs = policy_vs_plan(
        teacher.latent,
        controller,
        histories[0].actions,
        0.0,
        states,
        (states, shifted),
        heavier_actions=histories[0].actions,  # the same plan again, as the "heavier" one
    )
    assert record["mass_kg"] == 0.0
    assert record["cop_rmse_open_loop"] == pytest.approx(0.0, abs=1e-9)
    assert record["cop_rmse_open_loop_heavier"] == pytest.approx(0.0, abs=1e-9)
    assert record["history_blend"]["open_loop_heavier"] == pytest.approx(0.0, abs=1e-6)
    assert math.isfinite(record["cop_rmse_policy"]) and record["cop_rmse_policy"] >= 0
    assert record["history_blend"]["plan"] == pytest.approx(0.0, abs=1e-12)
    assert record["history_blend"]["open_loop"] == pytest.approx(0.0, abs=1e-6)
    assert runs.open_loop.cop.shape == runs.policy.cop.shape == (1, steps)
    np.testing.assert_array_equal(runs.open_loop_heavier.cop, runs.open_loop.cop)
    assert runs.policy_actions.shape[1] == histories[0].actions.shape[1]
    with pytest.raises(ValueError, match="plan_states"):
        policy_vs_plan(teacher.latent, controller, histories[0].actions, 0.0, states[:, :2])
