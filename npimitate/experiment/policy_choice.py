"""The GP policy's choice: its noise variance and prior mean, held or selected by a closed-loop
check at the training masses (``select_policy_noise``), its fit on the histories
(``fit_policies``, with the linear baseline) and its closed-loop controller with the entropy gate
(``policy_controller``)."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import numpy as np

from npimitate.experiment.controller import PolicyController
from npimitate.experiment.evaluation import policy_sweep
from npimitate.experiment.histories import (
    COP_FILTER,
    History,
    policy_features,
    rest_foot_force,
    stack_histories,
    starts_with_posture,
)
from npimitate.experiment.lift_criterion import completed_lifts
from npimitate.inference.policy_fit import fit_gp_policy, fit_linear_policy, holdout_mse
from npimitate.inference.runtime_policy import RuntimePolicy, gaussian_entropy
from npimitate.models.kernels import kernel_prior
from npimitate.sim.robot import COMPLIANT, ServoProfile

# The entropy gate's threshold is the largest predictive entropy on the histories' own states plus
# this margin. Measured on four sets of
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
the histories, hands every step between them to the nominal plan."""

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
mean is its fallback, measured on the CMU clip's runs:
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
    0-0.3 kg) where the fixed 0.01 lifted nothing."""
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
                        key: jax.Array, kernel: str = "se", restarts: int = 2,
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
            histories, kernel=kernel, key=key, restarts=restarts,
            holdout_every=holdout_every, noise=noise, prior_mean=prior_mean,
        )  # fmt: skip
        controller = policy_controller(
            latent_space, fits[prior_mean, noise][0], histories, histories[0].actions,
            margin=margin, servo=servo,
        )  # fmt: skip
        result, *_ = policy_sweep(controller, masses, steps, servo=servo)
        return completed_lifts(result, latent_space, teacher)

    prior_mean, noise, tried = choose_policy(prior_means, grid, lifts)
    if (prior_mean, noise) not in fits:
        lifts(prior_mean, noise)
    return noise, tried, fits[prior_mean, noise]


def fit_policy_as_configured(latent_space, teacher: np.ndarray, histories: Sequence[History], *,
                             noise: float | str = DEFAULT_POLICY_NOISE,
                             policy_mean: str = DEFAULT_POLICY_MEAN,
                             **settings):  # fmt: skip
    """The GP policy of a ``policy_noise`` and ``policy_mean`` choice: selected closed loop at
    the training masses (``select_policy_noise``) where either is ``"select"``, else fitted
    (``fit_policies``). ``settings``: ``kernel``, ``key``, ``restarts``, ``holdout_every`` and,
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


def fit_policies(
    histories: Sequence[History],
    *,
    key: jax.Array,
    kernel: str = "se",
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
    if prior_mean == "posture" and not starts_with_posture(histories):
        raise ValueError(
            f"prior_mean: 'posture' reads the state's latent posture, which the policy inputs "
            f"{histories[0].policy_inputs!r} do not have; use 'zero'"
        )
    train_s, train_a, test_s, test_a = stack_histories(histories, holdout_every)
    gp = fit_gp_policy(
        train_s, train_a, rng_key=key,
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
    entropy = gaussian_entropy(np.maximum(np.asarray(variance), 1e-300)).sum(axis=1)
    return float(np.max(entropy)) + margin


def policy_description(
    gp_fit, *, trained_on_kg, kernel: str, inputs: str, mean: str, noise, noise_selection
) -> dict:
    """How a swept GP policy was made, for report.json's and evaluation.json's ``policy`` (beside
    the sweep's verdicts): the training masses, the kernel, the state, the prior-mean choice and
    the prior mean fitted, the noise choice, the fitted noise variances and the selection."""
    return {
        "trained_on_kg": [float(m) for m in trained_on_kg],
        "kernel": kernel,
        "inputs": inputs,
        "mean": mean,
        "prior_mean": gp_fit.prior_mean,
        "noise": noise,
        "noise_variance": noise_variances(gp_fit),
        "noise_selection": noise_selection,
    }


def policy_controller(latent_space, gp_fit, histories, nominal_actions, *,
                      margin=ENTROPY_MARGIN_NATS, threshold=None,
                      servo: ServoProfile = COMPLIANT) -> PolicyController:  # fmt: skip
    """The closed-loop controller of a fitted GP policy, with its entropy gate.

    The threshold (nats) defaults to the largest predictive entropy on the histories' own states
    plus ``margin``: the policy acts wherever it is about as sure as on its training data, and
    falls back to ``nominal_actions (T, d_a)`` elsewhere. A policy that reads the load is given
    the force the feet of the robot with ``servo`` sensed at rest (``rest_foot_force``).
    """
    runtime = RuntimePolicy(gp_fit)
    if threshold is None:
        _, variance = runtime.batch(np.vstack([h.states for h in histories]))
        threshold = gate_threshold(variance, margin)
    features = policy_features(histories[0].policy_inputs)
    return PolicyController(
        latent_space, runtime, nominal_actions, threshold, cop_filter=COP_FILTER,
        phase_steps=len(nominal_actions) if "phase" in features else None, features=features,
        rest_force_n=rest_foot_force(servo) if "load" in features else None,
    )  # fmt: skip
