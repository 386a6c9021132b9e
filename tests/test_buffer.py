"""The circular trajectory buffer: windows are consecutive, of one env, inside the written range."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax import buffer

CAPACITY, NUM_ENVS, BATCH = 7, 3, 1024

add = jax.jit(buffer.add)
sample = jax.jit(buffer.sample, static_argnums=(2, 3))


def make_row(counter: int) -> dict:
    """Row ``counter`` (1-based, so an unwritten zero slot is recognisable) of every env."""
    env = np.arange(NUM_ENVS)
    return {
        "tag": jnp.asarray(counter * 100 + env, jnp.int32),  # [n]
        "obs": jnp.asarray(np.stack([np.full(NUM_ENVS, counter), env], -1), jnp.float32),  # [n, 2]
        "flag": jnp.asarray((counter + env) % 2 == 0),  # [n] bool
    }


def check_windows(batch: dict, written: int, window: int):
    tag = np.asarray(batch["tag"])  # [B, W]
    counter, env = tag // 100, tag % 100
    assert np.all(counter >= 1), "read an unwritten slot"
    oldest = max(1, written - CAPACITY + 1)
    assert np.all(counter >= oldest), "read a row that was already overwritten"
    assert np.all(counter <= written), "read past the newest row"
    if written >= window:
        np.testing.assert_array_equal(np.diff(counter, axis=1), 1)  # consecutive in write order
        # every legal start and every env is drawn (no off-by-one shrinking the range)
        assert set(counter[:, 0]) == set(range(oldest, written - window + 2))
    else:  # fewer rows than the window: oldest .. newest, then the newest repeated
        want = np.minimum(np.arange(oldest, oldest + window), written)
        np.testing.assert_array_equal(counter, np.broadcast_to(want, counter.shape))
    assert np.all(env == env[:, :1]), "a window mixes environments"
    assert set(env[:, 0]) == set(range(NUM_ENVS))
    # every field comes from the same (row, env)
    np.testing.assert_array_equal(np.asarray(batch["obs"])[..., 0], counter)
    np.testing.assert_array_equal(np.asarray(batch["obs"])[..., 1], env)
    np.testing.assert_array_equal(np.asarray(batch["flag"]), (counter + env) % 2 == 0)


def test_windows_consecutive_one_env_within_written_range_through_wraparound():
    state = buffer.init(CAPACITY, make_row(0))
    key = jax.random.key(0)
    for written in range(1, 5 * CAPACITY + 3):  # several times past capacity
        state = add(state, make_row(written))
        assert int(state.count) == min(written, CAPACITY)
        assert int(state.head) == written % CAPACITY
        assert int(buffer.size(state)) == min(written, CAPACITY) * NUM_ENVS
        for window in sorted({1, 2, 4, CAPACITY}):
            key, k = jax.random.split(key)
            check_windows(sample(state, k, BATCH, window), written, window)


def test_shapes_and_dtypes():
    state = buffer.init(CAPACITY, make_row(0))
    assert state.capacity == CAPACITY and state.num_envs == NUM_ENVS
    assert state.data["obs"].shape == (CAPACITY, NUM_ENVS, 2)
    assert int(buffer.size(state)) == 0
    for i in range(1, 4):
        state = add(state, make_row(i))
    batch = sample(state, jax.random.key(1), 5, 3)
    assert batch["tag"].shape == (5, 3) and batch["tag"].dtype == jnp.int32
    assert batch["obs"].shape == (5, 3, 2) and batch["obs"].dtype == jnp.float32
    assert batch["flag"].shape == (5, 3) and batch["flag"].dtype == jnp.bool_


def test_add_casts_to_buffer_dtype_and_rejects_wrong_fields():
    state = buffer.init(CAPACITY, make_row(0))
    row = make_row(1)
    state = add(state, {**row, "obs": row["obs"].astype(jnp.int32)})
    assert state.data["obs"].dtype == jnp.float32
    with pytest.raises(ValueError, match="fields"):
        buffer.add(state, {"tag": row["tag"]})
    with pytest.raises(ValueError, match="capacity"):
        buffer.init(0, row)


def test_add_and_sample_under_jit_scan_and_vmap():
    """A buffer inside a scan, vmapped over two independent copies (as the trainer uses it)."""

    def fill(offset):
        def body(s, i):
            row = {k: v + offset if k == "tag" else v for k, v in make_row_traced(i).items()}
            return buffer.add(s, row), None

        s, _ = jax.lax.scan(body, buffer.init(CAPACITY, make_row(0)), jnp.arange(1, 3 * CAPACITY + 2))
        return buffer.sample(s, jax.random.key(2), BATCH, 3)

    batches = jax.jit(jax.vmap(fill))(jnp.array([0, 10_000]))
    for i, offset in enumerate((0, 10_000)):
        check_windows({k: v[i] - offset if k == "tag" else v[i] for k, v in batches.items()}, 3 * CAPACITY + 1, 3)


def make_row_traced(counter):
    env = jnp.arange(NUM_ENVS)
    return {
        "tag": (counter * 100 + env).astype(jnp.int32),
        "obs": jnp.stack([jnp.full(NUM_ENVS, counter), env], -1).astype(jnp.float32),
        "flag": (counter + env) % 2 == 0,
    }
