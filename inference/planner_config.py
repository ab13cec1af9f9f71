"""The planner's settings, ``PlannerConfig``; its records are in ``planning_result``."""

from __future__ import annotations

import dataclasses
import math

import numpyro.distributions as dist

from npimitate.inference.balance import BalanceSettings
from npimitate.models.dynamics import (
    APPROXIMATIONS,
    dynamics_kernel,
)

# The state is (z_1 .. z_d, cop, pitch rate): the constrained entries are its last two.
COP, PITCH_RATE = -2, -1
DYNAMICS_PRIOR_MEANS = ("zero", "linear")
"""Prior means of the sensor-dynamics GP (``PlannerConfig.dynamics_prior_mean``)."""


# The planning DBNs a plan can be the MAP of (``npimitate.inference.planning_steps.PLAN_MODELS``).
PLAN_MODEL_NAMES: tuple[str, ...] = ("mean_rollout", "state_space")
PLAN_GUIDES: tuple[str, ...] = ("delta", "normal", "lowrank")
"""The plan search's guides (``PlannerConfig.plan_guide``): ``AutoDelta``,
``AutoNormal``, ``AutoLowRankMultivariateNormal``."""


LARGEST = {
    "max_trials": 100, "explore_rollouts": 200, "train_size": 20_000, "inducing_size": 2_000,
    "hyper_size": 5_000, "dynamics_restarts": 20, "dynamics_steps": 100_000,
    "map_restarts": 20, "map_steps": 100_000, "posterior_rank": 64,
    "posterior_steps": 1_000_000, "posterior_draws": 10_000, "predictive_paths": 10_000,
}  # fmt: skip
"""The largest value each of ``PlannerConfig``'s counts may take."""


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Settings of ``plan_for_mass``; latent scales are fractions of the teacher path's std
    (``latent_scales``).

    Attributes:
        max_trials: budget of executed plans.
        explore_rollouts: exploration rollouts around the current plan before each plan.
        explore_scale: perturbation std per latent dim, as a fraction of the teacher path's std.
        explore_correlation_steps: time correlation of perturbations (control steps).
        train_size: fixed number of transitions the GP is conditioned on (subsampled / repeated).
        inducing_size: fixed number of inducing inputs of the sparse GP.
        hyper_size: the first ``hyper_size`` of the training set fit the hyperparameters (MAP
            cost grows as ``hyper_size * inducing_size^2`` per step).
        sigma_e: imitation prior scale, fraction of the teacher path's std (eq. 3's prior).
        lean_scale: the latent scale, in place of the teacher path's std, of an axis the teacher
            path holds still: the lean of the legs
            (``npimitate.experiment.teacher.load_teacher(lean_axis= True)``), in radians. The
            imitation prior on the lean is ``sigma_e * lean_scale``, the exploration's
            ``explore_scale * lean_scale``.
        lean_correlation_steps: time correlation of the exploration's perturbations of the
            lean (control steps).
        lean_ramp_steps: the exploration's perturbations of the lean fade in over this many
            control steps (``explore_around``'s ramp): legs that jump to a lean at the start tip
            the feet; 0: no ramp.
        balance_phases: with a lean axis, the planner first learns where the robot balances
            (``npimitate.inference.balance.learn_balance``): it holds this many postures of the
            teacher path at each of ``balance_leans`` and reads the COP each settles to; the
            lean that brings it to mid-foot is the prior mean of the plan's lean. 0: no holds
            (the lean prior is 0, the teacher's own posture).
        balance_leans: the leans of the legs the holds try (rad).
        sigma_cop, sigma_gyro: constraint likelihood scales on COP and pitch rate (rad/s).
        sigma_final: extra objective "final pose near e_T" (fraction of teacher std); None: off.
        sigma_smooth: smoothness objective, per-step change of the plan's departure from the
            teacher (fraction of teacher std); None: off (eq. 3 alone).
        dynamics_kernel: kernel of the sensor-dynamics GP, a key of
            ``npimitate.models.dynamics.DYNAMICS_KERNELS`` (``"se"``, ``"matern32"``, ...).
        dynamics_prior_mean: the dynamics GP's prior mean, ``"zero"`` (the paper's) or
            ``"linear"``: an affine map of state and action fitted by least squares, which the GP
            corrects (``npimitate.models.dynamics.linear_prior_mean``).
        dynamics_approximation: the dynamics GP's sparse approximation, ``"vfe"`` (the default:
            with either DBN it planned the 1.0 kg lift on more seeds than DTC and FITC;
            docs/results.md), ``"dtc"`` or ``"fitc"``
            (``npimitate.models.dynamics.APPROXIMATIONS``).
        dynamics_lengthscale_prior, dynamics_variance_prior, dynamics_noise_prior: ``(loc,
            scale)`` of the LogNormal priors of its (standardised) length scales, signal
            variances and noise variances.
        dynamics_restarts, dynamics_steps, dynamics_learning_rate: hyperparameter MAP; each
            trial after the first starts its first restart at the previous MAP (same shapes, so
            the compiled program is reused).
        map_restarts, map_steps, map_learning_rate, map_tolerance: the plan's SVI (its guide
            ``plan_guide``): ``map_restarts`` starts, each run until its loss settles within
            ``map_tolerance`` (relative, ``npimitate.inference.map.map_estimate``),
            ``map_steps`` at most; ``map_tolerance`` None runs exactly ``map_steps``. Adam's
            step ``map_learning_rate`` halves every ``map_halflife`` steps (None: constant).
        plan_reach: the plan's prior about the best motion executed so far: its departure
            weights are ``Normal(executed, plan_reach)`` (latent units; ``smooth_plan_dbn``),
            so the optimum stays where the learned model has seen the robot move. None: no such
            term (the steps x learning rate then bound how far the MAP moves).
        plan_basis_steps: the MAP searches plans whose departure from the teacher is a sum of
            smooth bumps ``plan_basis_steps`` control steps apart (``plan_basis``), so it cannot
            put a jump between neighbouring steps that the servos could not follow and a policy
            learned from the plan could not reproduce; the objective is the DBN's, unchanged.
            ``None``: every a_t is searched freely.
        plan_model: the planning DBN whose MAP is the plan: ``"state_space"`` (the default,
            ``npimitate.models.dbn.state_space_dbn``: the sensor states latent, drawn from the
            dynamics' predictive distribution; the joint MAP of actions and states) or
            ``"mean_rollout"`` (``planning_dbn``: the dynamics' mean rolled forward, its variance
            penalised; with VFE it planned the 1.0 kg lift on 5 of 5 seeds where the state-space
            DBN did on 3 of 5, its plans further from the teacher, docs/results.md).
        plan_guide: the guide of the plan's SVI (``PLAN_GUIDES``): ``"delta"`` (the default,
            ``AutoDelta``: the plan is the DBN's MAP), ``"normal"`` (``AutoNormal``) or
            ``"lowrank"`` (``AutoLowRankMultivariateNormal``), whose median is then the plan
            (``npimitate.inference.map.map_estimate``).
        plan_posterior: fit the low-rank SVI posterior of a stable plan (False, the default: the
            plan is the MAP alone). Off by default because it fails its check: PSIS's Pareto k
            of the low-rank Gaussian against the DBN was 12.1-16.2 on six plans, far
            past the 0.7 that makes it usable (docs/results.md, "The posteriors' checks").
        posterior_rank, posterior_steps, posterior_draws: low-rank SVI of the final plan. The
            width needs many constant-size Adam steps to settle: on seed 0, 300 steps left the
            two starts' widths a factor 2.5 apart for the full 0.5 kg plan, 3000 brought them
            within 1 % (quick 0 kg plan: 1.27 at 300, 1.02 at 1000).
        posterior_check_scale: the posterior is fitted a second time from a starting width this
            many times larger, and called converged only if both fits level off at the same
            width (``fit_plan_posterior(check_scale=...)``; both fits, and every plan's, share one
            compiled program, so the check costs a second or two); None: one fit, unchecked.
        predictive_paths: Monte Carlo paths of the model's prediction for an executed plan.
        time_limit_s: a wall-time bound; the loop stops with "no stable plan" past it. None (the
            default): none, so that ``max_trials`` alone decides, and a run gives the same
            result on a busy machine as on an idle one.
    """

    max_trials: int = 10
    explore_rollouts: int = 8
    # Broad, slowly varying exploration: near the robot's load limit the stable motions are
    # offsets of the teacher path by about half its spread (e.g. drawing the object in), which
    # small, fast perturbations never reach.
    explore_scale: float = 0.5
    explore_correlation_steps: float = 60.0
    train_size: int = 800
    inducing_size: int = 64
    hyper_size: int = 200
    sigma_e: float = 0.3
    # The static holds find the lean's prior mean; the planner refines it within about 0.1 rad
    # (the holds measure the static COP moving by about half the support per 0.1 rad of lean),
    # explored as a slow offset of the whole motion that fades in over the lead-in.
    lean_scale: float = 0.1
    lean_correlation_steps: float = 200.0
    lean_ramp_steps: float = 16.0
    balance_phases: int = 12
    balance_leans: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
    sigma_cop: float = 0.02
    sigma_gyro: float = 0.05
    sigma_final: float | None = 0.05
    sigma_smooth: float | None = 0.05
    dynamics_kernel: str = "se"
    dynamics_prior_mean: str = "zero"
    dynamics_approximation: str = "vfe"
    dynamics_lengthscale_prior: tuple[float, float] = (0.0, 1.0)
    dynamics_variance_prior: tuple[float, float] = (0.0, 1.0)
    dynamics_noise_prior: tuple[float, float] = (-3.0, 1.5)
    dynamics_restarts: int = 1
    dynamics_steps: int = 120
    dynamics_learning_rate: float = 0.05
    map_restarts: int = 2
    # The MAP starts from the best motion executed so far, and the plan's prior is centred there
    # (plan_reach): a MAP free to go further follows the learned model into regions it has never
    # seen, and the executed plan falls where the exploration did not. 0.2 is about how far the
    # trust region of 200 Adam steps of 0.002 moved the plans (docs/results.md, "The plan
    # is the model's MAP").
    map_steps: int = 5000
    map_learning_rate: float = 0.01
    map_tolerance: float | None = 1e-5
    map_halflife: int | None = 500
    plan_reach: float | None = 0.2
    plan_basis_steps: float | None = 6.0
    plan_model: str = "state_space"
    plan_guide: str = "delta"
    plan_posterior: bool = False
    posterior_rank: int = 4
    posterior_steps: int = 3000
    posterior_draws: int = 100
    posterior_check_scale: float | None = 5.0
    predictive_paths: int = 64
    time_limit_s: float | None = None

    def __post_init__(self) -> None:
        positive_ints = (
            "max_trials", "explore_rollouts", "train_size", "inducing_size", "hyper_size",
            "dynamics_restarts",
            "dynamics_steps", "map_restarts", "map_steps", "posterior_rank", "posterior_steps",
            "posterior_draws", "predictive_paths",
        )  # fmt: skip
        for name in positive_ints:
            value, highest = getattr(self, name), LARGEST[name]
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= highest:
                raise ValueError(
                    f"PlannerConfig.{name} must be an integer 1-{highest}, got {value!r}"
                )
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            numbers = value if isinstance(value, tuple) else (value,)
            if any(isinstance(v, float) and not math.isfinite(v) for v in numbers):
                raise ValueError(f"PlannerConfig.{field.name} must be finite, got {value!r}")
        if self.time_limit_s is not None and not 0 < self.time_limit_s <= 86_400:
            raise ValueError(
                f"PlannerConfig.time_limit_s must be None or 0-86400 s, got {self.time_limit_s!r}"
            )
        if not isinstance(self.plan_posterior, bool):
            raise ValueError(
                f"PlannerConfig.plan_posterior must be true or false, got {self.plan_posterior!r}"
            )
        positive = ("explore_scale", "explore_correlation_steps", "sigma_e", "lean_scale",
                    "lean_correlation_steps",
                    "sigma_cop", "sigma_gyro", "dynamics_learning_rate",
                    "map_learning_rate")  # fmt: skip
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"PlannerConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.balance_phases:
            self.balance_settings()  # names what is wrong
        elif self.balance_phases != 0:
            raise ValueError(
                f"PlannerConfig.balance_phases must be 0 or an integer >= 2, "
                f"got {self.balance_phases!r}"
            )
        if not self.lean_ramp_steps >= 0:
            raise ValueError(
                f"PlannerConfig.lean_ramp_steps must be >= 0, got {self.lean_ramp_steps!r}"
            )
        for name in ("sigma_final", "sigma_smooth", "plan_basis_steps", "posterior_check_scale",
                     "map_tolerance", "plan_reach", "map_halflife"):  # fmt: skip
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"PlannerConfig.{name} must be > 0 or None, got {value!r}")
        if self.plan_reach is not None and self.plan_basis_steps is None:
            raise ValueError("PlannerConfig.plan_reach needs plan_basis_steps (the reach is a "
                             "prior on the smooth plan's departure weights)")  # fmt: skip
        dynamics_kernel(self.dynamics_kernel)  # names the choices when unknown
        if self.plan_guide not in PLAN_GUIDES:
            raise ValueError(
                f"PlannerConfig.plan_guide must be one of {PLAN_GUIDES}, got {self.plan_guide!r}"
            )
        if self.plan_model not in PLAN_MODEL_NAMES:
            raise ValueError(
                f"PlannerConfig.plan_model must be one of {PLAN_MODEL_NAMES}, "
                f"got {self.plan_model!r}"
            )
        if self.dynamics_approximation not in APPROXIMATIONS:
            raise ValueError(
                f"PlannerConfig.dynamics_approximation must be one of {APPROXIMATIONS}, "
                f"got {self.dynamics_approximation!r}"
            )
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
            dynamics_steps=80, map_restarts=1, plan_posterior=False,
            posterior_steps=1000, posterior_draws=40, predictive_paths=32, time_limit_s=None,
        )  # fmt: skip
        return cls(**{**settings, **overrides})

    def balance_settings(self) -> BalanceSettings | None:
        """The static holds' ``BalanceSettings``, or None where ``balance_phases`` is 0."""
        if not self.balance_phases:
            return None
        try:
            return BalanceSettings(phases=self.balance_phases, leans=tuple(self.balance_leans))
        except (TypeError, ValueError) as error:
            message = str(error).replace("BalanceSettings.", "PlannerConfig.balance_")
            raise ValueError(message) from None

    def dynamics_priors(self) -> dict:
        """The dynamics GP's ``kernel`` and prior keyword arguments of ``sensor_dynamics_model``."""
        return {
            "kernel": self.dynamics_kernel,
            "lengthscale_prior": dist.LogNormal(*self.dynamics_lengthscale_prior),
            "variance_prior": dist.LogNormal(*self.dynamics_variance_prior),
            "noise_prior": dist.LogNormal(*self.dynamics_noise_prior),
            "prior_mean": self.dynamics_prior_mean,
            "approximation": self.dynamics_approximation,
        }
