"""``npimitate plan``: plan a stable imitative action sequence for one object mass (section II-C).

Writes into ``--out``: ``plan.nc`` (plan and history H), ``trials.nc`` (every rollout),
``plan_posterior.nc`` (ArviZ InferenceData of the plan posterior, stable plans only),
``figures/planning.png`` (the paper's figure 3) and ``plan.json`` =
``{mass_kg, stable, completes_lift, trials, seconds, latent_rmse_to_teacher, mean_abs_cop,
mean_abs_gyro, ppc_coverage_90, ppc_cop_bias_sd, robot {servo_kp, servo_kv}, ...}`` (``ppc_*``:
the share of steps whose executed COP lies in the model's 90 % band, and the mean COP residual
in band standard deviations, ``npimitate.inference.planning.predictive_bias``; ``robot``: the
servo gains simulated, ``--servo-kp/--servo-kv``). A mass with no stable plan ends
after the trial budget with ``stable: false``; ``completes_lift`` says whether the stable plan did
the demonstrated lift (``npimitate.experiment.lift_completed``) rather than, say, stand still.
"""

from __future__ import annotations

from pathlib import Path

import click

from npimitate.commands.lift import (
    retargeting_from_options,
    retargeting_options,
    servo_from_options,
    servo_options,
)


@click.command("plan")
@click.option("--mass", "mass", type=float, required=True, help="Object mass in kg (>= 0).")
@click.option(
    "--demo", "demo", default="builtin", show_default=True,
    help="Demonstration: 'builtin' (synthetic) or a BVH file.",
)  # fmt: skip
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the whole run.")
@click.option(
    "--out", "out", type=click.Path(file_okay=False, path_type=Path), default=None,
    help="Run folder (default runs/plan-<mass>kg).",
)  # fmt: skip
@click.option("--force", is_flag=True, help="Write into an existing non-empty --out folder.")
@click.option("--quick", is_flag=True, help="Small planner settings (PlannerConfig.quick()).")
@click.option("--max-trials", type=int, default=None, help="Override the trial budget.")
@servo_options
@retargeting_options
def plan(mass: float, demo: str, seed: int, out: Path | None, force: bool, quick: bool,
         max_trials: int | None, servo_kp: float | None, servo_kv: float | None,
         balance_limit, max_joint_speed) -> None:  # fmt: skip
    """Plan a stable lift for one mass: explore, learn the sensor dynamics, infer the plan.

    Planning goes on until an executed plan stands and does the demonstrated lift (or the trial
    budget is spent); a plan that stood without lifting is kept if no later one lifts, with
    completes_lift false in plan.json.
    """
    import dataclasses

    import numpy as np

    from npimitate.demonstration import require_demo_source
    from npimitate.experiment import lift_test, load_teacher, plan_completes_lift
    from npimitate.figures.planning import save_planning_figure
    from npimitate.inference.planning import PlannerConfig, plan_for_mass
    from npimitate.plan_io import trials_dataset, write_planning_result
    from npimitate.progress import Progress
    from npimitate.provenance import SUMMARY_FILE, plan_origin_record
    from npimitate.runfolder import prepare_run_folder, write_json
    from npimitate.sim.robot import servo_gains_in_effect

    if not np.isfinite(mass) or mass < 0:
        raise ValueError(f"--mass must be a finite number >= 0 kg, got {mass}")
    require_demo_source(demo)
    servo = servo_from_options(servo_kp, servo_kv)
    retargeting = retargeting_from_options(balance_limit, max_joint_speed)
    config = PlannerConfig.quick() if quick else PlannerConfig()
    if max_trials is not None:
        config = dataclasses.replace(config, max_trials=max_trials)
    folder = prepare_run_folder(out or Path(f"runs/plan-{mass:g}kg"), force=force)

    with servo_gains_in_effect(servo), Progress() as progress:
        progress.callback("teacher: latent posture space", 0, 1)
        loaded = load_teacher(demo, seed=seed, **retargeting)
        demonstration, latent, teacher = loaded.demo, loaded.latent, loaded.path
        progress.callback("teacher: latent posture space", 1, 1)
        result = plan_for_mass(mass, teacher, latent, seed=seed, config=config,
                               progress=progress.callback,
                               accept=lift_test(latent, teacher))  # fmt: skip
        write_planning_result(folder, result)
        save_planning_figure(trials_dataset(result), folder / "figures" / "planning.png")
        completes = plan_completes_lift(result, latent, teacher)
        summary = {**result.metrics(), "completes_lift": completes,
                   **plan_origin_record(demonstration, demo=demo, seed=seed),
                   "planning_seed": seed, "reason": result.reason}  # fmt: skip
        write_json(folder / SUMMARY_FILE, summary)
        verdict = "stable plan" if result.stable else "no stable plan"
        progress.log(
            f"{verdict} for {mass:g} kg after {result.plan_trials} trials "
            f"in {result.seconds:.1f} s -> {folder}"
        )
