"""Delayed environments: the delay wrapper, toy envs and the training factory."""

import contextlib as _contextlib
import sys as _sys

# mujoco.mjx prints "Failed to import warp" (an optional backend) on stdout when
# first imported; keep stdout for our own output (e.g. `train --dry-run` YAML).
with _contextlib.redirect_stdout(_sys.stderr):
    import brax.envs  # noqa: F401

from d2ac_jax.envs.delayed import DelayedEnv, DelayedState, DelayQueues
from d2ac_jax.envs.registry import ENV_NAMES, make_env, make_inner_env
from d2ac_jax.envs.toy import CounterEnv, PointEnv
from d2ac_jax.envs.training import AutoResetState, TrainingEnv

__all__ = [
    "DelayedEnv", "DelayedState", "DelayQueues", "ENV_NAMES", "make_env", "make_inner_env",
    "CounterEnv", "PointEnv", "AutoResetState", "TrainingEnv",
]
