"""NUTS over any NumPyro model with several chains, and its conversion to ArviZ InferenceData."""

from __future__ import annotations

from collections.abc import Callable

import jax
from numpyro.infer import MCMC, NUTS, init_to_median

from npimitate.inference.compiled import require_x64


def run_nuts(
    model: Callable,
    rng_key: jax.Array,
    *args,
    num_chains: int = 4,
    num_warmup: int = 500,
    num_samples: int = 500,
    target_accept_prob: float = 0.9,
    chain_method: str | None = None,
    progress_bar: bool = False,
    **kwargs,
) -> MCMC:
    """Run NUTS on ``model(*args, **kwargs)`` and return the finished ``numpyro.infer.MCMC``.

    Chains start at the prior medians (``init_to_median``) jittered by NumPyro's per-chain keys.
    ``chain_method`` defaults to ``"parallel"`` when there are at least ``num_chains`` devices and
    to ``"sequential"`` otherwise (one compilation, chains run one after another on the CPU).
    Convert with ``npimitate.inference.diagnostics.idata_from_mcmc``.
    """
    require_x64()
    if num_chains < 1 or num_warmup < 0 or num_samples < 1:
        raise ValueError(
            f"need num_chains >= 1, num_warmup >= 0, num_samples >= 1; got {num_chains}, "
            f"{num_warmup}, {num_samples}"
        )
    if chain_method is None:
        chain_method = "parallel" if jax.local_device_count() >= num_chains else "sequential"
    kernel = NUTS(model, target_accept_prob=target_accept_prob, init_strategy=init_to_median)
    mcmc = MCMC(
        kernel,
        num_warmup=num_warmup,
        num_samples=num_samples,
        num_chains=num_chains,
        chain_method=chain_method,
        progress_bar=progress_bar,
    )
    mcmc.run(rng_key, *args, **kwargs)
    return mcmc
