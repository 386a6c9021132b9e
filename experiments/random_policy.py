"""The random policy's return on the CPU sweep's task, the floor of the CPU seed sweep (docs/USAGE.md).

``python experiments/random_policy.py [--env pendulum] [--delay gamma] [--seeds 8] [--episodes 10]``
prints JSON: per seed, the mean return of ``--episodes`` episodes of actions
drawn uniformly from [-1, 1] in the delayed env (as the trainer's evaluation
counts it: the agent's rewards until its episode ends), then the mean and
s.e.m. over seeds.
"""

import argparse
import json

import jax
import jax.numpy as jnp

from d2ac_jax.config import load_yaml
from d2ac_jax.envs import DelayedEnv, make_inner_env
from d2ac_jax.evaluation import mean_and_sem
from d2ac_jax.train import REPO_CONFIGS


def returns(env: DelayedEnv, key: jax.Array, episodes: int, horizon: int) -> jax.Array:
    """[episodes] summed agent reward of uniform random actions, each episode to its end."""

    def one(k):
        reset_key, act_key = jax.random.split(k)

        def step(carry, k):
            s, alive, total = carry
            s = env.step(s, jax.random.uniform(k, (env.action_size,), minval=-1.0, maxval=1.0))
            return (s, alive * (1.0 - s.done), total + alive * s.reward), None

        (_, _, total), _ = jax.lax.scan(step, (env.reset(reset_key), 1.0, 0.0), jax.random.split(act_key, horizon))
        return total

    return jax.vmap(one)(jax.random.split(key, episodes))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--env", default="pendulum")
    p.add_argument("--delay", default="gamma")
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--episodes", type=int, default=10)
    args = p.parse_args()
    cfg = load_yaml(f"{REPO_CONFIGS}/{args.env}.yaml")
    env = DelayedEnv(make_inner_env(args.env, cfg.episode_length, cfg.backend), obs_delay=args.delay)
    horizon = cfg.episode_length + env.max_obs_delay + env.max_action_delay + 1
    run = jax.jit(jax.vmap(lambda k: returns(env, k, args.episodes, horizon)))
    per_seed = jnp.mean(run(jax.vmap(jax.random.PRNGKey)(jnp.arange(args.seeds))), axis=1).tolist()
    mean, sem = mean_and_sem(per_seed)
    print(json.dumps({"env": args.env, "delay": args.delay, "policy": "uniform random", "episodes": args.episodes,
                      "return_per_seed": per_seed, "return_mean": mean, "return_sem": sem}, indent=2))


if __name__ == "__main__":
    main()
