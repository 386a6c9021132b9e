"""Command-line trainer: ``python -m d2ac_jax.train --env hopper --delay uniform``.

Runs ``--seeds`` seeds as one vmapped program in compiled chunks of
``log_every`` env steps; between chunks it logs, evaluates, checkpoints and
watches for NaN, SIGINT/SIGTERM and ``--time-limit``. Exit codes: 0 finished
(or stopped at ``--time-limit``, resumable), 1 NaN/Inf in the run, 2 bad
input, 130/143 stopped by SIGINT/SIGTERM after saving a checkpoint.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import signal
import sys
import time

EXIT_OK, EXIT_NAN, EXIT_BAD_INPUT = 0, 1, 2
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
# Keys that may change when resuming: they do not change the state's shapes or the update.
RESUMABLE_KEYS = ("total_steps", "eval_every", "eval_episodes", "eval_undelayed", "eval_alongside", "eval_slots",
                  "checkpoint_every", "keep_checkpoints", "log_every")
MAX_AUTO_EVAL_SLOTS = 16
REPO_CONFIGS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs")


class UsageError(ValueError):
    """Bad command-line input; reported in one line."""


class _Parser(argparse.ArgumentParser):
    """argparse with the one-line ``error:`` report (exit 2) the rest of the CLI uses."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see python -m d2ac_jax.train --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m d2ac_jax.train",
        description="Train D2AC or a baseline under random observation/action delays.",
        epilog="Delay specs: none, gamma, uniform, double_gaussian, constant:K, file:PATH. "
               "Exit codes: 0 done or --time-limit reached, 1 NaN/Inf, 2 bad input, 130/143 interrupted.")
    p.add_argument("--env", help="hopper, walker2d, ant, humanoid, reacher, halfcheetah (or toy: point, counter)")
    p.add_argument("--algo", choices=["d2ac", "dsac", "sac", "sac_sdr", "sac_aug", "bpql"])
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
    mapping = {"env": args.env, "algo": args.algo, "obs_delay": obs_delay, "action_delay": args.action_delay,
               "num_seeds": args.seeds, "seed": args.seed, "total_steps": args.total_steps,
               "num_envs": args.num_envs, "eval_every": args.eval_every, "checkpoint_every": args.checkpoint_every,
               "delay_sweep": tuple(d.strip() for d in args.delays.split(",") if d.strip()) if args.delays else None}
    return {k: v for k, v in mapping.items() if v is not None}


def resolve_config(args):
    """The run's TrainConfig from (resume dir |) config file, flags and --set, validated."""
    from d2ac_jax import config as config_lib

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
        base = config_lib.load_yaml(saved)
        cfg = config_lib.apply_overrides(config_lib.from_dict(flags, base), args.set)
        changed = sorted(k for k in base.to_dict() if getattr(cfg, k) != getattr(base, k) and k not in RESUMABLE_KEYS)
        if changed:
            raise UsageError(f"--resume: cannot change {', '.join(changed)} of an existing run "
                             f"(only {', '.join(RESUMABLE_KEYS)} may change)")
        return cfg
    env = flags.get("env", "hopper")
    path = args.config
    if path is None and os.path.isfile(os.path.join(REPO_CONFIGS, f"{env}.yaml")):
        path = os.path.join(REPO_CONFIGS, f"{env}.yaml")
    base = config_lib.load_yaml(path) if path else config_lib.TrainConfig()
    return config_lib.apply_overrides(config_lib.from_dict(flags, base), args.set)


def default_out_dir(cfg) -> str:
    delay = cfg.obs_delay if cfg.action_delay == "none" else f"{cfg.obs_delay}+{cfg.action_delay}"
    delay = delay.replace(":", "").replace("/", "_")
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return os.path.join("runs", f"{cfg.env}_{cfg.algo}_{delay}_{stamp}")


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
        chunk = max(1, cfg.log_every // cfg.num_envs)
        warm = cfg.warmup_iterations * cfg.num_envs
        iters = math.ceil(max(0, cfg.total_steps - warm) / cfg.num_envs)
        return cls(chunk, math.ceil(iters / chunk) * chunk, warm, cfg.num_envs, cfg.updates_per_step)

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
    """First SIGINT/SIGTERM: stop at the end of the chunk; a second SIGINT: stop now."""

    def __init__(self):
        self.signum = None
        self._previous = {}

    def __enter__(self):
        for s in EXIT_SIGNAL:
            self._previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc):
        for s, h in self._previous.items():
            signal.signal(s, h)

    def _handle(self, signum, frame):
        if self.signum is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signum = signum


def train(cfg, out_dir: str, resume: bool = False, time_limit: float | None = None, tensorboard: bool = True,
          console=None) -> int:
    """Runs (or resumes) a training run in ``out_dir``; returns the exit code."""
    # The handlers are in place before anything compiles, so a signal that comes
    # during set-up also stops cleanly (with a checkpoint) after the first chunk.
    with _StopFlag() as stop:
        try:
            return _train(cfg, out_dir, resume, time_limit, tensorboard, console, stop)
        except Exception as e:
            if stop.signum is None:
                raise
            # A terminal's Ctrl-C or a job scheduler signals the whole process group,
            # which can kill a compiler subprocess (ptxas) mid-compile: that error is
            # the signal's doing, not a bug; there is no new state to save yet.
            name = signal.Signals(stop.signum).name
            print(f"stopped by {name} during set-up or compilation ({type(e).__name__}); "
                  "nothing new to save", file=sys.stderr)
            return EXIT_SIGNAL[stop.signum]


def latest_checkpoint(out_dir: str) -> int | None:
    """The run directory's latest checkpoint step, None if it has none; creates nothing."""
    from d2ac_jax.checkpoint import Checkpointer

    ckpt_dir = os.path.join(out_dir, "checkpoints")
    return Checkpointer(ckpt_dir).latest_step() if os.path.isdir(ckpt_dir) else None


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


def _train(cfg, out_dir: str, resume: bool, time_limit: float | None, tensorboard: bool, console,
           stop: _StopFlag) -> int:
    import jax
    import numpy as np
    import yaml
    from rich.console import Console

    from d2ac_jax.checkpoint import Checkpointer
    from d2ac_jax.evaluation import mean_and_sem
    from d2ac_jax.run_log import RunLog
    from d2ac_jax.sweep import make_sweep
    from d2ac_jax.trainer import make_train

    console = console or Console(stderr=True, soft_wrap=True)
    started = time.time()
    sched = Schedule.of(cfg)
    os.makedirs(out_dir, exist_ok=True)
    ckpt = Checkpointer(os.path.join(out_dir, "checkpoints"), keep=cfg.keep_checkpoints)
    latest = ckpt.latest_step()  # read once: nothing is saved before the loop
    check_run_dir(out_dir, resume, latest)

    def write_config():
        with open(os.path.join(out_dir, "config.yaml"), "w") as f:
            yaml.safe_dump(cfg.to_dict(), f, sort_keys=False)

    if not resume:
        write_config()
    trainer = make_train(cfg)
    slots = sched.eval_slots(cfg, trainer.evaluator.horizon)
    sweep = make_sweep(trainer, cfg.num_seeds, sched.chunk_iterations, eval_slots=slots)
    keys = sweep.run_keys(cfg.seed)
    runs = sweep.num_runs
    device = jax.devices()[0]
    obs_delays = ", ".join(cfg.delay_sweep) if cfg.delay_sweep else cfg.obs_delay
    runs_text = (f"{len(cfg.delay_settings)} delay settings x {cfg.num_seeds} seed(s) = {runs} runs"
                 if cfg.delay_sweep else f"{cfg.num_seeds} seed(s)")
    console.print(f"[bold]d2ac-jax[/] {cfg.algo} on {cfg.env}, obs delay {obs_delays}, action delay "
                  f"{cfg.action_delay}; {runs_text} x {cfg.num_envs} envs on {sweep.devices} "
                  f"{device.platform} device(s) ({device.device_kind}), jax {jax.__version__}")

    # Evaluation episodes ride along in the chunk program (evaluation.py), up to `slots`
    # evaluations at once. A periodic checkpoint keeps those riding; a final one (or a stop's)
    # waits for them to end, so that a process logs every evaluation it starts.
    alongside = cfg.eval_alongside if cfg.eval_alongside is not None else device.platform != "cpu"
    eval_seed_keys = sweep.run_keys(cfg.seed + 1_000_003)

    def eval_keys(env_steps: int):
        return jax.vmap(lambda k: jax.random.fold_in(k, env_steps))(eval_seed_keys)

    progress_meta = {"iterations": 0, "wall_time": 0.0, "next_eval": 0, "next_checkpoint": cfg.checkpoint_every}
    t0 = time.time()
    saved_riding = None
    if resume:
        step = latest
        state, meta = ckpt.restore(sweep.abstract_state(keys))
        saved_riding = meta.get("riding")  # the evaluations riding at the save, with their episodes
        if saved_riding:
            saved_riders = ckpt.restore_riders(sweep.abstract_riders(keys, saved_riding["slots"],
                                                                     saved_riding["episodes"]))
        write_config()  # only now: a refused resume leaves the run's config as it was
        progress_meta.update(meta["progress"])
        console.print(f"resumed from env step {step} ({ckpt.directory}/{step}) in {time.time() - t0:.1f} s")
        t0 = time.time()
        run = sweep.lower_chunk(keys, alongside).compile()  # the fresh run's program: a cache hit
        compiled_text = f"in {time.time() - t0:.1f} s"
    else:
        state, run, seconds = sweep.init_and_compile(keys, alongside=alongside)
        console.print(f"initialised and warmed up ({sched.warmup_env_steps} random env steps per seed) "
                      f"in {seconds['init']:.1f} s")
        compiled_text = f"in {seconds['compile']:.1f} s, alongside the initialisation ({time.time() - t0:.1f} s for both)"
    # The program that steps a running evaluation alone to its end (the final one's, a save's)
    # compiles in the background while the first chunks train, not when it is first needed.
    finish_eval = sweep.compile_finish_eval(keys) if alongside else None
    iterations = progress_meta["iterations"]
    log = RunLog(out_dir, cfg.num_seeds, tensorboard=tensorboard,
                 purge_step=sched.env_steps(iterations) + 1 if resume else None,
                 delays=list(cfg.delay_sweep) or None)
    last_eval = {"text": "-"}

    def eval_due() -> bool:
        return sched.env_steps(iterations) >= progress_meta["next_eval"] + cfg.eval_every

    if resume:
        # An evaluation due at the checkpoint (a run alongside saves before it starts one) is made
        # below, and those riding at the save are resumed, so their rows, if a later chunk had
        # logged them before the process ended, go too.
        redone = [e["env_steps"] for e in (saved_riding or {}).get("evaluations", []) if e is not None]
        redone += [sched.env_steps(iterations)] if eval_due() else []
        log.truncate_after(sched.env_steps(iterations), eval_from=min(redone, default=None))
        last_eval.update(_last_eval(out_dir))

    console.print(f"compiled a chunk of {sched.chunk_iterations} iterations "
                  f"({sched.chunk_iterations * cfg.num_envs} env steps, "
                  f"{sched.updates(sched.chunk_iterations)} updates per seed) {compiled_text}"
                  + (f"; evaluation episodes step alongside training, up to {slots} evaluation"
                     f"{'s' if slots > 1 else ''} at once" if alongside else ""))

    wall_before = progress_meta["wall_time"] - (time.time() - started)
    saved_at = {"env_steps": latest if resume else None}

    def wall() -> float:
        return wall_before + (time.time() - started)

    def save(reason: str, wait: bool = True):
        """Checkpoints the run; ``wait``: ends the riding evaluations and logs them first."""
        if wait:
            report(collect_evaluations(wait=True))
        env_steps = sched.env_steps(iterations)
        # Already saved (e.g. periodic, then a signal; orbax keeps a step's first save). Evaluations
        # riding at that save and logged since are made again by a resume from it.
        if saved_at["env_steps"] == env_steps:
            return
        saved_at["env_steps"] = env_steps
        meta = {"config": cfg.to_dict(), "progress": {**progress_meta, "iterations": iterations,
                                                      "wall_time": wall()}}
        if any(riding):
            meta["riding"] = {"slots": slots, "episodes": cfg.eval_episodes, "evaluations": riding}
        ckpt.save(env_steps, state, meta, riders=riders["episodes"] if any(riding) else None)
        console.print(f"checkpoint ({reason}) at env step {env_steps}: {ckpt.directory}/{env_steps}")

    def undelayed_returns(env_steps: int):
        if sweep.evaluate_undelayed is None:
            return None
        return np.asarray(jax.device_get(sweep.evaluate_undelayed(state.agent.policy_params, eval_keys(env_steps))))

    def log_eval(env_steps: int, updates: int, returns: np.ndarray, undelayed: np.ndarray | None,
                 wall_time: float | None = None) -> str:
        """Logs an evaluation; ``wall_time``: when its policy was taken (default now)."""
        mean, sem = np.array([mean_and_sem(r) for r in returns]).T  # per run, over its episodes
        metrics = {"return_mean": mean, "return_sem": sem}
        if undelayed is not None:
            metrics["undelayed_return_mean"] = undelayed.mean(axis=1)
        log.write("eval", env_steps, updates, wall() if wall_time is None else wall_time, metrics)
        last_eval.update(_eval_summary(metrics["return_mean"].tolist(), log.labels))
        return last_eval["text"]

    def evaluate() -> str:
        """Evaluates the current policy now, between chunks."""
        env_steps = sched.env_steps(iterations)
        returns = np.asarray(jax.device_get(sweep.evaluate(state.agent.policy_params, eval_keys(env_steps))))
        return log_eval(env_steps, sched.updates(iterations), returns, undelayed_returns(env_steps))

    # alongside: the [R, S, E] episodes that ride in every chunk, and per slot the evaluation
    # running in it, {env_steps, updates, undelayed, wall_time} (JSON, for checkpoints), or None.
    riders = {"episodes": None}
    riding: list[dict | None] = [None] * slots

    def start_evaluation():
        """Starts evaluating the current policy alongside the next chunks (the same episodes as evaluate())."""
        env_steps, taken = sched.env_steps(iterations), wall()  # taken before start_eval's first-call compile
        if all(riding):  # every slot busy: the oldest is stepped alone to its end
            report(collect_evaluations(wait=True, which=_oldest_first(riding)[:1]))
        slot = riding.index(None)
        riders["episodes"] = sweep.put_eval(riders["episodes"],
                                            sweep.start_eval(state.agent.policy_params, eval_keys(env_steps)), slot)
        undelayed = undelayed_returns(env_steps)
        riding[slot] = {"env_steps": env_steps, "updates": sched.updates(iterations), "wall_time": taken,
                        "undelayed": None if undelayed is None else undelayed.tolist()}

    def collect_evaluations(wait: bool, which: list[int] | None = None) -> list[tuple[int, str]]:
        """Logs, oldest first, the riding evaluations that have ended; stops at the first still running.

        ``wait``: steps the slots ``which`` (default: all busy ones) alone to their ends first.
        Returns (the env steps it is of, its summary text) per evaluation logged.
        """
        busy = _oldest_first(riding)
        if not busy:
            return []
        if wait:  # (only a run alongside has busy slots, so finish_eval is compiling or compiled)
            mask = np.zeros(slots, bool)
            mask[busy if which is None else which] = True
            riders["episodes"] = finish_eval.result()[0](riders["episodes"], mask)
        running = np.asarray(jax.device_get(sweep.eval_running(riders["episodes"]))).any(axis=0)  # [S]
        logged, returns = [], None
        for i in busy:
            if running[i]:
                break
            if returns is None:
                returns = np.asarray(jax.device_get(riders["episodes"].returns))  # [R, S, E]
            logged.append(log_riding(riding[i], returns[:, i]))
            riding[i] = None
        return logged

    def log_riding(evaluation: dict, returns: np.ndarray) -> tuple[int, str]:
        """Logs an evaluation that rode along, ``returns`` [R, E]; (its env steps, its summary text)."""
        undelayed = None if evaluation["undelayed"] is None else np.asarray(evaluation["undelayed"])
        return evaluation["env_steps"], log_eval(evaluation["env_steps"], evaluation["updates"], returns,
                                                 undelayed, evaluation["wall_time"])

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    columns = [TextColumn("[progress.description]{task.description}"), BarColumn(),
               TextColumn("{task.completed:,.0f}/{task.total:,.0f} env steps"),
               TextColumn("{task.fields[rates]}"), TextColumn("eval {task.fields[eval]}"),
               TimeElapsedColumn(), TimeRemainingColumn()]
    code = EXIT_OK
    with Progress(*columns, console=console, disable=not console.is_terminal) as bar:
        task = bar.add_task("training", total=sched.env_steps(sched.total_iterations),
                            completed=sched.env_steps(iterations), rates="", eval="-")
        shown = {"rates": ""}

        def report(evaluations: list[tuple[int, str]]):
            """Prints the evaluations' lines where no progress bar shows them."""
            for env_steps, text in evaluations if not console.is_terminal else ():
                console.print(f"env step {env_steps:,}: eval return {text} over seeds; {shown['rates']}")

        # The evaluations riding at the save go on riding; if this process's riders differ in shape
        # (eval_every, eval_episodes or eval_slots changed), or none ride, they are stepped alone
        # to their ends now.
        adopt = bool(saved_riding) and alongside and (saved_riding["slots"], saved_riding["episodes"]) == (
            slots, cfg.eval_episodes)
        if adopt:
            riders["episodes"], riding[:] = saved_riders, saved_riding["evaluations"]
        elif alongside:
            riders["episodes"] = sweep.idle_riders(state.agent.policy_params, eval_seed_keys)
        if saved_riding and not adopt:
            returns = np.asarray(jax.device_get(sweep.finish_eval(saved_riders).returns))  # [R, S', E']
            saved = saved_riding["evaluations"]
            report([log_riding(saved[i], returns[:, i]) for i in _oldest_first(saved)])
        # The first evaluation; resumed: the one due at the checkpoint, if any.
        if iterations == 0 and not resume or eval_due():
            if alongside:
                start_evaluation()
            else:
                report([(sched.env_steps(iterations), evaluate())])
            progress_meta["next_eval"] = sched.env_steps(iterations)
        chunk_seconds = 0.0
        while iterations < sched.total_iterations:
            t0 = time.time()
            if alongside:
                new_state, riders["episodes"], metrics = run(state, riders["episodes"])  # donates both
            else:
                new_state, metrics = run(state)
            metrics = jax.device_get(metrics)
            finite = np.asarray(jax.device_get(sweep.finite(new_state)))
            chunk_seconds = time.time() - t0
            losses_ok = np.all([np.isfinite(metrics[k]) for k in ("critic_loss", "policy_loss")], axis=0)
            bad = np.flatnonzero(~(finite & losses_ok))
            if bad.size:
                first, last = sched.env_steps(iterations), sched.env_steps(iterations + sched.chunk_iterations)
                names = [" ".join(f"{k} {v}" for k, v in log.labels[i].items()) for i in bad]
                console.print(f"[red]error:[/] NaN or Inf in the losses or parameters of "
                              f"{', '.join(names)} (seed(s) {bad.tolist()} of the sweep) "
                              f"between env steps {first} and {last} (update "
                              f"{sched.updates(iterations)} to {sched.updates(iterations + sched.chunk_iterations)}); "
                              f"stopped. " + (f"The last good checkpoint is {ckpt.directory}/{ckpt.latest_step()}"
                                              if ckpt.latest_step() is not None else "No checkpoint was saved yet."))
                code = EXIT_NAN
                break
            state = new_state
            iterations += sched.chunk_iterations
            env_steps = sched.env_steps(iterations)
            rate_env = sched.chunk_iterations * cfg.num_envs * runs / chunk_seconds
            rate_upd = sched.updates(sched.chunk_iterations) * runs / chunk_seconds
            shown["rates"] = f"{rate_env:,.0f} env steps/s, {rate_upd:,.0f} updates/s (all runs)"
            log.write("train", env_steps, sched.updates(iterations), wall(),
                      {**metrics, "env_steps_per_s": np.full(runs, rate_env / runs),
                       "updates_per_s": np.full(runs, rate_upd / runs)})
            finished = iterations >= sched.total_iterations
            if alongside:
                if finished:  # the final evaluation, stepped to its end with any still riding
                    start_evaluation()
                    progress_meta["next_eval"] = env_steps
                report(collect_evaluations(wait=finished))
            elif eval_due() or finished:
                report([(env_steps, evaluate())])
                progress_meta["next_eval"] = env_steps
            bar.update(task, completed=env_steps, eval=last_eval["text"],
                       rates=f"{rate_env:,.0f} env/s {rate_upd:,.0f} upd/s")
            if finished:
                save("final")
                break
            if env_steps >= progress_meta["next_checkpoint"]:
                progress_meta["next_checkpoint"] = env_steps + cfg.checkpoint_every
                save("periodic", wait=False)
            if stop.signum is not None:
                save(signal.Signals(stop.signum).name)
                console.print(f"stopped by {signal.Signals(stop.signum).name}; resume with "
                              f"python -m d2ac_jax.train --resume {out_dir}")
                code = EXIT_SIGNAL[stop.signum]
                break
            if time_limit is not None and (time.time() - started) + 2 * chunk_seconds > time_limit:
                save("time limit")
                console.print(f"time limit reached; resume with python -m d2ac_jax.train --resume {out_dir}")
                break
            if alongside and eval_due():  # after the saves: a stopped run starts the due one when resumed
                start_evaluation()
                progress_meta["next_eval"] = env_steps
        # Still running (a NaN stop, or a resume with nothing left to train): made to its end, not lost.
        report(collect_evaluations(wait=True))
        log.flush()
    log.close()

    finished = iterations >= sched.total_iterations and code == EXIT_OK
    summary = {"finished": finished, "env_steps": sched.env_steps(iterations), "updates": sched.updates(iterations),
               "wall_time_s": round(wall(), 1), "eval_return_per_seed": last_eval.get("per_seed"),
               "eval_return": last_eval["text"], "config": cfg.to_dict(),
               # Of this process (a resumed run's last part): results name the card and JAX.
               "device": f"{device.device_kind} ({device.platform}) x {sweep.devices}", "jax": jax.__version__}
    if cfg.delay_sweep:
        summary["eval_return_per_delay"] = last_eval.get("per_delay")
    with open(os.path.join(out_dir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    if finished:
        console.print(f"done: {summary['env_steps']:,} env steps per seed in {summary['wall_time_s']} s; "
                      f"final eval return {last_eval['text']}")
    console.print(f"results in {out_dir}  (plot: python -m d2ac_jax.plot {out_dir})")
    return code


def _oldest_first(riding: list[dict | None]) -> list[int]:
    """The busy slots of ``riding`` (per slot, its evaluation or None), oldest evaluation first."""
    return sorted((i for i, r in enumerate(riding) if r is not None), key=lambda i: riding[i]["env_steps"])


def _last_eval(out_dir: str) -> dict:
    """The newest evaluation in ``eval.jsonl`` (for the summary of a resumed run)."""
    from d2ac_jax.run_log import last_evaluation

    _, last = last_evaluation(out_dir)
    if not last:
        return {}
    labels = [{k: r[k] for k in ("seed", "delay") if k in r} for r in last]
    return _eval_summary([r["return_mean"] for r in last], labels)


def _eval_summary(returns: list[float], labels: list[dict]) -> dict:
    """Mean ± s.e.m. over seeds, per delay setting when the run is a delay sweep."""
    from d2ac_jax.evaluation import mean_and_sem

    groups: dict = {}
    for r, label in zip(returns, labels):
        groups.setdefault(label.get("delay"), []).append(r)
    if list(groups) == [None]:
        mean, sem = mean_and_sem(returns)
        return {"text": f"{mean:.1f} ± {sem:.1f}", "per_seed": returns}
    per_delay = {d: dict(zip(("mean", "sem"), mean_and_sem(v)), per_seed=v) for d, v in groups.items()}
    text = "; ".join(f"{d} {v['mean']:.1f} ± {v['sem']:.1f}" for d, v in per_delay.items())
    return {"text": text, "per_seed": returns, "per_delay": per_delay}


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


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from d2ac_jax.checkpoint import CheckpointError
    from d2ac_jax.config import ConfigError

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
            check_run_dir(out_dir, bool(args.resume), latest_checkpoint(out_dir))
            return dry_run(cfg, out_dir)
        return train(cfg, out_dir, resume=bool(args.resume), time_limit=args.time_limit,
                     tensorboard=not args.no_tensorboard)
    except (UsageError, ConfigError, CheckpointError) as e:
        print("error: " + " ".join(str(e).split()), file=sys.stderr)  # one line
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted twice: stopped without saving", file=sys.stderr)
        return EXIT_SIGNAL[signal.SIGINT]


if __name__ == "__main__":
    sys.exit(main())
