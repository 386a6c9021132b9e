"""The command-line trainer end to end on the toy point env.

Runs share their directories through module-scoped fixtures, and a persistent
XLA compilation cache (a temporary directory for this module) lets runs of the
same configuration skip most of the compile time.
"""

import contextlib
import dataclasses
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import threading

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from d2ac_jax import config as config_lib
from d2ac_jax.checkpoint import Checkpointer
from d2ac_jax.run_log import read_jsonl
from d2ac_jax.train import Schedule, build_parser, main, resolve_config

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
QUICKSTART = os.path.join(REPO, "configs", "quickstart.yaml")

# Warm-up 200 env steps (50 iterations of 4 envs), chunks of 100 iterations = 400 env steps:
# chunks end at env steps 600, 1000, 1400, ..., 3400 (8 chunks); checkpoints every >= 800.
TINY = ["--env", "point", "--set", "hidden=[32,32]", "--set", "episode_length=20", "--num-envs", "4",
        "--set", "warmup_steps=200", "--set", "log_every=400", "--eval-every", "800", "--set", "eval_episodes=4",
        "--set", "batch_size=32", "--set", "buffer_size=5000", "--checkpoint-every", "800", "--total-steps", "3400"]
NO_TB = ["--no-tensorboard"]
N, HALF = 3400, 1800
TIME_COLUMNS = {"wall_time", "env_steps_per_s", "updates_per_s"}
ALONG = ["--set", "eval_alongside=true"]  # on a CPU it is off unless asked for


# ---------------------------------------------------------------------------------------------- helpers

@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    """A persistent compilation cache for this module (in-process and subprocess runs)."""
    from jax.experimental.compilation_cache import compilation_cache as cc

    path = str(tmp_path_factory.mktemp("xla_cache"))
    names = {"jax_compilation_cache_dir": path, "jax_persistent_cache_min_compile_time_secs": 0.0,
             "jax_persistent_cache_min_entry_size_bytes": 0}
    old = {k: getattr(jax.config, k) for k in names}
    for k, v in names.items():
        jax.config.update(k, v)
    cc.reset_cache()
    yield path
    for k, v in old.items():
        jax.config.update(k, v)
    cc.reset_cache()


def sub_env(cache_dir, xla_flags="", **extra):
    """This process's environment for a CLI subprocess; ``xla_flags`` adds to the suite's XLA_FLAGS."""
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {xla_flags}".strip()
    env.update(JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=cache_dir, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
               JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0", PYTHONUNBUFFERED="1", **extra)
    return env


def cli(args):
    """``main(args)`` in-process: (exit code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in args])
        except SystemExit as e:  # argparse
            rc = e.code
    return rc, err.getvalue()


def summary(run_dir):
    with open(os.path.join(run_dir, "summary.json")) as f:
        return json.load(f)


def ckpt_steps(run_dir):
    return sorted(Checkpointer(os.path.join(run_dir, "checkpoints")).steps())


_LIKE = {}


def restore(run_dir, step=None):
    """The saved TrainState of every seed (leaves [seeds, ...]) and its metadata."""
    from d2ac_jax.sweep import make_sweep, seed_keys
    from d2ac_jax.trainer import make_train

    cfg = config_lib.load_yaml(os.path.join(run_dir, "config.yaml"))
    key = (cfg.replace(total_steps=1, eval_every=1, checkpoint_every=1), )
    if key not in _LIKE:
        sweep = make_sweep(make_train(cfg), cfg.num_seeds, Schedule.of(cfg).chunk_iterations)
        _LIKE[key] = sweep.abstract_state(seed_keys(cfg.seed, cfg.num_seeds))
    return Checkpointer(os.path.join(run_dir, "checkpoints")).restore(_LIKE[key], step)


def leaves_equal(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(la) == len(lb) and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


def max_abs_diff(a, b):
    return max(float(np.max(np.abs(np.asarray(x, np.float64) - np.asarray(y, np.float64))))
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def seed_slice(tree, i):
    return jax.tree.map(lambda x: x[i:i + 1], tree)


def assert_one_line_error(rc, err, *fragments):
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, (rc, err)
    assert "Traceback" not in err, err
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    for frag in fragments:
        assert frag in lines[0], (frag, lines[0])


# ---------------------------------------------------------------------------------------------- runs

@pytest.fixture(scope="module")
def straight(cache_dir, tmp_path_factory):
    """N env steps, 2 seeds, TensorBoard on."""
    out = str(tmp_path_factory.mktemp("straight") / "run")
    rc, err = cli(TINY + ["--seeds", 2, "--total-steps", N, "--out", out])
    assert rc == 0, err
    return out, err


@pytest.fixture(scope="module")
def halves(cache_dir, tmp_path_factory):
    """N/2 steps, then --resume to N; a stale row past the checkpoint is planted before resuming."""
    out = str(tmp_path_factory.mktemp("halves") / "run")
    rc1, err1 = cli(TINY + NO_TB + ["--seeds", 2, "--total-steps", HALF, "--out", out])
    assert rc1 == 0, err1
    first = {"summary": summary(out), "steps": ckpt_steps(out)}
    # As if the process had logged a chunk past its last checkpoint and then died.
    rows = read_jsonl(os.path.join(out, "train.jsonl"))
    stale = {**rows[-1], "env_steps": HALF + 400, "critic_loss": 12345.0}
    with open(os.path.join(out, "train.jsonl"), "a") as f:
        f.write(json.dumps(stale) + "\n")
    rc2, err2 = cli(["--resume", out, "--total-steps", N] + NO_TB)
    assert rc2 == 0, err2
    return out, first, err2


@pytest.fixture(scope="module")
def single(cache_dir, tmp_path_factory):
    """One seed, stopped by --time-limit after its first chunk, then resumed to N; TensorBoard on.

    A checkpoint every chunk, so the time-limit checkpoint falls on a step just saved.
    """
    out = str(tmp_path_factory.mktemp("single") / "run")
    rc1, err1 = cli(TINY + ["--checkpoint-every", 400, "--seeds", 1, "--total-steps", N, "--time-limit", 1,
                           "--out", out])
    first = {"rc": rc1, "err": err1, "summary": summary(out), "steps": ckpt_steps(out)}
    rc2, err2 = cli(["--resume", out])
    return out, first, (rc2, err2)


# ---------------------------------------------------------------------------------------------- a run's outputs

def test_run_writes_all_outputs(straight):
    out, err = straight
    assert "2 seed(s) x 4 envs on 1 cpu device(s)" in err
    cfg = config_lib.load_yaml(os.path.join(out, "config.yaml"))
    assert (cfg.env, cfg.num_seeds, cfg.total_steps, cfg.num_envs, cfg.hidden) == ("point", 2, N, 4, (32, 32))
    assert cfg.log_every == 400 and cfg.eval_every == 800 and cfg.buffer_size == 5000

    chunk_ends = list(range(600, N + 1, 400))
    train_rows = read_jsonl(os.path.join(out, "train.jsonl"))
    assert [(r["seed"], r["env_steps"]) for r in train_rows] == [(s, e) for e in chunk_ends for s in (0, 1)]
    for r in train_rows:
        assert r["updates"] == (r["env_steps"] - 200) // 4  # one update per vector step after warm-up
        for k in ("critic_loss", "policy_loss", "alpha", "entropy", "env_steps_per_s"):
            assert np.isfinite(r[k]), (k, r)
    # Evaluation before training (warm-up end), then every >= 800 env steps, and at the end.
    eval_rows = read_jsonl(os.path.join(out, "eval.jsonl"))
    assert [(r["seed"], r["env_steps"]) for r in eval_rows] == [(s, e) for e in (200, 1000, 1800, 2600, 3400)
                                                                 for s in (0, 1)]
    for r in eval_rows:
        assert -20 * 3.6 < r["return_mean"] < 0 and r["return_sem"] >= 0  # 20 steps of -distance
    # The CSVs hold the same rows.
    for stream, rows in (("train", train_rows), ("eval", eval_rows)):
        with open(os.path.join(out, f"{stream}.csv")) as f:
            lines = f.read().splitlines()
        assert lines[0].split(",") == list(rows[0]) and len(lines) == len(rows) + 1
        assert [line.split(",")[:2] for line in lines[1:]] == [[str(r["seed"]), str(r["env_steps"])] for r in rows]
    for seed in (0, 1):
        events = [f for f in os.listdir(os.path.join(out, "tb", f"seed_{seed}")) if f.startswith("events.out.tfevents")]
        assert events and all(os.path.getsize(os.path.join(out, "tb", f"seed_{seed}", f)) > 0 for f in events)
    assert ckpt_steps(out) == [1800, 2600, 3400]  # periodic at 1000, 1800, 2600, final 3400; keep 3
    s = summary(out)
    assert s["finished"] is True and s["env_steps"] == N and s["updates"] == (N - 200) // 4
    assert s["eval_return_per_seed"] == [r["return_mean"] for r in eval_rows[-2:]]
    assert s["config"] == cfg.to_dict()


def test_two_seeds_differ(straight):
    out, _ = straight
    state, meta = restore(out)
    assert meta["step"] == N and meta["progress"]["iterations"] == (N - 200) // 4
    params = state.agent.policy_params
    assert all(x.shape[0] == 2 for x in jax.tree.leaves(params))
    assert max_abs_diff(seed_slice(params, 0), seed_slice(params, 1)) > 0.1
    final = [r for r in read_jsonl(os.path.join(out, "eval.jsonl")) if r["env_steps"] == N]
    assert final[0]["return_mean"] != final[1]["return_mean"]
    losses = [r["critic_loss"] for r in read_jsonl(os.path.join(out, "train.jsonl")) if r["env_steps"] == N]
    assert losses[0] != losses[1]


# ---------------------------------------------------------------------------------------------- resume

def test_resume_is_exact(straight, halves):
    out_h, first, err = halves
    assert first["summary"]["finished"] is True and first["summary"]["env_steps"] == HALF
    assert first["steps"] == [1000, 1800]
    assert f"resumed from env step {HALF}" in err
    a, meta_a = restore(straight[0])
    h, meta_h = restore(out_h)
    assert meta_a["step"] == meta_h["step"] == N
    # Policy parameters bitwise equal, and so is everything else (critic, targets, optimisers,
    # temperature, PRNG keys, env and delay queues, replay buffer, counters).
    assert leaves_equal(a.agent.policy_params, h.agent.policy_params)
    assert leaves_equal(a, h)
    assert summary(out_h)["finished"] is True and summary(out_h)["env_steps"] == N


@pytest.mark.slow  # 28 s; test_resume_is_exact stays fast
def test_resume_is_exact_under_random_delays(cache_dir, tmp_path):
    """The same with gamma delays: the delay queues, their PRNG keys and messages in flight, the
    action history and the SDR window's buffer rows come back too."""
    delayed = TINY + NO_TB + ["--delay", "gamma", "--set", "updates_per_step=1"]
    total, half = 1400, 1000  # chunk boundaries: 200 warm-up steps + chunks of 400
    out_a, out_h = str(tmp_path / "straight"), str(tmp_path / "halves")
    rc, err = cli(delayed + ["--total-steps", total, "--out", out_a])
    assert rc == 0, err
    rc, err = cli(delayed + ["--total-steps", half, "--out", out_h])
    assert rc == 0, err
    rc, err = cli(["--resume", out_h, "--total-steps", total] + NO_TB)
    assert rc == 0, err
    assert f"resumed from env step {half}" in err
    a, meta_a = restore(out_a)
    h, meta_h = restore(out_h)
    assert meta_a["step"] == meta_h["step"] == total
    assert a.env.env.queues.obs.shape[-2] > 1  # there is a queue to get wrong
    assert leaves_equal(a, h)


@pytest.mark.slow  # 30 s: two processes sharing a compilation cache
def test_resume_compiles_nothing_new(cache_dir, tmp_path):
    """A resumed run's chunk program is the fresh run's, so the compilation cache has it (lowered
    from the restored, device-committed arrays it was another program: a miss, 15.6 s against 3.9 s
    for a small hopper run on the 2-core CPU). A batch size no other test of this module uses, so
    that no earlier resume has put the program in the module's cache."""
    out = str(tmp_path / "run")
    rc, err = cli(TINY + NO_TB + ALONG + ["--seeds", 2, "--set", "batch_size=24", "--total-steps", 1000,
                                          "--out", out])
    assert rc == 0, err
    def programs():
        # The chunk programs (fresh, a resumed run's) are by far the largest entries here, over
        # 500 kB; small ones (restore's own ops) may be new.
        return {f for f in os.listdir(cache_dir) if os.path.getsize(os.path.join(cache_dir, f)) > 200_000}

    before = programs()
    assert before
    rc, err = cli(["--resume", out, "--total-steps", 1400] + NO_TB)
    assert rc == 0 and "resumed from env step 1000" in err, err
    assert programs() == before


def test_resume_logs_have_no_duplicates(straight, halves):
    out_h = halves[0]
    rows_h = read_jsonl(os.path.join(out_h, "train.jsonl"))
    keys = [(r["seed"], r["env_steps"]) for r in rows_h]
    assert len(keys) == len(set(keys))
    assert all(r["critic_loss"] != 12345.0 for r in rows_h)  # the stale row past the checkpoint is gone
    rows_a = read_jsonl(os.path.join(straight[0], "train.jsonl"))
    assert keys == [(r["seed"], r["env_steps"]) for r in rows_a]
    # The same training: every logged metric but the timings is identical.
    for ra, rh in zip(rows_a, rows_h):
        assert {k: v for k, v in ra.items() if k not in TIME_COLUMNS} == \
               {k: v for k, v in rh.items() if k not in TIME_COLUMNS}
    ev = [(r["seed"], r["env_steps"]) for r in read_jsonl(os.path.join(out_h, "eval.jsonl"))]
    assert len(ev) == len(set(ev))
    assert ev == [(s, e) for e in (200, 1000, 1800, 2600, 3400) for s in (0, 1)]
    # Wall time adds up over the two processes.
    walls = [r["wall_time"] for r in rows_h if r["seed"] == 0]
    assert walls == sorted(walls)
    with open(os.path.join(out_h, "train.csv")) as f:
        assert len(f.read().splitlines()) == len(rows_h) + 1


def test_time_limit_stops_resumably(straight, single):
    out, first, (rc2, err2) = single
    assert first["rc"] == 0, first["err"]
    assert "time limit reached" in first["err"]
    s = first["summary"]
    assert s["finished"] is False and s["env_steps"] < N
    assert first["steps"][-1] == s["env_steps"]  # the stop was checkpointed
    assert rc2 == 0, err2
    assert f"resumed from env step {s['env_steps']}" in err2
    assert summary(out)["finished"] is True and summary(out)["env_steps"] == N


def _tb_events(path):
    """The Event protos of one TensorBoard file (TFRecord framing: length, crc, data, crc)."""
    import struct

    from tensorboardX.proto import event_pb2

    with open(path, "rb") as f:
        data = f.read()
    i, events = 0, []
    while i < len(data):
        (n,) = struct.unpack("<Q", data[i:i + 8])
        event = event_pb2.Event()
        event.ParseFromString(data[i + 12:i + 12 + n])
        events.append(event)
        i += 16 + n
    return events


def test_tensorboard_after_resume_shows_each_step_once(single):
    """What TensorBoard shows: a SessionLog START at step T (purge_step) hides older events at >= T."""
    out, first, _ = single
    tb = os.path.join(out, "tb", "seed_0")
    files = [_tb_events(os.path.join(tb, f)) for f in os.listdir(tb) if f.startswith("events.out.tfevents")]
    files.sort(key=lambda events: events[0].wall_time)
    assert len(files) == 2  # one per process
    visible = []
    for events in files:
        for e in events:
            if e.HasField("session_log") and e.session_log.status == e.session_log.START:
                visible = [(step, tag) for step, tag in visible if step < e.step]
            for v in e.summary.value:
                visible.append((e.step, v.tag))
    critic = sorted(step for step, tag in visible if tag == "train/critic_loss")
    assert critic == list(range(600, N + 1, 400))  # the checkpoint step's own row survives the resume
    evals = sorted(step for step, tag in visible if tag == "eval/return_mean")
    assert evals == [r["env_steps"] for r in read_jsonl(os.path.join(out, "eval.jsonl"))]


def test_seed_alone_equals_seed_of_sweep(straight, single):
    """Seed 0 of a 2-seed sweep and the same seed run alone (same base seed) are the same run."""
    a, _ = restore(straight[0])
    s, _ = restore(single[0])
    alone, in_sweep = s.agent.policy_params, seed_slice(a.agent.policy_params, 0)
    gap = max_abs_diff(seed_slice(a.agent.policy_params, 0), seed_slice(a.agent.policy_params, 1))
    assert max_abs_diff(alone, in_sweep) < 1e-4 < gap
    e_a = [r["return_mean"] for r in read_jsonl(os.path.join(straight[0], "eval.jsonl")) if r["seed"] == 0]
    e_s = [r["return_mean"] for r in read_jsonl(os.path.join(single[0], "eval.jsonl"))]
    assert e_s[0] == pytest.approx(e_a[0], abs=1e-4)  # before training: same parameters, same episodes


def test_resume_refuses_shape_changes(straight):
    out = straight[0]
    before = {f: os.path.getmtime(os.path.join(out, f)) for f in ("config.yaml", "train.jsonl")}
    for extra, key in [(["--num-envs", 8], "num_envs"), (["--set", "hidden=[64,64]"], "hidden"),
                       (["--seeds", 3], "num_seeds"), (["--delay", "gamma"], "obs_delay"),
                       (["--set", "batch_size=64"], "batch_size"), (["--seed", 5], "seed")]:
        assert_one_line_error(*cli(["--resume", out] + extra), "cannot change", key)
    assert {f: os.path.getmtime(os.path.join(out, f)) for f in before} == before
    assert ckpt_steps(out) == [1800, 2600, 3400]


def test_resume_of_finished_run_keeps_summary(straight, tmp_path):
    run = str(tmp_path / "run")
    shutil.copytree(straight[0], run)
    before = summary(run)
    rc, err = cli(["--resume", run] + NO_TB)
    assert rc == 0, err
    after = summary(run)
    assert after["finished"] is True and after["env_steps"] == N
    assert after["eval_return_per_seed"] == before["eval_return_per_seed"]
    assert after["eval_return"] == before["eval_return"]
    assert ckpt_steps(run) == ckpt_steps(straight[0])
    assert read_jsonl(os.path.join(run, "train.jsonl")) == read_jsonl(os.path.join(straight[0], "train.jsonl"))


def test_out_with_a_run_needs_resume(straight, tmp_path):
    assert_one_line_error(*cli(TINY + ["--out", straight[0]]), "already holds a run", "--resume")
    assert_one_line_error(*cli(TINY + ["--out", straight[0], "--dry-run"]), "already holds a run")
    assert ckpt_steps(straight[0]) == [1800, 2600, 3400]
    # A directory with a run's config but no checkpoint yet (it died early) is a run too: no mixing logs.
    d = tmp_path / "early"
    d.mkdir()
    shutil.copy(os.path.join(straight[0], "config.yaml"), d / "config.yaml")
    assert_one_line_error(*cli(TINY + ["--out", d]), "stopped before its first checkpoint", "delete it")


# ---------------------------------------------------------------------------------------------- damaged checkpoints

def _copy_run(src, dst):
    shutil.copytree(src, dst)
    return str(dst)


def _damage_middle(path):
    n = os.path.getsize(path)
    with open(path, "r+b") as f:
        f.seek(n // 2)
        data = f.read(32)
        f.seek(n // 2)
        f.write(bytes(b ^ 0xFF for b in data))


def _state_files(step_dir):
    return sorted(os.path.join(r, f) for r, _, fs in os.walk(os.path.join(step_dir, "state")) for f in fs)


@pytest.mark.parametrize("damage", ["flip_bytes", "delete_file", "metadata"])
def test_corrupt_checkpoint_is_refused(halves, tmp_path, damage):
    """Every checkpoint damaged: nothing to fall back to (tests/test_faults.py resumes past one)."""
    run = _copy_run(halves[0], tmp_path / "run")
    steps = ckpt_steps(run)
    for step in steps:
        step_dir = os.path.join(run, "checkpoints", str(step))
        if damage == "flip_bytes":  # every data file, in the middle: sizes unchanged
            for p in _state_files(step_dir):
                if os.sep + "d" + os.sep in p:
                    _damage_middle(p)
        elif damage == "delete_file":
            os.remove(_state_files(step_dir)[-1])
        else:
            with open(os.path.join(step_dir, "meta", "metadata"), "w") as f:
                f.write("{not json")
    rc, err = cli(["--resume", run, "--total-steps", N + 400] + NO_TB)
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2 and "Traceback" not in err, err
    assert lines[-1].startswith("error:") and f"checkpoints/{N}" in lines[-1], err
    assert "corrupt" in lines[-1], lines[-1]
    # Nothing was overwritten or moved, not even the config (the refused resume asked for N + 400 steps).
    assert ckpt_steps(run) == steps and steps[-1] == N and summary(run)["env_steps"] == N
    assert not os.path.exists(os.path.join(run, "checkpoints_skipped"))
    assert config_lib.load_yaml(os.path.join(run, "config.yaml")).total_steps == N


def test_mismatched_checkpoint_is_refused(halves, single, tmp_path):
    # A checkpoint of another run (one seed, not two) as the newest step of this one.
    run = _copy_run(halves[0], tmp_path / "run")
    shutil.copytree(os.path.join(single[0], "checkpoints", str(N)), os.path.join(run, "checkpoints", "9999"))
    rc, err = cli(["--resume", run, "--total-steps", 10400] + NO_TB)
    assert rc == 2 and "Traceback" not in err, err
    assert err.splitlines()[-1].startswith("error:") and "does not match" in err.splitlines()[-1]
    # This run's config edited to another network size: the checkpoint no longer fits.
    run2 = _copy_run(halves[0], tmp_path / "run2")
    path = os.path.join(run2, "config.yaml")
    with open(path) as f:
        cfg = yaml.safe_load(f)
    with open(path, "w") as f:
        yaml.safe_dump({**cfg, "hidden": [16, 16]}, f)
    rc, err = cli(["--resume", run2, "--total-steps", N + 400] + NO_TB)
    assert rc == 2 and "Traceback" not in err, err
    assert "does not match" in err.splitlines()[-1]


# ---------------------------------------------------------------------------------------------- NaN

@pytest.fixture(scope="module")
def nan_run(cache_dir, tmp_path_factory):
    """Seed 1's policy parameters turn NaN in the 4th chunk (env steps 1400-1800)."""
    from d2ac_jax import sweep as sweep_lib

    real = sweep_lib.make_sweep

    def poisoned(trainer, num_seeds, chunk_iterations, **kw):
        sweep = real(trainer, num_seeds, chunk_iterations, **kw)

        def run(state):
            state, metrics = sweep.run(state)
            bad = state.iterations[1] > 300
            params = jax.tree.map(lambda p: p.at[1].set(jnp.where(bad, jnp.nan, p[1])), state.agent.policy_params)
            return state.replace(agent=state.agent.replace(policy_params=params)), metrics

        return dataclasses.replace(sweep, run=jax.jit(run, donate_argnums=0))

    out = str(tmp_path_factory.mktemp("nan") / "run")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sweep_lib, "make_sweep", poisoned)
        rc, err = cli(TINY + NO_TB + ["--seeds", 2, "--total-steps", N, "--out", out])
    return out, rc, err


def test_nan_stops_with_step_range(nan_run):
    out, rc, err = nan_run
    assert rc == 1, err
    msg = [line for line in err.splitlines() if "NaN or Inf" in line]
    assert len(msg) == 1, err
    assert "seed(s) [1]" in msg[0] and "between env steps 1400 and 1800" in msg[0]
    assert f"{os.path.join(out, 'checkpoints')}/1000" in msg[0]
    # No checkpoint after the bad chunk: the newest is the periodic one from before it.
    assert ckpt_steps(out) == [1000]
    state, _ = restore(out)
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(state.agent))
    s = summary(out)
    assert s["finished"] is False and s["env_steps"] == 1400
    assert max(r["env_steps"] for r in read_jsonl(os.path.join(out, "train.jsonl"))) == 1400


# ---------------------------------------------------------------------------------------------- signals

# SIGTERM: a checkpoint every chunk, so the signal's checkpoint falls on a step just saved.
# SIGINT-early: the signal comes during set-up (right after the banner, before compiling).
@pytest.mark.parametrize("sig,code,every,when", [(signal.SIGINT, 130, 800, "compiled a chunk"),
                                                 pytest.param(signal.SIGTERM, 143, 400, "compiled a chunk",
                                                              marks=pytest.mark.slow),
                                                 pytest.param(signal.SIGINT, 130, 800, "d2ac-jax",
                                                              marks=pytest.mark.slow)],
                         ids=["SIGINT", "SIGTERM", "SIGINT-early"])
def test_signal_checkpoints_and_resumes(cache_dir, tmp_path, sig, code, every, when):
    out = str(tmp_path / "run")
    proc = subprocess.Popen([sys.executable, "-m", "d2ac_jax.train", *map(str, TINY), *NO_TB, "--seeds", "2",
                             "--checkpoint-every", str(every), "--total-steps", "2000000", "--out", out],
                            cwd=REPO, env=sub_env(cache_dir), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    watchdog = threading.Timer(300, proc.kill)
    watchdog.start()
    try:
        head = []
        for line in proc.stderr:
            head.append(line)
            if line.startswith(when):
                break
        proc.send_signal(sig)
        _, tail = proc.communicate(timeout=240)
    finally:
        watchdog.cancel()
    err = "".join(head) + tail
    name = signal.Signals(sig).name
    assert proc.returncode == code, err
    assert "Traceback" not in err, err
    assert f"stopped by {name}" in err and "--resume" in err
    steps = ckpt_steps(out)
    assert steps and (f"checkpoint ({name}) at env step {steps[-1]}" in err
                      or f"checkpoint (periodic) at env step {steps[-1]}" in err)
    s = summary(out)
    assert s["finished"] is False and s["env_steps"] == steps[-1] < 2_000_000
    assert max(r["env_steps"] for r in read_jsonl(os.path.join(out, "train.jsonl"))) == steps[-1]
    # The run continues from the checkpoint and finishes.
    rc, err2 = cli(["--resume", out, "--total-steps", steps[-1] + 800] + NO_TB)
    assert rc == 0, err2
    assert f"resumed from env step {steps[-1]}" in err2
    s = summary(out)
    assert s["finished"] is True and s["env_steps"] == steps[-1] + 800
    keys = [(r["seed"], r["env_steps"]) for r in read_jsonl(os.path.join(out, "train.jsonl"))]
    assert len(keys) == len(set(keys))


# ---------------------------------------------------------------------------------------------- evaluation alongside

def _rows(run_dir, stream):
    return [{k: v for k, v in r.items() if k not in TIME_COLUMNS} for r in read_jsonl(os.path.join(run_dir, f"{stream}.jsonl"))]


def test_alongside_run_equals_run_evaluating_between_chunks(straight, tmp_path):
    """The straight run again with its evaluations riding along: the same evaluations, training and state."""
    out = str(tmp_path / "run")
    rc, err = cli(TINY + NO_TB + ALONG + ["--seeds", 2, "--total-steps", N, "--out", out])
    assert rc == 0, err
    assert "evaluation episodes step alongside training" in err
    assert "evaluation episodes" not in straight[1]
    assert _rows(out, "eval") == _rows(straight[0], "eval")
    assert _rows(out, "train") == _rows(straight[0], "train")
    assert leaves_equal(restore(out)[0], restore(straight[0])[0])
    assert summary(out)["eval_return"] == summary(straight[0])["eval_return"]


@pytest.mark.parametrize("resumed", [pytest.param([], marks=pytest.mark.slow),
                                     pytest.param(["--set", "eval_alongside=false"], marks=pytest.mark.slow)],
                         ids=["alongside", "between-chunks"])
def test_alongside_evaluation_due_at_a_stop_runs_after_the_resume(cache_dir, tmp_path, resumed):
    """An evaluation due when --time-limit stops the run is not checkpointed half-done: the resumed
    run makes it, from the checkpoint's policy, alongside or not; a stale row of it (logged, then
    the process died) goes."""
    args = TINY + NO_TB + ALONG + ["--seeds", 2, "--total-steps", 1400, "--eval-every", 400]
    straight_out, stopped = str(tmp_path / "straight"), str(tmp_path / "stopped")
    rc, err = cli(args + ["--out", straight_out])
    assert rc == 0, err
    rc, err = cli(args + ["--time-limit", 1, "--out", stopped])
    assert rc == 0 and "time limit reached" in err, err
    assert summary(stopped)["env_steps"] == 600  # the first chunk's end, where an evaluation is due
    assert [r["env_steps"] for r in read_jsonl(os.path.join(stopped, "eval.jsonl"))] == [200, 200]
    stale = {**read_jsonl(os.path.join(stopped, "eval.jsonl"))[0], "env_steps": 600, "return_mean": 12345.0}
    with open(os.path.join(stopped, "eval.jsonl"), "a") as f:
        f.write(json.dumps(stale) + "\n")
    rc, err = cli(["--resume", stopped] + NO_TB + resumed)
    assert rc == 0, err
    evals = _rows(stopped, "eval")
    assert [(r["seed"], r["env_steps"]) for r in evals] == [(s, e) for e in (200, 600, 1000, 1400) for s in (0, 1)]
    assert evals == _rows(straight_out, "eval")
    assert _rows(stopped, "train") == _rows(straight_out, "train")


# ---------------------------------------------------------------------------------------------- devices

@pytest.mark.slow  # 60 s: a second process with two host devices
def test_seeds_sharded_over_two_devices(cache_dir, straight, tmp_path):
    """Half the run evaluating between chunks, the resumed half with evaluations alongside training."""
    out = str(tmp_path / "run")
    for args in ([*map(str, TINY), "--seeds", "2", "--total-steps", str(HALF), "--out", out],
                 ["--resume", out, "--total-steps", str(N), *ALONG]):
        p = subprocess.run([sys.executable, "-m", "d2ac_jax.train", *args, *NO_TB],
                           cwd=REPO, env=sub_env(cache_dir, xla_flags="--xla_force_host_platform_device_count=2"),
                           capture_output=True, text=True, timeout=400)
        assert p.returncode == 0, p.stderr
        assert "2 seed(s) x 4 envs on 2 cpu device(s)" in p.stderr
    assert "evaluation episodes step alongside training" in p.stderr
    # Restored on this 1-device process, and compared with the 1-device run of the same seeds.
    d, meta = restore(out)
    a, _ = restore(straight[0])
    assert meta["step"] == N
    gap = max_abs_diff(seed_slice(a.agent.policy_params, 0), seed_slice(a.agent.policy_params, 1))
    # Not bitwise (XLA partitions the CPU work differently), but far closer than two seeds are.
    assert max_abs_diff(d.agent.policy_params, a.agent.policy_params) < 0.1 < 0.5 < gap
    # The 50 warm-up rows of the replay buffer (uniform random actions) are identical.
    for field in ("obs", "action", "reward"):
        np.testing.assert_array_equal(np.asarray(d.buffer.data[field][:, :50]),
                                      np.asarray(a.buffer.data[field][:, :50]))
    ev_d = read_jsonl(os.path.join(out, "eval.jsonl"))
    ev_a = read_jsonl(os.path.join(straight[0], "eval.jsonl"))
    assert [(r["seed"], r["env_steps"]) for r in ev_d] == [(r["seed"], r["env_steps"]) for r in ev_a]
    for rd, ra in zip(ev_d, ev_a):
        tol = 1e-4 if rd["env_steps"] == 200 else 2.0
        assert rd["return_mean"] == pytest.approx(ra["return_mean"], abs=tol), (rd, ra)


# ---------------------------------------------------------------------------------------------- plots

def test_plot_writes_png(straight, halves, tmp_path):
    p = subprocess.run([sys.executable, "-m", "d2ac_jax.plot", straight[0]], cwd=REPO, capture_output=True,
                       text=True, timeout=120, env={k: v for k, v in os.environ.items() if k != "XLA_FLAGS"})
    assert p.returncode == 0, p.stderr
    png = os.path.join(straight[0], "learning_curves.png")
    assert p.stdout.strip() == png
    with open(png, "rb") as f:
        data = f.read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
    # Two runs in one figure, to a chosen file (in-process).
    from d2ac_jax import plot

    out = str(tmp_path / "both.png")
    assert plot.main([straight[0], halves[0], "-o", out]) == 0
    with open(out, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    # Same algorithm, env and delay, both directories named "run": the legend tells them apart.
    (_, _, a), (_, _, b) = plot.lines([straight[0], halves[0]])
    assert a != b and a.startswith("d2ac point none [") and b.startswith("d2ac point none [")
    assert plot.lines([straight[0]])[0][2] == "d2ac point none"
    steps, mean, sem, seeds = plot.curve(straight[0])
    rows = read_jsonl(os.path.join(straight[0], "eval.jsonl"))
    assert steps.tolist() == [200, 1000, 1800, 2600, 3400] and seeds == 2
    last = [r["return_mean"] for r in rows if r["env_steps"] == N]
    assert mean[-1] == pytest.approx(np.mean(last)) and sem[-1] == pytest.approx(np.std(last, ddof=1) / np.sqrt(2))


def test_plot_bad_dirs(tmp_path, capsys):
    from d2ac_jax import plot

    empty = tmp_path / "empty"
    empty.mkdir()
    blank = tmp_path / "blank"
    blank.mkdir()
    (blank / "eval.jsonl").write_text("")
    for argv in ([str(tmp_path / "missing")], [str(empty)], [str(blank)]):
        assert plot.main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("error:") and "no eval.jsonl rows" in err
    assert not os.path.exists(tmp_path / "missing")
    with pytest.raises(SystemExit) as e:
        plot.main([])
    assert e.value.code == 2


def test_plot_unknown_metric(straight, tmp_path, capsys):
    from d2ac_jax import plot

    assert plot.main([straight[0], "--metric", "bogus", "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "'bogus'" in err
    assert not os.path.exists(tmp_path / "x.png")


# ---------------------------------------------------------------------------------------------- bad input

@pytest.fixture
def bad_files(tmp_path):
    (tmp_path / "bad.yaml").write_text("env: [point\nnum_envs: 4\n")
    (tmp_path / "unknown.yaml").write_text("env: point\nlearning_rate: 0.1\n")
    (tmp_path / "empty_dir").mkdir()
    (tmp_path / "no_ckpt").mkdir()
    (tmp_path / "no_ckpt" / "config.yaml").write_text(yaml.safe_dump(config_lib.TrainConfig(env="point").to_dict()))
    return tmp_path


BAD_INPUT = [
    (["--bogus-flag"], "unrecognized arguments: --bogus-flag"),
    (["--seeds", "two"], "--seeds"),
    (["--algo", "ppo"], "--algo"),
    (TINY + ["--config", "{tmp}/missing.yaml"], "cannot read config file"),
    (TINY + ["--config", "{tmp}/bad.yaml"], "not valid YAML"),
    (TINY + ["--config", "{tmp}/unknown.yaml"], "learning_rate"),
    (TINY + ["--delay", "gammma"], "obs_delay"),
    (TINY + ["--action-delay", "constant:-3"], "action_delay"),
    (TINY + ["--delay", "file:{tmp}/no_such_delays.txt"], "no such file"),
    (TINY + ["--delay", "gamma", "--obs-delay", "uniform"], "disagree"),
    (TINY + ["--set", "bogus_key=1"], "bogus_key"),
    (TINY + ["--set", "batch_size"], "key=value"),
    (TINY + ["--set", "hidden=[16,"], "hidden"),
    (TINY + ["--set", "batch_size=10000"], "batch_size"),
    (TINY + ["--set", "critic_lr=-0.1"], "critic_lr"),
    (TINY + ["--env", "cartpole"], "env"),
    (TINY + ["--seeds", "0"], "num_seeds"),
    (TINY + ["--time-limit", "0"], "--time-limit"),
    (["--resume", "{tmp}/empty_dir"], "no config.yaml"),
    (["--resume", "{tmp}/does_not_exist"], "no config.yaml"),
    (["--resume", "{tmp}/no_ckpt"], "no checkpoint"),
    (TINY + ["--set", "backend=foo"], "backend"),
    (TINY + ["--total-steps", "200"], "within the warm-up"),  # TINY's warm-up is 200 env steps
    (TINY + ["--delays", "gamma,uniform", "--delay", "constant:3"], "--delays"),
    (["--resume", "{tmp}/no_ckpt", "--config", "{tmp}/unknown.yaml"], "drop --config"),
    (["--resume", "{tmp}/no_ckpt", "--out", "{tmp}/elsewhere"], "drop --out"),
    (["--resume", "{tmp}/no_ckpt", "--dry-run"], "no checkpoint"),  # --dry-run checks what the run would
    (TINY + ["--out", "{tmp}/no_ckpt", "--dry-run"], "stopped before its first checkpoint"),
]


@pytest.mark.parametrize("argv,fragment", BAD_INPUT, ids=[" ".join(a[-2:]) for a, _ in BAD_INPUT])
def test_bad_input_exits_2_with_one_line(bad_files, argv, fragment, monkeypatch):
    monkeypatch.chdir(bad_files)  # nothing may appear in the working directory (no runs/)
    argv = [a.replace("{tmp}", str(bad_files)) for a in argv]
    assert_one_line_error(*cli(argv), fragment)
    assert not os.path.exists(bad_files / "runs")
    assert not os.path.exists(bad_files / "does_not_exist")


def test_set_float_forms_reach_the_config():
    args = build_parser().parse_args(["--env", "point", "--set", "critic_lr=3e-4", "--set", "policy_lr=0.002",
                                      "--set", "hidden=[8, 8]", "--num-envs", "2", "--set", "buffer_size=1000",
                                      "--set", "batch_size=16", "--set", "warmup_steps=10"])
    cfg = resolve_config(args)
    assert cfg.critic_lr == 3e-4 and cfg.policy_lr == 0.002 and cfg.hidden == (8, 8) and cfg.num_envs == 2


# ---------------------------------------------------------------------------------------------- make train

def test_quickstart_config_is_what_make_train_runs():
    with open(os.path.join(REPO, "Makefile")) as f:
        makefile = f.read()
    train_recipe = makefile.split("\ntrain:", 1)[1].split("\n\n", 1)[0]
    assert "d2ac_jax.train" in train_recipe and "configs/quickstart.yaml" in train_recipe
    cfg = resolve_config(build_parser().parse_args(["--config", QUICKSTART]))
    assert cfg == config_lib.load_yaml(QUICKSTART)
    assert cfg.env == "point" and cfg.num_seeds == 2
    sched = Schedule.of(cfg)
    assert sched.env_steps(sched.total_iterations) >= cfg.total_steps
    assert sched.chunk_iterations * cfg.num_envs == cfg.log_every


@pytest.mark.parametrize("overrides,slots", [
    # hopper at 4096 x 204: chunks of 100 iterations (409,600 env steps), an evaluation due every
    # ceil(500,000 / 409,600) = 2 chunks; undelayed episodes last at most 1,001 agent steps,
    # 11 chunks, so ceil(11 / 2) = 6 evaluations overlap.
    ({}, 6),
    ({"obs_delay": "constant:5", "action_delay": "constant:3"}, 6),  # 1,009 steps: still 11 chunks
    ({"eval_every": 100_000}, 11),  # one due every chunk
    ({"eval_every": 50_000, "log_every": 40_960}, 16),  # 101 chunks of 10 iterations: capped
    ({"eval_every": 5_000_000}, 1),  # 13 chunks apart
    ({"eval_slots": 3}, 3),  # as asked
])
def test_eval_slots_are_the_evaluations_that_can_overlap(overrides, slots):
    wide = {"num_envs": 4096, "updates_per_step": 204, "log_every": 409_600}  # many chunks per episode
    cfg = config_lib.load_yaml(os.path.join(REPO, "configs", "hopper.yaml")).replace(**{**wide, **overrides})
    horizon = cfg.episode_length + 1 + sum(int(d.split(":")[1]) for d in (cfg.obs_delay, cfg.action_delay)
                                           if d != "none")
    assert Schedule.of(cfg).eval_slots(cfg, horizon) == slots


@pytest.mark.slow  # 120 s: 40,000 env steps at XLA's default optimisation
def test_quickstart_trains(tmp_path, default_compile_env):
    """What `make train` runs, in its own process and at XLA's default optimisation (tests/conftest.py
    lowers it for the suite's tiny programs; this one trains 40,000 env steps, where run time counts)."""
    out = str(tmp_path / "run")
    p = subprocess.run([sys.executable, "-m", "d2ac_jax.train", "--config", QUICKSTART, "--out", out,
                        "--no-tensorboard"], cwd=REPO, env=default_compile_env, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    s = summary(out)
    assert s["finished"] is True and s["env_steps"] >= 40000
    rows = read_jsonl(os.path.join(out, "eval.jsonl"))
    first = np.mean([r["return_mean"] for r in rows if r["env_steps"] == rows[0]["env_steps"]])
    last = np.mean(s["eval_return_per_seed"])
    # 50 steps: a random policy scores about -60, one that drives to the goal about -10.
    assert last > first + 10 and last > -30, (first, last)


@pytest.mark.parametrize("total,rounded", [(700, True), (1000, False)])
def test_a_total_rounded_far_up_by_the_chunks_is_noted(total, rounded, capsys):
    """TINY: 200 warm-up env steps, then chunks of 400 (log_every): 700 becomes 1,000 (a note), 1,000 stays."""
    rc, err = cli(TINY + ["--total-steps", total, "--dry-run"])
    assert rc == 0, err
    assert "# warm-up: 200 env steps per seed; then 200 iterations of 4 env steps" in capsys.readouterr().out
    assert ("note: chunks of 100 iterations" in err and "up to 1,000 env steps" in err) == rounded
