"""``npimitate evaluate``: mass sweeps of the open-loop plan and of the closed-loop GP policy."""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.fit_policy import (
    POLICY_FIELDS,
    plans_teacher,
    policy_options,
    read_plans,
)
from npimitate.commands.options import mass_list

# option -> the LiftExperimentConfig field it sets (lift's names)
OPTION_FIELDS = {
    **POLICY_FIELDS,
    "--sweep-masses": "sweep_masses_kg",
    "--perturbed-runs": "perturbed_runs",
}


@click.command("evaluate")
@click.option("--sweep-masses", "sweep_masses", default=None, callback=mass_list,
              help="Comma-separated masses (kg) of the open-loop and closed-loop sweeps, as "
              "lift's (default: the configuration's).")  # fmt: skip
@click.option("--perturbed-runs", type=int, default=None,
              help="Runs (0-1000) of the heaviest plan's mass under small action perturbations, "
              "by the policy closed loop and by that plan open loop (lift's robustness, the same "
              "perturbations for the seed; default: the configuration's).")  # fmt: skip
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for evaluation.json and evaluation.nc.")  # fmt: skip
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out folder.")
@click.option("--compare-plan", type=click.Path(exists=True, file_okay=False, path_type=Path),
              default=None,
              help="A plan folder for an untrained mass: the policy and the first --plan, open "
              "loop, run at its mass and their COP traces are measured against its own "
              "(evaluation.json policy_vs_plan, as lift's report.json).")  # fmt: skip
@policy_options
@click.pass_context
def evaluate(ctx: click.Context, sweep_masses, perturbed_runs, out, force, compare_plan, plans,
             demo, seed, kernel, policy_inputs, policy_noise, policy_mean, quick, config_file,
             print_config) -> None:  # fmt: skip
    """Execute the first --plan open loop and the GP policy closed loop at each mass.

    The policy is fitted on every --plan's history as lift's policy stage fits it; the first plan
    is also the nominal plan the policy falls back to where its entropy gate says it is unsure.
    The teacher and the robot are rebuilt as the plans were made (their plan.json:
    demonstration, seed, retargeting rules, servo gains), and plans made differently are
    refused. Writes evaluation.json and evaluation.nc (every sweep's traces, as lift's).
    """
    from npimitate.errors import checking_input

    every = plans if compare_plan is None else (*plans, compare_plan)
    read = read_plans(ctx, plans, OPTION_FIELDS, out, force, every)
    if read is None:
        return  # --print-config
    config, histories = read

    from npimitate.io.datasets import evaluation_dataset
    from npimitate.io.runfolder import atomic_path, open_run_folder, write_json

    with checking_input():
        comparison = None if compare_plan is None else comparison_of(plans, compare_plan)
        teacher = plans_teacher(config, histories)
    with open_run_folder(out, force=force) as folder:
        result, sweeps = evaluate_plans(histories, teacher, config, comparison=comparison)
        write_json(folder / "evaluation.json", result)
        with atomic_path(folder / "evaluation.nc") as tmp:
            evaluation_dataset(sweeps).to_netcdf(str(tmp), engine="h5netcdf")
        heavier, also = result.get("open_loop_heavier"), ""
        if heavier:
            also = (
                f"the {heavier['plan_mass_kg']:g} kg plan up to "
                f"{heavier['max_stable_mass_kg']} kg; "
            )
        click.echo(
            f"open loop stable up to {result['open_loop']['max_stable_mass_kg']} kg; {also}"
            f"policy stable over {result['policy']['stable_range_kg']} kg; wrote "
            f"{out / 'evaluation.json'}"
        )
        if comparison is not None:
            versus = result["policy_vs_plan"]
            click.echo(
                f"COP RMSE to the {versus['mass_kg']:g} kg plan: policy "
                f"{versus['cop_rmse_policy']:.3f}, open loop {versus['cop_rmse_open_loop']:.3f}"
            )


def comparison_of(plan_folders, compare_folder) -> dict:
    """What ``evaluate_plans(comparison=...)`` needs from the plan folders: the comparison plan's
    mass, stability and executed states, and those of the lightest and the heaviest training
    plans (none if they share one mass)."""
    from npimitate.io.provenance import read_checked_plan

    def executed(folder, option="--plan"):
        ds = read_checked_plan(folder, option)
        return (
            float(ds.attrs["mass_kg"]),
            bool(int(ds.attrs["stable"])),
            ds["history_states"].values,
        )

    mass, stable, states = executed(compare_folder, "--compare-plan")
    training = sorted((executed(f) for f in plan_folders), key=lambda item: item[0])
    if mass in {m for m, _, _ in training}:
        raise click.BadParameter(
            f"{compare_folder} is a plan for {mass:g} kg, a training mass; compare at an "
            "untrained mass",
            param_hint="--compare-plan",
        )
    lightest, heaviest = training[0], training[-1]
    return {
        "mass_kg": mass,
        "plan_stable": stable,
        "plan_states": states,
        "training_states": (() if lightest[0] == heaviest[0] else (lightest[2], heaviest[2])),
    }


def evaluate_plans(histories, teacher, config, *, comparison=None):
    """Fit the policy on ``histories`` and sweep it, the first history's plan and the heaviest
    history's (where heavier) over ``config``'s sweep as ``lift`` does: its policy, evaluation,
    robustness and comparison stages (``npimitate.experiment.stages``), on the ``teacher`` the
    plans were made from. ``comparison`` (``comparison_of``'s dict) adds ``policy_vs_plan``;
    ``config.perturbed_runs`` adds ``robustness`` at the heaviest history's mass, with the
    perturbations ``lift`` draws for the seed. Returns ``(evaluation.json's dict,
    MassSweeps)``."""
    from npimitate.experiment.lift_result import policy_settings
    from npimitate.experiment.run_keys import RunKeys
    from npimitate.experiment.stages.comparison import comparison_stage
    from npimitate.experiment.stages.evaluation import evaluation_stage
    from npimitate.experiment.stages.policy import policy_stage
    from npimitate.experiment.stages.robustness import robustness_stage

    servo, latent, path = config.servo, teacher.latent, teacher.path
    keys = RunKeys.from_seed(config.seed)  # the keys lift draws from for this seed
    quiet = dict(log=lambda message: None)
    fit = policy_stage(histories, latent, path, keys.policy, policy_settings(config),
                       servo=servo, **quiet)  # fmt: skip
    nominal, heaviest = histories[0], max(histories, key=lambda h: h.mass_kg)
    masses = sorted({*config.sweep_masses_kg, *(h.mass_kg for h in histories)})
    evaluation = evaluation_stage(
        latent, path, nominal.actions, fit, histories, masses_kg=masses,
        entropy_margin=config.entropy_margin, entropy_threshold=config.entropy_threshold,
        servo=servo, **quiet,
    )  # fmt: skip
    sweeps = evaluation.sweeps
    result = {
        "masses_kg": sweeps.masses_kg,
        "open_loop": sweeps.open_loop_record(),
        "policy": {
            **evaluation.policy,
            "evidence": {k: v.tolist() for k, v in fit.policy.evidence().items()},
        },
        "holdout_mse": fit.holdout_mse,
        "teacher": {
            "demo": str(config.demo),
            "seed": int(config.seed),
            "balance": teacher.balance_record(),
            "pace": teacher.demo.pace_record(),
        },
        "robot": servo.as_dict(),
    }
    if sweeps.heavier is not None:  # the baseline that senses nothing
        result["open_loop_heavier"] = sweeps.heavier_record()
    robustness = robustness_stage(
        latent, path, heaviest.actions, heaviest.mass_kg, evaluation.controller,
        keys.perturbations, runs=config.perturbed_runs, scale=config.perturbation_scale,
        servo=servo, **quiet,
    )  # fmt: skip
    if robustness is not None:
        result["robustness"] = robustness.record()
    if comparison is not None:
        result["policy_vs_plan"] = comparison_stage(
            latent, evaluation.controller, nominal.actions, mass_kg=comparison["mass_kg"],
            plan_states=comparison["plan_states"], plan_stable=comparison["plan_stable"],
            training_states=comparison["training_states"],
            heavier_plan=heaviest.actions if sweeps.heavier is not None else None, servo=servo,
        ).record  # fmt: skip
    return result, sweeps
