"""GP policy vs scikit-learn's GaussianProcessRegressor on histories of the paper's shape.

    python benchmarks/gp_policy.py --out FILE.json [--restarts 2] [--sklearn-restarts 4]
        [--skip-sparse] [--plan RUN/plans/0p00kg --plan RUN/plans/0p50kg]

With ``--plan`` folders (written by ``npimitate plan`` or ``npimitate lift``) the histories are
the planner's, with the state (z1, z2, cop, phase); without,
two synthetic histories (masses 0 and 1 kg, T = 219 steps, state (z1, z2, cop) -> action = next
latent posture, n = 438) stand in. Every 5th step is held out.
Both libraries fit one GP per action dimension (ARD squared exponential + white noise), each with
its own default search: npimitate ``--restarts`` starts then length-scale hops, scikit-learn
``--sklearn-restarts`` starts. The hold-out MSE is the median over the ``--repeats`` warm
fits, each with its own seed (both marginal likelihoods are multimodal on planner histories, so
the optimum a fit reaches can depend on it); ``holdout_mse_by_seed`` has every seed's. Writes
the fit and query times side by side, plus extras (batch throughput, the JAX single-state path,
sklearn with one start, the sparse hold-out curve) and the machine's floor for the query: one
product with a dense 440 x 440 float64 matrix, timed in the same run (``floor_us``,
``query_over_floor``), so that query times from different days of a shared machine compare.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import click
import jax
import numpy as np

import npimitate
from npimitate.inference.policy_fit import (
    fit_gp_policy,
    fit_linear_policy,
    fit_sparse_gp_policy,
    holdout_mse,
    holdout_split,
)
from npimitate.inference.runtime_policy import RuntimePolicy

T = 219


def synthetic_histories(
    rng: np.random.Generator, masses=(0.0, 1.0), steps: int = T
) -> tuple[np.ndarray, np.ndarray]:
    """Histories of a planner-like lift: ``states (M*T, 3)``, ``actions (M*T, 2)``.

    The nominal latent path is a smooth arc; a heavier object pushes the COP forward, and the
    plan leans back against it (a nonlinear feedback the policy must learn). The state's posture
    is the previous action plus tracking noise.
    """
    states, actions = [], []
    t = np.arange(steps) / steps
    for m in masses:
        phase = np.pi * t
        nominal = np.stack([1.5 * np.cos(phase), 0.8 * np.sin(phase)], axis=1)
        cop = 0.35 * m * np.sin(phase) ** 2 + 0.08 * np.sin(6 * phase)
        cop = cop + 0.01 * rng.normal(size=steps)
        # The plan leans back against a forward COP, more strongly mid-lift: nonlinear feedback.
        lean = np.stack([-0.5 * np.tanh(5 * cop), 0.9 * np.sin(4 * phase) * cop], axis=1)
        act = np.roll(nominal, -1, axis=0) + lean
        act[-1] = act[-2]
        z = np.vstack([nominal[:1], act[:-1]]) + 0.005 * rng.normal(size=(steps, 2))
        states.append(np.column_stack([z, cop]))
        actions.append(act + 0.01 * rng.normal(size=(steps, 2)))
    return np.vstack(states), np.vstack(actions)


def _sklearn_fit(S, A, restarts, seed=0):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, WhiteKernel
    from sklearn.gaussian_process.kernels import ConstantKernel as C

    models = []
    for j in range(A.shape[1]):
        kernel = C(1.0) * RBF(np.ones(S.shape[1])) + WhiteKernel(0.01)
        gp = GaussianProcessRegressor(
            kernel, normalize_y=True, n_restarts_optimizer=restarts - 1, random_state=seed
        )
        models.append(gp.fit(S, A[:, j]))
    return models


def _sklearn_predict(models, S):
    out = [m.predict(S, return_std=True) for m in models]
    return np.stack([o[0] for o in out], 1), np.stack([o[1] ** 2 for o in out], 1)


def _per_call_us(fn, arg, repeats: int, blocks: int = 7) -> tuple[float, float]:
    """Mean time per call (us) of ``fn(arg)`` in ``blocks`` timed blocks: ``(best, median)``.

    On this shared virtual machine the same loop measures from about 35 to 60 us from one second
    to the next (frequency and neighbours), so the best block, as ``timeit`` recommends, is the
    cost of the code and the median block what a control loop may see.
    """
    for _ in range(min(repeats, 200)):  # warm caches and branch predictors
        fn(arg)
    per_block = max(repeats // blocks, 1)
    means = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(per_block):
            fn(arg)
        means.append((time.perf_counter() - t0) / per_block)
    return float(np.min(means) * 1e6), float(np.median(means) * 1e6)


@click.command()
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option(
    "--restarts",
    default=2,
    show_default=True,
    help="npimitate's restarts per output (its default; length-scale hops follow)",
)
@click.option(
    "--sklearn-restarts",
    default=4,
    show_default=True,
    help="scikit-learn's optimiser starts per output",
)
@click.option("--skip-sparse", is_flag=True, help="skip the 100k-point sparse fit")
@click.option("--seed", default=0, show_default=True)
@click.option("--repeats", default=3, show_default=True, help="timed repeats of the warm fits")
@click.option(
    "--plan",
    "plans",
    multiple=True,
    type=click.Path(exists=True, file_okay=False),
    help="a plan folder whose history is training data (repeat); default synthetic",
)
def main(
    out: Path,
    restarts: int,
    sklearn_restarts: int,
    skip_sparse: bool,
    seed: int,
    repeats: int,
    plans,
) -> None:
    npimitate.configure()
    rng = np.random.default_rng(seed)
    if plans:
        from npimitate.experiment.plan_records import load_histories

        histories = load_histories(plans, phase=True)
        S = np.vstack([h.states for h in histories])
        A = np.vstack([h.actions for h in histories])
    else:
        S, A = synthetic_histories(rng)
    train, test = holdout_split(len(S))
    S_tr, A_tr, S_te, A_te = S[train], A[train], S[test], A[test]
    result: dict = {"n_train": int(len(train)), "n_holdout": int(len(test)), "restarts": restarts,
                    "sklearn_restarts": sklearn_restarts,
                    "histories": [str(p) for p in plans] or "synthetic"}  # fmt: skip

    t0 = time.perf_counter()
    fit = fit_gp_policy(S_tr, A_tr, rng_key=jax.random.PRNGKey(seed), restarts=restarts)
    cold = time.perf_counter() - t0
    # Warm fits and sklearn fits: median of `repeats` runs (the machine may be shared).
    # Both marginal likelihoods are multimodal on planner histories, and which optimum a fit
    # reaches can depend on its seed: the hold-out MSE is reported for every repeat's seed.
    warm_times, sk_times, sk1_times = [], [], []
    mse_np, mse_sk, hopped, runs = [], [], [], []
    for r in range(repeats):
        t0 = time.perf_counter()
        fit = fit_gp_policy(S_tr, A_tr, rng_key=jax.random.PRNGKey(seed + 1 + r), restarts=restarts)
        warm_times.append(time.perf_counter() - t0)
        mse_np.append(holdout_mse(fit.predict, S_te, A_te))
        hopped.append([bool(rep.hopped) for rep in fit.restarts])
        runs.append(sum(len(rep.losses) + len(rep.hop_losses) for rep in fit.restarts))
        t0 = time.perf_counter()
        sk = _sklearn_fit(S_tr, A_tr, sklearn_restarts, seed + r)
        sk_times.append(time.perf_counter() - t0)
        mse_sk.append(holdout_mse(lambda s, sk=sk: _sklearn_predict(sk, s), S_te, A_te))
        t0 = time.perf_counter()
        _sklearn_fit(S_tr, A_tr, 1, seed + r)
        sk1_times.append(time.perf_counter() - t0)
    warm, sk_time, sk1_time = (float(np.median(x)) for x in (warm_times, sk_times, sk1_times))
    result["fit_s"] = {
        "npimitate": warm,
        "npimitate_cold": cold,
        "sklearn": sk_time,
        "sklearn_one_start": sk1_time,
    }
    result["restarts_agree"] = bool(fit.restarts_agree)
    result["hops_improved_by_seed"] = hopped
    # L-BFGS runs of a whole fit (restarts and hops, all outputs); scikit-learn's are
    # sklearn_restarts per output
    result["lbfgs_runs_by_seed"] = runs

    policy = RuntimePolicy(fit)
    state = S_te[0]
    m_np, v_np = policy(state)
    m_jx, v_jx = policy.jax_call(state)
    m_ref, v_ref = fit.predict(state[None])
    result["query_paths_max_abs_diff"] = float(
        max(
            np.abs(m_np - m_ref[0]).max(),
            np.abs(v_np - v_ref[0]).max(),
            np.abs(m_jx - m_ref[0]).max(),
            np.abs(v_jx - v_ref[0]).max(),
        )
    )
    (q_np, q_np_med), (q_jax, _), (q_sk, q_sk_med) = (
        _per_call_us(policy, state, 7000),
        _per_call_us(policy.jax_call, state, 2100),
        _per_call_us(lambda s: _sklearn_predict(sk, s[None]), state, 350),
    )
    # The machine's floor, timed beside the query: one pass over a dense K^-1 for n = 440 in
    # float64 (a matrix-vector product), the least any exact variance can read. The query's
    # ratio to it is what compares across days of this shared machine.
    k_inv, k_vec, k_out = rng.random((440, 440)), rng.random(440), np.empty(440)
    floor_us, _ = _per_call_us(lambda v: np.matmul(k_inv, v, out=k_out), k_vec, 7000)
    result["floor_us"] = floor_us
    result["query_over_floor"] = q_np / floor_us
    result["query_us"] = {
        "npimitate": min(q_np, q_jax),
        "npimitate_numpy": q_np,
        "npimitate_jax": q_jax,
        "sklearn": q_sk,
    }
    # the median of the timed blocks: what a loop sees on this shared machine
    result["query_us_median_block"] = {"npimitate": q_np_med, "sklearn": q_sk_med}

    big = np.repeat(S_te, 10_000 // len(S_te) + 1, axis=0)[:10_000]
    policy.batch(big)
    t0 = time.perf_counter()
    policy.batch(big)
    b_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    _sklearn_predict(sk, big)
    b_sk = time.perf_counter() - t0
    result["batch_states_per_s"] = {"npimitate": len(big) / b_ours, "sklearn": len(big) / b_sk}

    lin = fit_linear_policy(S_tr, A_tr)
    result["holdout_mse"] = {
        "npimitate": float(np.median(mse_np)),
        "sklearn": float(np.median(mse_sk)),
        "linear": holdout_mse(lin.predict, S_te, A_te),
    }
    result["holdout_mse_by_seed"] = {"seeds": [seed + 1 + r for r in range(repeats)],
                                     "npimitate": mse_np, "sklearn": mse_sk}  # fmt: skip

    curve = {}
    for m in (8, 16, 32, 64, 128, len(train)):
        sp = fit_sparse_gp_policy(
            S_tr, A_tr, rng_key=jax.random.PRNGKey(seed), num_inducing=m, max_iter=300
        )
        curve[str(m)] = holdout_mse(sp.predict, S_te, A_te)
    result["sparse_holdout_mse_by_inducing"] = curve

    if not skip_sparse:
        masses = np.random.default_rng(seed + 7).uniform(0.0, 1.2, size=100_000 // T + 1)
        S_big, A_big = synthetic_histories(np.random.default_rng(seed + 8), masses=masses)
        S_big, A_big = S_big[:100_000], A_big[:100_000]
        t0 = time.perf_counter()
        sp = fit_sparse_gp_policy(S_big, A_big, rng_key=jax.random.PRNGKey(seed), num_inducing=64)
        result["sparse_fit_s_100k"] = time.perf_counter() - t0
        # 100k synthetic points (the 3-D synthetic state), held out on synthetic histories
        S_syn, A_syn = synthetic_histories(np.random.default_rng(seed))
        result["sparse_100k_holdout_mse"] = holdout_mse(sp.predict, S_syn[test], A_syn[test])

    result["load_average_1min"] = os.getloadavg()[0]
    out.write_text(json.dumps(result, indent=2))
    click.echo(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
