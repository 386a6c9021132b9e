"""One benchmark run for the performance issue: ``python experiments/bench.py [--gpu]``.

Sections (``--only`` picks some; all by default), each printed as a markdown
table with the device, JAX version and matmul precision:

  env     env steps/s of raw vs delayed MJX hopper (uniform obs delay)
  update  updates/s at batch 256, 3 x 256 networks: d2ac (uniform, window 14), dsac, sac
  e2e     end-to-end training throughput of our sac and d2ac (uniform delay) against
          brax.training.agents.sac.train, same env, device, num_envs, batch, networks and
          updates per vector step; compile/start-up reported apart
  seeds   d2ac training with 1, 4, 16, 64 vmapped seeds: wall time per update
  memory  device bytes of the training state per seed with a 1e6-transition buffer
  paper   wall time of a paper-scale run (1e6 updates, 2e7 env steps): measured on
          --paper-updates updates and extrapolated, compile included

Without ``--gpu`` every size is CPU-small (``make bench``); numbers on a
2-core machine say little beyond "it runs".
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time

import jax
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [HERE, os.path.dirname(HERE)]

import bench_env  # noqa: E402
import bench_update  # noqa: E402
from d2ac_jax.config import TrainConfig  # noqa: E402
from d2ac_jax.sweep import make_sweep  # noqa: E402
from d2ac_jax.trainer import make_train  # noqa: E402

SIZES = {
    "cpu": dict(env_sizes=[16], env_steps=20, updates=20, e2e=[(16, 2)], e2e_iters=20, seeds=[1, 2],
                seed_envs=8, seed_updates=2, seed_iters=10, hidden=(64, 64), paper_updates=100,
                paper=[(16, 2)], paper_seeds=[1], buffer=100_000, brax_timesteps={16: 16_000}, unroll=1),
    "gpu": dict(env_sizes=[128, 1024, 4096], env_steps=200, updates=1000, e2e=[(160, 8), (4096, 204)],
                e2e_iters=None, seeds=[1, 4, 16, 64], seed_envs=128, seed_updates=8, seed_iters=100,
                hidden=(256, 256, 256), paper_updates=100_000, paper=[(4096, 204)], paper_seeds=[1, 8],
                buffer=1_000_000, brax_timesteps={160: 150_000, 4096: 2_500_000}, unroll=1),
}


def meta() -> str:
    d = jax.devices()[0]
    return (f"device {d.device_kind} ({d.platform}), jax {jax.__version__}, matmul precision "
            f"{jax.config.jax_default_matmul_precision or 'default'}")


def table(title, header, rows):
    print(f"\n### {title}\n{meta()}\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(r) + " |", flush=True)


def section_env(s, out):
    rows = []
    for n in s["env_sizes"]:
        r = bench_env.measure("hopper", "mjx", "uniform", "none", 1000, n, s["env_steps"], 2)
        rows.append([str(n), f"{r['raw_steps_per_s']:,.0f}", f"{r['delayed_steps_per_s']:,.0f}",
                     f"{r['overhead_pct']:+.1f} %"])
        out.append({"section": "env", "num_envs": n, "raw_steps_per_s": r["raw_steps_per_s"],
                    "delayed_steps_per_s": r["delayed_steps_per_s"]})
    table("a. env steps/s, hopper, uniform obs delay", ["num envs", "raw", "delayed", "overhead"], rows)


def section_update(s, out):
    rows = []
    for algo in ("d2ac", "dsac", "sac"):
        sec, comp, window = bench_update.time_updates(algo, "uniform", s["updates"], 1, 256, s["hidden"],
                                                      unroll=s["unroll"])
        rows.append([algo, str(window), f"{sec * 1e6:.0f}", f"{1 / sec:,.0f}", f"{comp:.1f}"])
        out.append({"section": "update", "algo": algo, "us_per_update": sec * 1e6})
    table("b. learner updates, batch 256", ["algo", "window", "us/update", "updates/s", "compile s"], rows)


def bench_config(s, algo, delay, num_envs, upd, seeds=1, buffer_size=None) -> TrainConfig:
    """The hopper run every section measures: batch 256, ``s``'s networks, buffer and unroll."""
    return TrainConfig(env="hopper", algo=algo, obs_delay=delay, num_envs=num_envs, updates_per_step=upd,
                       buffer_size=buffer_size or s["buffer"], batch_size=256, warmup_steps=10_000,
                       hidden=s["hidden"], num_seeds=seeds, update_unroll=s["unroll"])


def start_run(cfg: TrainConfig, seeds: int, iters: int, sequential_start: bool = False):
    """``(state, run, metrics, start-up s)``: ``cfg``'s ``seeds`` runs built, initialised, compiled
    into a chunk of ``iters`` iterations and run through one chunk, as the trainer starts them.

    ``run`` is the compiled chunk. Start-up counts all of it.
    """
    t0 = time.perf_counter()
    sweep = make_sweep(make_train(cfg), seeds, iters)
    keys = sweep.run_keys(cfg.seed)
    if sequential_start:  # the CLI's start-up before init_and_compile: init done, then the chunk compiled
        state = jax.block_until_ready(sweep.init(keys))
        run = sweep.run.lower(state).compile()
    else:  # as the trainer starts: the chunk program compiles alongside init
        state, run, _ = sweep.init_and_compile(keys)
    state, m = run(state)
    jax.block_until_ready(state)
    return state, run, m, time.perf_counter() - t0


def ours_throughput(algo, delay, num_envs, upd, s, iters=None, seeds=1):
    """(env steps/s per seed, updates/s per seed, start-up s, seconds per iteration)."""
    iters = iters or max(10, 20_000 // upd)  # about 2e4 updates per timed chunk
    cfg = bench_config(s, algo, delay, num_envs, upd, seeds)
    state, run, _, startup = start_run(cfg, seeds, iters, s.get("sequential_start", False))
    t0 = time.perf_counter()
    state, m = run(state)
    jax.block_until_ready(state)
    dt = (time.perf_counter() - t0) / iters
    finite = bool(np.all(np.isfinite(jax.device_get(m["critic_loss"]))))
    assert finite, f"{algo}: non-finite critic loss in the benchmark"
    return num_envs / dt, upd / dt, startup, dt


def brax_throughput(num_envs, upd, s):
    """brax SAC: (env steps/s, updates/s, start-up s) from its own 'training/sps' of the last epoch."""
    import brax_compat
    import flax.linen as nn
    from brax import envs as brax_envs
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as brax_sac

    brax_compat.install()
    env = brax_envs.get_environment("hopper", backend="mjx")
    seen = []
    t0 = time.perf_counter()

    def progress(step, metrics):  # printed as it comes, so a run cut by a time limit shows where it was
        seen.append((time.perf_counter() - t0, step, metrics.get("training/sps")))
        print(f"    brax sac {num_envs} envs: step {step:,} at {seen[-1][0]:.0f} s, sps {seen[-1][2]}", flush=True)

    brax_sac.train(environment=env, num_timesteps=s["brax_timesteps"][num_envs], episode_length=1000,
                   num_envs=num_envs, batch_size=256, grad_updates_per_step=upd, min_replay_size=10_000,
                   max_replay_size=1_000_000, num_evals=3, num_eval_envs=16, learning_rate=1e-4,
                   discounting=0.99, seed=0,
                   network_factory=functools.partial(sac_networks.make_sac_networks,
                                                     hidden_layer_sizes=s["hidden"], activation=nn.gelu),
                   progress_fn=progress)
    sps = [x[2] for x in seen if x[2] is not None][-1]
    first_epoch_end = [x[0] for x in seen if x[2] is not None][0]
    return sps, sps / num_envs * upd, first_epoch_end


TRAINERS = {"ours sac": "sac", "ours d2ac (uniform)": "d2ac", "brax sac": "brax"}  # row -> --trainers name


def section_e2e(s, out):
    """Rows in ``--trainers`` order, each printed as soon as it is measured (a cut run keeps them)."""
    rows = []
    for n, upd in s["e2e"]:
        results = {}
        measure = {"ours sac": lambda: ours_throughput("sac", "none", n, upd, s, s["e2e_iters"])[:3],
                   "ours d2ac (uniform)": lambda: ours_throughput("d2ac", "uniform", n, upd, s, s["e2e_iters"])[:3],
                   "brax sac": lambda: brax_throughput(n, upd, s)}
        by_name = {TRAINERS[who]: (who, fn) for who, fn in measure.items()}
        measure = dict(by_name[name] for name in s["trainers"])  # in --trainers order: a cut run keeps the first
        for who, fn in measure.items():
            t0 = time.perf_counter()
            try:
                results[who] = fn()
            except Exception as e:  # brax is external: report, do not hide the rest
                if who != "brax sac":
                    raise
                print(f"brax SAC failed at {n} envs: {type(e).__name__}: {e}", flush=True)
                continue
            sps, ups, start = results[who]
            print(f"  e2e {n} x {upd} {who}: {sps:,.0f} env steps/s, {ups:,.0f} updates/s, start-up {start:.0f} s "
                  f"({time.perf_counter() - t0:.0f} s to measure)", flush=True)
            out.append({"section": "e2e", "num_envs": n, "updates_per_step": upd, "who": who,
                        "env_steps_per_s": sps, "updates_per_s": ups, "startup_s": start})
        base = results.get("brax sac", (None,))[0]
        sac = results.get("ours sac", (None,))[0]
        for name in ("brax sac", "ours sac", "ours d2ac (uniform)"):
            if name not in results:
                continue
            sps, ups, start = results[name]
            rows.append([f"{n} x {upd}", name, f"{sps:,.0f}", f"{ups:,.0f}", f"{start:.0f}",
                         f"{sps / base:.2f}x" if base else "-", f"{sps / sac:.2f}x" if sac else "-"])
    table("c. end-to-end training throughput, hopper (steady state; start-up = init + compile + first chunk)",
          ["envs x updates/step", "trainer", "env steps/s", "updates/s", "start-up s", "vs brax sac",
           "vs our sac"], rows)


def section_seeds(s, out):
    rows = []
    base = None
    for seeds in s["seeds"]:
        _, _, _, dt = ours_throughput("d2ac", "uniform", s["seed_envs"], s["seed_updates"], s, s["seed_iters"],
                                      seeds=seeds)
        per_update = dt / s["seed_updates"]
        base = base or per_update
        # Printed as it comes, so a run cut by a time limit keeps its rows.
        print(f"  seeds {seeds}: {per_update * 1e6:,.0f} us per update (all seeds), {per_update / base:.2f}x 1 seed",
              flush=True)
        rows.append([str(seeds), f"{per_update * 1e6:.0f}", f"{per_update / base:.2f}x",
                     f"{per_update * 1e6 / seeds:.0f}"])
        out.append({"section": "seeds", "seeds": seeds, "s_per_update": per_update})
    table(f"d. d2ac (uniform) with vmapped seeds, {s['seed_envs']} envs x {s['seed_updates']} updates per "
          f"vector step per seed", ["seeds", "us per update (all seeds)", "vs 1 seed", "us per seed-update"], rows)


def section_memory(s, out):
    num_envs, upd = s["paper"][0]
    cfg = bench_config(s, "d2ac", "uniform", num_envs, upd, buffer_size=1_000_000)
    shapes = jax.eval_shape(make_train(cfg).init, jax.random.PRNGKey(0))
    total = sum(np.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(shapes))
    buf = sum(np.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(shapes.buffer))
    stats = jax.devices()[0].memory_stats() or {}
    peak = stats.get("peak_bytes_in_use")
    rows = [["training state per seed", f"{total / 2**20:,.0f} MiB"], ["of which replay buffer", f"{buf / 2**20:,.0f} MiB"],
            ["process peak so far (all sections)", f"{peak / 2**20:,.0f} MiB" if peak else "n/a"]]
    out.append({"section": "memory", "state_bytes_per_seed": int(total), "buffer_bytes": int(buf), "peak": peak})
    table(f"e. device memory, d2ac hopper, 1e6-transition buffer, {num_envs} envs", ["what", "bytes"], rows)


def section_paper(s, out):
    """Per layout and seed count: ``paper_updates`` updates (per seed) measured, 1e6 extrapolated.

    With several seeds the chunk is shortened to ``paper_updates / seeds``
    updates per seed so that every row costs about the same device time.
    """
    rows = []
    for num_envs, upd in s["paper"]:
        for seeds in s["paper_seeds"]:
            iters = max(1, s["paper_updates"] // upd // seeds)
            t0 = time.perf_counter()
            sps, ups, startup, dt = ours_throughput("d2ac", "uniform", num_envs, upd, s, iters, seeds=seeds)
            measured = time.perf_counter() - t0
            total_iters = 1_000_000 / upd
            # ours_throughput's start-up includes one untimed chunk of `iters` iterations.
            extrapolated = (startup - iters * dt) + total_iters * dt
            rows.append([f"{num_envs} x {upd}", str(seeds), f"{iters * upd:,}", f"{measured:.0f}",
                         f"{startup - iters * dt:.0f}", f"{dt * 1e3:.1f}", f"{ups:,.0f}",
                         f"{extrapolated / 60:.1f} min"])
            out.append({"section": "paper", "num_envs": num_envs, "updates_per_step": upd, "seeds": seeds,
                        "updates_measured": iters * upd, "seconds_per_iteration": dt,
                        "startup_s": startup - iters * dt, "extrapolated_1e6_s": extrapolated})
    table("f. paper-scale run (1e6 updates per seed, 20 env steps per update), d2ac uniform",
          ["envs x updates/step (per seed)", "seeds", "updates per seed measured (twice: compile+chunk, timed)",
           "measured wall s", "start-up s (init, warm-up, compile)", "ms per iteration", "updates/s per seed",
           "1e6 updates, extrapolated"], rows)


SECTIONS = {"env": section_env, "update": section_update, "e2e": section_e2e, "seeds": section_seeds,
            "memory": section_memory, "paper": section_paper}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gpu", action="store_true", help="GPU sizes (default: CPU-small)")
    p.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated subset of {','.join(SECTIONS)}")
    p.add_argument("--e2e", metavar="ENVSxUPDATES,...", help="e2e settings, e.g. 160x8,4096x204 (to split runs)")
    p.add_argument("--trainers", default="sac,d2ac,brax", help="e2e rows to measure, in this order: any of sac,d2ac,brax")
    p.add_argument("--seed-counts", metavar="N,N,...", help="seed counts of the seeds section, e.g. 1,4")
    p.add_argument("--paper", metavar="ENVSxUPDATES,...", help="paper-section layouts, e.g. 2560x128,4096x204")
    p.add_argument("--paper-seeds", metavar="N,N,...", help="seed counts of the paper section (gpu: 1,8)")
    p.add_argument("--unroll", type=int, help="lax.scan unroll of the update loop in training (default 1)")
    p.add_argument("--sequential-start", action="store_true",
                   help="our runs compile their chunk after init has finished, not alongside it, as the CLI "
                        "did before Sweep.init_and_compile (start-up before/after)")
    p.add_argument("--json", help="write all measurements as JSON")
    args = p.parse_args(argv)
    s = dict(SIZES["gpu" if args.gpu else "cpu"], sequential_start=args.sequential_start)
    try:
        if args.e2e:
            s["e2e"] = [tuple(int(x) for x in item.split("x")) for item in args.e2e.split(",")]
            s["brax_timesteps"] = {n: s["brax_timesteps"].get(n, max(20 * n * u, 150_000)) for n, u in s["e2e"]}
        if args.seed_counts:
            s["seeds"] = [int(x) for x in args.seed_counts.split(",")]
        if args.paper:
            s["paper"] = [tuple(int(x) for x in item.split("x")) for item in args.paper.split(",")]
        if args.paper_seeds:
            s["paper_seeds"] = [int(x) for x in args.paper_seeds.split(",")]
    except ValueError:
        p.error("--e2e and --paper take ENVSxUPDATES items (e.g. 160x8); --seed-counts and --paper-seeds integers")
    s["trainers"] = list(dict.fromkeys(x.strip() for x in args.trainers.split(",") if x.strip()))
    if not s["trainers"] or set(s["trainers"]) - set(TRAINERS.values()):
        p.error(f"--trainers takes a comma-separated subset of {','.join(TRAINERS.values())}")
    if args.unroll is not None:
        if args.unroll < 1:
            p.error("--unroll must be >= 1")
        s["unroll"] = args.unroll
    names = [x.strip() for x in args.only.split(",") if x.strip()]
    unknown = set(names) - set(SECTIONS)
    if unknown:
        p.error(f"unknown section(s) {sorted(unknown)}; choose from {','.join(SECTIONS)}")
    print(f"# d2ac-jax benchmark ({'GPU' if args.gpu else 'CPU'} sizes): {meta()}, "
          f"update scan unroll {s['unroll']}, {'sequential' if s['sequential_start'] else 'overlapped'} start-up, "
          f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    print(f"command: python experiments/bench.py {' '.join(argv if argv is not None else sys.argv[1:])}")
    out = []
    for name in names:
        t0 = time.perf_counter()
        SECTIONS[name](s, out)
        print(f"({name}: {time.perf_counter() - t0:.0f} s)", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
