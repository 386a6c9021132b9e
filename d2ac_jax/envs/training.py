"""Batched, auto-resetting delayed environments for training.

brax's ``AutoResetWrapper`` restores only the pipeline state and observation;
here a finished environment gets back its whole first state (physics, delay
queues, action history), keeping only its delay PRNG stream, so no message of
the old episode leaks into the new one.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import State
from flax import struct

from d2ac_jax.envs.delayed import DelayedEnv, DelayedState

__all__ = ["AutoResetState", "TrainingEnv"]


@struct.dataclass
class AutoResetState:
    """Batched state: the live envs and the first inner state each resets to.

    ``obs``, ``reward``, ``done``, ``info`` and ``metrics`` are those of the
    step just taken (``[num_envs, ...]``), with ``obs`` already reset where
    ``done``; ``info['final_obs']`` is what the agent saw at that step before
    any reset (the ``next_obs`` to store in a replay buffer).
    """

    env: DelayedState
    first_inner: State
    final_obs: jax.Array

    @property
    def obs(self):
        return self.env.obs

    @property
    def reward(self):
        return self.env.reward

    @property
    def done(self):
        return self.env.done

    @property
    def metrics(self):
        return self.env.metrics

    @property
    def info(self):
        return {**self.env.info, "final_obs": self.final_obs}


class TrainingEnv:
    """``num_envs`` copies of a :class:`DelayedEnv` under vmap, auto-resetting."""

    def __init__(self, env: DelayedEnv, num_envs: int):
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.env = env
        self.num_envs = num_envs

    @property
    def observation_size(self) -> int:
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def obs_delay(self):
        return self.env.obs_delay

    @property
    def action_delay(self):
        return self.env.action_delay

    def reset(self, rng: jax.Array, obs_pmf: jax.Array | None = None, action_pmf: jax.Array | None = None,
              history_used: jax.Array | int | None = None) -> AutoResetState:
        """``num_envs`` fresh envs; optional padded pmfs (one pair for all envs) override the delays.

        ``history_used``: see :meth:`DelayedEnv.reset`; auto-resets keep it.
        """
        keys = jax.random.split(rng, self.num_envs)
        state = jax.vmap(lambda k: self.env.reset(k, obs_pmf, action_pmf, history_used))(keys)
        return AutoResetState(env=state, first_inner=state.inner, final_obs=state.obs)

    def step(self, state: AutoResetState, action: jax.Array) -> AutoResetState:
        """Steps all envs with ``action`` ``[num_envs, act_dim]``; resets the finished."""
        return self._auto_reset(state, jax.vmap(self.env.step)(state.env, action))

    def step_with(self, state: AutoResetState, action: jax.Array, riders: DelayedState,
                  rider_action: jax.Array) -> tuple[AutoResetState, DelayedState]:
        """:meth:`step`, and ``riders`` (``[E, ...]`` states of the same ``DelayedEnv``) in the same call.

        The riders (evaluation episodes) join the training envs' batch for one
        vmapped step, so the physics runs once over ``num_envs + E`` envs; they
        are not auto-reset. Each env's step is the one :meth:`step` would take.
        """
        n = action.shape[0]
        both = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), state.env, riders)
        stepped = jax.vmap(self.env.step)(both, jnp.concatenate([action, rider_action]))
        train = jax.tree.map(lambda x: x[:n], stepped)
        return self._auto_reset(state, train), jax.tree.map(lambda x: x[n:], stepped)

    def _auto_reset(self, state: AutoResetState, stepped: DelayedState) -> AutoResetState:
        fresh = jax.vmap(self.env.reset_from)(state.first_inner, stepped.queues.key, stepped.queues.obs_pmf,
                                              stepped.queues.action_pmf, stepped.queues.history_used)
        # The reset replaces the queues and physics but not what this step reported
        # (``in_flight``, ``true_obs`` and the history describe the new state: they reset).
        reported = ("terminated", "truncated", "action_lag", "inner_reward", "applied_lag", "inner_terminal",
                    "next_true_obs", "next_true_in_flight")
        fresh = fresh.replace(reward=stepped.reward, done=stepped.done, metrics=stepped.metrics,
                              info={**fresh.info, **{k: stepped.info[k] for k in reported}})
        done = stepped.done > 0

        def where_done(a, b):
            return jnp.where(done.reshape(done.shape + (1,) * (a.ndim - 1)), a, b)

        env_state = jax.tree.map(where_done, fresh, stepped)
        return AutoResetState(env=env_state, first_inner=state.first_inner, final_obs=stepped.obs)
