"""experiments/brax_sac_curve.py: brax's SAC as a reference curve, seed by seed and resumable."""

import json
import os
import sys

import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "experiments"))

import brax_sac_curve  # noqa: E402
from d2ac_jax.run_log import read_jsonl  # noqa: E402


def _fake_trainer(calls, fail_at_seed=None, wall=lambda seed: 1.0 + seed, skip_step=False):
    """Stands in for brax: writes each seed's evaluations at ``eval_steps``, the return = seed + step / 1e3."""

    def train_seed(s, seed, log_path, compile_cache):
        calls.append(seed)
        steps = brax_sac_curve.eval_steps(s)
        for step in steps[1:] if skip_step else steps:
            if seed == fail_at_seed and step == steps[-1]:
                raise KeyboardInterrupt  # the command stopped mid-seed
            with open(log_path, "a") as f:
                f.write(json.dumps({"seed": seed, "env_steps": step, "updates": step // 10, "wall_time": wall(seed),
                                    "return_mean": seed + step / 1e3}) + "\n")

    return train_seed


def test_eval_steps_follow_brax_epoch_arithmetic():
    # 10,000 warm-up steps at 4096 envs: 3 vector steps (12,288); 20 epochs share the rest, rounded up
    s = {"warmup_steps": 10_000, "num_envs": 4096, "total_steps": 10_000_000, "evals": 21}
    steps = brax_sac_curve.eval_steps(s)
    per_epoch = -(-(10_000_000 - 12_288) // (20 * 4096))
    assert steps[0] == 0 and len(steps) == 21 and per_epoch == 122
    assert steps[1:] == [12_288 + k * 122 * 4096 for k in range(1, 21)] and steps[-1] >= 10_000_000


def test_a_stopped_seed_is_trained_again_and_finished_seeds_are_not(tmp_path, monkeypatch):
    out = str(tmp_path / "run")
    calls = []
    monkeypatch.setattr(brax_sac_curve, "train_seed", _fake_trainer(calls, fail_at_seed=1))
    with pytest.raises(KeyboardInterrupt):
        brax_sac_curve.main(["--out", out, "--quick", "--seeds", "3"])
    assert not os.path.exists(os.path.join(out, "summary.json"))
    monkeypatch.setattr(brax_sac_curve, "train_seed", _fake_trainer(calls))
    assert brax_sac_curve.main(["--out", out, "--quick", "--seeds", "3"]) == 0
    assert calls == [0, 1, 1, 2]
    rows = read_jsonl(os.path.join(out, "eval.jsonl"))
    steps = brax_sac_curve.eval_steps(brax_sac_curve.QUICK)
    for seed in range(3):  # each seed's curve once: seed 1's partial rows went before its rerun
        assert [r["env_steps"] for r in rows if r["seed"] == seed] == steps
    summary = json.load(open(os.path.join(out, "summary.json")))
    assert summary["finished"] and summary["eval_return_per_seed"] == [k + steps[-1] / 1e3 for k in range(3)]
    assert summary["wall_time_s"] == 1.0 + 2.0 + 3.0


def test_time_limit_starts_no_seed_that_would_not_finish(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(brax_sac_curve, "train_seed", _fake_trainer(calls))
    clock = iter(range(0, 1000, 100))  # each perf_counter reading 100 s after the one before
    monkeypatch.setattr(brax_sac_curve.time, "perf_counter", lambda: next(clock))
    code = brax_sac_curve.main(["--out", str(tmp_path), "--quick", "--seeds", "3", "--time-limit", "150"])
    assert code == brax_sac_curve.EXIT_UNFINISHED and calls == [0]


def test_a_resumed_call_times_the_next_seed_by_the_finished_ones(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(brax_sac_curve, "train_seed", _fake_trainer(calls, wall=lambda seed: 500.0))
    out = str(tmp_path)
    assert brax_sac_curve.main(["--out", out, "--quick", "--seeds", "1"]) == 0
    # seed 0 took 500 s: within 400 s seed 1 would not end, even on a fresh call
    code = brax_sac_curve.main(["--out", out, "--quick", "--seeds", "2", "--time-limit", "400"])
    assert code == brax_sac_curve.EXIT_UNFINISHED and calls == [0]
    assert brax_sac_curve.main(["--out", out, "--quick", "--seeds", "2", "--time-limit", "600"]) == 0
    assert calls == [0, 1] and len(json.load(open(tmp_path / "summary.json"))["eval_return_per_seed"]) == 2
    with pytest.raises(SystemExit, match="holds 2 seeds"):
        brax_sac_curve.main(["--out", out, "--quick", "--seeds", "1"])


def test_a_seed_evaluated_elsewhere_stops_the_run_at_that_seed(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(brax_sac_curve, "train_seed", _fake_trainer(calls, skip_step=True))
    with pytest.raises(SystemExit, match="seed 0: brax evaluated at env steps"):
        brax_sac_curve.main(["--out", str(tmp_path), "--quick", "--seeds", "3"])
    assert calls == [0]


def test_another_setting_in_the_same_directory_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(brax_sac_curve, "train_seed", _fake_trainer([]))
    assert brax_sac_curve.main(["--out", str(tmp_path), "--quick", "--seeds", "1"]) == 0
    assert yaml.safe_load((tmp_path / "config.yaml").read_text())["algo"] == "brax_sac"
    with pytest.raises(SystemExit, match="other settings \\(learning_rate\\)"):
        brax_sac_curve.main(["--out", str(tmp_path), "--quick", "--seeds", "1", "--lr", "1e-3"])


@pytest.mark.slow
def test_brax_calls_back_where_eval_steps_says(tmp_path):
    """A real brax run at smoke sizes (about a minute on 2 CPU cores)."""
    cache = tmp_path / "xla"
    assert brax_sac_curve.main(["--out", str(tmp_path), "--quick", "--seeds", "1", "--compile-cache", str(cache)]) == 0
    assert any(cache.iterdir())  # the compiles a later seed can reuse
    rows = read_jsonl(str(tmp_path / "eval.jsonl"))
    assert [r["env_steps"] for r in rows] == brax_sac_curve.eval_steps(brax_sac_curve.QUICK)
    assert rows[-1]["updates"] == (rows[-1]["env_steps"] - 100) // 4  # 4 envs, 1 update per vector step
