"""One soft actor-critic code path for d2ac, dsac, sac and sac_sdr.

The algorithms differ only by the switches of :class:`~d2ac_jax.config.
AlgorithmSpec`: the critic head and loss (Gaussian return with the DSAC-v1
bounded loss, or expected value with MSE and clipped double-Q), the target
(SDR mixture over a window of K + 1 transitions, or one step: a window of 1)
and where the next action comes from (target or live policy).

A batch is a dict of ``[batch, window, ...]`` arrays (see
:func:`d2ac_jax.buffer.sample`): ``obs``, ``action``, ``reward``,
``terminal``, ``episode_end``, ``next_obs``. Only index 0 of ``obs`` and
``action`` is the pair being trained; the whole window feeds the target. The
``window`` target evaluations run as one batched network pass.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
import optax
from flax import struct

from d2ac_jax import losses, sdr
from d2ac_jax.config import AgentConfig
from d2ac_jax.networks import CriticEnsemble, TanhGaussianPolicy, sample_tanh_gaussian

__all__ = ["AgentState", "Agent", "make_agent", "make_update"]

Params = Any
Batch = dict[str, jax.Array]
Metrics = dict[str, jax.Array]


@struct.dataclass
class AgentState:
    """Everything the learner updates; a pytree (vmappable over seeds, donatable)."""

    policy_params: Params
    critic_params: Params
    target_policy_params: Params
    target_critic_params: Params
    policy_opt: optax.OptState
    critic_opt: optax.OptState
    alpha_opt: optax.OptState
    log_alpha: jax.Array  # []
    pmf: jax.Array  # [window] delay pmf the target mixes with (data, so delays can be vmapped)
    step: jax.Array  # [] int32 critic updates done


@struct.dataclass
class Agent:
    """The learner's pure functions, built by :func:`make_agent`."""

    init: Callable[[jax.Array, jax.Array], AgentState] = struct.field(pytree_node=False)
    update: Callable[[AgentState, Batch, jax.Array], tuple[AgentState, Metrics]] = struct.field(pytree_node=False)
    critic_step: Callable = struct.field(pytree_node=False)
    actor_step: Callable = struct.field(pytree_node=False)
    act: Callable[[Params, jax.Array, jax.Array], jax.Array] = struct.field(pytree_node=False)
    act_deterministic: Callable[[Params, jax.Array], jax.Array] = struct.field(pytree_node=False)


CRITIC_METRICS = ("critic_loss", "q_mean", "q_std", "target_mean")
ACTOR_METRICS = ("policy_loss", "alpha", "entropy", "alpha_loss")


def make_agent(config: AgentConfig) -> Agent:
    """Builds the networks, optimisers and update functions of ``config.algo``."""
    spec = config.spec
    policy = TanhGaussianPolicy(config.action_size, config.hidden, config.activation)
    critic = CriticEnsemble(spec.num_critics, config.hidden, config.activation, spec.distributional)
    policy_tx = optax.adam(config.policy_lr)
    critic_tx = optax.adam(config.critic_lr)
    alpha_tx = optax.adam(config.alpha_lr)
    target_entropy = config.entropy_target

    def init(key: jax.Array, pmf: jax.Array) -> AgentState:
        """Fresh parameters; ``pmf`` ``[window]`` is the target's delay pmf."""
        pkey, ckey = jax.random.split(key)
        obs = jnp.zeros((1, config.obs_size))
        act = jnp.zeros((1, config.action_size))
        policy_params = policy.init(pkey, obs)
        critic_params = critic.init(ckey, obs, act)
        log_alpha = jnp.asarray(config.init_log_alpha, jnp.float32)
        return AgentState(
            policy_params=policy_params,
            critic_params=critic_params,
            # Copies, not aliases: callers donate the whole state.
            target_policy_params=jax.tree.map(jnp.copy, policy_params),
            target_critic_params=jax.tree.map(jnp.copy, critic_params),
            policy_opt=policy_tx.init(policy_params),
            critic_opt=critic_tx.init(critic_params),
            alpha_opt=alpha_tx.init(log_alpha),
            log_alpha=log_alpha,
            pmf=jnp.asarray(pmf, jnp.float32),
            step=jnp.zeros((), jnp.int32),
        )

    def critic_step(state: AgentState, batch: Batch, key: jax.Array) -> tuple[AgentState, Metrics]:
        obs, action = batch["obs"][:, 0], batch["action"][:, 0]
        b, w = batch["reward"].shape
        if state.pmf.shape[0] != w:
            raise ValueError(f"batch window {w} does not match the pmf length {state.pmf.shape[0]}")
        alpha = jnp.exp(state.log_alpha)
        act_key, noise_key = jax.random.split(key)

        # All window targets in one pass over [batch * window] next observations.
        next_obs = batch["next_obs"].reshape((b * w, -1))
        next_policy = state.target_policy_params if spec.target_policy else state.policy_params
        next_action, next_log_prob = sample_tanh_gaussian(act_key, *policy.apply(next_policy, next_obs))
        next_mean, next_std = critic.apply(state.target_critic_params, next_obs, next_action)
        if spec.distributional:
            noise = jnp.clip(jax.random.normal(noise_key, next_mean.shape), -config.target_noise_clip,
                             config.target_noise_clip)
            next_return = (next_mean + next_std * noise)[0]
        else:
            next_return = jnp.min(next_mean, axis=0)
        next_value = (next_return - alpha * next_log_prob).reshape((b, w))
        step_y = jax.vmap(sdr.step_targets, in_axes=(0, 0, 0, None))(
            batch["reward"], batch["terminal"], next_value, config.gamma)
        weights = jax.vmap(sdr.sdr_weights, in_axes=(0, None))(batch["episode_end"], state.pmf)
        target = jax.lax.stop_gradient(jnp.sum(weights * step_y, axis=1))

        def loss_fn(params):
            mean, std = critic.apply(params, obs, action)
            if spec.distributional:
                bounded = jnp.sum(weights * losses.bound_targets(step_y, mean[0], config.td_bound), axis=1)
                loss = losses.dsac_critic_loss(mean[0], std[0], target, bounded, config.loss_stabiliser)
            else:
                loss = losses.mse_critic_loss(mean, target)
            return loss, (mean, std)

        (loss, (mean, std)), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.critic_params)
        updates, critic_opt = critic_tx.update(grads, state.critic_opt, state.critic_params)
        critic_params = optax.apply_updates(state.critic_params, updates)
        metrics = {"critic_loss": loss, "q_mean": jnp.mean(mean), "q_std": jnp.mean(std),
                   "target_mean": jnp.mean(target)}
        return state.replace(critic_params=critic_params, critic_opt=critic_opt, step=state.step + 1), metrics

    def actor_step(state: AgentState, obs: jax.Array, key: jax.Array) -> tuple[AgentState, Metrics]:
        """Policy and temperature step on ``obs`` ``[batch, obs_dim]``, then Polyak targets."""
        alpha = jnp.exp(state.log_alpha)

        def loss_fn(params):
            new_action, log_prob = sample_tanh_gaussian(key, *policy.apply(params, obs))
            q_mean, _ = critic.apply(state.critic_params, obs, new_action)
            return losses.policy_loss(jnp.min(q_mean, axis=0), log_prob, alpha), log_prob

        (p_loss, log_prob), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.policy_params)
        updates, policy_opt = policy_tx.update(grads, state.policy_opt, state.policy_params)
        policy_params = optax.apply_updates(state.policy_params, updates)

        a_loss, a_grad = jax.value_and_grad(losses.alpha_loss)(state.log_alpha, log_prob, target_entropy)
        a_updates, alpha_opt = alpha_tx.update(a_grad, state.alpha_opt, state.log_alpha)
        log_alpha = optax.apply_updates(state.log_alpha, a_updates)

        polyak = lambda target, live: optax.incremental_update(live, target, config.tau)  # noqa: E731
        metrics = {"policy_loss": p_loss, "alpha": jnp.exp(log_alpha), "entropy": -jnp.mean(log_prob),
                   "alpha_loss": a_loss}
        return state.replace(
            policy_params=policy_params,
            policy_opt=policy_opt,
            alpha_opt=alpha_opt,
            log_alpha=log_alpha,
            target_policy_params=polyak(state.target_policy_params, policy_params),
            target_critic_params=polyak(state.target_critic_params, state.critic_params),
        ), metrics

    def update(state: AgentState, batch: Batch, key: jax.Array) -> tuple[AgentState, Metrics]:
        """One critic step, and every ``policy_delay``-th one the actor step too.

        The actor step sits in a ``lax.cond`` on ``state.step``; under a vmap
        over seeds that becomes a select and both branches run. Metrics of the
        actor are zeros on steps without one, and ``actor_updates`` says which.
        """
        critic_key, actor_key = jax.random.split(key)
        state, metrics = critic_step(state, batch, critic_key)
        obs = batch["obs"][:, 0]

        def skip(s, o, k):
            del o, k
            return s, {name: jnp.zeros((), jnp.float32) for name in ACTOR_METRICS}

        do_actor = state.step % config.policy_delay == 0
        state, actor_metrics = jax.lax.cond(do_actor, actor_step, skip, state, obs, actor_key)
        return state, {**metrics, **actor_metrics, "actor_updates": do_actor.astype(jnp.float32)}

    def act(policy_params: Params, obs: jax.Array, key: jax.Array) -> jax.Array:
        """Stochastic actions ``[..., act_dim]`` for exploration."""
        return sample_tanh_gaussian(key, *policy.apply(policy_params, obs))[0]

    def act_deterministic(policy_params: Params, obs: jax.Array) -> jax.Array:
        """``tanh(mean)``: the evaluation policy."""
        return jnp.tanh(policy.apply(policy_params, obs)[0])

    return Agent(init=init, update=update, critic_step=critic_step, actor_step=actor_step, act=act,
                 act_deterministic=act_deterministic)


def make_update(config: AgentConfig) -> Callable[[AgentState, Batch, jax.Array], tuple[AgentState, Metrics]]:
    """The pure, jittable ``update(agent_state, batch, key) -> (agent_state, metrics)``.

    ``agent_state`` comes from ``make_agent(config).init(key, pmf)``.
    """
    return make_agent(config).update
