"""experiments/paper_table.py: grouping, the bold and 'beats' rules, and a resumable quick run."""

import json
import math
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
