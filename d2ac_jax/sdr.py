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

Where the mass comes from (``sdr_law``): ``send``, the total delay's pmf (the
paper and the official code); ``arrival``, the law of the row at which a_t's
consequence first reaches the agent (:func:`d2ac_jax.delays.arrival`);
``hindsight`` (the default), all mass on that row itself, read after the fact from each
row's ``action_lag`` (:func:`hindsight_mass`). A window whose mass all lies
past the episode end holds an action whose consequence never arrived: its
target falls back to k = 0 (the paper table's runs), or the window is dropped
from the critic loss (``sdr_unapplied: drop``, see :func:`mixture_weights`).

What each k-step target sums (``sdr_return``): ``single``, the official code's
``y_k`` above; ``nstep``, the discounted rewards of rows ``0..k`` and the
bootstrap one step after row k (:func:`nstep_targets`), i.e. the (k+1)-step
return of the delayed env: on-policy, and but for the entropy bonus of the
intermediate steps, every ``y_k`` estimates the same value, so the law trades
bias for variance rather than setting the fixed point. Under ``nstep`` the mass past an episode
end moves onto the end row, whose target is then the episode's exact tail
(:func:`truncated_weights`), instead of being renormalised away.

``credit`` (:func:`credit_target`) mixes nothing: from each row's record of
the inner step (the reward earned, which action it applied) it sums the
rewards a_t itself earned and bootstraps one agent step later, so every
reward enters exactly one action's target, that of the action that earned it.
Everything here is for ONE window; vmap over the batch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["episode_mask", "mixture_weights", "truncated_weights", "sdr_weights", "hindsight_mass",
           "step_targets", "nstep_targets", "sdr_target", "credit_terms", "credit_target"]


def episode_mask(episode_ends: jax.Array, dtype=jnp.float32) -> jax.Array:
    """``valid[k] = prod_{j<k} (1 - end_j)``, ``[K+1]``: 1 while index k is in the window's first episode."""
    ends = episode_ends.astype(dtype)
    return jnp.cumprod(jnp.concatenate([jnp.ones((1,), dtype), 1.0 - ends[:-1]]))


def mixture_weights(episode_ends: jax.Array, mass: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(weights [K+1], arrived [])``: ``mass`` masked at the first episode end and renormalised.

    ``arrived`` is 1.0 when some mass lies inside the episode, else 0.0 and the
    weights are all on k = 0 (the fallback).
    """
    w = mass * episode_mask(episode_ends, mass.dtype)
    total = jnp.sum(w)
    arrived = total > 0
    fallback = jnp.zeros_like(mass).at[0].set(1.0)
    weights = jnp.where(arrived, w / jnp.where(arrived, total, 1.0), fallback)
    return weights, arrived.astype(mass.dtype)


def truncated_weights(episode_ends: jax.Array, mass: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(weights [K+1], arrived [])`` for ``nstep`` targets: the mass past the first episode end moves onto it.

    With ``e`` the first row that ends the episode (the last row if none does),
    ``w_k = mass_k`` for ``k < e``, ``w_e = sum_{j>=e} mass_j``, 0 after. An
    all-zero ``mass`` (hindsight: a_t's consequence never arrived) is one-hot at
    ``e``. ``arrived`` is as in :func:`mixture_weights`.
    """
    valid = episode_mask(episode_ends, mass.dtype)  # 1 on rows 0..e
    k = jnp.arange(mass.shape[0])
    end = jnp.sum(valid.astype(jnp.int32)) - 1  # e: rows 0..e are in the first episode
    at_end = (k == end).astype(mass.dtype)
    total = jnp.sum(mass)
    tail = jnp.where(total > 0, jnp.sum(mass * (k >= end)), 1.0)
    weights = mass * (k < end) + tail * at_end
    return weights / jnp.where(total > 0, total, 1.0), (jnp.sum(mass * valid) > 0).astype(mass.dtype)


def sdr_weights(episode_ends: jax.Array, pmf: jax.Array) -> jax.Array:
    """Mixture weights ``[K+1]`` over the window, masked at the first episode end."""
    return mixture_weights(episode_ends, pmf)[0]


def hindsight_mass(action_lag: jax.Array, dtype=jnp.float32) -> jax.Array:
    """One-hot ``[K+1]`` at the first row whose next observation reflects a_t (or a newer action).

    ``action_lag[k]`` (int) is row ``t + k``'s sent-action index minus the
    sent index of the newest action its next observation reflects, so that
    observation reflects a_t iff ``action_lag[k] <= k``. All zeros if no row of
    the window does (the episode ended first, or a_t's consequence lies past
    the window, which the env's semantics rule out within an episode).
    """
    k = jnp.arange(action_lag.shape[0])
    hit = action_lag <= k
    first = jnp.argmax(hit)
    return jnp.where(jnp.any(hit) & (k == first), 1.0, 0.0).astype(dtype)


def step_targets(rewards: jax.Array, terminals: jax.Array, next_values: jax.Array, gamma: float | jax.Array) -> jax.Array:
    """Per-step targets ``y_k = r_k + gamma^max(k,1) (1 - terminal_k) v_k``, shape ``[K+1]``."""
    k = jnp.arange(rewards.shape[0])
    discount = jnp.asarray(gamma, rewards.dtype) ** jnp.maximum(k, 1).astype(rewards.dtype)
    return rewards + discount * (1.0 - terminals.astype(rewards.dtype)) * next_values


def nstep_targets(rewards: jax.Array, terminals: jax.Array, next_values: jax.Array,
                  gamma: float | jax.Array) -> jax.Array:
    """(k+1)-step returns ``y_k = sum_{i<=k} gamma^i r_i + gamma^(k+1) (1 - terminal_k) v_k``, ``[K+1]``.

    Rows past an episode end carry garbage; the weights must put no mass there.
    """
    k = jnp.arange(rewards.shape[0]).astype(rewards.dtype)
    discount = jnp.asarray(gamma, rewards.dtype) ** k
    return jnp.cumsum(discount * rewards) + discount * gamma * (1.0 - terminals.astype(rewards.dtype)) * next_values


def sdr_target(rewards: jax.Array, terminals: jax.Array, episode_ends: jax.Array, next_values: jax.Array,
               pmf: jax.Array, gamma: float | jax.Array) -> jax.Array:
    """The SDR target (a scalar) of one window; every input has shape ``[K+1]``."""
    w = sdr_weights(episode_ends, pmf)
    return jnp.sum(w * step_targets(rewards, terminals, next_values, gamma))


def credit_terms(inner_rewards: jax.Array, applied_lag: jax.Array, inner_terminal: jax.Array,
                 terminals: jax.Array, episode_ends: jax.Array, gamma: float | jax.Array
                 ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``(own [], cut [], applied [])`` of a_t's window for :func:`credit_target`; inputs ``[K+1]``.

    Row ``k`` records the inner env's step during agent step ``t + k``: its
    reward, ``applied_lag[k]`` (``t + k`` minus the sent index of the action
    it applied, -1 once ended) and whether it terminated there; ``terminals``
    and ``episode_ends`` are the agent's flags of the rows' next observations.
    a_t earned row k's reward iff ``applied_lag[k] == k``; rows past the
    window's first episode end belong to the next episode.

    ``own = sum_k gamma^k r_k`` over those rows (rewards discounted by when
    they were earned). ``cut`` is 1 when nothing follows to bootstrap from:
    the inner env terminated while a_t or an older action was applied (no
    later action acts), or row 0's next observation is the terminal one.
    ``applied`` is 1 if a_t acted at all (0: superseded by a newer action,
    or sent after the inner env ended).
    """
    dtype = inner_rewards.dtype
    k = jnp.arange(inner_rewards.shape[0])
    valid = episode_mask(episode_ends, dtype) > 0
    earned = valid & (applied_lag == k)
    own = jnp.sum(jnp.where(earned, jnp.asarray(gamma, dtype) ** k.astype(dtype) * inner_rewards, 0.0))
    cut = jnp.any(valid & (inner_terminal > 0) & (applied_lag >= k)) | (terminals[0] > 0)
    return own, cut.astype(dtype), jnp.any(earned).astype(dtype)


def credit_target(inner_rewards: jax.Array, applied_lag: jax.Array, inner_terminal: jax.Array,
                  terminals: jax.Array, episode_ends: jax.Array, next_value: jax.Array,
                  gamma: float | jax.Array) -> jax.Array:
    """``own + gamma (1 - cut) v`` (a scalar): a_t's own rewards and the value one agent step later.

    ``next_value`` (``[]``) is the soft value of row 0's next observation.
    Under observation delays alone a_t acts at its own step, so this is
    ``r_t + gamma (1 - terminal_t) v``, the one-step target with the reward
    that the delayed stream brings later moved back to the action that
    earned it: on a constant reward of 1 the fixed point is ``1 / (1 -
    gamma)`` under every delay law. Inputs as in :func:`credit_terms`.
    """
    own, cut, _ = credit_terms(inner_rewards, applied_lag, inner_terminal, terminals, episode_ends, gamma)
    return own + gamma * (1.0 - cut) * next_value
