"""Evaluations that outlast the interval between them, end to end: several ride at once, periodic
checkpoints keep them, and resumes take them up (the command-line trainer on the toy point env).

Apart from tests/test_cli.py (whose helpers it uses) so that the two files can run in parallel.
"""

import os
import shutil

import pytest

from d2ac_jax.run_log import read_jsonl
from test_cli import ALONG, N, NO_TB, TINY, _rows, cache_dir, ckpt_steps, cli, leaves_equal, restore  # noqa: F401


@pytest.fixture(scope="module")
def overlapping(cache_dir, tmp_path_factory):
    """Episodes of 150 steps (1.5 chunks), an evaluation due every chunk: evaluated between chunks,
    and alongside, where two evaluations ride at once and the periodic checkpoints hold one."""
    args = TINY + NO_TB + ["--set", "episode_length=150", "--eval-every", 400, "--seeds", 2, "--total-steps", N]
    base = tmp_path_factory.mktemp("overlapping")
    runs = {}
    for name, extra in (("between", []), ("alongside", ALONG)):
        out = str(base / name)
        rc, err = cli(args + extra + ["--out", out])
        assert rc == 0, err
        runs[name] = (out, err)
    return runs


def test_overlapping_evaluations_ride_together_and_equal_those_between_chunks(overlapping):
    (between, _), (along, err) = overlapping["between"], overlapping["alongside"]
    assert "up to 2 evaluations at once" in err
    evals = _rows(along, "eval")
    assert [(r["seed"], r["env_steps"]) for r in evals] == [(s, e) for e in range(200, N + 1, 400) for s in (0, 1)]
    assert evals == _rows(between, "eval")
    assert _rows(along, "train") == _rows(between, "train")
    assert leaves_equal(restore(along)[0], restore(between)[0])
    # A periodic save does not wait: the checkpoint at 2600 holds the evaluation started at 2200,
    # which ends a chunk later; the final one holds none.
    assert ckpt_steps(along) == [1800, 2600, N]
    riding = restore(along, 2600)[1]["riding"]
    assert riding["slots"] == 2 and riding["episodes"] == 4
    assert [e["env_steps"] for e in riding["evaluations"] if e is not None] == [2200]
    assert "riding" not in restore(along, N)[1]


@pytest.mark.slow  # 20 s; riders at a checkpoint resume exactly in the test above
def test_a_stop_right_after_a_checkpoint_holding_riders_resumes_to_the_same_rows(overlapping, tmp_path):
    """A checkpoint every chunk: the time limit stops the run at the step just saved with an
    evaluation riding; the stop logs it, keeps that checkpoint, and the resume makes it again."""
    between = overlapping["between"][0]
    out = str(tmp_path / "run")
    args = TINY + NO_TB + ALONG + ["--set", "episode_length=150", "--eval-every", 400, "--seeds", 2,
                                   "--total-steps", N, "--checkpoint-every", 400]
    rc, err = cli(args + ["--time-limit", 1, "--out", out])
    assert rc == 0 and "time limit reached" in err, err
    assert ckpt_steps(out) == [600]
    assert [e["env_steps"] for e in restore(out)[1]["riding"]["evaluations"] if e is not None] == [200]
    assert [r["env_steps"] for r in read_jsonl(os.path.join(out, "eval.jsonl"))] == [200, 200]
    rc, err = cli(["--resume", out] + NO_TB)
    assert rc == 0, err
    assert _rows(out, "eval") == _rows(between, "eval")
    assert _rows(out, "train") == _rows(between, "train")


@pytest.mark.slow  # 23 s
def test_one_slot_steps_the_riding_evaluation_alone_before_the_next(overlapping, tmp_path):
    between = overlapping["between"][0]
    out = str(tmp_path / "run")
    rc, err = cli(TINY + NO_TB + ALONG + ["--set", "episode_length=150", "--eval-every", 400, "--seeds", 2,
                                          "--total-steps", N, "--set", "eval_slots=1", "--out", out])
    assert rc == 0, err
    assert "up to 1 evaluation at once" in err
    assert _rows(out, "eval") == _rows(between, "eval")
    riding = restore(out, 2600)[1]["riding"]
    assert riding["slots"] == 1 and [e["env_steps"] for e in riding["evaluations"]] == [2200]


@pytest.mark.parametrize("resumed", [[], ["--set", "eval_alongside=false"]], ids=["alongside", "between-chunks"])
def test_evaluations_riding_at_a_checkpoint_resume_from_it(overlapping, tmp_path, resumed):
    """The process died after the checkpoint at 2600 (its later checkpoint removed, its later rows
    stale): the resumed run takes the riding evaluation up where it was, alongside or alone, and
    ends with the rows and state of the run evaluating between chunks."""
    (between, _), (along, _) = overlapping["between"], overlapping["alongside"]
    out = str(tmp_path / "run")
    shutil.copytree(along, out)
    shutil.rmtree(os.path.join(out, "checkpoints", str(N)))
    rc, err = cli(["--resume", out] + NO_TB + resumed)
    assert rc == 0, err
    assert "resumed from env step 2600" in err
    assert _rows(out, "eval") == _rows(between, "eval")
    assert _rows(out, "train") == _rows(between, "train")
    assert leaves_equal(restore(out)[0], restore(between)[0])
