"""How sure the robot is before it tries: per mass, a predicted probability that the GP policy
completes the lift, from the NUTS posterior over its hyperparameters, beside the rate measured
under small perturbations, and the Brier score of the one against the other.

**Predicted.** ``draws`` evenly thinned NUTS draws. Each draw's hyperparameters give a GP policy
conditioned on the MAP fit's own training steps (``GPPolicyPosterior.policy_from_draw``), with its
own entropy gate; it runs closed loop, unperturbed, at every mass. The prediction at a mass is the
share of the draws whose policy completes the lift. It carries what the robot does not know about
its policy's smoothness and noise, given the histories; nothing of the perturbations below.

**Measured.** The MAP policy, the one the robot runs, closed loop at every mass under ``runs``
small perturbations. Each is a smooth offset of the latent actions
(``npimitate.experiment.perturbation``) and an offset of every joint of the start posture, normal
with ``start_sigma_rad``. Every mass gets the same perturbations.

**Brier score.** The mean over masses and runs of (predicted - outcome)^2, with outcome 1 for a
completed lift. 0 is perfect; the constant forecast 0.5 scores 0.25. Beside it stands the score
of the forecast a single try gives: the MAP policy's own unperturbed outcome at the mass (1 if it
lifted, else 0). A posterior worth its draws scores below that.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import jax
import numpy as np

from npimitate.experiment.evaluation import policy_sweep
from npimitate.experiment.lift_criterion import completed_lifts
from npimitate.experiment.perturbation import PerturbedController, action_offsets
from npimitate.inference.keys import numpy_generator
from npimitate.progress import ProgressCallback, silent
from npimitate.sim.lift_task import STAND_POSE
from npimitate.sim.robot import COMPLIANT, ServoProfile
from npimitate.sim.rollout import closed_loop, run_episodes


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Predicted and measured lift success per mass.

    Attributes:
        masses_kg: the masses, in order.
        predicted: ``(draws, masses)`` whether each posterior draw's policy completed the lift.
        measured: ``(runs, masses)`` whether the MAP policy completed each perturbed lift.
        unperturbed: ``(masses,)`` whether the MAP policy completed the lift unperturbed.
        draws: the NUTS draws used (indices into the flattened chains).
        scale, start_sigma_rad: the perturbations' sizes.
    """

    masses_kg: list[float]
    predicted: np.ndarray
    measured: np.ndarray
    unperturbed: np.ndarray
    draws: list[int]
    scale: float
    start_sigma_rad: float

    @property
    def predicted_probability(self) -> np.ndarray:
        """``(masses,)`` the share of posterior draws whose policy completes the lift."""
        return self.predicted.mean(axis=0)

    @property
    def measured_rate(self) -> np.ndarray:
        """``(masses,)`` the share of perturbed lifts the MAP policy completes."""
        return self.measured.mean(axis=0)

    @property
    def brier(self) -> float:
        """Mean over masses and perturbed runs of (predicted probability - outcome)^2."""
        return brier_score(self.predicted_probability, self.measured)

    @property
    def brier_unperturbed(self) -> float:
        """The Brier score of the MAP policy's unperturbed outcome taken as the forecast."""
        return brier_score(self.unperturbed.astype(float), self.measured)

    def record(self) -> dict:
        """JSON-ready: per mass the prediction and the measured rate, the Brier score, and every
        draw's and run's outcome."""
        return {
            "masses_kg": [float(m) for m in self.masses_kg],
            "predicted_probability": [float(p) for p in self.predicted_probability],
            "measured_rate": [float(r) for r in self.measured_rate],
            "brier": self.brier,
            "unperturbed": [bool(v) for v in self.unperturbed],
            "brier_unperturbed": self.brier_unperturbed,
            "draws": [int(d) for d in self.draws],
            "runs": int(self.measured.shape[0]),
            "scale": float(self.scale),
            "start_sigma_rad": float(self.start_sigma_rad),
            "predicted": self.predicted.astype(bool).tolist(),
            "measured": self.measured.astype(bool).tolist(),
        }


def brier_score(probability, outcomes) -> float:
    """Brier score of a forecast ``probability (masses,)`` against ``outcomes (runs, masses)`` of
    0/1: the mean of (probability - outcome)^2 over every run and mass."""
    p = np.asarray(probability, dtype=float)
    y = np.asarray(outcomes, dtype=float)
    if y.ndim != 2 or y.shape[1] != p.shape[0]:
        raise ValueError(f"outcomes: expected shape (runs, {p.shape[0]}), got {y.shape}")
    if not np.all((p >= 0) & (p <= 1)):
        raise ValueError("probability: expected values in [0, 1]")
    return float(np.mean((p[None, :] - y) ** 2))


def thinned_draws(num_draws: int, count: int) -> list[int]:
    """``count`` evenly spaced indices of ``num_draws`` posterior draws (all of them if fewer)."""
    if count < 1:
        raise ValueError(f"count: expected at least 1 draw, got {count}")
    return sorted({int(i) for i in np.linspace(0, num_draws - 1, min(count, num_draws))})


def predicted_success(controller_of: Callable, posterior, states: np.ndarray, actions: np.ndarray,
                      masses_kg: Sequence[float], draws: Sequence[int], latent_space,
                      teacher: np.ndarray, *, steps: int, servo: ServoProfile = COMPLIANT,
                      progress: ProgressCallback = silent) -> np.ndarray:  # fmt: skip
    """``(draws, masses)``: whether each draw's policy (``posterior.policy_from_draw`` conditioned
    on ``states``, ``actions``), made a controller by ``controller_of(fit)``, completes the lift
    closed loop at each mass."""
    masses = np.asarray(masses_kg, dtype=float)
    out = np.zeros((len(draws), len(masses)), dtype=bool)
    for k, draw in enumerate(draws):
        progress("calibration: posterior draws", k, len(draws))
        controller = controller_of(posterior.policy_from_draw(draw, states, actions))
        result = policy_sweep(controller, masses, steps, servo=servo)[0]
        out[k] = completed_lifts(result, latent_space, teacher)
    progress("calibration: posterior draws", len(draws), len(draws))
    return out


def start_offsets(runs: int, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """``(runs, 25)`` normal offsets of the start posture's joints, standard deviation ``sigma``."""
    return rng.normal(0.0, sigma, size=(runs, len(STAND_POSE)))


def measured_success(controller, masses_kg: Sequence[float], latent_space, teacher: np.ndarray,
                     *, runs: int, scale: float, start_sigma_rad: float, key: jax.Array,
                     servo: ServoProfile = COMPLIANT,
                     progress: ProgressCallback = silent) -> np.ndarray:  # fmt: skip
    """``(runs, masses)``: whether ``controller`` completes the lift at each mass under each of
    ``runs`` perturbations (latent-action offsets of ``scale`` teacher-path standard deviations
    and start-posture offsets of ``start_sigma_rad``, from ``numpy_generator(key)``; the same at
    every mass)."""
    rng = numpy_generator(key)
    teacher = np.asarray(teacher, dtype=float)
    offsets = action_offsets(teacher, runs, scale, rng)
    starts = STAND_POSE[None, :] + start_offsets(runs, start_sigma_rad, rng)

    def lift(r, mass):
        def job(c):
            result = closed_loop(
                PerturbedController(c, offsets[r]), np.array([mass]), len(teacher),
                pose=starts[r], servo=servo,
            )  # fmt: skip
            return bool(completed_lifts(result, latent_space, teacher)[0])

        return job

    masses = [float(m) for m in masses_kg]
    progress("calibration: perturbed lifts", 0, runs)
    outcomes = run_episodes(
        controller, [lift(r, m) for r in range(runs) for m in masses],
        done=lambda i: progress("calibration: perturbed lifts", (i + 1) // len(masses), runs),
    )  # fmt: skip
    return np.array(outcomes, dtype=bool).reshape(runs, len(masses))


def calibrate(controller, controller_of: Callable, posterior, states, actions,
              masses_kg: Sequence[float], latent_space, teacher: np.ndarray, *, draws: int,
              runs: int, scale: float, start_sigma_rad: float, key: jax.Array,
              servo: ServoProfile = COMPLIANT,
              progress: ProgressCallback = silent) -> Calibration:  # fmt: skip
    """The ``Calibration`` of a MAP policy's ``controller`` against ``draws`` draws of its NUTS
    ``posterior`` (each made a controller by ``controller_of``) at ``masses_kg``."""
    chosen = thinned_draws(posterior.num_draws, draws)
    teacher = np.asarray(teacher, dtype=float)
    predicted = predicted_success(
        controller_of, posterior, states, actions, masses_kg, chosen, latent_space, teacher,
        steps=len(teacher), servo=servo, progress=progress,
    )  # fmt: skip
    measured = measured_success(
        controller, masses_kg, latent_space, teacher, runs=runs, scale=scale,
        start_sigma_rad=start_sigma_rad, key=key, servo=servo, progress=progress,
    )  # fmt: skip
    plain = policy_sweep(controller, np.asarray(masses_kg, dtype=float), len(teacher), servo=servo)
    unperturbed = np.array(completed_lifts(plain[0], latent_space, teacher), dtype=bool)
    return Calibration([float(m) for m in masses_kg], predicted, measured, unperturbed, chosen,
                       float(scale), float(start_sigma_rad))  # fmt: skip
