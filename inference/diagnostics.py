"""ArviZ InferenceData for NUTS and SVI results, convergence diagnostics, LOO and hold-out checks.

``idata_from_mcmc`` wraps ``az.from_numpyro``; ``idata_from_guide`` builds the same groups from
draws of a fitted SVI guide (ArviZ has no SVI converter) and stores the loss (negative ELBO) trace
in ``sample_stats`` along a ``step`` dimension. Save either with
``idata.to_netcdf(path, engine="h5netcdf")``.

``loo`` and ``compare_loo`` (``az.compare`` by PSIS-LOO) warn with ``LOOUnreliableWarning`` when
the estimate is unusable (many Pareto k > 0.7, or p_loo above the number of observations), as for
a GP policy whose fitted noise is near zero; hold-out MSE or K-fold is the comparison to use then.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping

import arviz as az
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from numpyro import handlers
from numpyro.infer import log_likelihood as numpyro_log_likelihood

from npimitate.models.gp import condition_traced, fill_kernel


def _observed_sites(model, args, kwargs) -> dict[str, np.ndarray]:
    tr = handlers.trace(handlers.seed(model, 0)).get_trace(*args, **kwargs)
    return {
        name: np.asarray(site["value"])
        for name, site in tr.items()
        if site["type"] == "sample" and site["is_observed"]
    }


def _add_group(idata: az.InferenceData, group: str, data: dict[str, np.ndarray], chained: bool):
    if not data:
        return idata
    ds = (
        az.dict_to_dataset(data)
        if chained
        else xr.Dataset(
            {
                k: xr.DataArray(v, dims=[f"{k}_dim_{i}" for i in range(np.ndim(v))])
                for k, v in data.items()
            }
        )
    )
    if group in idata.groups():
        del idata[group]
    idata.add_groups({group: ds})
    return idata


def idata_from_mcmc(
    mcmc,
    *,
    log_likelihood: dict[str, np.ndarray] | None = None,
    observed: dict[str, np.ndarray] | None = None,
) -> az.InferenceData:
    """InferenceData of a finished ``numpyro.infer.MCMC``: posterior, sample_stats (incl.
    ``diverging``), observed_data and log_likelihood.

    Args:
        log_likelihood: name -> pointwise log likelihood ``(chain, draw, n)`` to use instead of
            NumPyro's per-site one (needed where a site's likelihood does not factorise, e.g. a
            GP: see ``gp_loo_log_likelihood``).
        observed: name -> observed values, to replace the observed_data group.
    """
    idata = az.from_numpyro(mcmc, log_likelihood=log_likelihood is None)
    if log_likelihood is not None:
        _add_group(idata, "log_likelihood", log_likelihood, chained=True)
    if observed is not None:
        _add_group(idata, "observed_data", observed, chained=False)
    return idata


def idata_from_guide(
    model: Callable,
    guide: Callable,
    params: dict,
    *args,
    rng_key: jax.Array,
    num_samples: int = 1000,
    losses: np.ndarray | None = None,
    log_likelihood: bool = True,
    **kwargs,
) -> az.InferenceData:
    """InferenceData from a fitted SVI guide (``AutoNormal``, ``AutoLowRankMultivariateNormal``...).

    Args:
        model, guide, params: the model, the guide and ``svi_result.params``.
        *args, **kwargs: the model's arguments.
        rng_key: PRNG key for the guide draws.
        num_samples: number of draws (one chain).
        losses: the SVI loss trace (``svi_result.losses``, negative ELBO per step), stored in
            ``sample_stats["loss"]`` and ``sample_stats["elbo"]`` along dimension ``step``.
        log_likelihood: also compute NumPyro's per-site log likelihood of every draw.

    Groups: posterior (latent sites only), sample_stats (if ``losses``), observed_data,
    log_likelihood.
    """
    k_post, _ = jax.random.split(rng_key)
    draws = guide.sample_posterior(k_post, params, *args, sample_shape=(num_samples,), **kwargs)
    observed = _observed_sites(model, args, kwargs)
    posterior = {k: np.asarray(v)[None] for k, v in draws.items() if k not in observed}
    groups = {"posterior": posterior}
    if log_likelihood:
        ll = numpyro_log_likelihood(model, draws, *args, **kwargs)
        groups["log_likelihood"] = {k: np.asarray(v)[None] for k, v in ll.items()}
    idata = az.from_dict(**groups)
    _add_group(idata, "observed_data", observed, chained=False)
    if losses is not None:
        losses = np.asarray(losses, dtype=float)
        stats = xr.Dataset(
            {
                "loss": xr.DataArray(losses, dims=["step"]),
                "elbo": xr.DataArray(-losses, dims=["step"]),
            }
        )
        idata.add_groups({"sample_stats": stats})
    return idata


def convergence_summary(idata: az.InferenceData, var_names=None) -> dict[str, float]:
    """Worst-case diagnostics over the posterior: max r_hat, min bulk and tail ESS, divergences.

    Returns ``{"r_hat_max", "ess_bulk_min", "ess_tail_min", "divergences", "draws"}``.
    """
    rhat = az.rhat(idata, var_names=var_names)
    bulk = az.ess(idata, var_names=var_names, method="bulk")
    tail = az.ess(idata, var_names=var_names, method="tail")

    def extreme(ds, fn):
        return float(fn([float(fn(ds[v].values)) for v in ds.data_vars]))

    div = 0
    if "sample_stats" in idata.groups() and "diverging" in idata.sample_stats:
        div = int(idata.sample_stats["diverging"].values.sum())
    post = idata.posterior
    return {
        "r_hat_max": extreme(rhat, np.max),
        "ess_bulk_min": extreme(bulk, np.min),
        "ess_tail_min": extreme(tail, np.min),
        "divergences": div,
        "draws": int(post.sizes["chain"] * post.sizes["draw"]),
    }


#: Pareto k above which PSIS importance weights are unreliable for a point (Vehtari et al. 2017).
PARETO_K_BAD = 0.7
#: Share of points with k > ``PARETO_K_BAD`` from which ``loo`` and ``compare_loo`` warn.
PARETO_K_BAD_SHARE = 0.1

#: r-hat (rank-normalised, split) above which chains have not mixed (Vehtari et al. 2021).
R_HAT_MAX = 1.01
#: Bulk and tail ESS per chain below which the draws are too few to summarise the posterior.
ESS_PER_CHAIN_MIN = 100
#: Bulk and tail ESS below which the draws are too few, whatever the chains: Vehtari et al.
#: (2021) ask 100 per chain of at least four chains.
ESS_MIN = 400


def posterior_checks(
    idata: az.InferenceData,
    var_names=None,
    *,
    r_hat_max: float = R_HAT_MAX,
    ess_per_chain_min: float = ESS_PER_CHAIN_MIN,
    ess_min: float = ESS_MIN,
    max_bad_share: float = PARETO_K_BAD_SHARE,
) -> dict:
    """Every ArviZ check of an MCMC posterior, and whether it passes them all.

    ``convergence_summary`` (worst r-hat, worst bulk and tail ESS, divergences, draws) and, where
    ``idata`` has a ``log_likelihood`` group, PSIS-LOO's Pareto k per observed variable: the
    largest k and the share of points with k > ``PARETO_K_BAD``. ``failures`` names each check
    that fails (r-hat above ``r_hat_max``, an ESS below ``ess_per_chain_min`` per chain or below
``ess_min`` in all, any
    divergence, ``loo_problems``); ``passes`` is true when there are none. The numbers are plain
    floats and ints, for ``report.json``.
    """
    summary = convergence_summary(idata, var_names)
    chains = int(idata.posterior.sizes["chain"])
    failures = []
    if not summary["r_hat_max"] <= r_hat_max:  # NaN (one chain) fails too
        failures.append(f"r-hat {summary['r_hat_max']:.3f} > {r_hat_max}")
    least = max(ess_min, ess_per_chain_min * chains)
    for kind in ("bulk", "tail"):
        ess = summary[f"ess_{kind}_min"]
        if not ess >= least:
            failures.append(f"{kind} ESS {ess:.0f} < {least:.0f}")
    if summary["divergences"]:
        failures.append(f"{summary['divergences']} divergent transitions")
    loo_checks = {}
    if "log_likelihood" in idata.groups():
        for name in idata.log_likelihood.data_vars:
            with warnings.catch_warnings():  # the verdict is reported, not warned
                warnings.simplefilter("ignore")
                elpd = az.loo(idata, var_name=name, pointwise=True)
            k = np.asarray(elpd["pareto_k"]).ravel()
            loo_checks[name] = {
                "pareto_k_max": float(np.max(k)),
                "pareto_k_bad_share": float(np.mean(k > PARETO_K_BAD)),
                "p_loo": float(elpd["p_loo"]),
            }
            failures += [f"{name}: {p}" for p in loo_problems(elpd, max_bad_share=max_bad_share)]
    return {**summary, "loo": loo_checks, "failures": failures, "passes": not failures}


class LOOUnreliableWarning(UserWarning):
    """PSIS-LOO was computed but its estimate cannot be trusted (see ``loo_problems``)."""


def loo_problems(elpd, *, max_bad_share: float = PARETO_K_BAD_SHARE) -> list[str]:
    """Why a PSIS-LOO result (pointwise ``ELPDData``) is unusable; empty when it looks usable.

    Two checks: the share of points with Pareto k > 0.7 exceeds ``max_bad_share``, and the
    effective number of parameters ``p_loo`` exceeds the number of observations (for a GP policy
    the sign of near-zero fitted noise: the exact leave-one-out densities are extreme and vary
    wildly between draws).
    """
    problems = []
    n = int(elpd["n_data_points"])
    k = np.asarray(elpd["pareto_k"]).ravel() if "pareto_k" in elpd else np.array([])
    bad = int(np.sum(k > PARETO_K_BAD))
    if k.size and bad / k.size > max_bad_share:
        problems.append(
            f"Pareto k > {PARETO_K_BAD} for {bad} of {k.size} points ({100 * bad / k.size:.0f} %)"
        )
    p_loo = float(elpd["p_loo"])
    if p_loo > n:
        problems.append(f"p_loo = {p_loo:.3g} exceeds the {n} observations")
    return problems


def _warn_loo(problems: list[str], what: str) -> None:
    warnings.warn(
        f"PSIS-LOO is unreliable for {what}: {'; '.join(problems)}. Importance sampling fails "
        "here (for a GP policy this usually means the fitted noise variance is near zero, so "
        "leave-one-out densities are extreme); do not rank models by this ELPD. Compare them by "
        "hold-out MSE (npimitate.inference.policy_fit.holdout_mse) or K-fold cross-validation "
        "instead.",
        LOOUnreliableWarning,
        stacklevel=3,
    )


def loo(idata: az.InferenceData, var_name: str | None = None, *, warn: bool = True):
    """PSIS-LOO of ``idata`` (ArviZ ``ELPDData``: ``elpd_loo``, ``p_loo``, ``pareto_k``).

    Warns with ``LOOUnreliableWarning`` when ``loo_problems`` finds the estimate unusable
    (``warn=False`` to skip the check).
    """
    elpd = az.loo(idata, var_name=var_name, pointwise=True)
    if warn and (problems := loo_problems(elpd)):
        _warn_loo(problems, f"log likelihood {var_name!r}" if var_name else "this model")
    return elpd


def compare_loo(idatas: Mapping[str, az.InferenceData], var_name: str | None = None, **kwargs):
    """``az.compare`` by PSIS-LOO, with the ``loo`` reliability check on every model.

    One ``LOOUnreliableWarning`` names every model whose LOO is unusable and why. ``kwargs`` go
    to ``az.compare`` (``method``, ``scale``...). Returns its DataFrame.
    """
    elpds, failed = {}, []
    for name, idata in idatas.items():
        elpds[name] = az.loo(idata, var_name=var_name, pointwise=True)
        if problems := loo_problems(elpds[name]):
            failed.append(f"{name} ({'; '.join(problems)})")
    if failed:
        _warn_loo(failed, f"{len(failed)} of {len(elpds)} models")
    with warnings.catch_warnings():  # ArviZ 0.23 under pandas >= 3.1; not the caller's concern
        warnings.filterwarnings("ignore", message="The inplace keyword in DataFrame.sort_values")
        return az.compare(elpds, ic="loo", **kwargs)


def gp_loo_log_likelihood(
    samples: dict[str, np.ndarray],
    X,
    y,
    *,
    kernel_prior,
    noise_prior,
    prefix: str = "",
    jitter: float = 1e-10,
) -> np.ndarray:
    """Exact leave-one-out log densities ``log p(y_i | y_-i, theta)``, ``(chain, draw, n)``.

    A GP's likelihood does not factorise over observations, so the pointwise terms PSIS-LOO needs
    are these conditionals (R&W eq. 5.12), computed from one Cholesky factor per draw.

    Args:
        samples: site -> draws grouped by chain ``(chain, draw, ...)``.
        X: inputs ``(n, d)``; y: targets ``(n,)`` (the data the GP was sampled on).
        kernel_prior, noise_prior, prefix, jitter: as passed to ``gp_regression``.
    """
    X, y = jnp.asarray(X), jnp.asarray(y)
    names = [k for k in samples if k.startswith(prefix)]
    flat = {k: jnp.asarray(samples[k]).reshape((-1,) + np.shape(samples[k])[2:]) for k in names}
    chains, draws = np.shape(samples[names[0]])[:2]

    def one(values):
        kernel = fill_kernel(kernel_prior, values, prefix)
        noise = values.get(prefix + "noise_variance", noise_prior)
        return condition_traced(kernel, noise, X, y, jitter=jitter).loo_log_density(y)

    out = jax.jit(jax.vmap(one))(flat)
    return np.asarray(out).reshape(chains, draws, -1)


def holdout_predictive_check(
    predict: Callable, states_test, actions_test, *, level: float = 0.9
) -> dict[str, float]:
    """Posterior predictive check on held-out steps.

    Args:
        predict: ``states (m, d_s) -> (mean (m, d_a), variance (m, d_a))`` of *new observations*
            (noise included), e.g. ``GPPolicyPosterior.predict(..., include_noise=True)``.
        states_test, actions_test: held-out steps ``(m, d_s)``, ``(m, d_a)``.
        level: central interval probability for the coverage.

    Returns ``{"mse", "mean_log_predictive_density", "coverage", "level", "standardised_rmse"}``:
    coverage near ``level`` and a standardised RMSE near 1 mean calibrated uncertainty
    (Gaussian approximation of the predictive).
    """
    from scipy.stats import norm

    a = np.asarray(actions_test, dtype=float)
    mean, var = (np.asarray(v) for v in predict(np.asarray(states_test, dtype=float)))
    z = (a - mean) / np.sqrt(var)
    half = norm.ppf(0.5 + level / 2)
    return {
        "mse": float(np.mean((a - mean) ** 2)),
        "mean_log_predictive_density": float(np.mean(norm.logpdf(a, mean, np.sqrt(var)))),
        "coverage": float(np.mean(np.abs(z) <= half)),
        "level": float(level),
        "standardised_rmse": float(np.sqrt(np.mean(z**2))),
    }
