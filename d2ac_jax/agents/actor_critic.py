"""One soft actor-critic code path for d2ac, dsac, sac and sac_sdr.

The algorithms differ only by the switches of :class:`~d2ac_jax.config.
AlgorithmSpec`: the critic head and loss (Gaussian return with the DSAC-v1
bounded loss, or expected value with MSE and clipped double-Q), the target
(SDR mixture over a window of K + 1 transitions, or one step: a window of 1)
and where the next action comes from (target or live policy).

A batch is a dict of ``[batch, window, ...]`` arrays (see
:func:`d2ac_jax.buffer.sample`): ``obs``, ``action``, ``reward``,
``terminal``, ``episode_end``, ``next_obs`` and, for the state-augmentation
baselines, ``history`` (``[batch, window, M, act_dim]``: the last M actions
sent before ``action``, oldest first). Only index 0 of ``obs``, ``history``
and ``action`` is the pair being trained; the whole window feeds the target.
The ``window`` target evaluations run as one batched network pass.

Inputs: the policy sees the delayed observation and, if
``config.actor_history > 0``, the newest that many actions of the history
(state augmentation); the critic likewise with ``config.critic_history``
(BPQL projects its critic onto the observation alone). With ``config.obs_norm``
both see the observation part normalised by the run's running statistics
(``AgentState.obs_stats``, merged by ``Agent.observe``; the actions stay raw), and
the acting functions take ``Agent.acting_params(state)``, which carries them.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
import optax
from flax import struct

from d2ac_jax import losses, normalization, sdr
from d2ac_jax.delays import shift_history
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
    # [] int32: newest slots of the action history this run uses (its own max total delay, BPQL's
    # d; the env zeroes the older slots of a history padded for a delay sweep, and so does the learner).
    history_used: jax.Array
    step: jax.Array  # [] int32 critic updates done
    obs_stats: normalization.RunningStats | None = None  # with obs_norm: what the run observed so far


@struct.dataclass
class Agent:
    """The learner's pure functions, built by :func:`make_agent`."""

    init: Callable[[jax.Array, jax.Array], AgentState] = struct.field(pytree_node=False)
    update: Callable[..., tuple[AgentState, Metrics]] = struct.field(pytree_node=False)  # (state, batch, key[, with_actor])
    critic_step: Callable = struct.field(pytree_node=False)
    actor_step: Callable = struct.field(pytree_node=False)
    act: Callable[[Params, jax.Array, jax.Array], jax.Array] = struct.field(pytree_node=False)
    act_deterministic: Callable[[Params, jax.Array], jax.Array] = struct.field(pytree_node=False)
    # (state) -> what act/act_deterministic take: policy_params, and with obs_norm the statistics too
    acting_params: Callable[[AgentState], Any] = struct.field(pytree_node=False)
    observe: Callable[[AgentState, jax.Array], AgentState] = struct.field(pytree_node=False)  # merge obs stats


CRITIC_METRICS = ("critic_loss", "q_mean", "q_std", "target_mean", "unapplied")
ACTOR_METRICS = ("policy_loss", "alpha", "entropy", "alpha_loss")


def at_index(x: jax.Array, d: jax.Array) -> jax.Array:
    """``x[:, d]`` for ``x`` ``[batch, window, ...]`` and a traced scalar index ``d``."""
    return jax.lax.dynamic_index_in_dim(x, d, axis=1, keepdims=False)


def learning_rate(config: AgentConfig, lr: float, steps: int) -> float | optax.Schedule:
    """``lr``, or (``lr_schedule: linear``) a schedule of the optimiser's step count from ``lr`` to 0 at ``steps``."""
    if config.lr_schedule == "constant":
        return lr
    return optax.linear_schedule(lr, 0.0, max(1, steps))


def make_agent(config: AgentConfig) -> Agent:
    """Builds the networks, optimisers and update functions of ``config.algo``."""
    spec = config.spec
    policy = TanhGaussianPolicy(config.action_size, config.hidden, config.activation)
    critic = CriticEnsemble(spec.num_critics, config.hidden, config.activation, spec.distributional)
    # The target pass's networks: the same modules (and parameters) at config.target_dtype.
    low = None if config.target_dtype == "float32" else jnp.dtype(config.target_dtype)
    target_pass_policy = TanhGaussianPolicy(config.action_size, config.hidden, config.activation, low)
    target_pass_critic = CriticEnsemble(spec.num_critics, config.hidden, config.activation, spec.distributional, low)
    # The policy steps once per policy_delay critic updates: its schedule spans that many fewer steps.
    policy_tx = optax.adam(learning_rate(config, config.policy_lr, config.schedule_updates // config.policy_delay))
    critic_tx = optax.adam(learning_rate(config, config.critic_lr, config.schedule_updates))
    alpha_tx = optax.adam(config.alpha_lr)
    target_entropy = config.entropy_target
    augmented = config.history_size > 0
    nstep = spec.sdr and config.sdr_return == "nstep"
    one_hot_weights = spec.sdr and config.sdr_law == "hindsight"  # (sdr.hindsight_mass, and its fallback)

    in_flight_input = config.in_flight_input
    credit = config.credits_rewards
    true_critic = config.true_critic
    obs_norm = config.obs_norm

    def norm(stats: normalization.RunningStats | None, obs: jax.Array) -> jax.Array:
        return normalization.normalize(stats, obs) if obs_norm else obs

    def augment(stats, obs: jax.Array, history: jax.Array | None, n: int, in_flight: jax.Array | None) -> jax.Array:
        """``obs`` [..., obs_dim] (normalised by ``stats`` under obs_norm) with the newest ``n``
        actions of ``history`` [..., M, act] appended.

        With ``sdr_input: in_flight`` only the newest ``in_flight`` [...] (int) of them are kept
        (the older ones, which the observation already reflects, are zeroed) and a 0/1 mask of
        the kept slots [..., n] follows, so a zero action and an empty slot differ.
        """
        obs = norm(stats, obs)
        if n == 0:
            return obs
        if history is None:
            raise ValueError(f"{config.algo} needs the action history (info['action_history']) as input")
        recent = history[..., history.shape[-2] - n:, :]
        parts = [obs]
        if in_flight_input:
            if in_flight is None:
                raise ValueError(f"{config.algo} with sdr_input: in_flight needs the env's info['in_flight']")
            kept = (jnp.arange(n) >= n - jnp.asarray(in_flight)[..., None]).astype(obs.dtype)
            recent = recent * kept[..., None]
            parts.append(kept)
        parts.insert(1, recent.reshape(recent.shape[:-2] + (-1,)))
        return jnp.concatenate(parts, axis=-1)

    def actor_input(stats, obs, history, in_flight=None):
        return augment(stats, obs, history, config.actor_history, in_flight)

    def critic_input(stats, obs, history, in_flight=None):
        return augment(stats, obs, history, config.critic_history, in_flight)

    def init(key: jax.Array, pmf: jax.Array, history_used: jax.Array | int | None = None) -> AgentState:
        """Fresh parameters; ``pmf`` ``[window]`` is the target's delay pmf.

        ``history_used``: how many of the newest history slots this run's env
        fills (default all ``history_size``; fewer in a padded delay sweep).
        """
        pkey, ckey = jax.random.split(key)
        obs = jnp.zeros((1, config.obs_size))
        history = jnp.zeros((1, config.history_size, config.action_size))
        in_flight = jnp.zeros((1,), jnp.int32)
        act = jnp.zeros((1, config.action_size))
        stats = normalization.init(config.obs_size) if obs_norm else None
        policy_params = policy.init(pkey, actor_input(stats, obs, history, in_flight))
        critic_params = critic.init(ckey, critic_input(stats, obs, history, in_flight), act)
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
            history_used=jnp.asarray(config.history_size if history_used is None else history_used, jnp.int32),
            step=jnp.zeros((), jnp.int32),
            obs_stats=stats,
        )

    def observe(state: AgentState, obs: jax.Array) -> AgentState:
        """``state`` with the observations ``obs`` [..., obs_dim] merged into its statistics (obs_norm)."""
        if not obs_norm:
            return state
        return state.replace(obs_stats=normalization.update(state.obs_stats, obs))

    def acting_params(state: AgentState):
        return (state.policy_params, state.obs_stats) if obs_norm else state.policy_params

    def split_acting(acting) -> tuple[Params, normalization.RunningStats | None]:
        return acting if obs_norm else (acting, None)

    def batch_shape(state: AgentState, batch: Batch) -> tuple[int, int]:
        """``(batch, window)`` of ``batch``; its window must be the pmf's length."""
        b, w = batch["reward"].shape
        if state.pmf.shape[0] != w:
            raise ValueError(f"batch window {w} does not match the pmf length {state.pmf.shape[0]}")
        return b, w

    def aligned_index(state: AgentState, batch: Batch) -> tuple[jax.Array, jax.Array]:
        """BPQL's look-ahead d (int32, where ``state.pmf`` has its one) and the windows valid up to it [B].

        A window is valid when no episode ends at indices 0..d-1.
        """
        _, w = batch_shape(state, batch)
        d = jnp.argmax(state.pmf).astype(jnp.int32)
        before_d = jnp.arange(w) < d
        valid = jnp.prod(jnp.where(before_d, 1.0 - batch["episode_end"], 1.0), axis=1)
        return d, valid

    def aligned_critic_step(state: AgentState, batch: Batch, key: jax.Array) -> tuple[AgentState, Metrics]:
        """BPQL: Q(o_{t+d}, a_t) <- r_{t+d} + gamma (Q'(o_{t+d+1}, a') - alpha log pi(a'|x_{t+1})).

        With a delay of d steps the observation the agent sees at t + d is the
        state a_t was applied in, and the reward it gets then is a_t's; the next
        action is sampled from the policy on the augmented state x_{t+1}.
        Windows with an episode end before index d are masked out. d is the
        index of ``state.pmf``'s one (data, not shape), so runs with different
        d share one program, their windows padded to the largest d + 1.
        """
        d, valid = aligned_index(state, batch)
        action = batch["action"][:, 0]
        with jax.named_scope("target_pass"):  # scopes: profiles attribute device time per phase
            alpha = jnp.exp(state.log_alpha)
            next_history = None  # d = 0 (no delay): no history is kept, BPQL is SAC on the observation
            if augmented:
                next_history = shift_history(batch["history"][:, 0], action, state.history_used)
            next_action, next_log_prob = sample_tanh_gaussian(
                key, *target_pass_policy.apply(state.policy_params,
                                               actor_input(state.obs_stats, batch["next_obs"][:, 0], next_history)))
            next_q, _ = target_pass_critic.apply(state.target_critic_params,
                                                 norm(state.obs_stats, at_index(batch["next_obs"], d)), next_action)
            next_value = jnp.min(next_q, axis=0) - alpha * next_log_prob
            target = at_index(batch["reward"], d) + config.gamma * (1.0 - at_index(batch["terminal"], d)) * next_value
        critic_obs = norm(state.obs_stats, at_index(batch["obs"], d))

        def loss_fn(params):
            mean, std = critic.apply(params, critic_obs, action)
            return losses.mse_critic_loss(mean, target, valid), (mean, std)

        return _apply_critic(state, loss_fn, target, valid, valid)

    def _apply_critic(state, loss_fn, target, valid=None, arrived=None):
        """One critic step; ``valid`` [B] masks ``target_mean``, ``arrived`` [B] (SDR) gives ``unapplied``."""
        with jax.named_scope("critic_grad"):
            (loss, (mean, std)), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.critic_params)
            updates, critic_opt = critic_tx.update(grads, state.critic_opt, state.critic_params)
            critic_params = optax.apply_updates(state.critic_params, updates)
        metrics = {"critic_loss": loss, "q_mean": jnp.mean(mean), "q_std": jnp.mean(std),
                   "target_mean": jnp.mean(target) if valid is None
                   else jnp.sum(target * valid) / jnp.maximum(jnp.sum(valid), 1.0),
                   "unapplied": 1.0 - jnp.mean(arrived) if arrived is not None else jnp.zeros((), jnp.float32)}
        return state.replace(critic_params=critic_params, critic_opt=critic_opt, step=state.step + 1), metrics

    def target_weights(state: AgentState, batch: Batch) -> tuple[jax.Array, jax.Array]:
        """SDR mixture weights ``[B, window]`` and whether a_t's consequence arrived in-episode ``[B]``.

        ``send``/``arrival``: ``state.pmf`` (that law, padded); ``hindsight``: the
        true row, from the batch's ``action_lag`` (``sdr.hindsight_mass``). Under
        ``sdr_return: nstep`` the mass past an episode end sits on its last row.
        """
        weigh = sdr.truncated_weights if nstep else sdr.mixture_weights
        if config.reads_action_lag:
            mass = jax.vmap(sdr.hindsight_mass)(batch["action_lag"])
            return jax.vmap(weigh)(batch["episode_end"], mass)
        return jax.vmap(weigh, in_axes=(0, None))(batch["episode_end"], state.pmf)

    def soft_values(state: AgentState, policy_x: jax.Array, critic_x: jax.Array, key: jax.Array) -> jax.Array:
        """``z' - alpha log pi'`` ``[N]``: next actions from the policy on ``policy_x`` [N, ...], scored
        by the target critic on ``critic_x`` [N, ...] (the next policy per spec)."""
        alpha = jnp.exp(state.log_alpha)
        act_key, noise_key = jax.random.split(key)
        next_policy = state.target_policy_params if spec.target_policy else state.policy_params
        next_action, next_log_prob = sample_tanh_gaussian(act_key, *target_pass_policy.apply(next_policy, policy_x))
        next_mean, next_std = target_pass_critic.apply(state.target_critic_params, critic_x, next_action)
        if spec.distributional:
            noise = jnp.clip(jax.random.normal(noise_key, next_mean.shape), -config.target_noise_clip,
                             config.target_noise_clip)
            next_return = (next_mean + next_std * noise)[0]
        else:
            next_return = jnp.min(next_mean, axis=0)
        return next_return - alpha * next_log_prob

    def row_inputs(state: AgentState, batch: Batch) -> tuple[jax.Array, jax.Array]:
        """The policy's and critic's inputs ``[B, ...]`` at index 0 of the windows."""
        stats = state.obs_stats
        history = batch["history"][:, 0] if augmented else None
        in_flight = batch["in_flight"][:, 0] if in_flight_input else None
        policy_x = actor_input(stats, batch["obs"][:, 0], history, in_flight)
        if true_critic:
            return policy_x, critic_input(stats, batch["true_obs"][:, 0], history, batch["true_in_flight"][:, 0])
        return policy_x, critic_input(stats, batch["obs"][:, 0], history, in_flight)

    def next_row_inputs(state: AgentState, batch: Batch, rows: slice) -> tuple[jax.Array, jax.Array]:
        """The policy's and critic's inputs ``[B, R, ...]`` at the next observations of window rows ``rows``."""
        pick = lambda x: x[:, rows]  # noqa: E731
        next_history = policy_in_flight = None
        if augmented:  # the history after sending `action`: shift in the action
            next_history = shift_history(pick(batch["history"]), pick(batch["action"]), state.history_used)
        if in_flight_input:  # every sent action the next observation does not reflect (at most the run's)
            policy_in_flight = jnp.minimum(pick(batch["action_lag"]), state.history_used)
        stats = state.obs_stats
        policy_x = actor_input(stats, pick(batch["next_obs"]), next_history, policy_in_flight)
        if true_critic:
            critic_x = critic_input(stats, pick(batch["next_true_obs"]), next_history,
                                    pick(batch["next_true_in_flight"]))
        else:
            critic_x = critic_input(stats, pick(batch["next_obs"]), next_history, policy_in_flight)
        return policy_x, critic_x

    def window_values(state: AgentState, batch: Batch, weights: jax.Array, key: jax.Array) -> jax.Array:
        """Soft values ``[B, window]`` of the window rows' next observations, wherever ``weights``
        ``[B, window]`` can be nonzero.

        Under ``hindsight`` every window's weights are one-hot (its arrival row, or the fallback
        row), so the target pass runs on that row alone, ``B`` next observations instead of
        ``B x window`` (a 14-row window under the uniform delay), and the other rows hold 0.
        """
        b, w = weights.shape
        if not one_hot_weights:  # one pass over all [B * window] next observations
            flat = lambda x: x.reshape((b * w,) + x.shape[2:])  # noqa: E731
            return soft_values(state, *map(flat, next_row_inputs(state, batch, slice(None))), key).reshape((b, w))
        row = jnp.argmax(weights, axis=1)  # [B]
        at_row = lambda x: jnp.take_along_axis(x, row.reshape((b, 1) + (1,) * (x.ndim - 2)), axis=1)  # noqa: E731
        picked = jax.tree.map(at_row, batch)  # [B, 1, ...]; XLA drops the fields next_row_inputs does not read
        value = soft_values(state, *(x[:, 0] for x in next_row_inputs(state, picked, slice(0, 1))), key)
        return jnp.where(jnp.arange(w) == row[:, None], value[:, None], 0.0)

    def critic_step(state: AgentState, batch: Batch, key: jax.Array) -> tuple[AgentState, Metrics]:
        if spec.aligned_critic:
            return aligned_critic_step(state, batch, key)
        action = batch["action"][:, 0]
        batch_shape(state, batch)  # (checks the window against the pmf)
        with jax.named_scope("target_pass"):  # scopes: profiles attribute device time per phase
            if credit:  # one bootstrap, at row 0's next observation
                next_value = soft_values(state, *(x[:, 0] for x in next_row_inputs(state, batch, slice(0, 1))), key)
                own, cut, arrived = jax.vmap(sdr.credit_terms, in_axes=(0, 0, 0, 0, 0, None))(
                    batch["inner_reward"], batch["applied_lag"], batch["inner_terminal"], batch["terminal"],
                    batch["episode_end"], config.gamma)
                step_y = (own + config.gamma * (1.0 - cut) * next_value)[:, None]
                weights = jnp.ones_like(step_y)
            else:
                weights, arrived = target_weights(state, batch)
                next_value = window_values(state, batch, weights, key)
                step_y = jax.vmap(sdr.nstep_targets if nstep else sdr.step_targets, in_axes=(0, 0, 0, None))(
                    batch["reward"], batch["terminal"], next_value, config.gamma)
            target = jax.lax.stop_gradient(jnp.sum(weights * step_y, axis=1))
        # sdr_unapplied=drop: windows whose action's consequence cannot have arrived leave the loss.
        keep = arrived if config.sdr_unapplied == "drop" else None
        critic_obs = row_inputs(state, batch)[1]

        def loss_fn(params):
            mean, std = critic.apply(params, critic_obs, action)
            if spec.distributional:
                bounded = jnp.sum(weights * losses.bound_targets(step_y, mean[0], config.td_bound), axis=1)
                loss = losses.dsac_critic_loss(mean[0], std[0], target, bounded, config.loss_stabiliser, keep)
            else:
                loss = losses.mse_critic_loss(mean, target, keep)
            return loss, (mean, std)

        return _apply_critic(state, loss_fn, target, keep, arrived)

    def actor_step(state: AgentState, batch: Batch, key: jax.Array) -> tuple[AgentState, Metrics]:
        """Policy and temperature step on index 0 of the batch's windows, then Polyak targets."""
        with jax.named_scope("actor_step"):  # so profiles attribute device time per phase
            return _actor_step(state, batch, key)

    def _actor_step(state: AgentState, batch: Batch, key: jax.Array) -> tuple[AgentState, Metrics]:
        alpha = jnp.exp(state.log_alpha)
        policy_obs, critic_obs = row_inputs(state, batch)
        valid = None
        if spec.aligned_critic:  # a_t acts on the state seen d steps later
            d, valid = aligned_index(state, batch)
            critic_obs = norm(state.obs_stats, at_index(batch["obs"], d))

        def loss_fn(params):
            new_action, log_prob = sample_tanh_gaussian(key, *policy.apply(params, policy_obs))
            q_mean, _ = critic.apply(state.critic_params, critic_obs, new_action)
            return losses.policy_loss(jnp.min(q_mean, axis=0), log_prob, alpha, valid), log_prob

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

    def update(state: AgentState, batch: Batch, key: jax.Array,
               with_actor: bool | None = None) -> tuple[AgentState, Metrics]:
        """One critic step, and every ``policy_delay``-th one the actor step too.

        The actor step sits in a ``lax.cond`` on ``state.step``; under a vmap
        over seeds that becomes a select and both branches run. A caller that
        knows the outcome (``with_actor``, a Python bool: the trainer's static
        schedules) skips the cond; the keys are the same either way. Metrics of
        the actor are zeros on steps without one, and ``actor_updates`` says which.
        """
        critic_key, actor_key = jax.random.split(key)
        state, metrics = critic_step(state, batch, critic_key)

        def skip(s, b, k):
            del b, k
            return s, {name: jnp.zeros((), jnp.float32) for name in ACTOR_METRICS}

        if with_actor is None:
            do_actor = state.step % config.policy_delay == 0
            state, actor_metrics = jax.lax.cond(do_actor, actor_step, skip, state, batch, actor_key)
        else:
            do_actor = jnp.asarray(with_actor)
            state, actor_metrics = (actor_step if with_actor else skip)(state, batch, actor_key)
        return state, {**metrics, **actor_metrics, "actor_updates": do_actor.astype(jnp.float32)}

    def act(acting: Any, obs: jax.Array, key: jax.Array, history: jax.Array | None = None,
            in_flight: jax.Array | None = None) -> jax.Array:
        """Stochastic actions ``[..., act_dim]`` for exploration; ``acting``: ``acting_params(state)``
        (``state.policy_params`` unless obs_norm).

        ``history`` (``[..., M, act_dim]``, the env's ``info['action_history']``)
        is needed when the policy is state-augmented, and ``in_flight``
        (``[...]`` int, ``info['in_flight']``) with ``sdr_input: in_flight``.
        """
        params, stats = split_acting(acting)
        return sample_tanh_gaussian(key, *policy.apply(params, actor_input(stats, obs, history, in_flight)))[0]

    def act_deterministic(acting: Any, obs: jax.Array, history: jax.Array | None = None,
                          in_flight: jax.Array | None = None) -> jax.Array:
        """``tanh(mean)``: the evaluation policy."""
        params, stats = split_acting(acting)
        return jnp.tanh(policy.apply(params, actor_input(stats, obs, history, in_flight))[0])

    return Agent(init=init, update=update, critic_step=critic_step, actor_step=actor_step, act=act,
                 act_deterministic=act_deterministic, acting_params=acting_params, observe=observe)


def make_update(config: AgentConfig) -> Callable[[AgentState, Batch, jax.Array], tuple[AgentState, Metrics]]:
    """The pure, jittable ``update(agent_state, batch, key) -> (agent_state, metrics)``.

    ``agent_state`` comes from ``make_agent(config).init(key, pmf)``. With ``config.obs_norm``
    the caller merges each new observation batch into it with ``make_agent(config).observe``
    (the trainer does, at every env step), and acts with ``acting_params(agent_state)``.
    """
    return make_agent(config).update
