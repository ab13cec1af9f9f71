"""The lift experiment's stages from the histories on: the GP policy fitted as configured and by
NUTS, the open-loop and closed-loop sweeps, the comparison with the plan for an untrained mass,
the perturbed runs of the heaviest training mass and the calibration. Each is a function of plain
values that returns a plain result; none writes a file (``npimitate.experiment.run_writer``
does)."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from npimitate.experiment.baselines import baseline_controllers, run_baselines
from npimitate.experiment.calibration import calibrate
from npimitate.experiment.controller import PolicyController
from npimitate.experiment.evaluation import ComparisonRuns, policy_vs_plan
from npimitate.experiment.histories import History, stack_histories, state_names
from npimitate.experiment.lift_config import LiftExperimentConfig
from npimitate.experiment.lift_stages import PlannedMass, swept_masses
from npimitate.experiment.perturbation import perturbed_lifts
from npimitate.experiment.policy_choice import (
    fit_policy_as_configured,
    noise_variances,
    policy_controller,
    policy_description,
)
from npimitate.experiment.sweeps import MassSweeps, run_sweeps
from npimitate.inference.diagnostics import posterior_checks
from npimitate.inference.policy_gp import holdout_mse
from npimitate.inference.policy_nuts import sample_gp_policy
from npimitate.models.kernels import kernel_prior
from npimitate.progress import ProgressCallback, silent


@dataclasses.dataclass(frozen=True)
class PolicyFit:
    """The GP policy as configured (``fit_policy_as_configured``), the linear baseline, their
    hold-out MSEs and the closed-loop noise selection's candidates (None: not selected)."""

    policy: object
    linear: object
    holdout_mse: dict
    noise_selection: list | None

    def description(self, config: LiftExperimentConfig) -> dict:
        """``policy_description`` of the fitted policy with the run's settings."""
        return policy_description(
            self.policy, trained_on_kg=config.train_masses_kg, kernel=config.kernel,
            inputs=config.policy_inputs, mean=config.policy_mean, noise=config.policy_noise,
            noise_selection=self.noise_selection,
        )  # fmt: skip


def fit_policy_stage(
    config: LiftExperimentConfig, histories: list[History], latent, teacher: np.ndarray,
    key: jax.Array, *, held_out: History | None = None, progress: ProgressCallback = silent,
    log=print,
) -> PolicyFit:  # fmt: skip
    """The GP policy of ``config`` (kernel, noise, prior mean) and the linear baseline; ``key``
    draws the fit's restarts (``RunKeys.policy``). ``held_out``: a whole history the policy is
    not trained on (the comparison mass's plan), whose MSE joins the interleaved hold-out's as
    ``holdout_mse["gp_whole"]``, ``["linear_whole"]``."""
    progress("GP policy (type-II MAP)", 0, 1)
    settings = dict(
        kernel=config.kernel, key=key, restarts=config.policy_restarts,
        holdout_every=config.holdout_every, servo=config.servo,
    )  # fmt: skip
    (policy, linear, holdout), tried = fit_policy_as_configured(
        latent, teacher, histories, noise=config.policy_noise, policy_mean=config.policy_mean,
        margin=config.entropy_margin, **settings,
    )  # fmt: skip
    variances = noise_variances(policy)
    noise = f"{variances[0]:g}" if len(set(variances)) == 1 else " / ".join(
        f"{v:g}" for v in variances
    )
    if tried is not None:
        log(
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
        log(f"policy: {policy.prior_mean} mean, noise {how}: {noise}")
    progress("GP policy (type-II MAP)", 1, 1)
    log(
        f"policy: hold-out MSE GP {holdout['gp']:.4f} vs linear {holdout['linear']:.4f} "
        f"({holdout['n_test']} held-out steps); MAP restarts agree: {policy.restarts_agree}"
    )
    if held_out is not None:
        holdout = {
            **holdout,
            "gp_whole": holdout_mse(policy.predict, held_out.states, held_out.actions),
            "linear_whole": holdout_mse(linear.predict, held_out.states, held_out.actions),
            "whole_mass_kg": float(held_out.mass_kg),
        }
        log(
            f"policy: the {held_out.mass_kg:g} kg plan held out whole: MSE GP "
            f"{holdout['gp_whole']:.4f} vs linear {holdout['linear_whole']:.4f}"
        )
    return PolicyFit(policy, linear, holdout, tried)


@dataclasses.dataclass(frozen=True)
class NutsStage:
    """NUTS over the policy's hyperparameters (``GPPolicyPosterior``) and its ArviZ checks."""

    posterior: object
    checks: dict


def nuts_stage(
    config: LiftExperimentConfig, histories: list[History], key, fit: PolicyFit, *,
    progress: ProgressCallback = silent, log=print,
) -> NutsStage | None:  # fmt: skip
    """NUTS over the policy's hyperparameters on an evenly thinned subset of at most
    ``config.nuts_points`` training steps; None where ``config.nuts_samples`` is 0."""
    if config.nuts_samples <= 0:
        return None
    progress("GP policy (NUTS over hyperparameters)", 0, 1)
    train_s, train_a, _, _ = stack_histories(histories, config.holdout_every)
    keep = np.unique(np.linspace(0, len(train_s) - 1, config.nuts_points).astype(int))
    train_s, train_a = train_s[keep], train_a[keep]
    posterior = sample_gp_policy(
        train_s, train_a, rng_key=key, kernel_prior=kernel_prior(config.kernel, train_s.shape[1]),
        noise_prior=fit.policy.noise_prior,  # the MAP fit's: a fixed variance or the prior
        prior_mean=fit.policy.prior_mean, num_chains=config.nuts_chains,
        num_warmup=config.nuts_warmup, num_samples=config.nuts_samples,
    )  # fmt: skip
    posterior.idata.posterior.attrs["policy_state"] = ", ".join(
        state_names(config.policy_inputs, histories[0].actions.shape[1])
    )  # the order of the length scales' last dimension
    checks = posterior_checks(posterior.idata)
    verdict = "passes" if checks["passes"] else "fails: " + "; ".join(checks["failures"])
    log(f"policy NUTS posterior {verdict}")
    progress("GP policy (NUTS over hyperparameters)", 1, 1)
    return NutsStage(posterior, checks)


def run_controller(
    config: LiftExperimentConfig, latent, fit_policy, histories: list[History], nominal_plan
) -> PolicyController:
    """The closed-loop controller of a fitted policy with the run's entropy gate."""
    return policy_controller(
        latent, fit_policy, histories, nominal_plan, margin=config.entropy_margin,
        threshold=config.entropy_threshold, servo=config.servo,
    )  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """The evaluation sweeps (``MassSweeps``), the policy's controller and ``report.json``'s
    ``open_loop``, ``open_loop_heavier`` and ``policy`` records."""

    sweeps: MassSweeps
    controller: PolicyController
    open_loop: dict
    heavier: dict | None
    policy: dict


def evaluation_stage(
    config: LiftExperimentConfig, latent, nominal: PlannedMass, fit: PolicyFit,
    histories: list[History], *, progress: ProgressCallback = silent, log=print,
) -> Evaluation:  # fmt: skip
    """The nominal (first training) plan and the heaviest training plan open loop and the policy
    closed loop over ``swept_masses`` (``npimitate.experiment.sweeps.run_sweeps``)."""
    controller = run_controller(config, latent, fit.policy, histories, nominal.result.plan)
    sweeps = run_sweeps(
        latent, nominal.result.teacher, controller, histories, swept_masses(config),
        servo=config.servo, progress=progress,
    )  # fmt: skip
    open_loop, heavier = sweeps.open_loop_record(), sweeps.heavier_record()
    policy_run = {
        **fit.description(config),
        "entropy_threshold_nats": float(controller.entropy_threshold),
        **sweeps.policy_record(),
    }
    log(f"open loop (0 kg plan) stable up to {open_loop['max_stable_mass_kg']} kg")
    if heavier is not None:
        log(
            f"open loop ({heavier['plan_mass_kg']:g} kg plan) stable up to "
            f"{heavier['max_stable_mass_kg']} kg"
        )
    log(f"policy stable over {policy_run['stable_range_kg']} kg")
    return Evaluation(sweeps, controller, open_loop, heavier, policy_run)


def comparison_stage(
    config: LiftExperimentConfig, latent, plans: dict[float, PlannedMass],
    nominal: PlannedMass, controller: PolicyController,
) -> tuple[dict, ComparisonRuns]:  # fmt: skip
    """The paper's figure-6 comparison at ``config.compare_mass_kg`` (``policy_vs_plan``): its
    ``report.json`` record and its rollouts."""
    m = config.compare_mass_kg
    trained = sorted(config.train_masses_kg)
    lightest, heaviest = plans[trained[0]].result, plans[trained[-1]].result
    extremes = [lightest.history_states, heaviest.history_states]
    heavier = heaviest.plan if trained[-1] > nominal.mass_kg else None
    record, runs = policy_vs_plan(
        latent, controller, nominal.result.plan, m, plans[m].result.history_states,
        extremes if len(trained) >= 2 else (), heavier_actions=heavier, servo=config.servo,
    )  # fmt: skip
    return {"mass_kg": record["mass_kg"], "plan_stable": bool(plans[m].result.stable),
            **record}, runs  # fmt: skip


def robustness_stage(
    config: LiftExperimentConfig, latent, teacher: np.ndarray, heaviest: PlannedMass,
    controller: PolicyController, key: jax.Array, *, progress: ProgressCallback = silent,
    log=print,
) -> dict | None:  # fmt: skip
    """The heaviest training mass under ``config.perturbed_runs`` small perturbations of the
    latent actions, drawn from ``key`` (``RunKeys.perturbations``): lifts completed by the
    policy closed loop and by the plan open loop (``npimitate.experiment.perturbation``); None with
    no perturbed runs."""
    runs = config.perturbed_runs
    if not runs:
        return None
    label = f"robustness: {runs} perturbed runs at {heaviest.mass_kg:g} kg"
    progress(label, 0, 1)
    result = perturbed_lifts(
        latent, teacher, controller, heaviest.result.plan, heaviest.mass_kg, runs=runs,
        scale=config.perturbation_scale, key=key, servo=config.servo,
    )  # fmt: skip
    record = result.record()
    log(
        f"robustness at {heaviest.mass_kg:g} kg: the policy completes "
        f"{record['policy_completed']} of {runs} perturbed lifts, the plan open loop "
        f"{record['plan_completed']}"
    )
    progress(label, 1, 1)
    return record


def baselines_stage(
    config: LiftExperimentConfig, latent, teacher: np.ndarray, evaluation: Evaluation,
    fit: PolicyFit, histories: list[History], key: jax.Array, *,
    progress: ProgressCallback = silent, log=print,
) -> dict:  # fmt: skip
    """Every controller the policy must beat (``npimitate.experiment.baselines``), unperturbed over
    the sweep and under ``config.baseline_runs`` perturbations at ``config.baseline_masses_kg``,
    drawn from ``key``; the evaluation's sweeps serve the rows they already ran."""
    controllers = baseline_controllers(
        latent, histories, evaluation.controller, fit.linear, servo=config.servo
    )
    sweeps = evaluation.sweeps
    known = {"lightest_plan": sweeps.open_loop_lifted, "gp_policy": sweeps.policy_lifted}
    if sweeps.heavier_lifted is not None:
        known["heaviest_plan"] = sweeps.heavier_lifted
    runs = run_baselines(
        controllers, sweeps.masses_kg, config.baseline_masses_kg, latent, teacher,
        runs=config.baseline_runs, scale=config.perturbation_scale,
        start_sigma_rad=config.start_sigma_rad, key=key, steps=len(teacher),
        trained_on_kg=config.train_masses_kg, known=known, servo=config.servo,
        progress=progress,
    )  # fmt: skip
    record = runs.record()
    rows = record["controllers"]
    log(
        "baselines, heaviest lifted unperturbed / perturbed lifts completed: "
        + ", ".join(
            f"{name} {row['max_stable_mass_kg']} kg / {row['perturbed_total']}"
            for name, row in rows.items()
        )
    )
    return record


def calibration_stage(
    config: LiftExperimentConfig, latent, teacher: np.ndarray, nominal: PlannedMass,
    controller: PolicyController, histories: list[History], nuts: NutsStage | None,
    key: jax.Array, *, progress: ProgressCallback = silent, log=print,
) -> dict | None:  # fmt: skip
    """Per calibration mass, the share of NUTS draws whose policy completes the lift against the
    rate the MAP policy completes under perturbations, and the Brier score
    (``npimitate.experiment.calibration``), its perturbations drawn from ``key``
    (``RunKeys.calibration``); None without NUTS or with the calibration switched off."""
    if nuts is None or not config.calibration_draws:
        return None
    train_s, train_a, _, _ = stack_histories(histories, config.holdout_every)
    result = calibrate(
        controller,
        lambda fit: run_controller(config, latent, fit, histories, nominal.result.plan),
        nuts.posterior, train_s, train_a, config.calibration_masses_kg, latent, teacher,
        draws=config.calibration_draws, runs=config.calibration_runs,
        scale=config.perturbation_scale, start_sigma_rad=config.start_sigma_rad,
        key=key, servo=config.servo, progress=progress,
    )  # fmt: skip
    record = result.record()
    rates = zip(
        record["masses_kg"], record["predicted_probability"], record["measured_rate"],
        strict=True,
    )  # fmt: skip
    log(
        "calibration: predicted / measured lift rate "
        + ", ".join(f"{m:g} kg {p:.2f}/{r:.2f}" for m, p, r in rates)
        + f"; Brier score {record['brier']:.3f} (the MAP policy's unperturbed outcome as the "
        f"forecast: {record['brier_unperturbed']:.3f})"
    )
    return record
