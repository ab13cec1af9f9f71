"""Latent posture space (paper, section II-B): probabilistic PCA of the robot's joint angles.

The generative model (Tipping & Bishop 1999), with the latent coordinates marginalised out:

    z_t ~ N(0, I_d),   q_t = mu + W z_t + eps_t,   eps_t ~ N(0, sigma^2 I_D)
    =>  q_t ~ N(mu, W W^T + sigma^2 I_D),   t = 1..T,   q_t in R^D (D = 25 joints).

Its maximum-likelihood W spans the top-d principal subspace of the joint angles, so MAP estimation
under weak priors recovers the paper's linear PCA. :class:`LatentSpace` is the frozen result used
everywhere else: postures are encoded by orthogonal projection onto the principal axes and decoded
by the linear map back (the sigma -> 0 limit of the PPCA posterior mean, chosen because the planner
and the policy act in z and need ``decode(encode(q))`` to be the projection of q, with no
shrinkage).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist

from npimitate.models.pytree import pytree_dataclass

# Jitter added to the model covariance: joint-angle data of a smooth motion can be close to rank d,
# where the likelihood is unbounded as sigma -> 0.
_COV_JITTER = 1e-8


def ppca(
    q: jnp.ndarray | None = None,
    *,
    latent_dim: int = 2,
    n_frames: int | None = None,
    n_joints: int = 25,
    loading_scale: float = 10.0,
    mean_scale: float = 10.0,
    noise_scale: float = 1.0,
) -> None:
    """Probabilistic PCA with the latent marginalised (a NumPyro model).

    Args:
        q: ``(T, D)`` observed postures (joint angles, radians), or None to sample.
        latent_dim: d, the latent dimension (2 in the paper).
        n_frames: T when ``q`` is None.
        n_joints: D when ``q`` is None.
        loading_scale, mean_scale: standard deviations of the Normal priors on ``W`` and ``mu``
            (wide, so the MAP is the maximum-likelihood PPCA).
        noise_scale: scale of the HalfNormal prior on sigma.

    Sites: ``W (D, d)``, ``mu (D,)``, ``sigma ()``, observed ``q (T, D)``.
    """
    if q is not None:
        n_frames, n_joints = q.shape
    elif n_frames is None:
        raise ValueError("n_frames: required when q is None")
    w = numpyro.sample(
        "W", dist.Normal(0.0, loading_scale).expand([n_joints, latent_dim]).to_event(2)
    )
    mu = numpyro.sample("mu", dist.Normal(0.0, mean_scale).expand([n_joints]).to_event(1))
    sigma = numpyro.sample("sigma", dist.HalfNormal(noise_scale))
    # W W^T + sigma^2 I is exactly NumPyro's low-rank-plus-diagonal normal (Woodbury identities).
    noise = jnp.full(n_joints, sigma**2 + _COV_JITTER)
    with numpyro.plate("frames", n_frames):
        numpyro.sample("q", dist.LowRankMultivariateNormal(mu, w, noise), obs=q)


@pytree_dataclass
@dataclass(frozen=True)
class LatentSpace:
    """A fitted latent posture space (frozen; a JAX pytree).

    Attributes:
        mean: ``(D,)`` mean posture mu.
        components: ``(D, d)`` orthonormal principal axes, ordered by variance explained; the sign
            of each makes its largest-magnitude entry positive.
        noise_variance: sigma^2, the PPCA residual variance per joint (rad^2).
        explained_variance: ``(d,)`` fraction of the total joint-angle variance along each axis.
        lower, upper: ``(D,)`` joint limits used by :meth:`decode`.
        encoder: ``(d, D)`` the map of :meth:`encode`, ``pinv(components)``, where
            :meth:`with_axis` added an axis that is not orthogonal to the others; None: the
            components' transpose.
        added_axes: how many of the last axes :meth:`with_axis` added (static). The leading
            ``posture_dim`` axes are the principal ones, along which the teacher moves.
    """

    mean: jnp.ndarray
    components: jnp.ndarray
    noise_variance: jnp.ndarray
    explained_variance: jnp.ndarray
    lower: jnp.ndarray
    upper: jnp.ndarray
    encoder: jnp.ndarray | None = None
    added_axes: int = dataclasses.field(default=0, metadata={"static": True})

    @property
    def latent_dim(self) -> int:
        return int(self.components.shape[1])

    @property
    def n_joints(self) -> int:
        return int(self.components.shape[0])

    @property
    def posture_dim(self) -> int:
        """The number of principal axes: the latent dimensions less the added ones."""
        return self.latent_dim - self.added_axes

    def with_axis(self, axis) -> LatentSpace:
        """This space with ``axis (D,)`` appended as a further latent dimension.

        The axis keeps its own direction and units (one unit of its coordinate moves the joints
        by ``axis``), so it need not be orthogonal to the principal axes: :meth:`encode` becomes
        the least-squares coordinates ``pinv(components) (q - mu)``, which give the principal
        coordinates of a posture and, apart, how far it moved along the axis. Its explained
        variance is recorded as 0: a teacher path in this space holds the added coordinate at 0.
        """
        axis = jnp.asarray(axis, dtype=jnp.float64)
        self._check(axis, self.n_joints, "axis")
        components = jnp.concatenate([self.components, axis[:, None]], axis=1)
        if np.linalg.matrix_rank(np.asarray(components)) < components.shape[1]:
            raise ValueError("axis: lies in the span of the latent axes; it adds no dimension")
        return dataclasses.replace(
            self,
            components=components,
            explained_variance=jnp.append(self.explained_variance, 0.0),
            encoder=jnp.linalg.pinv(components),
            added_axes=self.added_axes + 1,
        )

    def _check(self, x, size: int, argument: str) -> None:
        if x.shape[-1:] != (size,):
            raise ValueError(f"{argument}: expected shape (..., {size}), got {tuple(x.shape)}")

    def encode(self, q):
        """Latent coordinates ``z (..., d)`` of postures ``q (..., D)``: ``C^T (q - mu)``, or
        ``encoder (q - mu)`` where an axis was added (:meth:`with_axis`)."""
        q = jnp.asarray(q)
        self._check(q, self.n_joints, "q")
        if self.encoder is None:
            return (q - self.mean) @ self.components
        return (q - self.mean) @ self.encoder.T

    def decode_unclipped(self, z):
        """Postures ``q (..., D) = mu + C z`` of latent points ``z (..., d)`` (JAX-traceable)."""
        z = jnp.asarray(z)
        self._check(z, self.latent_dim, "z")
        return self.mean + z @ self.components.T

    def decode(self, z):
        """Like :meth:`decode_unclipped`, clipped to the joint limits: ``(..., d) -> (..., D)``."""
        return jnp.clip(self.decode_unclipped(z), self.lower, self.upper)

    @functools.cached_property
    def _compiled(self):
        # this space's arrays enter as constants: the compiled programs give the eager methods'
        # numbers bit for bit (tests/models/test_posture.py)
        return jax.jit(self.encode), jax.jit(self.decode)

    def encode_one(self, q) -> np.ndarray:
        """:meth:`encode` of one posture ``q (D,)`` as a NumPy ``(d,)``, by a program compiled
        once per space: the control loop's call, one dispatch where the eager method makes
        one per operation (about 5x faster)."""
        return np.asarray(self._compiled[0](q), dtype=float)

    def decode_one(self, z) -> np.ndarray:
        """:meth:`decode` of one latent point ``z (d,)`` as a NumPy ``(D,)``, compiled like
        :meth:`encode_one`."""
        return np.asarray(self._compiled[1](z), dtype=float)


def latent_space_from_loadings(
    w: np.ndarray,
    mu: np.ndarray,
    sigma2: float,
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
) -> LatentSpace:
    """Freeze PPCA parameters into a :class:`LatentSpace`.

    ``w (D, d)`` is identified only up to a rotation; the principal axes are the eigenvectors of
    the data covariance restricted to span(W), and the explained variance is measured on ``q (T,
    D)``: the variance of q along each axis over the total variance.
    """
    w, mu, q = np.asarray(w), np.asarray(mu), np.asarray(q)
    basis, _ = np.linalg.qr(w)
    centred = q - q.mean(axis=0)
    cov = centred.T @ centred / q.shape[0]
    sub = basis.T @ cov @ basis
    evals, evecs = np.linalg.eigh(sub)
    order = np.argsort(evals)[::-1]
    axes = basis @ evecs[:, order]
    biggest = np.argmax(np.abs(axes), axis=0)
    axes = axes * np.sign(axes[biggest, np.arange(axes.shape[1])])
    total = float(np.trace(cov))
    explained = evals[order] / total if total > 0 else np.zeros(len(order))
    return LatentSpace(
        mean=jnp.asarray(mu),
        components=jnp.asarray(axes),
        noise_variance=jnp.asarray(float(sigma2)),
        explained_variance=jnp.asarray(explained),
        lower=jnp.asarray(lower, dtype=jnp.float64),
        upper=jnp.asarray(upper, dtype=jnp.float64),
    )
