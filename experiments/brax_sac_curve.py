"""brax's own SAC on MJX hopper, undelayed, at our layout: a reference for the long runs' late fall.

    python experiments/brax_sac_curve.py --out results/late_fall/brax_sac --seeds 4 --time-limit 560
    python experiments/front_door_study.py --out results/late_fall --target none --title "hopper, no delay"
    python experiments/brax_sac_curve.py --out /tmp/brax_smoke --quick   # CPU smoke sizes

On the device, train into ``$OUT`` so that a cut command still brings its evaluations back (a seed
is about 400 s on an H100, 330 s from a warm cache):
``cp -r results/late_fall/brax_sac $OUT/ && python3 experiments/brax_sac_curve.py --out
$OUT/brax_sac --time-limit 520``.

brax trains one seed per call, so the seeds run one after another. Each
evaluation is appended to ``OUT/eval.jsonl`` as it comes, one row per seed in the trainer's format
(``seed``, ``env_steps``, ``updates``, ``wall_time``, ``return_mean``), and ``OUT/config.yaml``
names the algorithm and layout: ``front_door_study.py`` tables and draws the run beside ours (its
"training s" is then the sum of the seeds' wall times, compiles included). brax keeps no resumable
state, so a seed whose rows stop short of its last evaluation (a stopped command) is trained again
from its start, and a later call with more ``--seeds`` adds seeds. ``--time-limit S`` starts no
seed that the longest finished one says would not end within S seconds of the start, and exits 3:
run the same command again. ``OUT/summary.json`` is written when every seed is done. The seeds
share one program, so a persistent XLA cache (``--compile-cache``) spares every seed after the first
most of its compile.

Defaults: brax's SAC networks (2 x 256 ReLU) with normalised observations (brax's own default is
raw) and rate 3e-4, at the wide layout (4096 envs x 204 updates per vector step, 10,000
warm-up steps) for half its budget, 1e7 env steps (about 5e5 updates); 10 deterministic evaluation
episodes.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from d2ac_jax.run_log import read_jsonl, write_jsonl  # noqa: E402

EXIT_UNFINISHED = 3
QUICK = {"num_envs": 4, "updates_per_step": 1, "total_steps": 1200, "evals": 3, "eval_episodes": 2,
         "episode_length": 50, "warmup_steps": 100, "buffer_size": 2000, "batch_size": 16, "hidden": [16]}


def settings(args) -> dict:
    """The run's settings (written to ``config.yaml``); ``--quick`` replaces the sizes."""
    s = {"env": args.env, "algo": "brax_sac", "obs_delay": "none", "action_delay": "none", "backend": "mjx",
         "num_envs": args.num_envs, "updates_per_step": args.updates_per_step, "total_steps": args.total_steps,
         "evals": args.evals, "eval_episodes": 10, "episode_length": 1000, "warmup_steps": 10_000,
         "buffer_size": 1_000_000, "batch_size": 256, "hidden": [256, 256], "learning_rate": args.lr,
         "gamma": 0.99, "normalize_observations": not args.no_normalize, "num_seeds": args.seeds}
    return {**s, **QUICK} if args.quick else s


def prefill_steps(s: dict) -> int:
    """Random env steps before brax's SAC trains: the warm-up rounded up to whole vector steps."""
    return -(-s["warmup_steps"] // s["num_envs"]) * s["num_envs"]


def eval_steps(s: dict) -> list[int]:
    """The env steps at which brax 0.14.2's SAC calls back with an evaluation (its epoch arithmetic)."""
    prefill = prefill_steps(s)
    epochs = max(s["evals"] - 1, 1)
    per_epoch = -(-(s["total_steps"] - prefill) // (epochs * s["num_envs"]))
    return [0] + [prefill + (e + 1) * per_epoch * s["num_envs"] for e in range(epochs)]


def done_seeds(rows: list[dict], last_step: int) -> set[int]:
    return {r["seed"] for r in rows if r["env_steps"] == last_step}


def train_seed(s: dict, seed: int, log_path: str, compile_cache: str | None = None) -> None:
    """Trains one seed, appending its evaluations to ``log_path`` as brax calls back; compiles go
    through the persistent XLA cache as the trainer's ``--compile-cache`` does (``compile_cache``:
    a directory, ``none``, or None for the trainer's default)."""
    import brax_compat

    from d2ac_jax.compile_cache import persistent_cache

    brax_compat.install()
    with persistent_cache(compile_cache):
        _train_seed(s, seed, log_path)


def _train_seed(s: dict, seed: int, log_path: str) -> None:
    import flax.linen as nn
    from brax import envs as brax_envs
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as brax_sac

    env = brax_envs.get_environment(s["env"], backend=s["backend"])
    t0 = time.perf_counter()
    prefill = prefill_steps(s)

    def progress(step, metrics):  # brax's step 0 is before its prefill; the others count it
        row = {"seed": seed, "env_steps": int(step),
               "updates": max(int(step) - prefill, 0) // s["num_envs"] * s["updates_per_step"],
               "wall_time": round(time.perf_counter() - t0, 3),
               "return_mean": float(metrics["eval/episode_reward"])}
        with open(log_path, "a") as f:
            f.write(json.dumps(row) + "\n")
        print(f"seed {seed}: env step {row['env_steps']:,}: eval return {row['return_mean']:.1f} "
              f"({row['wall_time']:.0f} s)", flush=True)

    brax_sac.train(environment=env, num_timesteps=s["total_steps"], episode_length=s["episode_length"],
                   num_envs=s["num_envs"], num_eval_envs=s["eval_episodes"], batch_size=s["batch_size"],
                   grad_updates_per_step=s["updates_per_step"], min_replay_size=s["warmup_steps"],
                   max_replay_size=s["buffer_size"], num_evals=s["evals"], learning_rate=s["learning_rate"],
                   discounting=s["gamma"], normalize_observations=s["normalize_observations"],
                   deterministic_eval=True, seed=seed, progress_fn=progress,
                   network_factory=functools.partial(sac_networks.make_sac_networks,
                                                     hidden_layer_sizes=tuple(s["hidden"]), activation=nn.relu))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True)
    p.add_argument("--env", default="hopper")
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--updates-per-step", type=int, default=204)
    p.add_argument("--total-steps", type=int, default=10_000_000, help="env steps per seed, warm-up included")
    p.add_argument("--evals", type=int, default=21, help="evaluations per seed, the untrained one included")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--no-normalize", action="store_true", help="raw observations (brax's own default)")
    p.add_argument("--time-limit", type=float, help="seconds: start no seed that would end after them")
    p.add_argument("--compile-cache", metavar="DIR",
                   help="persistent XLA cache directory, as the trainer's (default: JAX_COMPILATION_CACHE_DIR, "
                        "else ~/.cache/d2ac_jax/xla; 'none' for none): later seeds and calls skip most compiles")
    p.add_argument("--quick", action="store_true", help="CPU smoke sizes (in place of the layout, budget and --evals)")
    args = p.parse_args(argv)
    if args.seeds < 1 or args.num_envs < 1 or args.updates_per_step < 1 or args.evals < 2:
        raise SystemExit("error: --seeds, --num-envs and --updates-per-step must be >= 1 and --evals >= 2")
    s = settings(args)
    if s["total_steps"] <= s["warmup_steps"] + s["num_envs"]:
        raise SystemExit(f"error: --total-steps {s['total_steps']} leaves nothing to train after the "
                         f"{s['warmup_steps']} warm-up steps")
    import yaml

    os.makedirs(args.out, exist_ok=True)
    config_path, log_path = os.path.join(args.out, "config.yaml"), os.path.join(args.out, "eval.jsonl")
    if os.path.exists(config_path):
        with open(config_path) as f:
            old = yaml.safe_load(f)
        changed = sorted(k for k in set(old) | set(s) if k != "num_seeds" and old.get(k) != s.get(k))
        if changed:
            raise SystemExit(f"error: {args.out} holds a run with other settings ({', '.join(changed)}); "
                             f"use another --out")
        if s["num_seeds"] < old["num_seeds"]:
            raise SystemExit(f"error: {args.out} holds {old['num_seeds']} seeds; --seeds may add seeds, not drop them")
    with open(config_path, "w") as f:
        yaml.safe_dump(s, f, sort_keys=False)
    steps, start = eval_steps(s), time.perf_counter()
    for seed in range(s["num_seeds"]):
        rows = read_jsonl(log_path)
        done = done_seeds(rows, steps[-1])
        if seed in done:
            continue
        # each seed compiles afresh, so the longest finished one says how long the next takes
        longest = max((r["wall_time"] for r in rows if r["seed"] in done), default=0.0)
        if args.time_limit is not None and time.perf_counter() - start + longest > args.time_limit:
            print(f"unfinished: seeds {sorted(done)} done; run the same command again", flush=True)
            return EXIT_UNFINISHED
        write_jsonl(log_path, [r for r in rows if r["seed"] != seed])  # a stopped seed's partial rows go
        train_seed(s, seed, log_path, args.compile_cache)
        got = [r["env_steps"] for r in read_jsonl(log_path) if r["seed"] == seed]
        if got != steps:
            raise SystemExit(f"error: seed {seed}: brax evaluated at env steps {got}, not at {steps} "
                             f"(brax_sac_curve.eval_steps follows brax 0.14.2)")
    rows = read_jsonl(log_path)
    finals = {r["seed"]: r["return_mean"] for r in rows if r["env_steps"] == steps[-1]}
    summary = {"finished": True, "env_steps": steps[-1], "updates": max(r["updates"] for r in rows),
               "wall_time_s": round(sum(max(r["wall_time"] for r in rows if r["seed"] == k) for k in finals), 1),
               "eval_return_per_seed": [finals[k] for k in sorted(finals)], "config": s}
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    print(f"done: {s['num_seeds']} seeds, final eval return {[round(v, 1) for v in summary['eval_return_per_seed']]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
