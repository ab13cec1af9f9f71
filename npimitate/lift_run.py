"""One run of the lift experiment: every step, its artifacts, and the report.

Artifacts in the run folder (all written atomically; nothing pickled):

- ``report.json`` (schema ``npimitate.lift/4``, see ``npimitate.report``), ``report.md``;
- ``demo.json``, ``latent_path.nc``: the teacher and its latent space;
- ``plans/<mass>kg/``: ``plan.nc`` (plan and history), ``trials.nc`` (every trial) and
  ``plan_posterior.nc`` (ArviZ InferenceData of the plan posterior), for every planned mass;
  where a mass was planned more than once (``plan_attempts``), the planning runs not kept are
  plan folders of their own, ``plans/<mass>kg/attempt-<n>/``;
- ``policy/policy_map.json`` (MAP hyperparameters, restarts, evidence), ``policy/policy_nuts.nc``
  (InferenceData of NUTS over the hyperparameters), ``policy/histories.nc``;
- ``evaluation.nc``: sensor traces of both sweeps;
- ``holding_map.json``: which swept masses each posture near the lift's deepest and offering
  poses holds still (``npimitate.holding``), summarised in ``report.json``'s ``robot_limit``;
- ``figures/*.png``: the paper's figures 2-7 redrawn from this run.

The stages it runs are those of ``npimitate.lift_config`` and below (teacher, planning runs,
policy choice, evaluation, holding maps, perturbations); ``LiftRun`` writes what each one makes.
Fitting and evaluating the policy are ``npimitate.lift_run_policy.PolicyStages``, the figures
``npimitate.lift_run_figures.RunFigures``.
"""

from __future__ import annotations

import dataclasses
import datetime
import time
from pathlib import Path

import jax
import numpy as np

from npimitate.datasets import latent_dataset
from npimitate.errors import NoStablePlanError
from npimitate.histories import history_from_plan
from npimitate.holding import holding_record, lift_pose_holding
from npimitate.lift_config import LiftExperimentConfig
from npimitate.lift_run_figures import RunFigures
from npimitate.lift_run_policy import PolicyStages
from npimitate.plan_io import lift_plan_folder, write_plan_folder
from npimitate.planning_runs import plan_until_lift
from npimitate.posterior_report import plan_posterior_checks
from npimitate.progress import ProgressCallback, silent
from npimitate.provenance import plan_origin_record
from npimitate.report import SCHEMA, render_markdown, versions
from npimitate.runfolder import atomic_path, open_run_folder, write_json, write_text
from npimitate.teacher import load_teacher


class LiftRun(PolicyStages, RunFigures):
    """The lift experiment writing into one run folder (see the module docstring)."""

    def __init__(
        self,
        config: LiftExperimentConfig,
        folder: str | Path,
        *,
        progress: ProgressCallback = silent,
        log=print,
    ):
        self.config = config
        self.folder = Path(folder)
        (self.folder / "figures").mkdir(parents=True, exist_ok=True)
        (self.folder / "plans").mkdir(parents=True, exist_ok=True)
        (self.folder / "policy").mkdir(parents=True, exist_ok=True)
        self.progress = progress
        self.log = log
        self.figures: dict[str, str] = {}
        self._completes: dict[float, bool] = {}  # per planned mass: the plan does the lift
        self._attempts: dict[float, tuple[int, float]] = {}  # per mass: planning runs, seconds
        self._holding = None  # pose -> npimitate.holding.HoldingMap, when computed

    # -- helpers ---------------------------------------------------------------------------
    def _step(self, name: str, done: int, total: int) -> None:
        self.progress(name, done, total)

    # -- the experiment --------------------------------------------------------------------
    def execute(self, started: float | None = None) -> dict:
        started = time.perf_counter() if started is None else started
        config = self.config
        # NUTS draws from the third of three keys of the run's seed
        _, _, nuts_key = jax.random.split(jax.random.PRNGKey(config.seed), 3)

        demo, latent, teacher = self.teacher()
        robot_limit = self.robot_limit(latent, teacher, self.swept_masses())
        masses = list(dict.fromkeys([*config.train_masses_kg, config.compare_mass_kg]))
        plans = {m: self.plan(m, teacher, latent, i) for i, m in enumerate(masses)}
        for m in config.train_masses_kg:
            if not plans[m].stable:
                raise NoStablePlanError(
                    f"no stable plan for the training mass {m} kg within the planner's budget "
                    f"({plans[m].reason}); the policy cannot be trained. The trials are in "
                    f"{lift_plan_folder(self.folder, m)}"
                )
        histories = [
            history_from_plan(
                plans[m], config.latent_dim, inputs=config.policy_inputs, servo=config.servo
            )
            for m in config.train_masses_kg
        ]

        policy, linear, holdout_mse = self.fit_policy(histories, latent, teacher)
        nuts_checks = self.nuts(histories, nuts_key, policy)

        nominal = plans[config.train_masses_kg[0]]
        heaviest = plans[max(config.train_masses_kg)]
        open_loop, heavier, policy_run, controller = self.sweeps(latent, nominal, policy, histories)
        comparison = self.compare(latent, plans, nominal, policy, controller)
        probe = self.probe_limit(policy_run, teacher, latent, plans) if config.probe_limit else None
        robustness = self.robustness(latent, teacher, heaviest, controller)
        calibration = self.calibration(latent, teacher, nominal, policy, controller, histories)

        report = {
            "schema": SCHEMA,
            "demo": {
                "source": str(demo.source),
                "frames": int(demo.frames),
                "synthetic": bool(demo.synthetic),
                "balance": demo.balance_record(),
                "pace": demo.pace_record(),
            },
            "latent": {
                "dim": int(latent.latent_dim),
                "explained_variance": [float(v) for v in latent.explained_variance],
            },
            "plans": [
                {
                    "mass_kg": float(m),
                    "stable": bool(r.stable),
                    "completes_lift": self._completes[m],
                    "trials": int(r.plan_trials),  # of the attempt kept
                    "attempts": self._attempts[m][0],
                    "seconds": float(self._attempts[m][1]),  # every attempt's
                    # the low-rank SVI posterior's checks (inference.svi.fit_plan_posterior)
                    "posterior_converged": (  # None: no posterior, or not checked
                        None if r.posterior is None else r.posterior.diagnostics["converged"]
                    ),
                }
                for m, r in plans.items()
            ],
            "open_loop": open_loop,
            "open_loop_heavier": heavier,
            "policy": policy_run,
            "holdout_mse": holdout_mse,
            "policy_vs_plan": comparison,
            "limit_probe": probe,
            "robustness": robustness,
            "calibration": calibration,
            "posterior_checks": {
                "policy_nuts": nuts_checks,
                "plans": [plan_posterior_checks(m, r.posterior) for m, r in plans.items()],
            },
            "robot_limit": robot_limit,
            "robot": self.config.servo.as_dict(),
            "seed": int(config.seed),
            "config": dataclasses.asdict(config),
            "seconds_total": float(time.perf_counter() - started),
            "versions": versions(),
        }
        self.figures_of_run(
            demo, latent, teacher, plans, histories, policy, controller, calibration
        )
        write_json(self.folder / "report.json", report)
        command = config.command_line()
        date = datetime.date.today().isoformat()
        write_text(self.folder / "report.md", render_markdown(report, self.figures, command, date))
        return report

    def teacher(self):
        self._step("teacher and latent space", 0, 1)
        loaded = load_teacher(
            self.config.demo, latent_dim=self.config.latent_dim, seed=self.config.seed,
            **self.config.retargeting,
        )  # fmt: skip
        demo, latent, teacher = loaded.demo, loaded.latent, loaded.path
        self._demonstration = demo
        write_json(
            self.folder / "demo.json",
            {
                "source": str(demo.source),
                "synthetic": bool(demo.synthetic),
                "frames": int(demo.frames),
                "duration_s": float(demo.duration_s),
                "latent_dim": int(latent.latent_dim),
                "explained_variance": [float(v) for v in latent.explained_variance],
                "clipped_joints": list(demo.clipped_joints),
                "balance": demo.balance_record(),
                "pace": demo.pace_record(),
            },
        )
        with atomic_path(self.folder / "latent_path.nc") as tmp:
            latent_dataset(demo, latent, teacher).to_netcdf(tmp, engine="h5netcdf")
        self._step("teacher and latent space", 1, 1)
        self.log(
            f"teacher: {demo.source} ({demo.frames} frames"
            + (", synthetic" if demo.synthetic else "")
            + f"), {100 * float(np.sum(latent.explained_variance)):.1f} % variance in "
            f"{latent.latent_dim} latent dims"
        )
        return demo, latent, teacher

    def plan(self, mass: float, teacher, latent, index: int):
        attempts = self.config.plan_attempts
        held = None if self._holding is None else self._holding["offering"].holds(mass)
        if attempts > 1 and held is False:
            attempts = 1  # no plan of it can end the lift: a second planning run is time lost
            self.log(
                f"plan {mass:g} kg: planned once, not {self.config.plan_attempts} times: no posture"
                " near the offering pose holds it still (holding map)"
            )
        runs, kept = plan_until_lift(
            mass, teacher, latent, seed=self.config.seed + 1000 * (index + 1),
            attempts=attempts, config=self.config.planner, progress=self.progress, log=self.log,
            servo=self.config.servo,
        )  # fmt: skip
        result = runs[kept].result
        self._attempts[mass] = (len(runs), sum(run.result.seconds for run in runs))
        self._completes[mass] = runs[kept].completes_lift
        folder = lift_plan_folder(self.folder, mass)
        self._write_plan(folder, runs[kept], len(runs))
        for number, run in enumerate(runs, start=1):
            if number != kept + 1:  # an attempt not kept is a plan folder of its own
                self._write_plan(folder / f"attempt-{number}", run, len(runs))
        self.log(
            f"plan {mass:g} kg: {'stable' if result.stable else 'NOT stable'} after "
            f"{result.plan_trials} trials, {result.seconds:.1f} s"
            + (f" (planning run {kept + 1} of {len(runs)})" if len(runs) > 1 else "")
        )
        if result.stable and not self._completes[mass]:
            self.log(
                f"plan {mass:g} kg: warning: stable but it does not do the demonstrated lift "
                "(it never nears the teacher's deepest or final posture); see report.json plans"
            )
        return result

    def _write_plan(self, folder: Path, run, attempts: int) -> None:
        """Write a plan folder for a ``PlanningRun`` (``npimitate.plan_io.write_plan_folder``),
        so that ``npimitate evaluate`` can read it."""
        origin = plan_origin_record(
            self._demonstration, demo=self.config.demo, seed=self.config.seed,
            servo=self.config.servo,
        )
        write_plan_folder(folder, run, attempts=attempts, origin=origin)

    def swept_masses(self) -> list[float]:
        """The evaluation sweeps' masses. The training masses are always swept: "does the policy
        hold what it was trained on" must be measured, not inferred from the neighbouring masses
        of a coarse sweep."""
        config = self.config
        return sorted({float(m) for m in (*config.sweep_masses_kg, *config.train_masses_kg)})

    def probe_limit(self, policy_run, teacher, latent, plans: dict) -> dict | None:
        """Plan at the first swept mass above the policy's stable range: whose limit is it?

        Where the run has planned that mass already (a training mass the policy fails at, or
        the comparison mass), its plan answers, and its folder is left as it is: planning it
        again would overwrite the plan the run trained on or compared with. ``planned`` says
        which it was."""
        rng = policy_run["stable_range_kg"]
        if rng is None:
            return None
        above = [m for m in policy_run["masses_kg"] if m > rng[1] + 1e-9]
        if not above:
            return None
        mass = above[0]
        known = [m for m in plans if abs(m - mass) < 1e-9]
        if known:
            result, planned = plans[known[0]], False
            lifts = bool(self._completes[known[0]])
        else:
            result, planned = self.plan(mass, teacher, latent, index=99), True
            lifts = bool(self._completes[mass])
        # a plan that stands without doing the lift is no lift the policy failed to find
        if lifts:
            verdict = "policy's limit"
        elif result.stable:
            verdict = "robot's limit (a stable plan, but it does not complete the lift)"
        else:
            verdict = "robot's limit (no stable plan found)"
        return {"mass_kg": float(mass), "stable_plan_exists": bool(result.stable),
                "plan_completes_lift": lifts, "verdict": verdict, "planned": planned}  # fmt: skip

    def robot_limit(self, latent, teacher, masses) -> dict | None:
        """The holding maps near the lift test's key poses (``npimitate.holding``): which swept
        masses postures that pass the lift test can hold still. ``holding_map.json`` keeps every
        posture's result."""
        if not self.config.holding_grid:
            return None
        maps = lift_pose_holding(
            latent, teacher, masses, per_axis=self.config.holding_grid, progress=self.progress,
            servo=self.config.servo,
        )
        record = holding_record(maps, self.config.servo)
        write_json(self.folder / "holding_map.json", record)
        self._holding = maps
        summary = record["robot_limit"]
        limit = summary["max_held_kg"]
        self.log(
            "holding map: "
            + ("no posture near the offering pose holds any swept mass" if limit is None else
               f"the heaviest mass a posture near the offering pose holds still is {limit:g} kg")
        )  # fmt: skip
        deepest = maps["deepest"].max_held_kg()

        def above(held):
            heavier = [m for m in self.config.train_masses_kg if held is None or m > held + 1e-9]
            return ", ".join(f"{m:g}" for m in heavier)

        if above(limit):
            self.log(
                f"holding map: warning: no posture near the offering pose holds the training "
                f"mass(es) {above(limit)} kg still, so no plan for them can complete the lift"
            )
        if above(deepest):
            self.log(
                f"holding map: warning: no posture near the deepest pose holds {above(deepest)} kg "
                "still; a lift must pass through it without stopping"
            )
        return summary


def run_lift_experiment(
    config: LiftExperimentConfig,
    out: str | Path,
    *,
    force: bool = False,
    progress: ProgressCallback = silent,
    log=print,
) -> dict:
    """Run the whole experiment and write the run folder ``out`` (``npimitate.runfolder``: it
    appears only once complete); returns ``report.json``'s dict."""
    started = time.perf_counter()
    with open_run_folder(out, force=force) as folder:
        run = LiftRun(config, folder, progress=progress, log=log)
        return run.execute(started)
