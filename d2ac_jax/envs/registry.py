"""Environment names and the factory :func:`make_env`."""

from __future__ import annotations

from typing import Callable

from brax import envs as brax_envs
from brax.envs.base import Env
from brax.envs.wrappers.training import EpisodeWrapper

from d2ac_jax.envs.delayed import DelayedEnv
from d2ac_jax.envs.pendulum import PendulumEnv
from d2ac_jax.envs.toy import CounterEnv, PointEnv
from d2ac_jax.envs.training import TrainingEnv

__all__ = ["ENV_NAMES", "make_env", "make_inner_env"]

MUJOCO_ENVS = ("hopper", "walker2d", "ant", "humanoid", "reacher", "halfcheetah")
# Pure-JAX envs without a brax System (render draws pendulum by posing a model, see its view());
# pendulum is the classic-control swing-up that learns on a 2-core CPU (the CPU sweep's example).
TOY_ENVS: dict[str, Callable[[], Env]] = {"counter": CounterEnv, "point": PointEnv, "pendulum": PendulumEnv}
ENV_NAMES = MUJOCO_ENVS + tuple(TOY_ENVS)
BACKENDS = ("mjx", "generalized", "positional", "spring")


def make_inner_env(name: str, episode_length: int = 1000, backend: str = "mjx") -> Env:
    """The undelayed env with a time limit (brax ``EpisodeWrapper``)."""
    if name not in ENV_NAMES:
        raise ValueError(f"unknown env {name!r}; choose one of {', '.join(ENV_NAMES)}")
    if not isinstance(episode_length, int) or episode_length < 1:
        raise ValueError(f"episode_length must be a positive integer, got {episode_length!r}")
    if name in TOY_ENVS:
        env = TOY_ENVS[name]()
    else:
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
        env = brax_envs.get_environment(name, backend=backend)
    return EpisodeWrapper(env, episode_length=episode_length, action_repeat=1)


def make_env(name: str, obs_delay="none", action_delay="none", episode_length: int = 1000,
             backend: str = "mjx", num_envs: int = 1, max_obs_delay: int | None = None,
             max_action_delay: int | None = None) -> TrainingEnv:
    """A batched, auto-resetting delayed training env.

    Args:
      name: one of ``hopper, walker2d, ant, humanoid, reacher, halfcheetah``
        (MuJoCo through brax), the toy envs ``counter, point`` or the
        classic-control ``pendulum`` swing-up (pure JAX).
      obs_delay, action_delay: delay specs (see :func:`d2ac_jax.delays.get`).
      episode_length: time limit in env steps; its truncation travels with the
        observation like termination.
      backend: brax physics backend; ``mjx`` (brax's own default is ``generalized``).
      num_envs: parallel copies; ``reset(key)`` returns ``[num_envs, ...]`` states.
      max_obs_delay, max_action_delay: ring sizes for running other delays in
        the same program (see :class:`~d2ac_jax.envs.DelayedEnv`).
    """
    inner = make_inner_env(name, episode_length=episode_length, backend=backend)
    return TrainingEnv(DelayedEnv(inner, obs_delay=obs_delay, action_delay=action_delay,
                                  max_obs_delay=max_obs_delay, max_action_delay=max_action_delay), num_envs)
