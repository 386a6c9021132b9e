"""Seed sweeps: whole training runs vmapped over seeds, sharded over devices.

The seed axis is the leading axis of every leaf of the vmapped
``TrainState``. With several devices, that axis is split over a 1-D mesh
(``jax.sharding``); seeds never talk to each other, so the partitioned
program has no collectives and scales with the device count. Across hosts,
call ``jax.distributed.initialize()`` first (see docs/DESIGN.md): the mesh then
spans every process's devices and the same code runs unchanged.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from d2ac_jax.evaluation import make_evaluate
from d2ac_jax.trainer import Trainer, TrainState

__all__ = ["Sweep", "make_sweep", "seed_keys", "all_finite"]


def seed_keys(seed: int, num_seeds: int) -> jax.Array:
    """One raw PRNG key ``[num_seeds, 2]`` per seed; seed i of a sweep is reproducible alone."""
    return jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(seed), i))(jnp.arange(num_seeds))


def all_finite(tree) -> jax.Array:
    """Per-seed flag ``[num_seeds]``: every float leaf of the seed is finite."""
    flags = [jnp.all(jnp.isfinite(x.reshape(x.shape[0], -1)), axis=1)
             for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.floating)]
    return jnp.all(jnp.stack(flags), axis=0)


@dataclasses.dataclass(frozen=True)
class Sweep:
    """Compiled multi-seed pieces of one run configuration."""

    trainer: Trainer
    num_seeds: int
    chunk_iterations: int
    sharding: NamedSharding | None
    init: callable  # keys [S, 2] -> TrainState (leaves [S, ...])
    run: callable  # TrainState -> (TrainState, metrics [S]), donates its input
    evaluate: callable  # (policy_params [S], keys [S, 2]) -> returns [S, episodes]
    evaluate_undelayed: callable | None
    finite: callable  # TrainState -> [S] bool

    @property
    def devices(self) -> int:
        return 1 if self.sharding is None else self.sharding.mesh.size

    def abstract_state(self, keys: jax.Array):
        """Shapes, dtypes and shardings of the state ``init(keys)`` would build."""
        shapes = jax.eval_shape(self.init, keys)
        if self.sharding is None:
            return shapes
        return jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=self.sharding), shapes)


def _seed_sharding(num_seeds: int) -> NamedSharding | None:
    devices = jax.devices()
    n = math.gcd(num_seeds, len(devices))
    if n <= 1:
        return None
    mesh = Mesh(np.asarray(devices[:n]), ("seed",))
    return NamedSharding(mesh, PartitionSpec("seed"))


def make_sweep(trainer: Trainer, num_seeds: int, chunk_iterations: int) -> Sweep:
    """jit + vmap of init, ``run(·, chunk_iterations)``, evaluation and the finiteness check.

    Seeds are sharded over ``gcd(num_seeds, device count)`` devices.
    """
    sharding = _seed_sharding(num_seeds)
    shard = {} if sharding is None else {"out_shardings": sharding}
    init = jax.jit(jax.vmap(trainer.init), **shard)
    if num_seeds == 1:
        # Same [1, ...] layout, unbatched program inside: a vmap would turn the
        # actor step's lax.cond into a select that runs both branches.
        def run_one(s):
            s, m = trainer.run(jax.tree.map(lambda x: x[0], s), chunk_iterations)
            return jax.tree.map(lambda x: x[None], (s, m))

        run = jax.jit(run_one, donate_argnums=0)
    else:
        run = jax.jit(jax.vmap(lambda s: trainer.run(s, chunk_iterations)), donate_argnums=0, **shard)
    evaluate = jax.jit(jax.vmap(make_evaluate(trainer)))
    undelayed = jax.jit(jax.vmap(make_evaluate(trainer, delayed=False))) if trainer.config.eval_undelayed else None
    finite = jax.jit(lambda s: all_finite(s.agent))
    return Sweep(trainer=trainer, num_seeds=num_seeds, chunk_iterations=chunk_iterations, sharding=sharding,
                 init=init, run=run, evaluate=evaluate, evaluate_undelayed=undelayed, finite=finite)

