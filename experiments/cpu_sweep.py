"""The CPU seed sweep: pendulum under a gamma observation delay, 8 seeds, on a CPU.

    python experiments/cpu_sweep.py --out results/cpu_sweep          # about 5 min on 2 idle cores
    python experiments/cpu_sweep.py --out results/cpu_sweep --table-only

Runs, one process each, with ``configs/pendulum.yaml`` (20,848 env steps =
18,848 updates per seed): D2AC and SAC under the gamma delay, SAC without a
delay, each with ``--seeds 8``; plus the uniform random policy under the delay
(``experiments/random_policy.py``). Each run's whole-process wall time goes
to ``OUT/process_seconds.json``; its checkpoints are removed once it has
finished (results keep logs, not checkpoints). Finished runs are skipped.
Writes ``OUT/RESULTS.md`` (final evaluation return, mean +/- s.e.m. over
seeds, and wall time) and ``OUT/curves_pendulum.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from d2ac_jax.evaluation import mean_and_sem  # noqa: E402

SEEDS = 8
# name -> (label, train flags)
RUNS = {
    "pendulum_d2ac_gamma": ("D2AC, gamma delay", ["--algo", "d2ac", "--delay", "gamma"]),
    "pendulum_sac_gamma": ("SAC, gamma delay", ["--algo", "sac", "--delay", "gamma"]),
    "pendulum_sac_none": ("SAC, no delay", ["--algo", "sac", "--delay", "none"]),
}
RANDOM = "random_gamma.json"


def _finished(directory: str) -> bool:
    path = os.path.join(directory, "summary.json")
    return os.path.exists(path) and json.load(open(path)).get("finished", False)


def run_all(out: str) -> None:
    times_path = os.path.join(out, "process_seconds.json")
    times = json.load(open(times_path)) if os.path.exists(times_path) else {}
    for name, (_, flags) in RUNS.items():
        directory = os.path.join(out, name)
        if _finished(directory):
            print(f"== {name}: finished, skipped", flush=True)
            continue
        shutil.rmtree(directory, ignore_errors=True)  # an unfinished run starts afresh: its time must be whole
        cmd = [sys.executable, "-m", "d2ac_jax.train", "--env", "pendulum", *flags, "--seeds", str(SEEDS),
               "--out", directory, "--no-tensorboard"]
        print(f"== {name}: {' '.join(cmd[1:])}", flush=True)
        t0 = time.time()
        if subprocess.call(cmd) != 0:
            raise SystemExit(f"error: {name} failed")
        times[name] = round(time.time() - t0, 1)
        shutil.rmtree(os.path.join(directory, "checkpoints"), ignore_errors=True)
        with open(times_path, "w") as f:
            json.dump(times, f, indent=2)
    if not os.path.exists(os.path.join(out, RANDOM)):
        with open(os.path.join(out, RANDOM), "w") as f:
            subprocess.check_call([sys.executable, os.path.join(HERE, "random_policy.py"), "--env", "pendulum",
                                   "--delay", "gamma", "--seeds", str(SEEDS)], stdout=f)


def cpu_name() -> str:
    """The CPU's model name (Linux), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or "unknown CPU"


def table(out: str) -> str:
    times_path = os.path.join(out, "process_seconds.json")
    times = json.load(open(times_path)) if os.path.exists(times_path) else {}
    rows = ["| policy | eval return (mean ± s.e.m., 8 seeds) | whole process |", "|---|---|---|"]
    random = json.load(open(os.path.join(out, RANDOM)))
    rows.append(f"| uniform random, gamma delay | {random['return_mean']:.1f} ± {random['return_sem']:.1f} | - |")
    summary = {}
    for name, (label, _) in RUNS.items():
        path = os.path.join(out, name, "summary.json")
        if not os.path.exists(path):
            continue
        summary = json.load(open(path))
        mean, sem = mean_and_sem(summary["eval_return_per_seed"])
        wall = f"{times[name] / 60:.1f} min" if name in times else "-"
        rows.append(f"| {label} | {mean:.1f} ± {sem:.1f} | {wall} |")
    budget = (f"{summary.get('env_steps', 0):,} env steps = {summary.get('updates', 0):,} updates per seed"
              if summary else "")
    return "\n".join(["# CPU seed sweep: pendulum, 8 seeds", "",
                      f"Final evaluation return ({budget}); device {summary.get('device', '?')}, "
                      f"jax {summary.get('jax', '?')}, {os.cpu_count()} cores ({cpu_name()}).", "",
                      *rows, "", "![learning curves](curves_pendulum.png)", ""])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results/cpu_sweep")
    parser.add_argument("--table-only", action="store_true")
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    if not args.table_only:
        run_all(args.out)
    from d2ac_jax.plot import plot_runs

    have = [os.path.join(args.out, n) for n in RUNS if os.path.exists(os.path.join(args.out, n, "eval.jsonl"))]
    if have:
        plot_runs(have, os.path.join(args.out, "curves_pendulum.png"), title="pendulum, 8 seeds, 2-core CPU")
    with open(os.path.join(args.out, "RESULTS.md"), "w") as f:
        f.write(table(args.out))
    print(f"wrote {os.path.join(args.out, 'RESULTS.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
