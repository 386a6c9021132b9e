"""The trainer's update schedule: how many critic and actor steps an iteration runs.

The Adam step counts in the optimiser states are an independent record of how
often each network was updated. With ``policy_delay`` 2 the actor steps after
every 2nd critic step, whether the trainer places it statically (an even
``updates_per_step``) or through ``agent.update``'s cond (an odd one), and the
scan's unroll factor changes nothing but speed.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from d2ac_jax.config import TrainConfig
from d2ac_jax.sweep import make_sweep
from d2ac_jax.trainer import make_train

ITERATIONS = 3


def _config(updates_per_step: int, unroll: int = 1, policy_delay: int = 2) -> TrainConfig:
    return TrainConfig(env="point", algo="d2ac", obs_delay="constant:1", episode_length=10, num_envs=4,
                       hidden=(16, 16), batch_size=16, buffer_size=400, warmup_steps=40,
                       updates_per_step=updates_per_step, update_unroll=unroll, policy_delay=policy_delay)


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


@pytest.mark.parametrize("updates_per_step", [3, pytest.param(4, marks=pytest.mark.slow)])
def test_actor_steps_every_policy_delay_critic_steps(updates_per_step):
    state, metrics = _train(_config(updates_per_step))
    critic_steps = ITERATIONS * updates_per_step
    assert int(state.agent.step) == critic_steps
    assert _adam_count(state.agent.critic_opt) == critic_steps
    assert _adam_count(state.agent.policy_opt) == critic_steps // 2  # after critic steps 2, 4, ...
    assert _adam_count(state.agent.alpha_opt) == critic_steps // 2
    assert np.isfinite(float(metrics["critic_loss"])) and np.isfinite(float(metrics["policy_loss"]))


@pytest.mark.slow  # 29 s
def test_unrolled_update_scan_gives_the_same_state():
    rolled, _ = _train(_config(4, unroll=1))
    unrolled, _ = _train(_config(4, unroll=2))
    for a, b in zip(jax.tree.leaves(rolled.agent), jax.tree.leaves(unrolled.agent)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)


def test_unroll_must_be_positive():
    with pytest.raises(ValueError, match="update_unroll"):
        _config(4, unroll=0)


# An odd updates_per_step under a vmap over runs: the phase of each iteration
# comes from the runs' shared, unbatched update count (as make_sweep passes it).


def _walk(jaxpr):
    """Every equation of ``jaxpr`` and of the jaxprs nested in its equations' params."""
    for eqn in jaxpr.eqns:
        yield eqn
        for value in eqn.params.values():
            for sub in value if isinstance(value, (tuple, list)) else (value,):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    yield from _walk(inner)


def _leaves(tree):
    """The tree's leaves as NumPy arrays (typed PRNG keys as their key data)."""
    return [np.asarray(jax.random.key_data(x) if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key) else x)
            for x in jax.tree.leaves(tree)]


@functools.cache
def _odd_runs(updates_per_step: int, policy_delay: int):
    """(sweep of two runs, their initial states, one run by agent.update's cond, one run by the
    switch on its own step), the jitted runs shared by the tests so that each compiles once."""
    trainer = make_train(_config(updates_per_step, policy_delay=policy_delay))
    sweep = make_sweep(trainer, 2, ITERATIONS)
    states = sweep.init(sweep.run_keys(5))
    by_cond = jax.jit(lambda s: trainer.run(s, ITERATIONS))
    by_switch = jax.jit(lambda s: trainer.run(s, ITERATIONS, s.agent.step))
    return sweep, states, by_cond, by_switch


# (3, 2) is the paper programs' case in small (13 updates, policy_delay 2: phases alternate); the
# other two: several phases, fewer updates than policy_delay. All run with make test-all (30 s
# each); test_actor_steps_every_policy_delay_critic_steps keeps the schedule in make test.
@pytest.mark.parametrize("updates_per_step,policy_delay", [
    pytest.param(*case, marks=pytest.mark.slow) for case in ((3, 2), (5, 3), (2, 3))])
def test_switched_schedule_is_agent_updates_cond_schedule(updates_per_step, policy_delay):
    """Per run, unbatched: the switch on the phase gives the state of agent.update's cond, over
    iterations that start on every phase (3 x 2: phases 0, 1, 0; 5 x 3: 0, 2, 1; 2 x 3: 0, 2, 1,
    fewer updates than policy_delay, so one iteration has no actor step)."""
    _, states, run_by_cond, run_by_switch = _odd_runs(updates_per_step, policy_delay)
    one = jax.tree.map(lambda x: x[0], states)
    by_cond, m_cond = run_by_cond(one)
    by_switch, m_switch = run_by_switch(one)
    critic_steps = ITERATIONS * updates_per_step
    assert int(by_switch.agent.step) == critic_steps
    assert _adam_count(by_switch.agent.policy_opt) == critic_steps // policy_delay
    for a, b in zip(_leaves(by_cond), _leaves(by_switch)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    for name in m_cond:
        np.testing.assert_allclose(np.asarray(m_switch[name]), np.asarray(m_cond[name]), rtol=1e-5, atol=1e-6,
                                   err_msg=name)


@pytest.mark.slow  # 23 s
def test_vmapped_runs_keep_the_switch_and_match_each_run_alone():
    """make_sweep's program for 2 runs."""
    sweep, states, _, run_alone = _odd_runs(3, 2)
    trainer = sweep.trainer
    conds = [e for e in _walk(jax.make_jaxpr(sweep.run)(states).jaxpr) if e.primitive.name == "cond"]
    # One switch of 2 schedules per iteration, not one select per update (the cond path under vmap).
    assert [len(e.params["branches"]) for e in conds] == [2]
    no_shared = [e for e in _walk(jax.make_jaxpr(jax.vmap(lambda s: trainer.run(s, ITERATIONS)))(states).jaxpr)
                 if e.primitive.name == "cond"]
    assert no_shared == []  # its per-update cond became a select: the cost the switch avoids

    together, _ = sweep.run(jax.tree.map(jnp.copy, states))  # a copy: the sweep's run donates its input
    for i in range(2):
        alone, _ = run_alone(jax.tree.map(lambda x: x[i], states))
        for a, b in zip(_leaves(alone), _leaves(together)):
            np.testing.assert_allclose(a, b[i], rtol=1e-5, atol=1e-6)
