from __future__ import annotations

import json

import numpy as np
import pytest

from npimitate.cli import main
from npimitate.experiment.sweeps import max_stable_mass, stable_range
from npimitate.sim.robot import RIGID


def test_max_stable_mass_is_contiguous_from_the_lightest():
    masses = [0.0, 0.1, 0.2, 0.3, 0.4]
    assert max_stable_mass(masses, [True, True, False, True, True]) == 0.1
    assert max_stable_mass(masses, [False, True, True, True, True]) is None
    assert max_stable_mass(masses[::-1], [True, True, False, True, True][::-1]) == 0.1


@pytest.mark.parametrize(
    ("stable", "expected"),
    [
        ([True] * 6, [0.0, 1.0]),
        # two runs holding one trained mass each: the lighter run is reported
        ([True, True, False, True, True, True], [0.0, 0.2]),
        ([False, True, True, True, True, True], [0.2, 1.0]),
        ([False] * 6, None),
    ],
)
def test_stable_range_holds_the_trained_masses(stable, expected):
    masses = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    assert stable_range(masses, stable, trained_on_kg=[0.0, 1.0]) == expected


def test_stable_range_prefers_the_run_holding_both_trained_masses():
    masses = [0.0, 0.5, 1.0, 1.5]
    assert stable_range(masses, [True, True, True, False], [0.0, 1.0]) == [0.0, 1.0]
    assert stable_range(masses, [True, False, True, True], [0.0, 1.0]) == [0.0, 0.0]


def test_fallback_share_counts_the_executed_steps_only():
    import numpy as np

    from npimitate.experiment import fallback_share

    gated = np.array([True, False, True, False, False, False])
    assert fallback_share(gated, -1) == pytest.approx(2 / 6)  # no fall: all six steps
    assert fallback_share(gated, 2) == pytest.approx(2 / 3)  # fell at step 2: steps 0-2
    assert fallback_share(gated, 0) == 1.0


def test_report_md_says_how_the_policy_noise_was_set():
    from npimitate.report.markdown import render_markdown

    report = {
        "seed": 0, "seconds_total": 1.0,
        "demo": {"source": "synthetic", "frames": 3, "synthetic": True},
        "latent": {"dim": 2, "explained_variance": 0.9}, "plans": [],
        "open_loop": {"masses_kg": [0.0], "stable": [True], "max_stable_mass_kg": 0.0},
        "policy": {"trained_on_kg": [0.0], "kernel": "se", "inputs": "posture+cop+phase",
                   "masses_kg": [0.0], "stable": [True], "stable_range_kg": [0.0, 0.0],
                   "fallback_share": [0.0],
                   "noise": 0.01, "noise_variance": [0.01, 0.01]},
        "holdout_mse": {"gp": 1e-4, "linear": 1e-3},
        "policy_vs_plan": {"mass_kg": 0.25, "cop_rmse_policy": 0.1, "cop_rmse_open_loop": 0.1},
    }  # fmt: skip
    held = render_markdown(report, {}, "npimitate lift", "today")
    assert "noise variance 0.01, 0.01 (standardised actions, held fixed)" in held
    report["policy"].update(noise="map", noise_variance=[2e-9, 3e-9])
    fitted = render_markdown(report, {}, "npimitate lift", "today")
    assert "noise variance 2e-09, 3e-09 (standardised actions, fitted by type-II MAP)" in fitted
    assert "prior mean the paper's constant" in fitted  # a report from before the choice
    report["policy"]["prior_mean"] = "posture"
    assert "prior mean `posture`" in render_markdown(report, {}, "npimitate lift", "today")
    assert "heavier history" not in fitted  # a report from before the heavier plan's sweep
    figures = {"Fig. 2: latent posture space": "figures/fig2_latent_path.png"}
    assert "Fig. 4 (the policy field" not in render_markdown(report, figures, "lift", "today")
    report["policy"]["inputs"] = "cop+load+phase"
    drawn = render_markdown(report, figures, "lift", "today")
    assert "Fig. 4 (the policy field over latent postures) is not drawn" in drawn
    figures["Fig. 4: policy over phase and load, with entropy gate"] = "figures/fig4.png"
    over_load = render_markdown(report, figures, "lift", "today")
    assert "Fig. 4 is drawn over the motion's phase and the load at the start" in over_load
    assert "is not drawn" not in over_load
    assert "![Fig. 2: latent posture space](figures/fig2_latent_path.png)" in drawn
    report["policy"]["inputs"] = "posture+cop+phase"
    assert "| mass (kg) | open-loop 0 kg plan | GP policy |" in fitted
    report["open_loop_heavier"] = {
        "plan_mass_kg": 0.5, "masses_kg": [0.0], "stable": [False], "upright": [True],
        "max_stable_mass_kg": None,
    }  # fmt: skip
    swept = render_markdown(report, {}, "npimitate lift", "today")
    assert "| open-loop 0.5 kg plan (the heavier history): max stable mass (kg) |" in swept
    assert "| not reported | — |" in swept
    assert "| mass (kg) | open-loop 0 kg plan | open-loop 0.5 kg plan | GP policy |" in swept
    assert "| 0.00 | lift completed | upright, no lift | lift completed |" in swept
    assert "policy / open loop | policy ≈ plan (fig. 6) | 0.100 / 0.100 |" in swept
    report["policy_vs_plan"]["cop_rmse_open_loop_heavier"] = 0.05
    three = render_markdown(report, {}, "npimitate lift", "today")
    assert "policy / open loop (0 kg plan / heavier plan) | policy ≈ plan (fig. 6) | " in three
    assert "| 0.100 / 0.100 / 0.050 |" in three
    # the servo gains simulated are stated beside the command (report.json "robot")
    assert "Servos:" not in fitted  # an older report without them
    report["robot"] = RIGID.as_dict()
    stiff = render_markdown(report, {}, "npimitate lift", "today")
    assert "Servos: rigid, kp 600 N m/rad, kv 6 N m s/rad, targets interpolated" in (
        stiff.splitlines()[2]
    )
    # a demonstration balanced and paced for the robot says so on its line; one used as
    # demonstrated (the synthetic lift) says nothing of either
    report["demo"].update(
        balance={"limit": None, "frames": 0, "max_lean_rad": 0.0},
        pace={"speed_limit_rad_s": 2.5, "time_scale": 1.0},
    )
    plain = render_markdown(report, {}, "npimitate lift", "today")
    assert "Balanced" not in plain and "slower" not in plain
    report["demo"].update(
        source="clip.bvh", synthetic=False,
        balance={"limit": 0.0, "frames": 306, "max_lean_rad": 0.242},
        pace={"speed_limit_rad_s": 2.5, "time_scale": 2.52},
    )  # fmt: skip
    (line,) = [x for x in render_markdown(report, {}, "c", "d").splitlines() if "clip.bvh" in x]
    assert "306 frames' legs turned back (at most 0.242 rad)" in line
    assert "at most at 0 on the feet (-1 heel pads, 0 mid-foot, +1 toe pads)" in line
    assert "Played 2.52 times slower than demonstrated" in line and "2.5 rad/s" in line


def test_report_md_marks_a_posterior_that_fails_its_checks():
    from types import SimpleNamespace

    from npimitate.report.posteriors import plan_posterior_checks, posterior_lines

    assert posterior_lines({}) == []  # a report from before the checks
    unchecked = SimpleNamespace(diagnostics={"elbo_level": True, "converged": None})
    wide = SimpleNamespace(
        diagnostics={"elbo_level": np.True_, "sd_ratio_between_starts": 1.6, "converged": False}
    )
    # the two starts agree, but PSIS's Pareto k says the guide is no approximation of the DBN
    heavy = SimpleNamespace(
        diagnostics={"elbo_level": True, "sd_ratio_between_starts": 1.02, "converged": True,
                     "khat": 9.4, "khat_passes": False}
    )  # fmt: skip
    plans = [plan_posterior_checks(0.0, None), plan_posterior_checks(0.5, unchecked),
             plan_posterior_checks(1.0, wide), plan_posterior_checks(1.5, heavy)]  # fmt: skip
    assert plans[0] == {"mass_kg": 0.0, "fitted": False, "passes": None}
    assert plans[2]["elbo_level"] is True and plans[2]["passes"] is False
    assert plans[3]["khat"] == 9.4 and plans[3]["passes"] is False
    json.dumps(plans)  # plain JSON values
    nuts = {"r_hat_max": 1.08, "ess_bulk_min": 35.0, "ess_tail_min": 60.0, "divergences": 2,
            "draws": 400, "loo": {"a0.y": {"pareto_k_max": 0.4}, "a1.y": {"pareto_k_max": 0.9}},
            "failures": ["r-hat 1.080 > 1.01", "2 divergent transitions"], "passes": False}
    lines = posterior_lines({"posterior_checks": {"policy_nuts": nuts, "plans": plans}})
    assert "| policy hyperparameters, NUTS (400 draws) | 1.080 | 35 | 60 | 2 | 0.90 | " \
           "**fails**: r-hat 1.080 > 1.01; 2 divergent transitions |" in lines
    assert "| 0.00 kg | — | — | — | no posterior (no stable plan) |" in lines
    assert "| 0.50 kg | True | — | — | not checked |" in lines
    assert "| 1.00 kg | True | 1.60 | — | **fails** |" in lines
    assert "| 1.50 kg | True | 1.02 | 9.40 | **fails** |" in lines
    off = posterior_lines({"posterior_checks": {"policy_nuts": None, "plans": []}})
    assert "NUTS over the policy's hyperparameters was not run." in off


def test_report_md_says_where_the_policy_stops_and_what_the_robot_can_hold():
    from npimitate.report.markdown import comparison_rows, limit_lines

    report = {
        "limit_probe": {"mass_kg": 0.55, "stable_plan_exists": True, "plan_completes_lift": True,
                        "verdict": "policy's limit"},
        "robot_limit": {
            "max_held_kg": 0.5, "hold_s": 3.0, "masses_kg": [0.0, 0.5, 1.0],
            "poses": {
                "deepest": {"postures": 29, "share_held": [1.0, 1.0, 0.5], "max_held_kg": 1.0},
                "offering": {"postures": 29, "share_held": [1.0, 0.25, 0.0], "max_held_kg": 0.5},
            },
        },
    }  # fmt: skip
    text = "\n".join(limit_lines(report))
    assert "Planned at 0.55 kg" in text and "policy's limit" in text
    assert "| deepest | 29 | 100 % | 100 % | 50 % | 1 kg |" in text
    assert "| offering | 29 | 100 % | 25 % | 0 % | 0.5 kg |" in text
    assert "No lift can end holding more than 0.5 kg" in text
    report["robot_limit"]["max_held_kg"] = None
    assert "No posture near the offering pose holds any swept mass" in "\n".join(
        limit_lines(report)
    )
    assert limit_lines({"limit_probe": None, "robot_limit": None}) == []
    base = {
        "latent": {"explained_variance": [0.9]},
        "open_loop": {"max_stable_mass_kg": 0.4},
        "policy": {"trained_on_kg": [0.0, 0.5], "stable_range_kg": [0.0, 0.5]},
        "holdout_mse": {"gp": 1e-4, "linear": 1e-3},
        "policy_vs_plan": {"mass_kg": 0.25, "cop_rmse_policy": 0.1, "cop_rmse_open_loop": 0.1},
    }
    assert len(comparison_rows({**base, "robot_limit": None})) + 1 == len(
        comparison_rows({**base, "robot_limit": {"max_held_kg": 0.5}})
    )
    masses = {
        **base,
        "open_loop": {"max_stable_mass_kg": 0.375},
        "robot_limit": {"max_held_kg": 1.0},
    }
    measured = {quantity: value for quantity, _, value in comparison_rows(masses)}
    assert measured["open-loop 0 kg plan: max stable mass (kg)"] == "0.375"
    assert measured["heaviest mass a posture near the offering pose holds still (kg)"] == "1.0"


@pytest.mark.parametrize(
    "settings",
    [{}, {"seed": 2, "train_masses_kg": (0.0, 0.5), "compare_mass_kg": 0.25},
     {"sweep_masses_kg": (0.0, 0.5, 1.5), "filmstrip": False},
     {"servo": RIGID, "demo": "synthetic"}],
)  # fmt: skip
@pytest.mark.parametrize("quick", [False, True])
def test_report_md_command_makes_the_configuration_again(settings, quick, capsys):
    from npimitate.experiment import LiftExperimentConfig
    from npimitate.io.config_file import config_to_toml

    config = (LiftExperimentConfig.quick if quick else LiftExperimentConfig)(**settings)
    command = config.command_line()
    assert command.startswith("npimitate lift") and "--config" not in command
    assert main([*command.split()[1:], "--print-config"]) == 0
    assert capsys.readouterr().out == config_to_toml(config)


def test_report_md_command_points_to_the_configuration_for_other_settings():
    from npimitate.experiment import LiftExperimentConfig

    for settings in ({"kernel": "matern52"}, {"policy_noise": 0.01}, {"plan_attempts": 1},
                     {"policy_inputs": "posture+cop"}):  # fmt: skip
        assert LiftExperimentConfig(**settings).command_line() == "npimitate lift --config FILE"


@pytest.mark.parametrize(
    ("retargeting", "words"),
    [({"balance_limit": 1.0}, ["balance_limit", "-1", "1"]),
     ({"speed_limit": 0.0}, ["speed_limit", "> 0"]),
     ({"lean_axis": 1}, ["lean_axis", "true or false"]),
     ({"lean": 0.1}, ["retargeting", "lean"])],
)  # fmt: skip
def test_bad_retargeting_in_the_config_names_it(retargeting, words):
    from npimitate.experiment import LiftExperimentConfig

    with pytest.raises(ValueError) as err:
        LiftExperimentConfig(retargeting=retargeting)
    for word in words:
        assert word in str(err.value), (word, str(err.value))


@pytest.mark.parametrize("heavier", [True, False])
def test_evaluation_nc_holds_the_heavier_plan_only_where_there_is_one(heavier):
    from npimitate.experiment.sweeps import MassSweeps
    from npimitate.io.datasets import evaluation_dataset
    from npimitate.sim.rollout import RolloutResult

    masses, steps = [0.0, 0.5], 4

    def result(fail_step):  # a two-mass sweep, the second run falling at ``fail_step``
        return RolloutResult(
            joint_angles=np.zeros((2, steps, 25)), gyro=np.zeros((2, steps, 3)),
            pitch_rate=np.zeros((2, steps)), pressures=np.zeros((2, steps, 8)),
            cop=np.full((2, steps), 0.1), failed=np.array([False, True]),
            fail_step=np.array([-1, fail_step]), reached_final_pose=np.array([True, False]),
            states=None,
        )  # fmt: skip

    sweeps = MassSweeps(
        masses_kg=masses, trained_on_kg=[0.0, 0.5], nominal_mass_kg=0.0,
        open_loop=result(2), open_loop_lifted=[True, False],
        heavier_mass_kg=0.5 if heavier else None, heavier=result(1) if heavier else None,
        heavier_lifted=[True, False] if heavier else None,
        policy=result(3), policy_lifted=[True, False], gated=np.zeros((2, steps), bool),
        history_blend=[0.0, 1.0], history_separation=0.5,
    )  # fmt: skip
    record = sweeps.heavier_record()
    if heavier:
        assert record == {"plan_mass_kg": 0.5, "masses_kg": masses, "stable": [True, False],
                          "upright": [True, False], "max_stable_mass_kg": 0.0,
                          "mean_abs_cop": [0.1, 0.1]}  # fmt: skip
    else:
        assert record is None
    assert sweeps.policy_record()["stable_range_kg"] == [0.0, 0.0]
    assert sweeps.policy_record()["fallback_share"] == [0.0, 0.0]
    ds = evaluation_dataset(sweeps)
    assert list(ds["open_loop_fail_step"].values) == [-1, 2]
    assert list(ds["policy_fail_step"].values) == [-1, 3]
    assert list(ds["policy_completed_lift"].values) == [True, False]
    if heavier:
        assert list(ds["heavier_plan_fail_step"].values) == [-1, 1]
        assert list(ds["heavier_plan_completed_lift"].values) == [True, False]
    else:
        assert not [name for name in ds.data_vars if name.startswith("heavier_plan")]
