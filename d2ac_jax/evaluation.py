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

The same episodes can instead ride along with training
(``config.eval_alongside``): :class:`Evaluator` splits an evaluation into
``start`` (reset the episodes, keep the policy parameters), one ``record``
per agent step (whoever stepped the env: the trainer does it in the same
batched physics call as its training envs, see ``TrainingEnv.step_with``)
and ``finish`` (the while loop above, from wherever the episodes are). Given
the same parameters and key, both give the same returns. On a GPU a vector
env step costs about the same for a few more envs, so the episodes cost
almost nothing there; on a CPU every env costs its share, so evaluating
between chunks is cheaper.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

__all__ = ["EvalEpisodes", "Evaluator", "make_evaluator", "make_evaluate", "mean_and_sem"]


@struct.dataclass
class EvalEpisodes:
    """Evaluation episodes in progress (one run; E = episodes)."""

    env: Any  # DelayedState, leaves [E, ...]: no auto-reset, an ended episode stays ended
    params: Any  # the policy parameters being evaluated
    returns: jax.Array  # [E] agent reward summed over the steps taken
    alive: jax.Array  # [E] 1.0 while the episode runs
    t: jax.Array  # [] int32 agent steps taken


@dataclasses.dataclass(frozen=True)
class Evaluator:
    """The pieces of one run's evaluation; all pure, jittable, vmappable over runs."""

    env: Any  # DelayedEnv (unbatched; the pieces vmap it over episodes)
    act: Callable  # act_deterministic(params, obs [E, obs], history=[E, M, act]) -> [E, act]
    episodes: int
    horizon: int  # agent steps after which no episode can still run
    delayed: bool
    delay_table: Any  # trainer.delay_table (its pmfs and history slots per setting)

    def start(self, policy_params, key: jax.Array, delay_index: jax.Array | int = 0) -> EvalEpisodes:
        """``episodes`` fresh episodes of delay setting ``delay_index`` (key split per episode)."""
        table = self.delay_table
        pmfs = (table.obs_pmf[delay_index], table.action_pmf[delay_index]) if self.delayed else (None, None)
        # The history slots the run filled in training (BPQL: its own d), delayed or not.
        used = table.history_used[delay_index]
        env = jax.vmap(lambda k: self.env.reset(k, *pmfs, used))(jax.random.split(key, self.episodes))
        return EvalEpisodes(env=env, params=policy_params, returns=jnp.zeros((self.episodes,)),
                            alive=jnp.ones((self.episodes,)), t=jnp.zeros((), jnp.int32))

    def stopped(self, ev: EvalEpisodes) -> EvalEpisodes:
        """``ev`` with every episode ended: an idle placeholder that records nothing."""
        return ev.replace(alive=jnp.zeros_like(ev.alive))

    def action(self, ev: EvalEpisodes) -> jax.Array:
        """[E, act_dim] the deterministic policy's actions for the episodes' current observations."""
        return self.act(ev.params, ev.env.obs, history=ev.env.info["action_history"])

    def record(self, ev: EvalEpisodes, stepped) -> EvalEpisodes:
        """``ev`` after one agent step that produced the env states ``stepped``."""
        alive = ev.alive * (ev.t < self.horizon)
        return ev.replace(env=stepped, returns=ev.returns + alive * stepped.reward,
                          alive=alive * (1.0 - stepped.done), t=ev.t + 1)

    def running(self, ev: EvalEpisodes) -> jax.Array:
        """[] bool: some episode has not ended yet."""
        return (ev.t < self.horizon) & jnp.any(ev.alive > 0)

    def finish(self, ev: EvalEpisodes) -> EvalEpisodes:
        """Steps the episodes alone until every one has ended."""

        def step(ev):
            return self.record(ev, jax.vmap(self.env.step)(ev.env, self.action(ev)))

        return jax.lax.while_loop(self.running, step, ev)


def make_evaluator(env, act: Callable, delay_table, episode_length: int, episodes: int,
                   delayed: bool = True) -> Evaluator:
    """An :class:`Evaluator` on the training ``DelayedEnv`` ``env`` (``delayed=False``: no delays)."""
    from d2ac_jax.envs import DelayedEnv  # here, so mean_and_sem (for plots) needs no physics import

    # Undelayed, an augmented policy still gets its last actions (now all applied), as many as in training.
    if not delayed:
        env = DelayedEnv(env.env, history_length=env.history_length)
    horizon = episode_length + env.max_obs_delay + env.max_action_delay + 1
    return Evaluator(env=env, act=act, episodes=episodes, horizon=horizon, delayed=delayed,
                     delay_table=delay_table)


def make_evaluate(trainer, episodes: int | None = None, delayed: bool = True) -> Callable:
    """Evaluation of ``trainer``'s agent; ``delayed=False`` removes both delays."""
    config = trainer.config
    evaluator = make_evaluator(trainer.env.env, trainer.agent.act_deterministic, trainer.delay_table,
                               config.episode_length, episodes or config.eval_episodes, delayed)

    def evaluate(policy_params, key: jax.Array, delay_index: jax.Array | int = 0) -> jax.Array:
        """Returns ``[episodes]`` under delay setting ``delay_index`` of ``trainer.delay_table``."""
        return evaluator.finish(evaluator.start(policy_params, key, delay_index)).returns

    return evaluate


def mean_and_sem(returns) -> tuple[float, float]:
    """Mean and standard error of the mean of a 1-D array of returns."""
    r = np.asarray(returns, dtype=np.float64).reshape(-1)
    sem = float(r.std(ddof=1) / np.sqrt(r.size)) if r.size > 1 else 0.0
    return float(r.mean()), sem
