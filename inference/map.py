"""MAP estimation of any NumPyro model by ``numpyro.infer.SVI``, from several starts at once.

``map_estimate(model, rng_key, *args, **kwargs)`` maximises ``log p(latents, observed | args)``
over the model's continuous latent sites: ``SVI(model, AutoDelta(model), optimiser,
Trace_ELBO())`` (a point mass in constrained space, so no Jacobian term), each restart started
at its own point (``init_to_value``), all restarts at once (``vmap``) inside one compiled
``lax.scan`` of ``SVI.update``. The guide and the ELBO are arguments: another autoguide fits
that approximation from the same starts instead.

Compilation happens once per (model, optimiser, number of steps, restarts, static arguments,
array shapes): array arguments (and Python floats) are traced, so calling again with new data of
the same shapes reuses the compiled program. Pass the *same* optimiser object to reuse it.

A restart whose loss becomes NaN or infinite at any step is dropped and replaced by a fresh random
start (up to ``max_attempts`` rounds of ``restarts`` starts each); if every start fails,
``MapEstimateError`` is raised.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax
from numpyro import handlers
from numpyro.distributions.transforms import biject_to
from numpyro.infer import SVI, Trace_ELBO
from numpyro.infer.autoguide import AutoDelta
from numpyro.infer.initialization import init_to_value
from numpyro.infer.util import constrain_fn

from npimitate.inference.compiled import CallSignature, ProgramCache, hashable, require_x64

DEFAULT_OPTIMIZER = optax.adam(0.02)
"""Adam with step 0.02 in unconstrained space; one shared object so compilations are reused."""


DEFAULT_ELBO = Trace_ELBO()
"""One shared ELBO object, so that compiled programs are reused."""


class MapEstimateError(RuntimeError):
    """Every MAP restart ended with a non-finite loss."""


@dataclasses.dataclass(frozen=True)
class MapResult:
    """Outcome of ``map_estimate``.

    Attributes:
        params: site name -> constrained value at the best restart (site's own shape).
        loss: final negative log joint of the best restart (``-log p``).
        losses: per-step loss trace ``(restarts, num_steps)`` of the kept restarts.
        restart_losses: final loss of every kept restart ``(restarts,)``.
        best: index of the best restart into ``restart_losses``.
        restart_params: site name -> constrained values of every kept restart ``(restarts, ...)``.
        deterministic: ``numpyro.deterministic`` sites evaluated at ``params``.
        dropped: number of starts dropped for a non-finite loss (and replaced).
        converged: with a ``tolerance``, whether the best restart's loss settled within it
            before ``num_steps``; None without one.
        steps: SVI steps the best restart took (``num_steps`` without a tolerance); its
            ``losses`` row is NaN after them.
    """

    params: dict[str, np.ndarray]
    loss: float
    losses: np.ndarray
    restart_losses: np.ndarray
    best: int
    restart_params: dict[str, np.ndarray]
    deterministic: dict[str, np.ndarray]
    dropped: int
    converged: bool | None = None
    steps: int = 0


# --------------------------------------------------------------------------- site discovery
def _latent_sites(model, rng_key, args, kwargs) -> dict[str, dict]:
    """Trace ``model`` once and return its latent (unobserved) sample sites."""
    tr = handlers.trace(handlers.seed(model, rng_key)).get_trace(*args, **kwargs)
    sites = {}
    for name, site in tr.items():
        if site["type"] != "sample" or site["is_observed"]:
            continue
        if site["infer"].get("is_auxiliary"):
            continue
        if site["fn"].support.is_discrete:
            raise ValueError(
                f"map_estimate needs continuous latent sites; site {name!r} has discrete support "
                f"{site['fn'].support}; enumerate it out or observe it"
            )
        sites[name] = site
    if not sites:
        raise ValueError("model has no latent sample sites to optimise (all sites are observed)")
    return sites


_COMPILED = ProgramCache()


def _compiled_runner(model, guide, elbo, optimizer, num_steps, signature: CallSignature,
                     tolerance: float | None = None, check_every: int = 50):  # fmt: skip
    """The jitted ``(keys, u0: restarts x unconstrained, dyn_leaves) -> (values, losses, final,
    steps, converged)``, cached: one ``numpyro.infer.SVI`` run per restart, all restarts under one
    ``vmap``. Without a ``tolerance`` every restart takes ``num_steps`` steps; with one, steps run
    in blocks of ``check_every`` until a block's mean loss differs from the block before by at most
    ``tolerance * max(1, |mean|)`` (``num_steps`` at most, rounded up to whole blocks)."""
    key = (model, hashable(guide), hashable(elbo), hashable(optimizer), num_steps, tolerance,
           check_every, *signature.key())  # fmt: skip
    hit = _COMPILED.get(key)
    if hit is not None:
        return hit
    rebuild = signature.rebuilder()
    blocks = -(-num_steps // check_every) if tolerance is not None else 1
    block_steps = check_every if tolerance is not None else num_steps

    def run_one(rng_key, u0, dyn_leaves):
        args, kwargs = rebuild(dyn_leaves)
        start = constrain_fn(model, args, kwargs, u0)
        svi_guide = guide(model, init_loc_fn=init_to_value(values=start))
        svi = SVI(model, svi_guide, optimizer, elbo)
        state = svi.init(rng_key, *args, **kwargs)

        def step(svi_state, _):
            return svi.update(svi_state, *args, **kwargs)

        def block(carry):
            svi_state, done, previous, losses, _ = carry
            svi_state, block_losses = jax.lax.scan(step, svi_state, None, length=block_steps)
            losses = jax.lax.dynamic_update_slice(losses, block_losses, (done,))
            mean = jnp.mean(block_losses)
            settled = jnp.abs(mean - previous) <= tolerance * jnp.maximum(1.0, jnp.abs(mean))
            return svi_state, done + block_steps, mean, losses, settled

        def more(carry):
            _, done, _, _, settled = carry
            return (done < blocks * block_steps) & ~settled

        empty = jnp.full((blocks * block_steps,), jnp.nan)
        if tolerance is None:
            state, losses = jax.lax.scan(step, state, None, length=num_steps)
            steps, converged = jnp.asarray(num_steps), jnp.asarray(False)
        else:
            carry = (state, jnp.asarray(0), jnp.asarray(jnp.inf), empty, jnp.asarray(False))
            state, steps, _, losses, converged = jax.lax.while_loop(more, block, carry)
        params = svi.get_params(state)
        values = svi_guide.median(params)
        return values, losses, svi.evaluate(state, *args, **kwargs), steps, converged

    runner = jax.jit(jax.vmap(run_one, in_axes=(0, 0, None)))
    _COMPILED.put(key, runner)
    return runner


# --------------------------------------------------------------------------- starts
def _initial_unconstrained(
    sites, rng_key, restarts, init_values, init_radius, init_scale, keep_first
) -> dict[str, jax.Array]:
    u0 = {}
    keys = jax.random.split(rng_key, len(sites))
    for k, (name, site) in zip(keys, sites.items(), strict=True):
        transform = biject_to(site["fn"].support)
        value = jnp.asarray(site["value"])
        shape = transform.inverse_shape(value.shape)
        k_uniform, k_jitter = jax.random.split(k)
        if init_values is not None and name in init_values:
            given = jnp.asarray(init_values[name], dtype=value.dtype)
            if given.shape != value.shape:
                raise ValueError(
                    f"init_values[{name!r}] has shape {given.shape}; site {name!r} has shape "
                    f"{value.shape}"
                )
            centre = transform.inv(given)
            noise = init_scale * jax.random.normal(k_jitter, (restarts,) + shape, centre.dtype)
            if keep_first:
                noise = noise.at[0].set(0.0)
            u0[name] = centre + noise
        else:
            u0[name] = jax.random.uniform(
                k_uniform, (restarts,) + shape, value.dtype, -init_radius, init_radius
            )
    return u0


def map_estimate(
    model: Callable,
    rng_key: jax.Array,
    *args,
    restarts: int = 4,
    num_steps: int = 1000,
    optimizer: optax.GradientTransformation | None = None,
    init_values: dict | None = None,
    init_radius: float = 2.0,
    init_scale: float = 0.1,
    max_attempts: int = 3,
    guide: Callable = AutoDelta,
    elbo=None,
    tolerance: float | None = None,
    check_every: int = 50,
    **kwargs,
) -> MapResult:
    """Maximum a posteriori values of the latent sites of ``model(*args, **kwargs)``.

    Args:
        model: a NumPyro model with continuous latent sites.
        rng_key: PRNG key for the starts.
        *args, **kwargs: passed to the model. Arrays and floats are traced (no recompilation for
            new values of the same shape); everything else is static.
        restarts: number of independent starts optimised together.
        num_steps: optimiser steps per start.
        optimizer: an optax transformation (default ``DEFAULT_OPTIMIZER``, Adam 0.02), or a
            ``numpyro.optim`` optimiser.
        init_values: site -> constrained starting value; restart 0 starts exactly there, the others
            at ``init_scale`` Gaussian perturbations of it in unconstrained space. Sites not given
            start uniformly in ``(-init_radius, init_radius)`` in unconstrained space.
        max_attempts: rounds of starts tried to replace non-finite restarts.
        guide: the autoguide class, called as ``guide(model, init_loc_fn=...)``. ``AutoDelta``
            (the default) makes the loss the negative log joint and ``params`` the MAP; another
            guide (``AutoNormal``, ``AutoLowRankMultivariateNormal``) fits that approximation
            from the same starts, and ``params`` is its median.
        elbo: the ``numpyro.infer`` ELBO (default ``Trace_ELBO()``).
        tolerance: run each restart until its loss settles: blocks of ``check_every`` SVI
            steps, stopped when a block's mean loss moves by at most ``tolerance`` times its
            magnitude (at least 1) from the block before, ``num_steps`` at most. None: exactly
            ``num_steps`` steps. ``MapResult.converged`` and ``steps`` say how it ended.

    Returns:
        ``MapResult`` with the best restart's constrained ``params`` and the loss traces.

    Raises:
        ValueError: bad arguments (discrete latents, wrong ``init_values`` shapes, restarts < 1).
        MapEstimateError: every start ended with a non-finite loss.
    """
    require_x64()
    if restarts < 1 or num_steps < 1 or max_attempts < 1 or check_every < 1:
        raise ValueError(
            f"restarts, num_steps, max_attempts and check_every must be >= 1; got {restarts}, "
            f"{num_steps}, {max_attempts}, {check_every}"
        )
    if tolerance is not None and not (np.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be None or a finite number > 0; got {tolerance!r}")
    optimizer = DEFAULT_OPTIMIZER if optimizer is None else optimizer
    elbo = DEFAULT_ELBO if elbo is None else elbo
    k_trace, k_starts = jax.random.split(rng_key)
    sites = _latent_sites(model, k_trace, args, kwargs)
    if init_values is not None:
        unknown = sorted(set(init_values) - set(sites))
        if unknown:
            raise ValueError(
                f"init_values names unknown latent sites {unknown}; sites: {list(sites)}"
            )

    signature = CallSignature.of(args, kwargs)
    runner = _compiled_runner(
        model, guide, elbo, optimizer, num_steps, signature, tolerance, check_every
    )

    kept_values, kept_losses, kept_final, kept_steps, kept_converged = [], [], [], [], []
    dropped = 0
    for attempt in range(max_attempts):
        u0 = _initial_unconstrained(
            sites,
            jax.random.fold_in(k_starts, attempt),
            restarts,
            init_values,
            init_radius,
            init_scale,
            keep_first=attempt == 0,
        )
        round_key = jax.random.fold_in(k_starts, max_attempts + attempt)
        values, losses, final, steps, converged = runner(
            jax.random.split(round_key, restarts), u0, signature.dynamic
        )
        losses, final = np.asarray(losses), np.asarray(final)
        steps, converged = np.asarray(steps), np.asarray(converged)
        taken = np.arange(losses.shape[1])[None, :] < steps[:, None]
        ok = np.isfinite(final) & np.where(taken, np.isfinite(losses), True).all(axis=1)
        for name in values:
            ok &= np.isfinite(np.asarray(values[name]).reshape(restarts, -1)).all(axis=1)
        need = restarts - len(kept_final)
        dropped += int((~ok).sum()) if attempt == 0 else int(min((~ok).sum(), need))
        for i in np.flatnonzero(ok)[:need]:
            kept_values.append({name: values[name][i] for name in values})
            kept_losses.append(losses[i])
            kept_final.append(final[i])
            kept_steps.append(int(steps[i]))
            kept_converged.append(bool(converged[i]))
        if len(kept_final) == restarts:
            break
    if not kept_final:
        raise MapEstimateError(
            f"all {restarts * max_attempts} MAP starts of {getattr(model, '__name__', model)} "
            f"ended with a non-finite loss (sites {list(sites)}); check the priors, the data and "
            "the optimiser's step size, or pass init_values"
        )
    if len(kept_final) < restarts:
        warnings.warn(
            f"only {len(kept_final)} of {restarts} MAP restarts had finite losses after "
            f"{max_attempts} attempts",
            RuntimeWarning,
            stacklevel=2,
        )

    restart_params = {n: np.stack([np.asarray(kv[n]) for kv in kept_values]) for n in sites}
    final_losses = np.asarray(kept_final)
    best = int(np.argmin(final_losses))
    params = {name: restart_params[name][best] for name in sites}
    deterministic = _deterministic_sites(model, params, args, kwargs)
    return MapResult(
        params=params,
        loss=float(final_losses[best]),
        losses=np.stack(kept_losses),
        restart_losses=final_losses,
        best=best,
        restart_params=restart_params,
        deterministic=deterministic,
        dropped=dropped,
        converged=kept_converged[best] if tolerance is not None else None,
        steps=kept_steps[best],
    )


def _deterministic_sites(model, params, args, kwargs) -> dict[str, np.ndarray]:
    # Only deterministic sites; sampling sites are substituted, so the seed is never used for them.
    # JAX arrays: a model's scan indexes its sites' values with traced step numbers.
    data = {name: jnp.asarray(value) for name, value in params.items()}
    seeded = handlers.seed(handlers.substitute(model, data=data), jax.random.PRNGKey(0))
    tr = handlers.trace(seeded).get_trace(*args, **kwargs)
    return {
        name: np.asarray(site["value"])
        for name, site in tr.items()
        if site["type"] == "deterministic"
    }
