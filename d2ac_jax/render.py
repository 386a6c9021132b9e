"""Watch a trained policy: ``python -m d2ac_jax.render RUN_DIR [--seed I] [--delay SPEC] -o FILE.html``.

Restores a run's checkpoint (the latest, or ``--step``), rolls out seed I's
deterministic policy (``tanh`` of the mean, as in evaluation) for one episode
in the delayed env, and writes brax's interactive HTML viewer of the true,
undelayed physics states (``DelayedState.pipeline_state``), with the run's
name, the seed, the delay and the episode's return in the page. The policy
acts on what it is shown (delayed observations), the viewer shows what
happened. Runs on a CPU, no GPU. The page is one self-contained file (about
2 MB): the viewer's scripts (three.js, lil-gui, pako, brax's viewer) are
vendored in ``d2ac_jax/viewer_assets/`` and inlined by
``d2ac_jax.viewer_page``, so it opens by double-click in a browser offline.

The MuJoCo envs are drawn from their brax System, ``pendulum`` by posing a
one-rod model (``PendulumEnv.view``); ``counter`` and ``point`` have nothing
to draw and are refused with a one-line error, as are a missing run
directory or checkpoint (exit 2).
"""

from __future__ import annotations

import argparse
import html as html_lib
import os
import sys

from d2ac_jax.train import python_command

EXIT_OK, EXIT_BAD_INPUT = 0, 2


class RenderError(ValueError):
    """Bad input; reported in one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see {python_command()} -m d2ac_jax.render --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=f"{python_command()} -m d2ac_jax.render",
                description="Roll out a trained policy for one episode in the delayed env and write brax's "
                            "HTML viewer of the true states.")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory of python -m d2ac_jax.train")
    p.add_argument("--seed", type=int, default=0, help="which seed of the run's sweep (default 0)")
    p.add_argument("--delay", metavar="SPEC",
                   help="observation delay to roll out under (default: the run's; in a delay sweep, "
                        "picks that setting's policy when it is one of the sweep's)")
    p.add_argument("--step", type=int, help="checkpoint (env step) to restore (default: the latest)")
    p.add_argument("--episode-seed", type=int, default=0, help="PRNG seed of the episode's start and delays")
    p.add_argument("-o", "--out", metavar="FILE.html",
                   help="where to write the page (default RUN_DIR/policy_seed<I>.html)")
    return p


def load_run(run_dir: str, step: int | None = None):
    """``(cfg, trainer, state, step)``: a run's config, its program pieces and its restored TrainState.

    ``state`` leaves have a leading ``[R]`` axis (delay settings x seeds, run
    ``r`` = seed ``r % num_seeds`` of setting ``r // num_seeds``).
    """
    from d2ac_jax import config as config_lib
    from d2ac_jax.checkpoint import Checkpointer
    from d2ac_jax.envs.registry import renderable
    from d2ac_jax.sweep import make_sweep
    from d2ac_jax.train import Schedule, latest_checkpoint
    from d2ac_jax.trainer import make_train

    if not os.path.isdir(run_dir):
        raise RenderError(f"{run_dir}: no such run directory")
    path = os.path.join(run_dir, "config.yaml")
    if not os.path.isfile(path):
        raise RenderError(f"{run_dir}: no config.yaml there; is it a d2ac-jax run directory?")
    cfg = config_lib.load_run_config(path)
    if not renderable(cfg.env):
        raise RenderError(f"{run_dir}: env {cfg.env!r} has no brax System (env.sys) or view() for brax's viewer "
                          f"to draw; render runs of the MuJoCo envs (hopper, walker2d, ant, humanoid, reacher, "
                          f"halfcheetah), pendulum, or an env of your own that has one")
    latest = latest_checkpoint(run_dir)
    if latest is None:
        raise RenderError(f"{run_dir}: no checkpoint to restore (the run stopped before its first)")
    trainer = make_train(cfg)
    sweep = make_sweep(trainer, cfg.num_seeds, Schedule.of(cfg).chunk_iterations)
    ckpt = Checkpointer(os.path.join(run_dir, "checkpoints"), keep=cfg.keep_checkpoints)
    step = latest if step is None else step
    try:
        state, _ = ckpt.restore(sweep.abstract_state(sweep.run_keys(cfg.seed)), step)
    finally:
        ckpt.close()
    return cfg, trainer, state, step


def rollout_env(cfg, trainer, delay: str | None):
    """``(env, setting, pmfs, history_used, delay_name)``: the DelayedEnv one episode runs in.

    Without ``delay`` (or with one of a delay sweep's): the trained env and
    that setting's pmfs. Otherwise a DelayedEnv with observation delay
    ``delay`` around the same inner env, keeping the trained action history
    length so history-fed policies get inputs of their shape.
    """
    from d2ac_jax import delays as delays_lib
    from d2ac_jax.envs import DelayedEnv

    trained = trainer.env.env
    obs_delays = list(cfg.delay_sweep) or [cfg.obs_delay]
    if delay is None or delay in obs_delays:
        setting = obs_delays.index(delay) if delay is not None else 0
        table = trainer.delay_table
        return (trained, setting, (table.obs_pmf[setting], table.action_pmf[setting]),
                table.history_used[setting], obs_delays[setting])
    try:
        delays_lib.get(delay)
    except ValueError as e:
        raise RenderError(f"--delay: {e}") from None
    env = DelayedEnv(trained.env, obs_delay=delay, action_delay=cfg.action_delay,
                     history_length=trained.history_length)
    return env, 0, (None, None), None, delay


def make_rollout(env, act, horizon: int):
    """Jitted ``rollout(policy_params, key, obs_pmf, action_pmf, history_used)`` of one episode.

    Returns ``(pipeline_states, rewards, done)``: the true physics state at
    reset and after each of ``horizon`` agent steps (leaves ``[horizon + 1,
    ...]``), the agent's reward ``[horizon]`` and its done flag ``[horizon]``
    per step; the episode is the steps up to the first done. ``horizon``
    (agent steps) must outlast the longest episode: the time limit plus the
    rings' max delays plus one, as in evaluation.
    """
    import jax
    import jax.numpy as jnp

    def rollout(params, key, obs_pmf, action_pmf, history_used):
        start = env.reset(key, obs_pmf, action_pmf, history_used)

        def step(s, _):
            action = act(params, s.obs[None], history=s.info["action_history"][None],
                         in_flight=s.info["in_flight"][None])[0]
            s = env.step(s, action)
            return s, (s.pipeline_state, s.reward, s.done)

        _, (states, rewards, done) = jax.lax.scan(step, start, None, length=horizon)
        states = jax.tree.map(lambda first, rest: jnp.concatenate([first[None], rest]), start.pipeline_state, states)
        return states, rewards, done

    return jax.jit(rollout)


def episode(cfg, trainer, state, seed: int = 0, delay: str | None = None, episode_seed: int = 0) -> dict:
    """One episode of seed ``seed``'s deterministic policy; numpy results.

    Returns ``{"states": pipeline states, leaves [T + 1, ...] (reset + T agent
    steps), "length": T (agent steps until the agent's episode ended),
    "return": sum of the agent's rewards over them, "delay": the observation
    delay spec, "rewards": [T]}``.
    """
    import jax
    import numpy as np

    if not 0 <= seed < cfg.num_seeds:
        raise RenderError(f"--seed {seed}: the run has seeds 0..{cfg.num_seeds - 1}")
    env, setting, (obs_pmf, action_pmf), history_used, delay_name = rollout_env(cfg, trainer, delay)
    params = jax.tree.map(lambda x: x[setting * cfg.num_seeds + seed],
                          trainer.agent.acting_params(state.agent))
    horizon = cfg.episode_length + env.max_obs_delay + env.max_action_delay + 1
    rollout = make_rollout(env, trainer.agent.act_deterministic, horizon)
    states, rewards, done = jax.device_get(rollout(params, jax.random.PRNGKey(episode_seed), obs_pmf, action_pmf,
                                                   history_used))
    ended = np.flatnonzero(np.asarray(done) > 0)
    length = int(ended[0]) + 1 if ended.size else horizon
    return {"states": jax.tree.map(lambda x: np.asarray(x)[:length + 1], states), "length": length,
            "return": float(np.sum(np.asarray(rewards)[:length])), "delay": delay_name,
            "rewards": np.asarray(rewards)[:length]}


def page(cfg, trainer, ep: dict, run_name: str, seed: int, step: int) -> str:
    """brax's HTML viewer of ``ep["states"]``, self-contained, with a header naming the run, seed, delay and return."""
    import jax

    from d2ac_jax.viewer_page import viewer_html

    inner = trainer.env.env.env  # EpisodeWrapper around the brax env; attributes pass through
    if hasattr(inner, "view"):  # a pure-JAX env that poses a MuJoCo model itself (pendulum)
        sys_, states = inner.view(ep["states"])
    else:
        # The viewer plays one state per sys.opt.timestep: an agent step's worth (dt) plays in real time.
        sys_ = inner.sys.tree_replace({"opt.timestep": inner.dt})
        states = [jax.tree.map(lambda x: x[i], ep["states"]) for i in range(ep["length"] + 1)]
    text = viewer_html(sys_, states, height="85vh")
    title = (f"{run_name}: {cfg.algo} on {cfg.env}, seed {seed}, obs delay {ep['delay']}, action delay "
             f"{cfg.action_delay}; return {ep['return']:.2f} over {ep['length']} agent steps "
             f"(checkpoint at env step {step:,})")
    header = (f'<div id="d2ac-run" style="font: 14px sans-serif; padding: 6px 10px">{html_lib.escape(title)}'
              f"<br><small>deterministic policy acting on delayed observations; the viewer shows the true "
              f"(undelayed) states</small></div>")
    text = text.replace("<title>Brax visualizer</title>", f"<title>{html_lib.escape(title)}</title>", 1)
    return text.replace("<body>", "<body>\n" + header, 1)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from d2ac_jax.checkpoint import CheckpointError
    from d2ac_jax.config import ConfigError
    from d2ac_jax.viewer_page import ViewerPageError

    try:
        cfg, trainer, state, step = load_run(args.run_dir, args.step)
        ep = episode(cfg, trainer, state, args.seed, args.delay, args.episode_seed)
        run_name = os.path.basename(os.path.normpath(args.run_dir))
        out = args.out or os.path.join(args.run_dir, f"policy_seed{args.seed}.html")
        text = page(cfg, trainer, ep, run_name, args.seed, step)
        try:
            os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
            with open(out, "w") as f:
                f.write(text)
        except OSError as e:
            raise RenderError(f"cannot write {out}: {e.strerror}") from None
    except (RenderError, ConfigError, CheckpointError, ViewerPageError) as e:
        print("error: " + " ".join(str(e).split()), file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"wrote {out}: seed {args.seed}, obs delay {ep['delay']}, return {ep['return']:.2f} over "
          f"{ep['length']} agent steps")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
