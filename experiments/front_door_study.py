"""Long runs of one task against the front door's targets: a table and the learning curves.

    python experiments/front_door_study.py --out results/front_door
    python experiments/front_door_study.py --out results/pendulum_uniform --target none --title "pendulum, uniform delay"

Reads every run directory under ``--out`` (each ``python -m d2ac_jax.train --env hopper
--delay uniform --seeds 4 ...``, e.g. started on a GPU by ``experiments/study_gpu.sh
start-train``) and writes ``OUT/RESULTS.md`` and ``OUT/curves.png``. Per run: the final
evaluation return (mean ± s.e.m. over seeds), the seed-mean curve's best and the mean of its
last ``LAST`` evaluations, the critic's mean Q at the last training log (seed mean;
how far the target looks ahead shows in it), and whether both targets hold: final >= ``TARGET`` (the paper's
Hopper uniform D2AC; ``--target``) and last-``LAST`` mean >= ``STEADY`` x best (for positive returns).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import textwrap

import numpy as np
import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from d2ac_jax.config import ALGORITHMS, PAPER_SDR, LearnerConfig, TrainConfig, load_yaml  # noqa: E402
from d2ac_jax.evaluation import mean_and_sem  # noqa: E402
from d2ac_jax.plot import curve  # noqa: E402
from d2ac_jax.run_log import read_jsonl  # noqa: E402

TARGET = 2827.0  # paper, Table 1: D2AC on Hopper under the uniform delay
LAST, STEADY = 5, 0.9


# Learner keys a label names already (or that a row never varies by hand).
_NAMED = {"algo", "sdr_law", "sdr_unapplied", "sdr_return", "lr_schedule"}


def _plain(value):
    return list(value) if isinstance(value, (list, tuple)) else value


def tuned(c: dict) -> str:
    """``key=value`` for each learner hyperparameter in which the run's config differs from its
    env's ``configs/<env>.yaml`` over the learner's own defaults (``LearnerConfig``'s: the official
    ones but the law), e.g. ``policy_delay=1``; "" when there is no such file. The learner's
    defaults, not the trainer's: a run's label stays the same when a trainer default changes
    (``sdr_input=in_flight`` names the in-flight input, default or not)."""
    path = os.path.join(os.path.dirname(HERE), "configs", f"{c.get('env')}.yaml")
    if not os.path.exists(path):
        return ""
    keys = [f.name for f in dataclasses.fields(LearnerConfig) if f.name not in _NAMED]
    if not trains_sdr_target(c):
        keys = [k for k in keys if k not in PAPER_SDR]  # the SDR keys do nothing there
    learner = {f.name: f.default for f in dataclasses.fields(LearnerConfig)}
    base = dataclasses.asdict(load_yaml(path, base=TrainConfig(**learner)))
    return " ".join(f"{k}={_plain(c[k])}".replace(" ", "") for k in keys
                    if k in c and _plain(c[k]) != _plain(base[k]))


def trains_sdr_target(c: dict) -> bool:
    """Whether the run of config ``c`` trains an SDR target that its law shapes: an algorithm
    with one, under some delay (without any, every law gives the same target)."""
    algo = c.get("algo", "d2ac")
    undelayed = c.get("obs_delay") == "none" and c.get("action_delay") == "none"
    return algo in ALGORITHMS and ALGORITHMS[algo].sdr and not undelayed


def label(directory: str) -> str:
    """``law/unapplied[/return] NxU[ lr linear][ key=value ...]`` from the run's ``config.yaml``
    (written at its start); an algorithm without an SDR target (or another trainer's, e.g.
    ``brax_sac``), or a run without delays (where every law gives the same target), by its
    name instead of the law. ``key=value``: the hyperparameters that differ from ``configs/<env>.yaml``
    over the learner's defaults (:func:`tuned`)."""
    with open(os.path.join(directory, "config.yaml")) as f:
        c = yaml.safe_load(f)
    algo = c.get("algo", "d2ac")
    if trains_sdr_target(c):
        law = f"{c.get('sdr_law', 'send')}/{c.get('sdr_unapplied', 'fallback')}"
        law += "" if c.get("sdr_return", "single") == "single" else f"/{c['sdr_return']}"
        law += "" if algo == "d2ac" else f" {algo}"
    else:
        law = algo
    lr = "" if c.get("lr_schedule", "constant") == "constant" else f" lr {c['lr_schedule']}"
    changed = tuned(c) if algo in ALGORITHMS else ""
    return f"{law} {c['num_envs']}x{c['updates_per_step']}{lr}" + (f" {changed}" if changed else "")


def last_q(directory: str) -> float | None:
    """Seed mean of ``q_mean`` in the last training log (``train.jsonl``), or None without one."""
    rows = [r for r in read_jsonl(os.path.join(directory, "train.jsonl")) if "q_mean" in r]
    if not rows:
        return None
    last = max(r["env_steps"] for r in rows)
    return float(np.mean([r["q_mean"] for r in rows if r["env_steps"] == last]))


def run_stats(directory: str) -> dict:
    """The numbers of one row; ``final`` is (mean, sem) over seeds at the last evaluation."""
    steps, mean, sem, seeds = curve(directory)
    path = os.path.join(directory, "summary.json")  # written at the end: a running or killed run has none
    summary = json.load(open(path)) if os.path.exists(path) else {}
    final = mean_and_sem(summary["eval_return_per_seed"]) if summary.get("finished") else None
    best = int(np.argmax(mean))
    last = float(np.mean(mean[-LAST:]))
    return {"label": label(directory), "seeds": seeds, "updates": summary.get("updates"),
            "wall_s": summary.get("wall_time_s"), "final": final, "best": float(mean[best]),
            "best_at": int(steps[best]), "last": last,
            "steady": last / float(mean[best]) if mean[best] > 0 else None, "q": last_q(directory),
            "curve": (steps, mean, sem)}


def row(s: dict, target: float | None) -> str:
    fin = "unfinished" if s["final"] is None else f"{s['final'][0]:.1f} ± {s['final'][1]:.1f}"
    steady = "-" if s["steady"] is None else f"{s['steady']:.2f}"
    wall = "-" if s["wall_s"] is None else f"{s['wall_s']:.0f}"
    updates = "-" if s["updates"] is None else f"{s['updates']:,}"
    q = "-" if s["q"] is None else f"{s['q']:.1f}"
    cells = [s["label"], s["seeds"], updates, fin, f"{s['last']:.1f}",
             f"{s['best']:.1f} at {s['best_at'] / 1e6:.2f}M", steady, q, wall]
    if target is not None:
        met = s["final"] is not None and s["final"][0] >= target and (s["steady"] or 0) >= STEADY
        cells.append("yes" if met else "no")
    return "| " + " | ".join(str(c) for c in cells) + " |"


def table(stats: list[dict], target: float | None = TARGET) -> str:
    head = (f"| run (law/unapplied layout) | seeds | updates | final | last {LAST} (seed mean) | best (seed mean) "
            f"at env steps | last {LAST} / best | critic Q, last log | training s |")
    if target is not None:
        head += f" final >= {target:.0f} and last {LAST} >= {STEADY} x best |"
    rule = "|---" * (head.count("|") - 1) + "|"
    return "\n".join([head, rule, *(row(s, target) for s in stats)])


def figure(stats: list[dict], path: str, target: float | None, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for s in stats:
        steps, mean, sem = s["curve"]
        ax.plot(steps, mean, label="\n".join(textwrap.wrap(s["label"], 48)))  # long labels fit the axes
        ax.fill_between(steps, mean - sem, mean + sem, alpha=0.2)
    if target is not None:
        ax.axhline(target, color="k", ls="--", lw=0.8, label=f"target {target:.0f}")
    ax.set_xlabel("env steps per seed")
    ax.set_ylabel("eval return (mean ± s.e.m.)")
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results/front_door")
    parser.add_argument("--target", default=str(TARGET), help="final return to reach, or 'none' (default: %(default)s)")
    parser.add_argument("--title", default="hopper, uniform delay")
    args = parser.parse_args(argv)
    try:
        target = None if args.target == "none" else float(args.target)
    except ValueError:
        raise SystemExit(f"error: --target {args.target!r} is not a number or 'none'") from None
    dirs = sorted(os.path.join(args.out, n) for n in os.listdir(args.out)
                  if os.path.isfile(os.path.join(args.out, n, "eval.jsonl")))
    if not dirs:
        raise SystemExit(f"error: no run directory with an eval.jsonl under {args.out}")
    stats = [run_stats(d) for d in dirs]
    figure(stats, os.path.join(args.out, "curves.png"), target, args.title)
    with open(os.path.join(args.out, "RESULTS.md"), "w") as f:
        f.write(f"# {args.title}\n\nMean ± s.e.m. over seeds.\n\n" + table(stats, target)
                + "\n\n![learning curves](curves.png)\n")
    print(f"wrote {os.path.join(args.out, 'RESULTS.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
