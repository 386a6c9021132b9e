"""Faults a user will hit, end to end on the toy point env: a run directory that cannot hold a
run, a checkpoint that cannot be saved, signals at any moment, a damaged checkpoint to resume
from, empty or wrong input files, and printed commands that must run as printed.

Uses tests/test_cli.py's tiny configuration and helpers; this module's runs share one
compilation cache, so after the first only the subprocesses' start-up costs time.
"""

import errno
import hashlib
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time

import pytest

from d2ac_jax.checkpoint import Checkpointer
from d2ac_jax.run_log import read_jsonl, write_jsonl
from test_cli import (HALF, N, NO_TB, REPO, TINY, _damage_middle, _state_files, assert_one_line_error,  # noqa: F401
                      cache_dir, ckpt_steps, cli, sub_env, summary)


def _files(directory):
    """``relative path -> sha256`` of every file under ``directory``."""
    out = {}
    for root, _, names in os.walk(directory):
        for name in names:
            path = os.path.join(root, name)
            with open(path, "rb") as f:
                out[os.path.relpath(path, directory)] = hashlib.sha256(f.read()).hexdigest()
    return out


def _lines(err):
    return [line for line in err.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def base_run(cache_dir, tmp_path_factory):
    """HALF env steps: checkpoints at 1000 (periodic) and 1800 (final); resumes go on to N."""
    out = str(tmp_path_factory.mktemp("base") / "run")
    rc, err = cli(TINY + NO_TB + ["--total-steps", HALF, "--out", out])
    assert rc == 0, err
    assert ckpt_steps(out) == [1000, 1800]
    return out, err


@pytest.fixture
def run_copy(base_run, tmp_path):
    return shutil.copytree(base_run[0], tmp_path / "run")


@pytest.fixture
def nothing_compiles(monkeypatch):
    """Fails the test if the run gets as far as building its programs."""
    from d2ac_jax import trainer

    def refuse(*args, **kwargs):
        raise AssertionError("the run was built before its directory was checked")

    monkeypatch.setattr(trainer, "make_train", refuse)


# ---------------------------------------------------------------------------------------------- run directory

@pytest.mark.parametrize("where,fragments", [
    ("/proc/d2ac-test-no-such/run", ("No such file or directory",) * 2),  # procfs makes no directories
    ("{file}/run", ("Not a directory", "is not a directory")),  # under a regular file
    ("{file}", ("exists and is not a directory",) * 2),
], ids=["under-proc", "under-a-file", "a-file"])
@pytest.mark.parametrize("dry", [False, True], ids=["run", "dry-run"])
def test_unusable_run_directory_is_one_error_line_before_anything_compiles(tmp_path, nothing_compiles, where,
                                                                           fragments, dry):
    plain = tmp_path / "plain"
    plain.write_text("not a directory")
    out = where.replace("{file}", str(plain))
    rc, err = cli(TINY + ["--total-steps", 1000, "--out", out] + (["--dry-run"] if dry else []))
    assert_one_line_error(rc, err, out, fragments[dry])
    assert plain.read_text() == "not a directory" and os.listdir(tmp_path) == ["plain"]


def test_read_only_run_directory_is_one_error_line(tmp_path, nothing_compiles, monkeypatch):
    out = tmp_path / "ro"
    out.mkdir()
    if os.geteuid() != 0:
        out.chmod(0o500)
        fragment = "Permission denied"
    else:  # root writes through any mode bits: the file system says no instead, as a read-only mount does
        real = __import__("tempfile").mkstemp

        def read_only(*args, dir=None, **kwargs):
            if dir is not None and os.path.abspath(dir) == str(out):
                raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(dir))
            return real(*args, dir=dir, **kwargs)

        monkeypatch.setattr("tempfile.mkstemp", read_only)
        fragment = os.strerror(errno.EROFS)
    try:
        assert_one_line_error(*cli(TINY + ["--total-steps", 1000, "--out", out]), "cannot write in run directory",
                              fragment)
        assert os.listdir(out) == []
    finally:
        out.chmod(0o700)


# ---------------------------------------------------------------------------------------------- failed saves

def test_a_save_failing_for_a_full_disk_stops_naming_the_checkpoint_to_resume_from(run_copy, monkeypatch):
    """orbax's write fails half-way (ENOSPC): the partial step goes, the earlier ones stay as they
    were, summary.json is written, and the run resumes from the named checkpoint."""
    import orbax.checkpoint as ocp

    run = str(run_copy)
    ckpt_dir = os.path.join(run, "checkpoints")
    before = _files(ckpt_dir)

    def disk_full(self, step, *args, **kwargs):
        partial = os.path.join(str(self.directory), f"{step}.orbax-checkpoint-tmp-1")
        os.makedirs(os.path.join(partial, "state"))
        with open(os.path.join(partial, "state", "half"), "wb") as f:
            f.write(b"\0" * 1000)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), partial)

    with monkeypatch.context() as mp:
        mp.setattr(ocp.CheckpointManager, "save", disk_full)
        rc, err = cli(["--resume", run, "--total-steps", N] + NO_TB)
    assert rc == 1 and "Traceback" not in err, err
    errors = [line for line in _lines(err) if "error:" in line]
    assert len(errors) == 1, err
    # The first save of the resumed run: the periodic one due since 1800, at the first chunk end.
    assert "checkpoint at env step 2200 could not be saved" in errors[0] and "No space left on device" in errors[0]
    assert f"{ckpt_dir}/1800 (env step 1800)" in errors[0] and f"--resume {run}" in errors[0]
    assert _lines(err)[-1].startswith("results in") and _lines(err)[-2] == errors[0]
    assert sorted(os.listdir(ckpt_dir)) == ["1000", "1800"]  # the partial step is gone
    assert _files(ckpt_dir) == before
    s = summary(run)
    assert s["finished"] is False and s["env_steps"] == 2200
    rc, err = cli(["--resume", run, "--total-steps", N] + NO_TB)
    assert rc == 0 and "resumed from env step 1800" in err, err
    assert summary(run)["finished"] is True and ckpt_steps(run) == [2200, 3000, N]


@pytest.mark.parametrize("how", ["undeletable", "unlistable"])
def test_a_failed_save_whose_partial_files_cannot_be_removed_is_still_one_line(run_copy, monkeypatch, how):
    """The clean-up after a failed save fails too (the partial step will not go, or the directory
    cannot be listed): the save's error is still the one line, and it says what may remain."""
    import orbax.checkpoint as ocp

    from d2ac_jax import checkpoint

    def disk_full(self, step, *args, **kwargs):
        partial = os.path.join(str(self.directory), f"{step}.orbax-checkpoint-tmp-1")
        os.makedirs(partial)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), partial)

    def unlistable(self, step):
        raise OSError(errno.EACCES, os.strerror(errno.EACCES), self.directory)

    run = str(run_copy)
    with monkeypatch.context() as mp:
        mp.setattr(ocp.CheckpointManager, "save", disk_full)
        if how == "unlistable":
            mp.setattr(checkpoint.Checkpointer, "_remove_partial", unlistable)
        else:
            mp.setattr(checkpoint.shutil, "rmtree", lambda path, ignore_errors=False: None)
        rc, err = cli(["--resume", run, "--total-steps", N] + NO_TB)
    assert rc == 1 and "Traceback" not in err, err
    (error,) = [line for line in _lines(err) if "error:" in line]
    assert "No space left on device" in error and "partial files may remain" in error
    assert f"--resume {run}" in error
    if how == "undeletable":
        assert "2200.orbax-checkpoint-tmp-1" in error
    else:
        assert os.strerror(errno.EACCES) in error


@pytest.mark.skipif(sys.platform != "linux", reason="needs RLIMIT_FSIZE and SIGXFSZ")
def test_a_save_failing_in_the_file_system_is_one_line_and_keeps_the_earlier_checkpoints(run_copy, cache_dir):
    """A real write error: files may not grow past 30 kB (RLIMIT_FSIZE), which the replay buffer's
    data file of a checkpoint does (about 47 kB) and the logs do not. tensorstore's error, orbax's
    thread tracebacks and asyncio's late reports all come down to one line."""
    import resource

    run = str(run_copy)
    ckpt_dir = os.path.join(run, "checkpoints")
    before = _files(ckpt_dir)
    assert max(os.path.getsize(os.path.join(ckpt_dir, p)) for p in before if p.startswith("1800/")) > 30_000

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG) instead of killing
        resource.setrlimit(resource.RLIMIT_FSIZE, (30_000, 30_000))

    p = subprocess.run([sys.executable, "-m", "d2ac_jax.train", "--resume", run, "--total-steps", str(N), *NO_TB],
                       cwd=REPO, env=sub_env(cache_dir), preexec_fn=limit, capture_output=True, text=True, timeout=300)
    lines = _lines(p.stderr)
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr and "Event loop is closed" not in p.stderr, p.stderr
    (error,) = [line for line in lines if "error:" in line or "ERROR" in line]
    assert error.startswith("error: the periodic checkpoint at env step 2200 could not be saved")
    assert os.strerror(errno.EFBIG) in error and f"{ckpt_dir}/1800" in error
    assert lines[-2:] == [error, lines[-1]] and lines[-1].startswith("results in")
    assert sorted(os.listdir(ckpt_dir)) == ["1000", "1800"] and _files(ckpt_dir) == before
    assert summary(run)["finished"] is False and summary(run)["env_steps"] == 2200


# ---------------------------------------------------------------------------------------------- signals

# The CLI with its main thread held in one long compiled computation (seconds) before chunk
# D2AC_BLOCK_CHUNK, as in a long chunk: a Python signal handler would run only when it returns.
BLOCKING_CLI = r"""
import os, sys, time
import jax, jax.numpy as jnp
from d2ac_jax import evaluation, train

busy = jax.jit(lambda x, n: jax.lax.fori_loop(0, n, lambda i, x: jnp.tanh(x @ x), x))
x = jnp.eye(256) * 0.5
busy(x, 1).block_until_ready()
t = time.perf_counter()
busy(x, 50).block_until_ready()
n = int(float(os.environ["D2AC_BLOCK_S"]) * 50 / (time.perf_counter() - t))
real, calls = evaluation.Evaluations.run_chunk, [0]

def run_chunk(self, run, state):
    calls[0] += 1
    if calls[0] == int(os.environ["D2AC_BLOCK_CHUNK"]):
        os.write(2, b"BLOCK start\n")
        busy(x, n).block_until_ready()
        os.write(2, b"BLOCK end\n")
    return real(self, run, state)

evaluation.Evaluations.run_chunk = run_chunk
sys.exit(train.main(sys.argv[1:], keep_signal_handlers=True))
"""


def _start(cache_dir, out, extra=(), script=None, block_chunk=3, checkpoint_every=400):
    """The CLI training a run far longer than any test waits."""
    argv = [*map(str, TINY), *NO_TB, "--checkpoint-every", str(checkpoint_every), "--total-steps", "2000000",
            "--out", str(out), *extra]
    cmd = [sys.executable, "-c", script, *argv] if script else [sys.executable, "-m", "d2ac_jax.train", *argv]
    env = sub_env(cache_dir, D2AC_BLOCK_S="2.5", D2AC_BLOCK_CHUNK=str(block_chunk))
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    watchdog = threading.Timer(240, proc.kill)
    watchdog.start()
    return proc, watchdog


def _read_until(proc, prefix):
    """stderr lines up to and including the first starting with ``prefix``, each with its arrival time."""
    got = []
    for line in proc.stderr:
        got.append((time.monotonic(), line.rstrip("\n")))
        if line.startswith(prefix):
            return got
    raise AssertionError("the process ended before printing " + prefix + ":\n" + "\n".join(t for _, t in got))


def _finish(proc, watchdog, head):
    rest = []
    for line in proc.stderr:
        rest.append((time.monotonic(), line.rstrip("\n")))
    proc.wait(timeout=60)
    watchdog.cancel()
    return head + rest


def _assert_clean(err):
    for noise in ("Traceback", "terminate called", "Exception ignored", "Fatal Python error", "KeyboardInterrupt"):
        assert noise not in err, err


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), pytest.param(signal.SIGTERM, 143, marks=pytest.mark.slow)],
                         ids=["SIGINT", "SIGTERM"])
def test_first_signal_answers_at_once_and_the_run_stops_after_its_chunk(cache_dir, tmp_path, sig, code):
    # Checkpoints at 1000, then the signal's at 1400, after the held chunk 3.
    proc, watchdog = _start(cache_dir, tmp_path / "run", script=BLOCKING_CLI, checkpoint_every=800)
    head = _read_until(proc, "BLOCK start")
    time.sleep(0.3)
    sent = time.monotonic()
    proc.send_signal(sig)
    lines = _finish(proc, watchdog, head)
    err = "\n".join(t for _, t in lines)
    name = signal.Signals(sig).name
    texts = [t for _, t in lines]
    (said,) = [i for i, t in enumerate(texts) if t.startswith(f"{name}: stopping")]
    # Said while the main thread was still held, within a second of the signal; the chunk's time
    # was measured by then (chunks 1 and 2 ran), so the line gives it.
    assert said < texts.index("BLOCK end"), err
    assert lines[said][0] - sent < 1.0, err
    assert texts[said].startswith(f"{name}: stopping after this chunk (~") and "Ctrl-C again" in texts[said]
    assert proc.returncode == code, err
    _assert_clean(err)
    assert ckpt_steps(tmp_path / "run") == [1000, 1400]
    assert f"checkpoint ({name}) at env step 1400" in err and f"stopped by {name}" in err


def _two_sigints(proc, watchdog, head, gap):
    """SIGINT, ``gap`` s, SIGINT; ``(lines, err, sent)``: the timed stderr lines, their text, when the second went."""
    proc.send_signal(signal.SIGINT)
    time.sleep(gap)
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    lines = _finish(proc, watchdog, head)
    return lines, "\n".join(t for _, t in lines), sent


def test_second_signal_stops_at_once_without_saving_and_the_run_resumes(cache_dir, tmp_path):
    out = tmp_path / "run"
    proc, watchdog = _start(cache_dir, out, script=BLOCKING_CLI)
    lines, err, sent = _two_sigints(proc, watchdog, _read_until(proc, "BLOCK start"), 0.3)
    assert proc.returncode == 130, err
    assert "BLOCK end" not in err and lines[-1][0] - sent < 2.0, err  # out while the computation still ran
    _assert_clean(err)
    steps = ckpt_steps(out)
    assert steps == [600, 1000]  # the periodic ones of chunks 1 and 2; nothing after
    assert lines[-1][1].startswith("SIGINT again: stopped now without saving; resume from env step 1000 with ")
    rc, err = cli(["--resume", out, "--total-steps", 1400] + NO_TB)
    assert rc == 0 and "resumed from env step 1000" in err, err
    assert summary(out)["finished"] is True


def _wait_for_signal_handling(proc, timeout=60.0):
    """Until ``python -m d2ac_jax.train`` has entered its signal handling (its wakeup socket is open),
    which it does before its first heavy import; Linux's /proc shows the socket."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            if any(os.readlink(f"/proc/{proc.pid}/fd/{fd}").startswith("socket:")
                   for fd in os.listdir(f"/proc/{proc.pid}/fd")):
                return
        except OSError:  # a descriptor closed while listed
            pass
        time.sleep(0.005)
    raise AssertionError("no signal handling within the timeout")


# Run as `python -c`: a fresh process, where the main thread is the only one (as in `python -m
# d2ac_jax.train` before its imports), so a signal the main thread blocks waits for it.
SIGNAL_IN_THE_WINDOW = """
import os, signal, socket, sys, time
from d2ac_jax import train
assert len(os.listdir("/proc/self/task")) == 1
real = socket.socketpair
def socketpair_then_sigint(*args):
    pair = real(*args)
    os.kill(os.getpid(), signal.SIGINT)  # the socket is open, no handler set yet
    return pair
train.socket.socketpair = socketpair_then_sigint
before = signal.getsignal(signal.SIGINT)
with train._StopFlag() as stop:
    train.socket.socketpair = real
    end = time.monotonic() + 10.0
    while stop.signum is None and time.monotonic() < end:  # the watcher thread reads the socket
        time.sleep(0.01)
print("signum", stop.signum, "restored", signal.getsignal(signal.SIGINT) is before)
"""


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux's /proc")
def test_a_signal_while_the_handling_is_put_in_place_waits_for_it():
    """The window the test below can race into, made certain: a SIGINT sent as the wakeup socket
    opens (before any handler is set) neither raises KeyboardInterrupt nor is lost."""
    proc = subprocess.run([sys.executable, "-c", SIGNAL_IN_THE_WINDOW], capture_output=True, text=True, timeout=60,
                          cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["signum", str(int(signal.SIGINT)), "restored", "True"], proc.stdout
    assert "SIGINT: stopping after the first chunk (still setting up)" in proc.stderr


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs Linux's /proc")
def test_a_signal_during_the_imports_stops_the_run_after_its_first_chunk(cache_dir, tmp_path):
    """Ctrl-C while the trainer still imports JAX (before its banner) is neither lost in C code
    nor an ImportError: the run sets up, trains its first chunk, saves it and exits 130."""
    out = tmp_path / "run"
    proc, watchdog = _start(cache_dir, out)
    _wait_for_signal_handling(proc)
    with open(f"/proc/{proc.pid}/maps") as f:
        jax_loaded = "jaxlib" in f.read()
    proc.send_signal(signal.SIGINT)
    lines = _finish(proc, watchdog, [])
    assert not jax_loaded  # the handling was in place before JAX's import began
    texts = [t for _, t in lines]
    err = "\n".join(texts)
    assert proc.returncode == 130, err
    _assert_clean(err)
    said = texts.index("SIGINT: stopping after the first chunk (still setting up); Ctrl-C again to stop now "
                       "without saving")
    assert said < min(i for i, t in enumerate(texts) if t.startswith("d2ac-jax")), err  # before the set-up
    assert ckpt_steps(out) == [600] and "stopped by SIGINT; resume with" in err, err  # the first chunk's


# First signal at varied moments after the banner (set-up, compiling, warm-up, first chunks,
# saves; with evaluations alongside, their program compiling in a background thread too), the
# second 0.15 s later: each time a prompt, clean exit 130.
DELAYS = [(0.0, False), (0.6, True), (1.5, False), (3.0, True)]
MORE_DELAYS = [(0.2, True), (0.4, False), (1.0, True), (2.0, False), (2.5, True), (4.0, False), (5.0, True)]


@pytest.mark.parametrize("delay,alongside", DELAYS + [pytest.param(*d, marks=pytest.mark.slow) for d in MORE_DELAYS],
                         ids=[f"{d}s{'-alongside' if a else ''}" for d, a in DELAYS + MORE_DELAYS])
def test_two_signals_at_any_moment_exit_130_cleanly(cache_dir, tmp_path, delay, alongside):
    out = tmp_path / "run"
    proc, watchdog = _start(cache_dir, out, extra=["--set", "eval_alongside=true"] if alongside else [])
    head = _read_until(proc, "d2ac-jax")
    time.sleep(delay)
    lines, err, sent = _two_sigints(proc, watchdog, head, 0.15)
    assert proc.returncode == 130, err
    _assert_clean(err)
    assert lines[-1][1].startswith("SIGINT again: stopped now without saving"), err
    assert lines[-1][0] - sent < 2.0, err
    assert sum(t.startswith("SIGINT: stopping after") for _, t in lines) == 1, err
    for step in ckpt_steps(out):  # whatever was saved reads back whole
        Checkpointer(os.path.join(out, "checkpoints")).verify(step)


# ---------------------------------------------------------------------------------------------- damaged checkpoints

def _largest_state_file(step_dir):
    return max(_state_files(step_dir), key=os.path.getsize)


def test_resume_skips_a_damaged_latest_checkpoint_and_keeps_its_files(run_copy, base_run):
    run = str(run_copy)
    ckpt_dir = os.path.join(run, "checkpoints")
    _damage_middle(_largest_state_file(os.path.join(ckpt_dir, "1800")))
    damaged = _files(os.path.join(ckpt_dir, "1800"))
    rc, err = cli(["--resume", run, "--total-steps", N] + NO_TB)
    assert rc == 0, err
    (skipped,) = [line for line in _lines(err) if line.startswith("skipped:")]
    assert f"{ckpt_dir}/1800 is corrupt" in skipped and "changed since it was saved" in skipped
    assert f"{ckpt_dir}_skipped/1800" in skipped
    assert _lines(err).index(skipped) < [i for i, t in enumerate(_lines(err)) if "resumed from env step 1000" in t][0]
    assert _files(os.path.join(ckpt_dir + "_skipped", "1800")) == damaged  # kept as found
    assert summary(run)["finished"] is True and summary(run)["env_steps"] == N
    assert ckpt_steps(run) == [1800, 2600, N]  # 1800 saved again by the resumed run
    # The steps after 1000 were trained again, each logged once, as the straight run logs them.
    keys = [(r["seed"], r["env_steps"]) for r in read_jsonl(os.path.join(run, "train.jsonl"))]
    assert keys == [(0, e) for e in range(600, N + 1, 400)]
    assert [r["env_steps"] for r in read_jsonl(os.path.join(run, "eval.jsonl"))] == [200, 1000, 1800, 2600, N]


def test_resume_with_every_checkpoint_damaged_is_one_error_line_and_moves_nothing(run_copy, cache_dir):
    run = str(run_copy)
    ckpt_dir = os.path.join(run, "checkpoints")
    for step in (1000, 1800):
        os.remove(_largest_state_file(os.path.join(ckpt_dir, str(step))))
    before = _files(ckpt_dir)
    p = subprocess.run([sys.executable, "-m", "d2ac_jax.train", "--resume", run, *NO_TB], cwd=REPO,
                       env=sub_env(cache_dir), capture_output=True, text=True, timeout=300)
    lines = _lines(p.stderr)
    assert p.returncode == 2, p.stderr
    _assert_clean(p.stderr)
    assert lines[-1].startswith("error:") and "no checkpoint reads back whole" in lines[-1], p.stderr
    assert f"{ckpt_dir}/1800 is corrupt" in lines[-1]
    assert [line for line in lines if "error" in line.lower()] == [lines[-1]]
    assert _files(ckpt_dir) == before and not os.path.exists(ckpt_dir + "_skipped")


def test_a_jsonl_row_cut_off_by_a_kill_is_left_out_and_other_damage_is_not(tmp_path):
    path = tmp_path / "train.jsonl"
    path.write_text('{"env_steps": 1}\n{"env_steps": 2}\n{"env_st')
    assert read_jsonl(str(path)) == [{"env_steps": 1}, {"env_steps": 2}]
    path.write_text('{"env_steps": 1}\n{"env_st\n{"env_steps": 3}\n')
    with pytest.raises(ValueError):
        read_jsonl(str(path))


def test_a_rewrite_killed_midway_leaves_the_old_rows_whole(tmp_path, monkeypatch):
    path = str(tmp_path / "eval.jsonl")
    write_jsonl(path, [{"env_steps": 1}, {"env_steps": 2}])

    class Killed(Exception):
        pass

    def killed(*args):
        raise Killed

    monkeypatch.setattr(os, "replace", killed)  # the kill lands after the rows are written, before the rename
    with pytest.raises(Killed):
        write_jsonl(path, [{"env_steps": 1}])
    monkeypatch.undo()
    assert read_jsonl(path) == [{"env_steps": 1}, {"env_steps": 2}]
    write_jsonl(path, [{"env_steps": 3}])
    assert read_jsonl(path) == [{"env_steps": 3}] and os.listdir(tmp_path) == ["eval.jsonl"]


# ---------------------------------------------------------------------------------------------- input files

@pytest.mark.parametrize("text", ["", "\n\n", "# only comments\n# here\n"], ids=["empty", "blank", "comments"])
def test_a_config_file_without_keys_is_an_error(tmp_path, text):
    path = tmp_path / "run.yaml"
    path.write_text(text)
    assert_one_line_error(*cli(["--config", path, "--dry-run"]), str(path), "empty")


def test_a_directory_as_a_delay_file_says_it_is_one(tmp_path):
    assert_one_line_error(*cli(TINY + ["--delay", f"file:{tmp_path}", "--dry-run"]), str(tmp_path),
                          "is a directory")


# ---------------------------------------------------------------------------------------------- printed commands

def _run_printed(command, cwd):
    return subprocess.run(shlex.split(command), cwd=cwd, capture_output=True, text=True, timeout=300,
                          env={k: v for k, v in os.environ.items() if k != "XLA_FLAGS"})


def test_printed_commands_run_as_printed(base_run, tmp_path):
    """The plot, resume and --help hints name this interpreter (a bare `python` may be another one)."""
    out, err = base_run
    (results,) = [line for line in _lines(err) if line.startswith("results in")]
    plot = results.split("(plot: ", 1)[1].rstrip(")")
    p = _run_printed(plot + " -o " + shlex.quote(str(tmp_path / "c.png")), os.getcwd())
    assert p.returncode == 0, p.stderr
    with open(tmp_path / "c.png", "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    rc, err = cli(["--bogus"])
    help_cmd = err.split("(see ", 1)[1].rsplit(")", 1)[0]
    p = _run_printed(help_cmd, os.getcwd())
    assert p.returncode == 0 and "--resume" in p.stdout, p.stderr


@pytest.mark.parametrize("place", ["below-cwd", "elsewhere", "on-path"])
def test_python_command_names_this_interpreter(tmp_path, monkeypatch, place):
    from d2ac_jax import train

    exe = tmp_path / "env" / "bin" / "python"
    exe.parent.mkdir(parents=True)
    exe.write_text("")
    exe.chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(exe))
    monkeypatch.setenv("PATH", str(exe.parent) if place == "on-path" else "/nonexistent")
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path if place == "below-cwd" else tmp_path / "work")
    want = {"below-cwd": os.path.join("env", "bin", "python"), "elsewhere": str(exe), "on-path": "python"}[place]
    assert train.python_command() == want
