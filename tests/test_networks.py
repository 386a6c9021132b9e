"""The tanh-Gaussian policy's density and sampler, the log-std clamp and the critic ensemble."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax.networks import (LOG_STD_MAX, LOG_STD_MIN, MIN_CRITIC_STD, MLP, CriticEnsemble, TanhGaussianPolicy,
                               sample_tanh_gaussian, tanh_gaussian_log_prob)


def normal_logpdf(x, mean, std):
    return -0.5 * ((x - mean) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi)


def test_log_prob_is_the_change_of_variables_density():
    """log pi(tanh u) = sum_i [log N(u_i; m_i, s_i) - log(1 - tanh(u_i)^2)], in float64 NumPy."""
    rng = np.random.default_rng(0)
    u = rng.uniform(-4, 4, (64, 3))
    mean, log_std = rng.normal(size=(64, 3)), rng.uniform(-2, 0.5, (64, 3))
    want = np.sum(normal_logpdf(u, mean, np.exp(log_std)) - np.log(1 - np.tanh(u) ** 2), axis=-1)
    got = tanh_gaussian_log_prob(*(jnp.asarray(x, jnp.float32) for x in (u, mean, log_std)))
    assert got.shape == (64,)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)


def test_log_prob_stays_finite_where_tanh_saturates():
    """At |u| = 15, 1 - tanh(u)^2 is 0 in float32; the stable form gives log(4) - 2|u| - ..."""
    u = jnp.array([[15.0], [-15.0]])
    got = np.asarray(tanh_gaussian_log_prob(u, jnp.zeros_like(u), jnp.zeros_like(u)))
    # log(1 - tanh^2 u) = log(4) - 2|u| - 2 log(1 + e^{-2|u|}), the last term ~ 0 here
    want = normal_logpdf(15.0, 0.0, 1.0) - (np.log(4.0) - 30.0)
    np.testing.assert_allclose(got, [want, want], rtol=1e-6)


def test_sampled_actions_follow_the_density():
    """Histogram of tanh-Gaussian samples vs the bin integrals of exp(log pi) over the action."""
    mean, log_std = jnp.array([0.4]), jnp.array([0.2])
    n = 200_000
    keys = jax.random.split(jax.random.key(0), n)
    actions, log_probs = jax.vmap(lambda k: sample_tanh_gaussian(k, mean, log_std))(keys)
    a = np.asarray(actions[:, 0])
    assert np.all(np.abs(a) < 1)
    edges = np.linspace(-1, 1, 21)
    freq = np.histogram(a, edges)[0] / n
    # density of the action a = tanh(u): N(atanh a) / (1 - a^2), integrated on a fine grid per bin
    grid = np.linspace(-1 + 1e-9, 1 - 1e-9, 400_001)
    density = np.exp(normal_logpdf(np.arctanh(grid), 0.4, np.exp(0.2))) / (1 - grid ** 2)
    cdf = np.concatenate([[0.0], np.cumsum((density[1:] + density[:-1]) / 2 * np.diff(grid))])
    want = np.diff(np.interp(edges, grid, cdf))
    assert want.sum() == pytest.approx(1.0, abs=1e-3)
    np.testing.assert_allclose(freq, want, atol=5 * np.sqrt(0.25 / n))
    # the sampler's log-prob is the density at the action it returned (where atanh is well conditioned)
    inner = np.abs(a) < 0.99
    np.testing.assert_allclose(np.asarray(log_probs)[inner],
                               normal_logpdf(np.arctanh(a[inner].astype(np.float64)), 0.4, np.exp(0.2))
                               - np.log(1 - a[inner].astype(np.float64) ** 2), rtol=1e-3, atol=1e-3)


def test_policy_log_std_is_the_clamped_network_output():
    policy = TanhGaussianPolicy(action_size=2, hidden=(8,))
    obs = jax.random.normal(jax.random.key(1), (32, 3))
    params = policy.init(jax.random.key(2), obs)
    params = jax.tree.map(lambda x: 30.0 * x, params)  # raw outputs far outside the clamp
    mean, log_std = policy.apply(params, obs)
    raw = MLP((8,), 4).apply({"params": params["params"]["MLP_0"]}, obs)
    assert np.any(raw[:, 2:] > LOG_STD_MAX) and np.any(raw[:, 2:] < LOG_STD_MIN)
    np.testing.assert_array_equal(mean, raw[:, :2])
    np.testing.assert_array_equal(log_std, np.clip(raw[:, 2:], LOG_STD_MIN, LOG_STD_MAX))


@pytest.mark.parametrize("distributional", [True, False])
def test_critic_ensemble_members_are_separate_critics(distributional):
    """Member i of the ensemble is one MLP on [obs, action] with parameter slice i; std = softplus + eps."""
    critic = CriticEnsemble(num_critics=2, hidden=(8,), distributional=distributional)
    obs, action = jax.random.normal(jax.random.key(3), (5, 3)), jax.random.uniform(jax.random.key(4), (5, 2))
    params = critic.init(jax.random.key(5), obs, action)
    mean, std = critic.apply(params, obs, action)
    assert mean.shape == std.shape == (2, 5)
    x = jnp.concatenate([obs, action], axis=-1)
    outs = []
    for i in range(2):
        member = jax.tree.map(lambda p: p[i], params["params"]["critics"]["MLP_0"])
        out = MLP((8,), 2 if distributional else 1).apply({"params": member}, x)
        outs.append(out)
        np.testing.assert_allclose(mean[i], out[:, 0], rtol=1e-6, atol=1e-6)
        want_std = np.log1p(np.exp(np.asarray(out[:, 1], np.float64))) + MIN_CRITIC_STD if distributional else 0.0
        np.testing.assert_allclose(std[i], np.broadcast_to(want_std, (5,)), rtol=1e-5, atol=1e-7)
    assert not np.allclose(outs[0], outs[1])  # independently initialised
