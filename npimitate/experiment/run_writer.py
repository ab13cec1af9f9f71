"""A lift run's folder, written from its ``LiftResult`` (``npimitate.experiment.lift_result``).

Artifacts (all written atomically; nothing pickled):

- ``report.json`` (schema ``npimitate.lift/6``, see ``npimitate.report.schema``), ``report.md``;
- ``demo.json``, ``latent_path.nc``: the teacher and its latent space;
- ``plans/<mass>kg/``: ``plan.nc`` (plan and history), ``trials.nc`` (every trial) and
  ``plan_posterior.nc`` (ArviZ InferenceData of the plan posterior), for every planned mass;
  where a mass was planned more than once (``plan_attempts``), the planning runs not kept are
  plan folders of their own, ``plans/<mass>kg/attempt-<n>/``;
- ``policy/policy_map.json`` (MAP hyperparameters, restarts, evidence), ``policy/policy.nc``
  (the fitted policy, to run again: ``npimitate play``), ``policy/policy_nuts.nc``
  (InferenceData of NUTS over the hyperparameters);
- ``evaluation.nc``: sensor traces and MuJoCo ``qpos`` of every sweep;
- ``holding_map.json``: which swept masses each posture near the lift's deepest and offering
  poses holds still (``npimitate.experiment.holding``), summarised in ``report.json``'s
  ``robot_limit``;
- ``figures/*.png``: the paper's figures 2-7 redrawn from this run
  (``npimitate.experiment.run_figures``).

``run_lift_experiment(config, out)`` runs the experiment and writes its folder, which appears only
once complete (``npimitate.io.runfolder``).
"""

from __future__ import annotations

import datetime
from pathlib import Path

from npimitate.errors import NoStablePlanError
from npimitate.experiment.lift_config import LiftExperimentConfig
from npimitate.experiment.lift_report import policy_map_record
from npimitate.experiment.lift_result import LiftResult, TrainingPlanError, run_lift
from npimitate.experiment.run_figures import draw_run_figures
from npimitate.experiment.stage_results import PlannedMass
from npimitate.experiment.teacher import Teacher
from npimitate.io.datasets import evaluation_dataset, latent_dataset
from npimitate.io.plan_io import lift_plan_folder, write_plan_folder
from npimitate.io.policy_file import write_policy_file
from npimitate.io.provenance import plan_origin_record
from npimitate.io.runfolder import atomic_path, open_run_folder, write_json, write_text
from npimitate.progress import ProgressCallback, silent
from npimitate.report.markdown import render_markdown


def write_teacher(folder: Path, teacher: Teacher) -> None:
    """``demo.json`` and ``latent_path.nc``."""
    demo, latent = teacher.demo, teacher.latent
    write_json(
        folder / "demo.json",
        {
            "source": str(demo.source),
            "synthetic": bool(demo.synthetic),
            "frames": int(demo.frames),
            "duration_s": float(demo.duration_s),
            "latent_dim": int(latent.latent_dim),
            "explained_variance": [float(v) for v in latent.explained_variance],
            "clipped_joints": list(demo.clipped_joints),
            "balance": teacher.balance_record(),
            "pace": demo.pace_record(),
        },
    )
    with atomic_path(folder / "latent_path.nc") as tmp:
        latent_dataset(demo, latent, teacher.path).to_netcdf(tmp, engine="h5netcdf")


def write_plans(folder: Path, plans: dict[float, PlannedMass], teacher: Teacher,
                config: LiftExperimentConfig) -> None:  # fmt: skip
    """A plan folder per planned mass (``plans/<mass>kg/``, which ``npimitate evaluate`` reads),
    and one per planning run not kept (``attempt-<n>/``)."""
    origin = plan_origin_record(teacher, demo=config.demo, seed=config.seed,
                                servo=config.servo)  # fmt: skip
    for mass, planned in plans.items():
        target = lift_plan_folder(folder, mass)
        attempts = len(planned.runs)
        write_plan_folder(target, planned.runs[planned.kept], attempts=attempts, origin=origin)
        for number, run in enumerate(planned.runs, start=1):
            if number != planned.kept + 1:
                write_plan_folder(target / f"attempt-{number}", run, attempts=attempts,
                                  origin=origin)  # fmt: skip


def write_policy(folder: Path, result: LiftResult) -> None:
    """``policy/policy_map.json``, ``policy/policy.nc`` (the policy to run again,
    ``npimitate.io.policy_file``) and, with NUTS, ``policy/policy_nuts.nc``."""
    (folder / "policy").mkdir(parents=True, exist_ok=True)
    write_json(folder / "policy" / "policy_map.json",
               policy_map_record(result.fit, result.teacher.latent.latent_dim))  # fmt: skip
    write_policy_file(folder / "policy" / "policy.nc", result.fit.policy,
                      result.evaluation.controller, result.teacher.path, result.fit.description,
                      result.config.servo)  # fmt: skip
    if result.nuts is not None:
        with atomic_path(folder / "policy" / "policy_nuts.nc") as tmp:
            result.nuts.posterior.idata.to_netcdf(str(tmp), engine="h5netcdf")


def write_lift_result(
    result: LiftResult, folder: str | Path, *, progress: ProgressCallback = silent, log=print
) -> dict:
    """Write every artifact of ``result`` into ``folder`` (the module docstring); returns
    ``report.json``'s dict."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    config = result.config
    write_teacher(folder, result.teacher)
    if result.holding is not None:
        write_json(folder / "holding_map.json", result.holding.record)
    write_plans(folder, result.all_plans(), result.teacher, config)
    write_policy(folder, result)
    with atomic_path(folder / "evaluation.nc") as tmp:
        evaluation_dataset(result.evaluation.sweeps).to_netcdf(str(tmp), engine="h5netcdf")
    report = result.report()
    figures = draw_run_figures(result, folder, progress=progress, log=log)
    write_json(folder / "report.json", report)
    date = datetime.date.today().isoformat()
    markdown = render_markdown(report, figures, config.command_line(), date)
    write_text(folder / "report.md", markdown)
    return report


def run_lift_experiment(
    config: LiftExperimentConfig,
    out: str | Path,
    *,
    force: bool = False,
    progress: ProgressCallback = silent,
    log=print,
) -> dict:
    """Run the whole experiment (``run_lift``) and write the run folder ``out``
    (``npimitate.io.runfolder``: it appears only once complete); returns ``report.json``'s dict.

    Raises:
        NoStablePlanError: a training mass has no stable plan; the trials planned so far are
            written into the (failed) staging folder, which the message names.
    """
    with open_run_folder(out, force=force) as folder:
        try:
            result = run_lift(config, progress=progress, log=log)
        except TrainingPlanError as err:
            write_teacher(folder, err.teacher)
            write_plans(folder, err.plans, err.teacher, config)
            raise NoStablePlanError(
                f"{err}. The trials are in {Path(folder) / 'plans'}",
                unbalanced=err.exit_code == 2,
            ) from None
        return write_lift_result(result, folder, progress=progress, log=log)
