"""Before/after of the actor-step schedule for an odd ``updates_per_step`` under the run vmap.

    python experiments/bench_schedule.py --algo sac --runs 4 --updates-per-step 13

Times one chunk iteration of ``runs`` vmapped runs two ways, in one process:

  per-update cond   ``jax.vmap(lambda s: trainer.run(s, n))``: the runs' batched
                    step count makes ``agent.update``'s cond a select, so every
                    update also computes the actor step
  shared phase      ``sweep.make_sweep``'s program: run 0's step count passed
                    unbatched, one ``lax.switch`` per iteration on its phase

Point env (so that the updates dominate), 3 x 256 networks, batch 256,
uniform observation delay. Best of 3 chunks after a warm-up chunk.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from d2ac_jax.config import TrainConfig  # noqa: E402
from d2ac_jax.sweep import make_sweep  # noqa: E402
from d2ac_jax.trainer import make_train  # noqa: E402


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", default="sac")
    p.add_argument("--runs", type=int, default=4, help="vmapped seeds (>= 2: one run is not vmapped)")
    p.add_argument("--updates-per-step", type=int, default=13)
    p.add_argument("--iterations", type=int, default=10, help="iterations per timed chunk")
    args = p.parse_args(argv)
    if args.runs < 2:
        p.error("--runs must be >= 2: a single run is not vmapped, so it has no select to avoid")
    cfg = TrainConfig(env="point", algo=args.algo, obs_delay="uniform", num_envs=16, hidden=(256, 256, 256),
                      batch_size=256, buffer_size=20_000, warmup_steps=4000, updates_per_step=args.updates_per_step,
                      num_seeds=args.runs)
    trainer = make_train(cfg)
    sweep = make_sweep(trainer, args.runs, args.iterations)
    state = sweep.init(sweep.run_keys(0))
    per_update_cond = jax.jit(jax.vmap(lambda s: trainer.run(s, args.iterations)))
    d = jax.devices()[0]
    print(f"{args.algo}, {args.runs} runs x {args.updates_per_step} updates per iteration, "
          f"{d.device_kind} ({d.platform}), jax {jax.__version__}")
    for name, run in (("per-update cond", per_update_cond), ("shared phase", sweep.run)):
        s = jax.block_until_ready(run(jax.tree.map(lambda x: x.copy(), state))[0])
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            s = jax.block_until_ready(run(s)[0])
            times.append(time.perf_counter() - t0)
        print(f"| {name} | {min(times) / args.iterations * 1e3:.1f} ms per iteration |")


if __name__ == "__main__":
    main()
