"""experiments/paper_table.py: grouping, the bold and 'beats' rules, and a resumable quick run."""

import json
import math
import re
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "experiments"))
import paper_table  # noqa: E402

from d2ac_jax import delays  # noqa: E402
from d2ac_jax.evaluation import mean_and_sem  # noqa: E402
from d2ac_jax.run_log import last_evaluation  # noqa: E402


def test_one_program_per_env_and_algorithm():
    """Every delay of an (env, algorithm) in one program, BPQL's different look-aheads too."""
    groups = paper_table.run_groups(["hopper", "walker2d"], ["d2ac", "bpql"], paper_table.DELAYS)
    assert groups == [(env, algo, paper_table.DELAYS, f"{env}_{algo}") for env in ("hopper", "walker2d")
                      for algo in ("d2ac", "bpql")]
    means = {int(round(float(np.dot(np.arange(len(delays.get(d).pmf)), delays.get(d).pmf))))
             for d in paper_table.DELAYS}
    assert len(means) > 1  # the paper's delays do differ in BPQL's d: one program must hold several


@pytest.mark.parametrize("per_program,parts", [(2, 2), (3, 2), (1, 4), (4, 1), (9, 1)])
def test_delays_split_into_programs_cover_each_delay_once(per_program, parts):
    groups = paper_table.run_groups(["hopper"], ["sac"], paper_table.DELAYS, per_program)
    assert len(groups) == parts
    assert [d for _, _, ds, _ in groups for d in ds] == list(paper_table.DELAYS)
    assert all(len(ds) <= per_program for _, _, ds, _ in groups)
    names = [name for *_, name in groups]
    assert len(set(names)) == parts and (parts > 1 or names == ["hopper_sac"])


def _made(out, name, delay_sweep):
    os.makedirs(out / name)
    (out / name / "config.yaml").write_text("delay_sweep:\n" + "".join(f"- {d}\n" for d in delay_sweep))


def test_runs_on_disk_keep_their_delays_and_the_flag_splits_only_the_rest(tmp_path):
    """Runs made with --delays-per-program 2 are found (and continued) without the flag, a whole
    program is not split by it, and a part of one delay leaves the other three to one new part."""
    D = paper_table.DELAYS
    _made(tmp_path, "walker2d_sac_part1", D[:2])
    _made(tmp_path, "hopper_sac", D)
    _made(tmp_path, "hopper_d2ac_part1", ("uniform",))
    _made(tmp_path, "hopper_sac_sdr_part1", ("gamma",))  # another algorithm, whose name hopper_sac starts
    groups = paper_table.run_groups(["walker2d", "hopper"], ["sac", "d2ac"], D, None, out=str(tmp_path))
    assert groups == [("walker2d", "sac", D[:2], "walker2d_sac_part1"), ("walker2d", "sac", D[2:], "walker2d_sac_part2"),
                      ("walker2d", "d2ac", D, "walker2d_d2ac"), ("hopper", "sac", D, "hopper_sac"),
                      ("hopper", "d2ac", ("uniform",), "hopper_d2ac_part1"),
                      ("hopper", "d2ac", ("gamma", "double_gaussian", "constant:5"), "hopper_d2ac_part2")]
    split = paper_table.run_groups(["hopper"], ["sac", "dsac"], D, 3, out=str(tmp_path))
    assert [g[3] for g in split] == ["hopper_sac", "hopper_dsac_part1", "hopper_dsac_part2"]
    ones = paper_table.run_groups(["walker2d"], ["sac"], D, 1, out=str(tmp_path))
    assert ones == [("walker2d", "sac", D[:2], "walker2d_sac_part1"), ("walker2d", "sac", D[2:3], "walker2d_sac_part2"),
                    ("walker2d", "sac", D[3:], "walker2d_sac_part3")]


def test_a_delay_held_twice_is_read_from_one_directory_only(tmp_path):
    """Every requested delay lands in exactly one group; a directory whose delays all lie in
    earlier ones is left out, and delays not asked for are not read from any."""
    D = paper_table.DELAYS
    _made(tmp_path, "hopper_sac", D[:2])
    _made(tmp_path, "hopper_sac_part1", D[1:3])
    _made(tmp_path, "hopper_sac_part2", D[:1])
    groups = paper_table.run_groups(["hopper"], ["sac"], D, None, out=str(tmp_path))
    assert groups == [("hopper", "sac", D[:2], "hopper_sac"), ("hopper", "sac", D[2:3], "hopper_sac_part1"),
                      ("hopper", "sac", D[3:], "hopper_sac_part3")]
    only = paper_table.run_groups(["hopper"], ["sac"], ("double_gaussian",), None, out=str(tmp_path))
    assert only == [("hopper", "sac", ("double_gaussian",), "hopper_sac_part1")]
    # The final returns, too, come from the directory the group names: uniform from hopper_sac, not part1.
    for name, value in (("hopper_sac", 10.0), ("hopper_sac_part1", 20.0)):
        with open(tmp_path / name / "eval.jsonl", "w") as f:
            for d in D:
                f.write(json.dumps({"env_steps": 100, "delay": d, "seed": 0, "return_mean": value}) + "\n")
    results = paper_table.collect(paper_table.read_curves(groups, str(tmp_path)))
    assert [results[("hopper", d)]["sac"][0] for d in D[:3]] == [10.0, 10.0, 20.0]
    assert ("hopper", D[3]) not in results


def test_bold_within_one_sem_of_best_and_beats_rule():
    cell = {"d2ac": (100.0, 10.0), "sac": (91.0, 3.0), "dsac": (89.0, 50.0)}
    assert paper_table.bold_set(cell) == {"d2ac", "sac"}  # 91 >= 100 - 10 > 89
    # 100 - 91 = 9 < sqrt(10^2 + 3^2) = 10.44: not a clear win.
    assert paper_table.beats(cell) is False
    cell["sac"] = (80.0, 3.0)
    assert paper_table.beats(cell) is True
    assert paper_table.beats({"d2ac": cell["d2ac"]}) is None
    # The margin table's reading names the method ahead, or neither.
    assert paper_table.margin(cell, "d2ac", "dsac") == pytest.approx((11.0, math.sqrt(10**2 + 50**2)))
    assert paper_table.reading(cell, "d2ac", "dsac") == "within the combined s.e.m."
    assert paper_table.reading(cell, "d2ac", "sac") == "D2AC ahead"
    assert paper_table.reading(cell, "sac", "d2ac") == "D2AC ahead"
    assert paper_table.reading(cell, "d2ac", "bpql") == "-"
    m, s = mean_and_sem([1.0, 2.0, 4.0])
    assert m == pytest.approx(7 / 3) and s == pytest.approx(np.std([1, 2, 4], ddof=1) / math.sqrt(3))


def test_min_left_starts_no_program_that_cannot_finish(tmp_path):
    """With less of --time-limit left than --min-left, no program is started and the exit says 'runs left'."""
    groups = paper_table.run_groups(["point"], ["sac"], ("constant:1",))
    assert paper_table.train_groups(groups, str(tmp_path), 2, 100, [], time_limit=100, min_left=200) is False
    assert os.listdir(tmp_path) == []
    rc = paper_table.main(["--quick", "--out", str(tmp_path / "q"), "--time-limit", "30", "--min-left", "60"])
    assert rc == 3 and not any(os.path.isdir(tmp_path / "q" / d) for d in os.listdir(tmp_path / "q"))


@pytest.mark.slow  # 55 s: six algorithms trained in subprocesses
def test_quick_run_is_resumable_and_writes_the_table(tmp_path):
    out = str(tmp_path / "paper")
    # 61 s: the first program runs, the second is left for later (each needs >= 60 s of budget).
    assert paper_table.main(["--quick", "--out", out, "--time-limit", "61"]) == 3
    with open(os.path.join(out, "RESULTS.md")) as f:
        text = f.read()
    assert "Not all runs have finished" in text
    assert "| point_d2ac | finished |" in text and "| point_sac | not run |" in text
    # Redrawing the table alone still says what is missing.
    assert paper_table.main(["--quick", "--out", out, "--table-only"]) == 3
    assert "Not all runs have finished" in open(os.path.join(out, "RESULTS.md")).read()
    assert paper_table.main(["--quick", "--out", out]) == 0
    text = open(os.path.join(out, "RESULTS.md")).read()
    assert "Not all runs have finished" not in text
    summary = paper_table._summary(os.path.join(out, "point_sac"))
    assert f"| point_sac | finished | {summary['env_steps']:,} | {summary['updates']:,} | 4 |" in text
    assert "(cpu) x 1 |" in text  # the device each program ran on
    finals = {}
    for name in ("point_d2ac", "point_sac"):  # the last evaluation's returns, read back here
        for r in last_evaluation(os.path.join(out, name))[1]:
            finals.setdefault(name, {}).setdefault(r["delay"], []).append(r["return_mean"])
    for name, per_delay in finals.items():
        assert set(per_delay) == {"constant:1", "gamma"} and all(len(v) == 2 for v in per_delay.values())
    m, s = mean_and_sem(finals["point_d2ac"]["gamma"])
    assert f"{m:.1f} ± {s:.1f}" in text
    assert os.path.getsize(os.path.join(out, "curves_point_gamma.png")) > 0
    # The learning-curve table: one row per evaluation, the seeds' mean ± s.e.m. per delay (read back here).
    rows = [json.loads(line) for line in open(os.path.join(out, "point_sac", "eval.jsonl"))]
    steps = sorted({r["env_steps"] for r in rows})
    table = text[text.index("point, SAC:"):]
    for step in steps:
        at = {d: [r["return_mean"] for r in rows if r["env_steps"] == step and r["delay"] == d]
              for d in ("constant:1", "gamma")}
        upd = next(r["updates"] for r in rows if r["env_steps"] == step)
        cells = " | ".join("{:.0f} ± {:.0f}".format(*mean_and_sem(at[d])) for d in ("constant:1", "gamma"))
        assert f"| {step:,} | {upd:,} | {cells} |" in table
    assert len(steps) >= 2
    # Finished runs are skipped: a third call trains nothing and still succeeds.
    assert paper_table.main(["--quick", "--out", out]) == 0


def test_markdown_compares_d2ac_with_every_other_method_present():
    """The check table gives the margin against SAC; a second table does the same for each other method."""
    results = {("hopper", "gamma"): {"d2ac": (100.0, 3.0), "sac": (90.0, 4.0),
                                     "bpql": (120.0, 5.0), "dsac": (99.0, 1.0)},
               ("walker2d", "gamma"): {"sac": (1.0, 1.0)}}
    text = paper_table.markdown(results, ("hopper", "walker2d"), ("d2ac", "dsac", "sac", "bpql"), ("gamma",))
    assert "| hopper | gamma | yes | 100.0 ± 3.0 | 90.0 ± 4.0 | 10.0 | 5.0 |" in text  # sqrt(9 + 16) = 5
    assert "| walker2d | gamma | - | - | 1.0 ± 1.0 | - | - |" in text
    assert "| hopper | gamma | DSAC | 1.0 | 3.2 | within the combined s.e.m. |" in text  # sqrt(10) = 3.16
    assert f"| hopper | gamma | BPQL | -20.0 | {math.sqrt(34):.1f} | BPQL ahead |" in text
    assert text.count("| walker2d | gamma |") == 1  # no D2AC run there: no comparison rows


def test_sdr_programs_name_the_papers_target_law_and_others_need_none(tmp_path):
    """A program of the paper table keeps the paper's SDR target whatever the configs' default
    law, and flags after -- still win; programs without an SDR target get no SDR keys."""
    from d2ac_jax.train import build_parser, resolve_config

    def config(algo, extra=()):
        q = paper_table.QUICK
        args = paper_table.start_args("point", algo, ("gamma",), 2, str(tmp_path / algo), [*q["extra"], *extra],
                                      q["total_steps"])
        return args, resolve_config(build_parser().parse_args(args))

    for algo in ("d2ac", "sac_sdr"):
        args, cfg = config(algo)
        assert {"sdr_law=send", "sdr_unapplied=fallback", "sdr_return=single"} <= set(args)
        assert (cfg.sdr_law, cfg.sdr_unapplied, cfg.sdr_return) == ("send", "fallback", "single")
        assert config(algo, ["--set", "sdr_law=hindsight"])[1].sdr_law == "hindsight"
    for algo in ("sac", "dsac", "sac_aug", "bpql"):
        args, cfg = config(algo)
        assert not any(a.startswith("sdr_") for a in args) and cfg.algo == algo


# --- the paper's other tasks (issue #59): its numbers, the target switch and the row labels ---

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The paper's text: shared/paper/ in the checkout, or beside it (a git worktree's shared folder).
PAPER_TEXT = next((p for p in (os.path.join(ROOT, "shared", "paper", "d2ac-paper.txt"),
                               os.path.join(os.path.dirname(ROOT), "shared", "paper", "d2ac-paper.txt"))
                   if os.path.exists(p)), None)
NEW_ENVS = ("ant", "humanoid", "reacher")


def _paper_table(text: str, start: str, end: str) -> dict:
    """``{(env, delay): {method as printed: (mean, s.e.m.)}}`` of the tab-separated table between
    the lines ``start`` and ``end`` of the paper's text (its columns named by its header line)."""
    section = text[text.index(start):text.index(end)]
    lines = section.splitlines()
    header = next(line.split("\t") for line in lines if line.startswith("Delay\tMethod"))
    envs = [re.fullmatch(r"(\w+)-v4", c).group(1).lower() for c in header[2:]]
    delay, table = None, {}
    for line in lines:
        cells = line.split("\t")
        if len(cells) != len(header) or cells[:2] == ["Delay", "Method"]:
            continue
        delay = cells[0] or delay
        for env, cell in zip(envs, cells[2:]):
            mean, sem = re.fullmatch(r"\s*(-?\d+\.\d)\s*\\pm\s*(\d+\.\d)\s*", cell).groups()
            table.setdefault((env, delay), {})[cells[1].strip()] = (float(mean), float(sem))
    return table


@pytest.mark.skipif(PAPER_TEXT is None, reason="the paper's text (shared/paper/d2ac-paper.txt) is not here")
def test_paper_values_of_every_env_are_the_papers_tables_1_and_3():
    """Every number of Tables 1 and 3 for the five tasks, read from the paper's text here with its
    own method and delay names, is in PAPER under ours, and PAPER holds no other."""
    with open(PAPER_TEXT) as f:
        text = f.read()
    printed = {}
    for start, end in (("Table 1:", "Table 2:"), ("Table 3:", "5.3 Ablation Study")):
        for key, row in _paper_table(text, start, end).items():
            printed.setdefault(key, {}).update(row)
    methods = {"D²AC(ours)": "d2ac", "D²AC (ours)": "d2ac", "State Aug-MLP[30]": "sac_aug", "BPQL[17]": "bpql",
               "SAC": "sac", "SAC+SDR": "sac_sdr", "VDPO[33]": "vdpo", "AD-SAC[34]": "ad_sac", "DCAC[4]": "dcac"}
    delays = {"Gamma": "gamma", "Double Gaussian": "double_gaussian", "Uniform": "uniform", "Constant 5": "constant:5"}
    expected = {}
    for (env, delay), row in printed.items():
        for method, value in row.items():
            expected.setdefault((env, delays[delay]), {})[methods[method]] = value
    assert {env for env, _ in expected} == set(paper_table.PAPER_ENVS)
    assert sum(len(row) for row in expected.values()) == 5 * (4 * 6 + 2 * 2)  # Table 1's 6 methods, Table 3's 2 more
    assert paper_table.PAPER == expected


@pytest.mark.parametrize("env,delay,value", [
    # D2AC as issue #59 quotes the paper, and a few other methods read off Tables 1 and 3 by eye.
    ("ant", "gamma", (2856.8, 421.1)), ("humanoid", "gamma", (4847.2, 675.8)), ("reacher", "gamma", (-4.3, 0.5)),
    ("ant", "uniform", (1700.4, 188.8)), ("humanoid", "uniform", (3862.1, 613.5)), ("reacher", "uniform", (-4.8, 0.4)),
    ("ant", "double_gaussian", (1778.8, 105.3)), ("humanoid", "double_gaussian", (4023.9, 722.6)),
    ("reacher", "double_gaussian", (-4.8, 0.3)), ("ant", "constant:5", (3002.2, 245.6)),
    ("humanoid", "constant:5", (5280.1, 517.2)), ("reacher", "constant:5", (-5.2, 0.6))])
def test_paper_d2ac_of_the_new_envs(env, delay, value):
    assert paper_table.PAPER[env, delay]["d2ac"] == value


def test_paper_spot_checks_of_the_other_methods_of_the_new_envs():
    P = paper_table.PAPER
    assert P["ant", "constant:5"]["bpql"] == (5458.4, 167.5)  # Table 1's best ant number is BPQL's
    assert P["humanoid", "gamma"]["bpql"] == (77.2, 1.5)
    assert P["reacher", "gamma"]["sac_aug"] == (-3.9, 0.5)
    assert P["ant", "double_gaussian"]["sac"] == (-173.6, 278.6)  # Table 3
    assert P["humanoid", "double_gaussian"]["sac_sdr"] == (673.4, 156.2)
    # Table 3 has no uniform or constant delay: no SAC or SAC+SDR there.
    assert not {"sac", "sac_sdr"} & (set(P["reacher", "uniform"]) | set(P["ant", "constant:5"]))


def test_envs_accept_the_papers_tasks_and_refuse_unknown_names(tmp_path, capsys):
    assert set(NEW_ENVS) <= set(paper_table.PAPER_ENVS)
    assert paper_table.main(["--out", str(tmp_path / "p"), "--envs", ",".join(NEW_ENVS), "--dry-run"]) == 0
    assert not os.path.exists(tmp_path / "p")  # a dry run writes nothing
    out = capsys.readouterr().out
    assert all(f"would run {env}_{algo}: --env {env} --algo {algo} " in out
               for env in NEW_ENVS for algo in paper_table.ALGOS)
    with pytest.raises(SystemExit) as e:
        paper_table.main(["--out", str(tmp_path / "p"), "--envs", "ant,antt", "--dry-run"])
    assert e.value.code == 2
    assert "error: --envs: unknown env(s) antt;" in capsys.readouterr().err


def _would_run(capsys, argv) -> dict[str, list[str]]:
    """``{run dir name: train arguments}`` from ``paper_table.main([*argv, "--dry-run"])``."""
    assert paper_table.main([*argv, "--dry-run"]) == 0
    runs = {}
    for line in capsys.readouterr().out.splitlines():
        if line.startswith("would run "):
            name, _, args = line[len("would run "):].partition(": ")
            runs[name] = args.split()
    return runs


def test_target_default_gives_sdr_programs_no_paper_flags_and_their_own_directories(tmp_path, capsys):
    """--target default: d2ac and sac_sdr get none of PAPER_SDR's flags and write to
    <env>_<algo>_default; algorithms without an SDR target run as under --target paper."""
    out = str(tmp_path)
    base = ["--out", out, "--envs", "ant,reacher", "--algos", "d2ac,sac_sdr,sac,bpql"]
    paper = _would_run(capsys, [*base, "--target", "paper"])
    default = _would_run(capsys, [*base, "--target", "default"])
    assert sorted(paper) == sorted(f"{e}_{a}" for e in ("ant", "reacher") for a in ("d2ac", "sac_sdr", "sac", "bpql"))
    assert sorted(default) == sorted([f"{e}_{a}_default" for e in ("ant", "reacher") for a in ("d2ac", "sac_sdr")]
                                     + [f"{e}_{a}" for e in ("ant", "reacher") for a in ("sac", "bpql")])
    pins = {f"{k}={v}" for k, v in paper_table.PAPER_SDR.items()}
    for name, args in default.items():
        assert not pins & set(args) and not any(a.startswith("sdr_") or a.startswith("critic_obs") for a in args)
        assert args[args.index("--out") + 1] == os.path.join(out, name)
    for name, args in paper.items():
        sdr = name.split("_", 1)[1] in ("d2ac", "sac_sdr")
        assert (pins <= set(args)) == sdr and (not sdr or args.count("--set") == len(pins))
        if not sdr:  # no SDR target: the same program under either target
            assert default[name] == args
    # The trainer gets the paper's target from the paper's flags and its own default without them.
    from d2ac_jax.config import LearnerConfig
    from d2ac_jax.train import build_parser, resolve_config

    cfg_paper = resolve_config(build_parser().parse_args(paper["reacher_d2ac"]))
    cfg_default = resolve_config(build_parser().parse_args(default["reacher_d2ac_default"]))
    assert {k: getattr(cfg_paper, k) for k in paper_table.PAPER_SDR} == paper_table.PAPER_SDR
    assert cfg_default.sdr_law == LearnerConfig.sdr_law
    # Both coexist in one OUT: each target finds its own directories there, not the other's.
    _made(tmp_path, "ant_d2ac", paper_table.DELAYS[:2])
    _made(tmp_path, "ant_d2ac_default_part1", paper_table.DELAYS[:1])
    assert paper_table.run_groups(["ant"], ["d2ac"], paper_table.DELAYS, None, out=out) == [
        ("ant", "d2ac", paper_table.DELAYS[:2], "ant_d2ac"), ("ant", "d2ac", paper_table.DELAYS[2:], "ant_d2ac_part1")]
    assert paper_table.run_groups(["ant"], ["d2ac"], paper_table.DELAYS, None, out=out, target="default") == [
        ("ant", "d2ac", paper_table.DELAYS[:1], "ant_d2ac_default_part1"),
        ("ant", "d2ac", paper_table.DELAYS[1:], "ant_d2ac_default_part2")]


def _config(out, name, **keys):
    os.makedirs(out / name, exist_ok=True)
    (out / name / "config.yaml").write_text("delay_sweep: [gamma]\n" + "".join(f"{k}: {v}\n" for k, v in keys.items()))


def test_row_labels_name_a_target_that_is_not_the_papers(tmp_path):
    """The method column is the plain name for the paper's target (also for runs whose
    config.yaml predates the SDR keys, like results/paper's) and names the differing keys else."""
    groups = [("ant", "d2ac", ("gamma",), "ant_d2ac"), ("ant", "sac", ("gamma",), "ant_sac"),
              ("ant", "sac_sdr", ("gamma",), "ant_sac_sdr")]
    assert paper_table.row_labels(groups, str(tmp_path)) == {"d2ac": "D2AC", "sac": "SAC", "sac_sdr": "SAC+SDR"}
    _config(tmp_path, "ant_d2ac", **paper_table.PAPER_SDR)
    _config(tmp_path, "ant_sac_sdr")  # no SDR keys: written before they existed
    assert paper_table.row_labels(groups, str(tmp_path)) == {"d2ac": "D2AC", "sac": "SAC", "sac_sdr": "SAC+SDR"}
    _config(tmp_path, "ant_sac_sdr", sdr_law="hindsight", sdr_return="credit")
    assert paper_table.row_labels(groups, str(tmp_path))["sac_sdr"] == \
        "SAC+SDR (target: sdr_law=hindsight, sdr_return=credit)"
    default = [("ant", "d2ac", ("gamma",), "ant_d2ac_default"), ("reacher", "d2ac", ("gamma",), "reacher_d2ac_default")]
    assert paper_table.row_labels(default, str(tmp_path), "default") == {"d2ac": "D2AC (default target)"}
    _config(tmp_path, "ant_d2ac_default", **dict(paper_table.PAPER_SDR, sdr_law="hindsight"))
    assert paper_table.row_labels(default, str(tmp_path), "default") == \
        {"d2ac": "D2AC (default target: sdr_law=hindsight)"}
    # The label is the table's method column, and the checks below it say which row D2AC is.
    results = {("ant", "gamma"): {"d2ac": (10.0, 1.0), "sac": (1.0, 1.0)}}
    labels = {"d2ac": "D2AC (default target: sdr_law=hindsight)", "sac": "SAC"}
    text = paper_table.markdown(results, ("ant", "reacher"), ("d2ac", "sac"), ("gamma",), labels)
    assert ("| Gamma | D2AC (default target: sdr_law=hindsight) | **10.0 ± 1.0** | - | 2856.8 ± 421.1 "
            "| -4.3 ± 0.5 |") in text
    assert "| Gamma | SAC | 1.0 ± 1.0 | - | 60.9 ± 148.4 | -9.0 ± 3.2 |" in text
    assert "Below, each method is the row of that name above: D2AC (default target: sdr_law=hindsight)." in text
    assert "| reacher | gamma | - | - | - | - | - |" in text  # an env without runs: '-'
    assert "Below, each method" not in paper_table.markdown(results, ("ant",), ("d2ac", "sac"), ("gamma",))


def test_configs_of_the_new_envs_load_with_hoppers_learner_keys():
    """One learner set for all tasks (issue #59): configs/<env>.yaml differ from hopper's only in
    the env (and reacher's 50-step episodes, Reacher-v4's time limit), never in a learner key."""
    import dataclasses

    from d2ac_jax.config import LEARNER_KEYS, load_yaml

    hopper = dataclasses.asdict(load_yaml(os.path.join(ROOT, "configs", "hopper.yaml")))
    for env in NEW_ENVS:
        cfg = dataclasses.asdict(load_yaml(os.path.join(ROOT, "configs", f"{env}.yaml")))
        differ = {k for k in hopper if cfg[k] != hopper[k]}
        assert differ == ({"env", "episode_length"} if env == "reacher" else {"env"}), env
        assert cfg["env"] == env and not differ & set(LEARNER_KEYS)
    assert load_yaml(os.path.join(ROOT, "configs", "reacher.yaml")).episode_length == 50


def test_bench_env_takes_the_papers_tasks_with_their_episode_lengths(capsys):
    """experiments/bench_env.py (env steps/s, for the layouts of these configs) accepts every
    task of the paper, times reacher's 50-step episodes as training does, and refuses an env
    without a brax twin in one error line (exit 2). Arguments only: nothing compiles."""
    import bench_env

    for env in paper_table.PAPER_ENVS:
        args = bench_env.parse_args(["--env", env, "--quick"])
        assert (args.env, args.sizes, args.episode_length) == (env, [1, 128], 50 if env == "reacher" else 1000)
    assert bench_env.parse_args(["--env", "reacher", "--episode-length", "7"]).episode_length == 7
    with pytest.raises(SystemExit) as e:
        bench_env.parse_args(["--env", "point", "--quick"])
    assert e.value.code == 2 and "error: --env: 'point' is not a brax MuJoCo env" in capsys.readouterr().err


def test_bench_env_takes_several_tasks_in_one_call(capsys):
    """``--env ant,reacher``: each task keeps its own episode length; a bad name anywhere in the
    list, or no compile worker, is one error line (exit 2). Arguments only."""
    import bench_env

    args = bench_env.parse_args(["--env", "ant,reacher", "--num-envs", "1024,8192", "--delayed-only",
                                 "--compile-workers", "4"])
    assert args.envs == ["ant", "reacher"] and args.episode_lengths == {"ant": 1000, "reacher": 50}
    assert bench_env.cases(args) == [("ant", 1024), ("ant", 8192), ("reacher", 1024), ("reacher", 8192)]
    assert args.delayed_only and args.compile_workers == 4
    for bad, message in ((["--env", "ant,point"], "--env: 'point' is not a brax MuJoCo env"),
                         (["--compile-workers", "0"], "--compile-workers must be >= 1")):
        with pytest.raises(SystemExit) as e:
            bench_env.parse_args(bad)
        assert e.value.code == 2 and f"error: {message}" in capsys.readouterr().err
