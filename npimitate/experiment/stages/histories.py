"""Stage 4: the training plans as the policy's histories, and the comparison mass's plan as a
whole history held out of training."""

from __future__ import annotations

from collections.abc import Sequence

from npimitate.experiment.histories import History, history_from_plan
from npimitate.experiment.stage_results import PlannedMass
from npimitate.sim.robot import ServoProfile


def histories_stage(
    plans: dict[float, PlannedMass], *, train_masses_kg: Sequence[float], compare_mass_kg: float,
    latent_dim: int, inputs: str, servo: ServoProfile,
) -> tuple[list[History], History | None]:  # fmt: skip
    """The histories of the training masses' plans (``history_from_plan`` with the policy's
    ``inputs``) and that of the comparison mass's plan where it is stable and not trained on
    (None otherwise)."""

    def history(m):
        return history_from_plan(plans[m].result, latent_dim, inputs=inputs, servo=servo)

    compare = plans.get(compare_mass_kg)
    held_out = None
    if compare is not None and compare.result.stable and compare_mass_kg not in train_masses_kg:
        held_out = history(compare_mass_kg)
    return [history(m) for m in train_masses_kg], held_out
