"""``npimitate evaluate``: mass sweeps of the open-loop plan and of the closed-loop GP policy."""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.fit_policy import (
    inputs_option,
    load_histories,
    origin_of_plans,
    plan_option,
)
from npimitate.commands.options import SEED, mass_list, mean_option, noise_option
from npimitate.demonstration import DEFAULT_DEMO
from npimitate.lift_config import FULL_SWEEP_KG
from npimitate.models.kernels import KERNELS
from npimitate.policy_choice import DEFAULT_POLICY_MEAN, DEFAULT_POLICY_NOISE


@click.command("evaluate")
@plan_option
@click.option("--demo", default=None,
              help="The demonstration of the plans (rebuilds the latent space); default: the one "
              "their plan.json records.")  # fmt: skip
@click.option("--masses", "sweep", default=",".join(f"{m:g}" for m in FULL_SWEEP_KG),
              show_default=True, callback=mass_list,
              help="Comma-separated masses (kg) to sweep.")  # fmt: skip
@click.option("--perturbed-runs", type=click.IntRange(0, 1000), default=20, show_default=True,
              help="Runs of the heaviest plan's mass under small action perturbations, by the "
              "policy closed loop and by that plan open loop (lift's robustness; the same "
              "perturbations as lift's for the seed).")  # fmt: skip
@click.option("--kernel", type=click.Choice(KERNELS), default="se", show_default=True)
@click.option("--seed", type=SEED, default=None,
              help="The seed of the plans' latent space, which also seeds the fit; default: the "
              "one their plan.json records, else 0.")  # fmt: skip
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for evaluation.json.")  # fmt: skip
@click.option("--force", is_flag=True, help="Write into an existing non-empty --out folder.")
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
    servo gains), and plans made differently are refused. Writes evaluation.json.
    """
    from npimitate.demonstration import require_demo_source
    from npimitate.runfolder import open_run_folder, write_json
    from npimitate.sim.robot import COMPLIANT

    sweep = list(sweep)
    histories = load_histories(plans, latent_dim=2, inputs=inputs)
    origin = origin_of_plans(plans if compare_plan is None else (*plans, compare_plan))
    comparison = None if compare_plan is None else comparison_of(plans, compare_plan)
    demo = recorded_or_given("--demo", demo, origin.demo, DEFAULT_DEMO)
    seed = recorded_or_given("--seed", seed, origin.seed, 0)
    require_demo_source(demo)
    with open_run_folder(out, force=force) as folder:
        result = evaluate_plans(
            histories, demo, sweep, kernel, seed, inputs, policy_noise,
            retargeting=origin.retargeting_options, comparison=comparison,
            policy_mean=policy_mean, servo=origin.servo or COMPLIANT,
            perturbed_runs=perturbed_runs,
        )  # fmt: skip
        write_json(folder / "evaluation.json", result)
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
    from npimitate.plan_io import read_plan

    def executed(folder):
        ds = read_plan(folder)
        return (
            float(ds.attrs["mass_kg"]),
            bool(int(ds.attrs["stable"])),
            ds["history_states"].values,
        )

    mass, stable, states = executed(compare_folder)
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
    from npimitate.provenance import same_demo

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
                   servo=None, perturbed_runs: int = 0) -> dict:  # fmt: skip
    """Fit the policy on ``histories`` and sweep it and the first history's plan over ``sweep``
    (kg), with the teacher ``load_teacher(demo, seed=seed, **retargeting)`` on the robot with the
    ``servo`` profile (default ``COMPLIANT``). ``comparison`` (``comparison_of``'s
    dict) adds ``policy_vs_plan`` (``npimitate.evaluation.policy_vs_plan``), and a history heavier
    than the first adds ``open_loop_heavier``, the heaviest one's plan swept open loop (as in
    ``lift``'s report.json: the baseline that senses nothing); ``policy_noise`` and
    ``policy_mean`` choose the policy as ``lift`` does (``fit_policy_as_configured``);
    ``perturbed_runs`` adds ``robustness`` at the heaviest history's mass, with the perturbations
    ``lift`` draws for ``seed`` (``npimitate.perturbation``). Returns ``evaluation.json``'s
    dict."""
    import numpy as np

    from npimitate.evaluation import (
        fallback_share,
        history_separation,
        open_loop_sweep,
        policy_sweep,
        policy_vs_plan,
    )
    from npimitate.lift_config import LiftExperimentConfig
    from npimitate.lift_criterion import completed_lifts
    from npimitate.policy_choice import (
        fit_policy_as_configured,
        noise_variances,
        policy_controller,
    )
    from npimitate.report import max_stable_mass, stable_range
    from npimitate.sim.robot import COMPLIANT
    from npimitate.teacher import load_teacher

    servo = servo or COMPLIANT
    teacher = load_teacher(demo, seed=seed, **(retargeting or {}))
    (gp, _, holdout), selection = fit_policy_as_configured(
        teacher.latent, teacher.path, histories, noise=policy_noise, policy_mean=policy_mean,
        kernel=kernel, seed=seed, servo=servo,
    )  # fmt: skip
    nominal = histories[0].actions
    open_loop = open_loop_sweep(teacher.latent, nominal, sweep, servo=servo)
    controller = policy_controller(teacher.latent, gp, histories, nominal)
    closed, _, _, gated = policy_sweep(controller, sweep, len(nominal), servo=servo)
    trained = [h.mass_kg for h in histories]
    ol_ok = completed_lifts(open_loop, teacher.latent, teacher.path)
    cl_ok = completed_lifts(closed, teacher.latent, teacher.path)
    result = {
        "masses_kg": sweep,
        "open_loop": {
            "plan_mass_kg": histories[0].mass_kg,
            "stable": ol_ok,
            "max_stable_mass_kg": max_stable_mass(sweep, ol_ok),
            "mean_abs_cop": [float(np.mean(np.abs(c))) for c in open_loop.cop],
        },
        "policy": {
            "trained_on_kg": trained,
            "kernel": kernel,
            "inputs": inputs,
            "mean": policy_mean,
            "prior_mean": gp.prior_mean,
            "noise": policy_noise,
            "noise_variance": noise_variances(gp),
            "noise_selection": selection,
            "evidence": {k: v.tolist() for k, v in gp.evidence().items()},
            "stable": cl_ok,
            "stable_range_kg": stable_range(sweep, cl_ok, trained),
            "fallback_share": [
                fallback_share(g, f) for g, f in zip(gated, closed.fail_step, strict=True)
            ],
            "mean_abs_cop": [float(np.mean(np.abs(c))) for c in closed.cop],
            "history_separation": history_separation(histories, teacher.latent.latent_dim),
        },
        "holdout_mse": holdout,
        "teacher": {
            "demo": str(demo),
            "seed": int(seed),
            "balance": teacher.demo.balance_record(),
            "pace": teacher.demo.pace_record(),
        },
        "robot": servo.as_dict(),
    }
    heaviest = max(histories, key=lambda h: h.mass_kg)
    heavier = heaviest.actions if heaviest.mass_kg > histories[0].mass_kg else None
    if heavier is not None:  # the baseline that senses nothing
        heavy = open_loop_sweep(teacher.latent, heaviest.actions, sweep, servo=servo)
        heavy_ok = completed_lifts(heavy, teacher.latent, teacher.path)
        result["open_loop_heavier"] = {
            "plan_mass_kg": heaviest.mass_kg,
            "stable": heavy_ok,
            "max_stable_mass_kg": max_stable_mass(sweep, heavy_ok),
            "mean_abs_cop": [float(np.mean(np.abs(c))) for c in heavy.cop],
        }
    if perturbed_runs:
        from npimitate.perturbation import perturbed_lifts

        result["robustness"] = perturbed_lifts(
            teacher.latent, teacher.path, controller, heaviest.actions, heaviest.mass_kg,
            runs=perturbed_runs, scale=LiftExperimentConfig.perturbation_scale, seed=seed,
            servo=servo,
        ).record()  # fmt: skip
    if comparison is not None:
        record, _ = policy_vs_plan(
            teacher.latent, controller, nominal, comparison["mass_kg"],
            comparison["plan_states"], comparison["training_states"], heavier_actions=heavier,
            servo=servo,
        )  # fmt: skip
        result["policy_vs_plan"] = {
            "mass_kg": record["mass_kg"], "plan_stable": comparison["plan_stable"], **record
        }  # fmt: skip
    return result
