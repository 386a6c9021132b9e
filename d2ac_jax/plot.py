"""Learning curves: ``python -m d2ac_jax.plot RUN_DIR [RUN_DIR ...] [-o FILE]``.

One line per run (per delay setting, for a delay-sweep run): the mean over seeds of the evaluation return (from
``eval.jsonl``) against env steps, with a band of one standard error of the
mean over seeds. Writes ``learning_curves.png`` in the first run directory
unless ``-o`` says otherwise.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections import defaultdict

import numpy as np

from d2ac_jax.evaluation import mean_and_sem
from d2ac_jax.run_log import read_jsonl

__all__ = ["curve", "delays_in", "lines", "plot_runs", "main"]


def delays_in(run_dir: str, stream: str = "eval") -> list:
    """The delay settings of a delay-sweep run directory (``[None]`` for a plain run)."""
    rows = read_jsonl(os.path.join(run_dir, f"{stream}.jsonl"))
    return list(dict.fromkeys(r.get("delay") for r in rows)) or [None]


def curve(run_dir: str, metric: str = "return_mean", stream: str = "eval", delay: str | None = None,
          rows: list[dict] | None = None):
    """``(env_steps [T], mean [T], sem [T], num_seeds)`` over the seeds of one run.

    In a delay-sweep directory, ``delay`` picks the setting. ``rows``: the stream's rows, where
    the caller has read them already (several delays of one directory).
    """
    if rows is None:
        rows = read_jsonl(os.path.join(run_dir, f"{stream}.jsonl"))
    if not rows:
        raise ValueError(f"{run_dir}: no {stream}.jsonl rows; is it a d2ac-jax run directory?")
    by_step = defaultdict(list)
    for r in rows:
        if r.get(metric) is not None and r.get("delay") == delay:
            by_step[r["env_steps"]].append(r[metric])
    if not by_step:
        raise ValueError(f"{run_dir}: no {metric!r} values in {stream}.jsonl; "
                         f"columns there: {', '.join(sorted(rows[0]))}")
    steps = np.array(sorted(by_step))
    mean, sem = np.array([mean_and_sem(by_step[s]) for s in steps]).T
    return steps, mean, sem, max(len(by_step[s]) for s in steps)


def _label(run_dir: str, sweep_delay: str | None = None) -> str:
    import yaml

    path = os.path.join(run_dir, "config.yaml")
    if os.path.exists(path):
        with open(path) as f:
            c = yaml.safe_load(f)
        obs = sweep_delay or c["obs_delay"]
        delay = obs if c.get("action_delay", "none") == "none" else f"{obs}+{c['action_delay']}"
        return f"{c['algo']} {c['env']} {delay}"
    return os.path.basename(os.path.normpath(run_dir)) + (f" {sweep_delay}" if sweep_delay else "")


def lines(run_dirs: list[str]) -> list[tuple[str, str | None, str]]:
    """``(run_dir, delay setting or None, label)`` of every line: one per run, or per setting of a
    delay-sweep run. Labels that would be equal (same algorithm, env and delay) get the run
    directory's name too."""
    out = [(d, delay, _label(d, delay)) for d in run_dirs for delay in delays_in(d)]
    same = defaultdict(list)
    for d, _, label in out:
        same[label].append(os.path.abspath(d))

    def tell_apart(d, label):
        if len(same[label]) == 1:
            return label
        # the path below the directories' common parent: "a/run" and "b/run" where both are "run"
        where = os.path.relpath(os.path.abspath(d), os.path.commonpath(same[label]))
        return f"{label} [{os.path.basename(os.path.normpath(d)) if where == '.' else where}]"

    return [(d, delay, tell_apart(d, label)) for d, delay, label in out]


def plot_runs(run_dirs: list[str], out: str, metric: str = "return_mean", title: str | None = None) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for run_dir, delay, label in lines(run_dirs):
        steps, mean, sem, seeds = curve(run_dir, metric, delay=delay)
        line, = ax.plot(steps, mean, label=f"{label} ({seeds} seed{'s' if seeds > 1 else ''})")
        ax.fill_between(steps, mean - sem, mean + sem, color=line.get_color(), alpha=0.25, linewidth=0)
    ax.set_xlabel("environment steps")
    what = "evaluation return" if metric == "return_mean" else f"evaluation {metric}"
    ax.set_ylabel(f"{what} (mean ± s.e.m. over seeds)")
    ax.set_title(title or "learning curves")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    from d2ac_jax.train import python_command

    p = argparse.ArgumentParser(prog=f"{python_command()} -m d2ac_jax.plot", description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", metavar="RUN_DIR")
    p.add_argument("-o", "--out", help="PNG path (default: RUN_DIR/learning_curves.png of the first run)")
    p.add_argument("--metric", default="return_mean", help="eval.jsonl column to plot")
    p.add_argument("--title")
    args = p.parse_args(argv)
    out = args.out or os.path.join(args.runs[0], "learning_curves.png")
    try:
        plot_runs(args.runs, out, args.metric, args.title)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
