"""The lift experiment of the paper's section IV, end to end.

teacher -> latent space -> plans for the training masses -> histories -> GP policy (and the
linear baseline) -> open-loop and closed-loop mass sweeps -> a report.

``run_lift_experiment(config, out)`` does all of it and writes the run folder; the steps are also
public functions (``histories_from_plans``, ``open_loop_sweep``, ``policy_sweep``...) so notebooks
and the separable CLI commands (``plan``, ``fit-policy``, ``evaluate``) reuse them.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from npimitate.controller import PolicyController, motion_phase
from npimitate.demonstration import DEFAULT_DEMO
from npimitate.inference.planning import PlannerConfig, PlanningResult
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.robot import COMPLIANT, SERVO_PROFILES, ServoProfile

# The paper's masses: train on 0 and 1.0 kg, compare at 0.5 kg, sweep 0 to 1.5 kg.
DEFAULT_TRAIN_KG: tuple[float, ...] = (0.0, 1.0)
DEFAULT_COMPARE_KG: float = 0.5
FULL_SWEEP_KG: tuple[float, ...] = tuple(float(m) for m in np.round(np.arange(0.0, 1.501, 0.1), 3))
QUICK_SWEEP_KG: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5)

# The entropy gate's threshold is the largest predictive entropy on the histories' own states plus
# this margin. Measured (docs/results.md, "The entropy gate's margin"; 2026-12-14) on four sets of
# planner histories at margins 0-10 nats: 2 was never worse than the earlier 1 and widened the
# lifted range on two of them (0-0.3 to 0-0.35 kg; 0-0.3 and 0.4 to 0-0.4 kg); at 4 nats or more the
# gate hardly acts and the policy falls at masses its fallback would lift.
ENTROPY_MARGIN_NATS: float = 2.0


POLICY_NOISE_VARIANCE: float = 1e-2
"""The GP policy's noise variance sigma_n^2 (eq. 5, 8) on standardised actions when it is held
fixed and no selection is made (``policy_noise=0.01``; the fallback of ``"select"``). The
histories come from a deterministic simulator, so type-II MAP (the paper's rule,
``policy_noise="map"``) drives the noise to 1e-8 or less: the GP then interpolates its
histories exactly, and the entropy gate, whose threshold is derived from the GP's own variance on
the histories, hands every step between them to the nominal plan. docs/results.md, "The GP policy's
noise", has the measurements."""

POLICY_NOISE_GRID: tuple[float, ...] = (1e-3, 3e-3, 1e-2, 3e-2)
"""Candidates of ``policy_noise="select"``: the policy takes the largest noise, i.e. the
smoothest policy, whose gated closed loop still completes the lift at every training mass (a
check on the training tasks only; the untrained masses are never looked at). On the histories
measured, the best fixed value differed between runs (0.001 on some, 0.01 on others), and too
much noise makes a policy that stands still instead of lifting at its heavier training mass."""

DEFAULT_POLICY_NOISE = "select"

POLICY_MEANS: tuple[str, ...] = ("select", "zero", "posture")
"""Choices of the GP policy's prior mean (``npimitate.models.gp_policy.POLICY_PRIOR_MEANS``):
``"zero"`` is the paper's, ``"posture"`` makes the GP learn the step a_t - z_t from the current
posture, and ``"select"`` (default) takes the paper's unless no noise of the selection lifts
every training mass with it, and then the posture mean (``SELECTED_PRIOR_MEANS``)."""

SELECTED_PRIOR_MEANS: tuple[str, ...] = ("zero", "posture")
"""The prior means ``policy_mean="select"`` tries, in order. The paper's comes first; the posture
mean is its fallback, measured on the CMU clip's runs (docs/results.md, "The policy's prior mean"):
on a run whose paper policy lifted nothing closed loop, not even its 1.0 kg training mass, the
posture mean's lifted 0-1.1 kg, and on the runs where both lift their training masses the paper's
covered the wider range more often."""

DEFAULT_POLICY_MEAN = "select"


def check_policy_mean(mean: str) -> str:
    """``mean`` if it is one of ``POLICY_MEANS``, else a ``ValueError`` naming it."""
    if mean not in POLICY_MEANS:
        raise ValueError(f"policy_mean: expected one of {list(POLICY_MEANS)}, got {mean!r}")
    return mean


def prior_means_of(policy_mean: str) -> tuple[str, ...]:
    """The prior means a ``policy_mean`` choice tries, in order."""
    check_policy_mean(policy_mean)
    return SELECTED_PRIOR_MEANS if policy_mean == "select" else (policy_mean,)


POLICY_INPUTS: tuple[str, ...] = ("posture+cop", "posture+cop+phase", "cop+load+phase")
"""The GP policy's state, its features joined by ``+`` (``policy_features``). The paper's is the
latent posture and the COP. From that state alone the policy cannot tell the start of the lift
from a moment of standing still (the plans barely move in their first steps, so the learned
field has a fixed point at the start pose), nor the way down from the way up where the two pass
close in latent space. The phase t / (T - 1) of the motion separates both; the COP still carries
the object's mass.

``"cop+load+phase"`` drops the posture and adds the load the feet felt at the start
(``sim.sensors.foot_load`` of the reset observation, held for the episode): the held mass over
the robot's, sensed once, at rest. Without the posture the policy cannot drift along its own
path onto one of its histories, as the policies of the posture states do on the CMU clip, and
the load tells it the mass. On the CMU clip its fitted COP length scales are long, so it acts as
the two plans blended by the sensed load, much as a movement primitive conditioned on the load
would (docs/results.md, "The load felt at the start"). The features are those of
``npimitate.controller.FEATURES``."""
DEFAULT_POLICY_INPUTS = "cop+load+phase"
"""The default state: chosen by counts over seeds on the shipped recording (docs/results.md,
"Choosing the policy's state"): it completes 0-1.0 kg and the perturbed 1.0 kg lift more often
than the posture states. ``"posture+cop"`` is the paper's state."""


def check_policy_noise(noise: float | str) -> float | str:
    """``noise`` if it is ``"select"``, ``"map"`` or a finite variance > 0, else a
    ``ValueError`` naming it."""
    if isinstance(noise, str):
        if noise in ("select", "map"):
            return noise
    elif np.isfinite(noise) and noise > 0:
        return noise
    raise ValueError(f"policy_noise: expected 'select', 'map' or a variance > 0, got {noise!r}")


def choose_noise(grid: Sequence[float], lifts, default: float = POLICY_NOISE_VARIANCE):
    """The largest variance of ``grid`` for which ``lifts(noise)`` (one bool per training mass)
    is all true; if none is, the one that lifts the most training masses (ties: the largest);
    if none lifts any, ``default``. Returns ``(noise, tried)`` with ``tried`` a list of
    ``{noise_variance, lifts}`` records in the order tried (largest first; it stops at the first
    that lifts them all).

    A policy that does some of its training tasks is kept over one that may do none: on two
    runs of the CMU clip whose grid lifted the 1.0 kg mass at no noise, 0.03 lifted 0 kg (and
    0-0.3 kg) where the fixed 0.01 lifted nothing (docs/results.md, "The GP policy's noise")."""
    tried = []
    numbers = all(not isinstance(v, str) for v in grid)  # a grid of one "map" is tried as it is
    for noise in sorted((float(v) for v in grid), reverse=True) if numbers else grid:
        ok = [bool(v) for v in lifts(noise)]
        tried.append({"noise_variance": noise, "lifts": ok})
        if all(ok):
            return noise, tried
    most = max(tried, key=lambda t: sum(t["lifts"]), default=None)  # first (largest) of ties
    if most is None or not any(most["lifts"]):
        return float(default), tried
    return most["noise_variance"], tried


def choose_policy(prior_means: Sequence[str], grid: Sequence[float], lifts,
                  default: float = POLICY_NOISE_VARIANCE):  # fmt: skip
    """``choose_noise`` over the prior means in order: the first prior mean for which a noise of
    ``grid`` lifts every training mass (``lifts(prior_mean, noise)``, one bool per mass), with
    that noise; if none does, the pair that lifts the most training masses (ties: the earlier
    prior mean, then the larger noise); if none lifts any, the first prior mean and ``default``.
    Returns ``(prior_mean, noise, tried)`` with ``tried`` the ``{prior_mean, noise_variance,
    lifts}`` records in the order tried."""
    if not prior_means:
        raise ValueError("prior_means: expected at least one prior mean")
    tried = []
    for mean in prior_means:
        noise, records = choose_noise(grid, lambda noise, mean=mean: lifts(mean, noise), default)
        tried += [{"prior_mean": mean, **r} for r in records]
        if records and all(records[-1]["lifts"]):
            return mean, noise, tried
    most = max(tried, key=lambda t: sum(t["lifts"]), default=None)  # first of ties
    if most is None or not any(most["lifts"]):
        return prior_means[0], float(default), tried
    return most["prior_mean"], most["noise_variance"], tried


def select_policy_noise(latent_space, teacher: np.ndarray, histories: Sequence[History], *,
                        kernel: str = "se", seed: int = 0, restarts: int = 2,
                        holdout_every: int = 5, margin: float = ENTROPY_MARGIN_NATS,
                        grid: Sequence[float] = POLICY_NOISE_GRID,
                        prior_means: Sequence[str] = ("zero",),
                        servo: ServoProfile = COMPLIANT):  # fmt: skip
    """``policy_noise="select"``: fit the policy at each noise of ``grid`` (largest first) and run
    it, gated, closed loop at the training masses; keep the first that completes the lift at all
    of them (``choose_noise``: else the one that lifts the most of them; ``POLICY_NOISE_VARIANCE``
    if none lifts any). With several ``prior_means`` (``policy_mean="select"``) the grid is
    tried for each in order, until one lifts every training mass (``choose_policy``); a grid of
    one noise (a fixed ``policy_noise``) selects the prior mean alone. Each mass is run once,
    however many histories it has; the first history's actions are the gate's nominal plan.

    Returns ``(noise, tried, fits)`` with ``fits`` the ``fit_policies`` result at ``noise``; its
    GP's ``prior_mean`` is the prior mean chosen.
    """
    fits = {}
    masses = list(dict.fromkeys(h.mass_kg for h in histories))
    steps = len(histories[0].actions)

    def lifts(prior_mean, noise):
        fits[prior_mean, noise] = fit_policies(
            histories, kernel=kernel, seed=seed, restarts=restarts,
            holdout_every=holdout_every, noise=noise, prior_mean=prior_mean,
        )  # fmt: skip
        controller = policy_controller(
            latent_space, fits[prior_mean, noise][0], histories, histories[0].actions,
            margin=margin,
        )  # fmt: skip
        result, *_ = policy_sweep(controller, masses, steps, servo=servo)
        return completed_lifts(result, latent_space, teacher)

    prior_mean, noise, tried = choose_policy(prior_means, grid, lifts)
    if (prior_mean, noise) not in fits:
        lifts(prior_mean, noise)
    return noise, tried, fits[prior_mean, noise]


def policy_features(policy_inputs: str) -> tuple[str, ...]:
    """The features of a ``POLICY_INPUTS`` choice, in state order; a ``ValueError`` names an
    unknown choice."""
    if policy_inputs not in POLICY_INPUTS:
        raise ValueError(
            f"policy_inputs: expected one of {list(POLICY_INPUTS)}, got {policy_inputs!r}"
        )
    return tuple(policy_inputs.split("+"))


def state_names(policy_inputs: str, latent_dim: int = 2) -> list[str]:
    """The names of a ``POLICY_INPUTS`` state's columns, in order: ``z1 .. z<latent_dim>`` for
    the posture, then ``cop``, ``load``, ``phase`` as chosen (the order of the GP's ARD length
    scales)."""
    names = []
    for feature in policy_features(policy_inputs):
        names += [f"z{i + 1}" for i in range(latent_dim)] if feature == "posture" else [feature]
    return names


def uses_phase(policy_inputs: str) -> bool:
    """Whether a ``POLICY_INPUTS`` choice puts the motion's phase in the policy's state."""
    return "phase" in policy_features(policy_inputs)


def start_load(mass_kg: float) -> float:
    """The load the feet feel at the reset observation holding ``mass_kg`` (``foot_load``): what
    the ``load`` feature of a policy state holds through an episode at that mass."""
    return _start_load(float(mass_kg))


@functools.lru_cache(maxsize=256)
def _start_load(mass_kg: float) -> float:
    from npimitate.sim.lift_task import LiftTask
    from npimitate.sim.robot import robot_weight_n
    from npimitate.sim.sensors import foot_load

    task = LiftTask()
    return float(foot_load(task.reset(mass_kg).pressures, robot_weight_n(task.model)))


@dataclasses.dataclass(frozen=True)
class LiftExperimentConfig:
    """Settings of ``run_lift_experiment``.

    Attributes:
        demo: ``"pick-up"`` (the shipped recording, the default), ``"synthetic"`` (the synthetic
            teacher) or a BVH file path.
        seed: seeds everything (demo jitter, PPCA, exploration, inference).
        latent_dim: latent posture dimensions (the paper: 2).
        train_masses_kg: masses whose plans become the policy's histories (the paper's 0 and
            1.0 kg by default).
        compare_mass_kg: a mass not trained on, planned too, to compare the policy with its plan
            (the paper's figure 6: 0.5 kg).
        sweep_masses_kg: masses of the open-loop and closed-loop evaluation sweeps (the training
            masses are always added).
        planner: ``PlannerConfig`` for every plan.
        plan_attempts: planning runs per mass, at most 10: a mass whose plan does not do the lift
            within the planner's trial budget is planned again from the teacher with a fresh
            planning seed, until one does or the attempts are spent (the first stable plan is kept
            then); 1: one run. A mass that no posture near the offering pose holds still (the
            run's holding map) is planned once: no plan of it can end the lift.
        kernel: GP policy kernel name, one of ``KERNELS``.
        policy_restarts: type-II MAP restarts of the GP hyperparameters.
        holdout_every: every k-th time step of the histories is held out for the MSE comparison.
        nuts_chains, nuts_warmup, nuts_samples: NUTS over the policy's hyperparameters
            (0 samples: skipped).
        nuts_points: NUTS sees an evenly thinned subset of at most this many training steps (each
            leapfrog step factorises the kernel matrix; the MAP policy uses every step).
        policy_noise: the GP policy's noise variance on standardised actions: ``"select"``
            (default) picks the largest of ``POLICY_NOISE_GRID`` that passes a closed-loop check
            at the training masses (``select_policy_noise``); a number holds it fixed; ``"map"``
            fits it by type-II MAP under ``npimitate.models.gp.default_noise_prior`` (the
            paper's rule).
        policy_mean: the GP policy's prior mean, one of ``POLICY_MEANS``: ``"select"``
            (default) tries the paper's constant and then the current posture
            (``SELECTED_PRIOR_MEANS``) in the closed-loop check at the training masses;
            ``"zero"`` or ``"posture"`` holds one.
        entropy_threshold: nats; above it the controller falls back to the nominal plan's action.
            ``None``: derived from the training data (the largest entropy seen on the histories
            plus ``entropy_margin``).
        entropy_margin: nats added to the derived threshold (``ENTROPY_MARGIN_NATS``).
        policy_inputs: the policy's state, one of ``POLICY_INPUTS``: ``"posture+cop"`` is the
            paper's (z1, z2, cop); ``"posture+cop+phase"`` adds the phase t / (T - 1) of the
            motion (see ``POLICY_INPUTS``).
        probe_limit: plan at the first mass above the policy's stable range, to tell whether the
            policy or the robot is the limit.
        holding_grid: points per axis of the grid over the lift test's disc around the offering
            pose, each held still with every swept mass (``npimitate.holding``): the heaviest
            mass the robot can end a lift with. 0 skips it.
        perturbed_runs: runs of the heaviest training mass under small smooth perturbations of
            the latent actions, by the policy closed loop and by that mass's plan open loop, the
            same perturbations for both (``npimitate.perturbation``); 0 skips them.
        perturbation_scale: the perturbations' size, in teacher-path standard deviations.
        filmstrip: render the paper's figure 7.
        servo: the robot's joint servos (``sim.robot.ServoProfile``): ``COMPLIANT`` (default,
            as modelled in ``hoap2.xml``) or ``RIGID`` (the paper's simulator), from
            ``SERVO_PROFILES``; ``docs/robot.md``. Reported as ``report.json["robot"]``.
        retargeting: ``npimitate.demonstration.load_demonstration`` options
            (``balance_limit``, ``speed_limit``; a value None switches the rule off); empty: the
            demonstration's defaults. Recorded as ``report.json["demo"]`` ``balance`` and
            ``pace``.
    """

    demo: str = DEFAULT_DEMO
    seed: int = 0
    latent_dim: int = 2
    train_masses_kg: tuple[float, ...] = DEFAULT_TRAIN_KG
    compare_mass_kg: float = DEFAULT_COMPARE_KG
    sweep_masses_kg: tuple[float, ...] = FULL_SWEEP_KG
    planner: PlannerConfig = dataclasses.field(default_factory=PlannerConfig)
    plan_attempts: int = 2
    kernel: str = "se"
    policy_restarts: int = 2
    policy_noise: float | str = DEFAULT_POLICY_NOISE
    policy_mean: str = DEFAULT_POLICY_MEAN
    holdout_every: int = 5
    nuts_chains: int = 2
    nuts_warmup: int = 200
    nuts_samples: int = 200
    nuts_points: int = 120
    entropy_threshold: float | None = None
    entropy_margin: float = ENTROPY_MARGIN_NATS
    policy_inputs: str = DEFAULT_POLICY_INPUTS
    probe_limit: bool = True
    holding_grid: int = 7
    perturbed_runs: int = 20
    perturbation_scale: float = 0.1
    filmstrip: bool = True
    servo: ServoProfile = COMPLIANT
    retargeting: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if not self.train_masses_kg:
            raise ValueError("train_masses_kg: expected at least one mass")
        for name in ("train_masses_kg", "sweep_masses_kg"):
            for m in getattr(self, name):
                if not np.isfinite(m) or m < 0:
                    raise ValueError(f"{name}: expected finite masses >= 0 kg, got {m!r}")
        if not np.isfinite(self.compare_mass_kg) or self.compare_mass_kg < 0:
            raise ValueError(
                f"compare_mass_kg: expected a mass >= 0 kg, got {self.compare_mass_kg!r}"
            )
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel: expected one of {list(KERNELS)}, got {self.kernel!r}")
        attempts = self.plan_attempts
        if not isinstance(attempts, int) or isinstance(attempts, bool) or not 1 <= attempts <= 10:
            # each attempt's planning seed is the run's + 1000 (mass index + 1) + 100 attempt
            raise ValueError(f"plan_attempts: expected an integer 1-10, got {attempts!r}")
        runs = self.perturbed_runs
        if not isinstance(runs, int) or isinstance(runs, bool) or runs < 0:
            raise ValueError(f"perturbed_runs: expected an integer >= 0, got {runs!r}")
        if not (np.isfinite(self.perturbation_scale) and self.perturbation_scale > 0):
            raise ValueError(
                f"perturbation_scale: expected a number > 0, got {self.perturbation_scale!r}"
            )
        if self.holdout_every < 2:
            raise ValueError(f"holdout_every: expected an integer >= 2, got {self.holdout_every}")
        check_policy_noise(self.policy_noise)
        check_policy_mean(self.policy_mean)
        grid = self.holding_grid
        if not isinstance(grid, int) or isinstance(grid, bool) or grid == 1 or grid < 0:
            raise ValueError(
                f"holding_grid: expected 0 (off) or at least 2 points per axis, "
                f"got {self.holding_grid!r}"
            )
        if not isinstance(self.servo, ServoProfile):
            raise TypeError(f"servo: expected a ServoProfile, got {type(self.servo).__name__}")
        from npimitate.demonstration import check_retargeting

        unknown = set(self.retargeting) - {"balance_limit", "speed_limit"}
        if unknown:
            raise ValueError(
                f"retargeting: expected the options balance_limit and speed_limit, got "
                f"{sorted(unknown)}"
            )
        check_retargeting(**self.retargeting)
        policy_features(self.policy_inputs)

    def command_line(self) -> str:
        """The ``npimitate lift`` command that makes this configuration: ``--quick`` when the
        planner is quick's, the options whose settings differ from its defaults and, where any
        other setting differs, ``--config FILE`` (the whole configuration is report.json's
        ``config``)."""
        quick = self.planner == PlannerConfig.quick()
        base = LiftExperimentConfig.quick() if quick else LiftExperimentConfig()
        parts = ["npimitate lift"] + (["--quick"] if quick else [])

        def listed(values) -> str:
            return ",".join(f"{m:g}" for m in values)

        options = {
            "demo": lambda v: f"--demo {v}",
            "seed": lambda v: f"--seed {v}",
            "train_masses_kg": lambda v: f"--train-masses {listed(v)}",
            "compare_mass_kg": lambda v: f"--compare-mass {v:g}",
            "sweep_masses_kg": lambda v: f"--sweep-masses {listed(v)}",
            "policy_inputs": lambda v: f"--policy-inputs {v}",
            "filmstrip": lambda v: "--no-filmstrip",
        }
        other = False
        for field in dataclasses.fields(self):
            value, default = getattr(self, field.name), getattr(base, field.name)
            if field.name == "sweep_masses_kg":
                value, default = tuple(value), tuple(default)
            if value == default:
                continue
            if field.name in options:
                parts.append(options[field.name](value))
            elif field.name == "servo" and value.name in SERVO_PROFILES:
                parts.append(f"--servo {value.name}")
            else:
                other = True
        if other:
            parts.append("--config FILE")
        return " ".join(parts)

    @classmethod
    def quick(cls, **overrides) -> LiftExperimentConfig:
        """A small configuration for tests and notebooks (a few minutes on 2 cores)."""
        settings = dict(
            sweep_masses_kg=QUICK_SWEEP_KG,
            planner=PlannerConfig.quick(),
            policy_restarts=2,
            nuts_chains=2,
            nuts_warmup=100,
            nuts_samples=100,
            nuts_points=60,
            probe_limit=False,
            holding_grid=5,
            perturbed_runs=4,
        )
        settings.update(overrides)
        return cls(**settings)


@dataclasses.dataclass(frozen=True)
class History:
    """H = (a_{1:T}, s_{1:T}) of one stable plan execution (paper, section III).

    Attributes:
        mass_kg: the plan's mass.
        states: ``(T, 3)`` policy states (z1, z2, cop) in which each action was taken
            (s_1 is the reset observation; cop through ``filter_cop``), or ``(T, 4)`` with the
            phase t / (T - 1) as the last column; other ``POLICY_INPUTS`` in their order.
        actions: ``(T, 2)`` latent actions a_t.
        inputs: the ``POLICY_INPUTS`` choice of the states' columns; None: the posture and the
            COP, with the phase where ``states`` has a column more (``policy_inputs``).
        postures: ``(T, d_a)`` the latent posture in each state, where the states do not begin
            with it (``latent_postures``).
    """

    mass_kg: float
    states: np.ndarray
    actions: np.ndarray
    inputs: str | None = None
    postures: np.ndarray | None = None

    @property
    def latent_postures(self) -> np.ndarray:
        """``(T, d_a)`` the latent posture in which each action was taken."""
        if self.postures is not None:
            return np.asarray(self.postures, dtype=float)
        if policy_features(self.policy_inputs)[0] != "posture":
            raise ValueError(
                f"postures: a history of inputs {self.policy_inputs!r} needs its postures given"
            )
        return np.asarray(self.states, dtype=float)[:, : np.shape(self.actions)[1]]

    def posture_and_cop(self) -> np.ndarray:
        """``(T, d_a + 1)`` the latent posture and the filtered COP of each state (figure 5)."""
        cop = self.states[:, policy_features(self.policy_inputs).index("cop")]
        return np.column_stack([self.latent_postures, cop])

    @property
    def policy_inputs(self) -> str:
        """The ``POLICY_INPUTS`` choice of ``states``' columns."""
        if self.inputs is not None:
            return self.inputs
        d_a = np.shape(self.actions)[1]
        return "posture+cop+phase" if np.shape(self.states)[1] == d_a + 2 else "posture+cop"


COP_FILTER = 0.3
"""Weight of the newest reading in the causal exponential filter on the COP (time constant about
0.1 s at 32 ms). The paper lets the state be "robustly estimated from sensory observations using
a temporal filtering algorithm" (section II-A); raw corner-sensor COP jitters with every contact
transient, and a policy with a short COP length scale turns that jitter into jerky actions."""

LIFT_TOLERANCE = 0.5
"""Radius of the lift test (``lift_completed``) around the teacher's deepest and final postures,
in units of the teacher path's spread in latent space."""


def filter_cop(cop: np.ndarray, weight: float = COP_FILTER) -> np.ndarray:
    """Causal exponential filter of a COP series ``(T,)``, starting at its first reading."""
    cop = np.asarray(cop, dtype=float)
    out = np.empty_like(cop)
    level = cop[0]
    for t, value in enumerate(cop):
        level = weight * value + (1.0 - weight) * level
        out[t] = level
    return out


def lift_completed(
    joint_angles: np.ndarray, latent_space, teacher: np.ndarray, *,
    tolerance: float = LIFT_TOLERANCE,
) -> bool:  # fmt: skip
    """Whether a run ``joint_angles (T, 25)`` did the lift: it passed near the teacher's deepest
    point and ended near its final (offering) posture, both within ``tolerance`` times the teacher
    path's spread in latent space. Standing still is not a lift, even if nothing fell."""
    return lift_gap(joint_angles, latent_space, teacher, tolerance=tolerance) < 1.0


def lift_gap(
    joint_angles: np.ndarray, latent_space, teacher: np.ndarray, *,
    tolerance: float = LIFT_TOLERANCE,
) -> float:  # fmt: skip
    """How far a run ``joint_angles (T, 25)`` is from doing the lift, in units of the lift test's
    radius: the larger of its closest approach to the teacher's deepest posture and its final
    distance from the offering posture. Below 1 the run did the lift (``lift_completed``); NaN
    where the run's postures hold NaN (a simulation that diverged), which is no lift either."""
    z = np.asarray(latent_space.encode(np.asarray(joint_angles)), dtype=float)
    radius = lift_radius(teacher, tolerance)
    poses = lift_key_poses(teacher)
    to_bottom = np.min(np.linalg.norm(z - poses["deepest"], axis=1))
    to_end = np.linalg.norm(z[-1] - poses["offering"])
    return float(np.maximum(to_bottom, to_end) / radius)  # NaN propagates, unlike max()


def lift_key_poses(teacher: np.ndarray) -> dict[str, np.ndarray]:
    """The two latent postures of the lift test: ``"deepest"``, the teacher's point farthest from
    its start, and ``"offering"``, its final point."""
    teacher = np.asarray(teacher, dtype=float)
    deepest = teacher[np.argmax(np.linalg.norm(teacher - teacher[0], axis=1))]
    return {"deepest": deepest, "offering": teacher[-1]}


def lift_radius(teacher: np.ndarray, tolerance: float = LIFT_TOLERANCE) -> float:
    """The lift test's radius in latent space: ``tolerance`` times the teacher path's spread."""
    return tolerance * float(np.linalg.norm(np.asarray(teacher, dtype=float).std(0)))


def lift_test(latent_space, teacher: np.ndarray):
    """The planner's ``accept`` test (``plan_for_mass``): an executed plan that stood must also
    have done the demonstrated lift (``lift_completed``), or planning goes on."""
    return lambda trial: lift_completed(trial.joint_angles, latent_space, teacher)


def completed_lifts(result, latent_space, teacher: np.ndarray) -> list[bool]:
    """Per row of a ``RolloutResult``: no failure, final pose reached, and a real lift
    (``lift_completed``)."""
    return [
        bool(result.success[i]) and lift_completed(result.joint_angles[i], latent_space, teacher)
        for i in range(len(result.success))
    ]


def plan_completes_lift(result: PlanningResult, latent_space, teacher: np.ndarray) -> bool:
    """Whether a planning result is a stable plan that does the demonstrated lift: a stable plan
    that stands still or draws the object in is stable, and imitates nothing."""
    return bool(result.stable) and lift_completed(
        result.final_trial.joint_angles, latent_space, teacher
    )


def history_from_arrays(
    mass_kg: float, plan: np.ndarray, history_states: np.ndarray, initial_state: np.ndarray,
    latent_dim: int, *, phase: bool = False, inputs: str | None = None,
) -> History:  # fmt: skip
    """A ``History`` from a plan ``(T, d_a)``, its observed states ``(T, d_s)`` (row t after
    action t: latent posture, COP, ...) and the state before the first action ``(d_s,)``.

    ``inputs``: the ``POLICY_INPUTS`` choice of the policy state's columns; None: the posture and
    the COP, with the motion's phase last where ``phase``. The COP is filtered as the controller
    filters it; the load is ``start_load(mass_kg)``, as the controller reads it at the reset."""
    if inputs is None:
        inputs = "posture+cop+phase" if phase else "posture+cop"
    observed = np.vstack([np.asarray(initial_state)[None], np.asarray(history_states)[:-1]])
    steps = len(observed)
    columns = {
        "posture": lambda: observed[:, :latent_dim],
        "cop": lambda: filter_cop(observed[:, latent_dim])[:, None],
        "load": lambda: np.full((steps, 1), start_load(mass_kg)),
        "phase": lambda: motion_phase(np.arange(steps), steps)[:, None],
    }
    states = np.column_stack([columns[f]() for f in policy_features(inputs)])
    postures = None if policy_features(inputs)[0] == "posture" else observed[:, :latent_dim]
    return History(float(mass_kg), states, np.asarray(plan, dtype=float), inputs, postures)


def history_from_plan(result: PlanningResult, latent_dim: int, *, phase: bool = False,
                      inputs: str | None = None) -> History:  # fmt: skip
    """The policy's training pairs from one executed plan: s_t (before a_t) and a_t.

    The planner's ``history_states[t]`` is the observation after action t, so the state in which
    a_t was taken is the previous row (the reset observation for t = 0). The policy state keeps
    the latent posture and the COP (the paper's 3-D state), not the gyro; ``phase`` and
    ``inputs`` as ``history_from_arrays``.
    """
    return history_from_arrays(
        result.mass_kg, result.plan, result.history_states, result.initial_state, latent_dim,
        phase=phase, inputs=inputs,
    )  # fmt: skip


def fit_policy_as_configured(latent_space, teacher: np.ndarray, histories: Sequence[History], *,
                             noise: float | str = DEFAULT_POLICY_NOISE,
                             policy_mean: str = DEFAULT_POLICY_MEAN,
                             **settings):  # fmt: skip
    """The GP policy of a ``policy_noise`` and ``policy_mean`` choice: selected closed loop at
    the training masses (``select_policy_noise``) where either is ``"select"``, else fitted
    (``fit_policies``). ``settings``: ``kernel``, ``seed``, ``restarts``, ``holdout_every`` and,
    for a selection, ``margin`` and ``servo``. A ``"select"`` of the prior mean leaves out
    ``"posture"`` where the histories' states hold no posture (``starts_with_posture``).

    Returns ``((gp_fit, linear_fit, holdout), tried)`` with ``tried`` the selection's records, or
    None where nothing was selected.
    """
    prior_means = prior_means_for(policy_mean, histories)
    if check_policy_noise(noise) != "select" and len(prior_means) == 1:
        settings.pop("margin", None)
        settings.pop("servo", None)
        return fit_policies(histories, noise=noise, prior_mean=prior_means[0], **settings), None
    grid = POLICY_NOISE_GRID if noise == "select" else (noise,)
    _, tried, fits = select_policy_noise(
        latent_space, teacher, histories, grid=grid, prior_means=prior_means, **settings
    )
    return fits, tried


def prior_means_for(policy_mean: str, histories: Sequence[History]) -> tuple[str, ...]:
    """The prior means a ``policy_mean`` choice tries on these histories (``prior_means_of``),
    without ``"posture"`` in a ``"select"`` where their states hold no posture
    (``starts_with_posture``). An explicit ``"posture"`` is kept: ``fit_policies`` names the
    mismatch."""
    prior_means = prior_means_of(policy_mean)
    if policy_mean == "select" and not starts_with_posture(histories):
        prior_means = tuple(m for m in prior_means if m != "posture")
    return prior_means


def starts_with_posture(histories: Sequence[History]) -> bool:
    """Whether the histories' states begin with the latent posture (what the ``"posture"``
    prior mean reads)."""
    return policy_features(histories[0].policy_inputs)[0] == "posture"


def fit_policies(
    histories: Sequence[History],
    *,
    kernel: str = "se",
    seed: int = 0,
    restarts: int = 2,
    holdout_every: int = 5,
    noise: float | str = POLICY_NOISE_VARIANCE,
    prior_mean: str = "zero",
):
    """Fit the GP policy (type-II MAP of its kernel hyperparameters) and the linear baseline on
    the histories' training steps; ``noise`` is the GP's noise variance on standardised actions
    (of the residuals of ``prior_mean``, ``npimitate.models.gp_policy.POLICY_PRIOR_MEANS``), or
    ``"map"`` to fit it too (see ``POLICY_NOISE_VARIANCE``). The linear baseline is the paper's,
    whatever the GP's prior mean (a linear map of the state already contains the posture).

    Returns ``(gp_fit, linear_fit, holdout)`` with ``holdout = {gp, linear, n_train, n_test}``,
    the hold-out MSE of each on every ``holdout_every``-th step.
    """
    import jax

    from npimitate.inference.policy_fit import fit_gp_policy, fit_linear_policy, holdout_mse

    if prior_mean == "posture" and not starts_with_posture(histories):
        raise ValueError(
            f"prior_mean: 'posture' reads the state's latent posture, which the policy inputs "
            f"{histories[0].policy_inputs!r} do not have; use 'zero'"
        )
    train_s, train_a, test_s, test_a = stack_histories(histories, holdout_every)
    gp = fit_gp_policy(
        train_s, train_a, rng_key=jax.random.PRNGKey(seed),
        kernel_prior=kernel_prior(kernel, train_s.shape[1]), restarts=restarts,
        noise_prior=noise_prior(noise), prior_mean=prior_mean,
    )  # fmt: skip
    linear = fit_linear_policy(train_s, train_a)
    holdout = {
        "gp": holdout_mse(gp.predict, test_s, test_a),
        "linear": holdout_mse(linear.predict, test_s, test_a),
        "n_train": int(len(train_s)),
        "n_test": int(len(test_s)),
    }
    return gp, linear, holdout


def noise_prior(noise: float | str):
    """The ``noise_prior`` argument of ``fit_gp_policy`` for a noise variance or ``"map"``: the
    fixed variance, or ``None`` (the default prior, fitted)."""
    if check_policy_noise(noise) == "select":
        raise ValueError("policy_noise: 'select' is resolved by select_policy_noise, not here")
    return None if noise == "map" else float(noise)


def noise_variances(gp_fit) -> list[float]:
    """The noise variance of each action dimension of a fitted GP policy (standardised units),
    fixed or fitted."""
    return [float(h.get("noise_variance", gp_fit.noise_prior)) for h in gp_fit.hyperparameters]


def gate_threshold(variance: np.ndarray, margin: float = ENTROPY_MARGIN_NATS) -> float:
    """The entropy gate's threshold (nats): the largest joint predictive entropy over the rows of
    ``variance (n, d_a)`` (the policy's predictive variances on its histories' states) plus
    ``margin``."""
    from npimitate.inference.runtime_policy import gaussian_entropy

    entropy = gaussian_entropy(np.maximum(np.asarray(variance), 1e-300)).sum(axis=1)
    return float(np.max(entropy)) + margin


def policy_controller(latent_space, gp_fit, histories, nominal_actions, *,
                      margin=ENTROPY_MARGIN_NATS,
                      threshold=None) -> PolicyController:  # fmt: skip
    """The closed-loop controller of a fitted GP policy, with its entropy gate.

    The threshold (nats) defaults to the largest predictive entropy on the histories' own states
    plus ``margin``: the policy acts wherever it is about as sure as on its training data, and
    falls back to ``nominal_actions (T, d_a)`` elsewhere.
    """
    from npimitate.inference.runtime_policy import RuntimePolicy

    runtime = RuntimePolicy(gp_fit)
    if threshold is None:
        _, variance = runtime.batch(np.vstack([h.states for h in histories]))
        threshold = gate_threshold(variance, margin)
    features = policy_features(histories[0].policy_inputs)
    return PolicyController(
        latent_space, runtime, nominal_actions, threshold, cop_filter=COP_FILTER,
        phase_steps=len(nominal_actions) if "phase" in features else None, features=features,
    )  # fmt: skip


def stack_histories(histories: Sequence[History], holdout_every: int):
    """Stack histories and hold out every ``holdout_every``-th time step for the MSE comparison.

    Returns ``(train_states, train_actions, test_states, test_actions)``.
    """
    from npimitate.inference.policy_fit import holdout_split

    states = np.vstack([h.states for h in histories])
    actions = np.vstack([h.actions for h in histories])
    train, test = holdout_split(len(states), every=holdout_every)
    return states[train], actions[train], states[test], actions[test]


def kernel_prior(name: str, input_dim: int):
    """A GP-policy kernel template (with hyperparameter priors) by name; see ``KERNELS``."""
    import numpyro.distributions as dist

    from npimitate.models import kernels

    if name not in KERNELS:
        raise ValueError(f"kernel: expected one of {sorted(KERNELS)}, got {name!r}")

    def prior(cls, **extra):
        return cls(
            variance=dist.LogNormal(0.0, 1.0),
            lengthscale=dist.LogNormal(np.zeros(input_dim), 1.0).to_event(1),
            **extra,
        )

    if name == "se":
        return prior(kernels.SquaredExponential)
    if name == "matern32":
        return prior(kernels.Matern32)
    if name == "matern52":
        return prior(kernels.Matern52)
    if name == "rq":
        return prior(kernels.RationalQuadratic, alpha=dist.LogNormal(0.0, 1.0))
    return prior(kernels.SquaredExponential) + prior(kernels.Matern32)  # "se+matern32"


KERNELS = ("se", "matern32", "matern52", "rq", "se+matern32")
"""Kernel names of ``--kernel``: ARD squared exponential (the paper's eq. 5, default), Matern 3/2
and 5/2, rational quadratic, and the sum of SE and Matern 3/2; all with LogNormal priors on
standardised data (``npimitate.models.gp.default_kernel_prior``)."""


def parse_kernel_names(text: str) -> list[str]:
    """The kernel names of a comma-separated list such as ``"se,matern52"``, in its order.

    Raises ValueError naming the unknown ones (or an empty list) and the names of ``KERNELS``.
    """
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = sorted(set(names) - set(KERNELS)) if names else ["(none given)"]
    if unknown:
        raise ValueError(f"unknown kernels {unknown}; expected names of {list(KERNELS)}")
    return names


def open_loop_sweep(latent_space, plan: np.ndarray, masses_kg: Sequence[float], *,
                    servo: ServoProfile = COMPLIANT):  # fmt: skip
    """Execute one latent plan ``(T, d_a)`` open loop at each mass on the robot with ``servo``;
    returns a ``RolloutResult``."""
    from npimitate.sim.rollout import rollout

    targets = np.asarray(latent_space.decode(np.asarray(plan)), dtype=float)
    masses = np.asarray(masses_kg, dtype=float)
    return rollout(
        np.broadcast_to(targets, (len(masses),) + targets.shape).copy(), masses, servo=servo
    )


def policy_sweep(controller: PolicyController, masses_kg: Sequence[float], steps: int, *,
                 servo: ServoProfile = COMPLIANT):  # fmt: skip
    """Run the closed-loop controller at each mass on the robot with ``servo``.

    Returns ``(RolloutResult, actions (B, T, d_a), states (B, T, d_s), gated (B, T))``; rows of
    the controller records after a failure are padded with NaN.
    """
    from npimitate.sim.rollout import closed_loop

    results, actions, states, gated = [], [], [], []
    for mass in masses_kg:
        controller.reset()
        results.append(closed_loop(controller, np.array([mass]), steps, servo=servo))
        d_a = controller.nominal_actions.shape[1]
        a = np.full((steps, d_a), np.nan)
        s = np.full((steps, controller.state_dim), np.nan)
        g = np.zeros(steps, dtype=bool)
        n = len(controller.actions)
        a[:n], s[:n], g[:n] = controller.actions, controller.states, controller.gated
        actions.append(a)
        states.append(s)
        gated.append(g)
    merged = type(results[0])(
        *[
            None if values[0] is None else np.concatenate(values)
            for values in zip(*results, strict=True)
        ]
    )
    return merged, np.stack(actions), np.stack(states), np.stack(gated)


def fallback_share(gated: np.ndarray, fail_step: int) -> float:
    """Share of the executed control steps (up to and including a fall) at which the entropy
    gate handed control to the nominal plan; ``gated (T,)``."""
    steps = int(fail_step) + 1 if fail_step >= 0 else len(gated)
    return float(np.mean(np.asarray(gated[:steps], dtype=bool))) if steps else 0.0


BLEND_MIN_GAP = 0.25
"""``history_blend`` ignores the steps where the two histories' postures are closer than this
share of their median distance: there the blend is ill-defined (0/0 where they meet)."""


def history_blend(path: np.ndarray, lighter: np.ndarray, heavier: np.ndarray, *,
                  min_gap: float = BLEND_MIN_GAP) -> np.ndarray:  # fmt: skip
    """Where a closed-loop latent path lies between two histories, step by step: ``(T,)``, the
    projection of ``path[t] - lighter[t]`` onto ``heavier[t] - lighter[t]`` (0: the lighter
    history's posture, 1: the heavier one's; NaN at the steps ``min_gap`` leaves out and where
    ``path`` is NaN, i.e. after a fall).

    A policy that interpolates between its histories by the object's mass blends in proportion
    to it (0.5 halfway between the training masses); one that follows a history whatever the mass
    does not (docs/results.md, "The GP policy's kernel, seed by seed").
    ``path, lighter, heavier: (T, d)``.
    """
    arrays = {"path": path, "lighter": lighter, "heavier": heavier}
    arrays = {k: np.asarray(v, dtype=float) for k, v in arrays.items()}
    shapes = {k: v.shape for k, v in arrays.items()}
    if len(set(shapes.values())) != 1 or arrays["path"].ndim != 2:
        raise ValueError(f"history_blend: expected three (T, d) arrays of one shape, got {shapes}")
    gap = arrays["heavier"] - arrays["lighter"]
    norm2 = np.sum(gap**2, axis=1)
    keep = (norm2 > 0) & (norm2 >= (min_gap * np.median(np.sqrt(norm2))) ** 2)
    blend = np.sum((arrays["path"] - arrays["lighter"]) * gap, axis=1) / np.where(keep, norm2, 1.0)
    return np.where(keep, blend, np.nan)


def history_separation(histories: Sequence[History], latent_dim: int) -> float | None:
    """RMS over the steps of the (Euclidean) latent-posture distance between the lightest and
    the heaviest of ``histories`` (``None`` with one mass); with 2 latent dimensions it is
    sqrt(2) times a per-coordinate RMSE such as ``plan.json``'s ``latent_rmse_to_teacher``.
    Of 17 different CMU lift runs (0 and 1.0 kg), the policy covered every mass between the two
    in 8 of the 12 whose histories lay at most 0.76 latent units apart, and in none of the 5 with
    them 0.78 or more apart (docs/results.md, "Searching for the lift instead of the teacher")."""
    ordered = sorted(histories, key=lambda h: h.mass_kg)
    if ordered[0].mass_kg == ordered[-1].mass_kg:
        return None
    lighter = ordered[0].latent_postures[:, :latent_dim]
    heavier = ordered[-1].latent_postures[:, :latent_dim]
    return float(np.sqrt(np.mean(np.sum((heavier - lighter) ** 2, axis=1))))


def mean_history_blend(path: np.ndarray, lighter: np.ndarray, heavier: np.ndarray) -> float | None:
    """The one blend ``w`` that best places the whole path, ``path ~ lighter + w (heavier -
    lighter)`` in least squares over the steps ``history_blend`` defines: its per-step values
    weighted by the histories' squared distance, so the steps where they nearly meet count
    little. None if it defines no step."""
    blend = history_blend(path, lighter, heavier)
    keep = np.isfinite(blend)
    if not np.any(keep):
        return None
    weight = np.sum((np.asarray(heavier, float) - np.asarray(lighter, float)) ** 2, axis=1)[keep]
    return float(np.sum(weight * blend[keep]) / np.sum(weight))


def policy_vs_plan(latent_space, controller: PolicyController, nominal_actions: np.ndarray,
                   plan_mass_kg: float, plan_states: np.ndarray,
                   training_states: Sequence[np.ndarray] = (),
                   heavier_actions: np.ndarray | None = None,
                   servo: ServoProfile = COMPLIANT):  # fmt: skip
    """The paper's figure-6 comparison at an untrained mass: run the closed-loop policy and the
    open-loop nominal plan ``(T, d_a)`` at ``plan_mass_kg`` and measure each one's COP trace
    against that of a plan made for the mass (its executed ``plan_states (T, d_s)``, COP in
    column ``d_a``).

    ``training_states``: the lightest and the heaviest training plans' executed states (two
    ``(T, d_s)`` arrays, lightest first); with them the record also places the comparison plan,
    the policy and the open loop between the two (``mean_history_blend``), which says how much
    the comparison can tell: where the plan lies near the open loop's 0, the open loop's COP is
    near the plan's whatever the policy does (docs/results.md, "Why the policy's COP is not
    closer").

    ``heavier_actions``: the heaviest training plan ``(T, d_a)``; with it that plan is run open
    loop at the mass as well, and the record holds its COP RMSE (``cop_rmse_open_loop_heavier``)
    and, with ``training_states``, its blend (``history_blend["open_loop_heavier"]``): the second
    baseline that senses nothing, which on the CMU clip lifts the lighter masses too.

    Returns ``(record, runs)``: ``record`` has ``mass_kg``, ``cop_rmse_policy``,
    ``cop_rmse_open_loop`` and ``history_blend`` (``{plan, policy, open_loop}``, or None without
    two training plans); ``runs`` is a :class:`ComparisonRuns` of the rollouts behind it.
    """
    d = latent_space.latent_dim
    plan_states = np.asarray(plan_states, dtype=float)
    if plan_states.ndim != 2 or plan_states.shape[1] <= d:
        raise ValueError(
            f"plan_states: expected (T, d_s) with the COP in column {d}, got {plan_states.shape}"
        )
    mass = float(plan_mass_kg)
    controller.reset()
    policy_result, *_ = policy_sweep(controller, [mass], len(nominal_actions), servo=servo)
    policy_actions = controller.actions.copy()
    open_result = open_loop_sweep(latent_space, nominal_actions, [mass], servo=servo)
    heavier_result = None
    if heavier_actions is not None:
        heavier_result = open_loop_sweep(
            latent_space, np.asarray(heavier_actions), [mass], servo=servo
        )
    blends = None
    if len(training_states) == 2:
        lighter, heavier = (np.asarray(s, dtype=float)[:, :d] for s in training_states)
        paths = {
            "plan": plan_states[:, :d],
            "policy": latent_space.encode(policy_result.joint_angles[0]),
            "open_loop": latent_space.encode(open_result.joint_angles[0]),
        }
        if heavier_result is not None:
            paths["open_loop_heavier"] = latent_space.encode(heavier_result.joint_angles[0])
        blends = {
            k: mean_history_blend(np.asarray(p, dtype=float)[:, :d], lighter, heavier)
            for k, p in paths.items()
        }
    record = {
        "mass_kg": mass,
        "cop_rmse_policy": cop_rmse(policy_result.cop[0], plan_states[:, d]),
        "cop_rmse_open_loop": cop_rmse(open_result.cop[0], plan_states[:, d]),
        "history_blend": blends,
    }
    if heavier_result is not None:
        record["cop_rmse_open_loop_heavier"] = cop_rmse(heavier_result.cop[0], plan_states[:, d])
    return record, ComparisonRuns(policy_result, open_result, policy_actions, heavier_result)


class ComparisonRuns(NamedTuple):
    """The rollouts of one ``policy_vs_plan`` comparison (each a one-mass sweep result)."""

    policy: object
    open_loop: object
    policy_actions: np.ndarray
    """``(T, d_a)`` the latent actions the closed loop took."""
    open_loop_heavier: object | None
    """The heaviest training plan open loop, or None where it was not given."""


@dataclasses.dataclass(frozen=True)
class Teacher:
    """A demonstration, its latent posture space and the teacher path e_{1:T} ``(T, d)``."""

    demo: object
    latent: object
    path: np.ndarray


def load_teacher(
    demo: str = "synthetic", *, latent_dim: int = 2, seed: int = 0, **retargeting
) -> Teacher:
    """Load (and retarget) a demonstration and fit its latent posture space (section II-B).

    ``retargeting``: passed to :func:`npimitate.demonstration.load_demonstration`
    (``balance_limit``, ``speed_limit``), to try the demonstration without its balancing or
    pacing, or (``design``) the built-in lift with other key postures; the commands use the
    defaults."""
    import jax

    from npimitate.demonstration import load_demonstration
    from npimitate.inference.posture_fit import fit_latent_space

    demonstration = load_demonstration(demo, seed=seed, **retargeting)
    latent = fit_latent_space(
        demonstration.joint_angles, latent_dim, rng_key=jax.random.PRNGKey(seed)
    )
    path = np.asarray(latent.encode(demonstration.joint_angles), dtype=float)
    return Teacher(demonstration, latent, path)


@dataclasses.dataclass(frozen=True)
class PlanningRun:
    """One planning run of a mass (``plan_until_lift``): its result, its planning seed, and
    whether its plan does the demonstrated lift (``plan_completes_lift``)."""

    result: PlanningResult
    planning_seed: int
    completes_lift: bool


def plan_until_lift(
    mass: float, teacher_path: np.ndarray, latent_space, *, seed: int, attempts: int = 1,
    config: PlannerConfig | None = None, progress: ProgressCallback = silent, log=None,
    servo: ServoProfile = COMPLIANT,
) -> tuple[list[PlanningRun], int]:  # fmt: skip
    """Plan ``mass`` (``plan_for_mass`` with the lift test as ``accept``) until a plan does the
    lift or ``attempts`` runs are spent, each from the teacher, run k with planning seed
    ``seed + 100 k`` (``LiftExperimentConfig.plan_attempts``). Returns the runs and the index of
    the one kept: the first that lifts, else the first that stood, else the first. ``log``
    (a ``str -> None``) hears of each run planned again."""
    from npimitate.inference.planning import plan_for_mass

    runs, kept = [], None
    for attempt in range(attempts):
        result = plan_for_mass(
            float(mass), teacher_path, latent_space, seed=seed + 100 * attempt, config=config,
            progress=progress, accept=lift_test(latent_space, teacher_path), servo=servo,
        )  # fmt: skip
        lifts = plan_completes_lift(result, latent_space, teacher_path)
        runs.append(PlanningRun(result, seed + 100 * attempt, lifts))
        if kept is None or (result.stable and not runs[kept].result.stable):
            kept = attempt
        if lifts:
            return runs, attempt
        if attempt + 1 < attempts and log is not None:
            log(
                f"plan {mass:g} kg: no plan that does the lift after {result.plan_trials} "
                f"trials; planning again from the teacher (attempt {attempt + 2} of {attempts})"
            )
    return runs, kept


def plan_masses(
    teacher: Teacher,
    masses_kg: Sequence[float],
    *,
    config: PlannerConfig | None = None,
    seed: int = 0,
    progress: ProgressCallback = silent,
    attempts: int = 1,
    servo: ServoProfile = COMPLIANT,
) -> dict[float, PlanningResult]:
    """Plan for each mass (section II-C) as ``npimitate lift`` does (``plan_until_lift``, mass i
    from planning seed ``seed + 1000 (i + 1)``; ``lift`` uses 2 ``attempts``); returns mass ->
    the ``PlanningResult`` kept."""
    plans = {}
    for i, m in enumerate(masses_kg):
        runs, kept = plan_until_lift(
            m, teacher.path, teacher.latent, seed=seed + 1000 * (i + 1), attempts=attempts,
            config=config, progress=progress, servo=servo,
        )  # fmt: skip
        plans[float(m)] = runs[kept].result
    return plans


def cop_rmse(a: np.ndarray, b: np.ndarray) -> float:
    """RMSE between two COP traces ``(T,)`` over their common length."""
    n = min(len(a), len(b))
    return float(np.sqrt(np.mean((np.asarray(a[:n]) - np.asarray(b[:n])) ** 2)))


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
    from npimitate.lift_run import LiftRun
    from npimitate.runfolder import open_run_folder

    started = time.perf_counter()
    with open_run_folder(out, force=force) as folder:
        run = LiftRun(config, folder, progress=progress, log=log)
        return run.execute(started)
