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
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import optax
from numpyro import handlers

from npimitate.inference.exploration import explore_around, rollout_latent_actions
from npimitate.inference.svi import PlanPosterior, fit_plan_posterior
from npimitate.models.dbn import planning_dbn, rollout_gain, rollout_mean, sample_paths
from npimitate.models.dynamics import (
    STATE_NAMES,
    SensorDynamics,
    affine_mean,
    condition_sensor_dynamics,
    dynamics_kernel,
    linear_prior_mean,
    sensor_dynamics_model,
)

# z (2) + cop + pitch rate; the constrained entries of the state.
COP, PITCH_RATE = STATE_NAMES.index("cop"), STATE_NAMES.index("pitch_rate")
DYNAMICS_PRIOR_MEANS = ("zero", "linear")
"""Prior means of the sensor-dynamics GP (``PlannerConfig.dynamics_prior_mean``)."""
# two-sided 90 % interval of a Gaussian
_Z90 = 1.6448536269514722


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Settings of ``plan_for_mass``; latent scales are fractions of the teacher path's std.

    Attributes:
        max_trials: budget of executed plans.
        explore_rollouts: exploration rollouts around the current plan before each plan.
        explore_scale: perturbation std per latent dim, as a fraction of the teacher path's std.
        explore_correlation_steps: time correlation of perturbations (control steps).
        explore_ramp_steps: the perturbations fade in over this many control steps from the
            start, so no exploration rollout (and no plan started from one) jumps off the start
            posture; 0 (the default): no ramp. 16 removes the jump of 0.13-0.30 latent units that
            the plans of seed 0 make at their first step, but that run's policy then lifted
            0-0.25 and 0.4-0.5 kg instead of 0-0.5 kg (docs/results.md), so it is not the default.
        train_size: fixed number of transitions the GP is conditioned on (subsampled / repeated).
        inducing_size: fixed number of inducing inputs of the sparse GP.
        hyper_size: the first ``hyper_size`` of the training set fit the hyperparameters (MAP
            cost grows as ``hyper_size * inducing_size^2`` per step).
        sigma_e: imitation prior scale, fraction of the teacher path's std (eq. 3's prior).
        sigma_cop, sigma_gyro: constraint likelihood scales on COP and pitch rate (rad/s).
        sigma_final: extra objective "final pose near e_T" (fraction of teacher std); None: off.
        sigma_smooth: smoothness objective, per-step change of the plan's departure from the
            teacher (fraction of teacher std); None: off (eq. 3 alone).
        dynamics_kernel: kernel of the sensor-dynamics GP, a key of
            ``npimitate.models.dynamics.DYNAMICS_KERNELS`` (``"se"``, ``"matern32"``, ...).
        dynamics_prior_mean: the dynamics GP's prior mean, ``"zero"`` (the paper's) or
            ``"linear"``: an affine map of state and action fitted by least squares, which the GP
            corrects (``npimitate.models.dynamics.linear_prior_mean``).
        dynamics_lengthscale_prior, dynamics_variance_prior, dynamics_noise_prior: ``(loc,
            scale)`` of the LogNormal priors of its (standardised) length scales, signal
            variances and noise variances.
        dynamics_restarts, dynamics_steps, dynamics_learning_rate: hyperparameter MAP; each
            trial after the first starts its first restart at the previous MAP (same shapes, so
            the compiled program is reused).
        map_restarts, map_steps, map_learning_rate: plan MAP (AutoDelta).
        plan_basis_steps: the MAP searches plans whose departure from the teacher is a sum of
            smooth bumps ``plan_basis_steps`` control steps apart (``plan_basis``), so it cannot
            put a jump between neighbouring steps that the servos could not follow and a policy
            learned from the plan could not reproduce; the objective is the DBN's, unchanged.
            ``None``: every a_t is searched freely.
        posterior_rank, posterior_steps, posterior_draws: low-rank SVI of the final plan. The
            width needs many constant-size Adam steps to settle: on seed 0, 300 steps left the
            two starts' widths a factor 2.5 apart for the full 0.5 kg plan, 3000 brought them
            within 1 % (quick 0 kg plan: 1.27 at 300, 1.02 at 1000).
        posterior_check_scale: the posterior is fitted a second time from a starting width this
            many times larger, and called converged only if both fits level off at the same
            width (``fit_plan_posterior(check_scale=...)``; both fits, and every plan's, share one
            compiled program, so the check costs a second or two); None: one fit, unchecked.
        predictive_paths: Monte Carlo paths of the model's prediction for an executed plan.
        time_limit_s: wall-time bound; the loop stops with "no stable plan" past it.
    """

    max_trials: int = 10
    explore_rollouts: int = 8
    # Broad, slowly varying exploration: near the robot's load limit the stable motions are
    # offsets of the teacher path by about half its spread (e.g. drawing the object in), which
    # small, fast perturbations never reach.
    explore_scale: float = 0.5
    explore_correlation_steps: float = 60.0
    explore_ramp_steps: float = 0.0
    train_size: int = 800
    inducing_size: int = 64
    hyper_size: int = 200
    sigma_e: float = 0.3
    sigma_cop: float = 0.02
    sigma_gyro: float = 0.05
    sigma_final: float | None = 0.05
    sigma_smooth: float | None = 0.05
    dynamics_kernel: str = "se"
    dynamics_prior_mean: str = "zero"
    dynamics_lengthscale_prior: tuple[float, float] = (0.0, 1.0)
    dynamics_variance_prior: tuple[float, float] = (0.0, 1.0)
    dynamics_noise_prior: tuple[float, float] = (-3.0, 1.5)
    dynamics_restarts: int = 1
    dynamics_steps: int = 120
    dynamics_learning_rate: float = 0.05
    map_restarts: int = 2
    # The MAP starts from the best motion executed so far; steps x learning rate (Adam moves each
    # coordinate by at most about the learning rate per step) bounds how far it may move from it,
    # a trust region: a MAP free to go further follows the learned model into regions it has
    # never seen, and the executed plan falls where the exploration did not.
    map_steps: int = 200
    map_learning_rate: float = 0.002
    plan_basis_steps: float | None = 6.0
    posterior_rank: int = 4
    posterior_steps: int = 3000
    posterior_draws: int = 100
    posterior_check_scale: float | None = 5.0
    predictive_paths: int = 64
    time_limit_s: float | None = 240.0

    def __post_init__(self) -> None:
        positive_ints = (
            "max_trials", "explore_rollouts", "train_size", "inducing_size", "hyper_size",
            "dynamics_restarts",
            "dynamics_steps", "map_restarts", "map_steps", "posterior_rank", "posterior_steps",
            "posterior_draws", "predictive_paths",
        )  # fmt: skip
        for name in positive_ints:
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"PlannerConfig.{name} must be an integer >= 1, got {value!r}")
        positive = ("explore_scale", "explore_correlation_steps", "sigma_e", "sigma_cop",
                    "sigma_gyro", "dynamics_learning_rate", "map_learning_rate")  # fmt: skip
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"PlannerConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if not self.explore_ramp_steps >= 0:
            raise ValueError(
                f"PlannerConfig.explore_ramp_steps must be >= 0, got {self.explore_ramp_steps!r}"
            )
        for name in ("sigma_final", "sigma_smooth", "plan_basis_steps", "posterior_check_scale"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"PlannerConfig.{name} must be > 0 or None, got {value!r}")
        dynamics_kernel(self.dynamics_kernel)  # names the choices when unknown
        if self.dynamics_prior_mean not in DYNAMICS_PRIOR_MEANS:
            raise ValueError(
                f"PlannerConfig.dynamics_prior_mean must be one of {DYNAMICS_PRIOR_MEANS}, "
                f"got {self.dynamics_prior_mean!r}"
            )
        for name in ("dynamics_lengthscale_prior", "dynamics_variance_prior",
                     "dynamics_noise_prior"):  # fmt: skip
            loc_scale = getattr(self, name)
            if len(loc_scale) != 2 or not loc_scale[1] > 0:
                raise ValueError(
                    f"PlannerConfig.{name} must be (loc, scale > 0) of a LogNormal, "
                    f"got {loc_scale!r}"
                )
        if not self.inducing_size <= self.hyper_size <= self.train_size:
            raise ValueError(
                "PlannerConfig needs inducing_size <= hyper_size <= train_size, got "
                f"{self.inducing_size}, {self.hyper_size}, {self.train_size}"
            )

    @classmethod
    def quick(cls, **overrides) -> PlannerConfig:
        """A small configuration for smoke runs, CI notebooks and ``--quick``; keyword arguments
        override single settings (e.g. ``dynamics_kernel="matern52"``)."""
        settings = dict(
            max_trials=6, explore_rollouts=4, train_size=400, inducing_size=48, hyper_size=150,
            dynamics_steps=80, map_restarts=1,
            posterior_steps=1000, posterior_draws=40, predictive_paths=32, time_limit_s=None,
        )  # fmt: skip
        return cls(**{**settings, **overrides})

    def dynamics_priors(self) -> dict:
        """The dynamics GP's ``kernel`` and prior keyword arguments of ``sensor_dynamics_model``."""
        return {
            "kernel": self.dynamics_kernel,
            "lengthscale_prior": dist.LogNormal(*self.dynamics_lengthscale_prior),
            "variance_prior": dist.LogNormal(*self.dynamics_variance_prior),
            "noise_prior": dist.LogNormal(*self.dynamics_noise_prior),
            "prior_mean": self.dynamics_prior_mean,
        }


STAGES = ("explore", "fit", "plan", "execute")
"""The stages of one trial, reported as progress ``done`` counts (four per trial)."""


@dataclasses.dataclass(frozen=True)
class TrialRecord:
    """One rollout. ``kind`` is "explore" or "plan"; arrays over the T control steps.

    Attributes:
        actions: ``(T, d_a)`` latent actions; states: ``(T, d_s)`` observed (z1, z2, cop, pitch);
        joint_angles: ``(T, 25)``; failed, fail_step (-1 if none);
        predicted_mean, predicted_var: ``(T, d_s)`` the model's prediction for this action
            sequence (NaN for exploration rollouts).
    """

    index: int
    kind: str
    actions: np.ndarray
    states: np.ndarray
    joint_angles: np.ndarray
    failed: bool
    fail_step: int
    predicted_mean: np.ndarray
    predicted_var: np.ndarray


@dataclasses.dataclass(frozen=True)
class PlanningResult:
    """Outcome of ``plan_for_mass``.

    Attributes:
        mass_kg, stable, reason ("stable", "trial budget spent", "time limit", or, with an
            ``accept`` test that no standing plan passed, "stable, not accepted").
        plan: ``(T, d_a)`` the last executed plan; when ``stable``, the last one that stood.
        history_states: ``(T, d_s)`` observed states of that execution; H = (plan, history_states).
        teacher: ``(T, d_a)``; initial_state: ``(d_s,)``.
        trials: every rollout in order; ``plan_trials`` counts executed plans.
        dynamics: the last fitted ``SensorDynamics``; posterior: ``PlanPosterior`` or None.
        seconds: wall time.
    """

    mass_kg: float
    stable: bool
    reason: str
    plan: np.ndarray
    history_states: np.ndarray
    teacher: np.ndarray
    initial_state: np.ndarray
    trials: tuple[TrialRecord, ...]
    dynamics: SensorDynamics | None
    posterior: PlanPosterior | None
    seconds: float
    config: PlannerConfig

    @property
    def plan_trials(self) -> int:
        return sum(t.kind == "plan" for t in self.trials)

    @property
    def final_trial(self) -> TrialRecord:
        """The executed plan the result stands for: the last that stood when ``stable``, else the
        last executed."""
        return final_plan_trial(self.trials, self.stable)

    def metrics(self) -> dict:
        """The summary written to ``plan.json`` (see ``npimitate plan``)."""
        final = self.final_trial
        steps = final.fail_step if final.failed and final.fail_step >= 0 else len(final.states)
        steps = max(steps, 1)  # a trial failing at step 0 still has its first observation
        observed = final.states[:steps]
        d_a = self.teacher.shape[1]
        rmse = float(np.sqrt(np.mean((observed[:, :d_a] - self.teacher[:steps]) ** 2)))
        return {
            "mass_kg": float(self.mass_kg),
            "stable": bool(self.stable),
            "trials": int(self.plan_trials),
            "exploration_rollouts": int(sum(t.kind == "explore" for t in self.trials)),
            "seconds": float(self.seconds),
            "latent_rmse_to_teacher": rmse,
            "mean_abs_cop": float(np.mean(np.abs(observed[:, COP]))),
            "mean_abs_gyro": float(np.mean(np.abs(observed[:, PITCH_RATE]))),
            "ppc_coverage_90": predictive_coverage(final, COP),
            "ppc_cop_bias_sd": predictive_bias(final, COP),
            # the low-rank SVI posterior: has its ELBO levelled off, and how ill-conditioned is
            # it (log10 of the learned model's amplification of a state error over the plan)
            "posterior": None if self.posterior is None else dict(self.posterior.diagnostics),
        }


def _predicted_and_observed(trial: TrialRecord, index: int):
    """``(observed, mean, sd)`` of state entry ``index`` over the trial's valid steps, or
    ``None`` where there is no prediction (exploration rollouts, a failure at step 0)."""
    steps = trial.fail_step if trial.failed and trial.fail_step >= 0 else len(trial.states)
    mean = trial.predicted_mean[:steps, index]
    if steps == 0 or not np.all(np.isfinite(mean)):
        return None
    return trial.states[:steps, index], mean, np.sqrt(trial.predicted_var[:steps, index])


def predictive_coverage(trial: TrialRecord, index: int = COP) -> float:
    """Share of (valid) time steps whose observed value lies in the model's 90 % band."""
    pieces = _predicted_and_observed(trial, index)
    if pieces is None:
        return float("nan")
    obs, mean, sd = pieces
    return float(np.mean(np.abs(obs - mean) <= _Z90 * sd))


def predictive_bias(trial: TrialRecord, index: int = COP) -> float:
    """Mean of (observed - predicted) over the valid steps, in units of the band's RMS standard
    deviation: 0 for an unbiased prediction, whatever its width.

    A plan is the MAP of the model's own prediction, so where the model is wrong it is wrong in
    the plan's favour (the optimiser's curse): a positive COP bias says the executed plan leaned
    further towards the toes than the model that chose it predicted, and it explains a coverage
    below 90 % that no widening of the noise would fix.
    """
    pieces = _predicted_and_observed(trial, index)
    if pieces is None:
        return float("nan")
    obs, mean, sd = pieces
    return float(np.mean(obs - mean) / np.sqrt(np.mean(sd**2)))


# -- data ---------------------------------------------------------------------------------------


def observed_states(latent_space, result, row: int) -> np.ndarray:
    """States ``(T, d_s)`` = (encode(joint angles), cop, pitch rate) of one rollout row."""
    z = np.asarray(latent_space.encode(result.joint_angles[row]), dtype=float)
    return np.column_stack([z, result.cop[row], result.pitch_rate[row]])


def valid_steps(failed: bool, fail_step: int, states: np.ndarray) -> int:
    """Number of leading rows of a rollout usable as data (before failure and non-finite rows)."""
    steps = len(states)
    if failed and fail_step >= 0:
        steps = min(steps, fail_step)
    bad = ~np.all(np.isfinite(states[:steps]), axis=1)
    return int(np.argmax(bad)) if bad.any() else steps


def transitions(initial_state, actions, states, steps):
    """Training pairs from one rollout: inputs ``(k, d_s + d_a)`` and deltas ``(k, d_s)``."""
    previous = np.vstack([initial_state[None], states[:-1]])
    inputs = np.hstack([previous, actions])[:steps]
    deltas = (states - previous)[:steps]
    return inputs, deltas


class _Pool:
    """All transitions observed so far, subsampled to a fixed training-set size."""

    def __init__(self) -> None:
        self.inputs: list[np.ndarray] = []
        self.deltas: list[np.ndarray] = []
        self.batch: list[np.ndarray] = []

    def add(self, inputs, deltas, batch: int) -> None:
        if len(inputs):
            self.inputs.append(inputs)
            self.deltas.append(deltas)
            self.batch.append(np.full(len(inputs), batch))

    def __len__(self) -> int:
        return sum(len(x) for x in self.inputs)

    def sample(self, rng: np.random.Generator, size: int):
        """``size`` rows; the newest batch gets up to half the set since the plan moves there."""
        inputs, deltas = np.vstack(self.inputs), np.vstack(self.deltas)
        batch = np.concatenate(self.batch)
        newest = np.flatnonzero(batch == batch.max())
        older = np.flatnonzero(batch != batch.max())
        take_new = rng.permutation(newest)[: max(size // 2, size - len(older))]
        take_old = rng.permutation(older)[: size - len(take_new)]
        index = np.concatenate([take_new, take_old])
        if len(index) < size:  # too little data yet: repeat rows to keep the shape fixed
            index = np.concatenate([index, rng.choice(index, size - len(index))])
        index = rng.permutation(index)  # any leading block is a fair sample (hyperparameter fit)
        return inputs[index], deltas[index]


# -- the steps of the loop ------------------------------------------------------------------------


@functools.cache
def _adam(learning_rate: float) -> optax.GradientTransformation:
    # map_estimate caches its compiled program per optimiser object: reuse one per step size
    return optax.adam(learning_rate)


_condition = jax.jit(condition_sensor_dynamics, static_argnames="kernel")
_linear_mean = jax.jit(linear_prior_mean)


def fit_sensor_dynamics(
    inputs: np.ndarray,
    deltas: np.ndarray,
    rng_key: jax.Array,
    *,
    inducing_size: int,
    hyper_size: int | None = None,
    restarts: int = 2,
    num_steps: int = 300,
    learning_rate: float = 0.05,
    init_values: dict | None = None,
    kernel: str = "se",
    prior_mean: str = "zero",
    **priors,
) -> tuple[SensorDynamics, dict]:
    """MAP hyperparameters of the sparse GP on ``inputs (n, d_x)``, ``deltas (n, d_s)``; condition.

    The hyperparameters are fitted on the first ``hyper_size`` rows (default all; pass shuffled
    data), with the inducing inputs drawn among them; the model is conditioned on all ``n`` rows.
    ``kernel`` and ``priors`` (``lengthscale_prior``, ``variance_prior``, ``noise_prior``) go to
    ``sensor_dynamics_model``. ``prior_mean``: ``"zero"`` or ``"linear"``
    (``npimitate.models.dynamics.linear_prior_mean``, fitted on all rows; the hyperparameters are
    then fitted to what it leaves). Returns the conditioned model and the MAP hyperparameters (for
    warm starts).
    """
    from npimitate.inference.map import map_estimate

    inputs, deltas = np.asarray(inputs, float), np.asarray(deltas, float)
    x_mean, x_scale = inputs.mean(0), np.maximum(inputs.std(0), 1e-6)
    y_mean, y_scale = deltas.mean(0), np.maximum(deltas.std(0), 1e-6)
    x = (inputs - x_mean) / x_scale
    y = (deltas - y_mean) / y_scale
    if prior_mean not in DYNAMICS_PRIOR_MEANS:
        raise ValueError(f"prior_mean: expected one of {DYNAMICS_PRIOR_MEANS}, got {prior_mean!r}")
    mean_weights = None
    if prior_mean == "linear":
        mean_weights = _linear_mean(jnp.asarray(x), jnp.asarray(y))
        y = y - np.asarray(affine_mean(jnp.asarray(x), mean_weights))
    pick_key, fit_key = jax.random.split(rng_key)
    hyper_size = len(x) if hyper_size is None else hyper_size
    if not inducing_size <= hyper_size <= len(x):
        raise ValueError(
            f"need inducing_size <= hyper_size <= n, got {inducing_size}, {hyper_size}, {len(x)}"
        )
    inducing_index = np.asarray(
        jax.random.choice(pick_key, hyper_size, (inducing_size,), replace=False)
    )
    inducing = x[inducing_index]
    fit = map_estimate(
        sensor_dynamics_model,
        fit_key,
        jnp.asarray(x[:hyper_size]),
        jnp.asarray(inducing),
        jnp.asarray(y[:hyper_size]),
        restarts=restarts,
        num_steps=num_steps,
        optimizer=_adam(float(learning_rate)),
        init_values=init_values,
        kernel=kernel,
        **priors,
    )
    hyper = {k: jnp.asarray(fit.params[k]) for k in ("variance", "lengthscale", "noise")}
    dynamics = _condition(
        jnp.asarray(inputs), jnp.asarray(deltas), jnp.asarray(inducing_index), **hyper,
        x_mean=x_mean, x_scale=x_scale, y_mean=y_mean, y_scale=y_scale,
        mean_weights=mean_weights, kernel=kernel,
    )  # fmt: skip
    return dynamics, hyper


def dbn_kwargs(config: PlannerConfig, teacher_std: np.ndarray) -> dict:
    """Keyword arguments of ``planning_dbn`` for a configuration (latent scales made absolute)."""
    final = None if config.sigma_final is None else config.sigma_final * teacher_std
    smooth = None if config.sigma_smooth is None else config.sigma_smooth * teacher_std
    return {
        "sigma_e": jnp.asarray(config.sigma_e * teacher_std),
        "sigma_c": jnp.asarray([config.sigma_cop, config.sigma_gyro]),
        "constrained": (COP, PITCH_RATE),
        "sigma_final": None if final is None else jnp.asarray(final),
        "sigma_smooth": None if smooth is None else jnp.asarray(smooth),
    }


def plan_basis(steps: int, spacing: float) -> np.ndarray:
    """``(steps, K)`` smooth bumps for a plan's departure from the teacher: Gaussians of width
    ``spacing`` with centres ``spacing`` steps apart (both ends included), normalised to sum to 1
    at every step, so a departure ``basis @ w`` is a smooth blend of the ``w`` and never larger
    than the largest of them (the MAP's trust region is the same as without the basis)."""
    if steps < 2 or not spacing > 0:
        raise ValueError(f"plan_basis needs steps >= 2 and spacing > 0, got {steps}, {spacing}")
    centres = np.linspace(0.0, steps - 1.0, int(np.ceil((steps - 1) / spacing)) + 1)
    t = np.arange(steps, dtype=float)[:, None]
    bumps = np.exp(-0.5 * ((t - centres[None, :]) / spacing) ** 2)
    return bumps / bumps.sum(axis=1, keepdims=True)


def smooth_plan_dbn(teacher, initial_state, transition, *, basis, **dbn_kwargs) -> None:
    """``planning_dbn`` searched over smooth plans: ``actions = teacher + basis @ weights``.

    The log joint is the planning DBN's at those actions, nothing added: the site
    ``departure_weights (K, d_a)`` carries no prior of its own (its placeholder Normal, which
    the MAP driver needs to draw a site, is cancelled by a factor), and ``actions`` is fixed to
    the plan it makes, so the imitation prior, the constraints and every extra objective score
    it as they score any plan.
    """
    shape = (basis.shape[1], teacher.shape[1])
    placeholder = dist.Normal(jnp.zeros(shape), 1.0).to_event(2)
    weights = numpyro.sample("departure_weights", placeholder)
    numpyro.factor("departure_weights_flat", -placeholder.log_prob(weights))
    actions = teacher + basis @ weights
    numpyro.deterministic("plan", actions)
    with handlers.condition(data={"actions": actions}):
        planning_dbn(teacher, initial_state, transition, **dbn_kwargs)


def infer_plan(
    teacher, initial_state, dynamics, rng_key, *, config: PlannerConfig, init_plan, teacher_std
) -> np.ndarray:
    """MAP plan ``(T, d_a)`` of the planning DBN (eq. 3), started at ``init_plan`` (projected onto
    the smooth plans of ``plan_basis`` when ``config.plan_basis_steps`` is set)."""
    from npimitate.inference.map import map_estimate

    teacher = np.asarray(teacher, dtype=float)
    common = dict(
        restarts=config.map_restarts,
        num_steps=config.map_steps,
        optimizer=_adam(float(config.map_learning_rate)),
        **dbn_kwargs(config, teacher_std),
    )
    if config.plan_basis_steps is None:
        fit = map_estimate(
            planning_dbn, rng_key, jnp.asarray(teacher), jnp.asarray(initial_state), dynamics,
            init_values={"actions": jnp.asarray(init_plan)}, **common,
        )  # fmt: skip
        return np.asarray(fit.params["actions"])
    basis = plan_basis(len(teacher), config.plan_basis_steps)
    start = np.linalg.lstsq(basis, np.asarray(init_plan) - teacher, rcond=None)[0]
    fit = map_estimate(
        smooth_plan_dbn, rng_key, jnp.asarray(teacher), jnp.asarray(initial_state), dynamics,
        basis=jnp.asarray(basis), init_values={"departure_weights": jnp.asarray(start)}, **common,
    )  # fmt: skip
    return np.asarray(fit.deterministic["plan"])


@jax.jit
def _predict(dynamics, initial_state, actions, rng_key, paths_template):
    paths = sample_paths(dynamics, initial_state, actions, rng_key, paths_template.shape[0])
    mean, _ = rollout_mean(dynamics, initial_state, actions)
    return mean, jnp.var(paths, axis=0)


def predict_plan(dynamics, initial_state, actions, rng_key, num_paths: int):
    """Model prediction ``(mean (T, d_s), var (T, d_s))`` for executing ``actions (T, d_a)``.

    The mean is the propagated mean (what the DBN optimised); the variance comes from Monte Carlo
    paths that carry each step's predictive uncertainty forward.
    """
    mean, var = _predict(
        dynamics, jnp.asarray(initial_state), jnp.asarray(actions), rng_key, jnp.zeros(num_paths)
    )
    return np.asarray(mean), np.asarray(var)


# -- the loop -----------------------------------------------------------------------------------


def best_actions(trials, teacher: np.ndarray, fallback: np.ndarray,
                 task_gap: Callable[[TrialRecord], float] | None = None) -> np.ndarray:  # fmt: skip
    """The actions ``(T, d_a)`` of the trial that stayed up longest; among those that stood, the
    one nearest the task (``task_gap``, counted as 1 for every trial that does it), then the one
    nearest the teacher.

    Exploration and the MAP plan start from it: the constrained exploration of the paper's
    lineage searches around the best motion found so far, and a MAP started there refines a
    motion the robot is known to survive instead of one the model has only imagined. Without a
    ``task_gap`` (the default), "best" is "nearest the teacher"; with one, a motion that stands
    and nearly does the task is preferred to one that stands by doing too little of it, which
    measured no better (``plan_for_mass``).
    """
    if not trials:
        return fallback
    horizon = len(teacher)

    def score(trial):
        survived = trial.fail_step if trial.failed and trial.fail_step >= 0 else horizon
        stood = not trial.failed
        gap = max(float(task_gap(trial)), 1.0) if task_gap is not None and stood else 1.0
        return (survived, -gap, -float(np.mean((trial.actions - teacher) ** 2)))

    return np.asarray(max(trials, key=score).actions, dtype=float)


def final_plan_trial(trials, stable: bool) -> TrialRecord | None:
    """The last executed plan among ``trials`` that stood (``stable``) or the last at all."""
    plans = [t for t in trials if t.kind == "plan" and not (stable and t.failed)]
    return plans[-1] if plans else None


def initial_state_for(latent_space, mass: float, *, pose=None, servo=None) -> np.ndarray:
    """State ``(d_s,)`` before the first action: the reset observation at ``mass`` and ``pose``
    (``servo``: the robot's ``ServoProfile``, default ``COMPLIANT``)."""
    from npimitate.sim.lift_task import LiftTask
    from npimitate.sim.robot import COMPLIANT

    obs = LiftTask(servo=servo or COMPLIANT).reset(float(mass), pose)
    z = np.asarray(latent_space.encode(np.asarray(obs.joint_angles)), dtype=float)
    return np.concatenate([z, [float(obs.cop), float(obs.pitch_rate)]])


def plan_for_mass(
    mass: float,
    teacher: np.ndarray,
    latent_space,
    *,
    seed: int = 0,
    config: PlannerConfig | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    nthread: int | None = None,
    pose: np.ndarray | None = None,
    accept: Callable[[TrialRecord], bool] | None = None,
    task_gap: Callable[[TrialRecord], float] | None = None,
    servo=None,
) -> PlanningResult:
    """Plan a stable imitative action sequence for one object mass (section II-C).

    Args:
        mass: object mass in kg (the task parameter theta), >= 0.
        teacher: ``(T, d_a)`` teacher path e_{1:T} in the latent posture space.
        latent_space: ``npimitate.models.posture.LatentSpace`` (encode/decode).
        seed: seeds exploration (NumPy) and inference (JAX); the same seed gives the same result.
        config: ``PlannerConfig`` (default ``PlannerConfig()``).
        progress: ``progress(step, done, total)`` (``npimitate.progress`` protocol); ``step``
            names the mass, trial and stage, ``done`` counts stages over ``4 * max_trials``.
        nthread: simulator threads for batched rollouts.
        pose: start pose ``(25,)`` of every episode (default the simulator's ``STAND_POSE``).
        servo: the robot's ``npimitate.sim.robot.ServoProfile`` (default ``COMPLIANT``).
        accept: a further test an executed plan that stood must pass to end the search, such as
            "it did the demonstrated lift" (``npimitate.experiment.lift_test``); ``None``:
            standing is enough. When no plan passes it within the budget, the result is the
            last plan that stood (``stable``, reason "stable, not accepted").
        task_gap: how far a motion that stood is from doing the task (below 1: it does it, as
            ``npimitate.experiment.lift_gap``); exploration and each MAP then start from the
            standing motion nearest the task (``best_actions``). ``None`` (what ``npimitate
            lift`` uses): nearest the teacher. Measured on ten CMU lift runs (docs/results.md,
            "Searching for the lift instead of the teacher"), the gap found no more lifting
            1.0 kg plans, and those it found lay further from the teacher and from the 0 kg
            plan, so the policies learned from them covered 0-1.0 kg on 4 seeds instead of 7.
    """
    config = config or PlannerConfig()
    teacher = np.asarray(teacher, dtype=float)
    if teacher.ndim != 2:
        raise ValueError(f"teacher must have shape (T, d_a), got {teacher.shape}")
    if not np.isfinite(mass) or mass < 0:
        raise ValueError(f"mass must be a finite number >= 0 kg, got {mass!r}")
    start = time.perf_counter()
    callback = progress or (lambda step, done, total: None)
    total = len(STAGES) * config.max_trials

    def report(trial_number: int, stage: str, detail: str = "") -> None:
        done = (trial_number - 1) * len(STAGES) + STAGES.index(stage)
        label = f"plan {mass:g} kg: trial {trial_number}/{config.max_trials} {stage} {detail}"
        callback(label.strip(), done, total)

    rng = np.random.default_rng(seed)
    key = jax.random.PRNGKey(seed)
    teacher_std = np.maximum(teacher.std(0), 1e-3)
    initial_state = initial_state_for(latent_space, mass, pose=pose, servo=servo)

    pool = _Pool()
    trials: list[TrialRecord] = []
    nan_like = np.full((teacher.shape[0], len(STATE_NAMES)), np.nan)

    def record(kind, actions, result, row, predicted=(nan_like, nan_like)):
        states = observed_states(latent_space, result, row)
        failed, fail_step = bool(result.failed[row]), int(result.fail_step[row])
        if not np.all(np.isfinite(states)):  # a diverged simulation is a failed trial
            failed = True
            fail_step = fail_step if fail_step >= 0 else valid_steps(True, -1, states)
        trial = TrialRecord(
            index=len(trials), kind=kind, actions=np.asarray(actions), states=states,
            joint_angles=np.asarray(result.joint_angles[row]), failed=failed,
            fail_step=fail_step, predicted_mean=predicted[0], predicted_var=predicted[1],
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
            best_actions(trials, teacher, plan, task_gap), rng, config.explore_rollouts,
            config.explore_scale * teacher_std, correlation_steps=config.explore_correlation_steps,
            ramp_steps=config.explore_ramp_steps,
        )  # fmt: skip
        result = rollout_latent_actions(
            latent_space, explored, mass, nthread=nthread, pose=pose, servo=servo
        )
        for row in range(len(explored)):
            record("explore", explored[row], result, row)

        if len(pool) < config.inducing_size:
            # the robot fails (almost) at once: too little to learn from, so execute the current
            # plan as a failed trial and explore again
            report(trial_number, "execute", "(too little data to fit the dynamics)")
            executed = rollout_latent_actions(
                latent_space, plan[None], mass, nthread=nthread, pose=pose, servo=servo
            )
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
        plan = infer_plan(
            teacher, initial_state, dynamics, plan_key, config=config,
            init_plan=best_actions(trials, teacher, plan, task_gap),
            teacher_std=teacher_std,
        )  # fmt: skip
        predicted = predict_plan(dynamics, initial_state, plan, pred_key, config.predictive_paths)

        report(trial_number, "execute")
        executed = rollout_latent_actions(
            latent_space, plan[None], mass, nthread=nthread, pose=pose, servo=servo
        )
        trial = record("plan", plan, executed, 0, predicted)
        if settle(trial):
            break

    last = final_plan_trial(trials, stable)
    if last is not None:
        plan = last.actions
    posterior = None
    if stable and dynamics is not None:
        callback(f"plan {mass:g} kg: plan posterior (low-rank SVI)", total - 1, total)
        key, post_key = jax.random.split(key)
        posterior = fit_plan_posterior(
            planning_dbn, post_key, jnp.asarray(teacher), jnp.asarray(initial_state), dynamics,
            init_values={"actions": jnp.asarray(plan)}, rank=config.posterior_rank,
            num_steps=config.posterior_steps, num_draws=config.posterior_draws,
            check_scale=config.posterior_check_scale, **dbn_kwargs(config, teacher_std),
        )  # fmt: skip
        gain = np.asarray(rollout_gain(dynamics, jnp.asarray(initial_state), jnp.asarray(plan)))
        posterior = dataclasses.replace(
            posterior,
            diagnostics={**posterior.diagnostics,
                         "model_gain_log10": float(np.sum(np.log10(gain)))},
        )  # fmt: skip
    seconds = time.perf_counter() - start
    callback(f"plan {mass:g} kg: {reason}", total, total)
    return PlanningResult(
        mass_kg=float(mass), stable=stable, reason=reason,
        plan=plan,
        history_states=nan_like if last is None else last.states,
        teacher=teacher, initial_state=initial_state, trials=tuple(trials), dynamics=dynamics,
        posterior=posterior, seconds=seconds, config=config,
    )  # fmt: skip
