"""The COP-against-lean model of the static holds recovers known lines, censored holds included."""

import jax
import jax.numpy as jnp
import numpy as np

from npimitate.inference.map import map_estimate
from npimitate.models.balance import (
    FELL_BACK,
    FELL_FORWARD,
    HELD,
    balancing_lean,
    cop_lean_model,
)


def _holds(alpha, beta, leans, noise, rng):
    posture = np.repeat(np.arange(len(alpha)), len(leans))
    lean = np.tile(leans, len(alpha))
    cop = alpha[posture] + beta[posture] * lean + noise * rng.standard_normal(len(lean))
    outcome = np.where(cop > 1.0, FELL_FORWARD, np.where(cop < -1.0, FELL_BACK, HELD))
    # a tipped hold reads whatever the COP was as it tipped: the model must not use it
    reading = np.where(outcome == HELD, cop, 5.0 * np.sign(cop))
    return posture, lean, reading, outcome


def test_the_map_recovers_the_lines_and_their_balancing_leans():
    rng = np.random.default_rng(0)
    alpha = np.array([0.5, 1.3, 0.9, 1.6])
    beta = np.array([-5.0, -5.5, -4.8, -5.2])
    leans = np.linspace(0.0, 0.5, 6)
    posture, lean, cop, outcome = _holds(alpha, beta, leans, 0.02, rng)
    assert np.any(outcome == FELL_FORWARD) and np.any(outcome == FELL_BACK)
    fit = map_estimate(
        cop_lean_model, jax.random.PRNGKey(0), jnp.asarray(posture), jnp.asarray(lean),
        jnp.asarray(cop), jnp.asarray(outcome), num_postures=4, restarts=2, num_steps=2000,
    )  # fmt: skip
    np.testing.assert_allclose(fit.params["alpha"], alpha, atol=0.08)
    np.testing.assert_allclose(fit.params["beta"], beta, atol=0.4)
    lean_zero = np.asarray(balancing_lean(fit.params["alpha"], fit.params["beta"]))
    np.testing.assert_allclose(lean_zero, -alpha / beta, atol=0.02)


def test_censored_holds_count_as_the_cop_beyond_the_support():
    # one posture, its line seen only through holds that tipped forward at small leans and held
    # at large ones: dropping the tipped holds would leave the intercept free; censoring bounds it
    rng = np.random.default_rng(1)
    posture, lean, cop, outcome = _holds(np.array([1.6]), np.array([-5.0]),
                                         np.linspace(0.0, 0.5, 6), 0.01, rng)  # fmt: skip
    fit = map_estimate(
        cop_lean_model, jax.random.PRNGKey(1), jnp.asarray(posture), jnp.asarray(lean),
        jnp.asarray(cop), jnp.asarray(outcome), num_postures=1, restarts=2, num_steps=2000,
    )  # fmt: skip
    predicted = fit.params["alpha"] + fit.params["beta"] * lean
    assert np.all(predicted[outcome == FELL_FORWARD] > 0.9)
    np.testing.assert_allclose(predicted[outcome == HELD], cop[outcome == HELD], atol=0.05)


def test_balancing_lean_is_the_line_s_root_and_nan_where_leaning_back_does_not_help():
    lean = np.asarray(balancing_lean(jnp.array([1.0, 0.5, 0.5]), jnp.array([-4.0, 2.0, -5.0]),
                                     target=0.1))  # fmt: skip
    np.testing.assert_allclose(lean[[0, 2]], [0.9 / 4.0, 0.4 / 5.0])
    assert np.isnan(lean[1])
