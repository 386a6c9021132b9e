"""Running observation statistics and the normalisation they give (``obs_norm: true``).

The learner's networks see ``(obs - mean) / std``, clipped to +/- ``CLIP``, where mean and
std are those of every observation the run has collected so far (its warm-up included), as
brax's SAC and FastTD3 do. The buffer keeps raw observations, so each update normalises
with the current statistics. Each run keeps its own (a field of ``AgentState``): a vmapped
seed or delay sweep normalises each run by what it saw alone.

The statistics merge batches exactly (Chan et al.'s parallel update of count, mean and the
sum of squared deviations). The count is an int32; the mean and the sum are float32 with a
compensation term each (Kahan summation): late in a long run each merge moves them by less
than their rounding step, which plain float32 would drop (with 32-observation batches the
mean of a drifting dimension froze 0.4 std off after 2e7 observations).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

__all__ = ["RunningStats", "init", "update", "normalize", "std", "CLIP", "STD_MIN"]

# Normalised inputs are clipped here (as Stable-Baselines3's VecNormalize): an observation far
# outside what the run has seen, early on, cannot swamp the first layer.
CLIP = 10.0
# Floor of the std that divides: a dimension that has not moved yet (a constant one, or the
# start of a run) is centred, not blown up.
STD_MIN = 1e-3


@struct.dataclass
class RunningStats:
    count: jax.Array  # [] int32 observations merged
    mean: jax.Array  # [D]
    m2: jax.Array  # [D] sum of squared deviations from the mean
    mean_c: jax.Array  # [D] Kahan compensations: what rounding took from mean and m2, negated
    m2_c: jax.Array  # [D]


def init(dim: int) -> RunningStats:
    """No observations yet: ``normalize`` is then the identity up to the clip."""
    zeros = jnp.zeros((dim,), jnp.float32)
    return RunningStats(count=jnp.zeros((), jnp.int32), mean=zeros, m2=zeros, mean_c=zeros, m2_c=zeros)


def _add(total: jax.Array, compensation: jax.Array, increment: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Kahan's compensated ``total + increment``: (new total, new compensation)."""
    y = increment - compensation
    t = total + y
    return t, (t - total) - y


def update(stats: RunningStats, obs: jax.Array) -> RunningStats:
    """``stats`` with the observations ``obs`` ``[..., D]`` (every leading index one) merged in."""
    x = obs.reshape(-1, obs.shape[-1]).astype(jnp.float32)
    n_b = x.shape[0]
    mean_b = jnp.mean(x, axis=0)
    m2_b = jnp.sum(jnp.square(x - mean_b), axis=0)
    total = stats.count + n_b
    share = n_b / total.astype(jnp.float32)
    delta = mean_b - stats.mean
    mean, mean_c = _add(stats.mean, stats.mean_c, delta * share)
    m2, m2_c = _add(stats.m2, stats.m2_c, m2_b + jnp.square(delta) * stats.count.astype(jnp.float32) * share)
    return RunningStats(count=total, mean=mean, m2=m2, mean_c=mean_c, m2_c=m2_c)


def std(stats: RunningStats) -> jax.Array:
    """``[D]`` population std of what was merged, floored at ``STD_MIN``; 1 before any observation."""
    var = stats.m2 / jnp.maximum(stats.count, 1).astype(jnp.float32)
    return jnp.where(stats.count > 0, jnp.maximum(jnp.sqrt(var), STD_MIN), 1.0)


def normalize(stats: RunningStats, obs: jax.Array) -> jax.Array:
    """``obs`` ``[..., D]`` centred and scaled by ``stats``, clipped to +/- ``CLIP`` (no gradient
    flows into the statistics)."""
    stats = jax.lax.stop_gradient(stats)
    return jnp.clip((obs - stats.mean) / std(stats), -CLIP, CLIP)
