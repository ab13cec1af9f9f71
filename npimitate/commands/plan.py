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

from npimitate.commands.options import (
    SEED,
    config_options,
    config_or_print,
    demo_option,
    retargeting_options,
    servo_options,
)

# option -> the LiftExperimentConfig field it sets (lift's names; an error names its option)
OPTION_FIELDS = {
    "--demo": "demo",
    "--seed": "seed",
    "--plan-attempts": "plan_attempts",
    "--max-trials": "planner.max_trials",
    "--servo": "servo",
    "--balance-limit": "retargeting.balance_limit",
    "--max-joint-speed": "retargeting.speed_limit",
    "--lean-axis": "retargeting.lean_axis",
}


@click.command("plan")
@click.option("--mass", "mass", type=float, required=True, help="Object mass in kg (0-5).")
@demo_option()
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the whole run.")
@click.option(
    "--out", "out", type=click.Path(file_okay=False, path_type=Path), default=None,
    help="Run folder (default runs/plan-<mass>kg).",
)  # fmt: skip
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out folder.")
@click.option("--max-trials", type=int, default=None,
              help="The planner's trial budget (default: the configuration's).")  # fmt: skip
@click.option(
    "--plan-attempts", type=int, default=None,
    help="Planning runs (1-10): a plan that does not do the lift within the trial budget is "
    "planned again from the teacher with a fresh planning key (default: the configuration's, "
    "as lift's).",
)  # fmt: skip
@servo_options
@retargeting_options
@config_options
@click.pass_context
def plan(ctx: click.Context, mass: float, demo: str, seed: int, out: Path | None, force: bool,
         max_trials: int | None, plan_attempts: int | None, servo: str, balance_limit,
         max_joint_speed, lean_axis, quick: bool, config_file: Path | None,
         print_config: bool) -> None:  # fmt: skip
    """Plan a stable lift for one mass: explore, learn the sensor dynamics, infer the plan.

    Planning goes on until an executed plan stands and does the demonstrated lift (or the trial
    budget is spent); a plan that stood without lifting is kept if no later one lifts, with
    completes_lift false in plan.json. The planner, the robot and the retargeting are the
    configuration's (lift's: the same --config file serves both).
    """
    from npimitate.errors import checking_input

    config = config_or_print(ctx, OPTION_FIELDS)
    if config is None:
        return  # --print-config

    from npimitate.experiment.demonstration import require_demo_source
    from npimitate.experiment.planning_runs import plan_until_lift
    from npimitate.experiment.run_keys import RunKeys
    from npimitate.experiment.teacher import load_teacher
    from npimitate.io.plan_io import trials_dataset, write_plan_folder
    from npimitate.io.provenance import plan_origin_record
    from npimitate.io.runfolder import open_run_folder
    from npimitate.progress import Progress
    from npimitate.report.figures.planning import save_planning_figure
    from npimitate.sim.robot import validate_mass

    with checking_input():
        validate_mass(mass, name="--mass")
        require_demo_source(config.demo)
    demo, seed, servo = config.demo, config.seed, config.servo
    out = out or Path(f"runs/plan-{mass:g}kg")
    with open_run_folder(out, force=force) as folder:
        with Progress() as progress:
            progress.callback("teacher: latent posture space", 0, 1)
            with checking_input():
                loaded = load_teacher(demo, latent_dim=config.latent_dim, seed=seed,
                                      **config.retargeting)  # fmt: skip
            latent, teacher = loaded.latent, loaded.path
            progress.callback("teacher: latent posture space", 1, 1)
            runs, kept = plan_until_lift(
                mass, teacher, latent, key=RunKeys.from_seed(seed).plan(0),
                attempts=config.plan_attempts, config=config.planner,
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
