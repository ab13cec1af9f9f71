"""Fit the latent posture space (paper, section II-B): PPCA by MAP, and the closed-form check.

``fit_latent_space`` maximises the joint density of :func:`npimitate.models.posture.ppca` with
NumPyro's SVI and an ``AutoDelta`` guide (a point mass: SVI's ELBO is then the log joint) and an
optax Adam optimiser with a decaying step. ``closed_form_ppca`` is Tipping & Bishop's (1999)
maximum-likelihood solution from the eigendecomposition of the sample covariance; the two must
agree (the tests check the subspace angle and the explained variance).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
from numpyro.infer import SVI, Trace_ELBO
from numpyro.infer.autoguide import AutoDelta
from numpyro.infer.initialization import init_to_value
from scipy.linalg import subspace_angles

from npimitate.inference.compiled import require_x64
from npimitate.models.posture import LatentSpace, latent_space_from_loadings, ppca


def _check_postures(q, joint_limits) -> tuple[np.ndarray, np.ndarray]:
    limits = np.asarray(joint_limits, dtype=np.float64)
    if limits.ndim != 2 or limits.shape[1] != 2 or not np.all(limits[:, 0] <= limits[:, 1]):
        raise ValueError(f"joint_limits: expected (D, 2) lower <= upper, got {limits.shape}")
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != len(limits):
        raise ValueError(f"q: expected shape (T, {len(limits)}), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("q: contains non-finite joint angles")
    return q, limits


def _check_latent_dim(latent_dim: int, q: np.ndarray) -> None:
    if not (isinstance(latent_dim, int | np.integer) and 1 <= latent_dim < min(q.shape)):
        raise ValueError(
            f"latent_dim: expected an integer in [1, {min(q.shape) - 1}] for q of shape "
            f"{q.shape}, got {latent_dim!r}"
        )


def closed_form_ppca(q, latent_dim: int = 2) -> tuple[np.ndarray, np.ndarray, float]:
    """Maximum-likelihood PPCA of ``q (T, D)``: ``(W (D, d), mu (D,), sigma^2)``.

    ``W = U_d (L_d - sigma^2 I)^(1/2)`` with ``U_d, L_d`` the top-d eigenvectors and eigenvalues of
    the sample covariance and ``sigma^2`` the mean of the remaining eigenvalues.
    """
    q = np.asarray(q, dtype=np.float64)
    _check_latent_dim(latent_dim, q)
    mu = q.mean(axis=0)
    centred = q - mu
    evals, evecs = np.linalg.eigh(centred.T @ centred / q.shape[0])
    evals, evecs = evals[::-1], evecs[:, ::-1]
    sigma2 = float(np.mean(evals[latent_dim:]))
    w = evecs[:, :latent_dim] * np.sqrt(np.maximum(evals[:latent_dim] - sigma2, 0.0))
    return w, mu, sigma2


def pca_latent_space(q, latent_dim: int = 2, *, joint_limits) -> LatentSpace:
    """The closed-form (PCA / ML-PPCA) latent space of ``q (T, D)`` within ``joint_limits (D,
    2)``, for comparison."""
    q, limits = _check_postures(q, joint_limits)
    w, mu, sigma2 = closed_form_ppca(q, latent_dim)
    return latent_space_from_loadings(w, mu, sigma2, q, limits[:, 0], limits[:, 1])


def subspace_angle_deg(a, b) -> float:
    """Largest principal angle (degrees) between the spans of ``a (D, d)`` and ``b (D, d)``."""
    return float(np.rad2deg(np.max(subspace_angles(np.asarray(a), np.asarray(b)))))


MAX_FIT_FRAMES = 2000
"""The most postures ``fit_latent_space`` fits to (evenly spaced over longer motions)."""


def fit_latent_space(
    q,
    latent_dim: int = 2,
    *,
    rng_key: jax.Array,
    joint_limits,
    num_steps: int = 3000,
    learning_rate: float = 0.05,
) -> LatentSpace:
    """Fit PPCA to postures ``q (T, D)`` by MAP (SVI + AutoDelta + optax Adam).

    Args:
        q: ``(T, D)`` joint angles of the demonstration (radians).
        latent_dim: d (2 in the paper).
        rng_key: PRNG key for the random initial loadings.
        joint_limits: ``(D, 2)`` lower and upper limits of the robot's joints (its kinematic
            chain, ``npimitate.sim.joints.JOINT_LIMITS``): decoding clips to them.
        num_steps: optimisation steps.
        learning_rate: initial Adam step (decays exponentially to 1 % of it).

    Returns:
        The frozen :class:`LatentSpace` (principal axes of the MAP loadings).
    """
    require_x64()
    q, limits = _check_postures(q, joint_limits)
    _check_latent_dim(latent_dim, q)
    if num_steps < 1:
        raise ValueError(f"num_steps: expected >= 1, got {num_steps}")
    # The fit sees at most MAX_FIT_FRAMES postures, evenly spaced over the motion: each step's
    # cost grows with the frames, and a long recording's subspace is fixed by a few thousand of
    # them. The axes' variances are measured on every frame.
    fitted = q[np.unique(np.linspace(0, len(q) - 1, MAX_FIT_FRAMES).round().astype(int))]
    # Start the mean and noise at their data values and the loadings at random, so the optimiser
    # only has to find the subspace.
    scale = float(np.sqrt(np.mean(np.var(q, axis=0))) + 1e-6)
    init_key, svi_key = jax.random.split(rng_key)
    w0 = scale * jax.random.normal(init_key, (len(limits), latent_dim))
    init = {"W": w0, "mu": jnp.asarray(fitted.mean(axis=0)), "sigma": jnp.asarray(0.5 * scale)}
    guide = AutoDelta(ppca, init_loc_fn=init_to_value(values=init))
    schedule = optax.exponential_decay(learning_rate, num_steps, 0.01)
    svi = SVI(ppca, guide, optax.adam(schedule), Trace_ELBO())
    result = svi.run(svi_key, num_steps, jnp.asarray(fitted), latent_dim=latent_dim,
                     progress_bar=False)  # fmt: skip
    params = guide.median(result.params)
    if not np.all(np.isfinite(np.asarray(result.losses[-1]))):
        raise RuntimeError("fit_latent_space: the PPCA MAP loss became non-finite")
    return latent_space_from_loadings(
        np.asarray(params["W"]),
        np.asarray(params["mu"]),
        float(params["sigma"]) ** 2,
        q,
        limits[:, 0],
        limits[:, 1],
    )
