"""Env steps per second: raw brax MJX vs the delayed training env.

For each batch size, both envs are stepped inside one jitted ``lax.scan`` of
``--steps`` steps with constant zero actions:

* raw: what ``brax.envs.create`` builds (``EpisodeWrapper`` + ``VmapWrapper`` +
  brax ``AutoResetWrapper``) on the chosen backend (mjx);
* delayed: ``d2ac_jax.envs.make_env(name, obs_delay=..., action_delay=...)``
  (``DelayedEnv`` under vmap with its own auto-reset).

``--episode-length`` defaults to the env's ``configs/<env>.yaml`` (reacher: 50 steps, the
others 1000), so that auto-resets come as often as in training.

Compilation (lower + compile) is timed separately; one warm-up call runs before
the timed calls, each ended by ``block_until_ready``; the median over
``--repeats`` calls is reported. ``steps/s`` counts env steps summed over the
batch (``num_envs * steps / seconds``); overhead is ``t_delayed / t_raw - 1``.
``--compile-workers N`` compiles up to N cases at once in threads, ahead of their turn, so
their compile seconds include the contention; the timed calls still run one case at a time.

Examples::

    python experiments/bench_env.py --quick                      # CPU smoke run (make bench)
    python experiments/bench_env.py --env reacher --quick        # or ant, humanoid, walker2d, halfcheetah
    python experiments/bench_env.py --env ant,humanoid,reacher --num-envs 1024,2048,4096,8192 \\
        --delayed-only --compile-workers 6 --steps 100 --repeats 2  # layouts for new tasks
    python experiments/bench_env.py --num-envs 1,128,2048 --steps 1000 --obs-delay uniform \\
        --out results/bench_env.md --json results/bench_env.json
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import statistics
import sys
import time

import jax
import jax.numpy as jnp
from brax import envs as brax_envs
from brax.envs.wrappers import training as brax_training

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from d2ac_jax.envs import make_env  # noqa: E402
from d2ac_jax.envs.registry import MUJOCO_ENVS  # noqa: E402

CONFIGS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "configs")

QUICK_NUM_ENVS = "1,128"
QUICK_STEPS = 25
QUICK_REPEATS = 2


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="hopper",
                   help=f"brax MuJoCo env(s), comma-separated, of {', '.join(MUJOCO_ENVS)} (default hopper)")
    p.add_argument("--backend", default="mjx", help="brax physics backend (default mjx)")
    p.add_argument("--num-envs", default="1,128,2048", help="comma-separated batch sizes")
    p.add_argument("--steps", type=int, default=1000, help="env steps per jitted scan")
    p.add_argument("--repeats", type=int, default=3, help="timed calls per size (median reported)")
    p.add_argument("--obs-delay", default="uniform", help="observation delay spec (d2ac_jax.delays.get)")
    p.add_argument("--action-delay", default="none", help="action delay spec")
    p.add_argument("--episode-length", type=int,
                   help="time limit in env steps (default: each env's configs/<env>.yaml, else 1000)")
    p.add_argument("--delayed-only", action="store_true",
                   help="time the delayed env alone (no raw brax baseline): half the compiles")
    p.add_argument("--compile-workers", type=int, default=1,
                   help="cases compiled at once in threads, ahead of their turn (timing stays one at a time)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true",
                   help=f"CPU smoke run: --num-envs {QUICK_NUM_ENVS} --steps {QUICK_STEPS} "
                        f"--repeats {QUICK_REPEATS} (overrides those flags)")
    p.add_argument("--out", help="write the markdown table to this file")
    p.add_argument("--json", help="write the results as JSON to this file")
    args = p.parse_args(argv)
    args.envs = [e.strip() for e in args.env.split(",") if e.strip()]
    for env in args.envs:  # the raw side is brax's own env of that name: MuJoCo ones only
        if env not in MUJOCO_ENVS:
            p.error(f"--env: {env!r} is not a brax MuJoCo env; choose one of {', '.join(MUJOCO_ENVS)}")
    if not args.envs:
        p.error("--env needs at least one env")
    if args.episode_length is not None and args.episode_length < 1:
        p.error("--episode-length must be >= 1")
    args.episode_lengths = {e: args.episode_length or default_episode_length(e) for e in args.envs}
    if len(args.envs) == 1:
        args.env, args.episode_length = args.envs[0], args.episode_lengths[args.envs[0]]
    if args.compile_workers < 1:
        p.error("--compile-workers must be >= 1")
    if args.quick:
        args.num_envs, args.steps, args.repeats = QUICK_NUM_ENVS, QUICK_STEPS, QUICK_REPEATS
    try:
        args.sizes = [int(x) for x in args.num_envs.split(",") if x.strip()]
    except ValueError:
        p.error(f"--num-envs must be comma-separated integers, got {args.num_envs!r}")
    if not args.sizes or min(args.sizes) < 1:
        p.error("--num-envs needs at least one positive size")
    if args.steps < 1 or args.repeats < 1:
        p.error("--steps and --repeats must be >= 1")
    return args


def default_episode_length(env: str) -> int:
    """``episode_length`` of ``configs/<env>.yaml`` (what training uses), else 1000."""
    import yaml

    path = os.path.join(CONFIGS, f"{env}.yaml")
    if not os.path.exists(path):
        return 1000
    with open(path) as f:
        return int((yaml.safe_load(f) or {}).get("episode_length", 1000))


def raw_env(name, backend, episode_length, num_envs):
    """What brax.envs.create(name, episode_length, batch_size=num_envs, backend=...) builds."""
    env = brax_envs.get_environment(name, backend=backend)
    env = brax_training.EpisodeWrapper(env, episode_length, 1)
    env = brax_training.VmapWrapper(env, batch_size=num_envs)
    return brax_training.AutoResetWrapper(env)


def initial_states(delayed, seed):
    """(raw state, delayed state) from ONE compiled reset (an MJX reset compiles slowly).

    The delayed env's state holds the batched inner ``EpisodeWrapper`` state
    (``state.env.inner``); the raw state is that plus what brax's
    ``AutoResetWrapper.reset`` adds, so both start from the same physics.
    """
    delayed_state = jax.block_until_ready(jax.jit(delayed.reset)(jax.random.PRNGKey(seed)))
    raw_state = delayed_state.env.inner
    raw_state = raw_state.replace(info=dict(raw_state.info, first_pipeline_state=raw_state.pipeline_state,
                                            first_obs=raw_state.obs))
    return raw_state, delayed_state


def compile_rollout(state, step, action_size, num_envs, steps):
    """(compiled scan of `steps` env steps under zero actions, compile seconds)."""
    action = jnp.zeros((num_envs, action_size), jnp.float32)

    def rollout(state):
        def body(s, _):
            s = step(s, action)
            return s, s.reward

        state, rewards = jax.lax.scan(body, state, None, length=steps)
        return state, jnp.sum(rewards)

    t0 = time.perf_counter()
    compiled = jax.jit(rollout).lower(state).compile()
    return compiled, time.perf_counter() - t0


def time_compiled(compiled, state, repeats):
    """(median seconds per call over `repeats` calls after one warm-up, reward sum of the last)."""
    state, total = jax.block_until_ready(compiled(state))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state, total = jax.block_until_ready(compiled(state))
        times.append(time.perf_counter() - t0)
    return statistics.median(times), float(total)


HEADER = ("| device | jax | matmul precision | env | obs delay | action delay | num envs | steps "
          "| raw steps/s | delayed steps/s | overhead % | raw compile s | delayed compile s |")
RULE = "|" + "---|" * (HEADER.count("|") - 1)


def _num(value, fmt):
    return "-" if value is None else format(value, fmt)


def row(r):
    return (f"| {r['device']} | {r['jax']} | {r['matmul_precision']} | {r['env']} | {r['obs_delay']} "
            f"| {r['action_delay']} | {r['num_envs']} | {r['steps']} | {_num(r['raw_steps_per_s'], ',.0f')} "
            f"| {r['delayed_steps_per_s']:,.0f} | {_num(r['overhead_pct'], '+.1f')} "
            f"| {_num(r['raw_compile_s'], '.1f')} | {r['delayed_compile_s']:.1f} |")


def prepare(env, backend, obs_delay, action_delay, episode_length, num_envs, steps, seed=0, raw=True) -> dict:
    """Build and compile one case without timing it: the compiled scans and their start states.

    Thread-safe (it only traces and compiles), so ``--compile-workers`` prepares cases side by
    side while the timing stays one case at a time.
    """
    delayed = make_env(env, obs_delay=obs_delay, action_delay=action_delay, episode_length=episode_length,
                       backend=backend, num_envs=num_envs)
    raw_state, delayed_state = initial_states(delayed, seed)
    case = dict(env=env, backend=backend, episode_length=episode_length, obs_delay=obs_delay,
                action_delay=action_delay, num_envs=num_envs, steps=steps)
    act = delayed.action_size
    case["delayed"] = (*compile_rollout(delayed_state, delayed.step, act, num_envs, steps), delayed_state)
    if raw:
        brax_env = raw_env(env, backend, episode_length, num_envs)
        case["raw"] = (*compile_rollout(raw_state, brax_env.step, act, num_envs, steps), raw_state)
    return case


def run_case(case, repeats) -> dict:
    """Time a prepared case: one result row (without the device columns); frees its states."""
    r = {k: v for k, v in case.items() if k not in ("raw", "delayed")}
    r["repeats"] = repeats
    for variant in ("raw", "delayed"):
        if variant not in case:
            r.update({f"{variant}_s": None, f"{variant}_steps_per_s": None, f"{variant}_compile_s": None})
            continue
        compiled, compile_s, state = case.pop(variant)
        seconds, _ = time_compiled(compiled, state, repeats)
        r.update({f"{variant}_s": seconds, f"{variant}_steps_per_s": case["num_envs"] * case["steps"] / seconds,
                  f"{variant}_compile_s": compile_s})
    r["overhead_pct"] = None if r["raw_s"] is None else 100.0 * (r["delayed_s"] / r["raw_s"] - 1.0)
    return r


def measure(env, backend, obs_delay, action_delay, episode_length, num_envs, steps, repeats, seed=0) -> dict:
    """Raw vs delayed env steps/s at ``num_envs`` envs: one result row (without the device columns)."""
    return run_case(prepare(env, backend, obs_delay, action_delay, episode_length, num_envs, steps, seed), repeats)


def cases(args):
    """(env, num_envs) in the order they are timed: env by env, sizes ascending as given."""
    return [(env, n) for env in args.envs for n in args.sizes]


def prepare_all(args):
    """Yield prepared cases in ``cases(args)`` order, compiling up to ``--compile-workers`` at once."""
    def one(env_n):
        env, n = env_n
        return prepare(env, args.backend, args.obs_delay, args.action_delay, args.episode_lengths[env], n,
                       args.steps, args.seed, raw=not args.delayed_only)

    if args.compile_workers == 1:
        yield from map(one, cases(args))
        return
    with concurrent.futures.ThreadPoolExecutor(args.compile_workers) as pool:
        prepared = list(pool.map(one, cases(args)))  # XLA autotunes on the GPU: no timing meanwhile
    yield from prepared


def main(argv=None):
    args = parse_args(argv)
    device = jax.devices()[0]
    meta = dict(device=f"{device.platform}:{device.device_kind}", jax=jax.__version__,
                matmul_precision=str(jax.config.jax_default_matmul_precision))
    lengths = ", ".join(f"{e} {args.episode_lengths[e]}" for e in args.envs)
    print(f"# env {','.join(args.envs)} ({args.backend}, episodes of {lengths} steps), obs delay {args.obs_delay}, "
          f"action delay {args.action_delay}, {args.steps} steps/scan, median of {args.repeats}", flush=True)
    print(HEADER)
    print(RULE, flush=True)
    results = []
    for case in prepare_all(args):
        r = dict(meta, **run_case(case, args.repeats))
        results.append(r)
        print(row(r), flush=True)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            f.write(f"Env steps/s, `{' '.join(sys.argv[1:]) or '(defaults)'}` ({','.join(args.envs)}, episodes "
                    f"of {lengths} steps): raw brax "
                    f"(Episode+Vmap+AutoReset, {args.backend}) vs d2ac_jax make_env; one jitted "
                    f"lax.scan of {args.steps} steps, zero actions, median of {args.repeats} timed calls "
                    f"after a warm-up; compile time separate.\n\n")
            f.write("\n".join([HEADER, RULE] + [row(r) for r in results]) + "\n")
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return results


if __name__ == "__main__":
    main()
