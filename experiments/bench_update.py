"""Updates/s of the compiled learner: ``python experiments/bench_update.py``.

Times ``n`` updates inside one jitted ``lax.scan`` on a synthetic batch
(hopper-sized obs/action, the delay's window), after a warm-up call, for each
algorithm and for ``--seeds`` vmapped seeds. Prints a markdown table with the
device, JAX version and matmul precision.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp

from d2ac_jax.agents import make_agent
from d2ac_jax.config import ALGORITHMS, SDR_LAWS, TARGET_DTYPES, TrainConfig
from d2ac_jax.trainer import make_update_loop


def synthetic_batch(key, batch: int, window: int, obs: int, act: int, agent_config=None) -> dict:
    """Random ``[batch, window, ...]`` transitions, with what ``agent_config``'s learner reads beyond them:
    ``action_lag`` (the ``hindsight`` law, the default), ``history`` (the state-augmented baselines),
    ``in_flight``. The ``credit`` return's fields come only from a real env (the trainer)."""
    k = jax.random.split(key, 8)
    data = {
        "obs": jax.random.normal(k[0], (batch, window, obs)),
        "action": jax.random.uniform(k[1], (batch, window, act), minval=-1, maxval=1),
        "reward": jax.random.normal(k[2], (batch, window)),
        "terminal": jnp.zeros((batch, window)),
        "episode_end": (jax.random.uniform(k[3], (batch, window)) < 0.01).astype(jnp.float32),
        "next_obs": jax.random.normal(k[4], (batch, window, obs)),
    }
    if agent_config is None:
        return data
    if agent_config.credits_rewards or agent_config.true_critic:
        raise ValueError("bench_update: the credit return and critic_obs: acted read a real env's rows; "
                         "time them end to end (experiments/bench.py --only e2e)")
    if agent_config.reads_action_lag:
        data["action_lag"] = jax.random.randint(k[5], (batch, window), 0, window, jnp.int32)
    if agent_config.history_size > 0:
        data["history"] = jax.random.uniform(k[6], (batch, window, agent_config.history_size, act), minval=-1,
                                             maxval=1)
    if agent_config.in_flight_input:
        data["in_flight"] = jax.random.randint(k[7], (batch, window), 0, agent_config.history_size + 1, jnp.int32)
    return data


def compiled_updates(algo: str, delay: str, n: int, seeds: int, batch: int, hidden, obs=11, act=3,
                     unroll: int = 1, target_dtype: str = "float32", law: str | None = None):
    """(compiled fn, agent states, keys, compile seconds, window): ``fn(states, keys)`` runs ``n`` updates.

    The updates run as in training: the trainer's own loop
    (:func:`d2ac_jax.trainer.make_update_loop`, the actor step placed
    statically when ``n`` is a multiple of the policy delay), vmapped over
    seeds only when there are several, as :func:`d2ac_jax.sweep.make_sweep`
    does (a vmap turns the actor step's cond into a select that runs it on
    every update). ``unroll``: ``lax.scan`` unroll factor of the update loop;
    ``target_dtype``: the config key (compute dtype of the target pass); ``law``: the SDR
    target's ``sdr_law`` (None: the default; ignored by algorithms without an SDR target).
    """
    sdr = {"sdr_law": law} if law is not None and ALGORITHMS[algo].sdr else {}
    cfg = TrainConfig(algo=algo, obs_delay=delay, hidden=tuple(hidden), batch_size=batch, updates_per_step=n,
                      update_unroll=unroll, target_dtype=target_dtype, **sdr)
    agent_config = cfg.agent(obs, act)
    agent = make_agent(agent_config)
    window = cfg.window
    pmf = jnp.asarray(cfg.target_pmf, jnp.float32)
    data = synthetic_batch(jax.random.PRNGKey(1), batch, window, obs, act, agent_config)
    update_many = make_update_loop(agent, cfg)

    def run(state, key):
        return update_many(state, lambda k: data, key)[0]

    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    states = jax.vmap(lambda k: agent.init(k, pmf))(keys)
    if seeds == 1:
        fn = jax.jit(lambda s, k: jax.tree.map(lambda x: x[None], run(jax.tree.map(lambda x: x[0], s), k[0])),
                     donate_argnums=0)
    else:
        fn = jax.jit(jax.vmap(run), donate_argnums=0)
    t0 = time.perf_counter()
    fn = fn.lower(states, keys).compile()
    return fn, states, keys, time.perf_counter() - t0, window


def time_updates(algo: str, delay: str, n: int, seeds: int, batch: int, hidden, obs=11, act=3, repeats=3,
                 unroll: int = 1, target_dtype: str = "float32", law: str | None = None):
    """(seconds per update for all seeds together, compile seconds, window); see :func:`compiled_updates`."""
    fn, states, keys, compile_s, window = compiled_updates(algo, delay, n, seeds, batch, hidden, obs, act, unroll,
                                                           target_dtype, law)
    states = fn(states, keys)
    jax.block_until_ready(states)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        states = fn(states, keys)
        jax.block_until_ready(states)
        best = min(best, time.perf_counter() - t0)
    return best / n, compile_s, window


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algos", default=",".join(ALGORITHMS))
    p.add_argument("--delay", default="uniform")
    p.add_argument("--updates", type=int, default=2000)
    p.add_argument("--seeds", default="1,8")
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--hidden", default="256,256,256")
    p.add_argument("--unroll", type=int, default=1, help="lax.scan unroll factor of the update loop")
    p.add_argument("--target-dtype", default="float32", choices=TARGET_DTYPES,
                   help="compute dtype of the target pass (config key target_dtype)")
    p.add_argument("--laws", default=TrainConfig.sdr_law,
                   help=f"comma-separated sdr_law of the SDR algorithms, each timed (default {TrainConfig.sdr_law}: "
                        "its target pass runs on one row per window; send and arrival on the whole window)")
    p.add_argument("--json")
    args = p.parse_args()
    laws = args.laws.split(",")
    if bad := [law for law in laws if law not in SDR_LAWS]:
        p.error(f"--laws: unknown {bad[0]!r}; choose from {', '.join(SDR_LAWS)}")
    dev = jax.devices()[0]
    prec = jax.config.jax_default_matmul_precision or "default"
    xla_flags = os.environ.get("XLA_FLAGS", "")
    print(f"device: {dev.device_kind} ({dev.platform}), jax {jax.__version__}, matmul precision {prec}, "
          f"scan unroll {args.unroll}, target pass {args.target_dtype}, XLA_FLAGS={xla_flags!r}")
    print("| algo | law | delay | window | seeds | us/update (all seeds) | updates/s per seed | compile s |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for algo in args.algos.split(","):
        for law in laws if ALGORITHMS[algo].sdr else ["-"]:
            for seeds in map(int, args.seeds.split(",")):
                sec, comp, window = time_updates(algo, args.delay, args.updates, seeds, args.batch,
                                                 [int(h) for h in args.hidden.split(",")], unroll=args.unroll,
                                                 target_dtype=args.target_dtype, law=None if law == "-" else law)
                rows.append({"algo": algo, "law": law, "delay": args.delay, "window": window, "seeds": seeds,
                             "us_per_update": sec * 1e6, "updates_per_s_per_seed": 1 / sec,
                             "compile_s": comp, "device": dev.device_kind, "jax": jax.__version__,
                             "precision": prec, "unroll": args.unroll, "target_dtype": args.target_dtype,
                             "xla_flags": xla_flags})
                print(f"| {algo} | {law} | {args.delay} | {window} | {seeds} | {sec * 1e6:.0f} | {1 / sec:,.0f} "
                      f"| {comp:.1f} |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
