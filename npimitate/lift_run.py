"""One run of the lift experiment: every step, its artifacts, and the report.

Artifacts in the run folder (all written atomically; nothing pickled):

- ``report.json`` (schema ``npimitate.lift/2``, see ``npimitate.report``), ``report.md``;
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
"""

from __future__ import annotations

import dataclasses
import datetime
import time
from pathlib import Path

import jax
import numpy as np

from npimitate.errors import NoStablePlanError
from npimitate.experiment import (
    History,
    LiftExperimentConfig,
    completed_lifts,
    fallback_share,
    fit_policy_as_configured,
    history_from_plan,
    history_separation,
    kernel_prior,
    load_teacher,
    mean_history_blend,
    noise_variances,
    open_loop_sweep,
    plan_until_lift,
    policy_controller,
    policy_features,
    policy_sweep,
    policy_vs_plan,
    stack_histories,
    starts_with_posture,
    state_names,
)
from npimitate.plan_io import lift_plan_folder, mass_tag, trials_dataset, write_plan_folder
from npimitate.progress import ProgressCallback, silent
from npimitate.report import SCHEMA, max_stable_mass, render_markdown, stable_range, versions
from npimitate.runfolder import atomic_path, write_json, write_text
from npimitate.sim.lift_task import CONTROL_DT


def open_loop_record(plan_mass_kg: float, masses: list[float], lifted: list[bool], result) -> dict:
    """report.json's record of one plan's open-loop sweep (``open_loop``, ``open_loop_heavier``):
    ``stable`` is the completed lift, ``upright`` that it did not fall, from a ``RolloutResult``."""
    return {
        "plan_mass_kg": float(plan_mass_kg),
        "masses_kg": masses,
        "stable": lifted,
        "upright": [not bool(f) for f in result.failed],
        "max_stable_mass_kg": max_stable_mass(masses, lifted),
    }


class LiftRun:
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
    def _save_figure(self, caption: str, name: str, fig) -> None:
        import matplotlib.pyplot as plt

        path = self.folder / "figures" / name
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
        plt.close(fig)
        self.figures[caption] = f"figures/{name}"

    def _step(self, name: str, done: int, total: int) -> None:
        self.progress(name, done, total)

    # -- the experiment --------------------------------------------------------------------
    def execute(self, started: float | None = None) -> dict:
        started = time.perf_counter() if started is None else started
        config = self.config
        key = jax.random.PRNGKey(config.seed)
        key, policy_key, nuts_key = jax.random.split(key, 3)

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
            history_from_plan(plans[m], config.latent_dim, inputs=config.policy_inputs)
            for m in config.train_masses_kg
        ]

        policy, linear, holdout_mse = self.fit_policy(histories, policy_key, latent, teacher)
        self.nuts(histories, nuts_key, policy)

        nominal = plans[config.train_masses_kg[0]]
        heaviest = plans[max(config.train_masses_kg)]
        open_loop, heavier, policy_run, controller = self.sweeps(
            latent, nominal, heaviest, policy, histories
        )
        comparison = self.compare(latent, plans, nominal, policy, controller)
        probe = self.probe_limit(policy_run, teacher, latent, plans) if config.probe_limit else None
        robustness = self.robustness(latent, teacher, heaviest, controller)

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
            "robot_limit": robot_limit,
            "robot": self.config.servo.as_dict(),
            "seed": int(config.seed),
            "config": dataclasses.asdict(config),
            "seconds_total": float(time.perf_counter() - started),
            "versions": versions(),
        }
        self.figures_of_run(demo, latent, teacher, plans, histories, policy, controller)
        write_json(self.folder / "report.json", report)
        command = config.command_line()
        date = datetime.date.today().isoformat()
        write_text(self.folder / "report.md", render_markdown(report, self.figures, command, date))
        return report

    def teacher(self):
        from npimitate.commands.demo import latent_dataset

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
        from npimitate.provenance import plan_origin_record

        origin = plan_origin_record(
            self._demonstration, demo=self.config.demo, seed=self.config.seed,
            servo=self.config.servo,
        )
        write_plan_folder(folder, run, attempts=attempts, origin=origin)

    def fit_policy(self, histories: list[History], key, latent, teacher):
        config = self.config
        self._step("GP policy (type-II MAP)", 0, 1)
        settings = dict(
            kernel=config.kernel, seed=config.seed, restarts=config.policy_restarts,
            holdout_every=config.holdout_every, servo=config.servo,
        )  # fmt: skip
        (policy, linear, holdout), tried = fit_policy_as_configured(
            latent, teacher, histories, noise=config.policy_noise,
            policy_mean=config.policy_mean, margin=config.entropy_margin, **settings,
        )  # fmt: skip
        self._noise_selection = tried
        variances = noise_variances(policy)
        noise = " / ".join(f"{v:g}" for v in variances)
        if len(set(variances)) == 1:
            noise = f"{variances[0]:g}"
        if tried is not None:
            self.log(
                "policy: "
                + ", ".join(
                    f"{t['prior_mean']} mean, noise {t['noise_variance']} "
                    f"{'lifts' if all(t['lifts']) else 'fails'}"
                    for t in tried
                )
                + f" at the training masses -> {policy.prior_mean} mean, noise {noise}"
            )
        else:
            how = "fitted (type-II MAP)" if config.policy_noise == "map" else "held"
            self.log(f"policy: {policy.prior_mean} mean, noise {how}: {noise}")
        write_json(
            self.folder / "policy" / "policy_map.json",
            {
                "kernel": config.kernel,
                "inputs": config.policy_inputs,
                "state": state_names(config.policy_inputs, config.latent_dim),
                "prior_mean": policy.prior_mean,
                "noise": config.policy_noise,
                "noise_variance": noise_variances(policy),
                "noise_selection": self._noise_selection,
                "restarts_agree": bool(policy.restarts_agree),
                "evidence": {k: v.tolist() for k, v in policy.evidence().items()},
                "optimisation": [r.to_dict() for r in policy.restarts],
                "hyperparameters": [
                    {k: np.asarray(v).tolist() for k, v in h.items()}
                    for h in policy.hyperparameters
                ],
                "holdout_mse": holdout,
            },
        )
        self._step("GP policy (type-II MAP)", 1, 1)
        self.log(
            f"policy: hold-out MSE GP {holdout['gp']:.4f} vs linear {holdout['linear']:.4f} "
            f"({holdout['n_test']} held-out steps); MAP restarts agree: {policy.restarts_agree}"
        )
        return policy, linear, holdout

    def nuts(self, histories: list[History], key, policy) -> None:
        from npimitate.inference.policy_fit import sample_gp_policy

        config = self.config
        if config.nuts_samples <= 0:
            return
        self._step("GP policy (NUTS over hyperparameters)", 0, 1)
        train_s, train_a, _, _ = stack_histories(histories, config.holdout_every)
        keep = np.unique(np.linspace(0, len(train_s) - 1, config.nuts_points).astype(int))
        train_s, train_a = train_s[keep], train_a[keep]
        posterior = sample_gp_policy(
            train_s,
            train_a,
            rng_key=key,
            kernel_prior=kernel_prior(config.kernel, train_s.shape[1]),
            noise_prior=policy.noise_prior,  # the MAP fit's: a fixed variance or the prior
            prior_mean=policy.prior_mean,
            num_chains=config.nuts_chains,
            num_warmup=config.nuts_warmup,
            num_samples=config.nuts_samples,
        )
        posterior.idata.posterior.attrs["policy_state"] = ", ".join(
            state_names(config.policy_inputs, config.latent_dim)
        )  # the order of the length scales' last dimension
        with atomic_path(self.folder / "policy" / "policy_nuts.nc") as tmp:
            posterior.idata.to_netcdf(str(tmp), engine="h5netcdf")
        self._step("GP policy (NUTS over hyperparameters)", 1, 1)

    def swept_masses(self) -> list[float]:
        """The evaluation sweeps' masses. The training masses are always swept: "does the policy
        hold what it was trained on" must be measured, not inferred from the neighbouring masses
        of a coarse sweep."""
        config = self.config
        return sorted({float(m) for m in (*config.sweep_masses_kg, *config.train_masses_kg)})

    def sweeps(self, latent, nominal, heaviest, policy, histories):
        """The evaluation sweeps: the 0 kg plan and the heaviest training plan (if heavier) open
        loop, and the policy closed loop; writes ``evaluation.nc``."""
        config = self.config
        masses = self.swept_masses()
        steps = nominal.plan.shape[0]
        self._step("open-loop sweep of the 0 kg plan", 0, 1)
        ol = open_loop_sweep(latent, nominal.plan, masses, servo=self.config.servo)
        self._step("open-loop sweep of the 0 kg plan", 1, 1)

        controller = policy_controller(
            latent, policy, histories, nominal.plan, margin=config.entropy_margin,
            threshold=config.entropy_threshold,
        )  # fmt: skip
        threshold = controller.entropy_threshold
        stable = []
        results = []
        gated = []
        blends = []
        ordered = sorted(histories, key=lambda h: h.mass_kg)
        d = latent.latent_dim
        for i, m in enumerate(masses):
            self._step("closed-loop policy sweep", i, len(masses))
            result, _, _, gated_steps = policy_sweep(
                controller, [m], steps, servo=self.config.servo
            )
            results.append(result)
            gated.append(gated_steps[0])
            stable.extend(completed_lifts(result, latent, nominal.teacher))
            postures = np.full((steps, d), np.nan)  # NaN after a fall, as policy_sweep's states
            postures[: len(controller.postures)] = controller.postures
            blends.append(
                None if len(ordered) < 2 else mean_history_blend(
                    postures, ordered[0].latent_postures, ordered[-1].latent_postures
                )
            )  # fmt: skip
        self._step("closed-loop policy sweep", len(masses), len(masses))
        self._ol_result, self._policy_results = ol, dict(zip(masses, results, strict=True))
        open_ok = completed_lifts(ol, latent, nominal.teacher)
        heavier, heavier_result = None, None  # one training mass: no heavier plan
        if heaviest.mass_kg > nominal.mass_kg:
            heavier, heavier_result = self.heavier_open_loop(latent, heaviest)
        self.write_evaluation(
            masses, ol, results, open_ok, stable, np.stack(gated), heavier, heavier_result
        )
        open_loop = open_loop_record(nominal.mass_kg, masses, open_ok, ol)
        policy_run = {
            "trained_on_kg": [float(m) for m in config.train_masses_kg],
            "kernel": config.kernel,
            "inputs": config.policy_inputs,
            "mean": config.policy_mean,
            "prior_mean": policy.prior_mean,
            "noise": config.policy_noise,
            "noise_variance": noise_variances(policy),
            "noise_selection": self._noise_selection,
            "entropy_threshold_nats": float(threshold),
            "masses_kg": masses,
            "stable": stable,
            "upright": [not bool(r.failed[0]) for r in results],
            "fallback_share": [
                fallback_share(g, r.fail_step[0]) for g, r in zip(gated, results, strict=True)
            ],
            "stable_range_kg": stable_range(masses, stable, config.train_masses_kg),
            # where the closed-loop posture lies between the lightest (0) and heaviest (1)
            # training histories, averaged over the motion (experiment.history_blend)
            "history_blend": blends,
            "history_separation": history_separation(ordered, d),
        }
        self.log(f"open loop (0 kg plan) stable up to {open_loop['max_stable_mass_kg']} kg")
        self.log(f"policy stable over {policy_run['stable_range_kg']} kg")
        return open_loop, heavier, policy_run, controller

    def heavier_open_loop(self, latent, heaviest):
        """The heaviest training plan, open loop, over the sweep: the baseline that senses nothing.
        Where it lifts every mass the policy is trained over, a policy can cover that range by
        following its heavier history alone; what sets the policy apart is then whether it
        follows the plan for the mass (``policy_vs_plan``). Returns ``(record, RolloutResult)``."""
        masses = self.swept_masses()
        name = f"open-loop sweep of the {heaviest.mass_kg:g} kg plan"
        self._step(name, 0, 1)
        result = open_loop_sweep(latent, heaviest.plan, masses, servo=self.config.servo)
        self._step(name, 1, 1)
        ok = completed_lifts(result, latent, heaviest.teacher)
        record = open_loop_record(heaviest.mass_kg, masses, ok, result)
        top = record["max_stable_mass_kg"]
        self.log(f"open loop ({heaviest.mass_kg:g} kg plan) stable up to {top} kg")
        return record, result

    def write_evaluation(
        self, masses, open_loop, policy_results, open_ok, policy_ok, policy_gated, heavier,
        heavier_result,
    ) -> None:  # fmt: skip
        """``evaluation.nc``: joint angles and sensor traces of every sweep, per mass, and the
        steps at which the policy's entropy gate fell back to the nominal plan; ``heavier`` and
        ``heavier_result`` are None where there is no heavier training plan."""
        import xarray as xr

        from npimitate.sim.joints import JOINT_NAMES

        fields = {
            "joint_angles": ("mass", "time", "joint"),
            "cop": ("mass", "time"),
            "pitch_rate": ("mass", "time"),
            "failed": ("mass",),
            "fail_step": ("mass",),
        }
        data = {}
        for field, dims in fields.items():
            data[f"open_loop_{field}"] = (dims, np.asarray(getattr(open_loop, field)))
            rows = [getattr(r, field) for r in policy_results]  # one row per mass
            data[f"policy_{field}"] = (dims, np.concatenate(rows))
            if heavier_result is not None:
                data[f"heavier_plan_{field}"] = (dims, np.asarray(getattr(heavier_result, field)))
        data["open_loop_completed_lift"] = ("mass", np.asarray(open_ok, dtype=bool))
        data["policy_completed_lift"] = ("mass", np.asarray(policy_ok, dtype=bool))
        data["policy_gated"] = (("mass", "time"), np.asarray(policy_gated, dtype=bool))
        if heavier is not None:
            data["heavier_plan_completed_lift"] = ("mass", np.asarray(heavier["stable"], bool))
        ds = xr.Dataset(
            data,
            coords={"mass": np.asarray(masses, dtype=float), "joint": list(JOINT_NAMES)},
            attrs={"description": "open-loop 0 kg plan, open-loop heaviest training plan "
                   "(heavier_plan_*) and closed-loop GP policy, per mass (kg); cop in [-1, 1] "
                   "(heel to toe), pitch_rate in rad/s, joint angles in rad; "
                   "fail_step -1: no fall; policy_gated: the entropy gate handed that step to "
                   "the nominal 0 kg plan"},
        )  # fmt: skip
        with atomic_path(self.folder / "evaluation.nc") as tmp:
            ds.to_netcdf(str(tmp), engine="h5netcdf")

    def compare(self, latent, plans, nominal, policy, controller) -> dict:
        m = self.config.compare_mass_kg
        trained = sorted(self.config.train_masses_kg)
        extremes = [plans[trained[0]].history_states, plans[trained[-1]].history_states]
        heavier = plans[trained[-1]].plan if trained[-1] > nominal.mass_kg else None
        record, self._compare_runs = policy_vs_plan(
            latent, controller, nominal.plan, m, plans[m].history_states,
            extremes if len(trained) >= 2 else (), heavier_actions=heavier,
            servo=self.config.servo,
        )  # fmt: skip
        return {"mass_kg": record["mass_kg"], "plan_stable": bool(plans[m].stable), **record}

    def robustness(self, latent, teacher, heaviest, controller) -> dict | None:
        """The heaviest training mass under ``perturbed_runs`` small perturbations of the latent
        actions: lifts completed by the policy closed loop and by the plan open loop
        (``npimitate.perturbation``)."""
        from npimitate.perturbation import PERTURBATION_STREAM, action_offsets, perturbed_lifts

        runs = self.config.perturbed_runs
        if not runs:
            return None
        self._step(f"robustness: {runs} perturbed runs at {heaviest.mass_kg:g} kg", 0, 1)
        rng = np.random.default_rng([self.config.seed, PERTURBATION_STREAM])
        scale = self.config.perturbation_scale
        offsets = action_offsets(teacher, runs, scale, rng)
        result = perturbed_lifts(
            latent, teacher, controller, heaviest.plan, heaviest.mass_kg, offsets, scale=scale,
            servo=self.config.servo,
        )  # fmt: skip
        record = result.record()
        self.log(
            f"robustness at {heaviest.mass_kg:g} kg: the policy completes "
            f"{record['policy_completed']} of {runs} perturbed lifts, the plan open loop "
            f"{record['plan_completed']}"
        )
        self._step(f"robustness: {runs} perturbed runs at {heaviest.mass_kg:g} kg", 1, 1)
        return record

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
        from npimitate.holding import holding_record, lift_pose_holding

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

    def figures_of_run(self, demo, latent, teacher, plans, histories, policy, controller) -> None:
        """The paper's figures 2-7 redrawn from this run."""
        from npimitate.figures.latent import plot_latent_path
        from npimitate.figures.planning import plot_planning_trials
        from npimitate.figures.policy import (
            plot_load_policy_field,
            plot_policy_field,
            plot_state_sequences,
        )
        from npimitate.figures.traces import HEAVIER_TRACE, plot_policy_vs_plan
        from npimitate.inference.runtime_policy import RuntimePolicy

        config = self.config
        self._step("figures", 0, 6)
        executed = np.vstack([plans[config.train_masses_kg[0]].history_states[:, :2]])
        fig = plot_latent_path(
            executed, latent, dt=demo.dt, title="State history of the 0 kg plan in latent space"
        )
        self._save_figure("Fig. 2: latent posture space", "fig2_latent_path.png", fig)
        for m in config.train_masses_kg:
            fig = plot_planning_trials(
                trials_dataset(plans[m]), title=f"Planning trials at {m:g} kg"
            )
            self._save_figure(
                f"Fig. 3: planning trials at {m:g} kg", f"fig3_planning_{mass_tag(m)}kg.png", fig
            )
        self._step("figures", 2, 6)
        runtime = RuntimePolicy(policy)
        labelled = {f"{h.mass_kg:g} kg plan": h.states for h in histories}
        if starts_with_posture(histories):
            fig = plot_policy_field(runtime.batch, labelled, threshold=controller.entropy_threshold)
            self._save_figure(
                "Fig. 4: policy field with entropy gate", "fig4_policy_field.png", fig
            )
        elif policy_features(config.policy_inputs) == ("cop", "load", "phase"):
            fig = plot_load_policy_field(
                runtime.batch, labelled,
                {f"{h.mass_kg:g} kg plan": h.latent_postures for h in histories},
                threshold=controller.entropy_threshold,
            )  # fmt: skip
            self._save_figure(
                "Fig. 4: policy over phase and load, with entropy gate", "fig4_policy_field.png",
                fig,
            )  # fmt: skip
        else:
            self.log(f"figures: no fig. 4: the policy's state ({config.policy_inputs}) holds no "
                     "latent posture to draw its field over")  # fmt: skip
        labelled = {f"{h.mass_kg:g} kg plan": h.posture_and_cop() for h in histories}
        m = config.compare_mass_kg
        runs_at_m = self._compare_runs
        policy_states = np.column_stack(
            [np.asarray(latent.encode(runs_at_m.policy.joint_angles[0])), runs_at_m.policy.cop[0]]
        )
        fig = plot_state_sequences(labelled, {f"policy at {m:g} kg": policy_states})
        self._save_figure("Fig. 5: state sequences", "fig5_state_sequences.png", fig)
        self._step("figures", 4, 6)
        nominal = plans[config.train_masses_kg[0]]

        def trace(result, actions):
            return {
                "z1": np.asarray(latent.encode(result.joint_angles[0]))[:, 0],
                "action_z1": np.asarray(actions)[:, 0],
                "pitch_rate": result.pitch_rate[0],
                "cop": result.cop[0],
            }

        plan_m = plans[m]
        plan_trace = {
            "z1": plan_m.history_states[:, 0],
            "action_z1": plan_m.plan[:, 0],
            "pitch_rate": plan_m.history_states[:, 3],
            "cop": plan_m.history_states[:, 2],
        }
        runs = {
            "open loop": trace(runs_at_m.open_loop, nominal.plan),
            "plan": plan_trace,
            "policy": trace(runs_at_m.policy, runs_at_m.policy_actions),
        }
        if runs_at_m.open_loop_heavier is not None:
            heaviest = plans[max(config.train_masses_kg)]
            runs[HEAVIER_TRACE] = trace(runs_at_m.open_loop_heavier, heaviest.plan)
        fig = plot_policy_vs_plan(runs, mass_kg=m)
        self._save_figure("Fig. 6: policy vs plan", "fig6_policy_vs_plan.png", fig)
        if config.filmstrip:
            self.filmstrip(latent, plans, nominal)
        if self._holding is not None:
            from npimitate.figures.holding import plot_holding_map

            fig = plot_holding_map(self._holding, teacher)
            self._save_figure("Robot's limit: holding maps near the lift's key poses",
                              "holding_map.png", fig)  # fmt: skip
        self._step("figures", 6, 6)

    def filmstrip(self, latent, plans, nominal) -> None:
        """Figure 7: 0 kg plan at 0 kg, 0 kg plan at m, policy at m, the plan for m."""
        from npimitate.sim.render import render_frames, save_filmstrip

        m, m0 = self.config.compare_mass_kg, nominal.mass_kg
        runs_at_m = self._compare_runs
        at_zero = open_loop_sweep(latent, nominal.plan, [nominal.mass_kg], servo=self.config.servo)
        planned = open_loop_sweep(latent, plans[m].plan, [m], servo=self.config.servo)
        steps = len(nominal.plan)  # six frames over the whole motion
        times = np.linspace(0.0, (steps - 1) * CONTROL_DT, 6)
        rows = [
            (f"plan {m0:g} kg, actual {m0:g} kg", at_zero, m0),
            (f"plan {m0:g} kg, actual {m:g} kg", runs_at_m.open_loop, m),
            (f"GP policy, actual {m:g} kg", runs_at_m.policy, m),
            (f"plan {m:g} kg, actual {m:g} kg", planned, m),
        ]
        strip = [
            (label, render_frames(result.states[0], times, mass=mass))
            for label, result, mass in rows
        ]
        path = self.folder / "figures" / "fig7_filmstrip.png"
        with atomic_path(path) as tmp:  # the temporary name keeps the .png suffix
            save_filmstrip(tmp, strip, times=times)
        self.figures["Fig. 7: filmstrip"] = "figures/fig7_filmstrip.png"

