"""``npimitate plan``: plan a stable imitative action sequence for one object mass (section II-C).

Writes into ``--out``: ``plan.nc`` (plan and history H), ``trials.nc`` (every rollout),
``plan_posterior.nc`` (ArviZ InferenceData of the plan posterior, stable plans only),
``figures/planning.png`` (the paper's figure 3) and ``plan.json`` =
``{mass_kg, stable, completes_lift, trials, seconds, latent_rmse_to_teacher, mean_abs_cop,
mean_abs_gyro, ppc_coverage_90, ppc_cop_bias_sd, robot {servo_profile, ...}, ...}`` (``ppc_*``:
the share of steps whose executed COP lies in the model's 90 % band, and the mean COP residual
in band standard deviations, ``npimitate.inference.planning.predictive_bias``; ``robot``: the
servo profile simulated, ``--servo``). A mass with no stable plan ends
after the trial budget with ``stable: false``; ``completes_lift`` says whether the stable plan did
the demonstrated lift (``npimitate.experiment.lift_criterion.lift_completed``) rather than, say,
stand still. With ``--plan-attempts N`` a mass whose plan does not do the lift is planned again
from the teacher with a fresh seed, as ``lift`` does
(``npimitate.experiment.planning_runs.plan_until_lift``); the plan kept is in ``--out``, each other
planning run in ``--out/attempt-K`` (K counts from 1), and ``plan.json`` records ``attempt`` (the
one kept, from 0) and ``attempts``.
"""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.choices import DEFAULT_DEMO
from npimitate.commands.options import (
    SEED,
    retargeting_from_options,
    retargeting_options,
    servo_from_options,
    servo_options,
)


@click.command("plan")
@click.option("--mass", "mass", type=float, required=True, help="Object mass in kg (0-5).")
@click.option(
    "--demo", "demo", default=DEFAULT_DEMO, show_default=True,
    help="Demonstration: 'synthetic' (synthetic) or a BVH file.",
)  # fmt: skip
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the whole run.")
@click.option(
    "--out", "out", type=click.Path(file_okay=False, path_type=Path), default=None,
    help="Run folder (default runs/plan-<mass>kg).",
)  # fmt: skip
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out folder.")
@click.option(
    "--quick", is_flag=True,
    help="Small planner settings (PlannerConfig.quick(), with the plan posterior).",
)  # fmt: skip
@click.option("--max-trials", type=int, default=None, help="Override the trial budget.")
@click.option(
    "--plan-attempts", type=click.IntRange(1, 10), default=1, show_default=True,
    help="Planning runs: a plan that does not do the lift within the trial budget is planned "
    "again from the teacher with a fresh planning key, as lift does (its plan_attempts "
    "setting, 3 by default).",
)  # fmt: skip
@servo_options
@retargeting_options
def plan(mass: float, demo: str, seed: int, out: Path | None, force: bool, quick: bool,
         max_trials: int | None, plan_attempts: int, servo: str, balance_limit,
         max_joint_speed, lean_axis) -> None:  # fmt: skip
    """Plan a stable lift for one mass: explore, learn the sensor dynamics, infer the plan.

    Planning goes on until an executed plan stands and does the demonstrated lift (or the trial
    budget is spent); a plan that stood without lifting is kept if no later one lifts, with
    completes_lift false in plan.json.
    """
    import dataclasses

    from npimitate.errors import checking_input
    from npimitate.experiment.demonstration import require_demo_source
    from npimitate.experiment.planning_runs import plan_until_lift
    from npimitate.experiment.run_keys import RunKeys
    from npimitate.experiment.teacher import load_teacher
    from npimitate.inference.planner_config import PlannerConfig
    from npimitate.io.plan_io import trials_dataset, write_plan_folder
    from npimitate.io.provenance import plan_origin_record
    from npimitate.io.runfolder import open_run_folder
    from npimitate.progress import Progress
    from npimitate.report.figures.planning import save_planning_figure
    from npimitate.sim.robot import validate_mass

    with checking_input():
        validate_mass(mass, name="--mass")
        require_demo_source(demo)
    servo = servo_from_options(servo)
    retargeting = retargeting_from_options(balance_limit, max_joint_speed, lean_axis)
    config = PlannerConfig.quick(plan_posterior=True) if quick else PlannerConfig()
    if max_trials is not None:
        config = dataclasses.replace(config, max_trials=max_trials)
    out = out or Path(f"runs/plan-{mass:g}kg")
    with open_run_folder(out, force=force) as folder:
        with Progress() as progress:
            progress.callback("teacher: latent posture space", 0, 1)
            with checking_input():
                loaded = load_teacher(demo, seed=seed, **retargeting)
            latent, teacher = loaded.latent, loaded.path
            progress.callback("teacher: latent posture space", 1, 1)
            runs, kept = plan_until_lift(
                mass, teacher, latent, key=RunKeys.from_seed(seed).plan(0), attempts=plan_attempts,
                config=config,
                progress=progress.callback, log=progress.log, servo=servo,
            )  # fmt: skip
            origin = plan_origin_record(loaded, demo=demo, seed=seed, servo=servo)
            for number, run in enumerate(runs, start=1):
                if number != kept + 1:  # a planning run not kept is a plan folder of its own
                    write_plan_folder(folder / f"attempt-{number}", run, attempts=len(runs),
                                      origin=origin)  # fmt: skip
            write_plan_folder(folder, runs[kept], attempts=len(runs), origin=origin)
            result = runs[kept].result
            save_planning_figure(trials_dataset(result), folder / "figures" / "planning.png")
            verdict = "stable plan" if result.stable else "no stable plan"
            progress.log(
                f"{verdict} for {mass:g} kg after {result.plan_trials} trials "
                f"in {result.seconds:.1f} s"
                + (f" (planning run {kept + 1} of {len(runs)})" if len(runs) > 1 else "")
                + f" -> {out}"
            )
