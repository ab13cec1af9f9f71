"""``npimitate evaluate``: mass sweeps of the open-loop plan and of the closed-loop GP policy."""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.choices import (
    DEFAULT_DEMO,
    DEFAULT_POLICY_MEAN,
    DEFAULT_POLICY_NOISE,
    FULL_SWEEP_KG,
    KERNELS,
)
from npimitate.commands.fit_policy import (
    inputs_option,
    load_histories,
    origin_of_plans,
    plan_option,
)
from npimitate.commands.options import SEED, mass_list, mean_option, noise_option


@click.command("evaluate")
@plan_option
@click.option("--demo", default=None,
              help="The demonstration of the plans (rebuilds the latent space); default: the one "
              "their plan.json records.")  # fmt: skip
@click.option("--sweep-masses", "sweep", default=",".join(f"{m:g}" for m in FULL_SWEEP_KG),
              show_default=True, callback=mass_list,
              help="Comma-separated masses (kg) of the open-loop and closed-loop sweeps, as "
              "lift's --sweep-masses.")  # fmt: skip
@click.option("--perturbed-runs", type=click.IntRange(0, 1000), default=20, show_default=True,
              help="Runs of the heaviest plan's mass under small action perturbations, by the "
              "policy closed loop and by that plan open loop (lift's robustness; the same "
              "perturbations as lift's for the seed).")  # fmt: skip
@click.option("--kernel", type=click.Choice(KERNELS), default="se", show_default=True)
@click.option("--seed", type=SEED, default=None,
              help="The seed of the plans' latent space, which also seeds the fit; default: the "
              "one their plan.json records, else 0.")  # fmt: skip
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for evaluation.json and evaluation.nc.")  # fmt: skip
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out folder.")
@click.option("--compare-plan", type=click.Path(exists=True, file_okay=False, path_type=Path),
              default=None,
              help="A plan folder for an untrained mass: the policy and the first --plan, open "
              "loop, run at its mass and their COP traces are measured against its own "
              "(evaluation.json policy_vs_plan, as lift's report.json).")  # fmt: skip
@inputs_option
@noise_option(DEFAULT_POLICY_NOISE)
@mean_option()
def evaluate(plans, demo, sweep, perturbed_runs, kernel, seed, out, force, compare_plan, inputs,
             policy_noise, policy_mean) -> None:  # fmt: skip
    """Execute the first --plan open loop and the GP policy closed loop at each mass.

    The policy is fitted on every --plan's history; the first plan is also the nominal plan the
    policy falls back to where its entropy gate says it is unsure. The teacher and the robot are
    rebuilt as the plans were made (their plan.json: demonstration, seed, retargeting rules,
    servo gains), and plans made differently are refused. Writes evaluation.json and
    evaluation.nc (every sweep's traces, as lift's).
    """
    from npimitate.errors import checking_input
    from npimitate.experiment.demonstration import require_demo_source
    from npimitate.io.datasets import evaluation_dataset
    from npimitate.io.runfolder import atomic_path, open_run_folder, write_json

    sweep = list(sweep)
    with checking_input():
        histories = load_histories(plans, inputs=inputs)
        origin = origin_of_plans(plans if compare_plan is None else (*plans, compare_plan))
        comparison = None if compare_plan is None else comparison_of(plans, compare_plan)
        demo = recorded_or_given("--demo", demo, origin.demo, DEFAULT_DEMO)
        seed = recorded_or_given("--seed", seed, origin.seed, 0)
        require_demo_source(demo)
    with open_run_folder(out, force=force) as folder:
        result, sweeps = evaluate_plans(
            histories, demo, sweep, kernel, seed, inputs, policy_noise,
            retargeting=origin.retargeting_options, comparison=comparison,
            policy_mean=policy_mean, servo=origin.servo or compliant(),
            perturbed_runs=perturbed_runs,
        )  # fmt: skip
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


def recorded_or_given(option: str, given, recorded, default):
    """The value of ``option``: as given, else as the plans recorded it, else ``default``; a
    given value the plans contradict is refused (it would rebuild another teacher)."""
    from npimitate.io.provenance import same_demo

    if given is None:
        return default if recorded is None else recorded
    same = same_demo(str(given), str(recorded)) if option == "--demo" else given == recorded
    if recorded is not None and not same:
        raise click.BadParameter(
            f"the plans were made with {option} {recorded} (their plan.json), not {given}; "
            "leave the option out to use theirs",
            param_hint=option,
        )
    return given


def evaluate_plans(histories, demo, sweep, kernel, seed, inputs, policy_noise, *,
                   retargeting=None, comparison=None, policy_mean=DEFAULT_POLICY_MEAN,
                   servo=None, perturbed_runs: int = 0):  # fmt: skip
    """Fit the policy on ``histories`` and sweep it, the first history's plan and the heaviest
    history's (where heavier) over ``sweep`` (kg) as ``lift`` does
    (``npimitate.experiment.sweeps``), with the teacher ``load_teacher(demo, seed=seed,
    **retargeting)`` on the robot with the ``servo`` profile (default ``COMPLIANT``).
    ``comparison`` (``comparison_of``'s dict) adds ``policy_vs_plan``
    (``npimitate.experiment.evaluation.policy_vs_plan``); ``policy_noise`` and ``policy_mean``
    choose the policy as ``lift`` does (``fit_policy_as_configured``); ``perturbed_runs`` adds
    ``robustness`` at the heaviest history's mass, with the perturbations ``lift`` draws for
    ``seed`` (``npimitate.experiment.perturbation``). Returns ``(evaluation.json's dict,
    MassSweeps)``."""
    from npimitate.experiment.evaluation import policy_vs_plan
    from npimitate.experiment.lift_config import LiftExperimentConfig
    from npimitate.experiment.policy_choice import (
        fit_policy_as_configured,
        policy_controller,
        policy_description,
    )
    from npimitate.experiment.run_keys import RunKeys
    from npimitate.experiment.sweeps import run_sweeps
    from npimitate.experiment.teacher import load_teacher

    servo = servo or compliant()
    teacher = load_teacher(demo, seed=seed, **(retargeting or {}))
    keys = RunKeys.from_seed(seed)  # the keys lift draws from for this seed
    (gp, _, holdout), selection = fit_policy_as_configured(
        teacher.latent, teacher.path, histories, noise=policy_noise, policy_mean=policy_mean,
        kernel=kernel, key=keys.policy, servo=servo,
    )  # fmt: skip
    nominal = histories[0].actions
    controller = policy_controller(teacher.latent, gp, histories, nominal, servo=servo)
    sweeps = run_sweeps(teacher.latent, teacher.path, controller, histories, sweep, servo=servo)
    result = {
        "masses_kg": sweeps.masses_kg,
        "open_loop": sweeps.open_loop_record(),
        "policy": {
            **policy_description(
                gp, trained_on_kg=sweeps.trained_on_kg, kernel=kernel, inputs=inputs,
                mean=policy_mean, noise=policy_noise, noise_selection=selection,
            ),
            "evidence": {k: v.tolist() for k, v in gp.evidence().items()},
            "entropy_threshold_nats": float(controller.entropy_threshold),
            **sweeps.policy_record(),
        },  # fmt: skip
        "holdout_mse": holdout,
        "teacher": {
            "demo": str(demo),
            "seed": int(seed),
            "balance": teacher.balance_record(),
            "pace": teacher.demo.pace_record(),
        },
        "robot": servo.as_dict(),
    }
    if sweeps.heavier is not None:  # the baseline that senses nothing
        result["open_loop_heavier"] = sweeps.heavier_record()
    heaviest = max(histories, key=lambda h: h.mass_kg)
    if perturbed_runs:
        from npimitate.experiment.perturbation import perturbed_lifts

        result["robustness"] = perturbed_lifts(
            teacher.latent, teacher.path, controller, heaviest.actions, heaviest.mass_kg,
            runs=perturbed_runs, scale=LiftExperimentConfig.perturbation_scale,
            key=keys.perturbations, servo=servo,
        ).record()  # fmt: skip
    if comparison is not None:
        heavier = heaviest.actions if sweeps.heavier is not None else None
        record, _ = policy_vs_plan(
            teacher.latent, controller, nominal, comparison["mass_kg"],
            comparison["plan_states"], comparison["training_states"], heavier_actions=heavier,
            servo=servo,
        )  # fmt: skip
        result["policy_vs_plan"] = {
            "mass_kg": record["mass_kg"], "plan_stable": comparison["plan_stable"], **record
        }  # fmt: skip
    return result, sweeps


def compliant():
    """``npimitate.sim.robot.COMPLIANT``, imported when a command runs (not for ``--help``)."""
    from npimitate.sim.robot import COMPLIANT

    return COMPLIANT
