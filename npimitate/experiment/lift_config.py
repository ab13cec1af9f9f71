"""The lift experiment's configuration, ``LiftExperimentConfig``: the paper's masses by default,
the planner's settings, the policy's choices and the evaluation's, checked when made, and the
``npimitate lift`` command line that makes it (``command_line``)."""

from __future__ import annotations

import dataclasses

import numpy as np

from npimitate.experiment.demonstration import DEFAULT_DEMO, check_retargeting
from npimitate.experiment.histories import DEFAULT_POLICY_INPUTS, policy_features
from npimitate.experiment.holding import HOLDING_KG
from npimitate.experiment.policy_choice import (
    DEFAULT_POLICY_MEAN,
    DEFAULT_POLICY_NOISE,
    ENTROPY_MARGIN_NATS,
    POLICY_NOISE_GRID,
    check_policy_mean,
    check_policy_noise,
)
from npimitate.inference.planner_config import PlannerConfig
from npimitate.models.kernels import KERNELS
from npimitate.sim.robot import COMPLIANT, SERVO_PROFILES, ServoProfile, validate_mass

# The paper's masses: train on 0 and 1.0 kg, compare at 0.5 kg. The sweeps go past what the
# robot holds (the holding map: no posture near the offering pose holds 2.0 kg still), so that a
# range ends where the robot fails, not where the sweep ends.
DEFAULT_TRAIN_KG: tuple[float, ...] = (0.0, 1.0)
DEFAULT_COMPARE_KG: float = 0.5
FULL_SWEEP_KG: tuple[float, ...] = tuple(float(m) for m in np.round(np.arange(0.0, 2.501, 0.1), 3))
QUICK_SWEEP_KG: tuple[float, ...] = tuple(float(m) for m in np.arange(0.0, 2.501, 0.25))
CALIBRATION_KG: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5)
BASELINE_PERTURBED_KG: tuple[float, ...] = CALIBRATION_KG


MASS_LISTS: dict[str, int] = {"train_masses_kg": 10, "sweep_masses_kg": 200,
                              "calibration_masses_kg": 50, "baseline_masses_kg": 50}  # fmt: skip
"""The configuration's mass lists and the most masses each may hold."""

COUNTS: dict[str, tuple[int, int]] = {
    "seed": (0, 2**32 - 1),
    "latent_dim": (1, 8),
    # each attempt's planning seed is the run's + 1000 (mass index + 1) + 100 attempt
    "plan_attempts": (1, 10),
    "probe_attempts": (1, 10),
    "policy_restarts": (1, 20),
    "holdout_every": (2, 100),
    "nuts_chains": (1, 8),
    "nuts_warmup": (1, 20_000),
    "nuts_samples": (0, 20_000),
    "nuts_points": (2, 2_000),
    "holding_grid": (0, 25),
    "perturbed_runs": (0, 1_000),
    "calibration_draws": (0, 1_000),
    "calibration_runs": (0, 1_000),
    "baseline_runs": (0, 1_000),
}
"""The configuration's integer settings and their ranges (both ends included)."""


def _finite_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value)


def check_count(value, name: str, lowest: int, highest: int) -> int:
    """``value`` if it is an integer (not a bool) in ``[lowest, highest]``, else a ``ValueError``
    naming ``name`` and the range."""
    if not isinstance(value, int) or isinstance(value, bool) or not lowest <= value <= highest:
        raise ValueError(f"{name}: expected an integer {lowest}-{highest}, got {value!r}")
    return value


def check_mass_list(values, name: str, longest: int = 200) -> tuple[float, ...]:
    """``values`` as a tuple of floats if it is a sequence of 1 to ``longest`` masses, each a
    number (not a bool) that ``validate_mass`` accepts, else a ``ValueError`` naming ``name``."""
    if isinstance(values, str) or not hasattr(values, "__len__"):
        raise ValueError(f"{name}: expected a list of masses in kg, got {values!r}")
    if not 1 <= len(values) <= longest:
        raise ValueError(f"{name}: expected 1-{longest} masses, got {len(values)}")
    for m in values:
        if not isinstance(m, int | float | np.number) or isinstance(m, bool):
            raise ValueError(f"{name}: expected masses in kg (numbers), got {m!r}")
        validate_mass(m, name=name)
    return tuple(float(m) for m in values)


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
            (0 samples: skipped). 2 x 1200 draws after 300 warm-up steps passed r-hat 1.01 and
            bulk and tail ESS 400 on 8 of 8 seeds' histories where 2 x 600 passed on 7
            (docs/results.md, "The posteriors' checks").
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
        probe_attempts: planning runs of the probe's mass (as ``plan_attempts``; its plan trains
            nothing, and its verdict says how many runs found none). One by default: on the
            default run of seed 0 the probe's three runs of 10 trials, each MAP run to its
            tolerance, took 602 of the run's 967 s and found no plan (docs/results.md, "Speed").
        holding_grid: points per axis of the grid over the lift test's disc around the offering
            pose, each held still with every swept mass (``npimitate.experiment.holding``): the
            heaviest mass the robot can end a lift with. 0 skips it.
        perturbed_runs: runs of the heaviest training mass under small smooth perturbations of
            the latent actions, by the policy closed loop and by that mass's plan open loop, the
            same perturbations for both (``npimitate.experiment.perturbation``); 0 skips them.
        perturbation_scale: the perturbations' size, in teacher-path standard deviations.
        calibration_masses_kg: masses of the calibration (``npimitate.experiment.calibration``): at
            each, the share of ``calibration_draws`` NUTS draws whose policy completes the lift,
            against the share of ``calibration_runs`` perturbed lifts the MAP policy completes
            (latent-action offsets of ``perturbation_scale`` and start-posture offsets of
            ``start_sigma_rad`` per joint); ``calibration_draws`` 0 (or no NUTS) skips it.
        baseline_masses_kg, baseline_runs: every controller of ``npimitate.experiment.baselines``
            (the plans open loop, the nearest plan by sensed load, the linear policy, the GP with
            its COP frozen, the GP policy) runs ``baseline_runs`` perturbed lifts at each of
            these masses, with the perturbations of the calibration (``perturbation_scale``,
            ``start_sigma_rad``), the same for every controller; 0 runs: unperturbed only.
        filmstrip: render the paper's figure 7.
        servo: the robot's joint servos (``sim.robot.ServoProfile``): ``COMPLIANT`` (default,
            as modelled in ``hoap2.xml``) or ``RIGID`` (the paper's simulator), from
            ``SERVO_PROFILES``; ``docs/robot.md``. Reported as ``report.json["robot"]``.
        retargeting: ``npimitate.experiment.teacher.load_teacher`` options: ``balance_limit`` and
            ``speed_limit`` of the demonstration (a value None switches the rule off) and
            ``lean_axis`` (the planner's lean of the legs); empty: their defaults. Recorded as
            ``report.json["demo"]`` ``balance`` and ``pace``.
    """

    demo: str = DEFAULT_DEMO
    seed: int = 0
    latent_dim: int = 2
    train_masses_kg: tuple[float, ...] = DEFAULT_TRAIN_KG
    compare_mass_kg: float = DEFAULT_COMPARE_KG
    sweep_masses_kg: tuple[float, ...] = FULL_SWEEP_KG
    planner: PlannerConfig = dataclasses.field(default_factory=PlannerConfig)
    plan_attempts: int = 3
    kernel: str = "se"
    policy_restarts: int = 2
    policy_noise: float | str = DEFAULT_POLICY_NOISE
    policy_mean: str = DEFAULT_POLICY_MEAN
    holdout_every: int = 5
    nuts_chains: int = 2
    nuts_warmup: int = 300
    nuts_samples: int = 1200
    nuts_points: int = 120
    entropy_threshold: float | None = None
    entropy_margin: float = ENTROPY_MARGIN_NATS
    policy_inputs: str = DEFAULT_POLICY_INPUTS
    probe_limit: bool = True
    probe_attempts: int = 1
    holding_grid: int = 7
    perturbed_runs: int = 20
    perturbation_scale: float = 0.1
    calibration_masses_kg: tuple[float, ...] = CALIBRATION_KG
    calibration_draws: int = 8
    calibration_runs: int = 20
    start_sigma_rad: float = 0.02
    baseline_masses_kg: tuple[float, ...] = BASELINE_PERTURBED_KG
    baseline_runs: int = 10
    filmstrip: bool = True
    servo: ServoProfile = COMPLIANT
    retargeting: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.demo, str) or not self.demo:
            raise ValueError(f"demo: expected a demonstration name or path, got {self.demo!r}")
        for name, longest in MASS_LISTS.items():
            check_mass_list(getattr(self, name), name, longest)
        validate_mass(self.compare_mass_kg, name="compare_mass_kg")
        for name, (lowest, highest) in COUNTS.items():
            check_count(getattr(self, name), name, lowest, highest)
        for name in ("probe_limit", "filmstrip"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: expected true or false, got {getattr(self, name)!r}")
        for name in ("kernel", "policy_mean", "policy_inputs"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"{name}: expected a name, got {getattr(self, name)!r}")
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel: expected one of {list(KERNELS)}, got {self.kernel!r}")
        threshold = self.entropy_threshold
        if threshold is not None and not _finite_number(threshold):
            raise ValueError(
                f"entropy_threshold: expected a finite number of nats or none, got {threshold!r}"
            )
        if not (_finite_number(self.entropy_margin) and 0 <= self.entropy_margin <= 100):
            raise ValueError(
                f"entropy_margin: expected a number of nats 0-100, got {self.entropy_margin!r}"
            )
        if self.calibration_draws and not (self.calibration_runs and self.calibration_masses_kg):
            raise ValueError(
                "calibration_runs, calibration_masses_kg: a calibration (calibration_draws > 0) "
                "needs at least one perturbed run and one mass"
            )
        if not (_finite_number(self.start_sigma_rad) and 0 <= self.start_sigma_rad <= 0.5):
            raise ValueError(
                f"start_sigma_rad: expected a number 0-0.5 rad, got {self.start_sigma_rad!r}"
            )
        if not (_finite_number(self.perturbation_scale) and 0 < self.perturbation_scale <= 10):
            raise ValueError(
                f"perturbation_scale: expected a number > 0 and at most 10, got "
                f"{self.perturbation_scale!r}"
            )
        if isinstance(self.policy_noise, bool):
            raise ValueError(f"policy_noise: expected 'select', 'map' or a variance > 0, got "
                             f"{self.policy_noise!r}")  # fmt: skip
        check_policy_noise(self.policy_noise)
        check_policy_mean(self.policy_mean)
        if self.holding_grid == 1:
            raise ValueError("holding_grid: expected 0 (off) or 2-25 points per axis, got 1")
        if not isinstance(self.servo, ServoProfile):
            raise TypeError(f"servo: expected a ServoProfile, got {type(self.servo).__name__}")
        unknown = set(self.retargeting) - {"balance_limit", "speed_limit", "lean_axis"}
        if unknown:
            raise ValueError(
                f"retargeting: expected the options balance_limit, speed_limit and lean_axis, got "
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
            "filmstrip": lambda v: "--no-filmstrip",
        }
        other = False
        for field in dataclasses.fields(self):
            value, default = getattr(self, field.name), getattr(base, field.name)
            if field.name in ("sweep_masses_kg", "calibration_masses_kg", "baseline_masses_kg"):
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
        """A small configuration for tests, notebooks and ``--quick`` (a few minutes on 2 cores):
        a small planner without plan posteriors, coarse sweeps, short NUTS (too short to pass
        its checks, so no calibration), and the policy's noise held at the largest of
        ``POLICY_NOISE_GRID``."""
        settings = dict(
            sweep_masses_kg=QUICK_SWEEP_KG,
            planner=PlannerConfig.quick(),
            policy_restarts=2,
            # the noise that "select" tries first, held: no closed-loop selection over the grid
            policy_noise=max(POLICY_NOISE_GRID),
            nuts_chains=2,
            # short NUTS: its ESS falls short of the checks' 400, so --quick runs no calibration
            nuts_warmup=100,
            nuts_samples=100,
            nuts_points=60,
            probe_limit=False,
            holding_grid=5,
            perturbed_runs=4,
            calibration_masses_kg=(0.0, 0.5, 1.0),
            calibration_draws=3,
            calibration_runs=3,
            baseline_masses_kg=(0.0, 0.5, 1.0, 1.5),
            baseline_runs=4,
        )
        settings.update(overrides)
        return cls(**settings)

    def swept_masses(self) -> list[float]:
        """The evaluation sweeps' masses. The training masses are always swept: "does the policy
        hold what it was trained on" must be measured, not inferred from the neighbouring masses
        of a coarse sweep."""
        return sorted({float(m) for m in (*self.sweep_masses_kg, *self.train_masses_kg)})

    def planned_masses(self) -> list[float]:
        """The masses a run plans, in planning order: the training masses, then the comparison
        mass."""
        return list(dict.fromkeys([*self.train_masses_kg, self.compare_mass_kg]))

    def holding_masses(self) -> list[float]:
        """The masses the holding map holds: ``HOLDING_KG`` up to the heaviest swept mass, that
        one, and every planned mass."""
        top = max(self.swept_masses())
        return sorted({float(m) for m in (*HOLDING_KG, top, *self.planned_masses()) if m <= top})
