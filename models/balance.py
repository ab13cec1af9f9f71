"""Where the robot balances: the centre of pressure it senses holding a posture, against the lean
of its legs.

The robot holds postures of the demonstration at a few leans of the legs about the ankles and
reads the front-back centre of pressure (COP) each hold settles to (-1 over the heel pads, +1 over
the toe pads). Standing still, the COP is where the centre of mass falls over the feet, and
turning the body back about the ankles moves it back in proportion to the lean for the small
leans that keep the robot up. The model is one line per held posture ``k``:

    cop = alpha_k + beta_k * lean + eps,   eps ~ N(0, sigma^2)

with the slopes drawn around a shared one (the same legs turn the same body back). A hold that
tips the robot is censored, not dropped: its COP left the support, so it contributes
``P(cop > 1)`` (it fell forward) or ``P(cop < -1)`` (back). The lean at which a posture's COP is
``target`` is ``(target - alpha_k) / beta_k`` (``balancing_lean``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist

FELL_BACK, HELD, FELL_FORWARD = -1, 0, 1
"""How a hold ended (``outcome``): tipped over the heels, held, tipped over the toes."""


def cop_lean_model(
    posture: jnp.ndarray,
    lean: jnp.ndarray,
    cop: jnp.ndarray,
    outcome: jnp.ndarray,
    *,
    num_postures: int,
    slope_prior: tuple[float, float] = (0.0, 10.0),
    slope_spread: float = 1.0,
    noise_scale: float = 0.1,
) -> None:
    """COP of static holds against the lean: sites ``alpha (K,)``, ``slope_mean``, ``beta (K,)``,
    ``sigma``, and the observed ``cop`` of the holds that held.

    Args:
        posture: ``(N,)`` int, which of the ``num_postures`` held postures each hold held.
        lean: ``(N,)`` the hold's lean of the legs (rad).
        cop: ``(N,)`` the COP the hold settled to (read where it held; ignored where it fell).
        outcome: ``(N,)`` int, ``HELD``, ``FELL_FORWARD`` or ``FELL_BACK``.
        num_postures: ``K``.
        slope_prior: ``(loc, scale)`` of the Normal prior of the shared slope (COP per rad).
        slope_spread: the scale of each posture's slope about the shared one (a fixed scale:
            a fitted one collapses to 0 at the MAP of a hierarchical model).
        noise_scale: scale of the HalfNormal prior of the COP's scatter about its line.
    """
    slope_mean = numpyro.sample("slope_mean", dist.Normal(*slope_prior))
    with numpyro.plate("postures", num_postures):
        alpha = numpyro.sample("alpha", dist.Normal(0.0, 2.0))
        beta = numpyro.sample("beta", dist.Normal(slope_mean, slope_spread))
    sigma = numpyro.sample("sigma", dist.HalfNormal(noise_scale))
    mean = alpha[posture] + beta[posture] * lean
    held = outcome == HELD
    line = dist.Normal(mean, sigma)
    with numpyro.plate("holds", lean.shape[0]):
        with numpyro.handlers.mask(mask=held):
            numpyro.sample("cop", line, obs=jnp.where(held, cop, 0.0))
        # a tipped hold: the COP left the support at the side it fell to
        beyond_toes = jnp.log1p(-line.cdf(1.0) + 1e-12)
        beyond_heels = jnp.log(line.cdf(-1.0) + 1e-12)
        censored = jnp.where(
            outcome == FELL_FORWARD, beyond_toes, jnp.where(outcome == FELL_BACK, beyond_heels, 0.0)
        )
        numpyro.factor("tipped", censored)


def balancing_lean(alpha: jnp.ndarray, beta: jnp.ndarray, target: float = 0.0) -> jnp.ndarray:
    """The lean ``(K,)`` at which each posture's COP line reaches ``target``; NaN where the line
    does not fall with the lean (``beta >= 0``: leaning back does not move the COP back)."""
    return jnp.where(beta < 0, (target - alpha) / jnp.where(beta < 0, beta, -1.0), jnp.nan)
