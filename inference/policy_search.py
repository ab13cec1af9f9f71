"""Type-II MAP of one action dimension's GP hyperparameters (``optimise_hyperparameters``):
L-BFGS on the jitted negative log joint of the NumPyro model (``gp_regression``, by
``log_density``: no second copy of the density) from several starts, then
length-scale hops, with a ``RestartReport`` of how the restarts and hops ended. The GP policy's
fits (``npimitate.inference.policy_fit``) run it for each action dimension."""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
import scipy.optimize
from jax.flatten_util import ravel_pytree
from numpyro.distributions.transforms import biject_to
from numpyro.infer.util import log_density

from npimitate.models.gp import gp_regression, prior_leaves
from npimitate.models.sparse_gp import sparse_gp_regression


# --------------------------------------------------------------------------- objective
def _priors(kernel_prior, noise_prior) -> dict[str, dist.Distribution]:
    """Site -> prior of one action dimension's hyperparameters (the model's latent sites)."""
    priors = prior_leaves(kernel_prior)
    if isinstance(noise_prior, dist.Distribution):
        priors["noise_variance"] = noise_prior
    return priors


def _constrain(u: dict, kernel_prior, noise_prior) -> dict:
    priors = _priors(kernel_prior, noise_prior)
    return {name: biject_to(priors[name].support)(u[name]) for name in priors}


def _neg_log_posterior(u, X, y, kernel_prior, noise_prior, jitter, Z=None, method="exact"):
    """``-log p(theta, y | X)`` of the NumPyro model itself, ``gp_regression`` (eq. 5, 8), or
    ``sparse_gp_regression`` when ``Z`` is given, at ``theta`` constrained from ``u`` by the
    priors' supports (MAP: no Jacobian), by ``numpyro.infer.util.log_density``."""
    values = _constrain(u, kernel_prior, noise_prior)
    priors = {"kernel_prior": kernel_prior, "noise_prior": noise_prior}
    if method == "exact":
        model, args, kwargs = gp_regression, (X, y), {**priors, "jitter": jitter}
    else:
        model, args, kwargs = sparse_gp_regression, (X, y, Z), {**priors, "method": method}
    log_joint, _ = log_density(model, args, kwargs, values)
    return -log_joint


_value_and_grad = jax.jit(jax.value_and_grad(_neg_log_posterior), static_argnames=("method",))


def _unconstrained_normal(prior: dist.Distribution) -> tuple[np.ndarray, np.ndarray] | None:
    """``(loc, scale)`` if the prior is Gaussian in its unconstrained space, else None.

    True for ``Normal`` and ``LogNormal`` (and their ``.to_event``), the usual hyperparameter
    priors; their starts are then drawn with NumPy, sparing a compilation on every cold fit.
    """
    base = prior.base_dist if isinstance(prior, dist.Independent) else prior
    if type(base) is dist.Normal:
        normal = base
    elif type(base) is dist.LogNormal:
        normal = base.base_dist
    else:
        return None
    shape = tuple(base.batch_shape)
    return (
        np.broadcast_to(np.asarray(normal.loc, dtype=float), shape),
        np.broadcast_to(np.asarray(normal.scale, dtype=float), shape),
    )


@functools.partial(jax.jit, static_argnames=("restarts",))
def _draw_starts(prior: dist.Distribution, rng_key, restarts: int) -> jax.Array:
    median = jnp.median(prior.sample(rng_key, (101,)), axis=0)
    draws = prior.sample(jax.random.fold_in(rng_key, 1), (restarts - 1,))
    values = jnp.concatenate([median[None], draws], axis=0)
    return jnp.clip(biject_to(prior.support).inv(values), -8.0, 8.0)


def _starts(priors, rng_key, restarts) -> list[dict]:
    """Restart 0 at the prior medians, the others at prior draws, in unconstrained space."""
    rng = np.random.default_rng(np.asarray(jax.random.key_data(rng_key)))
    columns = {}
    for i, name in enumerate(sorted(priors)):
        gaussian = _unconstrained_normal(priors[name])
        if gaussian is None:
            columns[name] = np.asarray(
                _draw_starts(priors[name], jax.random.fold_in(rng_key, i), restarts)
            )
            continue
        loc, scale = gaussian
        draws = loc + scale * rng.standard_normal((restarts - 1, *loc.shape))
        columns[name] = np.clip(np.concatenate([loc[None], draws]), -8.0, 8.0)
    return [{name: columns[name][r] for name in priors} for r in range(restarts)]


@dataclasses.dataclass(frozen=True)
class RestartReport:
    """How the type-II MAP restarts (and length-scale hops) of one action dimension ended.

    Attributes:
        losses: final negative log posterior of every restart ``(restarts,)`` (inf if failed).
        unconstrained: final unconstrained hyperparameters ``(restarts, p)``.
        best: index of the best restart.
        agree: indices of restarts within ``loss_tol`` and ``param_tol`` of the best.
        hop_losses: final loss of every length-scale hop ``(hops,)``, in the order they ran.
        loss: loss of the chosen hyperparameters (the best restart's, or a hop's if one was lower).
        hopped: whether a hop found a lower optimum than every restart.
    """

    losses: np.ndarray
    unconstrained: np.ndarray
    best: int
    agree: np.ndarray
    hop_losses: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    loss: float = math.nan
    hopped: bool = False

    @property
    def restarts_agree(self) -> bool:
        """Every restart reached the best restart's optimum."""
        return len(self.agree) == len(self.losses)

    @property
    def all_agree(self) -> bool:
        """Every restart reached the optimum that was chosen (no hop had to improve on it)."""
        return self.restarts_agree and not self.hopped

    def to_dict(self) -> dict:
        """JSON-ready summary: final losses of restarts and hops (None where one failed)."""

        def finite(values):
            return [float(v) if np.isfinite(v) else None for v in np.asarray(values, dtype=float)]

        return {
            "restart_losses": finite(self.losses),
            "hop_losses": finite(self.hop_losses),
            "loss": finite([self.loss])[0],
            "restarts_agree": self.restarts_agree,
            "hopped": bool(self.hopped),
        }


def _distinct(finals: np.ndarray, losses: np.ndarray, param_tol: float) -> list[np.ndarray]:
    """The finite rows of ``finals`` (sorted best first) that differ from every earlier kept row
    by more than ``param_tol`` in some coordinate."""
    kept: list[np.ndarray] = []
    for v, loss in zip(finals, losses, strict=True):
        if np.isfinite(loss) and all(np.max(np.abs(v - k)) > param_tol for k in kept):
            kept.append(v)
    return kept


def _lengthscale_coordinates(template: dict) -> np.ndarray:
    """Flat indices of the length-scale entries of an unconstrained-parameter dict."""
    mask = {k: np.full(np.shape(v), "lengthscale" in k, dtype=float) for k, v in template.items()}
    return np.flatnonzero(np.asarray(ravel_pytree(mask)[0]) > 0.5)


def optimise_hyperparameters(
    X,
    y,
    kernel_prior,
    noise_prior,
    jitter,
    rng_key,
    restarts,
    max_iter,
    loss_tol,
    param_tol,
    Z=None,
    method="exact",
    hop_rounds=0,
    hop_lengthscale=0.3,
):
    starts = _starts(_priors(kernel_prior, noise_prior), rng_key, restarts)
    _, unravel = ravel_pytree(starts[0])
    X, y = jnp.asarray(X), jnp.asarray(y)

    def fun(v):
        value, grad = _value_and_grad(
            unravel(jnp.asarray(v)), X, y, kernel_prior, noise_prior, jitter, Z, method=method
        )
        value = float(value)
        grad = np.asarray(ravel_pytree(grad)[0])
        if not (math.isfinite(value) and np.all(np.isfinite(grad))):
            return np.inf, np.zeros_like(grad)
        return value, grad

    def minimise(v0):
        res = scipy.optimize.minimize(
            fun, v0, jac=True, method="L-BFGS-B", options={"maxiter": max_iter}
        )
        return (float(res.fun) if np.isfinite(res.fun) else np.inf), np.asarray(res.x)

    runs = [minimise(np.asarray(ravel_pytree(u0)[0])) for u0 in starts]
    losses = np.asarray([loss for loss, _ in runs])
    finals = np.stack([v for _, v in runs])
    if not np.isfinite(losses).any():
        raise RuntimeError(
            f"all {restarts} type-II MAP restarts failed (non-finite marginal likelihood); "
            "check the data scale and the priors"
        )
    best = int(np.argmin(losses))
    close = (np.abs(losses - losses[best]) <= loss_tol) & (
        np.max(np.abs(finals - finals[best]), axis=1) <= param_tol
    )
    # Length-scale hops. The marginal likelihood of smooth, near-noiseless histories has broad
    # optima that explain an input by a long length scale (its effect becomes noise or a slow
    # trend) beside narrower, much higher ones that resolve it; random starts rarely land in
    # the latter, a short length scale from a broad optimum often does. The first round hops
    # from every distinct restart optimum (the best one's neighbours need not be the best).
    loss, v_best, hopped, hop_losses = float(losses[best]), finals[best], False, []
    coordinates = _lengthscale_coordinates(starts[0])
    order = np.argsort(losses)
    origins = _distinct(finals[order], losses[order], param_tol)
    for _ in range(hop_rounds if len(coordinates) else 0):
        tries = []
        for origin in origins:
            for i in coordinates[origin[coordinates] > math.log(2 * hop_lengthscale)]:
                v0 = origin.copy()
                v0[i] = math.log(hop_lengthscale)
                tries.append(minimise(v0))
                hop_losses.append(tries[-1][0])
        if not tries:
            break
        hop_loss, hop_v = min(tries, key=lambda t: t[0])
        if not hop_loss < loss - loss_tol:
            break
        loss, v_best, hopped = hop_loss, hop_v, True
        origins = [v_best]
    report = RestartReport(
        losses, finals, best, np.flatnonzero(close), np.asarray(hop_losses), loss, hopped
    )
    params = _constrain(unravel(jnp.asarray(v_best)), kernel_prior, noise_prior)
    return params, report

