"""The GP policy in the control loop: a fast state -> (mean, variance) callable and an entropy gate.

``RuntimePolicy(fit)`` precomputes everything that does not depend on the query state: per action
dimension the length-scaled training states, ``alpha = (K + s^2 I)^-1 y`` folded with the signal
variance and the output scaling, and the Cholesky factor ``L`` (packed storage for BLAS). A
one-state query is then eq. 6 (a dot product) and eq. 7 (one BLAS ``dtpsv`` triangular solve
with ``L``, which reads half the memory of a product with ``Psi = K^-1`` and measured faster
for n ~ 400) in plain NumPy, about ten calls into preallocated buffers; that beats dispatching a
jitted JAX function for a single state (about 10x here). ``batch`` uses jitted JAX.
The NumPy path covers the squared exponential kernel (the paper's eq. 5); other kernels use the
jitted path for single states too.

``EntropyGate`` implements the paper's figure 4 rule: act on the policy only where its predictive
entropy is below a threshold. When the policy is unsure the robot **holds the nominal action**
given by the caller (e.g. the open-loop plan's action for this time step); with no nominal action
it uses the policy mean and reports ``confident=False``.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from scipy.linalg.blas import dtpsv
from scipy.linalg.lapack import dtrttp

from npimitate.models.gp import GPPosterior
from npimitate.models.kernels import SquaredExponential


def gaussian_entropy(variance) -> np.ndarray:
    """Differential entropy ``0.5 log(2 pi e var)`` per dimension (nats), same shape as input."""
    return 0.5 * np.log(2.0 * np.pi * np.e * np.asarray(variance))


class RuntimePolicy:
    """Jitted / NumPy callable ``state (d_s,) -> (mean (d_a,), variance (d_a,))`` of a GP policy.

    The NumPy path reuses internal buffers, so one instance must not be called from several
    threads at once (the returned arrays are new on every call); ``copy.deepcopy`` gives one
    with buffers of its own (sharing the read-only arrays and the compiled programs), for
    another thread.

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
        # With the "posture" prior mean the GP predicts the step a - z, and z (the state's
        # first action_dim entries) is added back; "zero" adds nothing.
        self._adds_posture = fit.prior_mean == "posture"
        sx, mx = np.asarray(fit.state_scaler.scale), np.asarray(fit.state_scaler.mean)
        sy, my = np.asarray(fit.action_scaler.scale), np.asarray(fit.action_scaler.mean)
        self._mean_offset = my + np.array([float(p.mean) for p in fit.posteriors]) * sy
        self._noise = np.array([float(p.noise_variance) for p in fit.posteriors]) * sy**2
        self._fast = all(isinstance(p.kernel, SquaredExponential) for p in fit.posteriors)
        if self._fast:
            self._build_numpy(fit.posteriors, sx, mx, sy)
        self._build_jax(fit, sx, mx, sy, my)

    def __deepcopy__(self, memo) -> RuntimePolicy:
        new = copy.copy(self)
        if self._fast:  # the buffers a call writes; ``_phi_s``, ``_phi_sq`` are views of ``_phi``
            d = self.state_dim
            new._phi = self._phi.copy()
            new._phi_s, new._phi_sq = new._phi[:d], new._phi[d : 2 * d]
            new._e = np.empty_like(self._e)
        memo[id(self)] = new
        return new

    # ---- NumPy single-state path (squared exponential)
    def _build_numpy(self, posts, sx, mx, sy):
        # With z_j = a_j * s - b_j the query's scaled input for dimension j and x_i its scaled
        # training inputs, the SE kernel's exponent -|x_i - z_j|^2 / 2 is a quadratic in the raw
        # state s: [s, s^2, 1] @ G_j. Stacking G_j over dimensions makes the exponents of every
        # action dimension one small vector-matrix product, followed by one exp. One extra
        # all-zero column gives exponent 0, so the buffer ``e`` ends in exp(0) = 1 exactly: the
        # constant terms of the mean and the variance ride along in the two output products.
        d = self.state_dim
        cols, self._spans = [], []
        offset = 0
        for p in posts:
            ls = np.broadcast_to(np.asarray(p.kernel.lengthscale, float), (d,))
            a, b = 1.0 / (sx * ls), mx / (sx * ls)
            x = np.asarray(p.X) / ls  # (n, d_s)
            g = np.empty((2 * d + 1, len(x)))
            g[:d] = (x * a + a * b).T
            g[d : 2 * d] = (-0.5 * a**2)[:, None]
            g[2 * d] = -x @ b - 0.5 * np.sum(x**2, axis=1) - 0.5 * b @ b
            cols.append(g)
            self._spans.append(slice(offset, offset + len(x)))
            offset += len(x)
        cols.append(np.zeros((2 * d + 1, 1)))
        self._G = np.ascontiguousarray(np.hstack(cols))  # (2 d_s + 1, sum n_j + 1)
        self._phi = np.ones(2 * d + 1)
        self._phi_s, self._phi_sq = self._phi[:d], self._phi[d : 2 * d]
        self._e = np.empty(offset + 1)
        sf2 = np.array([float(p.kernel.variance) for p in posts])
        # mean_j = sf2_j sy_j e_j . alpha_j + offset_j: one block-row matrix for all dimensions.
        self._mean_rows = np.zeros((self.action_dim, offset + 1))
        self._mean_rows[:, offset] = self._mean_offset
        # var_j = sf2_j sy_j^2 - sf2_j^2 sy_j^2 |L_j^-1 e_j|^2 (k = sf2 e, so k^T K^-1 k =
        # sf2^2 |L^-1 e|^2) [+ noise_j]: after the solves and squaring, one more product.
        self._var_rows = np.zeros((self.action_dim, offset + 1))
        self._var_rows[:, offset] = sf2 * sy**2 + (self._noise if self.include_noise else 0.0)
        # Rounding can push the function variance a hair below 0 at the data: clamp it there,
        # as GPPosterior.predict does (max(var, 0) + noise == max(var + noise, noise)).
        self._var_floor = self._noise if self.include_noise else np.zeros(self.action_dim)
        # The triangular solves L_j v = e_j, run as U_j^T v = e_j with U_j = L_j^T in packed
        # upper storage: column i of U_j is row i of L_j, contiguous, so BLAS does the forward
        # substitution as dot products over memory read once in order (about 10-20 % faster
        # than dtrsv with the full-storage L for n ~ 350; same arithmetic as the exact solve).
        # A product with a precomputed inverse factor L_j^-1 (dtpmv) costs the same on one
        # thread, but OpenBLAS runs it on all threads, which on a loaded machine is several
        # times slower; dtpsv stays on the calling thread.
        self._solves = []
        for j, (p, span) in enumerate(zip(posts, self._spans, strict=True)):
            self._mean_rows[j, span] = np.asarray(p.alpha) * sf2[j] * sy[j]
            self._var_rows[j, span] = -(sf2[j] ** 2) * sy[j] ** 2
            upper = np.asfortranarray(np.asarray(p.chol, dtype=np.float64).T)
            packed, info = dtrttp(upper, uplo="U")
            if info != 0:
                raise RuntimeError(f"packing the Cholesky factor failed (LAPACK info {info})")
            self._solves.append((span.stop - span.start, packed, span.start))

    def _numpy_call(self, s):
        # Every step writes into preallocated buffers; only the two returned arrays are new.
        e = self._e
        self._phi_s[...] = s
        np.multiply(s, s, out=self._phi_sq)
        np.matmul(self._phi, self._G, out=e)
        np.exp(e, out=e)
        mean = self._mean_rows @ e
        for n, packed, start in self._solves:
            # dtpsv(n, ap, x, incx, offx, lower, trans, diag, overwrite_x): e_j <- L_j^-1 e_j
            dtpsv(n, packed, e, 1, start, 0, 1, 0, 1)
        np.square(e, out=e)  # the final 1 stays 1
        var = self._var_rows @ e
        np.maximum(var, self._var_floor, out=var)
        return mean, var

    # ---- jitted JAX path (any kernel, batches)
    def _build_jax(self, fit, sx, mx, sy, my):
        posts = fit.posteriors
        include_noise = self.include_noise
        adds_posture = self._adds_posture

        def batch(states):
            X = (states - mx) / sx
            out_m, out_v = [], []
            for j, p in enumerate(posts):
                m, v = p.predict(X, include_noise=include_noise)
                out_m.append(m * sy[j] + my[j])
                out_v.append(v * sy[j] ** 2)
            mean = jnp.stack(out_m, axis=-1)
            if adds_posture:
                mean = mean + states[:, : len(posts)]
            return mean, jnp.stack(out_v, axis=-1)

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
            m, v = self._numpy_call(s)
            if self._adds_posture:
                m += s[: self.action_dim]  # a new array on every call
            return m, v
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
