"""experiments/sdr_law_study.py's command-line pieces: variant labels, layouts and run directories."""

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "experiments"))

import sdr_law_study  # noqa: E402

from d2ac_jax.train import Schedule, build_parser, resolve_config  # noqa: E402


def test_variants_take_an_optional_return():
    got = sdr_law_study.parse_variants("send/fallback, arrival/drop/nstep,hindsight/fallback/single")
    assert got == ["send/fallback", "arrival/drop/nstep", "hindsight/fallback"]
    for bad in ("send", "send/keep", "arrival/fallback/sum", "send/fallback/nstep/x"):
        with pytest.raises(SystemExit, match="LAW/HANDLING"):
            sdr_law_study.parse_variants(bad)


@pytest.mark.parametrize("layout", ["4096x204", "1024x51", "256x13", "4096x51"])
def test_layouts_train_ten_chunks_of_about_the_same_updates(layout):
    flags = sdr_law_study.layout_flags(layout)
    args = build_parser().parse_args(["--env", "hopper", "--delays", ",".join(sdr_law_study.DELAYS), *flags])
    cfg = resolve_config(args)
    n, u = (int(x) for x in layout.split("x"))
    assert (cfg.num_envs, cfg.updates_per_step) == (n, u)
    sched = Schedule.of(cfg)
    assert sched.total_iterations == 10 * sched.chunk_iterations
    assert abs(sched.updates(sched.total_iterations) - sdr_law_study.UPDATES) <= 5 * u
    assert cfg.eval_every == sched.chunk_iterations * n  # one evaluation per chunk


def test_run_directories_name_other_layouts():
    assert sdr_law_study.run_dir("o", "hopper", "send/fallback") == os.path.join("o", "hopper_send_fallback")
    suffix = sdr_law_study.run_suffix("1024x51", "lr3e-4")
    assert sdr_law_study.run_dir("o", "hopper", "arrival/fallback/nstep", suffix) == \
        os.path.join("o", "hopper_arrival_fallback_nstep_1024x51_lr3e-4")
    assert sdr_law_study.run_suffix(sdr_law_study.LAYOUT, "") == ""
    with pytest.raises(SystemExit, match="--tag"):
        sdr_law_study.run_suffix("1024x51", "a_b")
    with pytest.raises(SystemExit, match="NxU"):
        sdr_law_study.layout_flags("1024")


def test_a_layout_whose_warm_up_outlasts_a_chunk_is_refused():
    # 64 envs: 157 warm-up vector steps; 1000 updates each: chunks of 20 iterations.
    with pytest.raises(SystemExit, match="warm-up"):
        sdr_law_study.layout_flags("64x1000")


def _fake_study_run(directory, delays, rng, seeds=4):
    """A finished run directory with two evaluations per (delay, seed); returns them, delay -> [2, seeds]."""
    import json

    import numpy as np

    os.makedirs(directory)
    returns = {d: rng.normal(1000, 100, (2, seeds)) for d in delays}
    with open(os.path.join(directory, "eval.jsonl"), "w") as f:
        for i, step in enumerate((1000, 2000)):
            for d in delays:
                for seed in range(seeds):
                    f.write(json.dumps({"seed": seed, "delay": d, "env_steps": step,
                                        "return_mean": float(returns[d][i, seed])}) + "\n")
    with open(os.path.join(directory, "summary.json"), "w") as f:
        json.dump({"finished": True, "updates": 100}, f)
    return {d: np.asarray(v) for d, v in returns.items()}


def test_a_reference_given_twice_reads_its_delays_from_each_part(tmp_path):
    import numpy as np

    rng = np.random.default_rng(0)
    out = tmp_path / "study"
    _fake_study_run(str(out / "walker2d_hindsight_fallback"), sdr_law_study.DELAYS, rng)
    first = _fake_study_run(str(tmp_path / "part1"), sdr_law_study.DELAYS[:2], rng)
    second = _fake_study_run(str(tmp_path / "part2"), sdr_law_study.DELAYS[2:], rng)
    refs = ["--reference", f"walker2d:send/fallback (ref)={tmp_path / 'part1'}",
            "--reference", f"walker2d:send/fallback (ref)={tmp_path / 'part2'}"]
    assert sdr_law_study.main(["--out", str(out), "--envs", "walker2d", "--table-only", *refs]) == 0
    text = (out / "RESULTS.md").read_text()
    # The final table, then the last-3 table (here both evaluations of each seed, averaged).
    final_row, late_row = [x for x in text.splitlines() if x.startswith("| send/fallback (ref) |")][:2]
    for row, reduce in ((final_row, lambda r: r[-1]), (late_row, lambda r: r.mean(axis=0))):
        cells = [c.strip().strip("*") for c in row.strip("|").split("|")][1:]
        for cell, d in zip(cells, sdr_law_study.DELAYS):
            values = reduce({**first, **second}[d])
            assert cell == f"{values.mean():.1f} ± {values.std(ddof=1) / 2:.1f}"
    assert "part1" in text and "part2" in text  # the reference line names both
    _fake_study_run(str(tmp_path / "part3"), sdr_law_study.DELAYS[1:2], rng)  # uniform again
    figure = out / "curves_walker2d.png"
    drawn = figure.stat().st_mtime_ns
    with pytest.raises(SystemExit, match="more than one"):
        sdr_law_study.main(["--out", str(out), "--envs", "walker2d", "--table-only", *refs,
                            "--reference", f"walker2d:send/fallback (ref)={tmp_path / 'part3'}"])
    assert figure.stat().st_mtime_ns == drawn  # refused before anything was drawn


def test_a_run_of_one_delay_is_read_under_its_configs_delay(tmp_path):
    """A single-delay run's evaluation rows name no delay (``--delay constant:5``): its config's
    ``obs_delay`` names their column."""
    import json

    import numpy as np
    import yaml

    run = tmp_path / "alone"
    _fake_study_run(str(run), ["x"], np.random.default_rng(1))
    rows = [json.loads(line) for line in (run / "eval.jsonl").read_text().splitlines()]
    (run / "eval.jsonl").write_text("".join(json.dumps({k: v for k, v in r.items() if k != "delay"}) + "\n"
                                            for r in rows))
    (run / "config.yaml").write_text(yaml.safe_dump({"obs_delay": "constant:5"}))
    finals = sdr_law_study.final_returns(str(run))
    assert list(finals) == ["constant:5"]
    assert finals["constant:5"] == [r["return_mean"] for r in rows if r["env_steps"] == 2000]


def test_runs_train_the_studys_input_and_name_another(tmp_path, monkeypatch):
    """The study trains the paper's input unless told (the trainer's default is the in-flight one),
    so its runs stay comparable with the committed ones; another input names its directories."""
    calls = []
    monkeypatch.setattr(sdr_law_study.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    sdr_law_study.train(str(tmp_path), "hopper", "send/fallback", [], 4)
    suffix = sdr_law_study.run_suffix(sdr_law_study.LAYOUT, "", "in_flight")
    sdr_law_study.train(str(tmp_path), "hopper", "send/fallback", [], 4, suffix, "in_flight")
    sets = [[c[i + 1] for i, a in enumerate(c) if a == "--set"] for c in calls]
    assert "sdr_input=obs" in sets[0] and "sdr_input=in_flight" in sets[1]
    outs = [c[c.index("--out") + 1] for c in calls]
    assert outs == [os.path.join(str(tmp_path), "hopper_send_fallback"),
                    os.path.join(str(tmp_path), "hopper_send_fallback_in-flight")]
