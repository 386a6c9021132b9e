"""Delayed environments: the delay wrapper, toy envs and the training factory."""

import contextlib as _contextlib
import io as _io
import sys as _sys

# mujoco.mjx prints "Failed to import warp" / "mujoco_warp" (an optional backend we do not
# use) on stdout when first imported. Those two lines read like a broken install, so they are
# dropped; anything else it prints goes to stderr, keeping stdout for our own output
# (e.g. `train --dry-run` YAML).
_printed = _io.StringIO()
with _contextlib.redirect_stdout(_printed):
    import brax.envs  # noqa: F401
for _line in _printed.getvalue().splitlines():
    if not (_line.startswith("Failed to import") and "warp" in _line):
        print(_line, file=_sys.stderr)

from d2ac_jax.envs.delayed import DelayedEnv, DelayedState, DelayQueues
from d2ac_jax.envs.registry import ENV_NAMES, make_env, make_inner_env
from d2ac_jax.envs.toy import CounterEnv, PointEnv
from d2ac_jax.envs.training import AutoResetState, TrainingEnv

__all__ = [
    "DelayedEnv", "DelayedState", "DelayQueues", "ENV_NAMES", "make_env", "make_inner_env",
    "CounterEnv", "PointEnv", "AutoResetState", "TrainingEnv",
]
