"""Command-line trainer: ``python -m d2ac_jax.train --env hopper --delay uniform``.

Runs ``--seeds`` seeds as one vmapped program in compiled chunks of
``log_every`` env steps; between chunks it logs, evaluates, checkpoints and
watches for NaN, SIGINT/SIGTERM and ``--time-limit``. Exit codes: 0 finished
(or stopped at ``--time-limit``, resumable), 1 NaN/Inf in the run or a
checkpoint that could not be saved, 2 bad input, 130/143 stopped by
SIGINT/SIGTERM (after saving a checkpoint; a second signal: at once, without).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import json
import math
import os
import shlex
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
from typing import Callable

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
# Keys that may change when resuming: they do not change the state's shapes or the update
# (but under lr_schedule: linear, total_steps and log_every move where the rate reaches 0).
RESUMABLE_KEYS = ("total_steps", "eval_every", "eval_episodes", "eval_undelayed", "eval_alongside", "eval_slots",
                  "checkpoint_every", "keep_checkpoints", "log_every")
MAX_AUTO_EVAL_SLOTS = 16
REPO_CONFIGS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs")


class UsageError(ValueError):
    """Bad command-line input; reported in one line."""


class _Parser(argparse.ArgumentParser):
    """argparse with the one-line ``error:`` report (exit 2) the rest of the CLI uses."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see {python_command()} -m d2ac_jax.train --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from d2ac_jax.config import ALGORITHMS, PAPER_SDR  # the one list of algorithms (docs/EXTENDING.md adds one there)

    p = _Parser(
        prog=f"{python_command()} -m d2ac_jax.train",
        description="Train D2AC or a baseline under random observation/action delays.",
        epilog="Delay specs: none, gamma, uniform, double_gaussian, constant:K, file:PATH. "
               "Exit codes: 0 done or --time-limit reached, 1 NaN/Inf or a failed checkpoint save, 2 bad input, "
               "130/143 interrupted.")
    p.add_argument("--env", help="hopper, walker2d, ant, humanoid, reacher, halfcheetah (MJX), pendulum, toy point, "
                                 "counter; or your own: FILE.py:FACTORY or package.module:FACTORY, FACTORY() "
                                 "returning a brax.envs.Env (docs/EXTENDING.md)")
    p.add_argument("--algo", choices=list(ALGORITHMS))
    p.add_argument("--delay", help="observation delay spec (the paper's setting); same as --obs-delay")
    p.add_argument("--obs-delay", help="observation delay spec")
    p.add_argument("--action-delay", help="action delay spec")
    p.add_argument("--delays", metavar="SPEC,SPEC,...",
                   help="observation delays trained side by side in one program (a delay sweep)")
    p.add_argument("--seeds", type=int, help="number of seeds trained together (vmapped, sharded over devices)")
    p.add_argument("--seed", type=int, help="base seed")
    p.add_argument("--total-steps", type=int, help="environment steps per seed, warm-up included")
    p.add_argument("--num-envs", type=int, help="parallel environments per seed")
    p.add_argument("--config", help="YAML file of config keys (default: configs/<env>.yaml when it exists)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    p.add_argument("--paper", action="store_true",
                   help="the paper's D2AC target and inputs ("
                        + ", ".join(f"{k}={v}" for k, v in PAPER_SDR.items()) + "); --set still wins")
    p.add_argument("--out", help="run directory (default: runs/<env>_<algo>_<delay>_<time>)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its latest checkpoint")
    p.add_argument("--eval-every", type=int,
                   help="env steps between evaluations (at the first chunk end at least that many steps on)")
    p.add_argument("--checkpoint-every", type=int, help="env steps between checkpoints")
    p.add_argument("--time-limit", type=float, metavar="SECONDS",
                   help="save a checkpoint and stop (resumable) when another two chunks would not fit in "
                        "this much wall time; checked after each chunk, so start-up and the first chunk "
                        "always run")
    p.add_argument("--no-tensorboard", action="store_true", help="skip TensorBoard event files")
    p.add_argument("--compile-cache", metavar="DIR",
                   help="JAX's persistent compilation cache, so that a later run of the same programs skips "
                        "compiling them (default: JAX_COMPILATION_CACHE_DIR if set, else "
                        "$XDG_CACHE_HOME/d2ac_jax/xla or ~/.cache/d2ac_jax/xla); 'none' turns it off")
    p.add_argument("--dry-run", action="store_true",
                   help="validate everything, print the resolved config and the schedule, train nothing")
    return p


def _flag_values(args) -> dict:
    """Config keys set by explicit flags."""
    obs_delay = args.obs_delay if args.obs_delay is not None else args.delay
    if args.obs_delay is not None and args.delay is not None and args.obs_delay != args.delay:
        raise UsageError("--delay and --obs-delay disagree; give one of them")
    if args.delays and obs_delay is not None:
        raise UsageError("--delays trains several observation delays side by side; give it or --delay, not both")
    from d2ac_jax.envs.registry import absolute_env_spec

    env = None if args.env is None else absolute_env_spec(args.env)  # a factory file's path: resumable anywhere
    mapping = {"env": env, "algo": args.algo, "obs_delay": obs_delay, "action_delay": args.action_delay,
               "num_seeds": args.seeds, "seed": args.seed, "total_steps": args.total_steps,
               "num_envs": args.num_envs, "eval_every": args.eval_every, "checkpoint_every": args.checkpoint_every,
               "delay_sweep": tuple(d.strip() for d in args.delays.split(",") if d.strip()) if args.delays else None}
    if args.paper:
        from d2ac_jax.config import PAPER_SDR

        mapping.update(PAPER_SDR)
    return {k: v for k, v in mapping.items() if v is not None}


def check_env(cfg) -> None:
    """Loads a factory spec's env (import, call, sizes) before anything is written or compiled.

    Raises ``EnvSpecError`` (a ConfigError: one ``error:`` line, exit 2) if it cannot.
    """
    from d2ac_jax.envs.registry import is_factory_spec, load_env

    if is_factory_spec(cfg.env):
        load_env(cfg.env)  # cached: the run's make_train gets this very env


def resolve_config(args):
    """The run's TrainConfig from (resume dir |) config file, flags and --set, validated."""
    cfg = _resolve_config(args)
    check_env(cfg)
    return cfg


def _resolve_config(args):
    from d2ac_jax import config as config_lib
    from d2ac_jax.envs.registry import is_factory_spec

    flags = _flag_values(args)
    if args.resume:
        if args.config is not None:
            raise UsageError("--resume continues with the run's own config.yaml; drop --config "
                             "(flags and --set may still change the resumable keys)")
        if args.out is not None and os.path.abspath(args.out) != os.path.abspath(args.resume):
            raise UsageError(f"--resume {args.resume} writes into that directory; drop --out {args.out}")
        saved = os.path.join(args.resume, "config.yaml")
        if not os.path.isfile(saved):
            raise UsageError(f"--resume {args.resume}: no config.yaml there; is it a d2ac-jax run directory?")
        base = config_lib.load_run_config(saved)
        cfg = config_lib.apply_overrides(config_lib.from_dict(flags, base), args.set)
        changed = sorted(k for k in base.to_dict() if getattr(cfg, k) != getattr(base, k) and k not in RESUMABLE_KEYS)
        if changed:
            raise UsageError(f"--resume: cannot change {', '.join(changed)} of an existing run "
                             f"(only {', '.join(RESUMABLE_KEYS)} may change)")
        return cfg
    env = flags.get("env", "hopper")
    path = args.config
    if path is None and not is_factory_spec(env) and os.path.isfile(os.path.join(REPO_CONFIGS, f"{env}.yaml")):
        path = os.path.join(REPO_CONFIGS, f"{env}.yaml")
    base = config_lib.load_yaml(path) if path else config_lib.TrainConfig()
    cfg = config_lib.apply_overrides(config_lib.from_dict(flags, base), args.set)
    # On CPUs a GPU layout (configs/*.yaml) the user did not choose becomes a CPU one (layout.py).
    from d2ac_jax import layout
    cfg, note = layout.fit_platform(cfg, layout.user_keys(flags, args.set, args.config), base=base,
                                    source="the config's" if path else "the default")
    if note:
        print(note, file=sys.stderr)
    return cfg


def default_out_dir(cfg) -> str:
    from d2ac_jax.envs.registry import env_label

    delay = cfg.obs_delay if cfg.action_delay == "none" else f"{cfg.obs_delay}+{cfg.action_delay}"
    delay = delay.replace(":", "").replace("/", "_")
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return os.path.join("runs", f"{env_label(cfg.env)}_{cfg.algo}_{delay}_{stamp}")


@dataclasses.dataclass
class Schedule:
    """Where the run stands, in iterations (vector steps after warm-up) and env steps."""

    chunk_iterations: int
    total_iterations: int
    warmup_env_steps: int
    num_envs: int
    updates_per_step: int

    @classmethod
    def of(cls, cfg) -> "Schedule":
        return cls(cfg.chunk_iterations, cfg.total_iterations, cfg.warmup_iterations * cfg.num_envs, cfg.num_envs,
                   cfg.updates_per_step)

    def env_steps(self, iterations: int) -> int:
        return self.warmup_env_steps + iterations * self.num_envs

    def updates(self, iterations: int) -> int:
        return iterations * self.updates_per_step

    def eval_slots(self, cfg, horizon: int) -> int:
        """Evaluations riding at once so that none waits: ``cfg.eval_slots``, or derived.

        An evaluation starts at the end of a chunk, at most every
        ``ceil(eval_every / chunk env steps)`` chunks, and lasts at most
        ``ceil(horizon / chunk_iterations)`` chunks (``horizon``: agent steps).
        """
        if cfg.eval_slots is not None:
            return cfg.eval_slots
        spacing = math.ceil(cfg.eval_every / (self.chunk_iterations * self.num_envs))
        lasts = math.ceil(horizon / self.chunk_iterations)
        return max(1, min(MAX_AUTO_EVAL_SLOTS, math.ceil(lasts / spacing)))


class _StopFlag:
    """SIGINT and SIGTERM: the first stops the run at its next chunk end, the second ends the process now.

    Python runs signal handlers in the main thread between bytecodes, so while that thread waits
    in a chunk or a compilation a handler would run only after it. The C-level handler also writes
    the signal's number to a wakeup socket (``signal.set_wakeup_fd``), and a watcher thread reading
    it answers at once: it prints the first signal's line and, on a second, ends the process with
    ``os._exit`` (no checkpoint, no interpreter shutdown that could trip over threads still
    compiling or writing). ``eta()``: seconds until the running chunk ends, None if unknown;
    ``resume_hint``: where a run stopped now would resume from. ``restore``: put the previous
    handlers back on exit (the command line keeps its own until the process ends).
    """

    def __init__(self, restore: bool = True):
        self.signum: int | None = None
        self.training = False  # False while setting up: the stop comes after the first chunk
        self.setting_up = "after the first chunk (still setting up)"  # when a stop asked before training comes
        self.eta: Callable[[], float | None] = lambda: None
        self.resume_hint = "no checkpoint of this run was saved yet"
        self._restore = restore
        self._previous: dict = {}

    def __enter__(self):
        # Blocked in this thread while the socket, the handlers and the watcher are put in place:
        # where it is the only thread (the command line, before its imports), a signal sent in
        # between waits and is handled once all of them are, never raising KeyboardInterrupt
        # halfway. The watcher inherits the mask, so it never takes a signal itself.
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, EXIT_SIGNAL)
        try:
            self._read, self._write = socket.socketpair()
            self._write.setblocking(False)  # (set_wakeup_fd wants it so: a full socket must not block a signal)
            self._previous_fd = signal.set_wakeup_fd(self._write.fileno(), warn_on_full_buffer=False)
            for s in EXIT_SIGNAL:
                self._previous[s] = signal.signal(s, self._ignore)
            threading.Thread(target=self._watch, name="d2ac-signals", daemon=True).start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        return self

    def __exit__(self, *exc):
        if not self._restore:
            return
        for s, h in self._previous.items():
            signal.signal(s, h)
        signal.set_wakeup_fd(self._previous_fd)
        self._write.send(b"\0")  # ends the watcher; it closes the sockets

    @staticmethod
    def _ignore(signum, frame):
        pass  # the watcher thread acts; this handler only keeps Python from raising KeyboardInterrupt

    def _watch(self):
        while True:
            for signum in self._read.recv(64):
                if signum == 0:
                    self._read.close()
                    self._write.close()
                    return
                if signum in EXIT_SIGNAL:
                    self._on_signal(signum)

    def _on_signal(self, signum: int):
        name = signal.Signals(signum).name
        if self.signum is None:
            self.signum = signum
            eta = self.eta()
            if not self.training:
                when = self.setting_up
            else:
                when = "after this chunk" + (f" (~{max(1, math.ceil(eta))} s)" if eta is not None else "")
            _write_stderr(f"{name}: stopping {when}; Ctrl-C again to stop now without saving")
            return
        _write_stderr(f"{name} again: stopped now without saving; {self.resume_hint}")
        os._exit(EXIT_SIGNAL[signum])


def _write_stderr(line: str) -> None:
    """Writes ``line`` to fd 2 at once, past Python's buffers and their locks.

    The main thread may hold those (blocked on a full pipe, say); sys.stderr is line-buffered,
    so nothing but a partial line can be waiting in it anyway.
    """
    os.write(2, (line + "\n").encode())


def train(cfg, out_dir: str, resume: bool = False, time_limit: float | None = None, tensorboard: bool = True,
          console=None, stop: _StopFlag | None = None) -> int:
    """Runs (or resumes) a training run in ``out_dir``; returns the exit code.

    ``stop``: signal handling already in place (the command line's); by default this call
    installs its own for its duration.
    """
    if stop is None:
        with _StopFlag() as own:
            return train(cfg, out_dir, resume, time_limit, tensorboard, console, own)
    from rich.console import Console

    console = console or Console(stderr=True, soft_wrap=True)
    run = _Run(cfg, out_dir, resume, time_limit, tensorboard, console, stop)
    try:
        try:
            run.set_up()
        except Exception as e:
            if stop.signum is None:
                raise
            # A terminal's Ctrl-C or a job scheduler signals the whole process group, which can
            # kill a compiler subprocess (ptxas) mid-compile: that error is the signal's doing, not
            # a bug; there is no new state to save yet.
            name = signal.Signals(stop.signum).name
            print(f"stopped by {name} during set-up or compilation ({type(e).__name__}); "
                  "nothing new to save", file=sys.stderr)
            return EXIT_SIGNAL[stop.signum]
        return run.finish(run.loop())
    finally:
        stop.training, stop.eta = False, (lambda: None)
        run.close()


def python_command() -> str:
    """This interpreter as a printed command should name it, shell-quoted.

    Its name where PATH finds this very file under it (an activated venv), else its path
    relative to the working directory when below it, else its absolute path.
    """
    exe = sys.executable or "python"
    name = os.path.basename(exe)
    found = shutil.which(name)
    if found and os.path.abspath(found) == os.path.abspath(exe):
        return shlex.quote(name)
    rel = os.path.relpath(exe)
    if not rel.startswith(os.pardir):
        return shlex.quote(rel if os.sep in rel else os.path.join(os.curdir, rel))
    return shlex.quote(exe)


def _resume_command(out_dir: str) -> str:
    return f"{python_command()} -m d2ac_jax.train --resume {shlex.quote(out_dir)}"


def prepare_out_dir(out_dir: str, create: bool = True) -> None:
    """Checks that the run directory can hold the run, creating it (``create``); UsageError if not.

    Root passes every permission check, so the test is a write: a file in the directory, or,
    without ``create`` (``--dry-run``, which makes nothing that stays), a directory made and
    removed in its nearest existing ancestor.
    """
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise UsageError(f"run directory {out_dir} exists and is not a directory")
    if not create:
        parent = os.path.abspath(out_dir)
        while not os.path.exists(parent):
            parent = os.path.dirname(parent)
        if not os.path.isdir(parent):
            raise UsageError(f"cannot create run directory {out_dir}: {parent} is not a directory")
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".d2ac-write-test-", dir=parent))
        except OSError as e:
            raise UsageError(f"cannot create run directory {out_dir}: {e.strerror} ({parent})") from None
        return
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as e:
        raise UsageError(f"cannot create run directory {out_dir}: {e.strerror}") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".d2ac-write-test-", dir=out_dir)
        os.close(fd)
        os.remove(probe)
    except OSError as e:
        raise UsageError(f"cannot write in run directory {out_dir}: {e.strerror}") from None


def latest_checkpoint(out_dir: str) -> int | None:
    """The run directory's latest checkpoint step, None if it has none; creates nothing."""
    from d2ac_jax.checkpoint import Checkpointer

    ckpt_dir = os.path.join(out_dir, "checkpoints")
    if not os.path.isdir(ckpt_dir):
        return None
    ckpt = Checkpointer(ckpt_dir)
    try:
        return ckpt.latest_step()
    finally:
        ckpt.close()


def check_run_dir(out_dir: str, resume: bool, latest_step: int | None) -> None:
    """Refuses a fresh run into a directory that holds one, and a resume with nothing to resume.

    ``latest_step``: the directory's latest checkpoint (``latest_checkpoint``). The run and
    ``--dry-run`` make the same checks.
    """
    has_checkpoint = latest_step is not None
    if not resume and has_checkpoint:
        raise UsageError(f"{out_dir} already holds a run; continue it with --resume {out_dir} or pick another --out")
    if not resume and os.path.exists(os.path.join(out_dir, "config.yaml")):
        raise UsageError(f"{out_dir} holds a run that stopped before its first checkpoint; delete it to start "
                         "afresh there, or pick another --out")
    if resume and not has_checkpoint:
        raise UsageError(f"--resume {out_dir}: no checkpoint to resume from (the run stopped before its first); "
                         "delete the directory and start afresh")


class _SaveFailed(Exception):
    """A checkpoint could not be written: the run stops (its message is the one line said)."""


class _Run:
    """One process's part of a training run: set-up, the chunk loop, the end.

    Between chunks everything is on the host side of a few transfers per chunk: the metrics
    ([R] per name), a finiteness flag [R] and, when evaluations end, their returns. Times in
    seconds; ``iterations`` counts vector steps after the warm-up (``Schedule``).
    """

    def __init__(self, cfg, out_dir: str, resume: bool, time_limit: float | None, tensorboard: bool, console,
                 stop: _StopFlag):
        self.cfg, self.out_dir, self.resume, self.time_limit = cfg, out_dir, resume, time_limit
        self.tensorboard, self.console, self.stop = tensorboard, console, stop
        self.started = time.time()
        self.sched = Schedule.of(cfg)
        self.progress = {"iterations": 0, "wall_time": 0.0, "next_eval": 0, "next_checkpoint": cfg.checkpoint_every}
        self.last_eval = {"text": "-"}
        self.shown_rates = ""  # in the progress bar
        self.rates_text = ""  # in the evaluation lines printed where there is no bar
        self.chunk_seconds: float | None = None  # the last chunk's
        self.chunk_started: float | None = None  # while one runs
        self.ckpt = None
        self.log = None

    # ------------------------------------------------------------------ set-up

    def set_up(self) -> None:
        """Builds the programs, then restores the run or initialises it; logs and evaluations ready."""
        import jax

        from d2ac_jax.checkpoint import Checkpointer
        from d2ac_jax.evaluation import host_evaluations
        from d2ac_jax.sweep import make_sweep
        from d2ac_jax.trainer import make_train

        cfg, sched = self.cfg, self.sched
        prepare_out_dir(self.out_dir)
        self.ckpt = Checkpointer(os.path.join(self.out_dir, "checkpoints"), keep=cfg.keep_checkpoints)
        latest = self.ckpt.latest_step()
        check_run_dir(self.out_dir, self.resume, latest)
        if not self.resume:
            self._write_config()
        trainer = make_train(cfg)
        slots = sched.eval_slots(cfg, trainer.evaluator.horizon)
        self.sweep = make_sweep(trainer, cfg.num_seeds, sched.chunk_iterations, eval_slots=slots)
        self.keys = self.sweep.run_keys(cfg.seed)
        self.device = jax.devices()[0]
        self._print_banner()
        # Evaluation episodes ride along in the chunk program where env steps are cheap (a GPU),
        # up to `slots` evaluations at once (evaluation.py).
        alongside = cfg.eval_alongside if cfg.eval_alongside is not None else self.device.platform != "cpu"
        self.evals = host_evaluations(self.sweep, cfg.seed, self.keys, alongside)
        self.saved_at = None  # env steps of this process's last checkpoint (orbax keeps a step's first save)
        compiled = self._continue(alongside) if self.resume else self._initialise(alongside)
        self.evals.prepare()
        self.iterations = self.progress["iterations"]
        self._open_log()
        self.console.print(f"compiled a chunk of {sched.chunk_iterations} iterations "
                           f"({sched.chunk_iterations * cfg.num_envs} env steps, "
                           f"{sched.updates(sched.chunk_iterations)} updates per seed) {compiled}"
                           + (f"; evaluation episodes step alongside training, up to {slots} evaluation"
                              f"{'s' if slots > 1 else ''} at once" if alongside else ""))
        self.wall_before = self.progress["wall_time"] - (time.time() - self.started)
        self.stop.training, self.stop.eta = True, self._eta

    def _initialise(self, alongside: bool) -> str:
        """A fresh run's state and chunk program, built side by side; how long compiling took."""
        t0 = time.time()
        self.state, self.run, seconds = self.sweep.init_and_compile(self.keys, alongside=alongside)
        self.console.print(f"initialised and warmed up ({self.sched.warmup_env_steps} random env steps per seed) "
                           f"in {seconds['init']:.1f} s")
        return f"in {seconds['compile']:.1f} s, alongside the initialisation ({time.time() - t0:.1f} s for both)"

    def _continue(self, alongside: bool) -> str:
        """A resumed run's state from its newest good checkpoint, and its chunk program; how long compiling took."""
        t0 = time.time()
        self.state, meta, step = self._restore()
        self.saved_at = step
        self._write_config()  # only now: a refused resume leaves the run's config as it was
        self.progress.update(meta["progress"])
        self.console.print(f"resumed from env step {step} ({self.ckpt.directory}/{step}) in {time.time() - t0:.1f} s")
        t0 = time.time()
        self.run = self.sweep.lower_chunk(self.keys, alongside).compile()  # the fresh run's program: a cache hit
        return f"in {time.time() - t0:.1f} s"

    def _print_banner(self) -> None:
        import jax

        cfg, runs = self.cfg, self.sweep.num_runs
        obs_delays = ", ".join(cfg.delay_sweep) if cfg.delay_sweep else cfg.obs_delay
        runs_text = (f"{len(cfg.delay_settings)} delay settings x {cfg.num_seeds} seed(s) = {runs} runs"
                     if cfg.delay_sweep else f"{cfg.num_seeds} seed(s)")
        self.console.print(f"[bold]d2ac-jax[/] {cfg.algo} on {cfg.env}, obs delay {obs_delays}, action delay "
                           f"{cfg.action_delay}; {runs_text} x {cfg.num_envs} envs on {self.sweep.devices} "
                           f"{self.device.platform} device(s) ({self.device.device_kind}), jax {jax.__version__}")

    def _write_config(self) -> None:
        import yaml

        with open(os.path.join(self.out_dir, "config.yaml"), "w") as f:
            yaml.safe_dump(self.cfg.to_dict(), f, sort_keys=False)

    def _restore(self):
        """``(state, metadata, step)`` of the newest checkpoint that reads back whole.

        A damaged one is skipped, with a line saying why, and moved aside with its files kept
        (``Checkpointer.set_aside``); one that does not fit this run (another config) is refused.
        """
        from d2ac_jax.checkpoint import CheckpointCorrupt, CheckpointError

        like = self.sweep.abstract_state(self.keys)
        skipped = []
        for step in sorted(self.ckpt.steps(), reverse=True):
            try:
                state, meta = self.ckpt.restore(like, step)
                saved = meta.get("riding")  # the evaluations riding at the save, with their episodes
                if saved:
                    self.evals.load(saved, self.ckpt.restore_riders(self.evals.like(saved), step))
                break
            except CheckpointCorrupt as e:
                skipped.append((step, " ".join(str(e).split())))
        else:  # all left where they are: the damage may be the disk's, not the files'
            raise CheckpointError(f"--resume {self.out_dir}: no checkpoint reads back whole; the newest: "
                                  f"{skipped[0][1]}" if skipped else f"no checkpoint in {self.ckpt.directory}")
        for bad, why in skipped:
            # Out of the listed steps, files kept: this run would save its own checkpoint at that
            # step, and orbax would delete it as an old one.
            self.console.print(f"skipped: {why}; its files are kept in {self.ckpt.set_aside(bad)}")
        self._set_resume_hint(step)
        return state, meta, step

    def _open_log(self) -> None:
        from d2ac_jax.run_log import RunLog

        cfg, sched = self.cfg, self.sched
        env_steps = sched.env_steps(self.iterations)
        self.log = RunLog(self.out_dir, cfg.num_seeds, tensorboard=self.tensorboard,
                          purge_step=env_steps + 1 if self.resume else None, delays=list(cfg.delay_sweep) or None)
        if self.resume:
            # Evaluations due at the checkpoint (a run alongside saves before it starts one) and those
            # riding at the save are made again, so their rows, logged before the process ended, go.
            redone = self.evals.pending_env_steps() + ([env_steps] if self._eval_due() else [])
            self.log.truncate_after(env_steps, eval_from=min(redone, default=None))
            self.last_eval.update(_last_eval(self.out_dir))

    # ------------------------------------------------------------------ the loop

    def loop(self) -> int:
        """Trains chunk after chunk until the total, a stop, a NaN or a failed save; the exit code."""
        from d2ac_jax.progress import TrainingProgress

        sched, code = self.sched, None
        with TrainingProgress(self.console, disable=not self.console.is_terminal) as bar:
            task = bar.add_task("training", total=sched.env_steps(sched.total_iterations),
                                completed=sched.env_steps(self.iterations), rates="", eval="-")
            try:
                self._report(self.evals.begin(self.sweep.acting_params(self.state)))
                # The first evaluation; resumed: the one due at the checkpoint, if any.
                if self.iterations == 0 and not self.resume or self._eval_due():
                    self._start_evaluation()
                while code is None and self.iterations < sched.total_iterations:
                    code = self._step()
                    bar.update(task, completed=sched.env_steps(self.iterations), eval=self.last_eval["text"],
                               rates=self.shown_rates)
                # Still running (a NaN stop, or a resume with nothing left to train): made to its end, not lost.
                self._report(self.evals.collect(wait=True))
            except _SaveFailed as e:
                self.console.print(str(e))
                code = EXIT_FAILED
            self.log.flush()
        return EXIT_OK if code is None else code

    def _step(self) -> int | None:
        """One chunk and what its end brings (evaluations, saves, stops); the exit code once the run stops."""
        if not self._chunk():
            return EXIT_FAILED
        finished = self.iterations >= self.sched.total_iterations
        self._evaluate_after_chunk(finished)
        if finished:
            self._save("final")
            return EXIT_OK
        stopped = self._save_or_stop()
        if stopped is None and self.evals.rides and self._eval_due():  # after the saves: a resume starts it
            self._start_evaluation()
        return stopped

    def _chunk(self) -> bool:
        """Runs one chunk and logs it; False (after an error line) if it turned out NaN or Inf."""
        import jax
        import numpy as np

        sched, runs = self.sched, self.sweep.num_runs
        self.chunk_started = time.time()
        new_state, metrics = self.evals.run_chunk(self.run, self.state)
        metrics = jax.device_get(metrics)
        finite = np.asarray(jax.device_get(self.sweep.finite(new_state)))
        seconds = self.chunk_seconds = time.time() - self.chunk_started
        self.chunk_started = None
        losses_ok = np.all([np.isfinite(metrics[k]) for k in ("critic_loss", "policy_loss")], axis=0)
        bad = np.flatnonzero(~(finite & losses_ok))
        if bad.size:
            self._report_nan(bad)
            return False
        self.state = new_state
        self.iterations += sched.chunk_iterations
        rate_env = sched.chunk_iterations * self.cfg.num_envs * runs / seconds
        rate_upd = sched.updates(sched.chunk_iterations) * runs / seconds
        self.shown_rates = f"{rate_env:,.0f} env/s {rate_upd:,.0f} upd/s"
        self.rates_text = f"{rate_env:,.0f} env steps/s, {rate_upd:,.0f} updates/s (all runs)"
        self.log.write("train", sched.env_steps(self.iterations), sched.updates(self.iterations), self._wall(),
                       {**metrics, "env_steps_per_s": np.full(runs, rate_env / runs),
                        "updates_per_s": np.full(runs, rate_upd / runs)})
        return True

    def _report_nan(self, bad) -> None:
        sched, it = self.sched, self.iterations
        names = [" ".join(f"{k} {v}" for k, v in self.log.labels[i].items()) for i in bad]
        last = self.ckpt.latest_step()
        self.console.print(
            f"[red]error:[/] NaN or Inf in the losses or parameters of {', '.join(names)} (seed(s) {bad.tolist()} "
            f"of the sweep) between env steps {sched.env_steps(it)} and {sched.env_steps(it + sched.chunk_iterations)} "
            f"(update {sched.updates(it)} to {sched.updates(it + sched.chunk_iterations)}); stopped. "
            + (f"The last good checkpoint is {self.ckpt.directory}/{last}" if last is not None
               else "No checkpoint was saved yet."))

    def _save_or_stop(self) -> int | None:
        """A chunk end's periodic save, then a stop for a signal or the time limit; the exit code if stopped."""
        env_steps = self.sched.env_steps(self.iterations)
        if env_steps >= self.progress["next_checkpoint"]:
            self.progress["next_checkpoint"] = env_steps + self.cfg.checkpoint_every
            self._save("periodic", wait=False)
        if self.stop.signum is not None:
            name = signal.Signals(self.stop.signum).name
            self._save(name)
            self.console.print(f"stopped by {name}; resume with {_resume_command(self.out_dir)}")
            return EXIT_SIGNAL[self.stop.signum]
        if self.time_limit is not None and (time.time() - self.started) + 2 * self.chunk_seconds > self.time_limit:
            self._save("time limit")
            self.console.print(f"time limit reached; resume with {_resume_command(self.out_dir)}")
            return EXIT_OK
        return None

    # ------------------------------------------------------------------ evaluations

    def _eval_due(self) -> bool:
        return self.sched.env_steps(self.iterations) >= self.progress["next_eval"] + self.cfg.eval_every

    def _start_evaluation(self) -> None:
        """Evaluates the current policy now, or starts it riding along."""
        env_steps = self.sched.env_steps(self.iterations)
        self._report(self.evals.start(self.sweep.acting_params(self.state), env_steps,
                                      self.sched.updates(self.iterations), self._wall()))
        self.progress["next_eval"] = env_steps

    def _evaluate_after_chunk(self, finished: bool) -> None:
        """Between chunks: the due (or final) evaluation; riding: the final one, and those that ended."""
        if finished or (self._eval_due() and not self.evals.rides):
            self._start_evaluation()
        self._report(self.evals.collect(wait=finished))  # the final one, riding, ends with any still riding

    def _report(self, results) -> None:
        """Logs ended evaluations; prints their lines where no progress bar shows them."""
        import numpy as np

        from d2ac_jax.evaluation import mean_and_sem

        for r in results:
            mean, sem = np.array([mean_and_sem(x) for x in r.returns]).T  # per run, over its episodes
            metrics = {"return_mean": mean, "return_sem": sem}
            if r.undelayed is not None:
                metrics["undelayed_return_mean"] = r.undelayed.mean(axis=1)
            self.log.write("eval", r.env_steps, r.updates, self._wall() if r.wall_time is None else r.wall_time,
                           metrics)
            self.last_eval.update(_eval_summary(metrics["return_mean"].tolist(), self.log.labels))
            if not self.console.is_terminal:
                # No rates before the first chunk (the first evaluation comes at the warm-up's end).
                self.console.print(f"env step {r.env_steps:,}: eval return {self.last_eval['text']}"
                                   + _over_seeds(self.cfg.num_seeds)
                                   + (f"; {self.rates_text}" if self.rates_text else ""))

    # ------------------------------------------------------------------ checkpoints, time, the end

    def _save(self, reason: str, wait: bool = True) -> None:
        """Checkpoints the run; ``wait``: ends the riding evaluations and logs them first.

        Raises _SaveFailed, naming the cause and the checkpoint to resume from, if it cannot.
        """
        from d2ac_jax.checkpoint import CheckpointSaveError

        if wait:
            self._report(self.evals.collect(wait=True))
        env_steps = self.sched.env_steps(self.iterations)
        # Already saved (e.g. periodic, then a signal). Evaluations riding at that save and
        # logged since are made again by a resume from it.
        if self.saved_at == env_steps:
            return
        meta = {"config": self.cfg.to_dict(),
                "progress": {**self.progress, "iterations": self.iterations, "wall_time": self._wall()}}
        riding, riders = self.evals.checkpoint()
        if riding is not None:
            meta["riding"] = riding
        try:
            self.ckpt.save(env_steps, self.state, meta, riders=riders)
        except CheckpointSaveError as e:
            last = self.ckpt.latest_step()
            then = (f"resume from {self.ckpt.directory}/{last} (env step {last}) with {_resume_command(self.out_dir)}"
                    if last is not None else "no checkpoint of this run was saved, so there is nothing to resume")
            raise _SaveFailed(f"[red]error:[/] the {reason} checkpoint at env step {env_steps} could not be saved "
                              f"({e.cause}); stopped. Once that is fixed, {then}") from None
        self.saved_at = env_steps
        self._set_resume_hint(env_steps)
        self.console.print(f"checkpoint ({reason}) at env step {env_steps}: {self.ckpt.directory}/{env_steps}")

    def close(self) -> None:
        """Closes the logs and orbax's machinery (whose pending work otherwise warns at exit); idempotent."""
        log, ckpt, self.log, self.ckpt = self.log, self.ckpt, None, None
        if log is not None:
            log.close()
        if ckpt is not None:
            ckpt.close()

    def _set_resume_hint(self, step: int) -> None:
        self.stop.resume_hint = f"resume from env step {step} with {_resume_command(self.out_dir)}"

    def _wall(self) -> float:
        """Run wall time in s, summed over this run's processes."""
        return self.wall_before + (time.time() - self.started)

    def _eta(self) -> float | None:
        """Seconds until the running chunk ends (from the last chunk's time), None before the first."""
        if self.chunk_seconds is None:
            return None
        running = 0.0 if self.chunk_started is None else time.time() - self.chunk_started
        return max(0.0, self.chunk_seconds - running)

    def finish(self, code: int) -> int:
        """Closes the logs and checkpoints, writes ``summary.json``; returns ``code``."""
        import jax

        self.close()
        sched = self.sched
        finished = self.iterations >= sched.total_iterations and code == EXIT_OK
        summary = {"finished": finished, "env_steps": sched.env_steps(self.iterations),
                   "updates": sched.updates(self.iterations), "wall_time_s": round(self._wall(), 1),
                   "eval_return_per_seed": self.last_eval.get("per_seed"), "eval_return": self.last_eval["text"],
                   # The same as numbers: mean and s.e.m. over seeds (null s.e.m. for one seed; both null
                   # for a delay sweep, whose eval_return_per_delay has them per delay).
                   "eval_return_mean": self.last_eval.get("mean"), "eval_return_sem": self.last_eval.get("sem"),
                   "config": self.cfg.to_dict(),
                   # Of this process (a resumed run's last part): results name the card and JAX.
                   "device": f"{self.device.device_kind} ({self.device.platform}) x {self.sweep.devices}",
                   "jax": jax.__version__}
        if self.cfg.delay_sweep:
            summary["eval_return_per_delay"] = self.last_eval.get("per_delay")
        try:
            with open(os.path.join(self.out_dir, "summary.json"), "w") as f:
                json.dump(summary, f, indent=2)
        except OSError as e:
            self.console.print(f"could not write {os.path.join(self.out_dir, 'summary.json')}: {e.strerror}")
        if finished:
            self.console.print(f"done: {summary['env_steps']:,} env steps per seed in {summary['wall_time_s']} s; "
                               f"final eval return {self.last_eval['text']}{_over_seeds(self.cfg.num_seeds)}")
        self.console.print(f"results in {self.out_dir}  (plot: {python_command()} -m d2ac_jax.plot "
                           f"{shlex.quote(self.out_dir)})")
        return code


def _last_eval(out_dir: str) -> dict:
    """The newest evaluation in ``eval.jsonl`` (for the summary of a resumed run)."""
    from d2ac_jax.run_log import last_evaluation

    _, last = last_evaluation(out_dir)
    if not last:
        return {}
    labels = [{k: r[k] for k in ("seed", "delay") if k in r} for r in last]
    return _eval_summary([r["return_mean"] for r in last], labels)


def _eval_summary(returns: list[float], labels: list[dict]) -> dict:
    """Mean ± s.e.m. over seeds, per delay setting when the run is a delay sweep.

    ``{"text", "per_seed"}`` and, without a sweep, ``"mean"`` and ``"sem"`` (None for one
    seed), or with one, ``"per_delay"``: ``{delay: {"mean", "sem", "per_seed"}}``. The text
    (``mean ± sem``, per delay in a sweep) gives no s.e.m. for one seed.
    """
    groups: dict = {}
    for r, label in zip(returns, labels):
        groups.setdefault(label.get("delay"), []).append(r)
    if list(groups) == [None]:
        stats = _mean_sem(returns)
        return {"text": _stats_text(stats), "per_seed": returns, **stats}
    per_delay = {d: {**_mean_sem(v), "per_seed": v} for d, v in groups.items()}
    text = "; ".join(f"{d} {_stats_text(v)}" for d, v in per_delay.items())
    return {"text": text, "per_seed": returns, "per_delay": per_delay}


def _mean_sem(returns: list[float]) -> dict:
    """``{"mean", "sem"}`` over seeds; the s.e.m. of one seed is None (undefined), not 0."""
    from d2ac_jax.evaluation import mean_and_sem

    mean, sem = mean_and_sem(returns)
    return {"mean": mean, "sem": sem if len(returns) > 1 else None}


def _stats_text(stats: dict) -> str:
    """``mean ± sem``, or the mean alone for one seed."""
    return f"{stats['mean']:.1f}" + ("" if stats["sem"] is None else f" ± {stats['sem']:.1f}")


def _over_seeds(num_seeds: int) -> str:
    """What an eval return's ``±`` is over, for the printed lines."""
    return f" over {num_seeds} seeds" if num_seeds > 1 else " (1 seed)"


def dry_run(cfg, out_dir: str) -> int:
    """Prints what a run would do: the resolved config and its schedule."""
    import yaml

    sched = Schedule.of(cfg)
    print(yaml.safe_dump(cfg.to_dict(), sort_keys=False), end="")
    print(f"# run directory: {out_dir}")
    for obs_delay, action_delay in cfg.delay_settings:
        pmf = [round(float(p), 5) for p in cfg.setting(obs_delay, action_delay).target_pmf]
        print(f"# {obs_delay}+{action_delay}: target pmf {pmf}")
    print(f"# SDR window: {cfg.window} transitions")
    print(f"# warm-up: {sched.warmup_env_steps} env steps per seed; then {sched.total_iterations} iterations of "
          f"{cfg.num_envs} env steps and {cfg.updates_per_step} updates = "
          f"{sched.env_steps(sched.total_iterations):,} env steps, "
          f"{sched.updates(sched.total_iterations):,} updates per seed, in chunks of {sched.chunk_iterations}")
    return EXIT_OK


def main(argv=None, keep_signal_handlers: bool = False, stop: _StopFlag | None = None) -> int:
    """The command line; returns the exit code. ``keep_signal_handlers``: leave this run's
    SIGINT/SIGTERM handling in place after it (the process is about to end: a second signal
    during its shutdown still exits cleanly). ``stop``: that handling, already in place (``python
    -m d2ac_jax.train`` enters it before the first heavy import, so a Ctrl-C at any moment stops
    the run as one during set-up does)."""
    try:
        parser = build_parser()  # (imports the config module: --algo's choices are its ALGORITHMS)
        from d2ac_jax.checkpoint import CheckpointError
        from d2ac_jax.config import ConfigError
    except KeyboardInterrupt:
        print("interrupted before training started; nothing saved", file=sys.stderr)
        return EXIT_SIGNAL[signal.SIGINT]
    args = parser.parse_args(argv)
    try:
        cfg = resolve_config(args)
        sched = Schedule.of(cfg)
        if sched.total_iterations == 0:
            raise UsageError(f"total_steps: {cfg.total_steps} env steps end within the warm-up "
                             f"({sched.warmup_env_steps} env steps per seed), so nothing would be trained; "
                             "raise --total-steps or lower warmup_steps")
        planned = sched.env_steps(sched.total_iterations)
        if planned > 1.1 * cfg.total_steps:
            print(f"note: chunks of {sched.chunk_iterations} iterations ({sched.chunk_iterations * cfg.num_envs:,} "
                  f"env steps, from log_every={cfg.log_every}) round total_steps={cfg.total_steps:,} up to "
                  f"{planned:,} env steps per seed; a smaller --set log_every=N trains closer to it",
                  file=sys.stderr)
        out_dir = args.resume or args.out or default_out_dir(cfg)
        if args.time_limit is not None and args.time_limit <= 0:
            raise UsageError("--time-limit must be > 0 seconds")
        if args.dry_run:
            if stop is not None:
                stop.setting_up = "when the dry run has printed (it writes nothing)"
            prepare_out_dir(out_dir, create=False)
            check_run_dir(out_dir, bool(args.resume), latest_checkpoint(out_dir))
            code = dry_run(cfg, out_dir)
            return EXIT_SIGNAL[stop.signum] if stop is not None and stop.signum is not None else code
        prepare_out_dir(out_dir)  # before anything compiles
        from d2ac_jax.compile_cache import persistent_cache

        # The handlers are in place before anything compiles, so a signal that comes during
        # set-up also stops cleanly (with a checkpoint) after the first chunk.
        handling = contextlib.nullcontext(stop) if stop is not None else _StopFlag(restore=not keep_signal_handlers)
        with persistent_cache(args.compile_cache), handling as stop:
            return train(cfg, out_dir, resume=bool(args.resume), time_limit=args.time_limit,
                         tensorboard=not args.no_tensorboard, stop=stop)
    except (UsageError, ConfigError, CheckpointError) as e:
        print("error: " + " ".join(str(e).split()), file=sys.stderr)  # one line
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # before the run's own handling was in place
        print("interrupted before training started; nothing saved", file=sys.stderr)
        return EXIT_SIGNAL[signal.SIGINT]


if __name__ == "__main__":
    # From here on a signal never raises KeyboardInterrupt (which, inside an extension module's
    # import, surfaces as an ImportError, or is lost in C code): the first stops the run after its
    # first chunk, the second ends the process at once.
    with _StopFlag(restore=False) as _stop:
        sys.exit(main(stop=_stop))
