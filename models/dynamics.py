"""Sensor-dynamics forward model P(s_{t+1} | s_t, a_t) as a sparse Gaussian process (section II-C).

The planner of the paper learns how its sensors respond to its actions instead of using a physics
model. The state is ``s = (z1, z2, cop, pitch_rate)`` (latent posture from the joint encoders, plus
the dynamics sensors; ``state_names`` where the latent space has more dimensions) and the action
``a`` is the latent target posture. The model predicts the change ``s_{t+1} - s_t`` from
``x = (s_t, a_t)``, one independent GP per state dimension with an ARD stationary kernel: squared
exponential by default (eq. 5), or a Matern kernel by name (``DYNAMICS_KERNELS``); the
hyperparameter priors are arguments too.

To keep every jitted function at one shape across planning trials the GP is a sparse approximation
with a fixed number ``n`` of training pairs and a fixed number ``m`` of inducing inputs chosen among
them (``APPROXIMATIONS``): the deterministic training conditional (DTC, projected process), the
variational free energy (VFE: DTC's predictions, its evidence less the trace of ``K_nn - Q_nn``
over twice the noise, Titsias 2009; the planner's default, ``PlannerConfig``) or the fully
independent training conditional (FITC: the diagonal of ``K_nn - Q_nn`` added to the noise,
Snelson & Ghahramani 2006). Each one's
marginal likelihood costs ``O(n m^2)`` and a prediction ``O(m^2)``, which is what makes rolling the
model through every step of the motion inside the planning DBN cheap.

Two pieces live here:

* ``sensor_dynamics_model(inputs, inducing, deltas)``: the NumPyro generative model whose
  hyperparameters are fitted by MAP (in ``npimitate.inference``).
* ``condition_sensor_dynamics(...) -> SensorDynamics``: the GP conditioned on data, a small frozen
  pytree that the DBN calls as ``transition(state, action) -> (delta_mean, delta_var)``.

Inputs and outputs are standardised by the caller-supplied scales stored in ``SensorDynamics`` so
that the default priors (unit-scale length scales and signal variances) are sensible.

The GP's prior mean is zero by default. ``linear_prior_mean`` fits an affine map of the
(standardised) inputs to the changes by least squares; conditioned with it, the GP models only the
residual, and far from the data the model falls back to the affine map instead of to "no change".
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist

from npimitate.models.kernels import ARD_KERNELS
from npimitate.models.pytree import pytree_dataclass


def state_names(latent_dim: int = 2) -> tuple[str, ...]:
    """The state's entries in order: ``z1 .. z<latent_dim>``, then ``cop`` and ``pitch_rate``."""
    return tuple(f"z{i + 1}" for i in range(latent_dim)) + ("cop", "pitch_rate")


STATE_NAMES: tuple[str, ...] = state_names(2)
"""The paper's state: two latent posture coordinates and the dynamics sensors."""

# Kernels of the dynamics GP by name: each is built as ``cls(variance, lengthscale)`` (ARD).
DYNAMICS_KERNELS = ARD_KERNELS

# Relative jitter on the inducing kernel matrix; float64 keeps this small.
_JITTER = 1e-6

# The sparse approximations of the dynamics GP (the module docstring).
APPROXIMATIONS: tuple[str, ...] = ("dtc", "vfe", "fitc")


def _check_2d(name: str, array: jax.Array, columns: int | None = None) -> None:
    if array.ndim != 2 or (columns is not None and array.shape[1] != columns):
        want = f"(n, {columns})" if columns is not None else "(n, d)"
        raise ValueError(f"{name} must have shape {want}, got {tuple(array.shape)}")


def dynamics_kernel(name: str):
    """The kernel class of the dynamics GP called ``name`` (a key of ``DYNAMICS_KERNELS``)."""
    try:
        return DYNAMICS_KERNELS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"kernel: expected one of {sorted(DYNAMICS_KERNELS)}, got {name!r}"
        ) from None


def check_approximation(name: str) -> str:
    """``name`` if it is one of ``APPROXIMATIONS``; else a ValueError naming the choices."""
    if name not in APPROXIMATIONS:
        raise ValueError(f"approximation: expected one of {APPROXIMATIONS}, got {name!r}")
    return name


def _kernel_matrices(variance, lengthscale, inputs, inducing, kernel_name="se"):
    """One output's ``K_mm (m, m)`` with jitter and ``K_mn (m, n)``."""
    kernel = dynamics_kernel(kernel_name)(variance, lengthscale)
    k_mm = kernel(inducing, inducing) + _JITTER * variance * jnp.eye(inducing.shape[0])
    return k_mm, kernel(inducing, inputs)


def sensor_dynamics_model(
    inputs: jax.Array,
    inducing: jax.Array,
    deltas: jax.Array | None = None,
    *,
    num_outputs: int | None = None,
    kernel: str = "se",
    lengthscale_prior: dist.Distribution | None = None,
    variance_prior: dist.Distribution | None = None,
    noise_prior: dist.Distribution | None = None,
    approximation: str = "dtc",
) -> None:
    """Sparse-GP regression of standardised state changes on standardised ``(s_t, a_t)``.

    Args:
        inputs: ``(n, d_x)`` standardised inputs ``x = (s_t, a_t)``.
        inducing: ``(m, d_x)`` inducing inputs (a fixed subset of ``inputs``).
        deltas: ``(n, d_s)`` standardised state changes, or ``None`` to sample them.
        num_outputs: ``d_s``; needed only when ``deltas`` is ``None``.
        kernel: name of the ARD kernel, a key of ``DYNAMICS_KERNELS`` (default squared exponential).
        lengthscale_prior: prior of each ARD length scale, shape ``(d_s, d_x)`` after broadcasting;
            default LogNormal(0, 1).
        variance_prior: prior of each output's signal variance sigma_f^2; default LogNormal(0, 1).
        noise_prior: prior of each output's noise variance sigma_n^2; default LogNormal(-3, 1.5).
        approximation: ``"dtc"``, ``"vfe"`` or ``"fitc"`` (``APPROXIMATIONS``).

    Sites: ``lengthscale (d_s, d_x)``, ``variance (d_s,)``, ``noise (d_s,)``, ``deltas (n, d_s)``.
    """
    _check_2d("inputs", inputs)
    _check_2d("inducing", inducing, inputs.shape[1])
    if deltas is not None:
        _check_2d("deltas", deltas)
        if deltas.shape[0] != inputs.shape[0]:
            raise ValueError(
                f"deltas must have {inputs.shape[0]} rows like inputs, got {deltas.shape[0]}"
            )
        num_outputs = deltas.shape[1]
    if num_outputs is None:
        raise ValueError("num_outputs is required when deltas is None")
    dynamics_kernel(kernel)  # an unknown name fails here, before any tracing
    check_approximation(approximation)
    d_x = inputs.shape[1]
    lengthscale_prior = lengthscale_prior or dist.LogNormal(0.0, 1.0)
    variance_prior = variance_prior or dist.LogNormal(0.0, 1.0)
    noise_prior = noise_prior or dist.LogNormal(-3.0, 1.5)

    with numpyro.plate("outputs", num_outputs, dim=-1):
        variance = numpyro.sample("variance", variance_prior)
        noise = numpyro.sample("noise", noise_prior)
    lengthscale = numpyro.sample(
        "lengthscale", lengthscale_prior.expand((num_outputs, d_x)).to_event(2)
    )

    def factor(var, ls):
        k_mm, k_mn = _kernel_matrices(var, ls, inputs, inducing, kernel)
        chol = jnp.linalg.cholesky(k_mm)
        # Q_nn = K_nm K_mm^-1 K_mn = W^T W with W = L^-1 K_mn, the DTC prior covariance.
        return jax.scipy.linalg.solve_triangular(chol, k_mn, lower=True).T

    cov_factor = jax.vmap(factor)(variance, lengthscale)  # (d_s, n, m)
    # diag(K_nn - Q_nn): a stationary kernel's diagonal is its signal variance
    residual = jnp.maximum(variance[:, None] - jnp.sum(cov_factor**2, axis=-1), 0.0)
    cov_diag = jnp.broadcast_to(noise[:, None], cov_factor.shape[:2])
    if approximation == "fitc":
        cov_diag = cov_diag + residual
    elif approximation == "vfe":
        numpyro.factor("vfe_trace", -0.5 * jnp.sum(jnp.sum(residual, axis=-1) / noise))
    observed = None if deltas is None else deltas.T
    numpyro.sample(
        "deltas",
        dist.LowRankMultivariateNormal(jnp.zeros(cov_diag.shape), cov_factor, cov_diag).to_event(1),
        obs=observed,
    )


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class SensorDynamics:
    """A conditioned sparse-GP forward model, called as ``transition(state, action)``.

    Attributes (``d_x = d_s + d_a``):
        inducing: ``(m, d_x)`` standardised inducing inputs.
        variance: ``(d_s,)`` signal variances; lengthscale ``(d_s, d_x)``; noise ``(d_s,)``.
        weights: ``(d_s, m)`` so that the standardised mean is ``k_m(x) @ weights[j]``.
        precision_gap: ``(d_s, m, m)`` ``K_mm^-1 - Sigma``; the latent variance is
            ``k(x, x) - k_m(x)^T precision_gap k_m(x)``.
        x_mean, x_scale: ``(d_x,)`` input standardisation; y_mean, y_scale: ``(d_s,)`` outputs.
        mean_weights: ``(d_x + 1, d_s)`` affine prior mean in standardised units (last row: the
            offset), ``[x, 1] @ mean_weights``; zeros for the zero prior mean.
        kernel: name of the ARD kernel (static, a key of ``DYNAMICS_KERNELS``).
    """

    inducing: jax.Array
    variance: jax.Array
    lengthscale: jax.Array
    noise: jax.Array
    weights: jax.Array
    precision_gap: jax.Array
    x_mean: jax.Array
    x_scale: jax.Array
    y_mean: jax.Array
    y_scale: jax.Array
    mean_weights: jax.Array
    kernel: str = dataclasses.field(default="se", metadata={"static": True})

    @property
    def state_dim(self) -> int:
        return self.y_mean.shape[0]

    def predict(self, inputs: jax.Array, *, include_noise: bool = True):
        """Predictive mean and variance of the state change for ``inputs: (k, d_x)`` (raw units).

        Returns ``(mean (k, d_s), var (k, d_s))``; with ``include_noise`` the variance is that of an
        observed next state (latent variance plus the fitted noise), which is what the DBN needs.
        """
        x = (inputs - self.x_mean) / self.x_scale

        def one_output(var, ls, noise, w, gap):
            k_xm = dynamics_kernel(self.kernel)(var, ls)(x, self.inducing)  # (k, m)
            mean = k_xm @ w
            latent = var - jnp.sum((k_xm @ gap) * k_xm, axis=1)
            latent = jnp.maximum(latent, 0.0)
            return mean, latent + (noise if include_noise else 0.0)

        mean, var = jax.vmap(one_output)(
            self.variance, self.lengthscale, self.noise, self.weights, self.precision_gap
        )
        mean = mean.T + affine_mean(x, self.mean_weights)
        return (mean * self.y_scale + self.y_mean, var.T * self.y_scale**2)

    def __call__(self, state: jax.Array, action: jax.Array):
        """One step: ``state (d_s,)``, ``action (d_a,)`` -> (delta_mean, delta_var), each (d_s,)."""
        mean, var = self.predict(jnp.concatenate([state, action])[None, :])
        return mean[0], var[0]


def affine_mean(x: jax.Array, mean_weights: jax.Array) -> jax.Array:
    """The affine prior mean ``[x, 1] @ mean_weights`` for standardised ``x (k, d_x)``."""
    return x @ mean_weights[:-1] + mean_weights[-1]


def linear_prior_mean(x: jax.Array, y: jax.Array, *, ridge: float = 1e-6) -> jax.Array:
    """Least-squares affine map ``[x, 1] @ W ~ y`` of standardised inputs ``x (n, d_x)`` to
    standardised changes ``y (n, d_s)``: ``W (d_x + 1, d_s)``, a ridge of ``ridge * n`` keeping
    it defined when inputs are collinear (e.g. repeated rows)."""
    _check_2d("x", x)
    _check_2d("y", y)
    design = jnp.concatenate([x, jnp.ones((x.shape[0], 1))], axis=1)
    gram = design.T @ design + ridge * x.shape[0] * jnp.eye(design.shape[1])
    return jnp.linalg.solve(gram, design.T @ y)


def condition_sensor_dynamics(
    inputs: jax.Array,
    deltas: jax.Array,
    inducing_index: jax.Array,
    *,
    variance: jax.Array,
    lengthscale: jax.Array,
    noise: jax.Array,
    x_mean: jax.Array,
    x_scale: jax.Array,
    y_mean: jax.Array,
    y_scale: jax.Array,
    mean_weights: jax.Array | None = None,
    kernel: str = "se",
    approximation: str = "dtc",
) -> SensorDynamics:
    """Condition the sparse GP on raw training pairs and return the forward model.

    Args:
        inputs: ``(n, d_x)`` raw ``(s_t, a_t)``; deltas: ``(n, d_s)`` raw ``s_{t+1} - s_t``.
        inducing_index: ``(m,)`` integer rows of ``inputs`` used as inducing inputs.
        variance, lengthscale, noise: hyperparameters as sampled by ``sensor_dynamics_model``
            (standardised units), shapes ``(d_s,)``, ``(d_s, d_x)``, ``(d_s,)``.
        x_mean, x_scale, y_mean, y_scale: standardisation, ``(d_x,)`` and ``(d_s,)``.
        mean_weights: ``(d_x + 1, d_s)`` affine prior mean (``linear_prior_mean``) in standardised
            units; the GP is conditioned on what it leaves. None: the zero prior mean.
        kernel: the kernel name the hyperparameters were fitted with.
        approximation: the sparse approximation (``APPROXIMATIONS``); DTC and VFE predict alike,
            FITC weighs each training pair by its own noise, ``noise + k(x, x) - Q(x, x)``.
    """
    _check_2d("inputs", inputs)
    _check_2d("deltas", deltas)
    check_approximation(approximation)
    x = (inputs - x_mean) / x_scale
    if mean_weights is None:
        mean_weights = jnp.zeros((x.shape[1] + 1, deltas.shape[1]))
    y = (deltas - y_mean) / y_scale - affine_mean(x, mean_weights)
    z = x[inducing_index]
    m = z.shape[0]

    def one_output(var, ls, nz, y_j):
        k_mm, k_mn = _kernel_matrices(var, ls, x, z, kernel)
        chol = jnp.linalg.cholesky(k_mm)
        v = jax.scipy.linalg.solve_triangular(chol, k_mn, lower=True)  # (m, n)
        if approximation == "fitc":  # each training pair's own noise
            v_scaled = v / (nz + jnp.maximum(var - jnp.sum(v**2, axis=0), 0.0))
            b = jnp.eye(m) + v_scaled @ v.T
        else:
            b = jnp.eye(m) + (v @ v.T) / nz
        chol_b = jnp.linalg.cholesky(b)
        b_inv = jax.scipy.linalg.cho_solve((chol_b, True), jnp.eye(m))
        chol_inv = jax.scipy.linalg.solve_triangular(chol, jnp.eye(m), lower=True)  # L^-1
        # Sigma = L^-T B^-1 L^-1 and K_mm^-1 = L^-T L^-1, so the gap is L^-T (I - B^-1) L^-1.
        gap = chol_inv.T @ (jnp.eye(m) - b_inv) @ chol_inv
        if approximation == "fitc":
            weights = chol_inv.T @ (b_inv @ (v_scaled @ y_j))
        else:
            weights = chol_inv.T @ (b_inv @ (v @ y_j)) / nz
        return weights, 0.5 * (gap + gap.T)

    weights, gap = jax.vmap(one_output)(variance, lengthscale, noise, y.T)
    return SensorDynamics(
        inducing=z,
        variance=jnp.asarray(variance),
        lengthscale=jnp.asarray(lengthscale),
        noise=jnp.asarray(noise),
        weights=weights,
        precision_gap=gap,
        x_mean=jnp.asarray(x_mean),
        x_scale=jnp.asarray(x_scale),
        y_mean=jnp.asarray(y_mean),
        y_scale=jnp.asarray(y_scale),
        mean_weights=jnp.asarray(mean_weights),
        kernel=kernel,
    )
