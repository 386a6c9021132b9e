"""Delay distributions: probability mass functions over delays in agent steps.

A :class:`DelayDistribution` is a pmf ``p[d] = P(delay = d)`` for
``d = 0 .. max_delay`` (units: agent steps). It is a host-side value (a NumPy
array inside a frozen dataclass): the environment wrapper turns it into
constants of the compiled program, and the learner stores it as data in the
train state, so runs that differ only in their delay can be vmapped together.

Spec strings accepted by :func:`get`::

    none              no delay (all mass on 0)
    gamma             the official code's discretised Gamma, support 1..6
    uniform           1/13 on each of 1..13 (official numbers)
    double_gaussian   the official two-bump distribution, support 1..10
    constant:K        all mass on K (K a non-negative integer)
    file:PATH         measured delays, one integer per line (see from_samples)

The named pmfs are copied digit for digit from the authors' code (see
``shared/paper/official-implementation.md``) and renormalised in float64, which
moves no entry by more than 1e-5.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Iterable

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "DelayDistribution",
    "get",
    "from_pmf",
    "from_samples",
    "constant",
    "joint",
    "arrival",
    "sample_delays",
    "joint_max_delay",
    "mask_history",
    "shift_history",
    "NAMED_PMFS",
    "SPEC_HELP",
]

# Tolerance on the total mass of a user-given pmf before it is renormalised.
_MASS_TOLERANCE = 1e-4
# Default tail mass that from_samples may drop (the paper's effective delay range).
DEFAULT_THRESHOLD = 1e-3

NAMED_PMFS: dict[str, tuple[float, ...]] = {
    # Index 0 is delay 0; the official distributions put no mass there.
    "gamma": (0.0, 0.34060516, 0.3900214, 0.18700785, 0.06177684, 0.01664414, 0.00394461),
    "uniform": (0.0,) + (0.07693,) * 4 + (0.07692,) * 9,
    "double_gaussian": (
        0.0, 0.03982, 0.12356, 0.15381, 0.13144, 0.10588, 0.13168, 0.15682, 0.11015, 0.04098, 0.00586,
    ),
}

SPEC_HELP = (
    "accepted delay specs: 'none', 'gamma', 'uniform', 'double_gaussian', "
    "'constant:K' (K >= 0 an integer), 'file:PATH' (one integer delay per line)"
)


@dataclasses.dataclass(frozen=True, eq=False)
class DelayDistribution:
    """A pmf over integer delays ``0 .. max_delay`` (agent steps).

    Attributes:
      pmf: float64 array of shape ``[max_delay + 1]``, non-negative, sums to 1,
        last entry > 0.
      name: the spec it came from, for logs.
    """

    pmf: np.ndarray
    name: str = "custom"

    def __post_init__(self):
        p = _validated_pmf(self.pmf)
        object.__setattr__(self, "pmf", p)
        p.setflags(write=False)

    @property
    def max_delay(self) -> int:
        """Largest delay with positive mass (steps)."""
        return len(self.pmf) - 1

    @property
    def min_delay(self) -> int:
        """Smallest delay with positive mass (steps)."""
        return int(np.flatnonzero(self.pmf)[0])

    @property
    def mean(self) -> float:
        """Expected delay (steps)."""
        return float(np.dot(np.arange(len(self.pmf)), self.pmf))

    @property
    def cdf(self) -> np.ndarray:
        """``F[d] = P(delay <= d)``, shape ``[max_delay + 1]``."""
        return np.cumsum(self.pmf)

    def padded(self, length: int) -> np.ndarray:
        """The pmf zero-padded to ``length`` entries (for vmapping several pmfs)."""
        if length < len(self.pmf):
            raise ValueError(f"cannot pad a pmf of max delay {self.max_delay} to length {length}")
        return np.pad(self.pmf, (0, length - len(self.pmf)))

    def sample(self, key: jax.Array, shape: tuple[int, ...] = ()) -> jax.Array:
        """Draws int32 delays of the given shape; usable inside jit and vmap."""
        return sample_delays(key, jnp.asarray(self.pmf, dtype=jnp.float32), shape)

    def seen_age_mean(self) -> float:
        """Mean age of the observation the agent sees in steady state (steps).

        With i.i.d. delays and the newest-arrived rule, P(age > a) is
        prod_{s=0..a} (1 - F(s)), which is not the pmf itself.
        """
        return float(np.sum(_newest_survival(self.pmf)))

    def __eq__(self, other) -> bool:
        return isinstance(other, DelayDistribution) and np.array_equal(self.pmf, other.pmf)

    def __hash__(self) -> int:
        return hash(self.pmf.tobytes())

    def __repr__(self) -> str:
        return f"DelayDistribution({self.name!r}, max_delay={self.max_delay}, mean={self.mean:.3f})"


def sample_delays(key: jax.Array, pmf: jax.Array, shape: tuple[int, ...] = ()) -> jax.Array:
    """Inverse-cdf sampling of int32 delays from a (possibly traced) pmf ``[D + 1]``.

    Entries of zero mass are never drawn: a uniform ``u`` in [0, 1) selects the
    first index whose cdf exceeds ``u``.
    """
    cdf = jnp.cumsum(pmf)
    u = jax.random.uniform(key, shape, dtype=cdf.dtype) * cdf[-1]
    idx = jnp.searchsorted(cdf, u, side="right")
    return jnp.minimum(idx, pmf.shape[0] - 1).astype(jnp.int32)


def joint_max_delay(obs_pmf: jax.Array, action_pmf: jax.Array) -> jax.Array:
    """Max total delay (int32 scalar) of zero-padded obs and action pmfs ``[Lo]``, ``[La]``.

    The largest delay with nonzero mass of each, summed (Proposition 1): the
    number of action-history slots a run fills, whatever the padding.
    """
    def support_end(pmf):
        return jnp.max(jnp.where(pmf > 0, jnp.arange(pmf.shape[-1]), 0), axis=-1)

    return (support_end(obs_pmf) + support_end(action_pmf)).astype(jnp.int32)


def mask_history(history: jax.Array, used: jax.Array | int) -> jax.Array:
    """``history`` ``[..., M, act_dim]`` (oldest first) with all but the newest ``used`` slots zeroed.

    A delay sweep pads every run's action history to the largest max delay
    M; a run whose own max total delay (or, for BPQL, look-ahead d) is ``used`` < M keeps zeros in the
    older slots, exactly what its unpadded history would give a network
    (a zero input adds nothing to the first layer).
    """
    m = history.shape[-2]
    if isinstance(used, int) and used >= m:  # known statically to keep every slot
        return history
    keep = jnp.arange(m) >= m - used
    return jnp.where(keep[:, None], history, jnp.zeros((), history.dtype))


def shift_history(history: jax.Array, action: jax.Array, used: jax.Array | int) -> jax.Array:
    """The next action history, once ``action`` ``[..., act_dim]`` is sent.

    ``history`` is ``[..., M, act_dim]``, oldest first.

    The oldest slot drops out, ``action`` becomes the newest, and only the
    newest ``used`` slots are kept (:func:`mask_history`). The env reports
    this history and the learner rebuilds it for its targets, both through
    this function.
    """
    return mask_history(jnp.concatenate([history[..., 1:, :], action[..., None, :]], axis=-2), used)


def _validated_pmf(pmf) -> np.ndarray:
    try:
        p = np.asarray(pmf, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"a pmf must be a 1-D sequence of numbers, got {pmf!r}") from e
    if p.ndim != 1:
        raise ValueError(f"a pmf must be 1-D (index = delay in steps), got shape {p.shape}")
    if p.size == 0:
        raise ValueError("a pmf must have at least one entry (P(delay = 0))")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"a pmf must be finite; got NaN or Inf in {p.tolist()}")
    if np.any(p < 0):
        raise ValueError(f"a pmf must be non-negative; got {p.tolist()}")
    total = p.sum()
    if abs(total - 1.0) > _MASS_TOLERANCE:
        raise ValueError(f"a pmf must sum to 1 (within {_MASS_TOLERANCE}); it sums to {total:.6g}")
    nz = np.flatnonzero(p)
    p = p[: nz[-1] + 1] / total  # trailing zeros add nothing but window length
    return p


def from_pmf(pmf: Iterable[float], name: str = "custom") -> DelayDistribution:
    """A distribution from ``pmf[d] = P(delay = d)``; raises ValueError on bad input."""
    if not isinstance(pmf, np.ndarray):
        try:
            pmf = list(pmf)  # accepts generators and other one-shot iterables
        except TypeError as e:
            raise ValueError(f"a pmf must be a 1-D sequence of numbers, got {pmf!r}") from e
    return DelayDistribution(pmf, name)  # validated (and converted) in __post_init__


def constant(k: int) -> DelayDistribution:
    """All mass on delay ``k`` steps."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ValueError(f"a constant delay must be a non-negative integer number of steps, got {k!r}")
    p = np.zeros(int(k) + 1)
    p[-1] = 1.0
    return DelayDistribution(p, f"constant:{k}")


def from_samples(samples, threshold: float = DEFAULT_THRESHOLD, name: str = "samples") -> DelayDistribution:
    """The empirical pmf of measured delays (integer steps), tail-trimmed.

    The paper's effective delay range: delays so rare that their total tail
    mass ``P(delay > D)`` is at most ``threshold`` are dropped (the largest
    such tail), and the rest renormalised. ``threshold=0`` keeps every sample.
    """
    try:
        s = np.asarray(samples, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as e:
        raise ValueError(f"delay samples must be numbers, got {samples!r}") from e
    if s.size == 0:
        raise ValueError("no delay samples given: need at least one measured delay")
    if not np.all(np.isfinite(s)):
        raise ValueError("delay samples contain NaN or Inf")
    if np.any(s < 0):
        raise ValueError(f"delay samples must be >= 0 steps; got minimum {s.min():g}")
    if np.any(s != np.round(s)):
        bad = s[s != np.round(s)][0]
        raise ValueError(f"delay samples must be whole numbers of steps; got {bad:g}")
    if not (0.0 <= threshold < 1.0) or not math.isfinite(threshold):
        raise ValueError(f"threshold must be in [0, 1), got {threshold!r}")
    counts = np.bincount(s.astype(np.int64))
    p = counts / counts.sum()
    tail = 1.0 - np.cumsum(p)  # tail[D] = P(delay > D)
    keep = int(np.flatnonzero(tail <= threshold + 1e-12)[0])  # smallest D whose tail is negligible
    p = p[: keep + 1]
    return DelayDistribution(p / p.sum(), name)


def joint(a: DelayDistribution, b: DelayDistribution) -> DelayDistribution:
    """The distribution of the sum of two independent delays (Proposition 1)."""
    return DelayDistribution(np.convolve(a.pmf, b.pmf), f"{a.name}+{b.name}")


def _newest_survival(pmf: np.ndarray) -> np.ndarray:
    """``S[a] = prod_{s=0..a} (1 - F(s))``, ``[len(pmf)]``: no message sent at or after step 0
    of an i.i.d. stream has arrived by step ``a`` (message ``i`` arrives at ``i + d_i``)."""
    return np.cumprod(np.clip(1.0 - np.cumsum(pmf), 0.0, 1.0))


def _first_arrival(pmf: np.ndarray) -> np.ndarray:
    """The pmf of ``min_{i >= 0} (i + d_i)`` for i.i.d. ``d_i ~ pmf``: when the first of a stream arrives."""
    survival = _newest_survival(pmf)
    return -np.diff(np.concatenate([[1.0], survival]))


def arrival(obs_delay: str | DelayDistribution,
            action_delay: str | DelayDistribution | None = None) -> DelayDistribution:
    """The law of the buffer-row offset ``k`` at which the consequence of ``a_t`` first reaches the agent.

    Semantics of :class:`d2ac_jax.envs.DelayedEnv` (each message its own
    i.i.d. delay, the env applies the newest-sent action that has arrived, the
    agent shows the newest-produced observation that has arrived). Row ``t + k``
    is the first whose next observation was produced after ``a_t`` *or a newer
    action* was applied (``a_t`` can be overtaken and never applied):

    - action side: ``U - t = min_{i>=0} (i + d^a_{t+i})`` env steps until the
      env applies ``a_t`` or a newer action;
    - observation side: ``min_{i>=0} (i + d^o_{U+1+i})`` more steps until an
      observation produced after that arrives;

    each with ``P(. > a) = prod_{s=0..a} (1 - F(s))``, and ``k`` their sum
    (independent, so the pmfs convolve). Conditioned on nothing but the
    episode going on for ``k`` more steps; support ``0 .. obs max + action max``
    (the SDR window). A constant delay keeps its pmf; random ones move mass
    to shorter offsets (uniform 1..13: mean 7.00 sent, 4.21 arrived).
    """
    obs = get(obs_delay)
    act = get(action_delay if action_delay is not None else "none")
    pmf = np.convolve(_first_arrival(act.pmf), _first_arrival(obs.pmf))
    name = obs.name if act.name == "none" else f"{obs.name}+{act.name}"
    return DelayDistribution(np.clip(pmf, 0.0, None), f"arrival:{name}")


def get(spec: str | DelayDistribution) -> DelayDistribution:
    """Parses a delay spec string (see the module docstring) into a distribution."""
    if isinstance(spec, DelayDistribution):
        return spec
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"unknown delay spec {spec!r}; {SPEC_HELP}")
    s = spec.strip()
    low = s.lower()
    if low in ("none", "0"):
        return DelayDistribution(np.ones(1), "none")
    if low in NAMED_PMFS:
        return DelayDistribution(np.asarray(NAMED_PMFS[low]), low)
    if low.startswith("constant:"):
        arg = s.split(":", 1)[1].strip()
        try:
            k = int(arg)
        except ValueError:
            raise ValueError(f"bad delay spec {spec!r}: 'constant:K' needs a non-negative integer K; {SPEC_HELP}") from None
        if k < 0:
            raise ValueError(f"bad delay spec {spec!r}: constant delay must be >= 0; {SPEC_HELP}")
        return constant(k)
    if low.startswith("file:"):
        path = s.split(":", 1)[1].strip()
        if os.path.isdir(path):
            raise ValueError(f"bad delay spec {spec!r}: {path!r} is a directory; give a file of delays, "
                             "one integer per line")
        if not os.path.isfile(path):
            raise ValueError(f"bad delay spec {spec!r}: no such file {path!r}")
        values = []
        try:
            with open(path) as f:
                for lineno, line in enumerate(f, 1):
                    line = line.strip()
                    if not line or line.startswith("#"):
                        continue
                    try:
                        values.append(float(line))
                    except ValueError:
                        raise ValueError(f"{path}:{lineno}: not a number: {line!r} "
                                         "(one integer delay in steps per line)") from None
        except (OSError, UnicodeDecodeError) as e:
            raise ValueError(f"bad delay spec {spec!r}: cannot read {path!r}: "
                             f"{getattr(e, 'strerror', None) or e}") from None
        try:
            return from_samples(values, name=f"file:{os.path.basename(path)}")
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None
    raise ValueError(f"unknown delay spec {spec!r}; {SPEC_HELP}")
