"""A jitted circular trajectory buffer, time-major per environment.

Layout: every field is ``[capacity, num_envs, ...]``; row ``i`` holds the
transition of all envs at one vector step, written at ``head`` (mod
``capacity``) with ``dynamic_update_slice`` -- no roll, no host-side counter.
``sample`` draws ``[batch, window]`` runs of consecutive rows of ONE env that
lie entirely between the oldest kept row and the last written one, so a window
never crosses the write head, never reads an unwritten slot and never mixes
environments. Episode boundaries inside a window are left to the consumer
(the SDR weights stop at the first episode end).

Why not flashbax: its trajectory buffer is env-major (``[add_batch, time]``)
and samples windows by its own period bookkeeping; here the learner wants a
time-major layout that matches the vector env (one contiguous row per step),
a state that is a plain pytree we can donate and checkpoint with the rest of
training, and no extra dependency with no release tested on JAX 0.11.
"""

from __future__ import annotations

from typing import Mapping

import jax
import jax.numpy as jnp
from flax import struct

__all__ = ["BufferState", "init", "add", "sample", "size"]


@struct.dataclass
class BufferState:
    data: dict[str, jax.Array]  # field -> [capacity, num_envs, ...]
    head: jax.Array  # [] int32, next row to write
    count: jax.Array  # [] int32, rows written, saturating at capacity

    @property
    def capacity(self) -> int:
        return next(iter(self.data.values())).shape[0]

    @property
    def num_envs(self) -> int:
        return next(iter(self.data.values())).shape[1]


def init(capacity: int, example: Mapping[str, jax.Array]) -> BufferState:
    """An empty buffer; ``example`` maps field -> one row ``[num_envs, ...]``."""
    if capacity < 1:
        raise ValueError(f"buffer capacity must be >= 1 row, got {capacity}")
    data = {k: jnp.zeros((capacity,) + jnp.shape(v), jnp.asarray(v).dtype) for k, v in example.items()}
    return BufferState(data=data, head=jnp.zeros((), jnp.int32), count=jnp.zeros((), jnp.int32))


def add(state: BufferState, row: Mapping[str, jax.Array]) -> BufferState:
    """Writes one vector step (field -> ``[num_envs, ...]``) at the head."""
    if set(row) != set(state.data):
        raise ValueError(f"row fields {sorted(row)} differ from buffer fields {sorted(state.data)}")
    data = {
        k: jax.lax.dynamic_update_index_in_dim(buf, jnp.asarray(row[k], buf.dtype), state.head, axis=0)
        for k, buf in state.data.items()
    }
    capacity = state.capacity
    return BufferState(data=data, head=(state.head + 1) % capacity, count=jnp.minimum(state.count + 1, capacity))


def size(state: BufferState) -> jax.Array:
    """Transitions held (rows x envs)."""
    return state.count * state.num_envs


def sample(state: BufferState, key: jax.Array, batch_size: int, window: int) -> dict[str, jax.Array]:
    """``batch_size`` windows of ``window`` consecutive transitions of one env each.

    Returns field -> ``[batch_size, window, ...]``. Needs ``count >= window``
    (the caller's warm-up guarantees it); with fewer rows every window starts
    at the oldest row and repeats the newest one to fill up, rather than read
    unwritten rows.
    """
    capacity = state.capacity
    env_key, start_key = jax.random.split(key)
    env = jax.random.randint(env_key, (batch_size,), 0, state.num_envs)
    # Starts j in [0, count - window] counted from the oldest kept row.
    n_starts = jnp.maximum(state.count - window + 1, 1)
    offset = jax.random.randint(start_key, (batch_size,), 0, n_starts)
    oldest = (state.head - state.count) % capacity
    rows = (oldest + offset[:, None] + jnp.minimum(jnp.arange(window)[None], state.count - 1)) % capacity
    return {k: buf[rows, env[:, None]] for k, buf in state.data.items()}
