"""experiments/time_to_score.py: one trainer process timed to a target return, then stopped."""

import json
import os
import shutil
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "experiments"))

import time_to_score as tts  # noqa: E402

# The point env at test_cli's tiny layout, far more steps than a test waits for: only a stop ends it.
TRAIN = ["--set", "hidden=[32,32]", "--set", "episode_length=20", "--num-envs", "4", "--set", "warmup_steps=200",
         "--set", "log_every=400", "--eval-every", "800", "--set", "eval_episodes=4", "--set", "batch_size=32",
         "--set", "buffer_size=5000", "--total-steps", "1000000", "--no-tensorboard"]
FIELDS = {"command", "train_command", "card", "jax", "commit", "date", "run", "reached", "target", "seconds",
          "env_steps", "seed_mean", "best_seed_mean", "not_reached_because", "exit", "stopped"}


@pytest.fixture
def paths(tmp_path):
    docs = tmp_path / "BENCHMARKS.md"
    shutil.copy(tts.BENCHMARKS_MD, docs)
    return {"docs": docs, "results": tmp_path / "results", "work": tmp_path / "work"}


def run(paths, *flags, train=TRAIN):
    json_path = paths["results"] / "time_to_score_point_uniform.json"
    argv = ["--env", "point", "--delay", "uniform", "--seeds", "2", "--json", json_path, "--results",
            paths["results"], "--docs", paths["docs"], "--work", paths["work"], *flags, "--", *train]
    code = tts.main([str(a) for a in argv])
    with open(json_path) as f:
        return code, json.load(f)


def section(docs):
    text = docs.read_text()
    return text.split(tts.BEGIN)[1].split(tts.END)[0]


def test_a_reached_target_is_timed_and_the_run_stopped(paths):
    # A random policy scores about -20 here: the first evaluation (at the warm-up's end) reaches -1e9.
    code, data = run(paths, "--runs", "cold", "--target=-1e9")
    assert code == 0
    (row,) = data["rows"]
    assert FIELDS <= set(row) and row["run"] == "cold" and row["reached"] is True
    assert row["target"] == -1e9 and row["env_steps"] == 200 and row["seed_mean"] < 0
    assert 0 < row["seconds"] <= row["process_s"] and row["cache_entries_before"] == 0
    assert row["train_command"].startswith("python -m d2ac_jax.train --env point --delay uniform --seeds 2 --set")
    assert row["command"].startswith("python experiments/time_to_score.py --env point")
    assert row["jax"] and row["card"] and row["commit"]
    # Stopped by its SIGINT: a checkpoint after the chunk, not a finished run.
    assert row["stopped"] is True and row["exit"] == 130
    with open(paths["work"] / "cold" / "summary.json") as f:
        assert json.load(f)["finished"] is False
    assert os.listdir(paths["work"] / "xla")  # the cold run filled the cache it started empty
    part = section(paths["docs"])
    assert "| point, uniform | 2 | -1,000,000,000.0 | cold | **" in part and "- A: `python experiments" in part


@pytest.mark.slow  # 27 s on 2 cores; the reached case above runs the same code path
def test_a_time_limit_is_not_reached(paths):
    code, data = run(paths, "--runs", "cold", "--target", "1e9", "--time-limit", "0.5", "--stop-wait", "20")
    assert code == tts.EXIT_NOT_REACHED
    (row,) = data["rows"]
    assert row["reached"] is False and row["seconds"] is None and row["env_steps"] is None
    assert row["not_reached_because"].startswith("time limit") and row["stopped"] is True
    # Signalled within its imports: 130, or 1 where the interrupt broke an extension's import.
    assert row["exit"] != 0
    assert "| cold | not reached in " in section(paths["docs"])


def test_evaluations_wait_for_every_seed():
    rows = [{"seed": 0, "env_steps": 10, "return_mean": 1.0, "wall_time": 2.0},
            {"seed": 1, "env_steps": 10, "return_mean": 3.0, "wall_time": 2.0},
            {"seed": 0, "env_steps": 20, "return_mean": 9.0, "wall_time": 4.0}]  # seed 1's row not in yet
    assert tts.evaluations(rows, 2) == [{"env_steps": 10, "mean": 2.0, "wall_time": 2.0}]
    assert tts.first_reaching(tts.evaluations(rows, 2), 2.0)["env_steps"] == 10
    assert tts.first_reaching(tts.evaluations(rows, 2), 2.5) is None


def test_no_rows_say_the_numbers_are_to_come(tmp_path):
    assert "GPU numbers are to come" in tts.table([])
    docs = tmp_path / "d.md"
    docs.write_text(f"head\n{tts.BEGIN}\nold\n{tts.END}\ntail\n")
    assert tts.main(["--table-only", "--docs", str(docs), "--results", str(tmp_path)]) == 0
    assert docs.read_text() == f"head\n{tts.BEGIN}\n{tts.table([])}\n{tts.END}\ntail\n"


def test_the_repo_docs_table_is_the_generated_one():
    import glob

    part = section(__import__("pathlib").Path(tts.BENCHMARKS_MD))
    assert part.strip() == tts.table(glob.glob(os.path.join(tts.RESULTS, "time_to*.json"))).strip()


@pytest.mark.parametrize("argv,fragment", [
    (["--env", "point", "--delay", "uniform"], "no paper score for point under uniform; give --target"),
    (["--runs", "warm"], "--runs warm needs --compile-cache"),
    (["--runs", "hot"], "--runs 'hot'"),
    (["--", "--seeds", "8"], "--seeds after --: the benchmark sets these"),
    (["--target", "x"], "argument --target: invalid float value"),
])
def test_bad_input_is_one_error_line(argv, fragment, capsys):
    assert tts.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and fragment in err, err


def test_a_cold_run_wants_an_empty_cache(tmp_path, capsys):
    (tmp_path / "entry").write_text("x")
    assert tts.main(["--runs", "cold", "--compile-cache", str(tmp_path)]) == 2
    assert "is not empty, so the run would not be cold" in capsys.readouterr().err


def test_default_targets_are_the_papers():
    from paper_table import PAPER

    assert len(tts.TARGETS) == len(PAPER)
    assert tts.TARGETS[("hopper", "uniform")] == 2827.3 and tts.TARGETS[("hopper", "constant:5")] == 2947.8
    assert tts.TARGETS[("walker2d", "gamma")] == 4584.5
    assert tts.json_path("hopper", "constant:5").endswith("results/benchmarks/time_to_score_hopper_constant5.json")


@pytest.mark.slow  # about a minute on 2 busy cores: two processes
def test_cold_then_warm_shares_the_cache(paths):
    code, data = run(paths, "--target=-1e9")
    assert code == 0
    cold, warm = data["rows"]
    assert (cold["run"], warm["run"]) == ("cold", "warm")
    assert cold["cache_entries_before"] == 0 < warm["cache_entries_before"]
    assert warm["reached"] and warm["train_command"] == cold["train_command"]
