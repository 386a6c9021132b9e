"""The trainer's update schedule: how many critic and actor steps an iteration runs.

The Adam step counts in the optimiser states are an independent record of how
often each network was updated. With ``policy_delay`` 2 the actor steps after
every 2nd critic step, whether the trainer places it statically (an even
``updates_per_step``) or through ``agent.update``'s cond (an odd one), and the
scan's unroll factor changes nothing but speed.
"""

import functools

import jax
import numpy as np
import optax
import pytest

from d2ac_jax.config import TrainConfig
from d2ac_jax.trainer import make_train

ITERATIONS = 3


def _config(updates_per_step: int, unroll: int = 1) -> TrainConfig:
    return TrainConfig(env="point", algo="d2ac", obs_delay="constant:1", episode_length=10, num_envs=4,
                       hidden=(16, 16), batch_size=16, buffer_size=400, warmup_steps=40,
                       updates_per_step=updates_per_step, update_unroll=unroll)


def _adam_count(opt_state) -> int:
    counts = [s.count for s in jax.tree.leaves(opt_state, is_leaf=lambda x: isinstance(x, optax.ScaleByAdamState))
              if isinstance(s, optax.ScaleByAdamState)]
    assert len(counts) == 1
    return int(counts[0])


@functools.cache  # the configs are frozen (hashable); two tests share the unroll-1 run
def _train(cfg: TrainConfig):
    trainer = make_train(cfg)
    state = jax.jit(trainer.init)(jax.random.key(3))
    return jax.jit(lambda s: trainer.run(s, ITERATIONS))(state)


@pytest.mark.parametrize("updates_per_step", [3, 4])
def test_actor_steps_every_policy_delay_critic_steps(updates_per_step):
    state, metrics = _train(_config(updates_per_step))
    critic_steps = ITERATIONS * updates_per_step
    assert int(state.agent.step) == critic_steps
    assert _adam_count(state.agent.critic_opt) == critic_steps
    assert _adam_count(state.agent.policy_opt) == critic_steps // 2  # after critic steps 2, 4, ...
    assert _adam_count(state.agent.alpha_opt) == critic_steps // 2
    assert np.isfinite(float(metrics["critic_loss"])) and np.isfinite(float(metrics["policy_loss"]))


def test_unrolled_update_scan_gives_the_same_state():
    rolled, _ = _train(_config(4, unroll=1))
    unrolled, _ = _train(_config(4, unroll=2))
    for a, b in zip(jax.tree.leaves(rolled.agent), jax.tree.leaves(unrolled.agent)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)


def test_unroll_must_be_positive():
    with pytest.raises(ValueError, match="update_unroll"):
        _config(4, unroll=0)
