"""The lift experiment's report: ``report.json`` (a contract), ``report.md`` and a summary table.

``report.json`` carries the schema ``npimitate.lift/6``; its keys are read by tests and users
(``/6`` adds the plans' ``map`` and ``posterior_khat`` to ``/5``, which added ``baselines``
and the plans' ``exploration_rollouts``, ``balance_holds`` and ``lean`` to ``/4``, which added
``calibration`` to ``/3``, which added ``posterior_checks`` to ``/2``, which added
``robustness`` and the servo profile's ``robot.servo_profile`` and ``robot.servo_interpolate``
to ``/1``):

    schema, demo {source, frames, synthetic}, latent {dim, explained_variance},
    plans [{mass_kg, stable, completes_lift, trials, attempts, exploration_rollouts,
            balance_holds, lean {prior {holds, tipped, frames, leans_rad, knot_lean_rad,
            prior_lean_rad, cop_per_rad, ...}, prior_scale_rad, plan_lean_rad} or null, seconds,
            map [{converged, steps}], posterior_converged, posterior_khat}],
    open_loop {plan_mass_kg, masses_kg, stable, max_stable_mass_kg},
    open_loop_heavier {plan_mass_kg, masses_kg, stable, max_stable_mass_kg} or null,
    policy {trained_on_kg, kernel, mean, prior_mean, noise, noise_variance, noise_selection,
            masses_kg, stable, stable_range_kg, fallback_share, history_blend,
            history_separation},
    holdout_mse {gp, linear},
    policy_vs_plan {mass_kg, plan_stable, cop_rmse_policy, cop_rmse_open_loop,
                    cop_rmse_open_loop_heavier (with a heavier training plan),
                    history_blend {plan, policy, open_loop[, open_loop_heavier]} or null},
    limit_probe {mass_kg, stable_plan_exists, plan_completes_lift, verdict, planned,
                 planning_runs} or null,
    robustness {mass_kg, scale, runs, policy_completed, plan_completed, policy, plan} or null,
    calibration {masses_kg, predicted_probability, measured_rate, brier, unperturbed,
                 brier_unperturbed, draws, runs, scale, start_sigma_rad, predicted, measured}
        or null,
    baselines {masses_kg, perturbed_masses_kg, perturbed_runs, scale, start_sigma_rad,
               controllers {name: {stable, max_stable_mass_kg, stable_range_kg, censored,
                                   perturbed_completed, perturbed_total}}},
    robot_limit {max_held_kg, hold_s, masses_kg,
                 poses {deepest|offering: {centre, radius, postures, share_held, max_held_kg}}}
        or null,
    posterior_checks {policy_nuts {r_hat_max, ess_bulk_min, ess_tail_min, divergences, draws,
                                   loo {var: {pareto_k_max, pareto_k_bad_share, p_loo}},
                                   failures, passes} or null,
                      plans [{mass_kg, fitted, elbo_level, elbo_change_se, sd_over_init_scale,
                              sd_ratio_between_starts, converged, ..., passes}]},
    robot {servo_profile, servo_kp, servo_kv, servo_interpolate}, seed, seconds_total,
    versions {npimitate, jax, numpyro, mujoco, arviz}

``posterior_checks`` holds the ArviZ checks of every posterior the run computes
(``npimitate.inference.diagnostics.posterior_checks``): for the NUTS posterior over the policy's
hyperparameters, r-hat, bulk and tail ESS, divergences and PSIS-LOO's Pareto k, with the names of
the checks it fails; for each plan's low-rank SVI posterior, the ELBO's levelling and the
agreement of two fits from different starting widths (``inference.svi.fit_plan_posterior``).
``passes`` is false for a posterior that fails a check (null: not checked); report.md marks it.

``calibration`` puts the NUTS posterior to use (``npimitate.experiment.calibration``): per mass,
the share of posterior draws whose policy completes the lift, against the share of perturbed lifts
the MAP policy completes, and the Brier score of the one against the other.

``plans[].attempts`` counts the planning runs of the mass (``LiftExperimentConfig.plan_attempts``:
a plan that does not lift is planned again); ``trials`` are the kept run's, ``seconds`` every
run's.

``robot_limit`` holds the holding maps of ``npimitate.experiment.holding``: of the postures on a
grid over each of the lift test's discs (around the teacher's deepest and offering poses), the
share that holds each swept mass still, and the heaviest mass any of them holds. A lift must end in
the offering disc, so above ``max_held_kg`` (the offering disc's) no plan and no policy completes
it.

``policy.mean`` is the prior-mean choice (``LiftExperimentConfig.policy_mean``) and
``policy.prior_mean`` the GP's prior mean that was fitted (``"zero"``, the paper's, or
``"posture"``); ``policy.noise_selection`` lists every ``{prior_mean, noise_variance, lifts}``
the closed-loop check at the training masses tried, in order (null where nothing was selected).

``limit_probe.planned`` is false where the first mass above the policy's range is one the run
had planned already (a training mass the policy fails at, or the comparison mass): that plan
answers, unchanged (``planning_runs`` null); else ``planning_runs`` counts the probe's planning
runs (at most ``LiftExperimentConfig.probe_attempts``).

``policy.fallback_share`` is, per swept mass, the share of the executed control steps at which the
entropy gate handed control to the nominal 0 kg plan: where it is high, what lifted the object was
mostly that plan, not the GP.

``policy.history_blend`` is, per swept mass, where the closed-loop latent posture lay between the
lightest (0) and the heaviest (1) training histories, averaged over the motion
(``npimitate.experiment.evaluation.history_blend``; null with one training mass). A policy that
interpolates by the object's mass blends in proportion to it; one that follows a history
whatever the mass shows about the same blend at every mass.

``policy.history_separation`` is how far apart the lightest and heaviest training histories lie:
the RMS latent-posture distance between them over the motion (``npimitate.experiment.evaluation.
history_separation``; null with one training mass).

``policy_vs_plan.history_blend`` places the same way the comparison plan's executed posture, the
policy's and the open-loop plan's at the comparison mass. The open loop follows the lightest
history (about 0); where the comparison plan lies near it too, the open loop's COP is close to
the plan's whatever the policy does (docs/results.md, "Where it differs from the paper, and
why").

``open_loop_heavier`` sweeps the heaviest training plan open loop, as ``open_loop`` does the
0 kg plan (null with one training mass): the baseline that senses nothing.

``baselines`` runs every controller the policy must beat the same way
(``npimitate.experiment.baselines``: the lightest and the heaviest training plans open loop, the
nearest plan by the load sensed at the start, the linear policy closed loop, the GP with its COP
input frozen to the nearest history's, and the GP policy): unperturbed over the sweep
(``censored``: the run of lifts reaches the sweep's top) and under the same perturbations at a few
masses.

``plans[].lean`` is the lean of the legs the planner learned from static holds
(``npimitate.inference.balance``): the holds, the lean at which each held posture's COP was at
mid-foot (the prior mean of the plan's lean), the prior's scale, and the plan's own lean.

The paper's figures (Grimes & Rao 2008, section IV) are quoted beside the measured ones.
``report.md`` and the summary table the command prints are ``npimitate.report.markdown``'s.
"""

from __future__ import annotations

from importlib import metadata

SCHEMA = "npimitate.lift/6"
READABLE_SCHEMAS = ("npimitate.lift/5", SCHEMA)
"""The schemas whose reports ``npimitate table`` reads (a newer one only adds keys)."""

# What the paper reports (section IV), quoted for comparison; never used as a result.
PAPER = {
    "open_loop_max_stable_mass_kg": 0.4,
    "policy_stable_range_kg": [0.0, 1.2],
    "holdout_mse": {"gp": 0.023, "linear": 0.339},
    "latent_explained_variance": 0.98,
    # "0-1.2 kg, the whole feasible range": above 1.2 kg the ankle servos cannot hold the load
    "feasible_max_kg": 1.2,
}


def versions() -> dict[str, str]:
    """Installed versions of the packages a result depends on."""
    out = {}
    for name in ("npimitate", "jax", "numpyro", "mujoco", "arviz"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out
