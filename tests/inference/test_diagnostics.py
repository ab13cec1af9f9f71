"""InferenceData from SVI guides and MCMC, convergence summary, hold-out check, LOO guard."""

from __future__ import annotations

import warnings

import arviz as az
import jax
import numpy as np
import numpyro
import numpyro.distributions as dist
import optax
import pytest
from numpyro.infer import SVI, Trace_ELBO
from numpyro.infer.autoguide import AutoNormal

from npimitate.inference.diagnostics import (
    LOOUnreliableWarning,
    compare_loo,
    convergence_summary,
    gp_loo_log_likelihood,
    holdout_predictive_check,
    idata_from_guide,
    idata_from_mcmc,
    loo,
    loo_problems,
    posterior_checks,
)
from npimitate.inference.mcmc import run_nuts
from npimitate.models.gp import default_kernel_prior, default_noise_prior


def model(y):
    mu = numpyro.sample("mu", dist.Normal(0.0, 10.0))
    with numpyro.plate("n", y.shape[0]):
        numpyro.sample("y", dist.Normal(mu, 1.0), obs=y)


@pytest.fixture
def y(rng):
    return rng.normal(2.0, 1.0, size=50)


def test_idata_from_guide_has_groups_elbo_and_round_trips(y, tmp_path):
    guide = AutoNormal(model)
    svi = SVI(model, guide, optax.adam(0.05), Trace_ELBO())
    res = svi.run(jax.random.PRNGKey(0), 800, y, progress_bar=False)
    idata = idata_from_guide(
        model,
        guide,
        res.params,
        y,
        rng_key=jax.random.PRNGKey(1),
        num_samples=400,
        losses=res.losses,
    )
    assert {"posterior", "log_likelihood", "observed_data", "sample_stats"} <= set(idata.groups())
    post_mu = idata.posterior["mu"].values
    assert post_mu.shape == (1, 400)
    # Conjugate posterior: mean ~ ybar, sd ~ 1/sqrt(n).
    assert post_mu.mean() == pytest.approx(y.mean(), abs=0.05)
    assert post_mu.std() == pytest.approx(1 / np.sqrt(len(y)), rel=0.2)
    np.testing.assert_allclose(idata.sample_stats["elbo"].values, -np.asarray(res.losses))
    assert idata.log_likelihood["y"].shape == (1, 400, 50)
    path = tmp_path / "guide.nc"
    idata.to_netcdf(path, engine="h5netcdf")
    back = az.from_netcdf(path, engine="h5netcdf")
    np.testing.assert_allclose(back.posterior["mu"].values, post_mu)


def test_idata_from_mcmc_and_summary(y):
    mcmc = run_nuts(model, jax.random.PRNGKey(0), y, num_chains=2, num_warmup=200, num_samples=300)
    idata = idata_from_mcmc(mcmc)
    assert {"posterior", "sample_stats", "observed_data", "log_likelihood"} <= set(idata.groups())
    s = convergence_summary(idata)
    assert s["r_hat_max"] < 1.05 and s["divergences"] == 0 and s["draws"] == 600
    assert s["ess_bulk_min"] > 100 and s["ess_tail_min"] > 100


def test_holdout_check_is_calibrated_for_the_true_predictive(rng):
    S = rng.normal(size=(4000, 1))
    A = 2.0 * S + 0.5 * rng.normal(size=(4000, 1))
    ok = holdout_predictive_check(lambda s: (2.0 * s, np.full_like(s, 0.25)), S, A)
    assert ok["coverage"] == pytest.approx(0.9, abs=0.02)
    assert ok["standardised_rmse"] == pytest.approx(1.0, abs=0.05)
    over = holdout_predictive_check(lambda s: (2.0 * s, np.full_like(s, 0.01)), S, A)
    assert over["coverage"] < 0.5  # over-confident predictive is caught


def _gp_loo_idata(noise_variance, n=30, draws=200):
    """A 1-D GP on noisy ``sin(2x)`` (noise variance 0.01) with ``log_likelihood`` from
    ``gp_loo_log_likelihood``, for hyperparameter draws around a given noise variance: the draws
    stand in for a posterior (no NUTS, so the test is fast and deterministic)."""
    rng = np.random.default_rng(3)
    X = np.sort(rng.uniform(-2.0, 2.0, size=(n, 1)), axis=0)
    y = np.sin(2.0 * X[:, 0]) + 0.1 * rng.normal(size=n)
    shape = (2, draws // 2)
    post = {
        "a0.lengthscale": rng.lognormal(np.log(0.7), 0.1, size=shape + (1,)),
        "a0.variance": rng.lognormal(0.0, 0.1, size=shape),
        "a0.noise_variance": rng.lognormal(np.log(noise_variance), 0.1, size=shape),
    }
    ll = gp_loo_log_likelihood(
        post, X, y, kernel_prior=default_kernel_prior(1), noise_prior=default_noise_prior(),
        prefix="a0.",
    )  # fmt: skip
    return az.from_dict(posterior=post, log_likelihood={"a0.y": ll}, observed_data={"a0.y": y})


@pytest.mark.filterwarnings("ignore:Estimated shape parameter of Pareto:UserWarning")
def test_loo_warns_when_a_near_noiseless_gp_makes_it_unusable():
    near_noiseless = _gp_loo_idata(noise_variance=1e-6)
    with pytest.warns(LOOUnreliableWarning, match="hold-out MSE") as record:
        elpd = loo(near_noiseless, "a0.y")
    (message,) = [str(w.message) for w in record if w.category is LOOUnreliableWarning]
    assert "'a0.y'" in message and "Pareto k > 0.7" in message and "p_loo" in message
    assert elpd["p_loo"] > elpd["n_data_points"]
    noisy = _gp_loo_idata(noise_variance=1e-2)
    with pytest.warns(LOOUnreliableWarning, match=r"1 of 2 models: near-noiseless \(") as record:
        table = compare_loo({"near-noiseless": near_noiseless, "noisy": noisy}, var_name="a0.y")
    (message,) = [str(w.message) for w in record if w.category is LOOUnreliableWarning]
    assert "noisy (" not in message
    assert set(table.index) == {"near-noiseless", "noisy"}


def test_loo_is_quiet_for_a_noisy_gp():
    noisy = _gp_loo_idata(noise_variance=1e-2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither ours nor ArviZ's Pareto-k warning
        elpd = loo(noisy, "a0.y")
        compare_loo({"a": noisy, "b": _gp_loo_idata(noise_variance=2e-2)}, var_name="a0.y")
    assert not loo_problems(elpd)
    assert elpd["p_loo"] < elpd["n_data_points"]


def _draws_idata(rng, shift=0.0, diverging=0):
    """4 chains x 1000 independent draws of the posterior of ``mu`` given 50 N(mu, 1) observations
    under a N(0, 1) prior (chain 3 shifted by ``shift``), their log likelihood, and
    ``diverging`` divergent transitions."""
    y = rng.normal(size=50)
    mu = y.sum() / 51 + rng.normal(size=(4, 1000)) / np.sqrt(51)
    mu[3] += shift / np.sqrt(51)
    log_lik = -0.5 * (y - mu[..., None]) ** 2 - 0.5 * np.log(2 * np.pi)
    div = np.zeros((4, 1000), bool)
    div.flat[:diverging] = True
    return az.from_dict(
        posterior={"mu": mu}, log_likelihood={"y": log_lik}, sample_stats={"diverging": div},
        observed_data={"y": y},
    )  # fmt: skip


def test_posterior_checks_pass_mixed_chains_and_name_each_failure(rng):
    good = posterior_checks(_draws_idata(rng))
    assert good["passes"] and good["failures"] == []
    assert good["draws"] == 4000 and good["ess_bulk_min"] > 2000
    assert good["loo"]["y"]["pareto_k_max"] < 0.7 and good["loo"]["y"]["p_loo"] < 3

    stuck = posterior_checks(_draws_idata(rng, shift=3.0))  # three posterior sds
    assert not stuck["passes"] and stuck["r_hat_max"] > 1.1
    assert any(f.startswith("r-hat") for f in stuck["failures"])
    assert any(f.startswith("bulk ESS") for f in stuck["failures"])

    diverged = posterior_checks(_draws_idata(rng, diverging=3))
    assert diverged["failures"] == ["3 divergent transitions"]

    # 2 chains x 150 independent draws: ESS about 300, enough per chain, too few in all
    few = _draws_idata(rng)
    few = few.isel(chain=slice(0, 2), draw=slice(0, 150))
    short = posterior_checks(few)
    assert short["ess_bulk_min"] < 400 and "bulk ESS" in " ".join(short["failures"])
    assert any(f.endswith("< 400") for f in short["failures"])
