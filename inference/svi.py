"""A posterior over plans by stochastic variational inference (section II-C, eq. 3).

The MAP plan (``npimitate.inference.map.map_estimate``, AutoDelta with restarts) is the paper's
answer; this module adds an approximate posterior ``q(a_{1:T})`` with an
``AutoLowRankMultivariateNormal`` guide, started at the MAP, so that the plan's uncertainty can be
inspected in ArviZ. The ELBO trace is kept.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import numpy as np
import optax
from numpyro.infer import SVI, Predictive, Trace_ELBO
from numpyro.infer.autoguide import AutoLowRankMultivariateNormal
from numpyro.infer.initialization import init_to_value


@dataclasses.dataclass(frozen=True)
class PlanPosterior:
    """Low-rank Gaussian posterior over plans.

    Attributes:
        losses: ``(num_steps,)`` negative ELBO per step.
        draws: site name -> ``(num_draws, ...)`` draws of latent sites and deterministic sites
            (``actions (num_draws, T, d_a)``, ``state_mean (num_draws, T, d_s)``, ...).
        mean: site name -> the guide's location of the latent sites (``actions (T, d_a)``).
        params: the guide's fitted parameters.
    """

    losses: np.ndarray
    draws: dict[str, np.ndarray]
    mean: dict[str, np.ndarray]
    params: dict


def fit_plan_posterior(
    model: Callable,
    rng_key: jax.Array,
    *args,
    init_values: dict | None = None,
    rank: int = 4,
    num_steps: int = 500,
    learning_rate: float | optax.Schedule = 0.01,
    init_scale: float = 0.01,
    num_draws: int = 100,
    **kwargs,
) -> PlanPosterior:
    """Fit ``AutoLowRankMultivariateNormal`` to ``model(*args, **kwargs)`` and draw from it.

    Args:
        model: a NumPyro model, e.g. ``npimitate.models.dbn.planning_dbn``.
        rng_key: JAX PRNG key.
        init_values: site -> starting location of the guide (typically the MAP plan).
        rank: rank of the covariance factor.
        num_steps, learning_rate: Adam steps and step size (a number or an optax schedule).
        init_scale: initial posterior standard deviation in the unconstrained space.
        num_draws: number of guide draws returned (with the model's deterministic sites).

    Raises:
        ValueError: the ELBO turned non-finite.
    """
    if rank < 1 or num_steps < 1 or num_draws < 1:
        raise ValueError(
            f"rank, num_steps and num_draws must be >= 1, got {rank}, {num_steps}, {num_draws}"
        )
    init_loc_fn = init_to_value(values=init_values) if init_values else None
    guide_kwargs = {"rank": rank, "init_scale": init_scale}
    if init_loc_fn is not None:
        guide_kwargs["init_loc_fn"] = init_loc_fn
    guide = AutoLowRankMultivariateNormal(model, **guide_kwargs)
    svi = SVI(model, guide, optax.adam(learning_rate), Trace_ELBO())
    fit_key, draw_key = jax.random.split(rng_key)
    result = svi.run(fit_key, num_steps, *args, progress_bar=False, **kwargs)
    losses = np.asarray(result.losses)
    if not np.all(np.isfinite(losses)):
        first = int(np.argmax(~np.isfinite(losses)))
        raise ValueError(f"plan posterior: the ELBO turned non-finite at step {first}")
    draws_latent = guide.sample_posterior(draw_key, result.params, sample_shape=(num_draws,))
    predictive = Predictive(model, posterior_samples=draws_latent)
    draws = predictive(jax.random.fold_in(draw_key, 1), *args, **kwargs)
    draws = {name: np.asarray(v) for name, v in {**draws, **draws_latent}.items()}
    # the guide is Gaussian in unconstrained space; its median is its location (the mean for
    # real-valued sites such as the actions)
    mean = {name: np.asarray(v) for name, v in guide.median(result.params).items()}
    return PlanPosterior(losses=losses, draws=draws, mean=mean, params=result.params)


def plan_inference_data(posterior: PlanPosterior, *, observed: dict | None = None):
    """ArviZ ``InferenceData`` from guide draws (ArviZ has no SVI converter).

    Groups: ``posterior`` (one chain of guide draws: ``actions``, ``state_mean``, ...),
    ``sample_stats`` holding the negative-ELBO trace as ``loss`` over ``step``, and optionally
    ``observed_data``.
    """
    import arviz as az
    import xarray as xr

    posterior_vars = {
        name: value[None]
        for name, value in posterior.draws.items()
        if name not in ("constraints", "final_pose")
    }
    dims = {
        "actions": ["time", "latent_dim"],
        "state_mean": ["time", "state"],
        "state_step_var": ["time", "state"],
    }
    idata = az.from_dict(posterior=posterior_vars, observed_data=observed or None, dims=dims)
    trace = xr.Dataset({"loss": ("step", posterior.losses)})
    idata.add_groups({"sample_stats": trace})
    return idata
