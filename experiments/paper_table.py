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

Envs: ``--envs`` defaults to hopper,walker2d, the tasks with runs in results/paper;
the paper's other tasks are asked for by name (``--envs ant,humanoid,reacher``; PAPER holds
every number of the paper's Tables 1 and 3 for all five). An env without runs yet gets '-'
in its columns of ours, no learning-curve table and no figure.

Target: the SDR algorithms (d2ac, sac_sdr) train the paper's SDR target by default
(``--target paper``: PAPER_SDR_FLAGS, i.e. ``config.PAPER_SDR``, in their flags, whatever the
trainer's default law). ``--target default`` gives them no such flags, so they train the
trainer's defaults, in run directories ``OUT/<env>_<algo>_default`` beside the paper target's;
the other algorithms have no SDR target and share one directory under either. Each row's
method names its target when it is not the paper's (``row_labels``: the keys of the run's
``config.yaml`` that differ from PAPER_SDR, e.g. ``D2AC (default target: sdr_law=hindsight,
sdr_input=in_flight)``).
``--dry-run`` prints the training arguments each program would get and trains nothing.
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
from d2ac_jax.config import ALGORITHMS, PAPER_SDR, load_run_config  # noqa: E402
from d2ac_jax.envs.registry import ENV_NAMES  # noqa: E402
from d2ac_jax.plot import curve  # noqa: E402
from d2ac_jax.run_log import read_jsonl  # noqa: E402

ALGOS = ("d2ac", "dsac", "sac", "sac_sdr", "sac_aug", "bpql")
DELAYS = ("gamma", "uniform", "double_gaussian", "constant:5")
# The default --envs: the tasks with committed runs in results/paper (the others of PAPER_ENVS
# are asked for by name, so that a table of the committed runs stays as it is).
ENVS = ("hopper", "walker2d")
# Which SDR target the SDR algorithms (d2ac, sac_sdr) train: the paper's (config.PAPER_SDR,
# named in their flags) or the trainer's defaults (no flags; own run directories).
TARGETS = ("paper", "default")
ALGO_NAMES = {"d2ac": "D2AC", "dsac": "DSAC", "sac": "SAC", "sac_sdr": "SAC+SDR", "sac_aug": "State Aug-MLP",
              "bpql": "BPQL"}
DELAY_NAMES = {"gamma": "Gamma", "uniform": "Uniform", "double_gaussian": "Double Gaussian",
               "constant:5": "Constant 5"}

# The paper's tasks (its Tables 1 and 3, Gymnasium MuJoCo v4), in its column order.
PAPER_ENVS = ("walker2d", "hopper", "ant", "humanoid", "reacher")
# Methods of the paper's tables that this trainer does not implement: kept so that PAPER is
# the whole of Tables 1 and 3, though no row of our table shows them (rows are --algos).
PAPER_ONLY_NAMES = {"vdpo": "VDPO", "ad_sac": "AD-SAC", "dcac": "DCAC"}

# The paper's Tables 1 and 3 (1M global steps, 8 seeds, Gymnasium MuJoCo v4) as printed, one
# tuple of (mean, s.e.m.) per method in the column order of PAPER_ENVS. Table 3 (the ablation:
# SAC and SAC+SDR) has only the gamma and double-Gaussian delays; its D2AC row repeats Table 1's.
# Table 2 (DFBT, MuJoCo v2 tasks) is another env version and is left out.
_PAPER_ROWS = {
    "gamma": {
        "vdpo": ((3596.3, 1342.8), (1279.4, 280.4), (2541.5, 833.1), (4539.9, 1749.2), (-5.5, 1.8)),
        "ad_sac": ((3710.0, 1087.5), (1193.3, 293.0), (1187.1, 657.1), (2405.4, 1218.3), (-5.3, 0.6)),
        "sac_aug": ((3703.3, 503.4), (2753.1, 571.7), (2459.0, 396.1), (1030.4, 181.5), (-3.9, 0.5)),
        "bpql": ((2365.1, 880.1), (2414.9, 447.3), (1070.5, 220.6), (77.2, 1.5), (-7.2, 1.6)),
        "dcac": ((3229.4, 923.2), (3159.7, 334.5), (1057.9, 617.7), (4836.3, 74.6), (-9.9, 2.9)),
        "d2ac": ((4584.5, 595.6), (3331.0, 323.4), (2856.8, 421.1), (4847.2, 675.8), (-4.3, 0.5)),
        "sac": ((2020.7, 1208.8), (1574.4, 767.5), (60.9, 148.4), (109.9, 34.6), (-9.0, 3.2)),
        "sac_sdr": ((3376.9, 576.7), (3184.5, 140.6), (771.6, 246.2), (538.6, 98.1), (-5.7, 0.7)),
    },
    "double_gaussian": {
        "vdpo": ((2181.7, 1324.5), (611.6, 217.4), (1206.8, 499.6), (2581.7, 1239.4), (-6.3, 2.0)),
        "ad_sac": ((1613.7, 880.3), (528.8, 290.9), (244.6, 153.5), (1425.8, 1084.0), (-7.0, 0.9)),
        "sac_aug": ((2624.9, 911.5), (2731.1, 446.0), (1788.8, 348.0), (714.2, 123.2), (-4.8, 1.1)),
        "bpql": ((517.3, 88.3), (752.5, 465.9), (791.2, 325.5), (272.2, 162.6), (-11.7, 1.4)),
        "dcac": ((3608.6, 212.9), (2915.4, 399.0), (330.8, 127.8), (2950.5, 1381.8), (-8.6, 1.9)),
        "d2ac": ((4680.8, 741.7), (3091.1, 284.0), (1778.8, 105.3), (4023.9, 722.6), (-4.8, 0.3)),
        "sac": ((190.8, 262.6), (277.7, 149.0), (-173.6, 278.6), (88.7, 11.3), (-10.9, 1.2)),
        "sac_sdr": ((3052.1, 733.9), (1628.2, 1094.5), (-18.9, 4.1), (673.4, 156.2), (-8.3, 3.8)),
    },
    "uniform": {
        "vdpo": ((1039.4, 524.8), (326.1, 138.7), (1635.0, 418.9), (2143.9, 1011.1), (-8.5, 2.7)),
        "ad_sac": ((1030.2, 359.2), (327.7, 89.7), (455.8, 318.1), (2302.4, 1039.4), (-8.8, 1.2)),
        "sac_aug": ((2568.2, 1154.8), (1904.7, 506.6), (1621.3, 253.8), (638.5, 54.0), (-4.9, 0.8)),
        "bpql": ((360.6, 70.6), (546.9, 253.4), (465.2, 359.2), (116.9, 51.1), (-12.4, 2.1)),
        "dcac": ((736.2, 474.9), (856.8, 633.3), (449.8, 185.9), (888.2, 233.4), (-9.9, 1.7)),
        "d2ac": ((4266.8, 523.6), (2827.3, 235.9), (1700.4, 188.8), (3862.1, 613.5), (-4.8, 0.4)),
    },
    "constant:5": {
        "vdpo": ((3589.2, 1458.7), (1912.5, 439.5), (4057.2, 2041.7), (4950.0, 1201.4), (-5.1, 1.5)),
        "ad_sac": ((3713.2, 943.1), (2129.7, 635.5), (3391.2, 1014.4), (3650.0, 1546.9), (-5.1, 0.5)),
        "sac_aug": ((3355.7, 793.7), (2828.4, 802.7), (2171.1, 185.4), (708.1, 60.6), (-5.1, 0.5)),
        "bpql": ((4250.3, 409.9), (3224.4, 607.9), (5458.4, 167.5), (5181.4, 519.0), (-5.2, 2.1)),
        "dcac": ((4320.3, 432.9), (3364.6, 163.8), (2629.8, 417.9), (5213.0, 199.8), (-7.7, 2.0)),
        "d2ac": ((4564.2, 377.4), (2947.8, 235.8), (3002.2, 245.6), (5280.1, 517.2), (-5.2, 0.6)),
    },
}
# ``PAPER[(env, delay)][algo] = (mean, s.e.m.)`` of the final return, for env in PAPER_ENVS.
PAPER = {(env, delay): {algo: row[k] for algo, row in rows.items()}
         for delay, rows in _PAPER_ROWS.items() for k, env in enumerate(PAPER_ENVS)}

QUICK = dict(envs=("point",), algos=("d2ac", "sac"), delays=("constant:1", "gamma"), seeds=2, total_steps=1200,
             extra=["--set", "hidden=[32,32]", "--set", "episode_length=20", "--num-envs", "4",
                    "--set", "warmup_steps=100", "--set", "log_every=200", "--eval-every", "400",
                    "--set", "eval_episodes=4", "--set", "batch_size=32", "--set", "buffer_size=4000",
                    "--set", "critic_lr=0.001", "--set", "policy_lr=0.001", "--set", "init_log_alpha=-2.0"])


def program_stem(env: str, algo: str, target: str = "paper") -> str:
    """The run directory name of (env, algo)'s program: ``<env>_<algo>``, and
    ``<env>_<algo>_default`` for an SDR algorithm trained with ``target`` "default", so that
    its runs and the paper target's lie side by side in one OUT. An algorithm without an SDR
    target trains the same under either target and keeps one directory."""
    if target not in TARGETS:
        raise ValueError(f"unknown target {target!r}; choose one of {', '.join(TARGETS)}")
    return f"{env}_{algo}" + ("_default" if target == "default" and ALGORITHMS[algo].sdr else "")


def run_groups(envs, algos, delays, per_program: int | None = None, out: str | None = None,
               target: str = "paper") -> list[tuple[str, str, tuple[str, ...], str]]:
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

    ``target`` "default" names the SDR algorithms' directories ``<env>_<algo>_default``
    (``..._default_part<i>``), see :func:`program_stem`.
    """
    delays = tuple(delays)
    groups = []
    for env in envs:
        for algo in algos:
            stem = program_stem(env, algo, target)
            found = _programs_on_disk(out, stem) if out else []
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
                new = [(env, algo, parts[0], stem)]
            else:
                first = 1 + max((index for index, *_ in found), default=0)
                new = [(env, algo, part, f"{stem}_part{first + i}") for i, part in enumerate(parts)]
            if kept and (len(kept) > 1 or new):
                print(f"{env} x {algo}: the runs already in {out} keep their delays ({_describe(kept)})"
                      + (f"; the rest go to {_describe(new)}" if new else ""), flush=True)
            groups += kept + new
    return groups


def _describe(groups) -> str:
    return "; ".join(f"{name}: {','.join(ds)}" for *_, ds, name in groups)


def _programs_on_disk(out: str, stem: str) -> list[tuple[int, str, tuple[str, ...]]]:
    """``(part index, run dir name, delays of its config.yaml)`` of the programs named ``stem``
    (``program_stem``) under ``out``, in order of the index: 0 for the whole program's ``stem``,
    i for ``<stem>_part<i>``."""
    import yaml

    pattern = re.compile(rf"{re.escape(stem)}(?:_part(\d+))?")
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
               total_steps: int | None, target: str = "paper") -> list[str]:
    """``d2ac_jax.train`` arguments that start one program afresh: an SDR algorithm's with
    PAPER_SDR_FLAGS under ``target`` "paper", without them (the trainer's defaults) under "default"."""
    pin = ALGORITHMS[algo].sdr and target == "paper"
    args = ["--env", env, "--algo", algo, "--delays", ",".join(delays), "--seeds", str(seeds), "--out", run_dir,
            *(PAPER_SDR_FLAGS if pin else ()), *extra]
    return args + (["--total-steps", str(total_steps)] if total_steps else [])


def _resumable(run_dir: str) -> bool:
    checkpoints = os.path.join(run_dir, "checkpoints")
    return os.path.isdir(checkpoints) and bool(os.listdir(checkpoints))


def program_args(group, out: str, seeds: int, total_steps: int | None, extra: list[str],
                 target: str = "paper") -> list[str] | None:
    """The ``d2ac_jax.train`` arguments that continue ``group``: ``--resume DIR`` when it has a
    checkpoint, else those that start it afresh; None when it has finished."""
    env, algo, delays, name = group
    run_dir = os.path.join(out, name)
    summary = _summary(run_dir)
    if summary and summary.get("finished"):
        return None
    if _resumable(run_dir):
        return ["--resume", run_dir]
    return start_args(env, algo, delays, seeds, run_dir, extra, total_steps, target)


def dry_run(groups, out: str, seeds: int, total_steps: int | None, extra: list[str],
            target: str = "paper") -> None:
    """Prints, per program, the training arguments a run of this command would give it
    (``would run NAME: ARGS``, or ``NAME: finished``); trains, writes and removes nothing."""
    for group in groups:
        args = program_args(group, out, seeds, total_steps, extra, target)
        print(f"{group[3]}: finished" if args is None else f"would run {group[3]}: {' '.join(args)}", flush=True)


def train_groups(groups, out: str, seeds: int, total_steps: int | None, extra: list[str],
                 time_limit: float | None, min_left: float = 60.0, target: str = "paper") -> bool:
    """Trains (or resumes) every group; returns True when all have finished.

    A group is started (or resumed) only while at least ``min_left`` seconds
    of ``time_limit`` remain: on a machine whose checkpoints will not
    survive the command, set it to a program's whole duration so that no
    program is begun that cannot finish. ``target``: see :func:`start_args`.
    """
    from d2ac_jax import train as train_cli

    started = time.time()
    for group in groups:
        name = group[3]
        run_dir = os.path.join(out, name)
        summary = _summary(run_dir)
        if summary and summary.get("finished"):
            continue
        remaining = None if time_limit is None else time_limit - (time.time() - started)
        if remaining is not None and remaining < min_left:
            continue
        if _resumable(run_dir):
            if extra or total_steps:
                print(f"{name}: resumed with its own config.yaml (the arguments after -- and --total-steps "
                      "apply to programs started afresh)", flush=True)
        elif os.path.exists(run_dir):  # died before its first checkpoint: start it again
            import shutil

            shutil.rmtree(run_dir)
        args = program_args(group, out, seeds, total_steps, extra, target)
        if remaining is not None:
            args += ["--time-limit", str(int(remaining))]
        # paper_gpu.sh reads the names of the programs run from these "== NAME:" lines.
        print(f"== {name}: {' '.join(args)}", flush=True)
        code = train_cli.main(args)
        if code not in (0,):
            print(f"{name}: exit code {code}", flush=True)
    return all_finished(groups, out)


def target_diff(run_dir: str) -> dict | None:
    """``{key: value}`` of the SDR target keys (those of PAPER_SDR) in which the run's
    ``config.yaml`` differs from the paper's target: {} for the paper's, None without a
    ``config.yaml`` (not started). A key the file lacks counts as the paper's
    (``config.load_run_config``): such runs were written before the key existed."""
    path = os.path.join(run_dir, "config.yaml")
    if not os.path.exists(path):
        return None
    cfg = load_run_config(path)
    return {k: getattr(cfg, k) for k in PAPER_SDR if getattr(cfg, k) != PAPER_SDR[k]}


def row_labels(groups, out: str, target: str = "paper") -> dict[str, str]:
    """``{algo: method column text}`` for the algorithms of ``groups``, naming the SDR target
    each row trained: the plain name (``D2AC``) when every run directory of the row holds the
    paper's target (or has not started, under ``target`` "paper"); else the name with the keys
    that differ from PAPER_SDR read from the run directories' ``config.yaml``, e.g.
    ``D2AC (default target: sdr_law=hindsight, sdr_input=in_flight)`` (``D2AC (default target)`` before any has
    started; "paper" for a directory of the default target that holds the paper's)."""
    labels: dict[str, str] = {}
    found: dict[str, list[str]] = {}
    for _, algo, _, name in groups:
        labels[algo] = ALGO_NAMES.get(algo, algo)
        if algo not in ALGORITHMS or not ALGORITHMS[algo].sdr:
            continue
        diff = target_diff(os.path.join(out, name))
        text = None if diff is None else ", ".join(f"{k}={v}" for k, v in diff.items()) or "paper"
        seen = found.setdefault(algo, [])
        if text is not None and text not in seen:
            seen.append(text)
    for algo, seen in found.items():
        if target == "paper" and all(t == "paper" for t in seen):
            continue
        head = "default target" if target == "default" else "target"
        labels[algo] += f" ({head}: {'; '.join(seen)})" if seen else f" ({head})"
    return labels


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


def markdown(results: dict, envs, algos, delays, labels: dict | None = None) -> str:
    """The final-return table (ours beside the paper's), the D2AC-vs-SAC check and D2AC against
    each other method. ``labels``: method column text per algorithm (``row_labels``; default
    the plain names). An env without runs gets '-' in its columns of ours."""
    names = {a: ALGO_NAMES.get(a, a) for a in algos}
    names.update(labels or {})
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
            lines.append(f"| {DELAY_NAMES.get(delay, delay)} | {names[algo]} | "
                         + " | ".join(cells) + " | " + " | ".join(paper) + " |")
    relabelled = [names[a] for a in algos if names[a] != ALGO_NAMES.get(a, a)]
    if relabelled:  # the checks name methods by their plain names: say which rows those are
        lines += ["", "Below, each method is the row of that name above: " + "; ".join(relabelled) + "."]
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
                        lines.append(f"| {env} | {delay} | {names[algo]} | {m[0]:.1f} | {m[1]:.1f} | "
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


def curves_markdown(curves: dict, envs, algos, delays, labels: dict | None = None) -> str:
    """Per (env, algorithm) that has evaluations, one table: mean ± s.e.m. over seeds at each evaluation.

    ``curves`` as ``read_curves`` gives them. Rows are the evaluations' env steps (with the updates
    done by then), one column per delay; the parts of a split program are merged. ``labels``: the
    method names (``row_labels``); an env without evaluations gets no table.
    """
    labels = labels or {}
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
            lines = [f"{env}, {labels.get(algo, ALGO_NAMES.get(algo, algo))}:", "",
                     "| env steps | updates | " + " | ".join(delays) + " |", "|---|---|" + "---|" * len(delays)]
            for step in sorted(cells):
                done = updates[step]
                lines.append(f"| {step:,} | {'-' if done is None else f'{done:,}'} | "
                             + " | ".join(cells[step].get(delay, "-") for delay in delays) + " |")
            blocks.append("\n".join(lines) + "\n")
    return "\n".join(blocks)


def plot_curves(curves: dict, out: str, envs, delays, labels: dict | None = None) -> list[str]:
    """One PNG per env and delay that has curves, a line per algorithm (``curves`` as
    ``read_curves`` gives them; ``labels`` the legend's method names, ``row_labels``)."""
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
                name = (labels or {}).get(algo, ALGO_NAMES.get(algo, algo))
                line, = ax.plot(steps, mean, label=f"{name} ({seeds} seeds)")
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


def plot_env_panels(curves: dict, out: str, envs, delays, labels: dict | None = None) -> list[str]:
    """One figure per env that has curves, ``curves_<env>.png``: a panel per delay (two columns),
    a line per algorithm, mean ± s.e.m. over seeds (``curves`` as ``read_curves`` gives them;
    ``labels`` the legend's method names, ``row_labels``)."""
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
                name = (labels or {}).get(algo, ALGO_NAMES.get(algo, algo))
                line, = ax.plot(steps, mean, label=f"{name} ({seeds} seeds)")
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
    p.add_argument("--envs", default=",".join(ENVS),
                   help=f"comma-separated envs (default {','.join(ENVS)}; the paper's: {','.join(PAPER_ENVS)})")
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
    p.add_argument("--target", choices=TARGETS, default="paper",
                   help="SDR target of d2ac and sac_sdr: the paper's (config.PAPER_SDR, the default) or the "
                        "trainer's defaults, in run directories OUT/<env>_<algo>_default")
    p.add_argument("--dry-run", action="store_true",
                   help="print the training arguments each program would get; train and write nothing")
    p.add_argument("train_args", nargs=argparse.REMAINDER, help="after --: extra python -m d2ac_jax.train flags")
    args = p.parse_args(argv)
    extra = [a for a in args.train_args if a != "--"]
    if args.quick:
        envs, algos, delays = QUICK["envs"], QUICK["algos"], QUICK["delays"]
        seeds, total, extra = QUICK["seeds"], QUICK["total_steps"], QUICK["extra"] + extra
    else:
        envs, algos, delays = (tuple(x.split(",")) for x in (args.envs, args.algos, args.delays))
        seeds, total = args.seeds, args.total_steps
    bad_envs = [e for e in envs if e not in ENV_NAMES]
    if bad_envs:  # a factory spec (FILE.py:FACTORY) would not make a run directory name
        p.error(f"--envs: unknown env(s) {','.join(bad_envs)}; choose from {','.join(ENV_NAMES)} "
                f"(the paper's tasks: {','.join(PAPER_ENVS)})")
    unknown = set(algos) - set(ALGOS)
    if unknown:
        p.error(f"unknown algorithm(s) {sorted(unknown)}; choose from {','.join(ALGOS)}")
    for d in delays:
        try:
            delays_lib.get(d)
        except ValueError as e:
            p.error(str(e))
    if args.delays_per_program is not None and args.delays_per_program < 1:
        p.error("--delays-per-program must be >= 1")
    if args.dry_run and args.table_only:
        p.error("--dry-run and --table-only: give one")
    groups = run_groups(envs, algos, delays, args.delays_per_program, out=args.out, target=args.target)
    if args.dry_run:
        dry_run(groups, args.out, seeds, total, extra, args.target)
        return 0
    os.makedirs(args.out, exist_ok=True)
    done = (all_finished(groups, args.out) if args.table_only else
            train_groups(groups, args.out, seeds, total, extra, args.time_limit, args.min_left, args.target))
    curves = read_curves(groups, args.out)
    results = collect(curves)
    labels = row_labels(groups, args.out, args.target)
    with open(os.path.join(args.out, "RESULTS.md"), "w") as f:
        f.write("# Final evaluation return, mean ± s.e.m. over seeds\n\n")
        f.write(f"Command: python experiments/paper_table.py {' '.join(argv if argv is not None else sys.argv[1:])}\n\n")
        if not done:
            f.write("**Not all runs have finished: numbers below are from the last evaluation so far.**\n\n")
        f.write(markdown(results, envs, algos, delays, labels))
        f.write("\n## Programs\n\n")
        f.write(programs_markdown(groups, args.out))
        f.write("\n## Learning curves\n\nEvaluation return, mean ± s.e.m. over seeds, at each evaluation.\n\n")
        f.write(curves_markdown(curves, envs, algos, delays, labels))
    plot_curves(curves, args.out, envs, delays, labels)
    plot_env_panels(curves, args.out, envs, delays, labels)
    print(f"{'all runs finished' if done else 'runs left: run again to continue'}; "
          f"table in {os.path.join(args.out, 'RESULTS.md')}")
    return 0 if done else 3


if __name__ == "__main__":
    sys.exit(main())
