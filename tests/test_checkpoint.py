"""Checkpoint signatures: stable across processes, different for different states; restored
arrays that jitted functions treat as a fresh run's.

A resumed run is a new process: its state's signature must equal the one
stored in the checkpoint. The MJX hopper state holds static NumPy wrappers
whose reprs carry memory addresses; a signature over ``str(treedef)`` differed
in every process, and a GPU run could not resume.
"""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax.checkpoint import Checkpointer, state_signature
from d2ac_jax.config import TrainConfig
from d2ac_jax.trainer import make_train

CONFIG = dict(env="hopper", algo="d2ac", obs_delay="gamma", num_envs=4, updates_per_step=2, hidden=(16, 16),
              buffer_size=4000, warmup_steps=40)

SCRIPT = f"""
import jax
from d2ac_jax.checkpoint import state_signature
from d2ac_jax.config import TrainConfig
from d2ac_jax.trainer import make_train
print(state_signature(jax.eval_shape(make_train(TrainConfig(**{CONFIG!r})).init, jax.random.key(0))))
"""


def _signature(**overrides) -> str:
    trainer = make_train(TrainConfig(**{**CONFIG, **overrides}))
    return state_signature(jax.eval_shape(trainer.init, jax.random.key(0)))


@pytest.fixture(scope="module")
def hopper_signature():
    return _signature()


@pytest.mark.slow  # a second process traces MJX hopper's init again (about 30 s on 2 CPU cores)
def test_signature_is_the_same_in_another_process(hopper_signature):
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True,
                         env={**__import__("os").environ, "JAX_PLATFORMS": "cpu"})
    assert out.stdout.split()[-1] == hopper_signature


@pytest.mark.parametrize("overrides", [dict(num_envs=8), pytest.param(dict(algo="sac"), marks=pytest.mark.slow),
                                       dict(obs_delay="uniform")])
def test_signature_changes_with_the_state(hopper_signature, overrides):
    assert _signature(**overrides) != hopper_signature


def test_restored_arrays_share_the_fresh_runs_programs(tmp_path):
    """A jitted function called with a restored state uses the program it compiled for a fresh one.

    Restored arrays are committed to their device; arrays a jitted init returns are not, and jit
    compiles each kind on its own (after a resume, evaluation episodes started from the restored
    parameters compiled twice)."""
    init = jax.jit(lambda: {"params": jnp.arange(6.0).reshape(2, 3), "step": jnp.int32(7),
                            "empty": jnp.zeros((0, 4))})
    fresh = init()
    ckpt = Checkpointer(str(tmp_path / "checkpoints"))
    ckpt.save(5, fresh, {"note": "x"})
    restored, meta = ckpt.restore(jax.eval_shape(init))
    assert meta["note"] == "x"
    for a, b in zip(jax.tree.leaves(fresh), jax.tree.leaves(restored)):
        assert a.shape == b.shape and a.dtype == b.dtype
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    scale = jax.jit(lambda t: jax.tree.map(lambda x: x * 2, t))
    scale(fresh)
    scale(restored)
    assert scale._cache_size() == 1
