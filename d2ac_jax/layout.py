"""CPU-sized run layouts: what a run on a CPU trains when the user did not say.

The configs in ``configs/`` carry a GPU layout of the official runs (for
hopper 256 envs x 13 updates per vector step, 2e7 env steps): days on two
CPU cores. On a CPU, :func:`fit_platform` replaces the layout keys the user
did not set (by flag, ``--set`` or their own ``--config`` file) with a CPU
layout, and says so in one line. The algorithm's hyperparameters (networks,
learning rates, batch, warm-up, delays) stay as they are; so does the number
of env steps per gradient update, the config's replay ratio, rounded to whole
updates per vector step.

A config whose layout already fits a CPU (at most ``CPU_MAX_ENVS`` envs and
``CPU_MAX_TOTAL_STEPS`` env steps, e.g. ``configs/pendulum.yaml`` or
``configs/quickstart.yaml``) is left alone, as is every config on a GPU/TPU.
"""

from __future__ import annotations

import math
import os
from typing import Collection

__all__ = ["LAYOUT_KEYS", "CPU_NUM_ENVS", "CPU_TOTAL_STEPS", "current_platform", "cpu_layout", "fit_platform",
           "user_keys"]

# The keys a layout decides: how the run is spread over envs and chunks, how long it is
# and how often it evaluates and saves. buffer_size only follows total_steps (see cpu_layout).
LAYOUT_KEYS = ("num_envs", "updates_per_step", "total_steps", "log_every", "eval_every", "checkpoint_every")
# Few envs: on a CPU every env costs its share of a vector step (there is no idle width to fill as
# on a GPU), and 16 keep the batches drawn from more than a handful of episodes.
CPU_NUM_ENVS = 16
# Env steps per seed: a run that ends, not one that converges (the official runs take 2e7); at
# the official ratio of ~20 env steps per update it is ~5,600 updates. configs/pendulum.yaml is
# the CPU task that learns in that kind of time.
CPU_TOTAL_STEPS = 100_000
CPU_CHUNKS, CPU_EVALS, CPU_CHECKPOINTS = 20, 10, 2  # per run: progress lines, evaluations, checkpoints
# Above either, a layout is taken for a GPU one (the MuJoCo configs: 256 envs, 2e7 steps).
CPU_MAX_ENVS = 256
CPU_MAX_TOTAL_STEPS = 2_000_000


def current_platform() -> str:
    """``cpu``, ``gpu``, ``tpu``...: ``JAX_PLATFORMS``' first entry if set, else JAX's first device's."""
    names = [p.strip() for p in os.environ.get("JAX_PLATFORMS", "").split(",") if p.strip()]
    if names:
        # jax names its CUDA/ROCm devices' platform "gpu".
        return "gpu" if names[0] in ("cuda", "rocm") else names[0]
    import jax

    return jax.devices()[0].platform


def user_keys(flags: Collection[str], overrides: list[str], config_path: str | None) -> set[str]:
    """The config keys the user chose: by flag (``flags``), ``--set key=value`` or their ``--config`` file.

    The repo's default ``configs/<env>.yaml`` is not the user's choice and is
    not passed here.
    """
    keys = set(flags) | {item.partition("=")[0].strip() for item in overrides}
    if config_path:
        from d2ac_jax.config import _yaml_load

        try:
            with open(config_path) as f:
                values = _yaml_load(f) or {}
        except OSError:
            values = {}  # load_yaml has already reported an unreadable file
        if isinstance(values, dict):
            keys |= set(values)
    return keys


def _round_up(x: float, multiple: int) -> int:
    return max(multiple, multiple * math.ceil(x / multiple))


def cpu_layout(cfg, chosen: Collection[str] = (), base=None) -> dict:
    """The CPU layout for ``cfg``: ``{key: value}`` for the keys of ``LAYOUT_KEYS`` not in ``chosen``.

    ``num_envs`` 16; ``updates_per_step`` keeps the config's env steps per
    update (``num_envs / updates_per_step``, 19.7 for the configs' 256 x 13)
    at the new ``num_envs``, at least one; ``total_steps`` 1e5 env steps per
    seed (``base``: the config file's own config, before flags and
    ``--set``, whose ratio it keeps; default ``cfg``); ``log_every`` a 20th of it (whole vector steps), ``eval_every`` a
    10th, ``checkpoint_every`` a half. Keys in ``chosen`` keep their values and
    the others follow them (e.g. ``--num-envs 64`` gets 3 updates per step).
    Also ``buffer_size``, when the user did not set it and it is larger than
    the whole run: capped at the run's length, which changes no sample (a
    buffer that never fills samples the same rows) but keeps 8 seeds of
    1e6-row buffers out of a laptop's memory.
    """
    chosen = set(chosen)
    out = {}
    num_envs = cfg.num_envs if "num_envs" in chosen else CPU_NUM_ENVS
    if "num_envs" not in chosen:
        out["num_envs"] = num_envs
    if "updates_per_step" not in chosen:
        ref = base or cfg
        env_steps_per_update = ref.num_envs / ref.updates_per_step
        out["updates_per_step"] = max(1, round(num_envs / env_steps_per_update))
    total = cfg.total_steps if "total_steps" in chosen else CPU_TOTAL_STEPS
    if "total_steps" not in chosen:
        out["total_steps"] = total
    log_every = cfg.log_every if "log_every" in chosen else _round_up(total / CPU_CHUNKS, num_envs)
    if "log_every" not in chosen:
        out["log_every"] = log_every
    if "eval_every" not in chosen:
        out["eval_every"] = _round_up(total / CPU_EVALS, log_every)
    if "checkpoint_every" not in chosen:
        out["checkpoint_every"] = _round_up(total / CPU_CHECKPOINTS, log_every)
    # Total steps round up to whole chunks (train.Schedule): one more chunk bounds the run.
    longest = _round_up(total + log_every, num_envs)
    if "buffer_size" not in chosen and cfg.buffer_size > longest:
        out["buffer_size"] = longest
    return out


def _fits_cpu(cfg) -> bool:
    return cfg.num_envs <= CPU_MAX_ENVS and cfg.total_steps <= CPU_MAX_TOTAL_STEPS


def fit_platform(cfg, chosen: Collection[str], platform: str | None = None, base=None, source: str = "the config's"):
    """``(config, message)``: ``cfg`` with a CPU layout where the run is on a CPU and its layout is a GPU one.

    Args:
      cfg: the resolved ``TrainConfig`` (config file, flags and ``--set`` applied).
      chosen: the keys the user set (:func:`user_keys`); they always win.
      platform: the devices' platform (default :func:`current_platform`).
      base: the config file's config before flags and ``--set`` (default
        ``cfg``): what the message reports, and the env steps per update kept.
      source: whose layout ``base`` is, as the message names it ("the config's", or "the
        default" where no config file was read).

    Returns the config unchanged and ``None`` on a non-CPU platform, when
    the config file's layout (``base``) already fits a CPU, or when the user chose every layout
    key; else the config with :func:`cpu_layout` applied and a one-line
    ``note:`` saying what changed and why.
    """
    platform = platform or current_platform()
    base = base or cfg
    if platform != "cpu" or _fits_cpu(base):
        return cfg, None
    changes = cpu_layout(cfg, chosen, base)
    changes = {k: v for k, v in changes.items() if getattr(cfg, k) != v}
    if not changes:
        return cfg, None
    new = cfg.replace(**changes)
    # Say which limit the layout is over: the defaults (20 envs) are long for a CPU, not GPU-wide.
    wide, long = base.num_envs > CPU_MAX_ENVS, base.total_steps > CPU_MAX_TOTAL_STEPS
    sized = "GPU-sized" if wide else "too long for a CPU"
    why = ([f"{base.num_envs} envs x {base.updates_per_step} updates per vector step, over {CPU_MAX_ENVS} envs"]
           if wide else []) + ([f"{base.total_steps:,} env steps per seed, over {CPU_MAX_TOTAL_STEPS:,}"]
                               if long else [])
    ratio = new.num_envs / new.updates_per_step
    chose = ", ".join(f"{k}={v:,}" for k, v in changes.items())
    message = (f"note: the devices are CPUs and {source} layout is {sized} ({'; '.join(why)}), so this run takes "
               f"a CPU layout: {chose} ({ratio:.3g} env steps per update; networks, learning rates and batch "
               f"unchanged); set any of these keys by flag, --set or --config to choose it yourself")
    return new, message
