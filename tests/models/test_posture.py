"""PPCA latent posture space: the NumPyro model, MAP fit vs closed-form PCA, encode, decode."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro import handlers

from npimitate.inference.posture_fit import (
    closed_form_ppca,
    fit_latent_space,
    pca_latent_space,
    subspace_angle_deg,
)
from npimitate.models.posture import LatentSpace, ppca
from npimitate.sim.joints import JOINT_LIMITS
from npimitate.sim.retarget import retarget
from npimitate.sim.synthetic_teacher import synthetic_lift


@pytest.fixture(scope="module")
def demo_q() -> np.ndarray:
    return retarget(synthetic_lift(0)).joint_angles


@pytest.fixture(scope="module")
def fitted(demo_q) -> LatentSpace:
    return fit_latent_space(demo_q, 2, rng_key=jax.random.key(0), joint_limits=JOINT_LIMITS)


def test_map_matches_closed_form_pca(demo_q, fitted):
    reference = pca_latent_space(demo_q, 2, joint_limits=JOINT_LIMITS)
    assert subspace_angle_deg(fitted.components, reference.components) < 1.0
    np.testing.assert_allclose(fitted.explained_variance, reference.explained_variance, atol=1e-3)
    _, mu, sigma2 = closed_form_ppca(demo_q, 2)
    np.testing.assert_allclose(fitted.mean, mu, atol=1e-4)
    assert float(fitted.noise_variance) == pytest.approx(sigma2, rel=1e-2)


def test_closed_form_agrees_with_scikit_learn(demo_q):
    decomposition = pytest.importorskip("sklearn.decomposition")
    pca = decomposition.PCA(n_components=2).fit(demo_q)
    ours = pca_latent_space(demo_q, 2, joint_limits=JOINT_LIMITS)
    np.testing.assert_allclose(ours.explained_variance, pca.explained_variance_ratio_, atol=1e-10)
    assert subspace_angle_deg(ours.components, pca.components_.T) < 1e-6
    _, _, sigma2 = closed_form_ppca(demo_q, 2)
    assert sigma2 == pytest.approx(pca.noise_variance_ * (len(demo_q) - 1) / len(demo_q))


def test_recovers_a_known_subspace():
    rng = np.random.default_rng(1)
    basis, _ = np.linalg.qr(rng.normal(size=(25, 2)))
    z = rng.normal(size=(300, 2)) * [0.5, 0.2]
    q = 0.3 + z @ basis.T + rng.normal(scale=0.01, size=(300, 25))
    fitted = fit_latent_space(q, 2, rng_key=jax.random.key(1), joint_limits=JOINT_LIMITS)
    assert subspace_angle_deg(fitted.components, basis) < 1.0
    assert float(fitted.noise_variance) == pytest.approx(1e-4, rel=0.2)


def test_explained_variance_of_the_builtin(fitted):
    ev = np.asarray(fitted.explained_variance)
    assert ev[0] >= ev[1] > 0
    assert 0.95 < ev.sum() <= 1.0  # designed near the paper's 98 %


def test_components_are_orthonormal_and_sign_fixed(demo_q, fitted):
    c = np.asarray(fitted.components)
    np.testing.assert_allclose(c.T @ c, np.eye(2), atol=1e-10)
    other = fit_latent_space(demo_q, 2, rng_key=jax.random.key(7), joint_limits=JOINT_LIMITS)
    np.testing.assert_allclose(other.components, c, atol=1e-3)


def test_encode_decode(demo_q, fitted):
    z = fitted.encode(demo_q)
    assert z.shape == (len(demo_q), 2)
    # decode(encode(q)) is the projection of q: applying it twice changes nothing.
    back = fitted.decode_unclipped(z)
    np.testing.assert_allclose(fitted.decode_unclipped(fitted.encode(back)), back, atol=1e-10)
    np.testing.assert_allclose(fitted.encode(back), z, atol=1e-10)
    # The path is centred on the mean posture.
    np.testing.assert_allclose(np.mean(z, axis=0), 0.0, atol=1e-4)
    # Batched shapes broadcast.
    assert fitted.decode(jnp.zeros((3, 4, 2))).shape == (3, 4, 25)


def test_compiled_one_at_a_time_calls_give_the_eager_numbers_bit_for_bit(demo_q, fitted):
    # the control loop's encode_one / decode_one must not change a closed loop by one ulp
    rng = np.random.default_rng(0)
    for q in np.vstack([demo_q[::7], demo_q[0] + 0.3 * rng.normal(size=(200, demo_q.shape[1]))]):
        assert np.array_equal(fitted.encode_one(q), np.asarray(fitted.encode(q)))
    for z in 2.0 * rng.normal(size=(300, fitted.latent_dim)):
        assert np.array_equal(fitted.decode_one(z), np.asarray(fitted.decode(z)))
    assert fitted.encode_one(demo_q[0]).dtype == np.float64


def test_decode_clips_to_joint_limits(fitted):
    far = fitted.decode(jnp.array([40.0, -40.0]))
    assert np.all(far >= JOINT_LIMITS[:, 0]) and np.all(far <= JOINT_LIMITS[:, 1])
    assert np.any(np.abs(fitted.decode_unclipped(jnp.array([40.0, -40.0])) - far) > 1.0)


def test_decode_unclipped_is_traceable(fitted):
    f = jax.jit(lambda space, z: space.decode_unclipped(z))
    np.testing.assert_allclose(f(fitted, jnp.ones(2)), fitted.decode_unclipped(jnp.ones(2)))
    grad = jax.grad(lambda z: jnp.sum(fitted.decode_unclipped(z)))(jnp.zeros(2))
    np.testing.assert_allclose(grad, np.sum(fitted.components, axis=0))


def test_bad_shapes_raise(fitted):
    with pytest.raises(ValueError, match="q: expected shape"):
        fitted.encode(jnp.zeros(24))
    with pytest.raises(ValueError, match="z: expected shape"):
        fitted.decode(jnp.zeros(3))
    with pytest.raises(ValueError, match="q: expected shape"):
        fit_latent_space(np.zeros((10, 24)), rng_key=jax.random.key(0), joint_limits=JOINT_LIMITS)
    with pytest.raises(ValueError, match="latent_dim"):
        fit_latent_space(np.zeros((10, 25)), 0, rng_key=jax.random.key(0),
                         joint_limits=JOINT_LIMITS)


def test_model_samples_have_the_stated_shapes():
    trace = handlers.trace(handlers.seed(ppca, 0)).get_trace(latent_dim=3, n_frames=7)
    assert trace["W"]["value"].shape == (25, 3)
    assert trace["mu"]["value"].shape == (25,)
    assert trace["q"]["value"].shape == (7, 25)
    assert trace["sigma"]["value"] > 0


def test_an_added_axis_keeps_its_own_coordinate(demo_q, fitted):
    axis = np.zeros(25)
    axis[[3, 9]], axis[[5, 11]] = -1.0, 1.0  # any direction off the principal plane
    space = fitted.with_axis(axis)
    assert (space.latent_dim, space.posture_dim, space.added_axes) == (3, 2, 1)
    z = np.asarray(fitted.encode(demo_q[::20]))
    # a principal posture moved along the axis by b: coordinates (z, b), whatever the overlap
    b = np.linspace(-0.2, 0.3, len(z))
    moved = np.asarray(fitted.decode_unclipped(z)) + b[:, None] * axis
    np.testing.assert_allclose(space.encode(moved), np.column_stack([z, b]), atol=1e-10)
    np.testing.assert_allclose(space.decode_unclipped(np.column_stack([z, b])), moved, atol=1e-12)
    np.testing.assert_allclose(space.explained_variance[:2], fitted.explained_variance)
    assert float(space.explained_variance[2]) == 0.0


def test_an_axis_in_the_principal_plane_is_refused(fitted):
    with pytest.raises(ValueError, match="axis: lies in the span"):
        fitted.with_axis(np.asarray(fitted.components) @ np.array([1.0, -2.0]))
