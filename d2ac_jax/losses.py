"""Critic, policy and temperature losses (pure functions of arrays).

Shapes: ``[batch]`` unless said otherwise; all return scalar means.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["bound_targets", "dsac_critic_loss", "gaussian_nll", "mse_critic_loss", "policy_loss", "alpha_loss"]

sg = jax.lax.stop_gradient


def bound_targets(step_targets: jax.Array, mean: jax.Array, td_bound: float) -> jax.Array:
    """DSAC-v1 clipping of per-step targets around the (stopped) critic mean.

    ``step_targets`` ``[batch, K+1]``, ``mean`` ``[batch]`` -> ``[batch, K+1]``.
    """
    mu = sg(mean)[:, None]
    return mu + jnp.clip(step_targets - mu, -td_bound, td_bound)


def dsac_critic_loss(mean: jax.Array, std: jax.Array, target: jax.Array, bounded_target: jax.Array,
                     stabiliser: float = 0.1, sample_weight: jax.Array | None = None) -> jax.Array:
    """The official DSAC-v1 bounded critic loss.

    ``L = mean(-sg(Y - mu) / (s^2 + c) * mu - (sg((sg(mu) - Y_b)^2) - s^2) / (s^3 + c) * sigma)``
    with ``s = sg(max(sigma, 0))`` and ``c`` the stabiliser. Its gradient is
    that of the Gaussian NLL ``log sigma + (Y - mu)^2 / (2 sigma^2)`` with the
    variance terms damped by ``c`` and the std gradient using the bounded
    target ``Y_b``. ``sample_weight`` ``[batch]`` masks samples out (weighted mean).
    """
    s = sg(jnp.maximum(std, 0.0))
    target, bounded_target = sg(target), sg(bounded_target)
    mean_term = -(target - sg(mean)) / (s**2 + stabiliser) * mean
    std_term = -((sg(mean) - bounded_target) ** 2 - s**2) / (s**3 + stabiliser) * std
    return _mean(mean_term + std_term, sample_weight)


def gaussian_nll(mean: jax.Array, std: jax.Array, target: jax.Array) -> jax.Array:
    """Mean Gaussian negative log-likelihood of ``target`` (without the constant)."""
    return jnp.mean(jnp.log(std) + 0.5 * ((sg(target) - mean) / std) ** 2)


def _mean(x: jax.Array, weight: jax.Array | None) -> jax.Array:
    """Mean over the last axis, optionally weighted per sample (0/1 masks)."""
    if weight is None:
        return jnp.mean(x, axis=-1)
    return jnp.sum(x * weight, axis=-1) / jnp.maximum(jnp.sum(weight), 1.0)


def mse_critic_loss(q: jax.Array, target: jax.Array, sample_weight: jax.Array | None = None) -> jax.Array:
    """Expected-value critics: ``q`` ``[num_critics, batch]`` regressed on ``target`` ``[batch]``.

    Summed over critics (as CleanRL's ``qf1_loss + qf2_loss``), halved.
    ``sample_weight`` ``[batch]`` masks samples out (weighted mean).
    """
    return 0.5 * jnp.sum(_mean((q - sg(target)[None]) ** 2, sample_weight))


def policy_loss(q_new: jax.Array, log_prob: jax.Array, alpha: jax.Array,
                sample_weight: jax.Array | None = None) -> jax.Array:
    """``mean(alpha * log pi(a~|o) - Q(o, a~))`` with ``alpha`` held fixed."""
    return _mean(sg(alpha) * log_prob - q_new, sample_weight)


def alpha_loss(log_alpha: jax.Array, log_prob: jax.Array, target_entropy: float) -> jax.Array:
    """SAC temperature loss ``-mean(log_alpha * sg(log_prob + target_entropy))``."""
    return -jnp.mean(log_alpha * sg(log_prob + target_entropy))
