"""The whole training program: env stepping, replay and updates in one scan.

``make_train(config)`` returns a :class:`Trainer` whose ``init(key)`` builds
the state and fills the buffer with ``warmup_iterations`` vector steps of
uniform random actions, and whose ``run(state, n_iterations)`` does, per
iteration and all inside one ``jax.lax.scan``: one stochastic policy action
for every env, one vector env step, one buffer row, ``updates_per_step``
updates on sampled windows. Both are pure and vmap over seeds::

    trainer = make_train(config)
    init = jax.jit(jax.vmap(trainer.init))
    run = jax.jit(jax.vmap(lambda s: trainer.run(s, 1000)), donate_argnums=0)
    state = init(jax.random.split(jax.random.key(0), 8))
    state, metrics = run(state)      # metrics: [8] per key

``trainer.run_alongside(state, episodes, n)`` does the same while the
evaluation ``episodes`` (``trainer.evaluator.start(...)``, or several
evaluations stacked on a slot axis) ride along: their envs step in the
training envs' physics call, each under the deterministic policy with the
parameters it started with (``evaluation.py``).

(``sweep.make_sweep`` also passes the runs' shared update count unbatched,
``trainer.run(s, n, start_step)``, which keeps an ``updates_per_step`` that is
not a multiple of ``policy_delay`` from running the actor step on every update.)
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from d2ac_jax import buffer as buffer_lib
from d2ac_jax.agents.actor_critic import ACTOR_METRICS, Agent, AgentState, make_agent
from d2ac_jax import delays as delays_lib
from d2ac_jax.config import AgentConfig, TrainConfig
from d2ac_jax.envs import TrainingEnv, make_env
from d2ac_jax.envs.training import AutoResetState
from d2ac_jax.evaluation import EvalEpisodes, Evaluator, make_evaluator, merge_slots, split_slots

__all__ = ["TrainState", "Trainer", "make_train", "make_update_loop", "transition_row"]


@struct.dataclass
class TrainState:
    agent: AgentState
    env: AutoResetState
    buffer: buffer_lib.BufferState
    key: jax.Array
    episode_return: jax.Array  # [num_envs] agent reward summed over the running episode
    episode_length: jax.Array  # [num_envs] int32
    env_steps: jax.Array  # [] int32 transitions collected, warm-up included
    iterations: jax.Array  # [] int32 iterations of `run` done


@struct.dataclass
class DelayTable:
    """The delay settings one program can run, padded to common sizes; row i is setting i."""

    names: tuple[str, ...] = struct.field(pytree_node=False)  # "obs_spec+action_spec"
    obs_pmf: jax.Array  # [D, max_obs_delay + 1]
    action_pmf: jax.Array  # [D, max_action_delay + 1]
    target_pmf: jax.Array  # [D, window]
    history_used: jax.Array  # [D] int32 action-history slots each setting fills (env and learner alike)

    def __len__(self) -> int:
        return len(self.names)


@struct.dataclass
class Trainer:
    config: TrainConfig = struct.field(pytree_node=False)
    env: TrainingEnv = struct.field(pytree_node=False)
    agent: Agent = struct.field(pytree_node=False)
    agent_config: AgentConfig = struct.field(pytree_node=False)  # the program's learner (sized for its largest delay)
    delay_table: DelayTable
    init: Callable[..., TrainState] = struct.field(pytree_node=False)
    run: Callable[[TrainState, int], tuple[TrainState, dict]] = struct.field(pytree_node=False)
    evaluator: Evaluator = struct.field(pytree_node=False)
    run_alongside: Callable[[TrainState, EvalEpisodes, int], tuple[TrainState, EvalEpisodes, dict]] = struct.field(
        pytree_node=False)


CREDIT_FIELDS = ("inner_reward", "applied_lag", "inner_terminal")


def transition_row(env_state: AutoResetState, action: jax.Array, next_state: AutoResetState,
                   history: bool = False, action_lag: bool = False, in_flight: bool = False,
                   credit: bool = False, true_state: bool = False) -> dict:
    """What the buffer stores for one vector step; ``next_obs`` is pre-reset.

    With ``history`` the row also keeps the last M actions sent before
    ``action`` (the next history is that shifted by ``action``); with
    ``action_lag`` the env's ``info['action_lag']`` of ``next_obs`` (int32,
    for the SDR ``hindsight`` target, and the in-flight count of ``next_obs``);
    with ``in_flight`` the in-flight count of ``obs`` (int32); with
    ``credit`` what the step did to the inner env (``CREDIT_FIELDS``, for the
    ``credit`` target); with ``true_state`` the inner env's own observation and
    in-flight count before and after the step (``true_obs``, ``true_in_flight``,
    ``next_true_obs``, ``next_true_in_flight``: what a critic with
    ``critic_obs: acted`` scores).
    """
    row = {
        "obs": env_state.obs,
        "action": action,
        "reward": next_state.reward,
        "terminal": next_state.info["terminated"],
        "episode_end": next_state.done,
        "next_obs": next_state.info["final_obs"],
    }
    if history:
        row["history"] = env_state.info["action_history"]
    if action_lag:
        row["action_lag"] = next_state.info["action_lag"]
    if in_flight:
        row["in_flight"] = env_state.info["in_flight"]
    if credit:
        row.update({k: next_state.info[k] for k in CREDIT_FIELDS})
    if true_state:
        row.update({k: env_state.info[k] for k in ("true_obs", "true_in_flight")})
        row.update({k: next_state.info[k] for k in ("next_true_obs", "next_true_in_flight")})
    return row


def make_update_loop(agent: Agent, config: TrainConfig) -> Callable:
    """``update_many(agent_state, sample, key, start_step=None) -> (agent_state, metrics)``.

    Runs one iteration's ``config.updates_per_step`` updates, each on a fresh
    batch ``sample(key)``; the trainer sums the metrics. The actor step follows
    every ``policy_delay``-th critic step (counted over the whole run), as in
    ``agent.update``. Where that step falls in the iteration is placed without
    a per-update ``lax.cond``, which a vmap over runs would turn into a select
    that runs the actor step on every update:

    - ``updates_per_step`` a multiple of ``policy_delay``: every iteration
      starts on a multiple of it, so each scan step runs ``policy_delay``
      critic steps and then the actor step.
    - otherwise, with ``start_step`` ([] int32, critic updates done before this
      iteration) given *unbatched*, as a sweep's lockstep runs share it: one
      ``lax.switch`` on ``start_step % policy_delay`` picks the iteration's
      static schedule (a switch on an unbatched index stays a switch under
      vmap), each update ``agent.update`` with its cond's outcome given, so
      with the same keys and batches as the per-update path below.
    - otherwise (``start_step`` None): ``agent.update`` per update, with its cond.
    """
    policy_delay = config.policy_delay
    updates = config.updates_per_step
    grouped = updates % policy_delay == 0

    def sample_batch(sample, k):
        with jax.named_scope("sample_batch"):  # so profiles attribute device time per phase
            return sample(k)

    def summed(metrics: list[dict]) -> dict:
        return jax.tree.map(lambda *x: sum(x), *metrics)

    def update_many(agent_state: AgentState, sample: Callable[[jax.Array], dict], key: jax.Array,
                    start_step: jax.Array | None = None):
        if grouped:  # its own key split, not agent.update's: kept so that seeded runs reproduce
            def group(s, k):
                keys = jax.random.split(k, 2 * policy_delay + 1)
                critic_metrics = []
                for i in range(policy_delay):
                    batch = sample_batch(sample, keys[2 * i])
                    s, m = agent.critic_step(s, batch, keys[2 * i + 1])
                    critic_metrics.append(m)
                s, actor_metrics = agent.actor_step(s, batch, keys[-1])
                return s, {**summed(critic_metrics), **actor_metrics, "actor_updates": jnp.ones((), jnp.float32)}

            return jax.lax.scan(group, agent_state, jax.random.split(key, updates // policy_delay),
                                unroll=config.update_unroll)

        def one(s, k, with_actor=None):
            """agent.update on update key ``k`` (its cond, or its known outcome ``with_actor``)."""
            sample_key, step_key = jax.random.split(k)
            return agent.update(s, sample_batch(sample, sample_key), step_key, with_actor)

        keys = jax.random.split(key, updates)
        if start_step is None:
            return jax.lax.scan(one, agent_state, keys, unroll=config.update_unroll)

        def schedule(phase: int):
            # Update j is followed by an actor step iff (start_step + j + 1) % policy_delay == 0.
            first = (policy_delay - 1 - phase) % policy_delay
            head = min(first + 1, updates)  # updates up to and including the first actor step's
            groups = (updates - head) // policy_delay
            tail = updates - head - groups * policy_delay

            def run(s):
                metrics = []
                for j in range(head):
                    s, m = one(s, keys[j], with_actor=(j == first))
                    metrics.append(m)
                if groups:
                    def group(s, ks):
                        group_metrics = []
                        for i in range(policy_delay):
                            s, m = one(s, ks[i], with_actor=(i == policy_delay - 1))
                            group_metrics.append(m)
                        return s, summed(group_metrics)

                    grouped_keys = keys[head:head + groups * policy_delay]
                    s, ms = jax.lax.scan(group, s, grouped_keys.reshape(groups, policy_delay, *keys.shape[1:]),
                                         unroll=config.update_unroll)
                    metrics.append(jax.tree.map(lambda x: jnp.sum(x, axis=0), ms))
                for j in range(updates - tail, updates):
                    s, m = one(s, keys[j], with_actor=False)
                    metrics.append(m)
                return s, summed(metrics)

            return run

        phase = jnp.asarray(start_step, jnp.int32) % policy_delay
        return jax.lax.switch(phase, [schedule(r) for r in range(policy_delay)], agent_state)

    return update_many


def make_train(config: TrainConfig, env: TrainingEnv | None = None, delays=None) -> Trainer:
    """Builds the compiled-program pieces of one run (one seed; vmap for more).

    ``delays``: optional list of ``(obs_delay, action_delay)`` spec pairs run
    by the same program (a delay sweep; default ``config.delay_settings``):
    the env's rings, the SDR window and the action history are sized for the
    largest, each pmf is zero-padded, and ``init(key, delay_index)`` picks row
    ``delay_index`` of ``trainer.delay_table``.
    """
    settings = config.check_settings(list(delays) if delays is not None else config.delay_settings)
    max_obs = max(delays_lib.get(c.obs_delay).max_delay for c in settings)
    max_act = max(delays_lib.get(c.action_delay).max_delay for c in settings)
    env = env or make_env(config.env, obs_delay=config.obs_delay, action_delay=config.action_delay,
                          episode_length=config.episode_length, backend=config.backend,
                          num_envs=config.num_envs, max_obs_delay=max_obs, max_action_delay=max_act)
    window = max(c.window for c in settings)
    # Inputs and history sized for the largest setting (the only one, without a sweep).
    per_setting = [c.agent(env.observation_size, env.action_size) for c in settings]
    # The learning-rate schedule spans the program's updates: its warm-up is the largest window's.
    agent_config = dataclasses.replace(
        per_setting[0], history_size=max(a.history_size for a in per_setting),
        actor_history=max(a.actor_history for a in per_setting),
        critic_history=max(a.critic_history for a in per_setting),
        schedule_updates=config.schedule_updates_for(window))
    agent = make_agent(agent_config)
    augmented = agent_config.history_size > 0
    # What the learner reads beyond the transition itself (transition_row's switches).
    row_extras = {"history": augmented, "action_lag": agent_config.reads_action_lag,
                  "in_flight": agent_config.in_flight_input, "credit": agent_config.credits_rewards,
                  "true_state": agent_config.true_critic}
    if augmented and agent_config.history_size != env.env.history_length:
        raise ValueError(f"the env keeps {env.env.history_length} past actions, the agent needs "
                         f"{agent_config.history_size}")
    table_rows = [env.env.padded_pmfs(c.obs_delay, c.action_delay) for c in settings]
    obs_pmf = jnp.stack([r[0] for r in table_rows])
    action_pmf = jnp.stack([r[1] for r in table_rows])
    # Action-history slots each run fills: its max total delay (from the same pmfs as the env's),
    # and with a history-fed learner at most the number its own networks read (BPQL's actor:
    # round(mean delay) < max delay), so that each run of a sweep sees what it would alone.
    max_total = jax.vmap(delays_lib.joint_max_delay)(obs_pmf, action_pmf)
    networks_read = jnp.asarray([max(a.actor_history, a.critic_history) for a in per_setting], jnp.int32)
    history_used = jnp.minimum(max_total, networks_read) if augmented else max_total
    delay_table = DelayTable(
        names=tuple(f"{c.obs_delay}+{c.action_delay}" for c in settings),
        obs_pmf=obs_pmf,
        action_pmf=action_pmf,
        target_pmf=jnp.stack([jnp.pad(jnp.asarray(c.target_pmf, jnp.float32), (0, window - c.window))
                              for c in settings]),
        history_used=history_used)
    n = config.num_envs
    warmup_iterations = config.warmup_iterations_for(window)

    evaluator = make_evaluator(env.env, agent.act_deterministic, delay_table, config.episode_length,
                               config.eval_episodes)

    def env_step(state: TrainState, action: jax.Array, riders: EvalEpisodes | None = None
                 ) -> tuple[TrainState, dict, EvalEpisodes | None]:
        """One vector step (and the evaluation episodes ``riders``, in the same physics call)."""
        with jax.named_scope("env_step"):  # scopes: profiles attribute device time per phase
            if riders is None:
                next_env = env.step(state.env, action)
            else:
                # Every slot's episodes join the one physics call: [S, E, ...] -> [S * E, ...] and back.
                slots = riders.slot_shape
                next_env, stepped = env.step_with(state.env, action, merge_slots(riders.env, slots),
                                                  merge_slots(evaluator.action(riders), slots))
                riders = evaluator.record(riders, split_slots(stepped, slots))
        with jax.named_scope("buffer_insert"):
            buf = buffer_lib.add(state.buffer, transition_row(state.env, action, next_env, **row_extras))
        ret = state.episode_return + next_env.reward
        length = state.episode_length + 1
        done = next_env.done > 0
        episodes = {"episode_return_sum": jnp.sum(jnp.where(done, ret, 0.0)),
                    "episode_length_sum": jnp.sum(jnp.where(done, length, 0)).astype(jnp.float32),
                    "episodes": jnp.sum(done).astype(jnp.float32)}
        # obs_norm: the statistics take every observation the policy will act on, warm-up included.
        state = state.replace(agent=agent.observe(state.agent, next_env.obs), env=next_env, buffer=buf,
                              episode_return=jnp.where(done, 0.0, ret), episode_length=jnp.where(done, 0, length),
                              env_steps=state.env_steps + n)
        return state, episodes, riders

    def init(key: jax.Array, delay_index: jax.Array | int = 0) -> TrainState:
        """A fresh run of delay setting ``delay_index``, its buffer filled by the warm-up."""
        agent_key, env_key, warm_key, key = jax.random.split(key, 4)
        env_state = env.reset(env_key, delay_table.obs_pmf[delay_index], delay_table.action_pmf[delay_index],
                              delay_table.history_used[delay_index])
        example = transition_row(env_state, jnp.zeros((n, env.action_size)), env_state, **row_extras)
        state = TrainState(
            agent=agent.init(agent_key, delay_table.target_pmf[delay_index], delay_table.history_used[delay_index]),
            env=env_state,
            buffer=buffer_lib.init(config.buffer_rows, example),
            key=key,
            episode_return=jnp.zeros((n,), jnp.float32),
            episode_length=jnp.zeros((n,), jnp.int32),
            env_steps=jnp.zeros((), jnp.int32),
            iterations=jnp.zeros((), jnp.int32),
        )

        def warm(s, k):
            action = jax.random.uniform(k, (n, env.action_size), minval=-1.0, maxval=1.0)
            return env_step(s, action)[0], None

        state, _ = jax.lax.scan(warm, state, jax.random.split(warm_key, warmup_iterations))
        # Episodes running at the end of the warm-up go on under the policy, so the
        # first reported training returns mix random and policy actions.
        return state

    update_many = make_update_loop(agent, config)

    def iteration(carry: tuple[TrainState, EvalEpisodes | None], start_step: jax.Array | None):
        state, riders = carry
        key, act_key, update_key = jax.random.split(state.key, 3)
        action = agent.act(agent.acting_params(state.agent), state.env.obs, act_key,
                           history=state.env.info["action_history"], in_flight=state.env.info["in_flight"])
        state, episodes, riders = env_step(state.replace(key=key), action, riders)

        agent_state, metrics = update_many(
            state.agent, lambda k: buffer_lib.sample(state.buffer, k, config.batch_size, window), update_key,
            start_step)
        state = state.replace(agent=agent_state, iterations=state.iterations + 1)
        return (state, riders), (jax.tree.map(jnp.sum, metrics), episodes)

    def run(state: TrainState, n_iterations: int, start_step: jax.Array | None = None) -> tuple[TrainState, dict]:
        """``n_iterations`` (a Python int) iterations; returns chunk-mean metrics.

        ``start_step`` ([] int32): ``state.agent.step``, passed unbatched by a
        caller that vmaps lockstep runs (``sweep.make_sweep`` does), so that an
        ``updates_per_step`` that is not a multiple of ``policy_delay`` keeps
        the actor step off the updates that skip it (see ``make_update_loop``).

        ``episode_return`` is the mean agent return of the episodes that ended
        in the chunk (NaN if none did), under the stochastic training policy.
        """
        state, _, metrics = run_alongside(state, None, n_iterations, start_step)
        return state, metrics

    def run_alongside(state: TrainState, riders: EvalEpisodes | None, n_iterations: int,
                      start_step: jax.Array | None = None) -> tuple[TrainState, EvalEpisodes | None, dict]:
        """:func:`run`, with the evaluation episodes ``riders`` stepped alongside; returns them advanced."""
        if start_step is None:
            xs = None
        else:  # the iterations' start steps: unbatched, as start_step is
            xs = start_step + jnp.arange(n_iterations, dtype=jnp.int32) * config.updates_per_step
        (state, riders), (sums, episodes) = jax.lax.scan(iteration, (state, riders), xs, length=n_iterations)
        sums = jax.tree.map(jnp.sum, sums)
        episodes = jax.tree.map(jnp.sum, episodes)
        updates = float(n_iterations * config.updates_per_step)
        actor_updates = jnp.maximum(sums["actor_updates"], 1.0)
        metrics = {k: v / (actor_updates if k in ACTOR_METRICS else updates) for k, v in sums.items()
                   if k != "actor_updates"}
        count = episodes["episodes"]
        metrics["episode_return"] = jnp.where(count > 0, episodes["episode_return_sum"] / jnp.maximum(count, 1),
                                              jnp.nan)
        metrics["episode_length"] = jnp.where(count > 0, episodes["episode_length_sum"] / jnp.maximum(count, 1),
                                              jnp.nan)
        metrics["episodes"] = count
        return state, riders, metrics

    return Trainer(config=config, env=env, agent=agent, agent_config=agent_config, delay_table=delay_table,
                   init=init, run=run, evaluator=evaluator, run_alongside=run_alongside)
