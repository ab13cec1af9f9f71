"""One PRNG key per run, split into one key per stage: ``RunKeys.from_seed(seed)``.

Every stage draws from its own key, so that a change to how much one stage draws leaves the
others' draws as they were, and no stage's seed is another's plus an offset.
"""

from __future__ import annotations

import dataclasses

import jax


@dataclasses.dataclass(frozen=True)
class RunKeys:
    """The stage keys of one run's seed: ``jax.random.split(PRNGKey(seed))``, one per field."""

    teacher: jax.Array  # demonstration jitter (synthetic) and the latent space's fit
    plans: jax.Array  # one key per planned mass (``plan``), one per attempt (``plan_until_lift``)
    policy: jax.Array  # the policy fit's restarts
    nuts: jax.Array  # the NUTS policy posterior
    perturbations: jax.Array  # the perturbed runs of the robustness check
    calibration: jax.Array  # the calibration's perturbed runs

    @classmethod
    def from_seed(cls, seed: int) -> RunKeys:
        keys = jax.random.split(jax.random.PRNGKey(seed), len(dataclasses.fields(cls)))
        return cls(*keys)

    def plan(self, index: int) -> jax.Array:
        """The planning key of the run's ``index``-th planned mass."""
        return jax.random.fold_in(self.plans, index)
