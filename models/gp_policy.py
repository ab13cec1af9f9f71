"""The nonparametric GP policy (section III): one independent GP per action dimension (eq. 4).

The policy maps a state ``s = (z1, z2, cop)`` (latent posture and front-back centre of pressure)
to the next latent posture ``a = (z1', z2')``. Each action dimension ``j`` has its own kernel and
noise hyperparameters (eq. 5); given them, its predictive distribution is eq. 6-8
(``npimitate.models.gp.GPPosterior``).

The GP's prior mean is a choice (``POLICY_PRIOR_MEANS``): the paper's constant, or the current
posture. With a mean function ``m`` the model below is run on the residual targets ``a - m(s)``
(``npimitate.inference.policy_fit`` subtracts it before and adds it back after), which is the
same GP: ``a ~ GP(m, k)`` exactly when ``a - m ~ GP(0, k)``.

The model here is written for *standardised* data (each state column and each action column
centred and scaled to unit standard deviation); ``npimitate.inference.policy_fit`` does the
scaling, which is what makes the default priors weakly informative for any units.
"""

from __future__ import annotations

import jax
import numpy as np
import numpyro.distributions as dist

from npimitate.models.gp import default_kernel_prior, default_noise_prior, gp_regression
from npimitate.models.kernels import Kernel

STATE_NAMES = ("z1", "z2", "cop")
"""The paper's state: two latent posture coordinates and the front-back COP."""

ACTION_NAMES = ("z1_next", "z2_next")
"""The paper's action: the next latent posture."""

POLICY_PRIOR_MEANS = ("zero", "posture")
"""Prior mean functions ``m(s)`` of the GP policy, ``a_j ~ GP(m_j(s), k_j)``:

- ``"zero"``: the paper's eq. 4, a constant (zero on standardised actions, i.e. the histories'
  mean action). Away from its histories the policy reverts to the average posture of the motion.
- ``"posture"``: the state's own latent posture, ``m(s) = (z1, z2)``, so the GP learns the step
  ``a_t - z_t`` the motion takes from where the robot is. Away from its histories the policy
  reverts to holding the current posture (plus the nearest histories' step).
"""


def action_prefix(j: int) -> str:
    """Site-name prefix of action dimension ``j``: ``"a0."``, ``"a1."``, ..."""
    return f"a{j}."


def policy_prior_mean(states, kind: str, action_dim: int) -> np.ndarray:
    """The prior mean ``m(s)`` of ``POLICY_PRIOR_MEANS`` kind ``kind`` at ``states (n, d_s)``, in
    the states' units: ``(n, action_dim)``. ``"posture"`` takes the first ``action_dim`` state
    columns, which are the latent posture in the policy's state (``STATE_NAMES``)."""
    states = np.asarray(states, dtype=float)
    if kind not in POLICY_PRIOR_MEANS:
        raise ValueError(f"prior_mean: expected one of {POLICY_PRIOR_MEANS}, got {kind!r}")
    if states.ndim != 2:
        raise ValueError(f"states: expected shape (n, d_s), got {states.shape}")
    if kind == "zero":
        return np.zeros((len(states), action_dim))
    if states.shape[1] < action_dim:
        raise ValueError(
            f"prior_mean 'posture': states {states.shape} have fewer columns than the "
            f"{action_dim} action dimensions"
        )
    return states[:, :action_dim].copy()


def gp_policy(
    states: jax.Array,
    actions: jax.Array | None = None,
    *,
    action_dim: int | None = None,
    kernel_prior: Kernel | None = None,
    noise_prior: dist.Distribution | float | None = None,
    jitter: float = 1e-10,
) -> None:
    """NumPyro model of the GP policy: ``actions[:, j] ~ GP(0, k_j)`` independently (eq. 4-8).

    Args:
        states: standardised states ``(n, d_s)``.
        actions: standardised actions ``(n, d_a)``, or None (then ``action_dim`` is required) to
            sample from the prior predictive.
        action_dim: ``d_a`` when ``actions`` is None.
        kernel_prior: kernel template with distribution leaves, shared by every action dimension
            (each dimension samples its own copy); default ARD squared exponential,
            ``npimitate.models.gp.default_kernel_prior``.
        noise_prior: prior of each dimension's noise variance sigma_n^2 (or a fixed float);
            default ``npimitate.models.gp.default_noise_prior``.
        jitter: fixed diagonal jitter in the likelihood.

    Sites: ``"a{j}." + kernel field path`` (e.g. ``"a0.lengthscale"``), ``"a{j}.noise_variance"``
    and the observed ``"a{j}.y"`` for each action dimension ``j``.
    """
    if actions is None and action_dim is None:
        raise ValueError("gp_policy needs actions (n, d_a) or action_dim when sampling")
    d_a = actions.shape[1] if actions is not None else action_dim
    kernel_prior = default_kernel_prior(states.shape[1]) if kernel_prior is None else kernel_prior
    noise_prior = default_noise_prior() if noise_prior is None else noise_prior
    for j in range(d_a):
        gp_regression(
            states,
            None if actions is None else actions[:, j],
            kernel_prior=kernel_prior,
            noise_prior=noise_prior,
            jitter=jitter,
            prefix=action_prefix(j),
        )
