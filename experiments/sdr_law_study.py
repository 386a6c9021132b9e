"""Which SDR target learns best: ``sdr_law`` x ``sdr_unapplied`` x ``sdr_return`` x envs x delays x seeds.

    python experiments/sdr_law_study.py --out results/sdr_law --envs hopper \\
        --variants send/fallback,arrival/fallback,arrival/fallback/nstep
    python experiments/sdr_law_study.py --out results/sdr_law --table-only

Each (env, law, unapplied-window handling, return) is ONE training program, its four
delays x four seeds side by side (``python -m d2ac_jax.train --delays ...``),
at the wide layout (4096 envs x 204 updates per vector step; the configs' is 256x13; another
with ``--layout NxU``) and the paper's input (``sdr_input: obs``; ``--input in_flight`` for the
trainer's default) for 2.04e5 updates per run, evaluated every chunk. Finished run directories
(``OUT/<env>_<law>_<unapplied>[_nstep][_<layout>][_in-flight][_<tag>]``) are skipped and unfinished ones resumed, so
the script can be run again after a stop. ``--quick`` is a CPU smoke run.

The tables (``OUT/RESULTS.md``) give the final evaluation return and the mean
of each seed's last 3 evaluations, mean +/- s.e.m. over seeds, per env, delay
and variant, the best within one s.e.m. in bold, and each variant's final
margin over ``send/fallback`` (the paper's target; another with ``--baseline``) against the combined s.e.m.; ``curves_<env>.png`` has one panel per delay.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys

import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from d2ac_jax.config import SDR_LAWS, SDR_RETURNS, SDR_UNAPPLIED  # noqa: E402
from d2ac_jax.evaluation import mean_and_sem  # noqa: E402
from d2ac_jax.plot import curve  # noqa: E402
from d2ac_jax.run_log import read_jsonl  # noqa: E402

DELAYS = ("gamma", "uniform", "double_gaussian", "constant:5")
BASELINE = "send/fallback"
LATE = 3  # evaluations averaged in the second table: steadier than the final one alone
LAYOUT = "4096x204"  # the study's layout (the configs' is 256x13: --layout 256x13)
INPUT = "obs"  # the study's input, the paper's (the trainer's default is in_flight: --input in_flight)
UPDATES = 204_000  # per run, in 10 chunks, each followed by an evaluation
WARMUP_STEPS, WINDOW = 10_000, 14  # the hopper/walker2d configs' warm-up; uniform's SDR window


def layout_flags(layout: str) -> list[str]:
    """Train flags for ``NxU``: N envs x U updates per vector step, 10 chunks of about UPDATES / 10 updates."""
    try:
        n, u = (int(x) for x in layout.split("x"))
        assert n > 0 and u > 0
    except (ValueError, AssertionError):
        raise SystemExit(f"error: --layout {layout!r} is not NxU with positive integers (e.g. 1024x51)") from None
    chunk = max(1, round(UPDATES / 10 / u))  # iterations
    warmup = max(math.ceil(WARMUP_STEPS / n), WINDOW)
    if warmup > chunk:  # the trainer counts the warm-up in total_steps: fewer chunks would run
        raise SystemExit(f"error: --layout {layout}: its warm-up ({warmup} vector steps) is longer than a chunk "
                         f"({chunk}); use fewer updates per vector step")
    return ["--num-envs", str(n), "--set", f"updates_per_step={u}", "--set", f"log_every={chunk * n}",
            "--total-steps", str(10 * chunk * n), "--eval-every", str(chunk * n)]


QUICK = ["--num-envs", "8", "--set", "updates_per_step=1", "--set", "log_every=400", "--total-steps", "1200",
         "--eval-every", "400", "--set", "hidden=[16]", "--set", "warmup_steps=100", "--set", "buffer_size=2000",
         "--set", "batch_size=16", "--set", "episode_length=50", "--set", "eval_episodes=2"]


def parse_variants(text: str) -> list[str]:
    """``LAW/HANDLING[/RETURN]`` items; RETURN ``single`` (the default) is left out of the label."""
    out = []
    for v in text.split(","):
        parts = v.strip().split("/")
        law, unapplied, ret = (parts + ["single"])[:3] if len(parts) in (2, 3) else ("", "", "")
        if law not in SDR_LAWS or unapplied not in SDR_UNAPPLIED or ret not in SDR_RETURNS:
            raise SystemExit(f"error: variant {v!r} is not LAW/HANDLING[/RETURN] with LAW in {', '.join(SDR_LAWS)}, "
                             f"HANDLING in {', '.join(SDR_UNAPPLIED)} and RETURN in {', '.join(SDR_RETURNS)}")
        out.append(f"{law}/{unapplied}" + ("" if ret == "single" else f"/{ret}"))
    return out


def run_dir(out: str, env: str, variant: str, suffix: str = "") -> str:
    """``OUT/<env>_<law>_<unapplied>[_nstep][_<suffix>]``."""
    return os.path.join(out, f"{env}_{variant.replace('/', '_')}{'_' + suffix if suffix else ''}")


def run_suffix(layout: str, tag: str, sdr_input: str = INPUT) -> str:
    """What names a run's layout (when not the wide one), its input (when not the observation
    alone) and extra flags (``--tag``) in its directory."""
    if tag and not re.fullmatch(r"[A-Za-z0-9.+-]+", tag):
        raise SystemExit(f"error: --tag {tag!r}: use letters, digits, '.', '+' and '-' only")
    parts = ("" if layout == LAYOUT else layout, "" if sdr_input == INPUT else sdr_input.replace("_", "-"), tag)
    return "_".join(p for p in parts if p)


def finished(directory: str) -> bool:
    path = os.path.join(directory, "summary.json")
    return os.path.exists(path) and json.load(open(path)).get("finished", False)


def train(out: str, env: str, variant: str, flags: list[str], seeds: int, suffix: str = "",
          sdr_input: str = INPUT) -> int:
    directory = run_dir(out, env, variant, suffix)
    if finished(directory):
        print(f"== {os.path.basename(directory)}: finished, skipped", flush=True)
        return 0
    law, unapplied, *rest = variant.split("/")
    if os.path.isdir(os.path.join(directory, "checkpoints")):
        cmd = ["--resume", directory]
    else:
        cmd = ["--env", env, "--delays", ",".join(DELAYS), "--seeds", str(seeds), "--set", f"sdr_law={law}",
               "--set", f"sdr_unapplied={unapplied}", "--set", f"sdr_return={rest[0] if rest else 'single'}",
               "--set", f"sdr_input={sdr_input}", *flags, "--out", directory]
    print(f"== {os.path.basename(directory)}: {' '.join(cmd)}", flush=True)
    return subprocess.call([sys.executable, "-m", "d2ac_jax.train", *cmd])


def eval_rows(directory: str) -> list[dict]:
    """A run's evaluation rows, each naming its delay (a run of one delay names none in its rows:
    its config's ``obs_delay`` is theirs)."""
    rows = read_jsonl(os.path.join(directory, "eval.jsonl"))
    if any("delay" not in r for r in rows):
        with open(os.path.join(directory, "config.yaml")) as f:
            delay = yaml.safe_load(f)["obs_delay"]
        rows = [{"delay": delay, **r} for r in rows]
    return rows


def final_returns(directory: str, last: int = 1, upto: int | None = None) -> dict[str, list[float]]:
    """delay -> each seed's return averaged over its ``last`` evaluations (1: the final one) after at
    most ``upto`` updates (None: all)."""
    rows = [r for r in eval_rows(directory) if upto is None or r["updates"] <= upto]
    steps = sorted({r["env_steps"] for r in rows})[-last:]
    per: dict[tuple[str, int], list[float]] = {}
    for r in rows:
        if r["env_steps"] in steps:
            per.setdefault((r["delay"], r["seed"]), []).append(r["return_mean"])
    out: dict[str, list[float]] = {}
    for (delay, _), values in sorted(per.items()):
        out.setdefault(delay, []).append(sum(values) / len(values))
    return out


def evaluated_updates(directory: str, upto: int | None = None) -> int:
    """The updates of a run's last evaluation (at most ``upto``: the budget its cells show), else its
    summary's updates."""
    done = [r["updates"] for r in read_jsonl(os.path.join(directory, "eval.jsonl"))
            if "updates" in r and (upto is None or r["updates"] <= upto)]
    if done:
        return max(done)
    with open(os.path.join(directory, "summary.json")) as f:
        return json.load(f).get("updates", 0)


def cell(mean: float, sem: float, bold: bool) -> str:
    text = f"{mean:.1f} ± {sem:.1f}"
    return f"**{text}**" if bold else text


def run_dirs(out: str, env: str, variants: list[str], references: dict[str, list[str]]) -> dict[str, list[str]]:
    """label -> run directories with an ``eval.jsonl``: the study's variants, then ``env``'s references.

    A reference may span several directories (a program split by delays, as the paper
    table's ``<env>_<algo>_part<i>``): its delays are read from each.
    """
    dirs = {v: [run_dir(out, env, v)] for v in variants}
    dirs.update({label.split(":", 1)[1]: d for label, d in references.items() if label.split(":", 1)[0] == env})
    return {v: d for v, d in dirs.items() if all(os.path.exists(os.path.join(x, "eval.jsonl")) for x in d)}


def returns_of(directories: list[str], last: int = 1, upto: int | None = None) -> dict[str, list[float]]:
    """:func:`final_returns` of each directory, merged by delay (each delay from one directory)."""
    merged: dict[str, list[float]] = {}
    for directory in directories:
        for delay, values in final_returns(directory, last, upto).items():
            if delay in merged:
                raise SystemExit(f"error: delay {delay} is in more than one of {', '.join(directories)}")
            merged[delay] = values
    return merged


def stats_table(header: str, dirs: dict[str, list[str]], stats: dict, upto: int | None = None) -> list[str]:
    """One markdown table: a row per variant, ``mean ± sem`` per delay, bold within one s.e.m. of the best.

    A row is unfinished when a run of it stopped before its end; with ``upto``, a row whose runs
    ended (finished) before ``upto`` updates names its budget."""
    have = list(dirs)
    lines = [f"| {header} | " + " | ".join(DELAYS) + " |", "|---|" + "---|" * len(DELAYS)]
    for v in have:
        row = []
        for d in DELAYS:
            if d not in stats[v]:
                row.append("-")
                continue
            best = max(stats[u][d][0] for u in have if d in stats[u])
            best_sem = next(stats[u][d][1] for u in have if d in stats[u] and stats[u][d][0] == best)
            m, s = stats[v][d]
            row.append(cell(m, s, m >= best - best_sem))
        steps = min(evaluated_updates(x, upto) for x in dirs[v])
        ended = all(finished(x) for x in dirs[v])
        reached = ended if upto is None else steps >= upto
        short = "" if reached else f"{'' if ended else 'unfinished, '}{steps} updates"
        lines.append(f"| {v}{f' ({short})' if short else ''} | " + " | ".join(row) + " |")
    return lines


def matching(label: str, names) -> str | None:
    """``label`` if it is one of ``names``, else the first name it begins (``send/fallback`` finds
    ``send/fallback obs 256x13``), else None."""
    if label in names:
        return label
    return next((v for v in names if v.startswith(label + " ")), None)


def table(out: str, envs: list[str], variants: list[str], references: dict[str, list[str]],
          upto: int | None = None, baseline: str = BASELINE) -> str:
    lines = []
    for env in envs:
        dirs = run_dirs(out, env, variants, references)
        have = list(dirs)
        if not have:
            continue
        stats = {v: {d: mean_and_sem(r) for d, r in returns_of(dirs[v], 1, upto).items()} for v in have}
        late = {v: {d: mean_and_sem(r) for d, r in returns_of(dirs[v], LATE, upto).items()} for v in have}
        lines += [f"### {env}", "", *stats_table("variant (law/unapplied[/return][/layout][/tag])", dirs, stats, upto),
                  ""]
        lines += [f"Mean of each seed's last {LATE} evaluations:", "",
                  *stats_table(f"variant, last {LATE}", dirs, late, upto)]
        base = matching(baseline, have)
        if base is not None:
            lines += ["", f"Final return's margin over {base} (difference of means / combined s.e.m.; "
                      "> 1: ahead):", "", "| variant | " + " | ".join(DELAYS) + " |", "|---|" + "---|" * len(DELAYS)]
            for v in have:
                if v == base:
                    continue
                row = []
                for d in DELAYS:
                    if d not in stats[v] or d not in stats[base]:
                        row.append("-")
                        continue
                    (m, s), (mb, sb) = stats[v][d], stats[base][d]
                    row.append(f"{m - mb:+.0f} ({(m - mb) / max(math.hypot(s, sb), 1e-9):+.1f})")
                lines.append(f"| {v} | " + " | ".join(row) + " |")
        lines += ["", f"![learning curves]({f'curves_{env}.png'})", ""]
    return "\n".join(lines)


def figure(out: str, env: str, variants: list[str], references: dict[str, list[str]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dirs = run_dirs(out, env, variants, references)
    have = list(dirs)
    if not have:
        return
    fig, axes = plt.subplots(1, len(DELAYS), figsize=(4 * len(DELAYS), 3.2), sharey=True)
    for ax, d in zip(axes, DELAYS):
        for i, v in enumerate(have):  # a variant keeps its colour in panels where another has no runs
            for directory in dirs[v]:
                try:
                    steps, mean, sem, _ = curve(directory, delay=d, rows=eval_rows(directory))
                except ValueError:  # not this directory's delay
                    continue
                break
            else:
                continue
            ax.plot(steps, mean, label=v, color=f"C{i % 10}")
            ax.fill_between(steps, mean - sem, mean + sem, alpha=0.2, color=f"C{i % 10}")
        ax.set_title(f"{env}, {d}")
        ax.set_xlabel("env steps")
    axes[0].set_ylabel("eval return (mean ± s.e.m.)")
    handles = {}  # every variant once, also one without runs in the last panel
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    axes[-1].legend(list(handles.values()), list(handles), fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, f"curves_{env}.png"), dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results/sdr_law")
    parser.add_argument("--envs", default="hopper,walker2d")
    parser.add_argument("--variants", default="send/fallback,arrival/fallback,hindsight/fallback")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--layout", default=LAYOUT, metavar="NxU",
                        help=f"envs x updates per vector step, {UPDATES:,} updates per run (default {LAYOUT}); "
                             "other layouts' run directories end in _NxU")
    parser.add_argument("--input", default=INPUT, choices=("obs", "in_flight"),
                        help=f"sdr_input of the runs (default {INPUT}, the paper's; other inputs' run directories "
                             "end in _in-flight)")
    parser.add_argument("--quick", action="store_true", help="CPU smoke sizes (toy env unless --envs says)")
    parser.add_argument("--table-only", action="store_true")
    parser.add_argument("--reference", action="append", default=[], metavar="ENV:LABEL=DIR",
                        help="a finished run directory of the same delays and seeds to put beside the variants "
                             "(e.g. the paper table's send/fallback runs); repeatable, and a label given "
                             "twice reads its delays from each directory (a program split in parts)")
    parser.add_argument("--tag", default="", help="names runs trained with extra flags (after --) in their directories")
    parser.add_argument("--updates", type=int, metavar="N",
                        help="tables at a budget: each run's evaluations up to N updates (RESULTS_<N>.md; "
                             "a run that stopped short of N is marked unfinished)")
    parser.add_argument("--baseline", default=BASELINE, metavar="LABEL",
                        help=f"the variant or reference label the margin table compares with (default {BASELINE}, "
                             "the paper's target)")
    parser.add_argument("train_flags", nargs="*", help="after --: more flags for d2ac_jax.train, after the layout's "
                                                       "(e.g. -- --set critic_lr=3e-4); needs --tag")
    args = parser.parse_args(argv)
    envs = args.envs.split(",")
    variants = parse_variants(args.variants)
    references = {}
    for item in args.reference:
        label, sep, directory = item.partition("=")
        if not sep or ":" not in label or not os.path.isfile(os.path.join(directory, "eval.jsonl")):
            raise SystemExit(f"error: --reference {item!r} is not ENV:LABEL=DIR with DIR/eval.jsonl")
        references.setdefault(label, []).append(directory)
    os.makedirs(args.out, exist_ok=True)
    rc = 0
    if not args.table_only:
        if args.train_flags and not args.tag:
            raise SystemExit("error: extra train flags need --tag NAME, so their runs get their own directories")
        suffix = run_suffix(LAYOUT if args.quick else args.layout, args.tag, args.input)
        flags = (QUICK if args.quick else layout_flags(args.layout)) + args.train_flags
        for env in envs:
            for v in variants:
                rc = max(rc, train(args.out, env, v, flags, args.seeds, suffix, args.input))
    all_variants = sorted({v for v in variants} | {
        name.split("_", 1)[1].replace("_", "/") for name in os.listdir(args.out)
        if os.path.isdir(os.path.join(args.out, name)) and name.split("_", 1)[0] in envs})
    known = set(all_variants) | {label.split(":", 1)[1] for label in references}
    if args.baseline != BASELINE and matching(args.baseline, known) is None:
        raise SystemExit(f"error: --baseline {args.baseline!r} is none of the variants and references "
                         f"({', '.join(sorted(known))})")
    upto = args.updates
    # first: it refuses a delay found in two parts
    body = table(args.out, envs, all_variants, references, upto, args.baseline)
    if upto is None:
        for env in envs:
            figure(args.out, env, all_variants, references)
    name = "RESULTS.md" if upto is None else f"RESULTS_{upto}.md"
    at = "the last evaluation" if upto is None else f"the last evaluation at or before {upto:,} updates"
    with open(os.path.join(args.out, name), "w") as f:
        f.write("# SDR target laws: final evaluation return\n\n"
                f"Mean ± s.e.m. over seeds at {at}; bold: within one s.e.m. of the best.\n"
                + "".join(f"Reference {label}: {', '.join(d)}.\n" for label, d in references.items()) + "\n"
                + body)
    print(f"wrote {os.path.join(args.out, name)}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
