"""The planner's records: one ``TrialRecord`` per rollout, and the ``PlanningResult`` of
``npimitate.inference.planning.plan_for_mass`` with the checks of the model's prediction against
what an executed plan did (``predictive_coverage``, ``predictive_bias``)."""

from __future__ import annotations

import dataclasses

import numpy as np

from npimitate.inference.balance import BalanceEstimate
from npimitate.inference.planner_config import COP, PITCH_RATE, PlannerConfig
from npimitate.inference.svi import PlanPosterior
from npimitate.models.dynamics import SensorDynamics

# two-sided 90 % interval of a Gaussian
_Z90 = 1.6448536269514722


@dataclasses.dataclass(frozen=True)
class TrialRecord:
    """One rollout. ``kind`` is "explore" or "plan"; arrays over the T control steps.

    Attributes:
        actions: ``(T, d_a)`` latent actions; states: ``(T, d_s)`` observed (z1, z2, cop, pitch);
        joint_angles: ``(T, 25)``; failed, fail_step (-1 if none);
        predicted_mean, predicted_var: ``(T, d_s)`` the model's prediction for this action
            sequence (NaN for exploration rollouts).
        map_converged, map_steps: how the MAP that made a plan ended (``PlanFit``); None and 0
            for exploration rollouts.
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
    map_converged: bool | None = None
    map_steps: int = 0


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
        lean_dims: how many of the last latent axes are a lean of the legs (``lean_axes``).
        balance: the static holds' ``BalanceEstimate`` (the lean prior), or None.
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
    lean_dims: int = 0
    balance: BalanceEstimate | None = None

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
            "balance_holds": 0 if self.balance is None else self.balance.holds,
            "seconds": float(self.seconds),
            "latent_rmse_to_teacher": rmse,
            "mean_abs_cop": float(np.mean(np.abs(observed[:, COP]))),
            "mean_abs_gyro": float(np.mean(np.abs(observed[:, PITCH_RATE]))),
            "ppc_coverage_90": predictive_coverage(final, COP),
            "ppc_cop_bias_sd": predictive_bias(final, COP),
            # the low-rank SVI posterior: has its ELBO levelled off, and how ill-conditioned is
            # it (log10 of the learned model's amplification of a state error over the plan)
            "posterior": None if self.posterior is None else dict(self.posterior.diagnostics),
            "lean": self.lean_record(),
        }

    def lean_record(self) -> dict | None:
        """The lean of the legs: the prior the static holds gave (``BalanceEstimate.record``)
        beside the plan's own lean (the posterior mode), in rad; None without a lean axis."""
        if not self.lean_dims:
            return None
        lean = np.asarray(self.plan, dtype=float)[:, -1]
        return {
            "prior": None if self.balance is None else self.balance.record(),
            "prior_scale_rad": float(self.config.sigma_e * self.config.lean_scale),
            "plan_lean_rad": {"mean": float(lean.mean()), "max": float(lean.max())},
        }


def _predicted_and_observed(trial: TrialRecord, index: int):
    """``(observed, mean, sd)`` of state entry ``index`` over the trial's valid steps, or
    ``None`` where there is no prediction (exploration rollouts, a failure at step 0)."""
    steps = trial.fail_step if trial.failed and trial.fail_step >= 0 else len(trial.states)
    mean = trial.predicted_mean[:steps, index]
    if steps == 0 or not np.all(np.isfinite(mean)):
        return None
    return trial.states[:steps, index], mean, np.sqrt(trial.predicted_var[:steps, index])


def lean_axes(teacher: np.ndarray, lean_dims: int = 0) -> np.ndarray:
    """``(d_a,)`` bool: the lean axes of ``teacher (T, d_a)``, its last ``lean_dims`` (the axes a
    latent space added, ``LatentSpace.added_axes``); the leading ones are its posture."""
    d_a = np.asarray(teacher).shape[-1]
    if not isinstance(lean_dims, int | np.integer) or not 0 <= lean_dims < d_a:
        raise ValueError(f"lean_dims: expected an integer in [0, {d_a}), got {lean_dims!r}")
    return np.arange(d_a) >= d_a - lean_dims


def latent_scales(teacher: np.ndarray, config: PlannerConfig, lean_dims: int = 0) -> np.ndarray:
    """``(d_a,)`` the planner's latent scale per dimension of ``teacher (T, d_a)``: the teacher
    path's std (at least 1e-3) along its posture axes, ``config.lean_scale`` along its
    ``lean_dims`` lean axes."""
    std = np.asarray(teacher, dtype=float).std(0)
    return np.where(lean_axes(teacher, lean_dims), config.lean_scale, np.maximum(std, 1e-3))


def posture_dims(teacher: np.ndarray, lean_dims: int = 0) -> int:
    """How many leading dimensions of ``teacher (T, d_a)`` are its posture: all but the
    ``lean_dims`` lean axes after them."""
    return int(np.count_nonzero(~lean_axes(teacher, lean_dims)))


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


def final_plan_trial(trials, stable: bool) -> TrialRecord | None:
    """The last executed plan among ``trials`` that stood (``stable``) or the last at all."""
    plans = [t for t in trials if t.kind == "plan" and not (stable and t.failed)]
    return plans[-1] if plans else None
