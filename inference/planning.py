"""The planning loop of section II-C: explore, learn the sensor dynamics, infer a plan, execute.

For one object mass:

1. constrained exploration: smooth bounded perturbations of the best motion so far (at first the
   teacher path; ``best_actions``) rolled out in the simulator;
2. fit the sparse-GP sensor-dynamics model (``npimitate.models.dynamics``) to all transitions
   seen so far (a fixed-size subsample, so jitted functions keep one shape), hyperparameters by MAP;
3. infer the MAP plan ``a*_{1:T}`` in the planning DBN (eq. 3, ``npimitate.models.dbn``);
4. execute ``a*`` open loop. Stable (and, with ``accept``, doing the task): stop. Otherwise add
   what was observed and repeat.

Every rollout is recorded as a ``TrialRecord``; executed plans also carry what the model predicted
for them. After the trial budget (or time limit) without a stable execution the result says
``stable=False`` ("no stable plan") instead of raising. A rollout that diverges counts as a failed
trial. After a stable plan, a low-rank SVI posterior over plans gives the InferenceData and the
posterior-predictive band of the dynamics sensors.

The settings live in ``npimitate.inference.planner_config``, the records in
``npimitate.inference.planning_result``, the steps of one trial
(the dynamics fit, the MAP plan, the prediction) in ``npimitate.inference.planning_steps``; their
names are importable from here as well.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from npimitate.inference.balance import BalanceEstimate, learn_balance, with_lean
from npimitate.inference.environment import LiftEnvironment
from npimitate.inference.exploration import explore_around, rollout_latent_actions
from npimitate.inference.keys import numpy_generator
from npimitate.inference.planner_config import COP, DYNAMICS_PRIOR_MEANS, PITCH_RATE, PlannerConfig
from npimitate.inference.planning_result import (
    PlanningResult,
    TrialRecord,
    final_plan_trial,
    latent_scales,
    lean_axes,
    predictive_bias,
    predictive_coverage,
)
from npimitate.inference.planning_steps import (
    PLAN_MODELS,
    TransitionPool,
    dbn_kwargs,
    fit_sensor_dynamics,
    infer_plan,
    observed_states,
    plan_basis,
    predict_plan,
    smooth_plan_dbn,
    transitions,
    valid_steps,
)
from npimitate.inference.svi import PlanPosterior, fit_plan_posterior
from npimitate.models.dbn import rollout_gain, rollout_mean, state_space_dbn

__all__ = [
    "COP", "DYNAMICS_PRIOR_MEANS", "PITCH_RATE", "STAGES", "PlannerConfig", "PlanningResult",
    "TrialRecord", "best_actions", "dbn_kwargs", "final_plan_trial", "fit_sensor_dynamics",
    "infer_plan", "initial_state_for", "observed_states", "plan_basis", "plan_for_mass",
    "predict_plan", "predictive_bias", "predictive_coverage", "smooth_plan_dbn", "transitions",
    "valid_steps",
]  # fmt: skip

STAGES = ("explore", "fit", "plan", "execute")
"""The stages of one trial, reported as progress ``done`` counts (four per trial)."""


# -- the loop -----------------------------------------------------------------------------------


def best_actions(trials, teacher: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """The actions ``(T, d_a)`` of the trial that stayed up longest; among those, the one nearest
    the teacher.

    Exploration and the MAP plan start from it: the constrained exploration of the paper's
    lineage searches around the best motion found so far, and a MAP started there refines a
    motion the robot is known to survive instead of one the model has only imagined.
    """
    if not trials:
        return fallback
    horizon = len(teacher)

    def score(trial):
        survived = trial.fail_step if trial.failed and trial.fail_step >= 0 else horizon
        return (survived, -float(np.mean((trial.actions - teacher) ** 2)))

    return np.asarray(max(trials, key=score).actions, dtype=float)


def initial_state_for(latent_space, mass: float, *, env: LiftEnvironment) -> np.ndarray:
    """State ``(d_s,)`` before the first action: what ``env``'s sensors read at its reset with
    ``mass`` kg held."""
    obs = env.reset(float(mass))
    z = np.asarray(latent_space.encode(np.asarray(obs.joint_angles)), dtype=float)
    return np.concatenate([z, [float(obs.cop), float(obs.pitch_rate)]])


def plan_for_mass(
    mass: float,
    teacher: np.ndarray,
    latent_space,
    *,
    key: jax.Array,
    env: LiftEnvironment,
    config: PlannerConfig | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    accept: Callable[[TrialRecord], bool] | None = None,
    balance: BalanceEstimate | None = None,
) -> PlanningResult:
    """Plan a stable imitative action sequence for one object mass (section II-C).

    Args:
        mass: object mass in kg (the task parameter theta), as ``env`` accepts it.
        teacher: ``(T, d_a)`` teacher path e_{1:T} in the latent posture space.
        latent_space: ``npimitate.models.posture.LatentSpace`` (encode/decode).
        key: the JAX PRNG key of exploration (through ``numpy_generator``) and inference; the
            same key gives the same result.
        env: the robot and its task (``npimitate.inference.environment.LiftEnvironment``,
            ``npimitate.sim.environment.SimulatedLift`` in MuJoCo): every trial's rollouts run
            there as one batch, from its start pose.
        config: ``PlannerConfig`` (default ``PlannerConfig()``).
        progress: ``progress(step, done, total)`` (``npimitate.progress`` protocol); ``step``
            names the mass, trial and stage, ``done`` counts stages over ``4 * max_trials``.
        accept: a further test an executed plan that stood must pass to end the search, such as
            "it did the demonstrated lift" (``npimitate.experiment.lift_criterion.lift_test``);
            ``None``: standing is enough. When no plan passes it within the budget, the result is
            the last plan that stood (``stable``, reason "stable, not accepted").
        balance: where the latent space has a lean axis (``LatentSpace.added_axes``), the lean
            prior: a ``BalanceEstimate`` learned before (``learn_balance`` at this mass, which
            ``plan_until_lift`` shares between its planning runs), or None to learn it here from
            ``config.balance_phases`` static holds (none: the teacher's own lean). The teacher
            path's lean coordinate becomes its ``lean_path``, the prior mean of the plan's lean.
    """
    config = config or PlannerConfig()
    teacher = np.asarray(teacher, dtype=float)
    if teacher.ndim != 2:
        raise ValueError(f"teacher must have shape (T, d_a), got {teacher.shape}")
    mass = env.check_task(mass)
    start = time.perf_counter()
    callback = progress or (lambda step, done, total: None)
    total = len(STAGES) * config.max_trials

    def report(trial_number: int, stage: str, detail: str = "") -> None:
        done = (trial_number - 1) * len(STAGES) + STAGES.index(stage)
        label = f"plan {mass:g} kg: trial {trial_number}/{config.max_trials} {stage} {detail}"
        callback(label.strip(), done, total)

    key, explore_key = jax.random.split(key)
    lean_dims = int(latent_space.added_axes)
    if lean_dims and balance is None and config.balance_phases:
        callback(f"plan {mass:g} kg: learning where the robot balances "
                 f"({config.balance_settings().holds} static holds)", 0, total)  # fmt: skip
        balance = learn_balance(
            latent_space, teacher, mass, key=jax.random.fold_in(explore_key, 1),
            env=env, settings=config.balance_settings(),
        )  # fmt: skip
    if lean_dims and balance is not None:
        teacher = with_lean(teacher, balance)
    rng = numpy_generator(explore_key)
    scale = latent_scales(teacher, config, lean_dims)
    still = lean_axes(teacher, lean_dims)  # a lean: explored slowly, faded in
    correlation = np.where(
        still, config.lean_correlation_steps, config.explore_correlation_steps
    )
    initial_state = initial_state_for(latent_space, mass, env=env)

    pool = TransitionPool()
    trials: list[TrialRecord] = []
    nan_like = np.full((teacher.shape[0], len(initial_state)), np.nan)

    def record(kind, actions, result, row, predicted=(nan_like, nan_like), fit=None):
        states = observed_states(latent_space, result, row)
        failed, fail_step = bool(result.failed[row]), int(result.fail_step[row])
        if not np.all(np.isfinite(states)):  # a diverged simulation is a failed trial
            failed = True
            fail_step = fail_step if fail_step >= 0 else valid_steps(True, -1, states)
        trial = TrialRecord(
            index=len(trials), kind=kind, actions=np.asarray(actions), states=states,
            joint_angles=np.asarray(result.joint_angles[row]), failed=failed,
            fail_step=fail_step, predicted_mean=predicted[0], predicted_var=predicted[1],
            map_converged=None if fit is None else fit.converged,
            map_steps=0 if fit is None else fit.steps,
        )  # fmt: skip
        trials.append(trial)
        steps = valid_steps(failed, fail_step, states)
        pool.add(*transitions(initial_state, trial.actions, states, steps), batch=len(trials))
        return trial

    plan = teacher.copy()
    hyper = None
    dynamics = None
    stable, reason = False, "trial budget spent"

    def settle(trial: TrialRecord) -> bool:
        """Whether an executed plan ends the search; a plan that stood is kept as the result."""
        nonlocal stable, reason
        if trial.failed:
            return False
        passed = accept is None or bool(accept(trial))
        stable, reason = True, "stable" if passed else "stable, not accepted"
        return passed

    for trial_number in range(1, config.max_trials + 1):
        elapsed = time.perf_counter() - start
        if trial_number > 1 and config.time_limit_s is not None and elapsed > config.time_limit_s:
            reason = "stable, not accepted (time limit)" if stable else "time limit"
            break
        report(trial_number, "explore", f"({config.explore_rollouts} rollouts)")
        explored = explore_around(
            best_actions(trials, teacher, plan), rng, config.explore_rollouts,
            config.explore_scale * scale, correlation_steps=correlation,
            ramp_steps=np.where(still, config.lean_ramp_steps, 0.0),
        )  # fmt: skip
        result = rollout_latent_actions(latent_space, explored, mass, env=env)
        for row in range(len(explored)):
            record("explore", explored[row], result, row)

        if len(pool) < config.inducing_size:
            # the robot fails (almost) at once: too little to learn from, so execute the current
            # plan as a failed trial and explore again
            report(trial_number, "execute", "(too little data to fit the dynamics)")
            executed = rollout_latent_actions(latent_space, plan[None], mass, env=env)
            trial = record("plan", plan, executed, 0)
            if settle(trial):
                break
            continue
        report(trial_number, "fit", f"({len(pool)} transitions)")
        key, fit_key, plan_key, pred_key = jax.random.split(key, 4)
        inputs, deltas = pool.sample(rng, config.train_size)
        dynamics, hyper = fit_sensor_dynamics(
            inputs, deltas, fit_key, inducing_size=config.inducing_size,
            hyper_size=config.hyper_size,
            restarts=config.dynamics_restarts, num_steps=config.dynamics_steps,
            learning_rate=config.dynamics_learning_rate, init_values=hyper,
            **config.dynamics_priors(),
        )  # fmt: skip

        report(trial_number, "plan")
        fit = infer_plan(
            teacher, initial_state, dynamics, plan_key, config=config,
            init_plan=best_actions(trials, teacher, plan), lean_dims=lean_dims,
        )  # fmt: skip
        plan = fit.plan
        predicted = predict_plan(dynamics, initial_state, plan, pred_key, config.predictive_paths)

        report(trial_number, "execute")
        executed = rollout_latent_actions(latent_space, plan[None], mass, env=env)
        trial = record("plan", plan, executed, 0, predicted, fit)
        if settle(trial):
            break

    last = final_plan_trial(trials, stable)
    if last is not None:
        plan = last.actions
    result = PlanningResult(
        mass_kg=float(mass), stable=stable, reason=reason,
        plan=plan,
        history_states=nan_like if last is None else last.states,
        teacher=teacher, initial_state=initial_state, trials=tuple(trials), dynamics=dynamics,
        posterior=None, seconds=0.0, config=config, lean_dims=lean_dims, balance=balance,
    )  # fmt: skip
    posterior = None
    if stable and dynamics is not None and config.plan_posterior:
        callback(f"plan {mass:g} kg: plan posterior (low-rank SVI)", total - 1, total)
        posterior = plan_posterior(result, jax.random.split(key)[1])
    callback(f"plan {mass:g} kg: {reason}", total, total)
    return dataclasses.replace(
        result, posterior=posterior, seconds=time.perf_counter() - start
    )


def plan_posterior(result: PlanningResult, key: jax.Array, **settings) -> PlanPosterior:
    """The posterior over a stable ``result``'s plan: ``fit_plan_posterior`` of the planning DBN
    whose MAP the plan is (``result.config.plan_model``), on the result's last dynamics, started
    at the plan (and, for the state-space DBN, at the plan's mean rollout). ``settings`` override
    ``fit_plan_posterior``'s arguments from the config (``rank``, ``num_steps``, ``num_draws``,
    ``check_scale``, ``guide``...). The diagnostics add ``model_gain_log10``
    (``rollout_gain``)."""
    config, dynamics = result.config, result.dynamics
    if dynamics is None:
        raise ValueError("plan_posterior: the result has no fitted dynamics (nothing was planned)")
    teacher = jnp.asarray(result.teacher)
    s0, plan = jnp.asarray(result.initial_state), jnp.asarray(result.plan)
    dbn = PLAN_MODELS[config.plan_model]
    at_plan = {"actions": plan}
    if dbn is state_space_dbn:
        at_plan["states"] = rollout_mean(dynamics, s0, plan)[0]
    arguments = dict(
        init_values=at_plan, rank=config.posterior_rank, num_steps=config.posterior_steps,
        num_draws=config.posterior_draws, check_scale=config.posterior_check_scale,
    )  # fmt: skip
    posterior = fit_plan_posterior(
        dbn, key, teacher, s0, dynamics, **{**arguments, **settings},
        **dbn_kwargs(config, result.teacher, result.lean_dims),
    )  # fmt: skip
    gain = np.asarray(rollout_gain(dynamics, s0, plan))
    diagnostics = {**posterior.diagnostics, "model_gain_log10": float(np.sum(np.log10(gain)))}
    return dataclasses.replace(posterior, diagnostics=diagnostics)
