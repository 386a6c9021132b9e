"""Typed, frozen configuration: algorithm presets, the learner and the trainer.

``TrainConfig`` is what a run is made of (YAML files in ``configs/`` and
``--set key=value`` overrides feed it); ``AgentConfig`` is the part the
learner needs, with the env's sizes filled in. Both are validated when built,
before anything compiles, with errors that name the key.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, Mapping

from d2ac_jax import delays as delays_lib

__all__ = ["ALGORITHMS", "AlgorithmSpec", "LearnerConfig", "AgentConfig", "TrainConfig", "ConfigError", "from_dict",
           "load_yaml", "load_run_config", "apply_overrides"]


class ConfigError(ValueError):
    """A configuration value is unknown, of the wrong type or impossible."""


@dataclasses.dataclass(frozen=True)
class AlgorithmSpec:
    """Switches that make one code path into each algorithm."""

    distributional: bool  # Gaussian return critic (DSAC-v1 loss) vs expected value (MSE)
    sdr: bool  # delay-weighted multi-step target vs one-step
    num_critics: int  # 2 = clipped double-Q (SAC); 1 for the distributional critic
    target_policy: bool  # next actions from a Polyak-averaged policy (DSAC) or the live one (SAC)
    # Past actions appended to the delayed observation of the actor / critic input:
    # "none", "max" (the max total delay M) or "mean" (the mean total delay, rounded).
    actor_history: str = "none"
    critic_history: str = "none"
    # BPQL's time-aligned critic: Q(o_{t+d}, a_t) with d the actor's history length, so the
    # critic sees each action with the observation of the state it was applied in.
    aligned_critic: bool = False


ALGORITHMS: dict[str, AlgorithmSpec] = {
    "d2ac": AlgorithmSpec(distributional=True, sdr=True, num_critics=1, target_policy=True),
    "dsac": AlgorithmSpec(distributional=True, sdr=False, num_critics=1, target_policy=True),
    "sac": AlgorithmSpec(distributional=False, sdr=False, num_critics=2, target_policy=False),
    "sac_sdr": AlgorithmSpec(distributional=False, sdr=True, num_critics=2, target_policy=False),
    # State Augmentation-MLP with the max delay known: SAC on (delayed obs, last M actions sent).
    "sac_aug": AlgorithmSpec(distributional=False, sdr=False, num_critics=2, target_policy=False,
                             actor_history="max", critic_history="max"),
    # BPQL: actor on the augmented state (mean delay rounded), critic projected onto the
    # delayed observation and action alone.
    "bpql": AlgorithmSpec(distributional=False, sdr=False, num_critics=2, target_policy=False,
                          actor_history="mean", critic_history="none", aligned_critic=True),
}


TARGET_DTYPES = ("float32", "bfloat16")
# Where the SDR target's mixture weights come from (sdr.py): the delay's pmf as the paper
# ("send"), the law of the row at which a_t's consequence arrives ("arrival"), or that row
# itself, read from time-stamped observations after the fact ("hindsight").
SDR_LAWS = ("send", "arrival", "hindsight")
# A window whose action's consequence cannot arrive before the episode ends: target on k = 0
# ("fallback", the official code) or left out of the critic loss ("drop", as BPQL's windows).
SDR_UNAPPLIED = ("fallback", "drop")
# What each k-step target sums: the single reward r_{t+k} with gamma^k (the official code), or
# the rewards of rows t..t+k with the bootstrap at o_{t+k+1} ("nstep", the delayed env's return),
# or a_t's own rewards, read from the time-stamped log, with the bootstrap one step later
# ("credit": no mixture; sdr.credit_target).
SDR_RETURNS = ("single", "nstep", "credit")
# What the actor and critic see: the delayed observation alone (the paper), or with the actions
# sent that it does not reflect yet ("in_flight", zero-padded to the max total delay, and a mask).
SDR_INPUTS = ("obs", "in_flight")
# Which state the critic scores a_t in: the delayed one the agent saw (the paper), or ("acted")
# the state a_t acted in, read in hindsight from the log of arrivals (with the credit return).
CRITIC_OBS = ("delayed", "acted")
# The paper's (and the official code's) SDR target and inputs, by key.
PAPER_SDR = {"sdr_law": "send", "sdr_unapplied": "fallback", "sdr_return": "single", "sdr_input": "obs",
             "critic_obs": "delayed"}
# The critic's and policy's learning rates over a run: fixed (the official code), or falling
# linearly to 0 at the run's last update ("linear"); the temperature's stays fixed.
LR_SCHEDULES = ("constant", "linear")


def history_lengths(spec: AlgorithmSpec, total_delay: delays_lib.DelayDistribution,
                    sdr_input: str = "obs") -> tuple[int, int]:
    """(actor, critic) numbers of past actions in the inputs of ``spec`` under ``total_delay``.

    An SDR algorithm with ``sdr_input: in_flight`` reads the max total delay's worth (the
    in-flight ones among them).
    """
    lengths = {"none": 0, "max": total_delay.max_delay, "mean": int(round(total_delay.mean))}
    if spec.sdr and sdr_input == "in_flight":
        return lengths["max"], lengths["max"]
    return lengths[spec.actor_history], lengths[spec.critic_history]


@dataclasses.dataclass(frozen=True, kw_only=True)
class LearnerConfig:
    """Learner hyperparameters, shared by :class:`AgentConfig` and :class:`TrainConfig`.

    Defaults are the official D2AC ones but the SDR target's law (``hindsight``; the paper's target
    and inputs are ``PAPER_SDR``); :class:`TrainConfig` also shows the networks the in-flight actions.
    """

    algo: str = "d2ac"
    hidden: tuple[int, ...] = (256, 256, 256)
    activation: str = "gelu"
    critic_lr: float = 1e-4
    policy_lr: float = 1e-4
    alpha_lr: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005
    init_log_alpha: float = 1.0
    target_entropy: float | None = None  # None -> -action_size
    policy_delay: int = 2  # policy, alpha and targets update every n-th critic step
    td_bound: float = 1.0
    loss_stabiliser: float = 0.1
    target_noise_clip: float = 3.0
    # Compute dtype of the target pass (next actions and target critic on the next observations
    # the target reads: one row per window under hindsight, every row under send/arrival):
    # "float32", or "bfloat16" to halve its activation traffic. A speed knob that changes the
    # targets' rounding (about 3 significant digits); parameters stay float32.
    target_dtype: str = "float32"
    # hindsight, not the paper's send: 2950 against 1431 on hopper under the uniform delay at 1e6
    # updates (4096 x 204, the observation alone; docs/SDR_LAW.md)
    sdr_law: str = "hindsight"
    sdr_unapplied: str = "fallback"
    sdr_return: str = "single"
    sdr_input: str = "obs"
    critic_obs: str = "delayed"
    lr_schedule: str = "constant"
    # Networks see observations centred and scaled by the run's running statistics (as brax's SAC
    # and FastTD3; d2ac_jax/normalization.py); off, as the official code.
    obs_norm: bool = False

    def _validate_learner(self):
        if self.algo not in ALGORITHMS:
            raise ConfigError(f"algo: unknown algorithm {self.algo!r}; choose one of {', '.join(ALGORITHMS)}")
        from d2ac_jax.networks import ACTIVATIONS

        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"activation: unknown {self.activation!r}; choose one of {', '.join(ACTIVATIONS)}")
        if self.target_dtype not in TARGET_DTYPES:
            raise ConfigError(f"target_dtype: unknown {self.target_dtype!r}; choose one of {', '.join(TARGET_DTYPES)}")
        if self.sdr_law not in SDR_LAWS:
            raise ConfigError(f"sdr_law: unknown {self.sdr_law!r}; choose one of {', '.join(SDR_LAWS)}")
        if self.sdr_unapplied not in SDR_UNAPPLIED:
            raise ConfigError(f"sdr_unapplied: unknown {self.sdr_unapplied!r}; "
                              f"choose one of {', '.join(SDR_UNAPPLIED)}")
        if self.sdr_return not in SDR_RETURNS:
            raise ConfigError(f"sdr_return: unknown {self.sdr_return!r}; choose one of {', '.join(SDR_RETURNS)}")
        if self.sdr_input not in SDR_INPUTS:
            raise ConfigError(f"sdr_input: unknown {self.sdr_input!r}; choose one of {', '.join(SDR_INPUTS)}")
        if self.critic_obs not in CRITIC_OBS:
            raise ConfigError(f"critic_obs: unknown {self.critic_obs!r}; choose one of {', '.join(CRITIC_OBS)}")
        if self.critic_obs == "acted" and self.sdr_return != "credit":
            raise ConfigError(f"critic_obs: acted scores a_t in the state it acted in, whose target is the "
                              f"credit return; set sdr_return: credit (got {self.sdr_return})")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ConfigError(f"lr_schedule: unknown {self.lr_schedule!r}; choose one of {', '.join(LR_SCHEDULES)}")
        # Inert for algorithms without SDR: the fields' defaults, and the paper's target that
        # their config.yaml files record (so they still load if the default law changes).
        # sdr_input is left out: either input is a default (the learner's, the trainer's).
        keys = [k for k in PAPER_SDR if k != "sdr_input"]
        inert = {tuple(LearnerConfig.__dataclass_fields__[k].default for k in keys), tuple(PAPER_SDR[k] for k in keys)}
        if not ALGORITHMS[self.algo].sdr and tuple(getattr(self, k) for k in keys) not in inert:
            with_sdr = ", ".join(name for name, spec in ALGORITHMS.items() if spec.sdr)
            raise ConfigError(f"{'/'.join(keys)}: {self.algo} has no SDR target; "
                              f"they apply to {with_sdr}")
        _positive(self, "critic_lr", "policy_lr", "alpha_lr", "policy_delay", "td_bound", "target_noise_clip")
        _non_negative(self, "loss_stabiliser")
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ConfigError(f"hidden: layer widths must be positive integers, got {self.hidden}")
        if not 0.0 <= self.gamma < 1.0:
            raise ConfigError(f"gamma: must be in [0, 1), got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ConfigError(f"tau: must be in (0, 1], got {self.tau}")


LEARNER_KEYS = tuple(f.name for f in dataclasses.fields(LearnerConfig))


@dataclasses.dataclass(frozen=True, kw_only=True)
class AgentConfig(LearnerConfig):
    """The learner with the env's sizes filled in."""

    obs_size: int
    action_size: int
    history_size: int = 0  # M: past actions the batches carry (``history`` [..., M, action_size])
    actor_history: int = 0  # how many of the newest of them the policy sees
    critic_history: int = 0  # how many the critic sees
    schedule_updates: int = 0  # critic updates the learning-rate schedule spans (the run's); 0: none known

    def __post_init__(self):
        _check_fields(self)
        self._validate_learner()
        _positive(self, "obs_size", "action_size")
        _non_negative(self, "schedule_updates")
        if self.lr_schedule != "constant" and self.schedule_updates < 1:
            raise ConfigError(f"lr_schedule: {self.lr_schedule} needs the run's update count (schedule_updates)")
        for key in ("actor_history", "critic_history"):
            if not 0 <= getattr(self, key) <= self.history_size:
                raise ConfigError(f"{key}: must be in [0, history_size={self.history_size}], got {getattr(self, key)}")

    @property
    def spec(self) -> AlgorithmSpec:
        return ALGORITHMS[self.algo]

    @property
    def entropy_target(self) -> float:
        return -float(self.action_size) if self.target_entropy is None else float(self.target_entropy)

    @property
    def reads_action_lag(self) -> bool:
        """Whether the learner reads each row's ``action_lag`` (SDR ``hindsight``, and ``in_flight``
        inputs for the next observation): the buffer keeps it."""
        return self.spec.sdr and (self.sdr_law == "hindsight" or self.in_flight_input)

    @property
    def in_flight_input(self) -> bool:
        """Whether the networks see the in-flight actions (``sdr_input: in_flight``): the buffer keeps each row's count."""
        return self.spec.sdr and self.sdr_input == "in_flight"

    @property
    def true_critic(self) -> bool:
        """Whether the critic scores actions in the true states (``critic_obs: acted``): the buffer keeps them."""
        return self.spec.sdr and self.critic_obs == "acted"

    @property
    def credits_rewards(self) -> bool:
        """Whether the target reads each row's inner step (``sdr_return: credit``): the buffer keeps it."""
        return self.spec.sdr and self.sdr_return == "credit"


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrainConfig(LearnerConfig):
    """A training run. Step counts are environment steps (transitions) unless named otherwise."""

    env: str = "hopper"
    obs_delay: str = "none"
    action_delay: str = "none"
    # Observation delay specs trained side by side in one program (each with action_delay);
    # empty: obs_delay alone. Runs are delay settings x seeds.
    delay_sweep: tuple[str, ...] = ()
    episode_length: int = 1000
    backend: str = "mjx"
    num_envs: int = 20
    updates_per_step: int = 1  # gradient updates per vector step (num_envs env steps)
    # lax.scan unroll factor of the update loop: a speed knob only, the updates are the same
    update_unroll: int = 1
    total_steps: int = 20_000_000
    buffer_size: int = 1_000_000
    batch_size: int = 256
    warmup_steps: int = 10_000
    # (the learner's keys come from LearnerConfig, but the trainer's input:) the actions in flight
    # beside the delayed observation, which makes it Markov under a constant delay: on hopper at
    # 2.04e5 updates (4096 x 204) 1876.3 against the observation alone's 789.4 under constant 5
    # (docs/SDR_LAW.md).
    # AgentConfig keeps "obs": an embedding caller supplies the history it needs.
    sdr_input: str = "in_flight"
    # product
    seed: int = 0
    num_seeds: int = 1
    eval_every: int = 50_000
    eval_episodes: int = 10
    eval_undelayed: bool = False
    # Evaluation episodes step with the training envs, in their physics call (evaluation.py):
    # True, False, or None = on unless the device is a CPU (where every env costs its share).
    eval_alongside: bool | None = None
    # How many evaluations may ride along at once; None: as many as can overlap (the longest
    # episode over the interval between evaluations, in chunks), at most 16. When all are busy,
    # the oldest is stepped alone to its end before the next starts.
    eval_slots: int | None = None
    checkpoint_every: int = 500_000
    keep_checkpoints: int = 3
    log_every: int = 10_000

    def __post_init__(self):
        _check_fields(self)
        from d2ac_jax.envs.registry import BACKENDS, EnvSpecError, check_env_name

        try:  # a built-in name or a factory spec (FILE.py:FACTORY); the factory loads at the CLI, once
            check_env_name(self.env)
        except EnvSpecError as e:
            raise ConfigError(f"env: {e}") from None
        if self.backend not in BACKENDS:
            raise ConfigError(f"backend: unknown backend {self.backend!r}; choose one of {', '.join(BACKENDS)}")
        self._validate_learner()
        for key in ("obs_delay", "action_delay"):
            try:
                delays_lib.get(getattr(self, key))
            except ValueError as e:
                raise ConfigError(f"{key}: {e}") from None
        for spec in self.delay_sweep:
            try:
                delays_lib.get(spec)
            except ValueError as e:
                raise ConfigError(f"delay_sweep: {e}") from None
        if len(set(self.delay_sweep)) != len(self.delay_sweep):
            raise ConfigError(f"delay_sweep: repeated entries in {list(self.delay_sweep)}")
        if self.delay_sweep:
            self.check_settings(self.delay_settings, key="delay_sweep")
        _positive(self, "episode_length", "num_envs", "updates_per_step", "update_unroll", "total_steps",
                  "buffer_size", "batch_size", "num_seeds", "eval_every", "eval_episodes", "checkpoint_every",
                  "keep_checkpoints", "log_every")
        _non_negative(self, "warmup_steps", "seed")
        if self.eval_slots is not None and self.eval_slots < 1:
            raise ConfigError(f"eval_slots: must be at least 1 (or null for automatic), got {self.eval_slots}")
        rows = self.buffer_rows
        if rows < 1:
            raise ConfigError(f"buffer_size: {self.buffer_size} transitions hold less than one row of "
                              f"num_envs={self.num_envs}")
        if self.batch_size > self.buffer_size:
            raise ConfigError(f"batch_size: {self.batch_size} is larger than buffer_size={self.buffer_size}")
        if self.window > rows:
            raise ConfigError(f"buffer_size: the SDR window of {self.window} steps is longer than the buffer "
                              f"({rows} rows of {self.num_envs} envs)")
        if self.warmup_steps > self.buffer_size:
            raise ConfigError(f"warmup_steps: {self.warmup_steps} exceeds buffer_size={self.buffer_size}")
        self.agent(1, 1)  # validates the derived history lengths

    @property
    def delay_settings(self) -> list[tuple[str, str]]:
        """The (obs_delay, action_delay) pairs this run trains: the sweep's, or just its own."""
        return [(d, self.action_delay) for d in self.delay_sweep] or [(self.obs_delay, self.action_delay)]

    @property
    def num_runs(self) -> int:
        """Delay settings x seeds."""
        return len(self.delay_settings) * self.num_seeds

    @property
    def total_delay(self) -> delays_lib.DelayDistribution:
        """Observation + action delay pmf (Proposition 1)."""
        return delays_lib.joint(delays_lib.get(self.obs_delay), delays_lib.get(self.action_delay))

    def setting(self, obs_delay: str, action_delay: str) -> "TrainConfig":
        """This config for one delay setting alone (no sweep)."""
        return self.replace(obs_delay=obs_delay, action_delay=action_delay, delay_sweep=())

    def check_settings(self, settings: list[tuple[str, str]], key: str = "delays") -> list["TrainConfig"]:
        """One validated config per setting."""
        if not settings:
            raise ConfigError(f"{key}: a delay sweep needs at least one (obs_delay, action_delay) pair")
        return [self.setting(o, a) for o, a in settings]

    @property
    def window(self) -> int:
        """Transitions per sample: max total delay + 1 for SDR, d + 1 for BPQL's aligned critic, else 1.

        For a delay sweep, the largest over its settings.
        """
        if self.delay_sweep:
            return max(self.setting(o, a).window for o, a in self.delay_settings)
        spec = ALGORITHMS[self.algo]
        if spec.sdr:
            return self.total_delay.max_delay + 1
        if spec.aligned_critic:
            return history_lengths(spec, self.total_delay)[0] + 1
        return 1

    @property
    def target_pmf(self):
        """The pmf the learner mixes targets with, length ``window``.

        SDR: the total delay's pmf (``sdr_law: send``; ``hindsight`` keeps it
        but weighs by the true row), or the arrival law of a_t's consequence
        (``arrival``, :func:`d2ac_jax.delays.arrival`). BPQL's aligned critic: one-hot at its
        look-ahead d = window - 1 (so a sweep padded to a longer window keeps
        each run's own d as data). Otherwise one-hot at 0.
        """
        spec = ALGORITHMS[self.algo]
        if spec.sdr:
            if self.sdr_law == "arrival":
                law = delays_lib.arrival(self.obs_delay, self.action_delay)
                return law.padded(self.window)
            return self.total_delay.pmf
        if spec.aligned_critic:
            return [0.0] * (self.window - 1) + [1.0]
        return [1.0] + [0.0] * (self.window - 1)

    def warmup_iterations_for(self, window: int) -> int:
        """Vector steps of random actions before learning: the warm-up, and at least one window."""
        return max(math.ceil(self.warmup_steps / self.num_envs), window)

    @property
    def warmup_iterations(self) -> int:
        return self.warmup_iterations_for(self.window)

    @property
    def buffer_rows(self) -> int:
        return self.buffer_size // self.num_envs

    @property
    def history_size(self) -> int:
        """Past actions the env reports and the buffer keeps for this algorithm (0 if none used)."""
        actor, critic = history_lengths(ALGORITHMS[self.algo], self.total_delay, self.sdr_input)
        return self.total_delay.max_delay if max(actor, critic) > 0 else 0

    @property
    def chunk_iterations(self) -> int:
        """Vector steps per chunk (between logs): ``log_every`` env steps, at least one."""
        return max(1, self.log_every // self.num_envs)

    def total_iterations_for(self, window: int) -> int:
        """Vector steps after the warm-up of ``window``: ``total_steps`` rounded up to whole chunks."""
        warm = self.warmup_iterations_for(window) * self.num_envs
        iters = math.ceil(max(0, self.total_steps - warm) / self.num_envs)
        return math.ceil(iters / self.chunk_iterations) * self.chunk_iterations

    @property
    def total_iterations(self) -> int:
        return self.total_iterations_for(self.window)

    def schedule_updates_for(self, window: int) -> int:
        """The run's critic updates, at least 1 (a run with none is refused by the trainer with its own error)."""
        return max(1, self.total_iterations_for(window) * self.updates_per_step)

    def agent(self, obs_size: int, action_size: int) -> AgentConfig:
        actor, critic = history_lengths(ALGORITHMS[self.algo], self.total_delay, self.sdr_input)
        return AgentConfig(obs_size=obs_size, action_size=action_size, history_size=self.history_size,
                           actor_history=actor, critic_history=critic,
                           schedule_updates=self.schedule_updates_for(self.window),
                           **{k: getattr(self, k) for k in LEARNER_KEYS})

    def replace(self, **changes) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """All keys, the run's first and then the learner's (the order of ``config.yaml``)."""
        names = [f.name for f in dataclasses.fields(self) if f.name not in LEARNER_KEYS] + list(LEARNER_KEYS)
        names.insert(1, names.pop(names.index("algo")))
        return {k: (list(v) if isinstance(v := getattr(self, k), tuple) else v) for k in names}


def _positive(cfg, *keys):
    for k in keys:
        v = getattr(cfg, k)
        if not v > 0:
            raise ConfigError(f"{k}: must be > 0, got {v!r}")


def _non_negative(cfg, *keys):
    for k in keys:
        v = getattr(cfg, k)
        if not v >= 0:
            raise ConfigError(f"{k}: must be >= 0, got {v!r}")


def _type_ok(value, annotation) -> bool:
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return any(_type_ok(value, a) for a in typing.get_args(annotation))
    if annotation is type(None):
        return value is None
    if origin is tuple:
        (elem, _) = typing.get_args(annotation)
        return isinstance(value, tuple) and all(_type_ok(v, elem) for v in value)
    if annotation is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, annotation)


def _check_fields(cfg):
    hints = typing.get_type_hints(type(cfg))
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if isinstance(value, list):
            value = tuple(value)
            object.__setattr__(cfg, f.name, value)
        if hints[f.name] is float and isinstance(value, int) and not isinstance(value, bool):
            object.__setattr__(cfg, f.name, float(value))
            value = float(value)
        if not _type_ok(value, hints[f.name]):
            raise ConfigError(f"{f.name}: expected {_type_name(hints[f.name])}, got {value!r}")


def _type_name(annotation) -> str:
    return getattr(annotation, "__name__", None) or str(annotation).replace("typing.", "")


def from_dict(values: Mapping[str, Any], base: TrainConfig | None = None) -> TrainConfig:
    """A ``TrainConfig`` from a mapping; unknown keys are rejected by name."""
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"unknown config key(s): {', '.join(unknown)}; known keys: {', '.join(sorted(known))}")
    return dataclasses.replace(base or TrainConfig(), **values)


def _yaml_load(text):
    """``yaml.safe_load`` that also reads ``1e-4`` (no dot) as a float, as YAML 1.2 and Python do.

    PyYAML follows YAML 1.1, where ``1e-4`` is the string ``'1e-4'``, so
    ``--set critic_lr=1e-4`` would be refused as "expected float".
    """
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver("tag:yaml.org,2002:float",
                                 re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
                                 list("-+0123456789"))
    return yaml.load(text, Loader=Loader)


def load_yaml(path: str, base: TrainConfig | None = None) -> TrainConfig:
    """Reads a YAML mapping of config keys (see ``configs/``)."""
    import yaml

    try:
        with open(path) as f:
            values = _yaml_load(f)
    except OSError as e:
        raise ConfigError(f"cannot read config file {path!r}: {e.strerror}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {' '.join(str(e).split())}") from None
    if values is None:  # an empty or all-comment file: most likely not the file meant
        raise ConfigError(f"{path}: the config file is empty (no config keys); give a YAML mapping of keys, "
                          "e.g. 'env: hopper', or leave --config out for the defaults")
    if not isinstance(values, dict):
        raise ConfigError(f"{path}: expected a mapping of config keys, got {type(values).__name__}")
    try:
        return from_dict(values, base)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


def load_run_config(path: str) -> TrainConfig:
    """A run directory's ``config.yaml``. A key the file lacks was added after the run started, when
    the code trained the paper's target and input: such keys read as ``PAPER_SDR``, not as today's
    defaults, so that a resumed or rendered run rebuilds the networks and state it saved."""
    return load_yaml(path, base=TrainConfig(**PAPER_SDR))


def apply_overrides(config: TrainConfig, overrides: list[str]) -> TrainConfig:
    """Applies ``key=value`` strings; values are parsed as YAML scalars or lists."""
    import yaml

    values = {}
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects key=value, got {item!r}")
        try:
            values[key.strip()] = _yaml_load(raw)
        except yaml.YAMLError:
            raise ConfigError(f"--set {key}: cannot parse value {raw!r}") from None
    return from_dict(values, config)
