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
the same parameters and key, both give the same returns. Several evaluations
can ride at once: stacked (``stack``, ``put``), their leaves get a leading
slot axis ``[S, E, ...]``, each slot with the policy parameters it started
with, and every method works per slot (``running`` returns ``[S]``).

On a GPU a vector env step costs about the same for a few more envs, so the
episodes cost almost nothing there; on a CPU every env costs its share, so
evaluating between chunks is cheaper.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

__all__ = ["EvalEpisodes", "Evaluator", "make_evaluator", "make_evaluate", "mean_and_sem", "merge_slots",
           "split_slots"]


@struct.dataclass
class EvalEpisodes:
    """Evaluation episodes in progress (one run; E = episodes; stacked: a leading [S] on every leaf)."""

    env: Any  # DelayedState, leaves [E, ...]: no auto-reset, an ended episode stays ended
    params: Any  # the policy parameters being evaluated
    returns: jax.Array  # [E] agent reward summed over the steps taken
    alive: jax.Array  # [E] 1.0 while the episode runs
    t: jax.Array  # [] int32 agent steps taken

    @property
    def slot_shape(self) -> tuple[int, ...]:
        """``()`` for one evaluation, ``(S,)`` for a stack of S."""
        return self.t.shape


def _per_slot(fn: Callable, ev: EvalEpisodes) -> Callable:
    """``fn`` of one evaluation, vmapped over ``ev``'s slot axis if it has one."""
    for _ in ev.slot_shape:
        fn = jax.vmap(fn)
    return fn


def merge_slots(tree: Any, slot_shape: tuple[int, ...]) -> Any:
    """Leaves ``[*slot_shape, E, ...]`` -> ``[prod(slot_shape) * E, ...]``: all slots' envs in one batch."""
    k = len(slot_shape) + 1  # explicit sizes, not -1: zero-size leaves (no action history) must reshape too
    return jax.tree.map(lambda x: x.reshape((math.prod(x.shape[:k]),) + x.shape[k:]), tree)


def split_slots(tree: Any, slot_shape: tuple[int, ...]) -> Any:
    """The inverse of :func:`merge_slots`."""
    slots = math.prod(slot_shape)
    return jax.tree.map(lambda x: x.reshape(slot_shape + (x.shape[0] // slots,) + x.shape[1:]), tree)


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

    @staticmethod
    def stack(ev: EvalEpisodes, slots: int) -> EvalEpisodes:
        """``slots`` copies of the one evaluation ``ev``, stacked: leaves ``[slots, E, ...]``."""
        return jax.tree.map(lambda x: jnp.broadcast_to(x, (slots,) + x.shape), ev)

    @staticmethod
    def put(stacked: EvalEpisodes, ev: EvalEpisodes, slot: jax.Array | int) -> EvalEpisodes:
        """``stacked`` with slot ``slot`` replaced by the one evaluation ``ev``."""
        return jax.tree.map(lambda s, x: s.at[slot].set(x), stacked, ev)

    def action(self, ev: EvalEpisodes) -> jax.Array:
        """[*slots, E, act_dim] the deterministic policy's actions for the episodes' current observations."""
        return _per_slot(lambda e: self.act(e.params, e.env.obs, history=e.env.info["action_history"]), ev)(ev)

    def record(self, ev: EvalEpisodes, stepped) -> EvalEpisodes:
        """``ev`` after one agent step that produced the env states ``stepped`` (leaves ``[*slots, E, ...]``)."""

        def one(e, s):
            alive = e.alive * (e.t < self.horizon)
            return e.replace(env=s, returns=e.returns + alive * s.reward, alive=alive * (1.0 - s.done), t=e.t + 1)

        return _per_slot(one, ev)(ev, stepped)

    def running(self, ev: EvalEpisodes) -> jax.Array:
        """[*slots] bool: some episode of the evaluation has not ended yet."""
        return _per_slot(lambda e: (e.t < self.horizon) & jnp.any(e.alive > 0), ev)(ev)

    def finish(self, ev: EvalEpisodes, which: jax.Array | None = None) -> EvalEpisodes:
        """Steps the episodes alone until every one has ended.

        ``which`` ([S] bool, stacked ``ev`` only): step every slot until those
        marked have ended; the others advance as far and go on riding later.
        """

        def step(ev):
            stepped = jax.vmap(self.env.step)(merge_slots(ev.env, ev.slot_shape),
                                              self.action(ev).reshape((-1, self.env.action_size)))
            return self.record(ev, split_slots(stepped, ev.slot_shape))

        def pending(ev):
            running = self.running(ev)
            return jnp.any(running if which is None else running & which)

        return jax.lax.while_loop(pending, step, ev)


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
