"""The paper's comparisons from real runs: algorithms x delays x envs x seeds.

    python experiments/paper_table.py --out results/paper --time-limit 540      # GPU, repeat until done
    python experiments/paper_table.py --quick --out /tmp/paper                  # CPU smoke run

At the issue's minimum of 2e5 updates per run (20 env steps per update):

    python experiments/paper_table.py --out results/paper --time-limit 560 --min-left 500 -- \
        --num-envs 256 --set updates_per_step=13 --total-steps 4000000 --set log_every=256000 \
        --eval-every 500000

(16 runs per program, 4096 envs per vector step in all. One evaluation, 16
runs x 10 episodes vmapped, runs until the longest episode has ended, so the
curves get 9 points, not one per chunk. Measured: hopper x d2ac took two
commands on an H200, 536 s + 347 s (611 s of training and evaluation,
results/paper/RESULTS.md), more than one 10-minute command: run it twice back to back
on one machine, which keeps the checkpoint, or split it with
``--delays-per-program 2``. hopper x sac fit one command: 493 s, 378.6 s of
training and evaluation.)
A program's checkpoints hold its replay buffers (16 x 1e6 transitions),
so resume it on the machine that wrote them; on a machine that does not keep
them between commands, ``--min-left`` (above: 500 s of the command's 560)
makes a command start only the programs it can finish. If one whole
program does not fit a command, ``--delays-per-program 2`` splits each into
two programs of 8 runs (the table and plots merge the parts). Run
directories already in OUT keep the delays they hold, whatever the flag;
it splits only the delays that no directory holds yet, so a short command
can run ``--delays-per-program 1`` (one delay, 4 runs) and a later one the
other three as one program.

Each (env, algorithm) is ONE training program: every delay setting and seed
runs side by side (``python -m d2ac_jax.train --delays ...``), in its own run
directory ``OUT/<env>_<algo>`` (BPQL too: each run's look-ahead
round(mean delay) is data, its window padded to the largest). The script is
resumable: finished directories are skipped, unfinished ones resumed from
their last checkpoint, and ``--time-limit`` (seconds for this invocation)
stops cleanly so a GPU job fits its per-command limit; run it again to go on.
Exit code 0 when every run has finished, 3 when some are left.

When all runs are done (or with ``--table-only``) it writes ``OUT/RESULTS.md``:
final evaluation return, mean ± s.e.m. over seeds, best within one s.e.m. of
the best in bold, the paper's numbers beside ours, and per env and delay the
check "D2AC beats SAC by more than the combined s.e.m."
(sqrt(sem_d2ac^2 + sem_sac^2)), the same margin of D2AC against each other
method, and one table of the learning curves per (env, algorithm); plus one
learning-curve figure per env with a panel per delay (``curves_<env>.png``) and
one PNG per env and delay (``curves_<env>_<delay>.png``).
The curves of any run directory can be redrawn with ``python -m d2ac_jax.plot DIR``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from d2ac_jax import delays as delays_lib  # noqa: E402
from d2ac_jax.config import ALGORITHMS, PAPER_SDR  # noqa: E402
from d2ac_jax.plot import curve  # noqa: E402
from d2ac_jax.run_log import read_jsonl  # noqa: E402

ALGOS = ("d2ac", "dsac", "sac", "sac_sdr", "sac_aug", "bpql")
DELAYS = ("gamma", "uniform", "double_gaussian", "constant:5")
ENVS = ("hopper", "walker2d")
ALGO_NAMES = {"d2ac": "D2AC", "dsac": "DSAC", "sac": "SAC", "sac_sdr": "SAC+SDR", "sac_aug": "State Aug-MLP",
              "bpql": "BPQL"}
DELAY_NAMES = {"gamma": "Gamma", "uniform": "Uniform", "double_gaussian": "Double Gaussian",
               "constant:5": "Constant 5"}

# The paper's Tables 1 and 3 (1M global steps, 8 seeds, Gymnasium MuJoCo v4): (mean, s.e.m.).
PAPER = {
    ("walker2d", "gamma"): {"d2ac": (4584.5, 595.6), "sac_aug": (3703.3, 503.4), "bpql": (2365.1, 880.1),
                            "sac": (2020.7, 1208.8), "sac_sdr": (3376.9, 576.7)},
    ("hopper", "gamma"): {"d2ac": (3331.0, 323.4), "sac_aug": (2753.1, 571.7), "bpql": (2414.9, 447.3),
                          "sac": (1574.4, 767.5), "sac_sdr": (3184.5, 140.6)},
    ("walker2d", "double_gaussian"): {"d2ac": (4680.8, 741.7), "sac_aug": (2624.9, 911.5), "bpql": (517.3, 88.3),
                                      "sac": (190.8, 262.6), "sac_sdr": (3052.1, 733.9)},
    ("hopper", "double_gaussian"): {"d2ac": (3091.1, 284.0), "sac_aug": (2731.1, 446.0), "bpql": (752.5, 465.9),
                                    "sac": (277.7, 149.0), "sac_sdr": (1628.2, 1094.5)},
    ("walker2d", "uniform"): {"d2ac": (4266.8, 523.6), "sac_aug": (2568.2, 1154.8), "bpql": (360.6, 70.6)},
    ("hopper", "uniform"): {"d2ac": (2827.3, 235.9), "sac_aug": (1904.7, 506.6), "bpql": (546.9, 253.4)},
    ("walker2d", "constant:5"): {"d2ac": (4564.2, 377.4), "sac_aug": (3355.7, 793.7), "bpql": (4250.3, 409.9)},
    ("hopper", "constant:5"): {"d2ac": (2947.8, 235.8), "sac_aug": (2828.4, 802.7), "bpql": (3224.4, 607.9)},
}

QUICK = dict(envs=("point",), algos=("d2ac", "sac"), delays=("constant:1", "gamma"), seeds=2, total_steps=1200,
             extra=["--set", "hidden=[32,32]", "--set", "episode_length=20", "--num-envs", "4",
                    "--set", "warmup_steps=100", "--set", "log_every=200", "--eval-every", "400",
                    "--set", "eval_episodes=4", "--set", "batch_size=32", "--set", "buffer_size=4000",
                    "--set", "critic_lr=0.001", "--set", "policy_lr=0.001", "--set", "init_log_alpha=-2.0"])


def run_groups(envs, algos, delays, per_program: int | None = None,
               out: str | None = None) -> list[tuple[str, str, tuple[str, ...], str]]:
    """``(env, algo, delays, run dir name)`` per training program.

    Every delay of an (env, algorithm) in one program, or, with
    ``per_program``, in consecutive parts of that many delays (run dirs
    ``<env>_<algo>_part<i>``): smaller programs for a machine whose command
    limit one whole program would not fit.

    With ``out``, the run directories of (env, algorithm) already under
    ``out`` (``<env>_<algo>`` and ``<env>_<algo>_part<i>``, each with the
    delays of its ``config.yaml``) keep the delays they hold, whatever split
    made them; only the delays that none of them holds are split by
    ``per_program``, into parts numbered after the last part on disk. So a
    table redrawn or a program continued with another flag neither misses
    runs nor trains them twice, and a short command can run one part of
    a few delays and a later, longer one the rest as one program.
    """
    delays = tuple(delays)
    groups = []
    for env in envs:
        for algo in algos:
            found = _programs_on_disk(out, env, algo) if out else []
            covered: set[str] = set()
            kept = []
            for _, name, held in found:
                mine = tuple(d for d in held if d in delays and d not in covered)
                if mine:  # a directory whose delays are all held elsewhere (or not asked for) is left out
                    kept.append((env, algo, mine, name))
                    covered.update(mine)
            rest = tuple(d for d in delays if d not in covered)
            n = per_program or len(rest) or 1
            parts = [rest[i:i + n] for i in range(0, len(rest), n)]
            if not found and len(parts) == 1:
                new = [(env, algo, parts[0], f"{env}_{algo}")]
            else:
                first = 1 + max((index for index, *_ in found), default=0)
                new = [(env, algo, part, f"{env}_{algo}_part{first + i}") for i, part in enumerate(parts)]
            if kept and (len(kept) > 1 or new):
                print(f"{env} x {algo}: the runs already in {out} keep their delays ({_describe(kept)})"
                      + (f"; the rest go to {_describe(new)}" if new else ""), flush=True)
            groups += kept + new
    return groups


def _describe(groups) -> str:
    return "; ".join(f"{name}: {','.join(ds)}" for *_, ds, name in groups)


def _programs_on_disk(out: str, env: str, algo: str) -> list[tuple[int, str, tuple[str, ...]]]:
    """``(part index, run dir name, delays of its config.yaml)`` of (env, algo)'s programs under
    ``out``, in order of the index: 0 for the whole program's ``<env>_<algo>``, i for ``..._part<i>``."""
    import yaml

    pattern = re.compile(rf"{re.escape(env)}_{re.escape(algo)}(?:_part(\d+))?")
    found = []
    for name in os.listdir(out) if os.path.isdir(out) else []:
        match = pattern.fullmatch(name)
        path = os.path.join(out, name, "config.yaml")
        if match and os.path.exists(path):
            with open(path) as f:
                cfg = yaml.safe_load(f) or {}
            found.append((int(match.group(1) or 0), name, tuple(cfg.get("delay_sweep") or ())))
    return sorted(found)


def _summary(run_dir: str) -> dict | None:
    path = os.path.join(run_dir, "summary.json")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


# The paper's SDR target, named in each SDR program's flags so that its runs keep it
# whatever the configs' default law is (the arguments after -- come later and win).
PAPER_SDR_FLAGS = tuple(a for key, value in PAPER_SDR.items() for a in ("--set", f"{key}={value}"))


def start_args(env: str, algo: str, delays, seeds: int, run_dir: str, extra: list[str],
               total_steps: int | None) -> list[str]:
    """``d2ac_jax.train`` arguments that start one program afresh."""
    args = ["--env", env, "--algo", algo, "--delays", ",".join(delays), "--seeds", str(seeds), "--out", run_dir,
            *(PAPER_SDR_FLAGS if ALGORITHMS[algo].sdr else ()), *extra]
    return args + (["--total-steps", str(total_steps)] if total_steps else [])


def train_groups(groups, out: str, seeds: int, total_steps: int | None, extra: list[str],
                 time_limit: float | None, min_left: float = 60.0) -> bool:
    """Trains (or resumes) every group; returns True when all have finished.

    A group is started (or resumed) only while at least ``min_left`` seconds
    of ``time_limit`` remain: on a machine whose checkpoints will not
    survive the command, set it to a program's whole duration so that no
    program is begun that cannot finish.
    """
    from d2ac_jax import train as train_cli

    started = time.time()
    for env, algo, delays, name in groups:
        run_dir = os.path.join(out, name)
        summary = _summary(run_dir)
        if summary and summary.get("finished"):
            continue
        remaining = None if time_limit is None else time_limit - (time.time() - started)
        if remaining is not None and remaining < min_left:
            continue
        if os.path.exists(os.path.join(run_dir, "checkpoints")) and os.listdir(os.path.join(run_dir, "checkpoints")):
            args = ["--resume", run_dir]
            if extra or total_steps:
                print(f"{name}: resumed with its own config.yaml (the arguments after -- and --total-steps "
                      "apply to programs started afresh)", flush=True)
        else:
            if os.path.exists(run_dir):  # died before its first checkpoint: start it again
                import shutil

                shutil.rmtree(run_dir)
            args = start_args(env, algo, delays, seeds, run_dir, extra, total_steps)
        if remaining is not None:
            args += ["--time-limit", str(int(remaining))]
        print(f"== {name}: {' '.join(args)}", flush=True)
        code = train_cli.main(args)
        if code not in (0,):
            print(f"{name}: exit code {code}", flush=True)
    return all_finished(groups, out)


def collect(curves: dict) -> dict:
    """``results[(env, delay)][algo] = (mean, sem)`` of the final evaluation return over seeds: the
    last point of each learning curve (``curves`` as ``read_curves`` gives them, so each delay
    comes from the one group that ``run_groups`` gave it)."""
    results: dict = {}
    for (env, algo, delay), (_, mean, sem, *_) in curves.items():
        results.setdefault((env, delay), {})[algo] = (float(mean[-1]), float(sem[-1]))
    return results


def bold_set(cell: dict) -> set:
    """Algorithms whose mean is within one s.e.m. of the best (the paper's bold rule)."""
    if not cell:
        return set()
    best = max(cell, key=lambda a: cell[a][0])
    floor = cell[best][0] - cell[best][1]
    return {a for a, v in cell.items() if v[0] >= floor}


def margin(cell: dict, a: str, b: str) -> tuple[float, float] | None:
    """``(mean_a - mean_b, sqrt(sem_a^2 + sem_b^2))``; None if either is missing."""
    if a not in cell or b not in cell:
        return None
    (ma, sa), (mb, sb) = cell[a], cell[b]
    return ma - mb, math.sqrt(sa**2 + sb**2)


def beats(cell: dict, a: str = "d2ac", b: str = "sac") -> bool | None:
    """Does ``a`` beat ``b`` by more than the combined s.e.m.? None if either is missing."""
    m = margin(cell, a, b)
    return None if m is None else m[0] > m[1]


def reading(cell: dict, a: str, b: str) -> str:
    """Which of ``a`` and ``b`` is ahead by more than the combined s.e.m., in words."""
    m = margin(cell, a, b)
    if m is None:
        return "-"
    diff, combined = m
    if abs(diff) <= combined:
        return "within the combined s.e.m."
    ahead = a if diff > 0 else b
    return f"{ALGO_NAMES.get(ahead, ahead)} ahead"


def programs_markdown(groups, out: str) -> str:
    """One row per program (run directory): how far it got, and where it ran."""
    lines = ["| program | status | env steps per run | updates per run | runs | training wall s | device |",
             "|---|---|---|---|---|---|---|"]
    for _, _, _, name in groups:
        summary = _summary(os.path.join(out, name))
        if summary is None:
            lines.append(f"| {name} | not run | - | - | - | - | - |")
            continue
        cfg = summary.get("config", {})
        runs = len(cfg.get("delay_sweep") or [1]) * cfg.get("num_seeds", 1)
        lines.append(f"| {name} | {'finished' if summary.get('finished') else 'unfinished'} | "
                     f"{summary['env_steps']:,} | {summary['updates']:,} | {runs} | {summary['wall_time_s']} | "
                     f"{summary.get('device', 'not recorded')} |")
    return "\n".join(lines) + "\n"


def all_finished(groups, out: str) -> bool:
    return all((_summary(os.path.join(out, name)) or {}).get("finished") for *_, name in groups)


def markdown(results: dict, envs, algos, delays) -> str:
    lines = ["| Delay | Method | " + " | ".join(f"{e} (ours)" for e in envs) + " | "
             + " | ".join(f"{e} (paper)" for e in envs) + " |",
             "|---|---|" + "---|" * (2 * len(envs))]
    for delay in delays:
        for algo in algos:
            cells, paper = [], []
            for env in envs:
                cell = results.get((env, delay), {})
                if algo in cell:
                    m, s = cell[algo]
                    text = f"{m:.1f} ± {s:.1f}"
                    cells.append(f"**{text}**" if algo in bold_set(cell) else text)
                else:
                    cells.append("-")
                p = PAPER.get((env, delay), {}).get(algo)
                paper.append(f"{p[0]:.1f} ± {p[1]:.1f}" if p else "-")
            lines.append(f"| {DELAY_NAMES.get(delay, delay)} | {ALGO_NAMES.get(algo, algo)} | "
                         + " | ".join(cells) + " | " + " | ".join(paper) + " |")
    lines += ["", "| Env | Delay | D2AC beats SAC by more than the combined s.e.m.? | D2AC | SAC | margin "
              "| combined s.e.m. |", "|---|---|---|---|---|---|---|"]
    for env in envs:
        for delay in delays:
            cell = results.get((env, delay), {})
            verdict, m = beats(cell), margin(cell, "d2ac", "sac")
            fmt = (lambda a: f"{cell[a][0]:.1f} ± {cell[a][1]:.1f}" if a in cell else "-")
            lines.append(f"| {env} | {delay} | {'-' if verdict is None else ('yes' if verdict else 'no')} | "
                         f"{fmt('d2ac')} | {fmt('sac')} | " + ("- | - |" if m is None else f"{m[0]:.1f} | {m[1]:.1f} |"))
    others = [a for a in algos if a not in ("d2ac", "sac")]
    if "d2ac" in algos and others:
        lines += ["", "D2AC against each other method (D2AC's mean minus the other's, and the combined s.e.m.):",
                  "", "| Env | Delay | Method | D2AC - method | combined s.e.m. | reading |", "|---|---|---|---|---|---|"]
        for env in envs:
            for delay in delays:
                cell = results.get((env, delay), {})
                for algo in others:
                    m = margin(cell, "d2ac", algo)
                    if m is not None:
                        lines.append(f"| {env} | {delay} | {ALGO_NAMES.get(algo, algo)} | {m[0]:.1f} | {m[1]:.1f} | "
                                     f"{reading(cell, 'd2ac', algo)} |")
    return "\n".join(lines) + "\n"


def read_curves(groups, out: str) -> dict:
    """``(env, algo, delay) -> (env steps [T], mean [T], s.e.m. [T], seeds, updates [T])`` of the
    evaluation return over seeds, for every delay of every run directory that has evaluations of it.

    Each ``eval.jsonl`` is read once; the final-return table (``collect``), the learning-curve
    tables and the PNGs all draw from this.
    """
    curves = {}
    for env, algo, g_delays, name in groups:
        run_dir = os.path.join(out, name)
        rows = read_jsonl(os.path.join(run_dir, "eval.jsonl"))
        updates = {r["env_steps"]: r.get("updates") for r in rows if r.get("return_mean") is not None}
        for delay in g_delays:
            try:
                steps, mean, sem, seeds = curve(run_dir, delay=delay, rows=rows)
            except ValueError:  # no evaluation of this delay yet
                continue
            curves[env, algo, delay] = (steps, mean, sem, seeds, [updates[s] for s in steps.tolist()])
    return curves


def curves_markdown(curves: dict, envs, algos, delays) -> str:
    """Per (env, algorithm) that has evaluations, one table: mean ± s.e.m. over seeds at each evaluation.

    ``curves`` as ``read_curves`` gives them. Rows are the evaluations' env steps (with the updates
    done by then), one column per delay; the parts of a split program are merged.
    """
    blocks = []
    for env in envs:
        for algo in algos:
            cells: dict = {}  # env steps -> delay -> "mean ± s.e.m."
            updates: dict = {}
            for delay in delays:
                if (env, algo, delay) not in curves:
                    continue
                steps, mean, sem, _, done = curves[env, algo, delay]
                for step, m, e, u in zip(steps.tolist(), mean, sem, done):
                    cells.setdefault(step, {})[delay] = f"{m:.0f} ± {e:.0f}"
                    updates.setdefault(step, u)
            if not cells:
                continue
            lines = [f"{env}, {ALGO_NAMES.get(algo, algo)}:", "",
                     "| env steps | updates | " + " | ".join(delays) + " |", "|---|---|" + "---|" * len(delays)]
            for step in sorted(cells):
                done = updates[step]
                lines.append(f"| {step:,} | {'-' if done is None else f'{done:,}'} | "
                             + " | ".join(cells[step].get(delay, "-") for delay in delays) + " |")
            blocks.append("\n".join(lines) + "\n")
    return "\n".join(blocks)


def plot_curves(curves: dict, out: str, envs, delays) -> list[str]:
    """One PNG per env and delay, a line per algorithm (``curves`` as ``read_curves`` gives them)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for env in envs:
        for delay in delays:
            fig, ax = plt.subplots(figsize=(6, 4))
            drawn = False
            for (c_env, algo, c_delay), (steps, mean, sem, seeds, _) in curves.items():
                if (c_env, c_delay) != (env, delay):
                    continue
                line, = ax.plot(steps, mean, label=f"{ALGO_NAMES.get(algo, algo)} ({seeds} seeds)")
                ax.fill_between(steps, mean - sem, mean + sem, color=line.get_color(), alpha=0.2, linewidth=0)
                drawn = True
            if drawn:
                ax.set_title(f"{env}, {DELAY_NAMES.get(delay, delay)} observation delay")
                ax.set_xlabel("environment steps")
                ax.set_ylabel("evaluation return (mean ± s.e.m.)")
                ax.grid(alpha=0.3)
                ax.legend(fontsize=7)
                fig.tight_layout()
                path = os.path.join(out, f"curves_{env}_{delay.replace(':', '')}.png")
                fig.savefig(path, dpi=110)
                paths.append(path)
            plt.close(fig)
    return paths


def plot_env_panels(curves: dict, out: str, envs, delays) -> list[str]:
    """One figure per env, ``curves_<env>.png``: a panel per delay (two columns), a line per
    algorithm, mean ± s.e.m. over seeds (``curves`` as ``read_curves`` gives them)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    ncols = min(2, len(delays))
    nrows = math.ceil(len(delays) / ncols)
    for env in envs:
        if not any(c_env == env for c_env, *_ in curves):
            continue
        fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 3.6 * nrows), squeeze=False,
                                 sharex=True)
        handles = {}
        for ax, delay in zip(axes.flat, delays):
            for (c_env, algo, c_delay), (steps, mean, sem, seeds, _) in curves.items():
                if (c_env, c_delay) != (env, delay):
                    continue
                line, = ax.plot(steps, mean, label=f"{ALGO_NAMES.get(algo, algo)} ({seeds} seeds)")
                ax.fill_between(steps, mean - sem, mean + sem, color=line.get_color(), alpha=0.2, linewidth=0)
                handles.setdefault(line.get_label(), line)
            ax.set_title(f"{DELAY_NAMES.get(delay, delay)} observation delay", fontsize=10)
            ax.grid(alpha=0.3)
        for ax in axes.flat[len(delays):]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("environment steps")
        for ax in axes[:, 0]:
            ax.set_ylabel("evaluation return")
        fig.suptitle(f"{env}: evaluation return, mean ± s.e.m. over seeds")
        fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=min(6, len(handles)),
                   fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, 0.06, 1, 1))
        path = os.path.join(out, f"curves_{env}.png")
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="directory of the run directories and RESULTS.md")
    p.add_argument("--envs", default=",".join(ENVS))
    p.add_argument("--algos", default=",".join(ALGOS))
    p.add_argument("--delays", default=",".join(DELAYS))
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--delays-per-program", type=int, metavar="N",
                   help="split each (env, algorithm) into programs of N delays (default: all in one); "
                        "run directories already in OUT keep the delays they hold")
    p.add_argument("--total-steps", type=int, help="env steps per run (default: the env config's)")
    p.add_argument("--time-limit", type=float, help="seconds for this invocation; resumable")
    p.add_argument("--min-left", type=float, default=60.0,
                   help="with --time-limit: start or resume a program only with at least this many seconds left")
    p.add_argument("--table-only", action="store_true", help="only (re)write RESULTS.md and the plots")
    p.add_argument("--quick", action="store_true", help="CPU smoke sizes (point env, d2ac and sac)")
    p.add_argument("train_args", nargs=argparse.REMAINDER, help="after --: extra python -m d2ac_jax.train flags")
    args = p.parse_args(argv)
    extra = [a for a in args.train_args if a != "--"]
    if args.quick:
        envs, algos, delays = QUICK["envs"], QUICK["algos"], QUICK["delays"]
        seeds, total, extra = QUICK["seeds"], QUICK["total_steps"], QUICK["extra"] + extra
    else:
        envs, algos, delays = (tuple(x.split(",")) for x in (args.envs, args.algos, args.delays))
        seeds, total = args.seeds, args.total_steps
    unknown = set(algos) - set(ALGOS)
    if unknown:
        p.error(f"unknown algorithm(s) {sorted(unknown)}; choose from {','.join(ALGOS)}")
    for d in delays:
        try:
            delays_lib.get(d)
        except ValueError as e:
            p.error(str(e))
    os.makedirs(args.out, exist_ok=True)
    if args.delays_per_program is not None and args.delays_per_program < 1:
        p.error("--delays-per-program must be >= 1")
    groups = run_groups(envs, algos, delays, args.delays_per_program, out=args.out)
    done = (all_finished(groups, args.out) if args.table_only else
            train_groups(groups, args.out, seeds, total, extra, args.time_limit, args.min_left))
    curves = read_curves(groups, args.out)
    results = collect(curves)
    with open(os.path.join(args.out, "RESULTS.md"), "w") as f:
        f.write("# Final evaluation return, mean ± s.e.m. over seeds\n\n")
        f.write(f"Command: python experiments/paper_table.py {' '.join(argv if argv is not None else sys.argv[1:])}\n\n")
        if not done:
            f.write("**Not all runs have finished: numbers below are from the last evaluation so far.**\n\n")
        f.write(markdown(results, envs, algos, delays))
        f.write("\n## Programs\n\n")
        f.write(programs_markdown(groups, args.out))
        f.write("\n## Learning curves\n\nEvaluation return, mean ± s.e.m. over seeds, at each evaluation.\n\n")
        f.write(curves_markdown(curves, envs, algos, delays))
    plot_curves(curves, args.out, envs, delays)
    plot_env_panels(curves, args.out, envs, delays)
    print(f"{'all runs finished' if done else 'runs left: run again to continue'}; "
          f"table in {os.path.join(args.out, 'RESULTS.md')}")
    return 0 if done else 3


if __name__ == "__main__":
    sys.exit(main())
