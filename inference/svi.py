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
import jax.numpy as jnp
import numpy as np
import optax
from numpyro.infer import SVI, Predictive, Trace_ELBO
from numpyro.infer.autoguide import AutoContinuous, AutoLowRankMultivariateNormal
from numpyro.infer.initialization import init_to_value
from numpyro.infer.util import potential_energy

from npimitate.inference.compiled import CallSignature, ProgramCache, hashable, require_x64

SD_AGREEMENT = (0.8, 1.25)
"""Range of the ratio of the fitted widths from two starts that counts as the same width."""


@dataclasses.dataclass(frozen=True)
class PlanPosterior:
    """Low-rank Gaussian posterior over plans.

    Attributes:
        losses: ``(num_steps,)`` negative ELBO per step.
        draws: site name -> ``(num_draws, ...)`` draws of latent sites and deterministic sites
            (``actions (num_draws, T, d_a)``, ``state_mean (num_draws, T, d_s)``, ...).
        mean: site name -> the guide's location of the latent sites (``actions (T, d_a)``).
        params: the guide's fitted parameters.
        diagnostics: convergence checks (see ``fit_plan_posterior``); ``sd_over_init_scale`` is
            the median posterior standard deviation of the latent sites over the guide's
            starting scale.
    """

    losses: np.ndarray
    draws: dict[str, np.ndarray]
    mean: dict[str, np.ndarray]
    params: dict
    diagnostics: dict = dataclasses.field(default_factory=dict)


MIN_ELBO_WINDOW = 10


def elbo_trend(
    losses: np.ndarray, window: float = 0.1, *, min_window: int = MIN_ELBO_WINDOW
) -> dict:
    """Whether a (noisy) ELBO trace has levelled off.

    Compares the mean loss of the last ``window`` share of the steps with that of the window
    before it, in standard errors of their difference: ``change_se``. It is converged when the
    change is within 2 standard errors (a trace that is still falling is not). A step size
    decayed to nearly nothing levels a trace too, so read it beside ``sd_over_init_scale``.

    Returns ``{"converged": bool, "change_se": float, "window": int}``.
    """
    losses = np.asarray(losses, dtype=float)
    n = max(min_window, int(round(window * len(losses))))
    if losses.ndim != 1 or len(losses) < 2 * n:
        raise ValueError(
            f"losses: expected a 1-D trace of at least {2 * n} steps, got shape {losses.shape}"
        )
    before, last = losses[-2 * n : -n], losses[-n:]
    se = np.sqrt((before.var(ddof=1) + last.var(ddof=1)) / n)
    change = float((before.mean() - last.mean()) / se) if se > 0 else 0.0
    return {"converged": bool(abs(change) <= 2.0), "change_se": change, "window": int(n)}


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
    check_scale: float | None = None,
    guide: Callable = AutoLowRankMultivariateNormal,
    **kwargs,
) -> PlanPosterior:
    """Fit an autoguide (``AutoLowRankMultivariateNormal`` by default) to
    ``model(*args, **kwargs)`` by ``numpyro.infer.SVI`` and draw from it.

    Args:
        model: a NumPyro model, e.g. ``npimitate.models.dbn.planning_dbn``.
        rng_key: JAX PRNG key.
        init_values: site -> starting location of the guide (typically the MAP plan).
        rank: rank of the covariance factor (``AutoLowRankMultivariateNormal`` only).
        num_steps, learning_rate: Adam steps and step size (a number or an optax schedule).
        init_scale: initial posterior standard deviation in the unconstrained space.
        num_draws: number of guide draws returned (with the model's deterministic sites).
        check_scale: fit a second time from ``check_scale * init_scale`` and compare the fitted
            widths (``diagnostics["sd_ratio_between_starts"]``, the median ratio of the marginal
            standard deviations). None: one fit.
        guide: the autoguide class: ``AutoLowRankMultivariateNormal`` (a rank-``rank``
            covariance) or another of ``numpyro.infer.autoguide`` built as
            ``guide(model, init_loc_fn=..., init_scale=...)``, e.g. ``AutoNormal`` (independent
            marginals).

    ``PlanPosterior.diagnostics``: ``elbo_level`` and ``elbo_change_se`` (``elbo_trend``),
    ``sd_over_init_scale``, and ``converged``: with ``check_scale``, both ELBOs levelled off and
    both fits found the same width (ratio within ``SD_AGREEMENT``); None without it. ``khat``
    and ``khat_passes``: PSIS's Pareto k of the guide against the model over ``num_draws``
    draws (``pareto_khat``), and whether it is at most ``KHAT_MAX``.

    Calls with the same model, rank, step size, steps, draws and static arguments share one
    compiled program whatever the array arguments' values (``_compiled_fit``; pass the same
    schedule object to reuse it), so the check's second fit and later plans cost no compilation.

    Raises:
        ValueError: the ELBO turned non-finite.
    """
    require_x64()
    if rank < 1 or num_steps < 1 or num_draws < 1:
        raise ValueError(
            f"rank, num_steps and num_draws must be >= 1, got {rank}, {num_steps}, {num_draws}"
        )
    if check_scale is not None and not (check_scale > 0 and check_scale != 1):
        raise ValueError(f"check_scale: expected a positive factor other than 1, got {check_scale}")
    fit_key, draw_key = jax.random.split(rng_key)
    signature = CallSignature.of(args, kwargs)
    init_state, run_steps, draw_sites, log_weights, svi = _compiled_fit(
        model, guide, rank, learning_rate, num_steps, num_draws, signature
    )
    guide = svi.guide

    def fit(scale):
        state = init_state(fit_key, init_values or {}, scale, signature.dynamic)
        state, losses = run_steps(state, signature.dynamic)
        params = svi.get_params(state)
        losses = np.asarray(losses)
        if not np.all(np.isfinite(losses)):
            first = int(np.argmax(~np.isfinite(losses)))
            raise ValueError(f"plan posterior: the ELBO turned non-finite at step {first}")
        latent = guide.sample_posterior(draw_key, params, sample_shape=(num_draws,))
        # the width of the sampled sites only (the draws carry deterministic sites too)
        sites = [
            name for name, site in guide.prototype_trace.items()
            if site["type"] == "sample" and not site["is_observed"]
        ]  # fmt: skip
        sd = np.concatenate([np.ravel(np.asarray(latent[name]).std(0)) for name in sites])
        return params, losses, latent, sd

    params, losses, draws_latent, sd = fit(init_scale)
    khat = None
    if log_weights is not None:
        khat = pareto_khat(log_weights(jax.random.fold_in(draw_key, 2), params, signature.dynamic))
    draws = draw_sites(jax.random.fold_in(draw_key, 1), draws_latent, signature.dynamic)
    draws = {name: np.asarray(v) for name, v in {**draws, **draws_latent}.items()}
    # the guide is Gaussian in unconstrained space; its median is its location (the mean for
    # real-valued sites such as the actions)
    mean = {name: np.asarray(v) for name, v in guide.median(params).items()}
    trend = _trend(losses)
    diagnostics = {
        "elbo_level": trend["converged"],
        "elbo_change_se": trend["change_se"],
        "sd_over_init_scale": float(np.median(sd) / init_scale),
        "converged": None,  # not checked: one fit cannot tell a learned width from its start
        # PSIS's Pareto k of the guide against the model (pareto_khat); None: a guide that
        # is not one Gaussian over all sites
        "khat": khat,
        "khat_passes": None if khat is None else bool(khat <= KHAT_MAX),
    }
    if check_scale is not None:
        # the same fit from a starting width check_scale times larger: a fitted width is the
        # posterior's only if both starts reach it
        *_, check_losses, _, check_sd = fit(init_scale * check_scale)
        ratio = float(np.median(check_sd / sd))
        agree = SD_AGREEMENT[0] <= ratio <= SD_AGREEMENT[1]
        diagnostics.update(
            check_init_scale=float(init_scale * check_scale),
            sd_ratio_between_starts=ratio,
            converged=bool(trend["converged"] and _trend(check_losses)["converged"] and agree),
        )
    return PlanPosterior(
        losses=losses, draws=draws, mean=mean, params=params, diagnostics=diagnostics
    )


KHAT_MAX = 0.7
"""Pareto k of the importance weights ``p / q`` above which the guide is no usable approximation
of the posterior (Yao, Vehtari, Simpson & Gelman 2018, "Yes, but did it work?")."""


def pareto_khat(log_weights) -> float:
    """PSIS's Pareto k (``arviz.psislw``) of importance log weights ``log p - log q`` of draws
    from a guide ``q``; infinite where a weight is not finite. Below 0.5 the guide is a good
    approximation of ``p``, up to ``KHAT_MAX`` a usable one."""
    import arviz as az  # ArviZ is imported only where a check is made

    log_w = np.asarray(log_weights, dtype=float)
    if not np.all(np.isfinite(log_w)):
        return float("inf")
    _, khat = az.psislw(log_w - log_w.max())
    return float(np.asarray(khat))


_COMPILED = ProgramCache()


def _compiled_fit(
    model, guide_class, rank, learning_rate, num_steps, num_draws, signature: CallSignature
):
    """Jitted programs for ``fit_plan_posterior``, cached per (model, rank, step size, steps,
    draws, static arguments), so a second start and the plans of other masses (the same shapes)
    reuse them instead of compiling anew:

    - ``init_state(key, init_values, init_scale, dyn_leaves) -> svi_state``: the guide located at
      ``init_values`` with marginal widths ``init_scale``;
    - ``run_steps(svi_state, dyn_leaves) -> (svi_state, losses)``: ``num_steps`` SVI steps;
    - ``draw_sites(key, latent_draws, dyn_leaves) -> model sites`` at guide draws;
    - ``log_weights(key, params, dyn_leaves) -> (num_draws,)``: for an ``AutoContinuous`` guide
      (else None), ``log p(x(u), data) + log|J| - log q(u)`` at ``num_draws`` draws ``u ~ q`` in
      unconstrained space (``numpyro.infer.util.potential_energy``), PSIS's input;

    and the ``SVI`` whose guide they share. The guide's structure comes from the first call:
    a model whose latent supports depend on the values of array arguments is not supported.
    """
    key = (model, guide_class, rank, hashable(learning_rate), num_steps, num_draws,
           *signature.key())  # fmt: skip
    hit = _COMPILED.get(key)
    if hit is not None:
        return hit
    rebuild = signature.rebuilder()
    args, kwargs = rebuild(signature.dynamic)
    low_rank = guide_class is AutoLowRankMultivariateNormal
    guide = guide_class(model, rank=rank) if low_rank else guide_class(model)
    svi = SVI(model, guide, optax.adam(learning_rate), Trace_ELBO())
    svi.init(jax.random.PRNGKey(0), *args, **kwargs)  # sets the guide's structure up

    @jax.jit
    def init_state(rng_key, init_values, init_scale, dynamic):
        args, kwargs = rebuild(dynamic)
        located = init_to_value(values=init_values)
        if low_rank:
            start = guide_class(model, rank=rank, init_loc_fn=located)
            widths = {f"{guide.prefix}_scale": jnp.full(guide.latent_dim, init_scale)}
        else:
            start, widths = guide_class(model, init_loc_fn=located, init_scale=init_scale), None
        start_svi = SVI(model, start, optax.adam(learning_rate), Trace_ELBO())
        return start_svi.init(rng_key, *args, init_params=widths, **kwargs)

    @jax.jit
    def run_steps(state, dynamic):
        args, kwargs = rebuild(dynamic)
        return jax.lax.scan(lambda s, _: svi.update(s, *args, **kwargs), state, None, num_steps)

    @jax.jit
    def draw_sites(rng_key, latent, dynamic):
        args, kwargs = rebuild(dynamic)
        return Predictive(model, posterior_samples=latent)(rng_key, *args, **kwargs)

    log_weights = None
    if isinstance(guide, AutoContinuous):

        @jax.jit
        def log_weights(rng_key, params, dynamic):
            args, kwargs = rebuild(dynamic)
            posterior = guide.get_posterior(params)
            u = posterior.sample(rng_key, (num_draws,))

            def one(u):
                energy = potential_energy(model, args, kwargs, guide._unpack_latent(u))
                return -energy - posterior.log_prob(u)

            return jax.vmap(one)(u)

    programs = (init_state, run_steps, draw_sites, log_weights, svi)
    _COMPILED.put(key, programs)
    return programs


def _trend(losses: np.ndarray) -> dict:
    """``elbo_trend``, or "not levelled" for a trace too short to tell."""
    if len(losses) < 2 * MIN_ELBO_WINDOW:
        return {"converged": False, "change_se": float("nan"), "window": 0}
    return elbo_trend(losses)


def plan_inference_data(posterior: PlanPosterior, *, observed: dict | None = None):
    """ArviZ ``InferenceData`` from guide draws (ArviZ has no SVI converter).

    Groups: ``posterior`` (one chain of guide draws: ``actions``, and ``state_mean`` or the
    state-space DBN's ``states``, ...),
    ``sample_stats`` holding the negative-ELBO trace as ``loss`` over ``step`` (its attributes:
    ``PlanPosterior.diagnostics``, booleans as 0/1), and optionally ``observed_data``.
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
        "states": ["time", "state"],  # the state-space DBN's latent states
        "state_step_var": ["time", "state"],
    }
    idata = az.from_dict(posterior=posterior_vars, observed_data=observed or None, dims=dims)
    # netCDF attributes hold numbers and strings, not booleans or None (left out: not checked)
    attrs = {
        k: int(v) if isinstance(v, bool) else v
        for k, v in posterior.diagnostics.items()
        if v is not None
    }
    trace = xr.Dataset({"loss": ("step", posterior.losses)}, attrs=attrs)
    idata.add_groups({"sample_stats": trace})
    return idata
