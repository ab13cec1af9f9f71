"""Policy fitting: MAP recovers a known GP, NUTS converges and covers it, runtime path, gate."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from npimitate.inference.diagnostics import convergence_summary, holdout_predictive_check, loo
from npimitate.inference.policy_fit import (
    fit_gp_policy,
    holdout_split,
    sample_gp_policy,
)
from npimitate.inference.runtime_policy import EntropyGate, RuntimePolicy, gaussian_entropy
from npimitate.models.gp import condition
from npimitate.models.kernels import SquaredExponential

TRUE_LS = np.array([0.6, 1.5])
TRUE_NOISE = 0.01


def draw_gp(rng, n, outputs=2):
    """Data drawn from a known GP: unit variance, length scales TRUE_LS, noise TRUE_NOISE."""
    X = rng.uniform(-2.0, 2.0, size=(n, 2))
    K = np.asarray(SquaredExponential(1.0, TRUE_LS)(X, X)) + 1e-9 * np.eye(n)
    F = np.linalg.cholesky(K) @ rng.normal(size=(n, outputs))
    return X, F + np.sqrt(TRUE_NOISE) * rng.normal(size=(n, outputs))


def original_units(fit, j):
    h = fit.hyperparameters[j]
    sy2 = fit.action_scaler.scale[j] ** 2
    return h["lengthscale"] * fit.state_scaler.scale, h["noise_variance"] * sy2


def test_map_recovers_lengthscales_and_noise_and_restarts_agree(rng):
    X, Y = draw_gp(rng, 300)
    fit = fit_gp_policy(X, Y, rng_key=jax.random.PRNGKey(0), restarts=3)
    for j in range(2):
        ls, noise = original_units(fit, j)
        # Stated tolerance: 35 % on each length scale and on the noise variance (n = 300).
        np.testing.assert_allclose(ls, TRUE_LS, rtol=0.35)
        assert noise == pytest.approx(TRUE_NOISE, rel=0.35)
    assert fit.restarts_agree
    assert all(len(r.losses) == 3 for r in fit.restarts)


def test_map_is_the_numpyro_models_own_optimum(rng):
    """The fit's hyperparameters maximise gp_regression's log joint: SVI with an AutoDelta guide
    on the same model and standardised data, from its own random starts, finds the same point."""
    import optax

    from npimitate.inference.map import map_estimate
    from npimitate.models.gp import default_kernel_prior, default_noise_prior, gp_regression

    X, Y = draw_gp(rng, 60, outputs=1)
    fit = fit_gp_policy(X, Y, rng_key=jax.random.PRNGKey(0), restarts=2)
    Xs = np.asarray(fit.state_scaler.forward(X))
    ys = np.asarray(fit.action_scaler.forward(Y))[:, 0]
    svi = map_estimate(
        gp_regression, jax.random.PRNGKey(1), Xs, ys, restarts=4, num_steps=3000,
        optimizer=optax.adam(optax.exponential_decay(0.05, 3000, 1e-3)),
        kernel_prior=default_kernel_prior(2), noise_prior=default_noise_prior(),
    )  # fmt: skip
    for name, value in fit.hyperparameters[0].items():
        np.testing.assert_allclose(value, svi.params[name], rtol=2e-3, err_msg=name)


def test_length_scale_hops_leave_a_broad_optimum_for_the_higher_one():
    # A slow trend in x0 and a ripple in x1 (a tenth of x1's spread), almost noiseless. From the
    # prior medians L-BFGS settles where x1's ripple is noise (long x1 length scale); random
    # restarts rarely do better. A hop that shortens x1's length scale finds the optimum that
    # resolves the ripple.
    rng = np.random.default_rng(0)
    X = rng.uniform(-1.0, 1.0, size=(120, 2))
    y = np.sin(2 * X[:, 0]) + 0.3 * np.sin(16 * X[:, 1]) + 1e-3 * rng.normal(size=120)
    key = jax.random.PRNGKey(0)
    broad = fit_gp_policy(X, y[:, None], rng_key=key, restarts=1, hop_rounds=0)
    hopped = fit_gp_policy(X, y[:, None], rng_key=key, restarts=1)
    b, h = broad.restarts[0], hopped.restarts[0]
    assert not b.hopped and b.loss == pytest.approx(b.losses[b.best])
    assert h.hopped and h.loss < b.loss - 100.0  # nats of log posterior
    assert len(h.hop_losses) >= 1 and not hopped.restarts_agree
    summary = h.to_dict()
    assert summary["hopped"] and summary["restarts_agree"]  # one restart agrees with itself
    assert summary["loss"] == pytest.approx(min(summary["hop_losses"]))
    assert broad.hyperparameters[0]["lengthscale"][1] > 2.0  # x1 explained away
    assert hopped.hyperparameters[0]["lengthscale"][1] < 0.6
    assert (
        hopped.hyperparameters[0]["noise_variance"]
        < 1e-3
        < broad.hyperparameters[0]["noise_variance"]
    )
    X_new = rng.uniform(-1.0, 1.0, size=(200, 2))
    truth = np.sin(2 * X_new[:, 0]) + 0.3 * np.sin(16 * X_new[:, 1])
    errors = [np.mean((f.predict(X_new)[0][:, 0] - truth) ** 2) for f in (broad, hopped)]
    assert errors[1] < 0.1 * errors[0]
    with pytest.raises(ValueError, match="hop_rounds"):
        fit_gp_policy(X, y[:, None], rng_key=key, hop_rounds=-1)


def test_runtime_paths_equal_fit_predict_and_gate_falls_back(rng):
    X, Y = draw_gp(rng, 80)
    fit = fit_gp_policy(X, Y, rng_key=jax.random.PRNGKey(0), restarts=1)
    policy = RuntimePolicy(fit)
    states = np.array([[0.1, -0.3], [5.0, 5.0]])  # inside and far outside the data
    ref_mean, ref_var = fit.predict(states)
    for i, s in enumerate(states):
        for mean, var in (policy(s), policy.jax_call(s)):
            np.testing.assert_allclose(mean, ref_mean[i], atol=1e-10)
            np.testing.assert_allclose(var, ref_var[i], atol=1e-10)
    bm, bv = policy.batch(states)
    np.testing.assert_allclose(bm, ref_mean, atol=1e-10)
    threshold = float(np.sum(gaussian_entropy(ref_var[0]))) + 1.0
    gate = EntropyGate(policy, threshold)
    nominal = np.array([9.0, 9.0])
    near, far = gate(states[0], nominal), gate(states[1], nominal)
    assert near.confident and np.allclose(near.action, ref_mean[0])
    assert not far.confident and np.array_equal(far.action, nominal)
    assert not gate(states[1]).confident  # no nominal: mean, flagged unsure
    with pytest.raises(ValueError, match=r"state must have shape \(2,\)"):
        policy(np.zeros(3))


def test_fast_single_state_query_is_the_exact_gp_prediction(rng):
    """The NumPy one-state path (packed solves, folded constants, reused buffers) against
    ``GPPosterior.predict`` at, next to, between and far from the training states, with and
    without noise, and again with near-zero noise (K ill-conditioned, variance ~0 at the data)."""
    X, Y = draw_gp(rng, 150)
    fit = fit_gp_policy(X, Y, rng_key=jax.random.PRNGKey(0), restarts=1)
    Xs, Ys = fit.state_scaler.forward(X), fit.action_scaler.forward(Y)
    # With noise 1e-6, alpha ~ y / noise is ~1e6 and the mean's rounding error (eps |alpha|,
    # the same for the exact path's kernel rounding) stays ~1e-9 of the signal's scale.
    nearly_noiseless = dataclasses.replace(
        fit,
        posteriors=tuple(
            condition(p.kernel, 1e-6, Xs, Ys[:, j], mean=p.mean, check=False)
            for j, p in enumerate(fit.posteriors)
        ),
    )
    states = np.vstack(
        [
            X[:20],  # at training states
            X[:20] + 1e-6,  # next to them
            rng.uniform(-2.0, 2.0, size=(20, 2)),  # between them
            rng.uniform(-8.0, 8.0, size=(20, 2)),  # mostly far outside the data
        ]
    )
    for f in (fit, nearly_noiseless):
        # signal variance of each action dimension in original units: the scale of the tolerance
        signal = np.array([float(p.kernel.variance) for p in f.posteriors])
        signal = signal * fit.action_scaler.scale**2
        for include_noise in (False, True):
            policy = RuntimePolicy(f, include_noise=include_noise)
            assert policy._fast  # the SE kernel takes the NumPy path
            ref_mean, ref_var = f.predict(states, include_noise=include_noise)
            out = [policy(s) for s in states]
            mean, var = (np.array(o) for o in zip(*out, strict=True))
            assert np.max(np.abs(mean - ref_mean) / np.sqrt(signal)) < 1e-8
            assert np.max(np.abs(var - ref_var) / signal) < 1e-8
            assert np.all(var >= 0.0)
            # every call returns new arrays: the first answer survives the later calls
            np.testing.assert_array_equal(out[0][0], policy(states[0])[0])
            assert not np.shares_memory(out[0][0], out[1][0])
            assert not np.shares_memory(out[0][1], out[1][1])


def test_bad_policy_data_is_named(rng):
    X, Y = draw_gp(rng, 20)
    X[7, 0] = np.inf
    with pytest.raises(ValueError, match=r"states has non-finite .* 7"):
        fit_gp_policy(X, Y, rng_key=jax.random.PRNGKey(0))
    with pytest.raises(
        ValueError, match=r"states has shape \(20, 2\), actions has shape \(19, 2\)"
    ):
        fit_gp_policy(np.zeros((20, 2)), Y[:-1], rng_key=jax.random.PRNGKey(0))


@pytest.mark.slow
def test_nuts_converges_and_covers_the_truth(rng):
    X, Y = draw_gp(rng, 60, outputs=1)
    train, test = holdout_split(len(X))
    post = sample_gp_policy(
        X[train],
        Y[train],
        rng_key=jax.random.PRNGKey(1),
        num_chains=4,
        num_warmup=300,
        num_samples=400,
    )
    summary = convergence_summary(post.idata)
    assert summary["r_hat_max"] < 1.01, summary
    assert summary["divergences"] == 0
    assert summary["ess_bulk_min"] > 400
    for g in ("posterior", "sample_stats", "observed_data", "log_likelihood"):
        assert g in post.idata.groups()
    # Coverage of the truth: 95 % central intervals, in original units.
    ls = post.samples["a0.lengthscale"] * post.state_scaler.scale
    noise = post.samples["a0.noise_variance"] * post.action_scaler.scale[0] ** 2
    lo, hi = np.percentile(ls, [2.5, 97.5], axis=0)
    assert np.all((lo < TRUE_LS) & (TRUE_LS < hi)), (lo, hi)
    nlo, nhi = np.percentile(noise, [2.5, 97.5])
    assert nlo < TRUE_NOISE < nhi
    elpd = loo(post.idata, "a0.y")
    assert np.all(elpd.pareto_k.values < 0.7)
    ppc = holdout_predictive_check(lambda s: post.predict(s, include_noise=True), X[test], Y[test])
    assert 0.6 <= ppc["coverage"] <= 1.0 and ppc["mse"] < 0.1


def test_a_posterior_draw_is_a_runnable_policy(rng):
    X, Y = draw_gp(rng, 40)
    post = sample_gp_policy(
        X, Y, rng_key=jax.random.PRNGKey(2), num_chains=1, num_warmup=30, num_samples=10
    )
    assert post.num_draws == 10
    states = np.array([[0.2, 0.4], [-1.0, 1.5], [4.0, 4.0]])
    # One draw's mixture (max_draws=1 takes draw 0) is that draw's GP: the same numbers.
    ref_mean, ref_var = post.predict(states, max_draws=1)
    draw = post.policy_from_draw(0)
    mean, var = draw.predict(states)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-9)
    np.testing.assert_allclose(var, ref_var, atol=1e-9)
    runtime = RuntimePolicy(draw)
    np.testing.assert_allclose(runtime(states[1])[0], ref_mean[1], atol=1e-9)
    # Different draws are different policies (hyperparameters differ).
    other = post.policy_from_draw(9).predict(states)[1]
    assert not np.allclose(other, var)
    with pytest.raises(IndexError, match=r"\[0, 10\)"):
        post.policy_from_draw(10)
    # Conditioned on the very steps NUTS saw, given raw, a draw is the same policy.
    again = post.policy_from_draw(0, X, Y).predict(states)
    np.testing.assert_allclose(again[0], mean, atol=1e-9)
    np.testing.assert_allclose(again[1], var, atol=1e-9)
    # Conditioned on more steps, its variance shrinks nowhere less than zero: a GP's posterior
    # variance falls with every added input, whatever the targets.
    X2, Y2 = draw_gp(rng, 80)
    denser = post.policy_from_draw(0, np.vstack([X, X2]), np.vstack([Y, Y2])).predict(states)
    assert np.all(denser[1] <= var + 1e-12) and np.any(denser[1] < 0.9 * var)
    with pytest.raises(ValueError, match="both states and actions"):
        post.policy_from_draw(0, X, None)
    with pytest.raises(ValueError, match="expected states"):
        post.policy_from_draw(0, X[:, :1], Y)


def test_evidence_equals_sklearn_and_leave_one_out_refits(rng):
    from scipy.stats import norm
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, WhiteKernel
    from sklearn.gaussian_process.kernels import ConstantKernel as C

    X, Y = draw_gp(rng, 40)
    fit = fit_gp_policy(X, Y, rng_key=jax.random.PRNGKey(0), restarts=1, noise_prior=0.05)
    evidence = fit.evidence()
    Xs, Ys = fit.state_scaler.forward(X), fit.action_scaler.forward(Y)
    assert evidence["log_marginal_likelihood"].shape == evidence["loo_log_density"].shape == (2,)
    for j, h in enumerate(fit.hyperparameters):
        sk = GaussianProcessRegressor(
            C(float(h["variance"])) * RBF(np.asarray(h["lengthscale"])) + WhiteKernel(0.05),
            optimizer=None, alpha=1e-10,
        ).fit(Xs, Ys[:, j])  # fmt: skip
        assert evidence["log_marginal_likelihood"][j] == pytest.approx(
            sk.log_marginal_likelihood_value_, abs=1e-6
        )
        kernel = fit.kernels[j]
        total = 0.0
        for i in range(len(X)):
            keep = np.arange(len(X)) != i
            mu, var = condition(kernel, 0.05, Xs[keep], Ys[keep, j]).predict(
                Xs[i : i + 1], include_noise=True
            )
            total += norm.logpdf(Ys[i, j], float(mu[0]), np.sqrt(float(var[0])))
        assert evidence["loo_log_density"][j] == pytest.approx(total, abs=1e-6)
    # A fit that explains the data worse says so: the same data with shuffled actions.
    worse = fit_gp_policy(
        X, Y[rng.permutation(len(Y))], rng_key=jax.random.PRNGKey(0), restarts=1, noise_prior=0.05
    ).evidence()
    assert np.all(worse["loo_log_density"] < evidence["loo_log_density"] - 5.0)


def stepping_data(rng, n=60):
    """States (z1, z2, c) and actions that step from the posture: a = z + f(c)."""
    S = rng.normal(size=(n, 3))
    step = np.column_stack([0.3 * np.sin(2 * S[:, 2]), 0.2 * np.cos(S[:, 2])])
    return S, S[:, :2] + step + 0.01 * rng.normal(size=(n, 2))


def test_posture_prior_mean_is_the_zero_mean_gp_of_the_step(rng):
    """A GP with prior mean m(s) = z is the zero-mean GP of the residual a - z, plus z: the same
    hyperparameters and the same predictive distribution, everywhere."""
    S, A = stepping_data(rng)
    posture = fit_gp_policy(S, A, rng_key=jax.random.PRNGKey(0), noise_prior=1e-3,
                            prior_mean="posture")  # fmt: skip
    step = fit_gp_policy(S, A - S[:, :2], rng_key=jax.random.PRNGKey(0), noise_prior=1e-3)
    assert posture.prior_mean == "posture" and step.prior_mean == "zero"
    for hp, hs in zip(posture.hyperparameters, step.hyperparameters, strict=True):
        np.testing.assert_allclose(hp["lengthscale"], hs["lengthscale"], rtol=1e-6)
    query = np.vstack([rng.normal(size=(4, 3)), [[80.0, -70.0, 0.0]]])  # the last far from data
    (mp, vp), (ms, vs) = posture.predict(query), step.predict(query)
    np.testing.assert_allclose(mp, ms + query[:, :2], atol=1e-9)
    np.testing.assert_allclose(vp, vs, atol=1e-12)
    # Far from its data each GP reverts to its prior mean: the posture there, against the
    # zero-mean policy's average action.
    zero = fit_gp_policy(S, A, rng_key=jax.random.PRNGKey(0), noise_prior=1e-3)
    step_mean = (A - S[:, :2]).mean(0)
    np.testing.assert_allclose(mp[-1], query[-1, :2] + step_mean, atol=0.05)
    np.testing.assert_allclose(zero.predict(query[-1:])[0][0], A.mean(0), atol=0.05)


def test_a_deep_copy_answers_as_the_original_with_buffers_of_its_own(rng):
    """The NumPy path writes into views of one buffer; a copy (one per thread) must keep its
    views on its own buffer, or its answers go wrong."""
    import copy
    from concurrent.futures import ThreadPoolExecutor

    X, Y = draw_gp(rng, 80)
    policy = RuntimePolicy(fit_gp_policy(X, Y, rng_key=jax.random.PRNGKey(0), restarts=1))
    states = rng.normal(size=(200, 2))
    expected = [policy(s) for s in states]
    twin = copy.deepcopy(policy)
    assert twin._phi is not policy._phi and twin._phi_s.base is twin._phi
    with ThreadPoolExecutor(2) as pool:  # both at once, one instance each
        answers = list(pool.map(lambda p: [p(s) for s in states], [policy, twin]))
    for got in answers:
        for (m, v), (em, ev) in zip(got, expected, strict=True):
            np.testing.assert_array_equal(m, em)
            np.testing.assert_array_equal(v, ev)


def test_runtime_paths_add_the_posture_prior_mean(rng):
    S, A = stepping_data(rng)
    fit = fit_gp_policy(S, A, rng_key=jax.random.PRNGKey(0), restarts=1, prior_mean="posture")
    policy = RuntimePolicy(fit)
    states = np.array([[0.1, -0.3, 0.4], [5.0, 5.0, 0.0]])
    ref_mean, ref_var = fit.predict(states)
    for i, s in enumerate(states):
        for mean, var in (policy(s), policy.jax_call(s)):
            np.testing.assert_allclose(mean, ref_mean[i], atol=1e-10)
            np.testing.assert_allclose(var, ref_var[i], atol=1e-10)
    np.testing.assert_allclose(policy.batch(states)[0], ref_mean, atol=1e-10)
    assert np.allclose(policy(states[1])[0], states[1, :2], atol=0.5)  # holds the far posture


def test_a_posterior_of_the_posture_prior_mean_adds_it_back(rng):
    S, A = stepping_data(rng, 40)
    post = sample_gp_policy(S, A, rng_key=jax.random.PRNGKey(2), num_chains=1, num_warmup=30,
                            num_samples=10, prior_mean="posture")  # fmt: skip
    # the model saw the standardised residuals a - z
    np.testing.assert_allclose(post.action_scaler.inverse(post.actions), A - S[:, :2], atol=1e-9)
    states = np.array([[0.2, 0.4, -0.1], [7.0, -6.0, 0.0]])
    mean, var = post.predict(states, max_draws=1)
    draw = post.policy_from_draw(0)
    assert draw.prior_mean == "posture"
    np.testing.assert_allclose(draw.predict(states)[0], mean, atol=1e-9)
    np.testing.assert_allclose(mean[1], states[1, :2], atol=0.5)
