"""Weak and strong scaling of a seed sweep over devices: ``python experiments/bench_scaling.py [--gpu]``.

For every device count n of ``--devices`` (default 1,2,4,8) one measurement
runs a :func:`d2ac_jax.sweep.make_sweep` seed sweep on exactly n devices:

  weak    ``--runs-per-device R`` runs per device, R * n seeds in all;
          efficiency t_1 / t_n (1.00 = the extra devices came for free)
  strong  ``--total-runs T`` seeds in all, T / n per device;
          efficiency t_1 / (n * t_n) (1.00 = n devices are n times as fast)

where t_n is the wall time per update of the whole sweep (one chunk of
``--iterations`` iterations divided by iterations * updates per step; the
median of ``--repeats`` chunks). When 1 is not among ``--devices`` the
smallest count is the baseline (weak t_b / t_n, strong n_b t_b / (n t_n)).

How each measurement gets exactly n devices: ``make_sweep`` shards over
``gcd(runs, len(jax.devices()))`` devices and JAX fixes its device list when
its backend starts, so every measurement runs in a fresh subprocess of this
script that can only see n devices:

  cpu     ``XLA_FLAGS=--xla_force_host_platform_device_count=n`` (n virtual
          host devices, any n; they share the machine's cores, so beyond the
          core count there is no more hardware to scale onto)
  gpu     ``CUDA_VISIBLE_DEVICES`` = the first n of the GPUs this process
          sees (n must not exceed them)

The parent never starts a JAX backend itself (on a GPU that would hold
memory the subprocesses need); it asks one probe subprocess what the
platform and device count are. ``JAX_PLATFORMS`` and the rest of the
environment pass through, so ``JAX_PLATFORMS=cpu`` measures the CPU on a GPU
machine. Every subprocess checks that it sees n devices and that the sweep's
state is sharded over all n; strong scaling needs T divisible by every n
(otherwise make_sweep would quietly use gcd(T, n) devices).

Each measurement: make_train (``--env``, ``--algo``, uniform-by-default obs
delay ``--delay``, ``--num-envs``, ``--updates-per-step``, ``--hidden``) and
make_sweep, init (compile + warm-up, timed), AOT ``lower`` and ``compile`` of
the chunk (timed apart), one untimed chunk, then ``--repeats`` timed chunks.

Without ``--gpu`` every size is CPU-tiny (point env); numbers on a 2-core
machine say little beyond "it runs". ``--gpu`` is hopper at real sizes.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path[:0] = [HERE, REPO]

PRESETS = {
    "cpu": dict(env="point", algo="d2ac", delay="uniform", num_envs=4, updates_per_step=2, hidden="32,32",
                iterations=20, batch_size=64, buffer_size=10_000, warmup_steps=200, runs_per_device=2,
                total_runs=8, repeats=5),
    "gpu": dict(env="hopper", algo="d2ac", delay="uniform", num_envs=128, updates_per_step=8,
                hidden="256,256,256", iterations=50, batch_size=256, buffer_size=1_000_000, warmup_steps=10_000,
                runs_per_device=4, total_runs=8, repeats=5),
}
SIZE_KEYS = ("env", "algo", "delay", "num_envs", "updates_per_step", "hidden", "iterations", "batch_size",
             "buffer_size", "warmup_steps")
FORCE_FLAG = "--xla_force_host_platform_device_count"


# ------------------------------------------------------------------------------------------ subprocesses

def probe_main() -> None:
    """Prints what this process's JAX sees: platform, device count and kind (one JSON line)."""
    import jax

    devices = jax.devices()
    client = getattr(devices[0], "client", None)
    print(json.dumps({"platform": devices[0].platform, "count": len(devices), "kind": devices[0].device_kind,
                      "platform_version": getattr(client, "platform_version", ""),
                      "cpu_count": os.cpu_count()}))


def worker_main(spec: dict, out_path: str) -> None:
    """One measurement on every device this process sees (which must be ``spec['devices']``)."""
    t_start = time.perf_counter()
    import jax
    import numpy as np

    from d2ac_jax.config import TrainConfig
    from d2ac_jax.sweep import make_sweep
    from d2ac_jax.trainer import make_train

    n, runs = spec["devices"], spec["runs"]
    devices = jax.devices()
    if len(devices) != n:
        raise SystemExit(f"worker: expected {n} device(s), JAX sees {len(devices)}: {devices}")
    hidden = tuple(int(h) for h in spec["hidden"].split(","))
    cfg = TrainConfig(env=spec["env"], algo=spec["algo"], obs_delay=spec["delay"], num_envs=spec["num_envs"],
                      updates_per_step=spec["updates_per_step"], hidden=hidden, batch_size=spec["batch_size"],
                      buffer_size=spec["buffer_size"], warmup_steps=spec["warmup_steps"], num_seeds=runs,
                      seed=spec["seed"])
    iters = spec["iterations"]
    t = {}

    t0 = time.perf_counter()
    sweep = make_sweep(make_train(cfg), runs, iters)
    t["build_s"] = time.perf_counter() - t0
    if sweep.devices != n:
        raise SystemExit(f"worker: make_sweep shards {runs} runs over {sweep.devices} device(s), not {n}")

    t0 = time.perf_counter()
    state = sweep.init(sweep.run_keys(spec["seed"]))
    jax.block_until_ready(state)
    t["init_s"] = time.perf_counter() - t0  # compile of init + warm-up scan
    used = {d for x in jax.tree.leaves(state) for d in x.sharding.device_set}
    if len(used) != n:
        raise SystemExit(f"worker: the state lives on {len(used)} device(s), not {n}")

    t0 = time.perf_counter()
    lowered = sweep.run.lower(state)
    t["lower_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    run = lowered.compile()
    t["compile_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    state, metrics = run(state)  # untimed: first call (allocations, donation set-up)
    jax.block_until_ready((state, metrics))
    t["first_chunk_s"] = time.perf_counter() - t0

    chunks = []
    for _ in range(spec["repeats"]):
        t0 = time.perf_counter()
        state, metrics = run(state)
        jax.block_until_ready((state, metrics))
        chunks.append(time.perf_counter() - t0)
    loss = np.asarray(jax.device_get(metrics["critic_loss"]))
    finite = bool(np.all(np.isfinite(loss)))
    if not finite:
        raise SystemExit(f"worker: non-finite critic loss after the timed chunks: {loss}")

    updates = iters * spec["updates_per_step"]
    chunk = statistics.median(chunks)
    result = dict(spec, chunk_s=chunks, chunk_median_s=chunk, chunk_min_s=min(chunks),
                  s_per_update=chunk / updates, s_per_update_per_run=chunk / updates / runs,
                  updates_per_s_all_runs=updates * runs / chunk,
                  env_steps_per_s_all_runs=iters * spec["num_envs"] * runs / chunk,
                  sweep_devices=sweep.devices, state_devices=len(used), finite=finite,
                  device_kind=devices[0].device_kind, platform=devices[0].platform, jax=jax.__version__,
                  precision=jax.config.jax_default_matmul_precision or "default",
                  worker_wall_s=time.perf_counter() - t_start, **t)
    with open(out_path, "w") as f:
        json.dump(result, f)


def _self_cmd(*args) -> list[str]:
    return [sys.executable, os.path.abspath(__file__), *args]


def probe(env: dict) -> dict:
    p = subprocess.run(_self_cmd("--_probe"), env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"device probe failed:\n{p.stderr}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def device_env(base: dict, platform: str, n: int, probed: dict) -> tuple[dict, str]:
    """Environment of a subprocess that sees exactly ``n`` devices, and a description of how."""
    env = dict(base)
    if platform == "cpu":
        flags = [f for f in env.get("XLA_FLAGS", "").split() if not f.startswith(FORCE_FLAG)]
        env["XLA_FLAGS"] = " ".join(flags + [f"{FORCE_FLAG}={n}"])
        env["JAX_PLATFORMS"] = "cpu"
        return env, f"XLA_FLAGS={FORCE_FLAG}={n}"
    if platform in ("gpu", "cuda", "rocm"):
        visible = base.get("CUDA_VISIBLE_DEVICES")
        ids = [v for v in visible.split(",") if v.strip()] if visible else [str(i) for i in range(probed["count"])]
        env["CUDA_VISIBLE_DEVICES"] = ",".join(ids[:n])
        return env, f"CUDA_VISIBLE_DEVICES={env['CUDA_VISIBLE_DEVICES']}"
    raise SystemExit(f"restricting the device count per subprocess is implemented for cpu and gpu, not {platform}")


def measure(spec: dict, env: dict) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "result.json")
        t0 = time.perf_counter()
        p = subprocess.run(_self_cmd("--_worker", json.dumps(spec), "--_out", out), env=env, cwd=REPO)
        if p.returncode != 0:
            raise SystemExit(f"measurement {spec} failed (exit {p.returncode})")
        with open(out) as f:
            result = json.load(f)
    result["subprocess_wall_s"] = time.perf_counter() - t0
    return result


# ------------------------------------------------------------------------------------------ report

def table(title, meta_line, header, rows):
    print(f"\n### {title}\n{meta_line}\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(r) + " |", flush=True)


def report(mode: str, results: list[dict], meta_line: str, sizes: str) -> None:
    base = min(results, key=lambda r: r["devices"])
    nb, tb = base["devices"], base["s_per_update"]
    rows = []
    for r in results:
        n, tn = r["devices"], r["s_per_update"]
        eff = tb / tn if mode == "weak" else nb * tb / (n * tn)
        r["efficiency"] = eff
        r["speedup"] = tb / tn if mode == "strong" else n * tb / (nb * tn)  # throughput vs baseline
        rows.append([str(n), str(r["runs"]), str(r["runs"] // n), f"{r['chunk_median_s']:.3f}",
                     f"{tn * 1e3:.2f}", f"{r['s_per_update_per_run'] * 1e6:.0f}",
                     f"{r['updates_per_s_all_runs']:,.0f}", f"{r['speedup']:.2f}x", f"{eff:.2f}",
                     f"{r['compile_s']:.1f}", f"{r['init_s']:.1f}"])
    what = ("weak scaling: runs per device fixed, efficiency t_b / t_n" if mode == "weak" else
            "strong scaling: total runs fixed, efficiency n_b t_b / (n t_n)")
    table(f"{what} (baseline {nb} device(s)); {sizes}", meta_line,
          ["devices", "runs", "runs/device", "chunk s (median)", "ms per update (all runs)", "us per update per run",
           "updates/s (all runs)", "throughput vs baseline", "efficiency", "compile s", "init s"], rows)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gpu", action="store_true", help="hopper at real sizes (default: CPU-tiny point env)")
    p.add_argument("--devices", default="1,2,4,8", help="comma-separated device counts (default 1,2,4,8)")
    p.add_argument("--mode", default="weak,strong", help="weak, strong or both (default weak,strong)")
    p.add_argument("--runs-per-device", type=int, help="weak scaling: runs per device (cpu 2, gpu 4)")
    p.add_argument("--total-runs", type=int, help="strong scaling: runs in all (cpu 8, gpu 8)")
    p.add_argument("--env", help="cpu point, gpu hopper")
    p.add_argument("--algo", help="d2ac")
    p.add_argument("--delay", help="obs delay spec (uniform)")
    p.add_argument("--num-envs", type=int, help="cpu 4, gpu 128")
    p.add_argument("--updates-per-step", type=int, help="cpu 2, gpu 8")
    p.add_argument("--hidden", help="comma-separated widths (cpu 32,32, gpu 256,256,256)")
    p.add_argument("--iterations", type=int, help="iterations per chunk (cpu 20, gpu 50)")
    p.add_argument("--batch-size", type=int, help="cpu 64, gpu 256")
    p.add_argument("--buffer-size", type=int, help="transitions per run (cpu 10000, gpu 1000000)")
    p.add_argument("--warmup-steps", type=int, help="cpu 200, gpu 10000")
    p.add_argument("--repeats", type=int, help="timed chunks per measurement (5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="write every measurement as JSON")
    p.add_argument("--_probe", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--_worker", help=argparse.SUPPRESS)
    p.add_argument("--_out", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args._probe:
        return probe_main()
    if args._worker:
        return worker_main(json.loads(args._worker), args._out)

    preset = PRESETS["gpu" if args.gpu else "cpu"]
    s = {k: (getattr(args, k) if getattr(args, k) is not None else v) for k, v in preset.items()}
    try:
        counts = [int(x) for x in args.devices.split(",") if x.strip()]
    except ValueError:
        p.error(f"--devices: expected comma-separated integers, got {args.devices!r}")
    modes = [m.strip() for m in args.mode.split(",") if m.strip()]
    if not counts or any(n < 1 for n in counts) or len(set(counts)) != len(counts):
        p.error(f"--devices: distinct positive counts needed, got {args.devices!r}")
    if not modes or set(modes) - {"weak", "strong"}:
        p.error(f"--mode: weak and/or strong, got {args.mode!r}")
    for key in ("runs_per_device", "total_runs", "num_envs", "updates_per_step", "iterations", "repeats"):
        if s[key] < 1:
            p.error(f"--{key.replace('_', '-')}: must be >= 1, got {s[key]}")
    if "strong" in modes:
        bad = [n for n in counts if s["total_runs"] % n]
        if bad:
            p.error(f"--total-runs {s['total_runs']} is not divisible by device count(s) {bad}: make_sweep would "
                    f"shard over gcd(runs, devices) < n of them")
    counts.sort()

    base_env = dict(os.environ)
    probed = probe(base_env)
    platform = probed["platform"]
    if platform != "cpu" and max(counts) > probed["count"]:
        p.error(f"--devices {args.devices}: this process sees {probed['count']} {platform} device(s)")
    cmd = shlex.join(["python", "experiments/bench_scaling.py", *argv])
    print(f"# d2ac-jax scaling benchmark ({'GPU' if args.gpu else 'CPU'} sizes): device {probed['kind']} "
          f"({platform}), {probed['count']} visible, {probed['cpu_count']} CPU core(s)", flush=True)
    print(f"command: {cmd}", flush=True)
    if platform == "cpu" and max(counts) > (probed["cpu_count"] or 1):
        print(f"note: {max(counts)} virtual CPU devices on {probed['cpu_count']} core(s): counts beyond the "
              f"core count share the same cores, so expect no scaling there", flush=True)

    sizes = {k: s[k] for k in SIZE_KEYS}
    cache, results = {}, {m: [] for m in modes}
    t_all = time.perf_counter()
    for mode in modes:
        for n in counts:
            runs = s["runs_per_device"] * n if mode == "weak" else s["total_runs"]
            if (n, runs) not in cache:  # the same measurement serves both modes
                env, how = device_env(base_env, platform, n, probed)
                spec = dict(sizes, devices=n, runs=runs, repeats=s["repeats"], seed=args.seed)
                print(f"[{mode}] {n} device(s), {runs} runs ({how}) ...", file=sys.stderr, flush=True)
                cache[(n, runs)] = dict(measure(spec, env), restricted_by=how)
                r = cache[(n, runs)]
                print(f"[{mode}] {n} device(s), {runs} runs: {r['s_per_update'] * 1e3:.2f} ms/update, compile "
                      f"{r['compile_s']:.1f} s, subprocess {r['subprocess_wall_s']:.0f} s", file=sys.stderr,
                      flush=True)
            results[mode].append(dict(cache[(n, runs)], mode=mode))
    total = time.perf_counter() - t_all

    first = next(iter(cache.values()))
    metas = {(r["device_kind"], r["platform"], r["jax"], r["precision"]) for r in cache.values()}
    meta_line = "; ".join(f"device {k} ({pl}), jax {j}, matmul precision {pr}" for k, pl, j, pr in sorted(metas))
    how = ("devices per measurement: fresh subprocess with XLA_FLAGS=" + FORCE_FLAG + "=n" if platform == "cpu"
           else "devices per measurement: fresh subprocess with CUDA_VISIBLE_DEVICES = first n GPUs")
    meta_line += f"; {how}; command: `{cmd}`"
    size_line = (f"{first['env']} {first['algo']} ({first['delay']} obs delay), {first['num_envs']} envs x "
                 f"{first['updates_per_step']} updates per vector step per run, hidden {first['hidden']}, batch "
                 f"{first['batch_size']}, {first['iterations']} iterations per chunk, median of {s['repeats']} chunks")
    for mode in modes:
        report(mode, results[mode], meta_line, size_line)
    print(f"\n(total {total:.0f} s for {len(cache)} measurement(s), each in its own subprocess)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"command": cmd, "platform": platform, "probe": probed, "sizes": sizes,
                       "total_s": total, "results": [r for m in modes for r in results[m]]}, f, indent=1)


if __name__ == "__main__":
    main()
