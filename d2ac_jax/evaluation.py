"""Deterministic-policy evaluation in the delayed (or undelayed) environment.

``make_evaluate(trainer)`` returns ``evaluate(policy_params, key,
delay_index=0) -> returns`` with ``returns`` of shape ``[episodes]``: each
episode runs in its own copy of the env (vmap) inside one ``lax.while_loop``
that stops when every episode has ended, after at most ``episode_length +
max total delay + 1`` agent steps (the longest an episode can last). Early in
training, when episodes end after a few dozen steps, this skips most of the
horizon; under a vmap over runs the loop runs until the longest has ended.
Compile it once (jit, and vmap over seeds) and call it between training
chunks.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["make_evaluate", "mean_and_sem"]


def make_evaluate(trainer, episodes: int | None = None, delayed: bool = True) -> Callable:
    """Evaluation of ``trainer``'s agent; ``delayed=False`` removes both delays."""
    from d2ac_jax.envs import DelayedEnv  # here, so mean_and_sem (for plots) needs no physics import

    config = trainer.config
    episodes = episodes or config.eval_episodes
    train_env = trainer.env.env
    # Undelayed, an augmented policy still gets its last actions (now all applied), as many as in training.
    env = train_env if delayed else DelayedEnv(train_env.env, history_length=train_env.history_length)
    horizon = config.episode_length + env.max_obs_delay + env.max_action_delay + 1
    act = trainer.agent.act_deterministic

    table = trainer.delay_table

    def evaluate(policy_params, key: jax.Array, delay_index: jax.Array | int = 0) -> jax.Array:
        """Returns ``[episodes]`` under delay setting ``delay_index`` of ``trainer.delay_table``."""
        if delayed:
            pmfs = (table.obs_pmf[delay_index], table.action_pmf[delay_index])
        else:
            pmfs = (None, None)
        # The history slots the run filled in training (BPQL: its own d), delayed or not.
        used = table.history_used[delay_index]
        state = jax.vmap(lambda k: env.reset(k, *pmfs, used))(jax.random.split(key, episodes))

        def running(carry):
            t, _, _, alive = carry
            return (t < horizon) & jnp.any(alive > 0)

        def step(carry):
            t, state, ret, alive = carry
            action = act(policy_params, state.obs, history=state.info["action_history"])
            state = jax.vmap(env.step)(state, action)
            ret = ret + alive * state.reward
            alive = alive * (1.0 - state.done)
            return t + 1, state, ret, alive

        init = (jnp.zeros((), jnp.int32), state, jnp.zeros((episodes,)), jnp.ones((episodes,)))
        return jax.lax.while_loop(running, step, init)[2]

    return evaluate


def mean_and_sem(returns) -> tuple[float, float]:
    """Mean and standard error of the mean of a 1-D array of returns."""
    r = np.asarray(returns, dtype=np.float64).reshape(-1)
    sem = float(r.std(ddof=1) / np.sqrt(r.size)) if r.size > 1 else 0.0
    return float(r.mean()), sem
