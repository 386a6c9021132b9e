"""Delayed environments: the delay wrapper, toy envs and the training factory."""

from d2ac_jax.envs.delayed import DelayedEnv, DelayedState, DelayQueues
from d2ac_jax.envs.registry import ENV_NAMES, make_env, make_inner_env
from d2ac_jax.envs.toy import CounterEnv, PointEnv
from d2ac_jax.envs.training import AutoResetState, TrainingEnv

__all__ = [
    "DelayedEnv", "DelayedState", "DelayQueues", "ENV_NAMES", "make_env", "make_inner_env",
    "CounterEnv", "PointEnv", "AutoResetState", "TrainingEnv",
]
