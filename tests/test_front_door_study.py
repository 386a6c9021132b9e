"""experiments/front_door_study.py and study_gpu.sh's start-train: long front-door runs and their table."""

import json
import os
import subprocess
import sys
import tarfile

import numpy as np
import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "experiments"))

import front_door_study  # noqa: E402

TINY = ("--env point --total-steps 600 --num-envs 4 --set updates_per_step=1 --set log_every=200 --eval-every 200 "
        "--set eval_episodes=2 --set hidden=[16] --set warmup_steps=100 --set buffer_size=1000 --set batch_size=16 "
        "--set episode_length=50")


def _fake_run(directory, curves, law="send", layout=(4096, 204), finished=True):
    """A run directory as the trainer writes it: ``curves`` [evaluations, seeds] of eval returns."""
    os.makedirs(directory)
    config = {"sdr_law": law, "sdr_unapplied": "fallback", "sdr_return": "single", "num_envs": layout[0],
              "updates_per_step": layout[1]}
    with open(os.path.join(directory, "config.yaml"), "w") as f:
        yaml.safe_dump(config, f)
    with open(os.path.join(directory, "eval.jsonl"), "w") as f:
        for i, per_seed in enumerate(curves):
            for seed, value in enumerate(per_seed):
                f.write(json.dumps({"seed": seed, "delay": None, "env_steps": (i + 1) * 500_000, "updates": i,
                                    "return_mean": value, "return_sem": 0.0}) + "\n")
    if finished is None:  # still running (or killed): the trainer writes summary.json at the end
        return
    with open(os.path.join(directory, "summary.json"), "w") as f:
        json.dump({"finished": finished, "updates": 1000, "wall_time_s": 12.0, "config": config,
                   "eval_return_per_seed": list(curves[-1])}, f)


def test_the_table_holds_the_targets_against_a_numpy_reading(tmp_path):
    rng = np.random.default_rng(0)
    steady = np.full((8, 4), 3000.0) + rng.normal(0, 50, (8, 4))  # flat near 3000: both targets hold
    falling = np.concatenate([np.full((3, 4), 3500.0), np.full((5, 4), 2900.0)]) + rng.normal(0, 50, (8, 4))
    _fake_run(tmp_path / "a", steady)
    _fake_run(tmp_path / "b", falling, law="hindsight", layout=(1024, 51))
    assert front_door_study.main(["--out", str(tmp_path)]) == 0
    rows = [line for line in (tmp_path / "RESULTS.md").read_text().splitlines() if line.startswith("| send")
            or line.startswith("| hindsight")]
    assert len(rows) == 2 and (tmp_path / "curves.png").stat().st_size > 0
    for line, curves in zip(rows, (steady, falling)):
        cells = [c.strip() for c in line.strip("|").split("|")]
        mean = curves.mean(axis=1)
        final = curves[-1]
        assert cells[3] == f"{final.mean():.1f} ± {final.std(ddof=1) / 2:.1f}"
        assert cells[4] == f"{mean[-5:].mean():.1f}"
        assert cells[5] == f"{mean.max():.1f} at {(mean.argmax() + 1) * 0.5:.2f}M"
        ok = final.mean() >= 2827 and mean[-5:].mean() >= 0.9 * mean.max()
        assert cells[-1] == ("yes" if ok else "no")
    assert rows[0].startswith("| send/fallback 4096x204 ") and rows[0].endswith("| yes |")
    assert rows[1].startswith("| hindsight/fallback 1024x51 ") and rows[1].endswith("| no |")  # 2900 < 0.9 x 3500


@pytest.mark.parametrize("finished", [False, None])  # None: no summary.json yet
def test_an_unfinished_run_has_no_final_and_never_meets_the_target(tmp_path, finished):
    _fake_run(tmp_path / "a", np.full((6, 4), 4000.0), finished=finished)
    front_door_study.main(["--out", str(tmp_path)])
    (line,) = [x for x in (tmp_path / "RESULTS.md").read_text().splitlines() if x.startswith("| send")]
    assert "| unfinished |" in line and line.endswith("| no |")
    assert "| 4000.0 at 0.50M |" in line  # the curve so far still counts


def test_the_critic_q_is_the_seed_mean_of_the_last_training_log(tmp_path):
    rng = np.random.default_rng(1)
    q = rng.uniform(40, 60, (3, 4))  # [logs, seeds]
    _fake_run(tmp_path / "a", np.full((6, 4), 1000.0))
    with open(tmp_path / "a" / "train.jsonl", "w") as f:
        for i, per_seed in enumerate(q):
            for seed, value in enumerate(per_seed):
                f.write(json.dumps({"seed": seed, "delay": None, "env_steps": (i + 1) * 409_600,
                                    "q_mean": value}) + "\n")
    _fake_run(tmp_path / "b", np.full((6, 4), 1000.0), law="hindsight")  # no train.jsonl
    front_door_study.main(["--out", str(tmp_path)])
    head, _, a, b = [x for x in (tmp_path / "RESULTS.md").read_text().splitlines() if x.startswith("|")]
    column = [c.strip() for c in head.strip("|").split("|")].index("critic Q, last log")
    assert a.strip("|").split("|")[column].strip() == f"{q[-1].mean():.1f}"
    assert b.strip("|").split("|")[column].strip() == "-"


def test_an_empty_directory_is_one_error_line(tmp_path):
    with pytest.raises(SystemExit, match="no run directory"):
        front_door_study.main(["--out", str(tmp_path)])


def _alive(tmp_path, i):
    try:
        os.kill(int((tmp_path / "study" / f"stream{i}.pid").read_text()), 0)
        return True
    except (OSError, ValueError):
        return False


def _study_gpu(tmp_path, *args, **env_vars):
    env = {**os.environ, "PYTHON": sys.executable, "STUDY": str(tmp_path / "study"), "OUT": str(tmp_path),
           "JAX_PLATFORMS": "cpu", "PYTHONPATH": ROOT, **env_vars}
    return subprocess.run(["bash", os.path.join(ROOT, "experiments", "study_gpu.sh"), *args], env=env,
                          capture_output=True, text=True, timeout=300)


def test_start_train_runs_named_streams_and_packs_them_without_checkpoints(tmp_path):
    for names, why in ((("a", "b c"), "run name 'b c'"), (("..", "a"), "run name '..'"), (("a", "a"), "given twice")):
        bad = _study_gpu(tmp_path, "start-train", names[0], TINY, names[1], TINY)
        assert bad.returncode == 2 and why in bad.stderr, bad.stderr
    assert not (tmp_path / "study").exists()  # refused before any stream started
    started = _study_gpu(tmp_path, "start-train", "one", TINY, "two", TINY + " --seeds 2")
    assert started.returncode == 0, started.stdout + started.stderr
    done = _study_gpu(tmp_path, "wait", "240")
    assert done.returncode == 0 and "DONE" in done.stdout, done.stdout + done.stderr
    for name, seeds in (("one", 1), ("two", 2)):
        summary = json.load(open(tmp_path / "study" / name / "summary.json"))
        assert summary["finished"] and len(summary["eval_return_per_seed"]) == seeds
        assert (tmp_path / "study" / name / "checkpoints").is_dir()  # kept on the machine
    with tarfile.open(tmp_path / "study.tgz") as tar:
        names = tar.getnames()
    assert {"study/one/eval.jsonl", "study/two/eval.jsonl"} <= set(names)
    assert not any("checkpoints" in n for n in names)


def test_without_a_target_there_is_no_target_column_and_negative_returns_have_no_ratio(tmp_path):
    _fake_run(tmp_path / "a", np.full((6, 4), -300.0))
    front_door_study.main(["--out", str(tmp_path), "--target", "none", "--title", "pendulum"])
    text = (tmp_path / "RESULTS.md").read_text()
    assert text.startswith("# pendulum\n")
    head, rule, line = [x for x in text.splitlines() if x.startswith("|")]
    assert "final >=" not in head and head.count("|") == rule.count("|") == line.count("|") == 10
    assert line.split("|")[7].strip() == "-"  # last 5 / best means nothing below zero
    with pytest.raises(SystemExit, match="--target 'x'"):
        front_door_study.main(["--out", str(tmp_path), "--target", "x"])


def test_a_stream_that_dies_at_once_fails_the_start_and_a_running_one_refuses_another(tmp_path):
    long = TINY.replace("--total-steps 600", "--total-steps 10000000")
    for bad in ("1.5", "0", "x; rm -rf /"):
        refused = _study_gpu(tmp_path, "start-train", "long", long, FRACTION=bad)
        assert refused.returncode == 2 and "is not a number between 0 and 1" in refused.stderr, refused.stderr
    refused = _study_gpu(tmp_path, "start-train", "a", long, "b", long, FRACTION="0.5")
    assert refused.returncode == 2 and "x 2 streams is more than the GPU memory" in refused.stderr, refused.stderr
    assert not (tmp_path / "study").exists()  # refused before prepare touched anything
    proc = _study_gpu(tmp_path, "start-train", "long", long, "bad", TINY + " --no-such-flag", FRACTION=".3")
    try:
        assert proc.returncode == 1 and "stream stream2.log ended at once" in proc.stderr, proc.stdout + proc.stderr
        assert "stream1.log ended" not in proc.stderr and _alive(tmp_path, 1)
        pid = int((tmp_path / "study" / "stream1.pid").read_text())
        environ = open(f"/proc/{pid}/environ", "rb").read().split(b"\0")
        assert b"XLA_PYTHON_CLIENT_MEM_FRACTION=0.3" in environ  # FRACTION's, not 0.9 / 2
        again = _study_gpu(tmp_path, "start-train", "other", TINY)
        assert again.returncode == 2 and "a stream already writes" in again.stderr
        assert not (tmp_path / "study" / "other").exists()
    finally:
        os.kill(int((tmp_path / "study" / "stream1.pid").read_text()), 15)
    done = _study_gpu(tmp_path, "wait", "60")
    assert "DONE" in done.stdout


@pytest.mark.parametrize("algo, expected", [("d2ac", "hindsight/fallback 4096x204"),
                                            ("sac_sdr", "hindsight/fallback sac_sdr 4096x204"),
                                            ("sac", "sac 4096x204"), ("brax_sac", "brax_sac 4096x204")])
def test_rows_name_the_law_only_where_the_algorithm_has_an_sdr_target(tmp_path, algo, expected):
    """A non-SDR algorithm's config.yaml still records the SDR keys; its row must not show them."""
    _fake_run(tmp_path / "run", np.full((3, 2), 100.0), law="hindsight")
    path = tmp_path / "run" / "config.yaml"
    path.write_text(yaml.safe_dump({**yaml.safe_load(path.read_text()), "algo": algo}))
    assert front_door_study.label(str(tmp_path / "run")) == expected


def _labelled(tmp_path, **config):
    (tmp_path / "run").mkdir(parents=True)
    (tmp_path / "run" / "config.yaml").write_text(yaml.safe_dump(config))
    return front_door_study.label(str(tmp_path / "run"))


def test_rows_name_the_hyperparameters_changed_from_the_env_config(tmp_path):
    """configs/hopper.yaml has hidden [256, 256, 256], policy_delay 2 and rates 1e-4: a run that
    changes two of them says so, and one that keeps the file's values carries no tag."""
    with open(os.path.join(ROOT, "configs", "hopper.yaml")) as f:
        hopper = {**yaml.safe_load(f), "obs_delay": "uniform", "sdr_law": "hindsight"}
    layout = f"{hopper['num_envs']}x{hopper['updates_per_step']}"
    assert _labelled(tmp_path / "a", **hopper) == f"hindsight/fallback {layout}"
    changed = {**hopper, "algo": "sac", "hidden": [256, 256], "policy_delay": 1}
    assert _labelled(tmp_path / "b", **changed) == f"sac {layout} hidden=[256,256] policy_delay=1"
    # The in-flight input is named whether or not it is the trainer's default (a label of a run
    # does not change with the defaults); the paper's input is the learner's own default.
    assert _labelled(tmp_path / "c", **hopper, sdr_input="in_flight") == f"hindsight/fallback {layout} sdr_input=in_flight"
    assert _labelled(tmp_path / "d", **hopper, sdr_input="obs") == f"hindsight/fallback {layout}"


def test_an_undelayed_run_is_named_by_its_algorithm_not_a_law(tmp_path):
    """Without delays every law gives the one-step target, so the row does not name one."""
    config = {"env": "hopper", "algo": "d2ac", "obs_delay": "none", "action_delay": "none",
              "sdr_law": "hindsight", "num_envs": 4096, "updates_per_step": 204}
    assert _labelled(tmp_path, **config) == "d2ac 4096x204"


def test_the_sdr_keys_name_no_run_they_do_nothing_in(tmp_path):
    """An algorithm without an SDR target, or a run without delays, trains the same under any input:
    its label names none."""
    with open(os.path.join(ROOT, "configs", "hopper.yaml")) as f:
        hopper = {**yaml.safe_load(f), "obs_delay": "constant:5", "sdr_input": "in_flight"}
    layout = f"{hopper['num_envs']}x{hopper['updates_per_step']}"
    assert _labelled(tmp_path / "a", **{**hopper, "algo": "sac_aug"}) == f"sac_aug {layout}"
    assert _labelled(tmp_path / "b", **{**hopper, "obs_delay": "none"}) == f"d2ac {layout}"
    assert _labelled(tmp_path / "c", **hopper) == f"send/fallback {layout} sdr_input=in_flight"
