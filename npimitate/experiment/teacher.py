"""The teacher: a demonstration, its latent posture space (section II-B) and the teacher path
e_{1:T} in it."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from npimitate.experiment.demonstration import DEFAULT_DEMO, load_demonstration
from npimitate.experiment.run_keys import RunKeys
from npimitate.inference.keys import numpy_seed
from npimitate.inference.posture_fit import fit_latent_space
from npimitate.sim.joints import JOINT_LIMITS
from npimitate.sim.joints import lean_axis as lean_direction


@dataclasses.dataclass(frozen=True)
class Teacher:
    """A demonstration, its latent posture space and the teacher path e_{1:T} ``(T, d)``."""

    demo: object
    latent: object
    path: np.ndarray

    def balance_record(self) -> dict:
        """How the lift is balanced, for result files: the demonstration's balancing
        (``Demonstration.balance_record``) and ``lean_axis``, whether the planner may lean the
        legs back itself (``load_teacher``)."""
        return {**self.demo.balance_record(), "lean_axis": self.latent.added_axes > 0}


def load_teacher(
    demo: str = DEFAULT_DEMO, *, latent_dim: int = 2, seed: int = 0, lean_axis: bool = True,
    **retargeting,
) -> Teacher:
    """Load (and retarget) a demonstration and fit its latent posture space (section II-B).

    ``retargeting``: passed to :func:`npimitate.experiment.demonstration.load_demonstration`
    (``balance_limit``: the centre-of-mass comparison; ``speed_limit``: the pacing).
    ``seed``: the run's seed; the teacher draws from its
    stage key (``RunKeys.teacher``): a synthetic demonstration's jitter, then the latent fit.
    ``lean_axis`` (default True): add the lean of the legs about the ankles
    (``npimitate.sim.joints.lean_axis``, a direction in joint space) to the latent space as its
    last dimension, for the planner to balance with; the teacher path holds it at 0 (no lean),
    its other coordinates are the principal ones, and the planner learns the lean's prior from
    static holds (``npimitate.inference.balance``)."""
    jitter_key, latent_key = jax.random.split(RunKeys.from_seed(seed).teacher)
    demonstration = load_demonstration(demo, seed=numpy_seed(jitter_key), **retargeting)
    latent = fit_latent_space(demonstration.joint_angles, latent_dim, rng_key=latent_key,
                              joint_limits=JOINT_LIMITS)  # fmt: skip
    path = np.asarray(latent.encode(demonstration.joint_angles), dtype=float)
    if lean_axis:
        latent = latent.with_axis(lean_direction())
        path = np.column_stack([path, np.zeros(len(path))])
    return Teacher(demonstration, latent, path)
