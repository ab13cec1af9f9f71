"""The GP policy in the control loop: a fast state -> (mean, variance) callable and an entropy gate.

``RuntimePolicy(fit)`` precomputes everything that does not depend on the query state: per action
dimension the length-scaled training states, ``alpha = (K + s^2 I)^-1 y`` folded with the signal
variance and the output scaling, and the Cholesky factor ``L`` (Fortran order for BLAS). A
one-state query is then eq. 6 (a dot product) and eq. 7 (one BLAS ``dtrsv`` triangular solve
with ``L``, which reads half the memory of a product with ``Psi = K^-1`` and measured faster
for n ~ 400) in plain NumPy; that beats dispatching a jitted JAX function for a single state
(about 10x here). ``batch`` uses jitted JAX.
The NumPy path covers the squared exponential kernel (the paper's eq. 5); other kernels use the
jitted path for single states too.

``EntropyGate`` implements the paper's figure 4 rule: act on the policy only where its predictive
entropy is below a threshold. When the policy is unsure the robot **holds the nominal action**
given by the caller (e.g. the open-loop plan's action for this time step); with no nominal action
it uses the policy mean and reports ``confident=False``.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from scipy.linalg.blas import dtrsv

from npimitate.models.gp import GPPosterior
from npimitate.models.kernels import SquaredExponential


def gaussian_entropy(variance) -> np.ndarray:
    """Differential entropy ``0.5 log(2 pi e var)`` per dimension (nats), same shape as input."""
    return 0.5 * np.log(2.0 * np.pi * np.e * np.asarray(variance))


class RuntimePolicy:
    """Jitted / NumPy callable ``state (d_s,) -> (mean (d_a,), variance (d_a,))`` of a GP policy.

    Args:
        fit: a ``GPPolicyFit`` with exact posteriors (``fit_gp_policy``).
        include_noise: add each dimension's noise variance (variance of the executed action
            rather than of the policy function).
    """

    def __init__(self, fit, *, include_noise: bool = False):
        if not all(isinstance(p, GPPosterior) for p in fit.posteriors):
            raise ValueError("RuntimePolicy needs exact GP posteriors (fit_gp_policy), not sparse")
        self.state_dim = int(fit.state_scaler.mean.shape[0])
        self.action_dim = len(fit.posteriors)
        self.include_noise = include_noise
        sx, mx = np.asarray(fit.state_scaler.scale), np.asarray(fit.state_scaler.mean)
        sy, my = np.asarray(fit.action_scaler.scale), np.asarray(fit.action_scaler.mean)
        self._mean_offset = my + np.array([float(p.mean) for p in fit.posteriors]) * sy
        self._noise = np.array([float(p.noise_variance) for p in fit.posteriors]) * sy**2
        self._fast = all(isinstance(p.kernel, SquaredExponential) for p in fit.posteriors)
        if self._fast:
            self._build_numpy(fit.posteriors, sx, mx, sy)
        self._build_jax(fit, sx, mx, sy, my)

    # ---- NumPy single-state path (squared exponential)
    def _build_numpy(self, posts, sx, mx, sy):
        X = [np.asarray(p.X) for p in posts]
        ls = [
            np.broadcast_to(np.asarray(p.kernel.lengthscale, float), (self.state_dim,))
            for p in posts
        ]
        self._a = np.stack([1.0 / (sx * l) for l in ls])  # state -> scaled input, (d_a, d_s)
        self._b = np.stack([mx / (sx * l) for l in ls])
        self._Xl = np.stack([x / l for x, l in zip(X, ls, strict=True)])  # (d_a, n, d_s)
        self._sqn = np.sum(self._Xl**2, axis=-1)  # (d_a, n)
        sf2 = np.array([float(p.kernel.variance) for p in posts])
        self._sf2_out = sf2 * sy**2
        self._alpha = np.stack([np.asarray(p.alpha) for p in posts]) * (sf2 * sy)[:, None]
        self._L = [np.asfortranarray(np.asarray(p.chol)) for p in posts]
        self._half_sqn = 0.5 * self._sqn
        self._sf4_out = sf2**2 * sy**2

    def _numpy_call(self, s):
        z = s * self._a - self._b  # (d_a, d_s)
        cross = np.matmul(self._Xl, z[:, :, None])[:, :, 0]
        e = np.exp(cross - self._half_sqn - 0.5 * np.sum(z * z, axis=1)[:, None])  # (d_a, n)
        mean = np.einsum("jn,jn->j", e, self._alpha) + self._mean_offset
        quad = np.empty(self.action_dim)
        for j in range(self.action_dim):
            v = dtrsv(self._L[j], e[j], lower=1)  # L^-1 e; k = sf2 e, so the quad scales by sf2^2
            quad[j] = v @ v
        var = np.maximum(self._sf2_out - self._sf4_out * quad, 0.0)
        return mean, var + self._noise if self.include_noise else var

    # ---- jitted JAX path (any kernel, batches)
    def _build_jax(self, fit, sx, mx, sy, my):
        posts = fit.posteriors
        include_noise = self.include_noise

        def batch(states):
            X = (states - mx) / sx
            out_m, out_v = [], []
            for j, p in enumerate(posts):
                m, v = p.predict(X, include_noise=include_noise)
                out_m.append(m * sy[j] + my[j])
                out_v.append(v * sy[j] ** 2)
            return jnp.stack(out_m, axis=-1), jnp.stack(out_v, axis=-1)

        self._batch = jax.jit(batch)
        self._single = jax.jit(lambda s: tuple(a[0] for a in batch(s[None, :])))

    def _check_state(self, state) -> np.ndarray:
        if (
            type(state) is np.ndarray
            and state.dtype == np.float64
            and state.shape == (self.state_dim,)
        ):
            return state
        s = np.asarray(state, dtype=float)
        if s.shape != (self.state_dim,):
            raise ValueError(f"state must have shape ({self.state_dim},); got {s.shape}")
        return s

    def __call__(self, state) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance of the action at one ``state: (d_s,)``, each ``(d_a,)`` (eq. 6-7)."""
        s = self._check_state(state)
        if self._fast:
            return self._numpy_call(s)
        m, v = self._single(jnp.asarray(s))
        return np.asarray(m), np.asarray(v)

    def jax_call(self, state) -> tuple[np.ndarray, np.ndarray]:
        """The same query through the jitted JAX path (for comparison and non-SE kernels)."""
        m, v = self._single(jnp.asarray(self._check_state(state)))
        return np.asarray(m), np.asarray(v)

    def batch(self, states) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance at ``states: (m, d_s)``, each ``(m, d_a)``, jitted."""
        s = np.asarray(states, dtype=float)
        if s.ndim != 2 or s.shape[1] != self.state_dim:
            raise ValueError(f"states must have shape (m, {self.state_dim}); got {s.shape}")
        m, v = self._batch(jnp.asarray(s))
        return np.asarray(m), np.asarray(v)


@dataclasses.dataclass(frozen=True)
class GateDecision:
    """What the gated policy did at one state.

    Attributes:
        action: the action to execute ``(d_a,)``.
        confident: whether the policy's entropy was below the threshold (so ``action`` is its mean).
        entropy: total predictive entropy (nats, summed over action dimensions).
        mean, variance: the policy's prediction ``(d_a,)`` each.
    """

    action: np.ndarray
    confident: bool
    entropy: float
    mean: np.ndarray
    variance: np.ndarray


class EntropyGate:
    """Act on the policy only where it is sure (figure 4); otherwise hold the nominal action.

    Args:
        policy: a callable ``state -> (mean, variance)`` such as ``RuntimePolicy``.
        threshold: entropy threshold in nats, on the sum over action dimensions of
            ``0.5 log(2 pi e var_j)``. A threshold of ``h`` per dimension is ``d_a * h`` here.
    """

    def __init__(self, policy, threshold: float):
        if not math.isfinite(threshold):
            raise ValueError(f"threshold must be a finite number of nats; got {threshold}")
        self.policy = policy
        self.threshold = float(threshold)

    def __call__(self, state, nominal=None) -> GateDecision:
        """Decide the action at ``state: (d_s,)``; ``nominal: (d_a,)`` is the fallback action."""
        mean, var = self.policy(state)
        h = float(np.sum(gaussian_entropy(np.maximum(var, 1e-300))))
        confident = h < self.threshold
        if confident or nominal is None:
            action = mean
        else:
            action = np.asarray(nominal, dtype=float)
            if action.shape != mean.shape:
                raise ValueError(f"nominal must have shape {mean.shape}; got {action.shape}")
        return GateDecision(np.asarray(action), bool(confident), h, mean, var)
