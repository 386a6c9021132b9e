"""Loss gradients against hand derivations and an independent Gaussian NLL."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax import losses

B = 64


@pytest.fixture
def critic_batch():
    rng = np.random.default_rng(0)
    mean = rng.normal(size=B).astype(np.float32) * 2
    std = rng.uniform(0.3, 3.0, size=B).astype(np.float32)
    target = (mean + rng.normal(size=B) * 2).astype(np.float32)
    return jnp.asarray(mean), jnp.asarray(std), jnp.asarray(target)


def my_nll(mean, std, target):
    """-log N(target; mean, std), batch-averaged."""
    return jnp.mean(0.5 * jnp.log(2 * jnp.pi) + jnp.log(std) + (target - mean) ** 2 / (2 * std**2))


def test_dsac_gradient_is_gaussian_nll_gradient_without_stabiliser(critic_batch):
    mean, std, target = critic_batch
    got = jax.grad(losses.dsac_critic_loss, argnums=(0, 1))(mean, std, target, target, 0.0)
    want = jax.grad(my_nll, argnums=(0, 1))(mean, std, target)
    np.testing.assert_allclose(got[0], want[0], rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(got[1], want[1], rtol=1e-4, atol=1e-7)
    # the package's own NLL has the same gradient too
    pkg = jax.grad(losses.gaussian_nll, argnums=(0, 1))(mean, std, target)
    np.testing.assert_allclose(pkg[0], want[0], rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(pkg[1], want[1], rtol=1e-4, atol=1e-7)
    assert float(losses.gaussian_nll(mean, std, target)) == pytest.approx(
        float(my_nll(mean, std, target)) - 0.5 * np.log(2 * np.pi), rel=1e-5)


def test_dsac_gradient_with_stabiliser_and_bound(critic_batch):
    mean, std, target = critic_batch
    c = 0.1
    bounded = losses.bound_targets(target[:, None], mean, 1.0)[:, 0]
    assert not np.allclose(bounded, target)  # the bound is active somewhere
    g_mean, g_std, g_target, g_bounded = jax.grad(losses.dsac_critic_loss, argnums=(0, 1, 2, 3))(
        mean, std, target, bounded, c)
    m, s, y, yb = (np.asarray(a, np.float64) for a in (mean, std, target, bounded))
    # d/dmu:    -(Y - mu) / (sigma^2 + c)        (the unbounded target drives the mean)
    # d/dsigma: -((mu - Y_b)^2 - sigma^2) / (sigma^3 + c)   (the bounded one drives the std)
    np.testing.assert_allclose(g_mean, -(y - m) / (s**2 + c) / B, rtol=1e-4, atol=1e-8)
    np.testing.assert_allclose(g_std, -((m - yb) ** 2 - s**2) / (s**3 + c) / B, rtol=1e-4, atol=1e-8)
    np.testing.assert_array_equal(g_target, 0.0)  # targets are stopped
    np.testing.assert_array_equal(g_bounded, 0.0)


def test_dsac_negative_std_is_treated_as_zero_in_the_scales():
    mean, std, y = jnp.array([0.5]), jnp.array([-0.2]), jnp.array([2.0])
    g_mean, g_std = jax.grad(losses.dsac_critic_loss, argnums=(0, 1))(mean, std, y, y, 0.1)
    assert float(g_mean[0]) == pytest.approx(-(2.0 - 0.5) / 0.1, rel=1e-5)
    assert float(g_std[0]) == pytest.approx(-((0.5 - 2.0) ** 2) / 0.1, rel=1e-5)


def test_bound_targets_clips_around_the_stopped_mean():
    rng = np.random.default_rng(3)
    steps = rng.normal(size=(B, 5)).astype(np.float32) * 3
    mean = rng.normal(size=B).astype(np.float32)
    for bound in (0.5, 1.0, 10.0):
        got = np.asarray(losses.bound_targets(jnp.asarray(steps), jnp.asarray(mean), bound))
        np.testing.assert_allclose(got, np.clip(steps, mean[:, None] - bound, mean[:, None] + bound), atol=1e-6)
    assert np.any(np.abs(steps - mean[:, None]) > 1.0)
    g = jax.grad(lambda m: jnp.sum(losses.bound_targets(jnp.asarray(steps), m, 1.0)))(jnp.asarray(mean))
    np.testing.assert_array_equal(g, 0.0)


def test_mse_critic_loss_value_and_gradient():
    rng = np.random.default_rng(4)
    q = rng.normal(size=(2, B)).astype(np.float32)
    y = rng.normal(size=B).astype(np.float32)
    val, (g_q, g_y) = jax.value_and_grad(losses.mse_critic_loss, argnums=(0, 1))(jnp.asarray(q), jnp.asarray(y))
    assert float(val) == pytest.approx(0.5 * ((q[0] - y) ** 2).mean() + 0.5 * ((q[1] - y) ** 2).mean(), rel=1e-5)
    np.testing.assert_allclose(g_q, (q - y[None]) / B, rtol=1e-5, atol=1e-8)  # each critic regressed on y
    np.testing.assert_array_equal(g_y, 0.0)


def test_policy_loss_gradients():
    rng = np.random.default_rng(5)
    q, logp = rng.normal(size=B).astype(np.float32), rng.normal(size=B).astype(np.float32)
    alpha = jnp.float32(0.3)
    val, (g_q, g_logp, g_alpha) = jax.value_and_grad(losses.policy_loss, argnums=(0, 1, 2))(
        jnp.asarray(q), jnp.asarray(logp), alpha)
    assert float(val) == pytest.approx(float(np.mean(0.3 * logp - q)), rel=1e-5, abs=1e-6)
    np.testing.assert_allclose(g_q, np.full(B, -1.0 / B), rtol=1e-6)
    np.testing.assert_allclose(g_logp, np.full(B, 0.3 / B), rtol=1e-5)
    assert float(g_alpha) == 0.0  # the temperature is held fixed in the policy loss


def test_alpha_loss_gradient():
    rng = np.random.default_rng(6)
    logp = rng.normal(size=B).astype(np.float32)
    target_entropy = -3.0
    val, (g_la, g_logp) = jax.value_and_grad(losses.alpha_loss, argnums=(0, 1))(
        jnp.float32(0.7), jnp.asarray(logp), target_entropy)
    assert float(val) == pytest.approx(-0.7 * float(np.mean(logp + target_entropy)), rel=1e-5)
    # d/dlog_alpha = -(mean log pi + target entropy): alpha grows when entropy < target
    assert float(g_la) == pytest.approx(-float(np.mean(logp)) - target_entropy, rel=1e-5)
    np.testing.assert_array_equal(g_logp, 0.0)
