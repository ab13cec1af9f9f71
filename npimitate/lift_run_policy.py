"""The policy stages of a lift run (``npimitate.lift_run.LiftRun``): the GP policy fitted as
configured (``policy/policy_map.json``) and by NUTS (``policy/policy_nuts.nc``), the open-loop and
closed-loop sweeps (``evaluation.nc``), the comparison with the plan for an untrained mass, and
the perturbed runs of the heaviest training mass."""

from __future__ import annotations

import numpy as np

from npimitate.calibration import calibrate
from npimitate.datasets import evaluation_dataset
from npimitate.evaluation import policy_vs_plan
from npimitate.histories import History, stack_histories, state_names
from npimitate.inference.diagnostics import posterior_checks
from npimitate.inference.policy_nuts import sample_gp_policy
from npimitate.models.kernels import kernel_prior
from npimitate.perturbation import perturbed_lifts
from npimitate.policy_choice import (
    fit_policy_as_configured,
    noise_variances,
    policy_controller,
    policy_description,
)
from npimitate.runfolder import atomic_path, write_json
from npimitate.sweeps import run_sweeps


class PolicyStages:
    """``LiftRun``'s stages of the policy; they read the run's ``config``, ``folder``, ``log``,
    ``_step`` and ``swept_masses``, and keep ``_noise_selection`` and ``_compare_runs`` for the
    report and the figures."""

    def fit_policy(self, histories: list[History], latent, teacher):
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
                **self._described(policy),
                "state": state_names(config.policy_inputs, config.latent_dim),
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

    def _described(self, policy) -> dict:
        """``policy_description`` of the fitted policy with this run's settings."""
        config = self.config
        return policy_description(
            policy, trained_on_kg=config.train_masses_kg, kernel=config.kernel,
            inputs=config.policy_inputs, mean=config.policy_mean, noise=config.policy_noise,
            noise_selection=self._noise_selection,
        )  # fmt: skip

    def nuts(self, histories: list[History], key, policy) -> dict | None:
        """NUTS over the policy's hyperparameters; writes ``policy_nuts.nc``, keeps the posterior
        for the calibration and returns its ArviZ checks (``posterior_checks``), or None where
        NUTS is switched off."""
        config = self.config
        self._nuts_posterior = None
        if config.nuts_samples <= 0:
            return None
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
        self._nuts_posterior = posterior
        checks = posterior_checks(posterior.idata)
        verdict = "passes" if checks["passes"] else "fails: " + "; ".join(checks["failures"])
        self.log(f"policy NUTS posterior {verdict}")
        self._step("GP policy (NUTS over hyperparameters)", 1, 1)
        return checks

    def sweeps(self, latent, nominal, policy, histories):
        """The evaluation sweeps (``npimitate.sweeps.run_sweeps``): the nominal (0 kg) plan and
        the heaviest training plan open loop, and the policy closed loop; writes
        ``evaluation.nc``. Returns the open-loop, heavier and policy records and the controller."""
        config = self.config
        controller = policy_controller(
            latent, policy, histories, nominal.plan, margin=config.entropy_margin,
            threshold=config.entropy_threshold,
        )  # fmt: skip
        sweeps = run_sweeps(
            latent, nominal.teacher, controller, histories, self.swept_masses(),
            servo=config.servo, progress=self._step,
        )  # fmt: skip
        with atomic_path(self.folder / "evaluation.nc") as tmp:
            evaluation_dataset(sweeps).to_netcdf(str(tmp), engine="h5netcdf")
        open_loop, heavier = sweeps.open_loop_record(), sweeps.heavier_record()
        policy_run = {
            **self._described(policy),
            "entropy_threshold_nats": float(controller.entropy_threshold),
            **sweeps.policy_record(),
        }
        self.log(f"open loop (0 kg plan) stable up to {open_loop['max_stable_mass_kg']} kg")
        if heavier is not None:
            self.log(
                f"open loop ({heavier['plan_mass_kg']:g} kg plan) stable up to "
                f"{heavier['max_stable_mass_kg']} kg"
            )
        self.log(f"policy stable over {policy_run['stable_range_kg']} kg")
        return open_loop, heavier, policy_run, controller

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
        runs = self.config.perturbed_runs
        if not runs:
            return None
        self._step(f"robustness: {runs} perturbed runs at {heaviest.mass_kg:g} kg", 0, 1)
        result = perturbed_lifts(
            latent, teacher, controller, heaviest.plan, heaviest.mass_kg, runs=runs,
            scale=self.config.perturbation_scale, seed=self.config.seed, servo=self.config.servo,
        )  # fmt: skip
        record = result.record()
        self.log(
            f"robustness at {heaviest.mass_kg:g} kg: the policy completes "
            f"{record['policy_completed']} of {runs} perturbed lifts, the plan open loop "
            f"{record['plan_completed']}"
        )
        self._step(f"robustness: {runs} perturbed runs at {heaviest.mass_kg:g} kg", 1, 1)
        return record

    def calibration(self, latent, teacher, nominal, policy, controller, histories) -> dict | None:
        """Per calibration mass, the share of NUTS draws whose policy completes the lift against
        the rate the MAP policy completes under perturbations, and the Brier score
        (``npimitate.calibration``); None without NUTS or with the calibration switched off."""
        config = self.config
        if self._nuts_posterior is None or not config.calibration_draws:
            return None
        train_s, train_a, _, _ = stack_histories(histories, config.holdout_every)

        def controller_of(fit):
            return policy_controller(
                latent, fit, histories, nominal.plan, margin=config.entropy_margin,
                threshold=config.entropy_threshold,
            )  # fmt: skip

        result = calibrate(
            controller, controller_of, self._nuts_posterior, train_s, train_a,
            config.calibration_masses_kg, latent, teacher, draws=config.calibration_draws,
            runs=config.calibration_runs, scale=config.perturbation_scale,
            start_sigma_rad=config.start_sigma_rad, seed=config.seed, servo=config.servo,
            progress=self._step,
        )  # fmt: skip
        record = result.record()
        self.log(
            "calibration: predicted / measured lift rate "
            + ", ".join(
                f"{m:g} kg {p:.2f}/{r:.2f}"
                for m, p, r in zip(
                    record["masses_kg"], record["predicted_probability"], record["measured_rate"],
                    strict=True,
                )
            )
            + f"; Brier score {record['brier']:.3f} (the MAP policy's unperturbed outcome as the "
            f"forecast: {record['brier_unperturbed']:.3f})"
        )
        return record
