"""A pure-functional random-delay wrapper for one unbatched brax environment.

Timeline of one agent step ``t -> t + 1`` (``t = 0`` right after reset)::

    agent sends a_t  --(action delay d_a ~ p_a)-->  arrives at the env at t + d_a
    env applies the newest-SENT action that has arrived by t (zeros before any)
    env produces s_{t+1}, R_{t+1} (cumulative reward), terminated, truncated
    s_{t+1}  --(observation delay d_o ~ p_o)-->  arrives at the agent at t + 1 + d_o
    agent sees the newest-PRODUCED observation that has arrived by t + 1

Each message draws its own i.i.d. delay. Because the agent keeps the newest
arrival, the age of what it sees is not distributed as the pmf:
``P(age > a) = prod_{s<=a} (1 - F(s))``. The agent's reward is the difference
of the cumulative rewards carried by the observation it sees now and the one
it saw before, so every reward reaches the agent exactly once. After the inner
env ends (terminated or truncated) it is not stepped again and its last
observation is re-sent every step with a fresh delay; the agent's episode ends
when that observation reaches it.

Both queues are rings of ``max_delay + 1`` slots: a message older than that
has surely arrived and a newer one has too, so it can never be the newest
arrival and may be overwritten. Writes are one-hot selects (elementwise, no
scatter) so the wrapper costs little next to a physics step.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State
from flax import struct

from d2ac_jax import delays as delays_lib

__all__ = ["DelayQueues", "DelayedState", "DelayedEnv"]


@struct.dataclass
class DelayQueues:
    """In-flight messages of one environment. ``Lo``/``La`` = max delay + 1."""

    obs: jax.Array  # [Lo, obs_dim] observations in flight, slot = produced % Lo
    cum_reward: jax.Array  # [Lo] inner cumulative reward carried with each
    terminated: jax.Array  # [Lo] float32 flags carried with each
    truncated: jax.Array  # [Lo]
    produced: jax.Array  # [Lo] int32 step at which each was sent
    stamp: jax.Array  # [Lo] int32 sent step of the newest action applied before each was produced (-1: none)
    arrival: jax.Array  # [Lo] int32 step at which each reaches the agent
    actions: jax.Array  # [La, act_dim] actions in flight, slot = sent % La
    action_sent: jax.Array  # [La] int32
    action_arrival: jax.Array  # [La] int32
    shown_cum_reward: jax.Array  # [] cumulative reward of the observation shown last
    inner_cum_reward: jax.Array  # [] cumulative reward of the inner env so far
    inner_terminated: jax.Array  # [] flags of the newest produced observation
    inner_truncated: jax.Array  # []
    inner_stamp: jax.Array  # [] int32 sent step of the newest action the inner env applied (frozen once ended)
    t: jax.Array  # [] int32 agent steps since reset
    key: jax.Array  # PRNG key for the delays
    obs_pmf: jax.Array  # [Lo] the observation delay pmf, zero-padded (data: sweeps vmap over it)
    action_pmf: jax.Array  # [La] the action delay pmf, zero-padded
    history_used: jax.Array  # [] int32 newest action-history slots this run fills (default its max total delay)


@struct.dataclass
class DelayedState:
    """State of a :class:`DelayedEnv`; field names follow ``brax.envs.State``.

    ``info`` holds ``terminated``, ``truncated`` (flags of the observation shown,
    float32), ``obs_age`` (int32 steps since it was sent), ``action_history``
    (``[M, act_dim]`` last M actions the agent sent, oldest first, M = obs max
    delay + action max delay; with rings padded for a delay sweep, M is the
    padded one and the slots older than this run's own max total delay (or
    ``reset``'s ``history_used``) hold zeros, so each run's history is the one
    its own unpadded env would give),
    ``applied_action`` (``[act_dim]`` what the inner env applied at the last
    step), ``action_lag`` (int32: the step's sent action index ``t`` minus the
    sent index of the newest action reflected in the observation shown; 0
    without delay, ``t + 1`` when none is; 0 after ``reset``, where no action
    was sent; the SDR ``hindsight`` target reads it), ``in_flight`` (int32:
    how many of the sent actions the observation shown does not reflect yet,
    the newest slots of ``action_history`` that together with it make the
    agent's state; ``action_lag`` of the step that showed it, at most the
    history slots the run fills, 0 after any reset) and ``steps`` (int32 agent steps).

    What the step did to the inner env, for a learner that credits each
    reward to the action that earned it: ``inner_reward`` (float32, the
    inner env's reward of this step, 0 once it has ended), ``applied_lag``
    (int32, this step's sent index ``t`` minus the sent index of the action
    the inner env applied, ``t + 1`` for the zeros applied before any action
    arrived; -1 once it has ended) and
    ``inner_terminal`` (float32, 1 at the step the inner env terminated).
    They describe the step in the sender's log: an observation packet that
    carries the per-step rewards and action stamps since the last one brings
    them to the agent when it arrives, as the cumulative reward does for
    their sum.

    And the state itself, as a learner reads it in hindsight (every
    observation arrives within the max delay, also one a newer observation
    overtook, so a log of arrivals holds it that much later): ``true_obs``
    (``[obs_dim]``, the inner env's observation now) and ``true_in_flight``
    (int32, how many sent actions it does not reflect yet: 0 without an
    action delay), with ``next_true_obs``/``next_true_in_flight`` the same
    values of the step just taken, which an auto-reset keeps.
    """

    inner: State
    queues: DelayQueues
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict[str, jax.Array] = struct.field(default_factory=dict)
    info: dict[str, Any] = struct.field(default_factory=dict)

    @property
    def pipeline_state(self):
        """The undelayed physics state, for rendering."""
        return self.inner.pipeline_state


def _inner_flags(state: State) -> tuple[jax.Array, jax.Array]:
    """(terminated, truncated) of a brax state; truncation comes from EpisodeWrapper."""
    truncated = jnp.asarray(state.info.get("truncation", jnp.zeros_like(state.done)), jnp.float32)
    terminated = jnp.asarray(state.done, jnp.float32) * (1.0 - truncated)
    return terminated, truncated


def _write(ring: jax.Array, slot: jax.Array, value: jax.Array) -> jax.Array:
    hit = jnp.arange(ring.shape[0]) == slot
    return jnp.where(hit.reshape((-1,) + (1,) * (ring.ndim - 1)), value[None], ring)


class DelayedEnv:
    """Random observation and action delays around one unbatched brax ``Env``.

    Args:
      env: the undelayed environment (wrap it in ``brax.envs.wrappers.training.
        EpisodeWrapper`` first for a time limit: its truncation flag travels
        with the observation).
      obs_delay, action_delay: :class:`~d2ac_jax.delays.DelayDistribution` or
        spec strings accepted by :func:`d2ac_jax.delays.get`.
      history_length: how many sent actions ``info['action_history']`` keeps;
        default obs max delay + action max delay.
      max_obs_delay, max_action_delay: ring sizes - 1, at least the delays'
        max (the default). Larger rings let one program run several delay
        distributions: pass each run's padded pmfs (:meth:`padded_pmfs`) to
        ``reset``; they live in the state and survive auto-resets.

    ``reset(rng)`` and ``step(state, action)`` are pure, jittable and vmappable.
    """

    def __init__(self, env: Env, obs_delay="none", action_delay="none", history_length: int | None = None,
                 max_obs_delay: int | None = None, max_action_delay: int | None = None):
        self.env = env
        self.obs_delay = delays_lib.get(obs_delay)
        self.action_delay = delays_lib.get(action_delay)
        if history_length is not None and (not isinstance(history_length, int) or history_length < 0):
            raise ValueError(f"history_length must be a non-negative integer, got {history_length!r}")
        self._history_length = history_length
        self._observation_size: int | None = None
        self.max_obs_delay = self.obs_delay.max_delay if max_obs_delay is None else max_obs_delay
        self.max_action_delay = self.action_delay.max_delay if max_action_delay is None else max_action_delay
        if self.max_obs_delay < self.obs_delay.max_delay or self.max_action_delay < self.action_delay.max_delay:
            raise ValueError(f"ring sizes (max_obs_delay={self.max_obs_delay}, max_action_delay="
                             f"{self.max_action_delay}) are smaller than the delays' max "
                             f"({self.obs_delay.max_delay}, {self.action_delay.max_delay})")
        self._obs_pmf, self._action_pmf = self.padded_pmfs(self.obs_delay, self.action_delay)

    def padded_pmfs(self, obs_delay, action_delay) -> tuple[jax.Array, jax.Array]:
        """``(obs_pmf [max_obs_delay + 1], action_pmf [max_action_delay + 1])`` for ``reset``."""
        obs_delay, action_delay = delays_lib.get(obs_delay), delays_lib.get(action_delay)
        if obs_delay.max_delay > self.max_obs_delay or action_delay.max_delay > self.max_action_delay:
            raise ValueError(f"delays {obs_delay.name}/{action_delay.name} do not fit rings of "
                             f"{self.max_obs_delay}/{self.max_action_delay} steps")
        return (jnp.asarray(obs_delay.padded(self.max_obs_delay + 1), jnp.float32),
                jnp.asarray(action_delay.padded(self.max_action_delay + 1), jnp.float32))

    @property
    def observation_size(self) -> int:
        """Length of one observation, from the inner env's reset traced abstractly (once).

        brax's own ``observation_size`` runs the reset op by op, compiling every
        op: about 13 s per call for MJX walker2d on a 2-core CPU, and the trainer
        asks once per delay setting.
        """
        if self._observation_size is None:
            reset_state = jax.eval_shape(self.env.reset, jax.random.PRNGKey(0))
            self._observation_size = int(reset_state.obs.shape[-1])
        return self._observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return self.env.backend

    @property
    def history_length(self) -> int:
        """M: how many sent actions ``info['action_history']`` keeps."""
        if self._history_length is not None:
            return self._history_length
        return self.max_obs_delay + self.max_action_delay

    @property
    def total_delay(self) -> delays_lib.DelayDistribution:
        """The pmf of observation + action delay (the SDR window of the learner)."""
        return delays_lib.joint(self.obs_delay, self.action_delay)

    def reset(self, rng: jax.Array, obs_pmf: jax.Array | None = None, action_pmf: jax.Array | None = None,
              history_used: jax.Array | int | None = None) -> DelayedState:
        """A fresh episode; ``obs_pmf``/``action_pmf`` (padded) override the default delays.

        ``history_used``: how many of the newest action-history slots to fill
        (default: the run's own max total delay, from the pmfs; all of them
        with an explicit ``history_length``). A learner that feeds its network
        fewer past actions than the max delay (BPQL: the mean delay) sets it,
        so that a run padded for a sweep sees its own history.
        """
        inner_key, delay_key = jax.random.split(rng)
        return self.reset_from(self.env.reset(inner_key), delay_key, obs_pmf, action_pmf, history_used)

    def reset_from(self, inner: State, key: jax.Array, obs_pmf: jax.Array | None = None,
                   action_pmf: jax.Array | None = None, history_used: jax.Array | int | None = None) -> DelayedState:
        """A fresh delayed state around an already reset inner state."""
        lo = self.max_obs_delay + 1
        la = self.max_action_delay + 1
        obs_pmf = self._obs_pmf if obs_pmf is None else jnp.asarray(obs_pmf, jnp.float32)
        action_pmf = self._action_pmf if action_pmf is None else jnp.asarray(action_pmf, jnp.float32)
        if obs_pmf.shape != (lo,) or action_pmf.shape != (la,):
            raise ValueError(f"pmfs of shapes {obs_pmf.shape}/{action_pmf.shape} do not fit rings of {lo}/{la}")
        if history_used is None:
            history_used = (delays_lib.joint_max_delay(obs_pmf, action_pmf) if self._history_length is None
                            else self.history_length)
        obs = jnp.asarray(inner.obs)
        zero_f = jnp.zeros((), jnp.float32)
        zero_i = jnp.zeros((), jnp.int32)
        terminated, truncated = _inner_flags(inner)
        act_dim = self.action_size
        queues = DelayQueues(
            obs=jnp.broadcast_to(obs, (lo,) + obs.shape),
            cum_reward=jnp.zeros((lo,), jnp.float32),
            terminated=jnp.broadcast_to(terminated, (lo,)),
            truncated=jnp.broadcast_to(truncated, (lo,)),
            produced=jnp.zeros((lo,), jnp.int32),
            stamp=jnp.full((lo,), -1, jnp.int32),
            arrival=jnp.zeros((lo,), jnp.int32),
            actions=jnp.zeros((la, act_dim), jnp.float32),
            action_sent=jnp.full((la,), -1, jnp.int32),
            action_arrival=jnp.full((la,), -1, jnp.int32),
            shown_cum_reward=zero_f,
            inner_cum_reward=zero_f,
            inner_terminated=terminated,
            inner_truncated=truncated,
            inner_stamp=jnp.full((), -1, jnp.int32),
            t=zero_i,
            key=key,
            obs_pmf=obs_pmf,
            action_pmf=action_pmf,
            history_used=jnp.asarray(history_used, jnp.int32),
        )
        info = {
            "terminated": terminated,
            "truncated": truncated,
            "obs_age": zero_i,
            "action_history": jnp.zeros((self.history_length, act_dim), jnp.float32),
            "applied_action": jnp.zeros((act_dim,), jnp.float32),
            "action_lag": zero_i,
            "in_flight": zero_i,
            "steps": zero_i,
            "inner_reward": zero_f,
            "applied_lag": jnp.full((), -1, jnp.int32),
            "inner_terminal": zero_f,
            "true_obs": obs,
            "true_in_flight": zero_i,
            "next_true_obs": obs,
            "next_true_in_flight": zero_i,
        }
        return DelayedState(
            inner=inner,
            queues=queues,
            obs=obs,
            reward=zero_f,
            done=jnp.maximum(terminated, truncated),
            metrics=dict(inner.metrics),
            info=info,
        )

    def step(self, state: DelayedState, action: jax.Array) -> DelayedState:
        q = state.queues
        t = q.t
        key, action_key, obs_key = jax.random.split(q.key, 3)
        action = jnp.asarray(action, jnp.float32)

        # Action side: send a_t, apply the newest-sent action that has arrived.
        la = q.actions.shape[0]
        slot_a = t % la
        d_a = delays_lib.sample_delays(action_key, q.action_pmf)
        actions = _write(q.actions, slot_a, action)
        action_sent = _write(q.action_sent, slot_a, t)
        action_arrival = _write(q.action_arrival, slot_a, t + d_a)
        arrived_a = action_arrival <= t
        newest_a = jnp.argmax(jnp.where(arrived_a, action_sent, jnp.iinfo(jnp.int32).min))
        applied = actions[newest_a]
        applied_sent = action_sent[newest_a]  # -1 while only the initial zeros have arrived

        # Inner env: frozen once it has ended.
        ended = jnp.maximum(q.inner_terminated, q.inner_truncated) > 0
        # brax envs (hopper, ...) update state.metrics/info in place: step a copy
        # of the containers so the frozen branch and the caller's state stay intact.
        stepped = self.env.step(jax.tree.map(lambda x: x, state.inner), applied)
        inner = jax.tree.map(lambda old, new: jnp.where(ended, old, new), state.inner, stepped)
        new_terminated, new_truncated = _inner_flags(stepped)
        inner_terminated = jnp.where(ended, q.inner_terminated, new_terminated)
        inner_truncated = jnp.where(ended, q.inner_truncated, new_truncated)
        inner_cum_reward = q.inner_cum_reward + jnp.where(ended, 0.0, stepped.reward)
        inner_stamp = jnp.where(ended, q.inner_stamp, applied_sent)

        # Observation side: send s_{t+1} (or the terminal one again).
        lo = q.obs.shape[0]
        now = t + 1
        slot_o = now % lo
        d_o = delays_lib.sample_delays(obs_key, q.obs_pmf)
        obs_ring = _write(q.obs, slot_o, jnp.asarray(inner.obs))
        cum_reward = _write(q.cum_reward, slot_o, inner_cum_reward)
        terminated = _write(q.terminated, slot_o, inner_terminated)
        truncated = _write(q.truncated, slot_o, inner_truncated)
        produced = _write(q.produced, slot_o, now)
        stamp = _write(q.stamp, slot_o, inner_stamp)
        arrival = _write(q.arrival, slot_o, now + d_o)
        arrived_o = arrival <= now
        shown = jnp.argmax(jnp.where(arrived_o, produced, jnp.iinfo(jnp.int32).min))

        shown_cum_reward = cum_reward[shown]
        shown_terminated = terminated[shown]
        shown_truncated = truncated[shown]
        true_in_flight = jnp.minimum(t - inner_stamp, q.history_used)
        history = state.info["action_history"]
        if history.shape[0] > 0:
            # Rings padded for a delay sweep: the run fills only its own slots (see reset's history_used).
            history = delays_lib.shift_history(history, action, q.history_used)

        queues = DelayQueues(
            obs=obs_ring,
            cum_reward=cum_reward,
            terminated=terminated,
            truncated=truncated,
            produced=produced,
            stamp=stamp,
            arrival=arrival,
            actions=actions,
            action_sent=action_sent,
            action_arrival=action_arrival,
            shown_cum_reward=shown_cum_reward,
            inner_cum_reward=inner_cum_reward,
            inner_terminated=inner_terminated,
            inner_truncated=inner_truncated,
            inner_stamp=inner_stamp,
            t=now,
            key=key,
            obs_pmf=q.obs_pmf,
            action_pmf=q.action_pmf,
            history_used=q.history_used,
        )
        info = {
            "terminated": shown_terminated,
            "truncated": shown_truncated,
            "obs_age": now - produced[shown],
            "action_history": history,
            "applied_action": applied,
            "action_lag": t - stamp[shown],
            # At most the history slots the run fills: past the inner env's end it grows unbounded.
            "in_flight": jnp.minimum(t - stamp[shown], q.history_used),
            "steps": now,
            "inner_reward": jnp.where(ended, 0.0, stepped.reward).astype(jnp.float32),
            "applied_lag": jnp.where(ended, -1, t - applied_sent),
            "inner_terminal": jnp.where(ended, 0.0, new_terminated),
            "true_obs": jnp.asarray(inner.obs),
            "true_in_flight": true_in_flight,
            "next_true_obs": jnp.asarray(inner.obs),
            "next_true_in_flight": true_in_flight,
        }
        return DelayedState(
            inner=inner,
            queues=queues,
            obs=obs_ring[shown],
            reward=shown_cum_reward - q.shown_cum_reward,
            done=jnp.maximum(shown_terminated, shown_truncated),
            metrics=dict(inner.metrics),
            info=info,
        )
