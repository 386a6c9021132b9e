"""Small pure-JAX environments for tests and quick CPU runs.

They follow the ``brax.envs.Env`` interface (through :class:`ToyEnv`), so they go through the same
wrappers as the MuJoCo tasks.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

__all__ = ["ToyEnv", "CounterEnv", "PointEnv"]


class ToyEnv(Env):
    """A pure-JAX ``brax.envs.Env`` whose sizes are the subclass's ``_obs_size`` and ``_action_size``."""

    _obs_size: int
    _action_size: int

    @property
    def observation_size(self) -> int:
        return self._obs_size

    @property
    def action_size(self) -> int:
        return self._action_size

    @property
    def backend(self) -> str:
        return "toy"


class CounterEnv(ToyEnv):
    """Counts its own steps; built to make delays visible.

    Observation ``[n, applied_action...]`` where ``n`` is the number of inner
    steps taken (so the agent can read which observation it was shown), and the
    action the env applied last. Reward at inner step ``n`` is ``n`` (distinct
    values make lost or doubled rewards visible). Terminates after
    ``terminate_at`` inner steps (never if None).
    """

    def __init__(self, action_size: int = 1, terminate_at: int | None = None):
        self._obs_size, self._action_size = 1 + action_size, action_size
        self._terminate_at = terminate_at

    def reset(self, rng: jax.Array) -> State:
        del rng
        obs = jnp.zeros((self.observation_size,), jnp.float32)
        return State(pipeline_state=jnp.zeros((), jnp.int32), obs=obs,
                     reward=jnp.zeros(()), done=jnp.zeros(()))

    def step(self, state: State, action: jax.Array) -> State:
        n = state.pipeline_state + 1
        obs = jnp.concatenate([n[None].astype(jnp.float32), jnp.asarray(action, jnp.float32)])
        done = jnp.zeros(()) if self._terminate_at is None else (n >= self._terminate_at).astype(jnp.float32)
        return state.replace(pipeline_state=n, obs=obs, reward=n.astype(jnp.float32), done=done)


class PointEnv(ToyEnv):
    """A point in the plane steered to a random goal; a fast learning benchmark.

    Observation ``[x, y, goal_x, goal_y]``; action: velocity in ``[-1, 1]^2``
    (moves at most ``speed`` per step); reward ``-|position - goal|`` per step.
    It never terminates: use a time limit. A random policy scores about
    ``-1.2`` per step, one that drives straight to the goal about ``-0.2``.
    """

    _obs_size, _action_size = 4, 2

    def __init__(self, speed: float = 0.1):
        self._speed = speed

    def reset(self, rng: jax.Array) -> State:
        pos_key, goal_key = jax.random.split(rng)
        pos = jax.random.uniform(pos_key, (2,), minval=-1.0, maxval=1.0)
        goal = jax.random.uniform(goal_key, (2,), minval=-1.0, maxval=1.0)
        obs = jnp.concatenate([pos, goal])
        return State(pipeline_state=obs, obs=obs, reward=jnp.zeros(()), done=jnp.zeros(()))

    def step(self, state: State, action: jax.Array) -> State:
        pos, goal = state.pipeline_state[:2], state.pipeline_state[2:]
        pos = jnp.clip(pos + self._speed * jnp.clip(action, -1.0, 1.0), -1.5, 1.5)
        obs = jnp.concatenate([pos, goal])
        reward = -jnp.linalg.norm(pos - goal)
        return state.replace(pipeline_state=obs, obs=obs, reward=reward)
