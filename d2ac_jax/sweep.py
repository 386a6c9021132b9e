"""Seed sweeps: whole training runs vmapped over seeds, sharded over devices.

The seed axis is the leading axis of every leaf of the vmapped
``TrainState``. With several devices, that axis is split over a 1-D mesh
(``jax.sharding``); seeds never talk to each other, so the partitioned
program has no collectives and scales with the device count. Across hosts,
call ``jax.distributed.initialize()`` first (see docs/DESIGN.md): the mesh then
spans every process's devices and the same code runs unchanged.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from d2ac_jax.evaluation import make_evaluate
from d2ac_jax.trainer import Trainer, TrainState

__all__ = ["Sweep", "make_sweep", "seed_keys", "all_finite"]

# Delay sweeps: ``make_train(config, delays=[(obs, action), ...])`` puts several
# delay settings in one program; ``make_sweep`` then runs settings x seeds.


def seed_keys(seed: int, num_seeds: int) -> jax.Array:
    """One raw PRNG key ``[num_seeds, 2]`` per seed; seed i of a sweep is reproducible alone."""
    return jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(seed), i))(jnp.arange(num_seeds))


def run_delay_index(num_settings: int, num_seeds: int) -> np.ndarray:
    """[R] delay setting of each run: run r is seed ``r % num_seeds`` of setting ``r // num_seeds``."""
    return np.repeat(np.arange(num_settings), num_seeds)


def all_finite(tree) -> jax.Array:
    """Per-seed flag ``[num_seeds]``: every float leaf of the seed is finite."""
    flags = [jnp.all(jnp.isfinite(x.reshape(x.shape[0], -1)), axis=1)
             for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.floating)]
    return jnp.all(jnp.stack(flags), axis=0)


@dataclasses.dataclass(frozen=True)
class Sweep:
    """Compiled multi-run pieces of one configuration: R = delay settings x seeds runs.

    Run ``r`` is seed ``r % num_seeds`` of delay setting ``r // num_seeds``
    (row of ``trainer.delay_table``); seed i gets the same key under every
    delay setting, so settings are compared on common random numbers.
    """

    trainer: Trainer
    num_seeds: int
    chunk_iterations: int
    eval_slots: int  # S: evaluations that can ride along at once
    sharding: NamedSharding | None
    init: callable  # keys [R, 2] -> TrainState (leaves [R, ...])
    run: callable  # TrainState -> (TrainState, metrics [R]), donates its input
    evaluate: callable  # (policy_params [R], keys [R, 2]) -> returns [R, episodes]
    evaluate_undelayed: callable | None
    finite: callable  # TrainState -> [R] bool
    # Evaluation alongside training (see evaluation.py): "episodes" are one evaluation, EvalEpisodes
    # leaves [R, E, ...]; "riders" are S of them stacked, [R, S, E, ...]. Both ride in run_alongside.
    run_alongside: callable  # (TrainState, riders) -> (TrainState, riders, metrics [R]), donates both
    start_eval: callable  # (policy_params [R], keys [R, 2]) -> episodes
    idle_riders: callable  # (policy_params [R], keys [R, 2]) -> riders, all ended: what rides while none runs
    put_eval: callable  # (riders, episodes, slot []) -> riders with slot `slot` replaced; donates riders
    finish_eval: callable  # (riders, which [S] bool | None) -> riders stepped alone until those in `which` have ended
    eval_running: callable  # riders -> [R, S] bool (episodes -> [R])

    @property
    def num_runs(self) -> int:
        return len(self.trainer.delay_table) * self.num_seeds

    @property
    def delay_index(self) -> np.ndarray:
        """[R] delay-table row of each run."""
        return run_delay_index(len(self.trainer.delay_table), self.num_seeds)

    @property
    def devices(self) -> int:
        return 1 if self.sharding is None else self.sharding.mesh.size

    def run_keys(self, seed: int) -> jax.Array:
        """[R, 2] keys: :func:`seed_keys` of the seeds, repeated for every delay setting."""
        return jnp.tile(seed_keys(seed, self.num_seeds), (len(self.trainer.delay_table), 1))

    def abstract_state(self, keys: jax.Array):
        """Shapes, dtypes and shardings of the state ``init(keys)`` would build."""
        return self._sharded(jax.eval_shape(self.init, keys))

    def abstract_riders(self, keys: jax.Array, slots: int | None = None, episodes: int | None = None):
        """Shapes, dtypes and shardings of ``idle_riders`` for ``keys``' runs.

        ``slots`` and ``episodes`` default to this sweep's; others give the
        riders a run saved before ``eval_every`` or ``eval_episodes`` changed.
        """
        evaluator = self.trainer.evaluator
        if episodes is not None:
            evaluator = dataclasses.replace(evaluator, episodes=episodes)
        riders = _idle_riders(evaluator, slots or self.eval_slots, jnp.asarray(self.delay_index, jnp.int32))
        return self._sharded(jax.eval_shape(riders, self.acting_params(self.abstract_state(keys)), keys))

    def acting_params(self, state: TrainState):
        """What the evaluations act with, ``[R]``: the runs' policies (and, with obs_norm, statistics)."""
        return self.trainer.agent.acting_params(state.agent)

    def _sharded(self, shapes):
        if self.sharding is None:
            return shapes
        return jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=self.sharding), shapes)

    def lower_chunk(self, keys: jax.Array, alongside: bool = False):
        """The chunk program (``run``, or ``run_alongside``) lowered from abstract shapes.

        A fresh run and a resumed one lower the same program this way, so the
        compilation cache serves both (lowered from restored arrays, committed
        to their device, it would be another program).
        """
        state = self.abstract_state(keys)
        if alongside:
            return self.run_alongside.lower(state, self.abstract_riders(keys))
        return self.run.lower(state)

    def init_and_compile(self, keys: jax.Array, alongside: bool = False):
        """``(state, run_compiled, seconds)``: ``init(keys)`` and the chunk program, built side by side.

        ``alongside``: compile ``run_alongside`` instead of ``run``.

        ``run`` is lowered here, from :meth:`abstract_state`, so it sees this
        thread's JAX settings (context managers such as
        ``jax.default_matmul_precision`` are thread-local). A worker thread
        then compiles it while this thread compiles and runs ``init``. XLA
        releases the GIL while it compiles, so where the host has a spare
        core the two compilations overlap and start-up costs about the longer
        of them, not their sum. ``run_compiled(state)`` is what
        ``run(state)`` would run. ``seconds`` = ``{"init": .., "compile":
        ..}``; compile counts the lowering too, and the two overlap.

        An error (or KeyboardInterrupt) in ``init`` surfaces only once the
        worker's compilation has finished: a thread cannot be stopped mid-compile.
        """
        t0 = time.perf_counter()
        lowered = self.lower_chunk(keys, alongside)
        lower_s = time.perf_counter() - t0
        pending = _compile_in_background(lowered, "compile-run")
        try:
            t0 = time.perf_counter()
            state = jax.block_until_ready(self.init(keys))
            init_s = time.perf_counter() - t0
        finally:
            compiled, compile_s = pending.result()  # an error in init waits for it, as documented
        return state, compiled, {"init": init_s, "compile": lower_s + compile_s}

    def compile_finish_eval(self, keys: jax.Array) -> concurrent.futures.Future:
        """A future of ``(finish_eval compiled for keys' riders and a [S] mask, seconds)``, compiling in a worker thread.

        Lowered here (this thread's JAX settings, as :meth:`init_and_compile`), so
        that the final evaluation, or a save's, need not wait for its compile.
        """
        which = jax.ShapeDtypeStruct((self.eval_slots,), jnp.bool_)
        return _compile_in_background(self.finish_eval.lower(self.abstract_riders(keys), which), "compile-finish")


def _idle_riders(evaluator, slots: int, delay_index: jax.Array):
    """``(policy_params [R], keys [R, 2]) -> riders [R, slots, E]``, every episode ended."""
    def one(params, key, delay):
        return evaluator.stack(evaluator.stopped(evaluator.start(params, key, delay)), slots)

    return lambda params, keys: jax.vmap(one)(params, keys, delay_index)


def _compile_in_background(lowered, thread_name: str) -> concurrent.futures.Future:
    """A future of ``(lowered.compile(), seconds)``; XLA releases the GIL while it compiles."""

    def compile_timed():
        t0 = time.perf_counter()
        return lowered.compile(), time.perf_counter() - t0

    pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix=thread_name)
    pending = pool.submit(compile_timed)
    pool.shutdown(wait=False)  # the thread ends with the compile; the future keeps the program
    return pending


def _run_sharding(num_runs: int, devices=None) -> NamedSharding | None:
    devices = list(jax.devices() if devices is None else devices)
    n = math.gcd(num_runs, len(devices))
    if n < len(devices):
        warnings.warn(f"{num_runs} runs do not split evenly over {len(devices)} devices: using {n}; "
                      f"choose a run count (delay settings x seeds) that is a multiple of {len(devices)}",
                      stacklevel=3)
    if n <= 1:
        return None
    mesh = Mesh(np.asarray(devices[:n]), ("run",))
    return NamedSharding(mesh, PartitionSpec("run"))


def make_sweep(trainer: Trainer, num_seeds: int, chunk_iterations: int, devices=None, eval_slots: int = 1) -> Sweep:
    """jit + vmap of init, ``run(·, chunk_iterations)``, evaluation and the finiteness check.

    ``eval_slots``: how many evaluations ``Sweep.idle_riders`` holds, to ride along at once.

    Runs (every delay setting of ``trainer.delay_table`` x ``num_seeds``) are
    sharded over ``gcd(runs, len(devices))`` of ``devices`` (default: all),
    with a warning when that leaves devices idle.
    """
    if eval_slots < 1:
        raise ValueError(f"eval_slots must be at least 1, got {eval_slots}")
    num_runs = len(trainer.delay_table) * num_seeds
    sharding = _run_sharding(num_runs, devices)
    shard = {} if sharding is None else {"out_shardings": sharding}
    delay_index = jnp.asarray(run_delay_index(len(trainer.delay_table), num_seeds), jnp.int32)
    init = jax.jit(lambda keys: jax.vmap(trainer.init)(keys, delay_index), **shard)
    if num_runs == 1:
        # Same [1, ...] layout, unbatched program inside: a vmap would turn the
        # actor step's lax.cond into a select that runs both branches.
        def run_one(s):
            one = jax.tree.map(lambda x: x[0], s)
            s, m = trainer.run(one, chunk_iterations, one.agent.step)
            return jax.tree.map(lambda x: x[None], (s, m))

        def alongside_one(s, e):
            one, ep = jax.tree.map(lambda x: x[0], (s, e))
            out = trainer.run_alongside(one, ep, chunk_iterations, one.agent.step)
            return jax.tree.map(lambda x: x[None], out)

        run = jax.jit(run_one, donate_argnums=0)
        run_alongside = jax.jit(alongside_one, donate_argnums=(0, 1))
    else:
        # The runs move in lockstep, so run 0's update count is every run's: passed
        # unbatched, it lets the trainer place the actor step statically.
        vmapped = jax.vmap(lambda s, start_step: trainer.run(s, chunk_iterations, start_step), in_axes=(0, None))
        run = jax.jit(lambda s: vmapped(s, s.agent.step[0]), donate_argnums=0, **shard)
        alongside = jax.vmap(lambda s, e, start_step: trainer.run_alongside(s, e, chunk_iterations, start_step),
                             in_axes=(0, 0, None))
        run_alongside = jax.jit(lambda s, e: alongside(s, e, s.agent.step[0]), donate_argnums=(0, 1), **shard)

    def evaluator(delayed):
        fn = jax.vmap(make_evaluate(trainer, delayed=delayed))
        return jax.jit(lambda params, keys: fn(params, keys, delay_index))

    undelayed = evaluator(False) if trainer.config.eval_undelayed else None
    finite = jax.jit(lambda s: all_finite(s.agent))
    episodes = trainer.evaluator
    start_eval = jax.jit(lambda params, keys: jax.vmap(episodes.start)(params, keys, delay_index), **shard)
    idle_riders = jax.jit(_idle_riders(episodes, eval_slots, delay_index), **shard)
    put_eval = jax.jit(lambda riders, ep, slot: jax.vmap(episodes.put, in_axes=(0, 0, None))(riders, ep, slot),
                       donate_argnums=0, **shard)

    def finish_riders(riders, which=None):
        return jax.vmap(lambda r: episodes.finish(r, which))(riders)

    return Sweep(trainer=trainer, num_seeds=num_seeds, chunk_iterations=chunk_iterations, eval_slots=eval_slots,
                 sharding=sharding, init=init, run=run, evaluate=evaluator(True), evaluate_undelayed=undelayed,
                 finite=finite, run_alongside=run_alongside, start_eval=start_eval, idle_riders=idle_riders,
                 put_eval=put_eval,
                 finish_eval=jax.jit(finish_riders, donate_argnums=0, **shard),
                 eval_running=jax.jit(jax.vmap(episodes.running)))
