"""Deterministic-policy evaluation in the delayed (or undelayed) environment.

``make_evaluate(trainer)`` returns ``evaluate(policy_params, key,
delay_index=0) -> returns`` with ``returns`` of shape ``[episodes]``: each
episode runs in its own copy of the env (vmap) inside one ``lax.while_loop``
that stops when every episode has ended, after at most ``episode_length +
max total delay + 1`` agent steps (the longest an episode can last). Early in
training, when episodes end after a few dozen steps, this skips most of the
horizon; under a vmap over runs the loop runs until the longest has ended.
Compile it once (jit, and vmap over seeds) and call it between training
chunks. ``policy_params`` here is what the agent acts with,
``trainer.agent.acting_params(agent_state)``: the policy's parameters, and
with ``obs_norm`` the observation statistics too.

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

The host's side, for the command-line trainer: :class:`Evaluations` (between
chunks) and :class:`EvalRiders` (alongside) decide when a sweep's evaluations
run and hand back :class:`EvalResult` s; the run loop, the log and the
checkpoint see only their common interface, never the riding episodes' layout.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

__all__ = ["EvalEpisodes", "EvalResult", "EvalRiders", "Evaluations", "Evaluator", "host_evaluations",
           "make_evaluator", "make_evaluate", "mean_and_sem", "merge_slots", "split_slots"]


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
    act: Callable  # act_deterministic(params, obs [E, obs], history=[E, M, act], in_flight=[E]) -> [E, act]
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
        return _per_slot(lambda e: self.act(e.params, e.env.obs, history=e.env.info["action_history"],
                                                   in_flight=e.env.info["in_flight"]), ev)(ev)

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


# ---------------------------------------------------------------------------------------------- the host's side

@dataclasses.dataclass
class EvalResult:
    """One ended evaluation of every run of a sweep (R runs, E episodes each)."""

    env_steps: int  # per run, when its policy was taken
    updates: int  # per run, when its policy was taken
    returns: np.ndarray  # [R, E] episode returns in the delayed env
    undelayed: np.ndarray | None  # [R, E] returns without delays (eval_undelayed), or None
    wall_time: float | None  # run wall time (s) when the policy was taken; None: when it is logged


def _oldest_first(riding: list[dict | None]) -> list[int]:
    """The busy slots of ``riding`` (per slot, its evaluation or None), oldest evaluation first."""
    return sorted((i for i, r in enumerate(riding) if r is not None), key=lambda i: riding[i]["env_steps"])


def _result(evaluation: dict, returns: np.ndarray) -> EvalResult:
    """The result of a riding ``evaluation`` (its JSON record) with its ``returns`` [R, E]."""
    undelayed = None if evaluation["undelayed"] is None else np.asarray(evaluation["undelayed"])
    return EvalResult(evaluation["env_steps"], evaluation["updates"], returns, undelayed, evaluation["wall_time"])


class Evaluations:
    """A sweep's evaluations run between training chunks; the interface the run loop sees.

    ``rides``: False here, so an evaluation due at a chunk end runs at once (before any save);
    :class:`EvalRiders` starts it after the saves instead. Calls, in order:

    - ``like(saved)``, ``load(saved, riders)``, ``pending_env_steps()``: a resume's evaluations that
      were riding at the checkpoint (``saved``: the JSON record ``checkpoint()`` gave, ``riders``
      the episodes restored into ``like(saved)``), and the env steps they are of;
    - ``prepare()``, once the chunk program is compiled; ``begin(params)`` before the first chunk;
    - per chunk, ``run_chunk(run, state)``; ``start(...)``, ``collect(wait)`` at chunk ends;
    - ``checkpoint()`` at a save: ``(record, riders)`` to keep, ``(None, None)`` if none ride.

    ``start``, ``collect`` and ``begin`` return the evaluations that ended, oldest first, for the
    caller to log. Every host-device transfer is of ended returns; none happens inside a chunk.
    """

    rides = False

    def __init__(self, sweep, seed: int, run_keys: jax.Array):
        """``seed``: the run's base seed; ``run_keys`` [R, 2]: the training keys (for shapes only)."""
        self.sweep = sweep
        self._run_keys = run_keys
        self._seed_keys = sweep.run_keys(seed + 1_000_003)  # [R, 2], apart from every training key
        self._saved: tuple[dict, object] | None = None

    def keys(self, env_steps: int) -> jax.Array:
        """[R, 2] the episodes' keys of the evaluation at ``env_steps``: the same alongside or not."""
        return jax.vmap(lambda k: jax.random.fold_in(k, env_steps))(self._seed_keys)

    def like(self, saved: dict):
        """Shapes of the riders a checkpoint's ``saved`` record describes (for the restore)."""
        return self.sweep.abstract_riders(self._run_keys, saved["slots"], saved["episodes"])

    def load(self, saved: dict, riders) -> None:
        self._saved = (saved, riders)

    def pending_env_steps(self) -> list[int]:
        """The env steps of the loaded evaluations (made again or taken up, so their old rows go)."""
        return [e["env_steps"] for e in self._saved[0]["evaluations"] if e is not None] if self._saved else []

    def prepare(self) -> None:
        pass

    def begin(self, policy_params) -> list[EvalResult]:
        """Steps the loaded riders alone to their ends (this process does not ride them)."""
        if self._saved is None:
            return []
        saved, riders = self._saved
        self._saved = None
        returns = np.asarray(jax.device_get(self.sweep.finish_eval(riders).returns))  # [R, S', E']
        evaluations = saved["evaluations"]
        return [_result(evaluations[i], returns[:, i]) for i in _oldest_first(evaluations)]

    def run_chunk(self, run, state):
        """``run(state)``: the compiled chunk, ``(state, metrics)``."""
        return run(state)

    def start(self, policy_params, env_steps: int, updates: int, wall_time: float) -> list[EvalResult]:
        """Evaluates ``policy_params`` ([R] stacked) now; ``wall_time``: unused (taken when logged)."""
        returns = np.asarray(jax.device_get(self.sweep.evaluate(policy_params, self.keys(env_steps))))
        return [EvalResult(env_steps, updates, returns, self._undelayed(policy_params, env_steps), None)]

    def collect(self, wait: bool) -> list[EvalResult]:
        return []

    def checkpoint(self) -> tuple[dict | None, object]:
        return None, None

    def _undelayed(self, policy_params, env_steps: int) -> np.ndarray | None:
        if self.sweep.evaluate_undelayed is None:
            return None
        return np.asarray(jax.device_get(self.sweep.evaluate_undelayed(policy_params, self.keys(env_steps))))


class EvalRiders(Evaluations):
    """A sweep's evaluations riding along in the chunks, up to ``sweep.eval_slots`` at once.

    Per slot, ``riding`` holds its evaluation's JSON record (env_steps, updates, undelayed,
    wall_time) or None; ``riders`` are the episodes, leaves ``[R, S, E, ...]``. A slot's result
    is read once its episodes have all ended (``collect``); a save keeps them riding.
    """

    rides = True

    def __init__(self, sweep, seed: int, run_keys: jax.Array):
        super().__init__(sweep, seed, run_keys)
        self.slots = sweep.eval_slots
        self.episodes = sweep.trainer.evaluator.episodes
        self.riders = None
        self.riding: list[dict | None] = [None] * self.slots
        self._finish = None

    def prepare(self) -> None:
        # The program that steps riders alone to their ends (the final evaluation's, a save's)
        # compiles in the background while the first chunks train, not when first needed.
        self._finish = self.sweep.compile_finish_eval(self._run_keys)

    def begin(self, policy_params) -> list[EvalResult]:
        """Takes the loaded riders up if they fit this process's slots; else idle riders, and those end alone."""
        if self._saved is not None and (self._saved[0]["slots"], self._saved[0]["episodes"]) == (
                self.slots, self.episodes):
            saved, self.riders = self._saved
            self.riding[:] = saved["evaluations"]
            self._saved = None
            return []
        self.riders = self.sweep.idle_riders(policy_params, self._seed_keys)
        return super().begin(policy_params)

    def run_chunk(self, run, state):
        """``run(state, riders)``, which donates both; ``(state, metrics)``."""
        state, self.riders, metrics = run(state, self.riders)
        return state, metrics

    def start(self, policy_params, env_steps: int, updates: int, wall_time: float) -> list[EvalResult]:
        """Starts evaluating ``policy_params`` in a free slot; with none free, the oldest ends alone first.

        ``wall_time``: now, before any of that (the first call compiles ``start_eval``).
        """
        ended = self.collect(wait=True, which=_oldest_first(self.riding)[:1]) if all(self.riding) else []
        slot = self.riding.index(None)
        self.riders = self.sweep.put_eval(self.riders, self.sweep.start_eval(policy_params, self.keys(env_steps)),
                                          slot)
        undelayed = self._undelayed(policy_params, env_steps)
        self.riding[slot] = {"env_steps": env_steps, "updates": updates, "wall_time": wall_time,
                             "undelayed": None if undelayed is None else undelayed.tolist()}
        return ended

    def checkpoint(self) -> tuple[dict | None, object]:
        if not any(self.riding):
            return None, None
        return {"slots": self.slots, "episodes": self.episodes, "evaluations": list(self.riding)}, self.riders

    def collect(self, wait: bool, which: list[int] | None = None) -> list[EvalResult]:
        """The riding evaluations that have ended, oldest first, up to the first still running.

        ``wait``: steps the busy slots (``which``, default all) alone to their end first.
        """
        busy = _oldest_first(self.riding)
        if not busy:
            return []
        if wait:  # busy slots exist only after prepare(), so the program is compiling or compiled
            mask = np.zeros(self.slots, bool)
            mask[busy if which is None else which] = True
            self.riders = self._finish.result()[0](self.riders, mask)
        running = np.asarray(jax.device_get(self.sweep.eval_running(self.riders))).any(axis=0)  # [S]
        ended, returns = [], None
        for i in busy:
            if running[i]:
                break
            if returns is None:
                returns = np.asarray(jax.device_get(self.riders.returns))  # [R, S, E]
            ended.append(_result(self.riding[i], returns[:, i]))
            self.riding[i] = None
        return ended


def host_evaluations(sweep, seed: int, run_keys: jax.Array, alongside: bool) -> Evaluations:
    """:class:`EvalRiders` if ``alongside``, else :class:`Evaluations` (between chunks)."""
    return (EvalRiders if alongside else Evaluations)(sweep, seed, run_keys)
