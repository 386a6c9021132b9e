"""End-to-end learning on CPU: a trained policy must clearly beat random.

d2ac on the point env with a constant 2-step observation delay (the agent sees where
the point was two steps ago), and SAC on the undelayed point env (one-step SAC does
not learn this task under the delay within this budget: it ends below random). The
test measures, in the same env, the return of uniform random actions and of a
hand-written controller (drive at full speed toward the goal from the observation it
is shown) and asks the trained deterministic policy to close at least half of the
gap between them. Broken targets, losses, buffer windows or policy updates leave the
policy near random.
"""

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax.config import TrainConfig
from d2ac_jax.envs import make_env
from d2ac_jax.trainer import make_train

EPISODE_LENGTH = 50
EVAL_ENVS = 64
UPDATES = 2000


def config(algo: str, obs_delay: str) -> TrainConfig:
    return TrainConfig(env="point", algo=algo, obs_delay=obs_delay, episode_length=EPISODE_LENGTH, num_envs=8,
                       hidden=(64, 64), critic_lr=1e-3, policy_lr=1e-3, init_log_alpha=-2.0, buffer_size=100_000,
                       batch_size=256, warmup_steps=1000, updates_per_step=1)


def episode_returns(policy, key, obs_delay: str) -> np.ndarray:
    """Return of the first episode of each of ``EVAL_ENVS`` delayed envs under ``policy(obs, key, info)``
    (``info``: the env's, whose ``action_history`` and ``in_flight`` the default input reads)."""
    env = make_env("point", obs_delay=obs_delay, episode_length=EPISODE_LENGTH, num_envs=EVAL_ENVS)
    steps = EPISODE_LENGTH + env.obs_delay.max_delay + 1  # the end reaches the agent with the delay

    @jax.jit
    def rollout(key):
        reset_key, key = jax.random.split(key)

        def step(carry, k):
            state, ret, alive = carry
            state = env.step(state, policy(state.obs, k, state.info))
            ret = ret + alive * state.reward
            return (state, ret, alive * (1.0 - state.done)), state.done

        init = (env.reset(reset_key), jnp.zeros(EVAL_ENVS), jnp.ones(EVAL_ENVS))
        (_, ret, alive), _ = jax.lax.scan(step, init, jax.random.split(key, steps))
        return ret, alive

    ret, alive = rollout(key)
    assert np.all(np.asarray(alive) == 0), "an evaluation episode did not end"
    return np.asarray(ret)


def random_policy(obs, key, info):
    del info
    return jax.random.uniform(key, (obs.shape[0], 2), minval=-1.0, maxval=1.0)


def greedy_policy(obs, key, info):
    del key, info
    return jnp.clip((obs[:, 2:] - obs[:, :2]) / 0.1, -1.0, 1.0)  # the env moves 0.1 * action per step


@functools.cache
def baselines(obs_delay: str):
    key = jax.random.key(123)
    return (episode_returns(random_policy, key, obs_delay).mean(),
            episode_returns(greedy_policy, key, obs_delay).mean())


def train_and_evaluate(algo: str, obs_delay: str):
    cfg = config(algo, obs_delay)
    trainer = make_train(cfg)
    start = time.perf_counter()
    state = jax.jit(trainer.init)(jax.random.key(0))
    state, metrics = jax.jit(lambda s: trainer.run(s, UPDATES))(state)
    jax.block_until_ready(state)
    train_s = time.perf_counter() - start
    assert int(state.agent.step) == UPDATES
    assert all(np.isfinite(float(v)) for k, v in metrics.items() if k not in ("episode_return", "episode_length"))

    policy_params = state.agent.policy_params
    trained = episode_returns(lambda obs, key, info: trainer.agent.act_deterministic(
        policy_params, obs, info["action_history"], info["in_flight"]),
                              jax.random.key(123), obs_delay).mean()
    random_ret, greedy_ret = baselines(obs_delay)
    print(f"{algo} ({obs_delay}): random {random_ret:.1f}, greedy {greedy_ret:.1f}, trained {trained:.1f} "
          f"(train + compile {train_s:.1f} s)")
    assert greedy_ret > random_ret + 20  # the task leaves room to learn
    assert trained >= random_ret + 0.5 * (greedy_ret - random_ret), (trained, random_ret, greedy_ret)


def test_d2ac_learns_point_with_delay():
    train_and_evaluate("d2ac", "constant:2")


@pytest.mark.slow  # 30 s of training; test_d2ac_learns_point_with_delay stays fast
def test_sac_learns_point_without_delay():
    train_and_evaluate("sac", "none")
