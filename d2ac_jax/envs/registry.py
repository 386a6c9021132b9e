"""Environment names and the factory :func:`make_env`.

An env is named by a built-in name (``ENV_NAMES``) or by a factory spec, ``FILE.py:FACTORY``
(a Python file, relative to the working directory) or ``package.module:FACTORY`` (an
importable module), where ``FACTORY()`` returns a ``brax.envs.Env`` with positive integer
``observation_size`` and ``action_size`` (MJX or pure JAX). Every consumer (the trainer,
``render``, the experiments) builds its env here, so a factory spec works wherever a name does.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import operator
import os
import sys
from typing import Callable

from brax import envs as brax_envs
from brax.envs.base import Env
from brax.envs.wrappers.training import EpisodeWrapper

from d2ac_jax.config import ConfigError
from d2ac_jax.envs.delayed import DelayedEnv
from d2ac_jax.envs.pendulum import PendulumEnv
from d2ac_jax.envs.toy import CounterEnv, PointEnv
from d2ac_jax.envs.training import TrainingEnv

__all__ = ["ENV_NAMES", "EnvSpecError", "check_env_name", "is_factory_spec", "absolute_env_spec", "env_label",
           "load_env", "renderable", "make_env", "make_inner_env"]

MUJOCO_ENVS = ("hopper", "walker2d", "ant", "humanoid", "reacher", "halfcheetah")
# Pure-JAX envs without a brax System (render draws pendulum by posing a model, see its view());
# pendulum is the classic-control swing-up that learns on a 2-core CPU (the CPU sweep's example).
TOY_ENVS: dict[str, Callable[[], Env]] = {"counter": CounterEnv, "point": PointEnv, "pendulum": PendulumEnv}
ENV_NAMES = MUJOCO_ENVS + tuple(TOY_ENVS)
BACKENDS = ("mjx", "generalized", "positional", "spring")
SPEC_FORMS = "FILE.py:FACTORY or package.module:FACTORY"


class EnvSpecError(ConfigError):
    """An env name or factory spec that cannot give an env; its message is one line.

    A ConfigError (the config's ``env`` key), so every command line that reports bad config
    in one ``error:`` line (train, render) reports this one too.
    """


def is_factory_spec(name: str) -> bool:
    """Whether ``name`` names a factory (``target:factory``) rather than a built-in env."""
    return isinstance(name, str) and ":" in name


def _split(spec: str) -> tuple[str, str, bool]:
    """``(target, factory, is_file)`` of a factory spec; the last ``:`` splits (a path may hold one)."""
    target, _, factory = spec.strip().rpartition(":")
    is_file = target.endswith(".py") or "/" in target or os.sep in target
    return target, factory, is_file


def check_env_name(name: str) -> None:
    """Checks the form of an env name (built-in, or a factory spec) without importing anything.

    Raises EnvSpecError. Loading the factory is :func:`load_env`'s (the command line calls it
    before anything compiles).
    """
    if not is_factory_spec(name):
        if name not in ENV_NAMES:
            raise EnvSpecError(f"unknown env {name!r}; choose one of {', '.join(ENV_NAMES)}, or give {SPEC_FORMS}")
        return
    target, factory, is_file = _split(name)
    if not target or not factory.isidentifier():
        raise EnvSpecError(f"bad env spec {name!r}: expected {SPEC_FORMS} (FACTORY a Python name)")
    if not is_file and not all(part.isidentifier() for part in target.split(".")):
        raise EnvSpecError(f"bad env spec {name!r}: {target!r} is neither a .py file nor a dotted module name")


def absolute_env_spec(name: str) -> str:
    """``name`` with a factory file's path made absolute (from the working directory); others unchanged.

    The run records this form in ``config.yaml``, so ``--resume`` and ``render`` find the file
    from any directory.
    """
    if not is_factory_spec(name):
        return name
    target, factory, is_file = _split(name)
    return f"{os.path.abspath(os.path.expanduser(target))}:{factory}" if is_file else name.strip()


def env_label(name: str) -> str:
    """A short, path-safe name for run directories: the built-in name, or ``<file or module>-<factory>``."""
    if not is_factory_spec(name):
        return name
    target, factory, is_file = _split(name)
    stem = os.path.splitext(os.path.basename(target))[0] if is_file else target.rpartition(".")[2]
    return f"{stem}-{factory}"


def _import_target(target: str, is_file: bool):
    if not is_file:
        return importlib.import_module(target)
    path = os.path.abspath(os.path.expanduser(target))
    if not os.path.isfile(path):
        raise EnvSpecError(f"no such file {target!r}" + (f" ({path})" if path != target else ""))
    # One module per file, under a name no other import takes: a second load of the same run's
    # file (resume, render) finds it in sys.modules as Python would a module.
    name = "d2ac_user_env_" + hashlib.sha1(path.encode()).hexdigest()[:12]
    if name in sys.modules:
        return sys.modules[name]
    module_spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module  # before running it, as an import does (dataclasses look themselves up)
    try:
        module_spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def _positive_size(env: Env, key: str, where: str) -> int:
    try:
        value = getattr(env, key)
    except Exception as e:  # a property that raises counts as missing, with its reason
        raise EnvSpecError(f"{where}: the env's {key} is missing ({type(e).__name__}: {e})") from None
    if value is None:
        raise EnvSpecError(f"{where}: the env's {key} is missing (None)")
    try:
        n = operator.index(value)  # int, or a NumPy/JAX integer scalar; not a float
    except TypeError:
        n = None
    if isinstance(value, bool) or n is None or n < 1:
        raise EnvSpecError(f"{where}: the env's {key} must be a positive integer, got {value!r}")
    return n


@functools.lru_cache(maxsize=None)
def load_env(name: str) -> Env:
    """The undelayed env the factory spec ``name`` builds, checked.

    Checks: the file or module imports, has a callable ``FACTORY``, which returns a
    ``brax.envs.Env`` whose ``observation_size`` and ``action_size`` are positive integers.
    Raises EnvSpecError in one line. The env is built once per spec and process (an MJX
    model takes seconds to build; an Env holds no episode state), so the check and the
    training share it.
    """
    check_env_name(name)
    if not is_factory_spec(name):
        raise EnvSpecError(f"{name!r} is a built-in env, not a factory spec; make_inner_env builds it")
    target, factory_name, is_file = _split(name)
    where = f"env {name}"
    try:
        module = _import_target(target, is_file)
    except EnvSpecError as e:
        raise EnvSpecError(f"{where}: {e}") from None
    except Exception as e:
        kind = "file" if is_file else "module"
        raise EnvSpecError(f"{where}: importing the {kind} {target!r} failed: {type(e).__name__}: {e}") from None
    factory = getattr(module, factory_name, None)
    if factory is None:
        raise EnvSpecError(f"{where}: {target} has no {factory_name!r}")
    if not callable(factory):
        raise EnvSpecError(f"{where}: {factory_name} in {target} is not a function (it is {type(factory).__name__} "
                           f"{factory!r})")
    try:
        env = factory()
    except Exception as e:
        raise EnvSpecError(f"{where}: {factory_name}() raised {type(e).__name__}: {e}") from None
    if not isinstance(env, Env):
        raise EnvSpecError(f"{where}: {factory_name}() returned {type(env).__name__}, not a brax.envs.Env "
                           "(subclass brax.envs.base.Env, or PipelineEnv for MJX)")
    for key in ("observation_size", "action_size"):
        _positive_size(env, key, where)
    return env


def renderable(name: str) -> bool:
    """Whether brax's viewer can draw the env: a brax System (``env.sys``) or its own ``view()`` pose."""
    if name in MUJOCO_ENVS:
        return True
    if name in TOY_ENVS:
        return hasattr(TOY_ENVS[name], "view")
    env = load_env(name)
    return hasattr(env, "view") or hasattr(env, "sys")


def make_inner_env(name: str, episode_length: int = 1000, backend: str = "mjx") -> Env:
    """The undelayed env with a time limit (brax ``EpisodeWrapper``).

    ``backend`` picks the physics of the built-in MuJoCo envs; a factory's env is what it
    returns, so ``backend`` does not apply to it.
    """
    if not is_factory_spec(name) and name not in ENV_NAMES:
        raise ValueError(f"unknown env {name!r}; choose one of {', '.join(ENV_NAMES)}, or give {SPEC_FORMS}")
    if not isinstance(episode_length, int) or episode_length < 1:
        raise ValueError(f"episode_length must be a positive integer, got {episode_length!r}")
    if is_factory_spec(name):
        env = load_env(name)
    elif name in TOY_ENVS:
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
        (MuJoCo through brax), the toy envs ``counter, point``, the
        classic-control ``pendulum`` swing-up (pure JAX), or a factory spec
        ``FILE.py:FACTORY`` / ``package.module:FACTORY`` (see the module docstring).
      obs_delay, action_delay: delay specs (see :func:`d2ac_jax.delays.get`).
      episode_length: time limit in env steps; its truncation travels with the
        observation like termination.
      backend: brax physics backend of the built-in MuJoCo envs; ``mjx`` (brax's own default is ``generalized``).
      num_envs: parallel copies; ``reset(key)`` returns ``[num_envs, ...]`` states.
      max_obs_delay, max_action_delay: ring sizes for running other delays in
        the same program (see :class:`~d2ac_jax.envs.DelayedEnv`).
    """
    inner = make_inner_env(name, episode_length=episode_length, backend=backend)
    return TrainingEnv(DelayedEnv(inner, obs_delay=obs_delay, action_delay=action_delay,
                                  max_obs_delay=max_obs_delay, max_action_delay=max_action_delay), num_envs)
