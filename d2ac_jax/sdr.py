"""Stochastic delay representation (SDR): the delay-weighted critic target.

One window holds ``K + 1`` consecutive transitions ``t .. t + K`` of one
environment (``K`` = max total delay). Index ``k`` carries the reward
``r_{t+k}``, the terminal flag, the episode-end flag (terminal or truncated)
and the soft value of the next observation, ``v_k = z'_k - alpha log pi'_k``.

Target, as the official code's Eq. 6 (single reward ``r_{t+k}``,
discount ``gamma^k``), with one fix: no weight on steps past an episode end::

    valid[0] = 1,  valid[k] = valid[k-1] * (1 - episode_end[k-1])
    w_k = pmf[k] * valid[k] / sum_j pmf[j] * valid[j]   (all on k = 0 if the sum is 0)
    y_k = r_k + gamma^max(k, 1) * (1 - terminal_k) * v_k
    target = sum_k w_k y_k

With ``pmf = [1]`` (no delay) this is the ordinary one-step soft target.
Everything here is for ONE window; vmap over the batch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["sdr_weights", "step_targets", "sdr_target"]


def sdr_weights(episode_ends: jax.Array, pmf: jax.Array) -> jax.Array:
    """Mixture weights ``[K+1]`` over the window, masked at the first episode end."""
    ends = episode_ends.astype(pmf.dtype)
    # valid[k] = prod_{j<k} (1 - end_j): an exclusive cumulative product.
    valid = jnp.cumprod(jnp.concatenate([jnp.ones((1,), pmf.dtype), 1.0 - ends[:-1]]))
    w = pmf * valid
    total = jnp.sum(w)
    fallback = jnp.zeros_like(pmf).at[0].set(1.0)
    return jnp.where(total > 0, w / jnp.where(total > 0, total, 1.0), fallback)


def step_targets(rewards: jax.Array, terminals: jax.Array, next_values: jax.Array, gamma: float | jax.Array) -> jax.Array:
    """Per-step targets ``y_k = r_k + gamma^max(k,1) (1 - terminal_k) v_k``, shape ``[K+1]``."""
    k = jnp.arange(rewards.shape[0])
    discount = jnp.asarray(gamma, rewards.dtype) ** jnp.maximum(k, 1).astype(rewards.dtype)
    return rewards + discount * (1.0 - terminals.astype(rewards.dtype)) * next_values


def sdr_target(rewards: jax.Array, terminals: jax.Array, episode_ends: jax.Array, next_values: jax.Array,
               pmf: jax.Array, gamma: float | jax.Array) -> jax.Array:
    """The SDR target (a scalar) of one window; every input has shape ``[K+1]``."""
    w = sdr_weights(episode_ends, pmf)
    return jnp.sum(w * step_targets(rewards, terminals, next_values, gamma))
