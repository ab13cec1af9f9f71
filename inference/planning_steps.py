"""The steps of one planning trial (``npimitate.inference.planning.plan_for_mass``): the
transitions observed so far and their fixed-size training set, the sparse-GP sensor-dynamics fit,
the MAP plan of the planning DBN (eq. 3) and the model's prediction for it."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import optax
from numpyro import handlers
from numpyro.infer.autoguide import AutoDelta, AutoLowRankMultivariateNormal, AutoNormal

from npimitate.inference.map import map_estimate
from npimitate.inference.planner_config import (
    COP,
    DYNAMICS_PRIOR_MEANS,
    PITCH_RATE,
    PLAN_MODEL_NAMES,
    PlannerConfig,
)
from npimitate.inference.planning_result import latent_scales, posture_dims
from npimitate.models.dbn import planning_dbn, rollout_mean, sample_paths, state_space_dbn
from npimitate.models.dynamics import (
    SensorDynamics,
    affine_mean,
    condition_sensor_dynamics,
    linear_prior_mean,
    sensor_dynamics_model,
)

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


class TransitionPool:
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


# The planning DBNs by ``PlannerConfig.plan_model``.
PLAN_MODELS: dict[str, Callable] = dict(
    zip(PLAN_MODEL_NAMES, (planning_dbn, state_space_dbn), strict=True)
)


@functools.cache
def _adam(learning_rate: float, halflife: int | None = None) -> optax.GradientTransformation:
    """Adam at ``learning_rate``, halved every ``halflife`` steps where one is given (so that a
    run to a tolerance settles instead of circling the optimum at a constant step). One object
    per setting: ``map_estimate`` caches its compiled program per optimiser object."""
    if halflife is None:
        return optax.adam(learning_rate)
    return optax.adam(optax.exponential_decay(learning_rate, halflife, 0.5))


_condition = jax.jit(condition_sensor_dynamics, static_argnames=("kernel", "approximation"))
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
    approximation: str = "dtc",
    **priors,
) -> tuple[SensorDynamics, dict]:
    """MAP hyperparameters of the sparse GP on ``inputs (n, d_x)``, ``deltas (n, d_s)``; condition.

    The hyperparameters are fitted on the first ``hyper_size`` rows (default all; pass shuffled
    data), with the inducing inputs drawn among them; the model is conditioned on all ``n`` rows.
    ``kernel``, ``approximation`` (``"dtc"``, ``"vfe"`` or ``"fitc"``) and ``priors``
    (``lengthscale_prior``, ``variance_prior``, ``noise_prior``) go to
    ``sensor_dynamics_model``. ``prior_mean``: ``"zero"`` or ``"linear"``
    (``npimitate.models.dynamics.linear_prior_mean``, fitted on all rows; the hyperparameters are
    then fitted to what it leaves). Returns the conditioned model and the MAP hyperparameters (for
    warm starts).
    """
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
        approximation=approximation,
        **priors,
    )
    hyper = {k: jnp.asarray(fit.params[k]) for k in ("variance", "lengthscale", "noise")}
    dynamics = _condition(
        jnp.asarray(inputs), jnp.asarray(deltas), jnp.asarray(inducing_index), **hyper,
        x_mean=x_mean, x_scale=x_scale, y_mean=y_mean, y_scale=y_scale,
        mean_weights=mean_weights, kernel=kernel, approximation=approximation,
    )  # fmt: skip
    return dynamics, hyper


def dbn_kwargs(config: PlannerConfig, teacher: np.ndarray, lean_dims: int = 0) -> dict:
    """Keyword arguments of ``planning_dbn`` for a configuration and a teacher path ``(T, d_a)``
    whose last ``lean_dims`` axes are a lean: the latent scales made absolute
    (``latent_scales``), the final-pose objective on the posture axes (``posture_dims``)."""
    scale = latent_scales(teacher, config, lean_dims)
    final = None if config.sigma_final is None else config.sigma_final * scale
    smooth = None if config.sigma_smooth is None else config.sigma_smooth * scale
    return {
        "sigma_e": jnp.asarray(config.sigma_e * scale),
        "sigma_c": jnp.asarray([config.sigma_cop, config.sigma_gyro]),
        "constrained": (COP, PITCH_RATE),
        "sigma_final": None if final is None else jnp.asarray(final),
        "sigma_smooth": None if smooth is None else jnp.asarray(smooth),
        "final_dims": posture_dims(teacher, lean_dims),
    }


def plan_basis(steps: int, spacing: float) -> np.ndarray:
    """``(steps, K)`` smooth bumps for a plan's departure from the teacher: Gaussians of width
    ``spacing`` with centres ``spacing`` steps apart (both ends included), normalised to sum to 1
    at every step, so a departure ``basis @ w`` is a smooth blend of the ``w`` and never larger
    than the largest of them (so the reach prior on the weights, ``plan_reach``, bounds it)."""
    if steps < 2 or not spacing > 0:
        raise ValueError(f"plan_basis needs steps >= 2 and spacing > 0, got {steps}, {spacing}")
    centres = np.linspace(0.0, steps - 1.0, int(np.ceil((steps - 1) / spacing)) + 1)
    t = np.arange(steps, dtype=float)[:, None]
    bumps = np.exp(-0.5 * ((t - centres[None, :]) / spacing) ** 2)
    return bumps / bumps.sum(axis=1, keepdims=True)


def smooth_plan_dbn(
    teacher, initial_state, transition, *, basis, dbn: Callable = planning_dbn,
    executed_weights=None, reach=None, **dbn_kwargs,
) -> None:  # fmt: skip
    """A planning DBN (``dbn``: ``planning_dbn`` or ``state_space_dbn``) searched over smooth
    plans: ``actions = teacher + basis @ weights``.

    With ``reach`` (latent units) and ``executed_weights (K, d_a)`` (the weights of a motion
    the robot executed), the site ``departure_weights`` has the prior
    ``Normal(executed_weights, reach)``: the robot trusts its learned model near what it has
    executed, so the plan's optimum lies about ``reach`` from there at most unless the rest of
    the network pulls harder. Without them the site carries no prior of its own (its
    placeholder Normal, which the MAP driver needs to draw a site, is cancelled by a factor).
    ``actions`` is fixed to the plan it makes, so the imitation prior, the constraints and every
    extra objective score it as they score any plan.
    """
    shape = (basis.shape[1], teacher.shape[1])
    if reach is None:
        placeholder = dist.Normal(jnp.zeros(shape), 1.0).to_event(2)
        weights = numpyro.sample("departure_weights", placeholder)
        numpyro.factor("departure_weights_flat", -placeholder.log_prob(weights))
    else:
        near = dist.Normal(jnp.broadcast_to(executed_weights, shape), reach).to_event(2)
        weights = numpyro.sample("departure_weights", near)
    actions = teacher + basis @ weights
    numpyro.deterministic("plan", actions)
    with handlers.condition(data={"actions": actions}):
        dbn(teacher, initial_state, transition, **dbn_kwargs)


@dataclasses.dataclass(frozen=True)
class PlanFit:
    """A plan ``(T, d_a)`` and how its MAP ended: ``converged`` (None without a
    ``PlannerConfig.map_tolerance``), the SVI ``steps`` taken and the final ``loss`` (the
    negative log joint)."""

    plan: np.ndarray
    converged: bool | None
    steps: int
    loss: float


PLAN_GUIDE_CLASSES = {"delta": AutoDelta, "normal": AutoNormal,
                      "lowrank": AutoLowRankMultivariateNormal}  # fmt: skip
"""``PlannerConfig.plan_guide`` -> the autoguide class."""


def infer_plan(
    teacher, initial_state, dynamics, rng_key, *, config: PlannerConfig, init_plan,
    lean_dims: int = 0,
) -> PlanFit:
    """MAP plan ``(T, d_a)`` of the planning DBN (eq. 3), started at ``init_plan`` (projected onto
    the smooth plans of ``plan_basis`` when ``config.plan_basis_steps`` is set), with how its SVI
    ended (``PlanFit``). With ``config.plan_reach`` the plan's prior is centred on
    ``init_plan`` (``smooth_plan_dbn``), the best motion executed so far.

    ``config.plan_model`` picks the DBN (``PLAN_MODELS``): ``"mean_rollout"`` rolls the learned
    dynamics' mean forward (``planning_dbn``); ``"state_space"`` makes the sensor states latent
    (``state_space_dbn``), and the MAP is the joint MAP of actions and states, the states started
    at the mean rollout of the starting plan. ``lean_dims``: the teacher's last axes that are a
    lean (``dbn_kwargs``)."""
    teacher = np.asarray(teacher, dtype=float)
    dbn = PLAN_MODELS[config.plan_model]
    common = dict(
        restarts=config.map_restarts,
        num_steps=config.map_steps,
        tolerance=config.map_tolerance,
        optimizer=_adam(float(config.map_learning_rate), config.map_halflife),
        guide=PLAN_GUIDE_CLASSES[config.plan_guide],
        **dbn_kwargs(config, teacher, lean_dims),
    )
    s0 = jnp.asarray(initial_state)
    basis = None
    if config.plan_basis_steps is not None:
        basis = plan_basis(len(teacher), config.plan_basis_steps)
        start = np.linalg.lstsq(basis, np.asarray(init_plan) - teacher, rcond=None)[0]
        init = {"departure_weights": jnp.asarray(start)}
        start_plan = teacher + basis @ start
    else:
        init = {"actions": jnp.asarray(init_plan)}
        start_plan = np.asarray(init_plan)
    if dbn is state_space_dbn:
        init["states"] = rollout_mean(dynamics, s0, jnp.asarray(start_plan))[0]
    if basis is None:
        fit = map_estimate(
            dbn, rng_key, jnp.asarray(teacher), s0, dynamics, init_values=init, **common
        )
        return PlanFit(np.asarray(fit.params["actions"]), fit.converged, fit.steps, fit.loss)
    if dbn is not planning_dbn:
        common["dbn"] = dbn
    if config.plan_reach is not None:
        common.update(executed_weights=jnp.asarray(start), reach=float(config.plan_reach))
    fit = map_estimate(
        smooth_plan_dbn, rng_key, jnp.asarray(teacher), s0, dynamics,
        basis=jnp.asarray(basis), init_values=init, **common,
    )  # fmt: skip
    return PlanFit(np.asarray(fit.deterministic["plan"]), fit.converged, fit.steps, fit.loss)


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
