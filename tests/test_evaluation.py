"""Deterministic-policy evaluation: determinism, shapes, reward conservation, statistics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax.config import TrainConfig
from d2ac_jax.evaluation import make_evaluate, mean_and_sem
from d2ac_jax.trainer import make_train


def _trainer(**kw):
    base = dict(hidden=(8, 8), num_envs=2, buffer_size=1000, batch_size=8, warmup_steps=0, eval_episodes=5)
    return make_train(TrainConfig(**{**base, **kw}))


def _policy_params(trainer, seed):
    pmf = jnp.asarray(trainer.config.target_pmf, jnp.float32)
    return trainer.agent.init(jax.random.PRNGKey(seed), pmf).policy_params


@pytest.fixture(scope="module")
def point():
    trainer = _trainer(env="point", episode_length=25, obs_delay="gamma")
    return trainer, _policy_params(trainer, 0)


def test_point_shape_and_determinism(point):
    trainer, params = point
    evaluate = jax.jit(make_evaluate(trainer))
    key = jax.random.PRNGKey(3)
    a = np.asarray(evaluate(params, key))
    b = np.asarray(evaluate(params, key))
    assert a.shape == (5,) and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)  # same key -> bitwise the same returns
    c = np.asarray(evaluate(params, jax.random.PRNGKey(4)))
    assert not np.array_equal(a, c)  # another key -> other goals, other returns
    assert len(set(a.tolist())) == 5  # each episode has its own reset
    # Reward is minus a distance inside the [-1.5, 1.5]^2 box (goal in [-1, 1]^2): 25 steps bound it.
    assert np.all(a < 0) and np.all(a > -25 * np.hypot(2.5, 2.5))
    # The episode count is an argument too.
    assert np.asarray(jax.jit(make_evaluate(trainer, episodes=3))(params, key)).shape == (3,)


def test_point_undelayed_matches_hand_rollout(point):
    """Undelayed: exactly episode_length rewards -|pos - goal| of the deterministic policy."""
    trainer, params = point
    episodes, length = 4, trainer.config.episode_length
    key = jax.random.PRNGKey(11)
    got = np.asarray(jax.jit(make_evaluate(trainer, episodes=episodes, delayed=False))(params, key))
    # The start states evaluate uses: one reset per episode key (the observation is [pos, goal]).
    start = jax.vmap(trainer.env.env.reset)(jax.random.split(key, episodes)).obs
    pos, goal = np.asarray(start[:, :2], np.float64), np.asarray(start[:, 2:], np.float64)
    want = np.zeros(episodes)
    for _ in range(length):
        obs = jnp.asarray(np.concatenate([pos, goal], axis=1), jnp.float32)
        # Undelayed, no action is in flight: the default input's history slots are all masked.
        history = jnp.zeros((episodes, trainer.config.history_size, 2))
        action = np.asarray(trainer.agent.act_deterministic(params, obs, history, jnp.zeros(episodes, jnp.int32)),
                            np.float64)
        pos = np.clip(pos + 0.1 * np.clip(action, -1, 1), -1.5, 1.5)
        want -= np.linalg.norm(pos - goal, axis=1)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("obs_delay,action_delay", [
    ("none", "none"),
    ("gamma", "none"),
    ("uniform", "gamma"),
    ("constant:5", "constant:3"),  # the slowest case: the last reward arrives at step L + 5
    ("none", "double_gaussian"),
])
def test_counter_reward_is_conserved(obs_delay, action_delay):
    """Reward at inner step n is n; the env never terminates, so every policy earns 1 + ... + L."""
    length = 30
    trainer = _trainer(env="counter", episode_length=length, obs_delay=obs_delay, action_delay=action_delay,
                       eval_episodes=6)
    want = length * (length + 1) / 2
    evaluate = jax.jit(make_evaluate(trainer))
    undelayed = jax.jit(make_evaluate(trainer, delayed=False))
    for seed in range(3):  # three different policies, and one with saturated actions
        params = _policy_params(trainer, seed)
        if seed == 2:
            params = jax.tree.map(lambda p: 50.0 * p, params)
        for key in (jax.random.PRNGKey(seed), jax.random.PRNGKey(100 + seed)):
            np.testing.assert_array_equal(np.asarray(evaluate(params, key)), np.full(6, want))
        np.testing.assert_array_equal(np.asarray(undelayed(params, jax.random.PRNGKey(0))), np.full(6, want))


@pytest.mark.slow  # 15 s
def test_early_stop_matches_full_horizon():
    """Episodes that terminate early under delays: the loop that stops when all have ended gives
    the returns of a rollout over the whole horizon (rewards summed while alive), also under vmap."""
    from brax.envs.wrappers.training import EpisodeWrapper

    from d2ac_jax.envs import CounterEnv, DelayedEnv, TrainingEnv

    length = 20
    cfg = TrainConfig(env="counter", episode_length=length, obs_delay="gamma", action_delay="constant:1",
                      hidden=(8, 8), num_envs=2, buffer_size=1000, batch_size=8, warmup_steps=0, eval_episodes=4)
    env = DelayedEnv(EpisodeWrapper(CounterEnv(terminate_at=6), length, 1), obs_delay="gamma",
                     action_delay="constant:1")
    trainer = make_train(cfg, env=TrainingEnv(env, 2))
    params = _policy_params(trainer, 0)
    key = jax.random.PRNGKey(5)
    got = np.asarray(jax.jit(make_evaluate(trainer))(params, key))

    state = jax.vmap(env.reset)(jax.random.split(key, 4))
    ret, alive = np.zeros(4), np.ones(4)
    for _ in range(length + env.max_obs_delay + env.max_action_delay + 1):
        action = trainer.agent.act_deterministic(params, state.obs, history=state.info["action_history"])
        state = jax.vmap(env.step)(state, action)
        ret += alive * np.asarray(state.reward)
        alive *= 1.0 - np.asarray(state.done)
    assert not alive.any()
    np.testing.assert_array_equal(got, ret.astype(np.float32))
    # Terminated at inner step 6: rewards 1 + ... + 6 arrive before the terminal observation.
    np.testing.assert_array_equal(got, 21.0)
    both = jax.jit(jax.vmap(make_evaluate(trainer), in_axes=(None, 0)))(params, jnp.stack([key, key]))
    np.testing.assert_array_equal(np.asarray(both), np.stack([got, got]))


def test_counter_vmaps_over_seeds():
    trainer = _trainer(env="counter", episode_length=12, obs_delay="uniform", eval_episodes=3)
    params = jax.vmap(lambda k: trainer.agent.init(k, jnp.asarray(trainer.config.target_pmf)).policy_params)(
        jax.random.split(jax.random.PRNGKey(0), 2))
    out = jax.jit(jax.vmap(make_evaluate(trainer)))(params, jax.random.split(jax.random.PRNGKey(1), 2))
    np.testing.assert_array_equal(np.asarray(out), np.full((2, 3), 78.0))


def test_mean_and_sem_matches_numpy():
    rng = np.random.default_rng(0)
    for n in (2, 3, 10, 257):
        x = rng.normal(size=n) * 10 + 3
        mean, sem = mean_and_sem(x)
        assert mean == pytest.approx(np.mean(x), rel=1e-12)
        assert sem == pytest.approx(np.std(x, ddof=1) / np.sqrt(n), rel=1e-12)
        assert isinstance(mean, float) and isinstance(sem, float)
    # Any shape is flattened; float32 and int input are accepted.
    x = rng.normal(size=(3, 4)).astype(np.float32)
    assert mean_and_sem(x) == pytest.approx((x.astype(np.float64).mean(),
                                             x.astype(np.float64).std(ddof=1) / np.sqrt(12)))
    assert mean_and_sem([1, 2, 3, 4]) == pytest.approx((2.5, np.std([1, 2, 3, 4], ddof=1) / 2))
    # Hand-computed: [0, 2] has mean 1, sample std sqrt(2), sem 1.
    assert mean_and_sem([0.0, 2.0]) == pytest.approx((1.0, 1.0))
    # One value: no spread to estimate.
    assert mean_and_sem([7.5]) == (7.5, 0.0)
    assert mean_and_sem(jnp.asarray([1.0, 1.0, 1.0])) == (1.0, 0.0)


# ---------------------------------------------------------------------------------------------- alongside training

def _sweep(chunk_iterations, eval_slots=1, **kw):
    from d2ac_jax.sweep import make_sweep

    trainer = _trainer(**{"num_seeds": 2, "warmup_steps": 20, **kw})
    return make_sweep(trainer, 2, chunk_iterations, eval_slots=eval_slots)


def _leaves_equal(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(la) == len(lb) and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


@pytest.mark.slow  # 21 s
def test_alongside_counter_earns_every_reward():
    """Counter env, uniform delays: episodes that ride along with training earn 1 + ... + L each, as
    every policy does, and have all ended once a chunk outlasts the horizon."""
    length = 12
    sweep = _sweep(40, env="counter", episode_length=length, obs_delay="uniform", eval_episodes=3)
    assert sweep.trainer.evaluator.horizon < 40
    keys = sweep.run_keys(0)
    state = sweep.init(keys)
    episodes = sweep.start_eval(state.agent.policy_params, sweep.run_keys(9))
    assert np.all(np.asarray(sweep.eval_running(episodes)))
    state, episodes, _ = sweep.run_alongside(state, episodes)
    assert not np.any(np.asarray(sweep.eval_running(episodes)))
    np.testing.assert_array_equal(np.asarray(episodes.returns), np.full((2, 3), length * (length + 1) / 2))


@pytest.fixture(scope="module")
def point_sweep():
    """Point env, two delay settings x 2 seeds; chunks of 10 iterations, shorter than an episode."""
    sweep = _sweep(10, eval_slots=2, env="point", episode_length=25, delay_sweep=("gamma", "constant:2"),
                   eval_episodes=3)
    assert sweep.trainer.evaluator.horizon > 10
    return sweep


@pytest.mark.slow  # 34 s (shared with the test below); tests/test_cli.py checks alongside == between chunks end to end
def test_alongside_changes_no_training_and_equals_evaluate(point_sweep):
    sweep = point_sweep
    keys = sweep.run_keys(0)
    eval_keys = sweep.run_keys(7)
    alone, _ = sweep.run(sweep.init(keys))
    state = sweep.init(keys)
    want = np.asarray(sweep.evaluate(state.agent.policy_params, eval_keys))
    episodes = sweep.start_eval(state.agent.policy_params, eval_keys)
    state, episodes, _ = sweep.run_alongside(state, episodes)
    # The training envs, buffer, learner and keys are those of the run without riders.
    assert _leaves_equal(state, alone)
    # A chunk is shorter than the episodes: they are still running; alone, they end as evaluate's do.
    assert np.all(np.asarray(sweep.eval_running(episodes)))
    assert int(np.asarray(episodes.t)[0]) == 10
    episodes = sweep.finish_eval(episodes)
    assert not np.any(np.asarray(sweep.eval_running(episodes)))
    np.testing.assert_array_equal(np.asarray(episodes.returns), want)
    assert len(np.unique(want)) == want.size  # each run and episode its own: nothing to confuse
    # Ended episodes ride on without recording anything.
    state, episodes, _ = sweep.run_alongside(state, episodes)
    np.testing.assert_array_equal(np.asarray(episodes.returns), want)


@pytest.mark.slow  # shares the compile above
def test_alongside_from_any_step_equals_evaluate(point_sweep):
    """Episodes started from the policy after a chunk, ridden over two chunks (partly ended), then finished."""
    sweep = point_sweep
    state = sweep.init(sweep.run_keys(1))
    state, _ = sweep.run(state)
    eval_keys = sweep.run_keys(3)
    want = np.asarray(sweep.evaluate(state.agent.policy_params, eval_keys))
    params = jax.tree.map(np.asarray, state.agent.policy_params)
    episodes = sweep.start_eval(state.agent.policy_params, eval_keys)
    for _ in range(2):
        state, episodes, _ = sweep.run_alongside(state, episodes)
    # The episodes keep the parameters they started with, while training changed the policy's.
    assert _leaves_equal(episodes.params, params)
    assert not _leaves_equal(state.agent.policy_params, params)
    np.testing.assert_array_equal(np.asarray(sweep.finish_eval(episodes).returns), want)


@pytest.mark.slow  # 25 s; tests/test_cli_riders.py rides two at once end to end
def test_two_evaluations_ride_at_once_each_equal_evaluate(point_sweep):
    """Two evaluations of two policies, started a chunk apart, in the two slots of one stack:
    training is as without riders, the older can be finished alone while the younger rides on,
    and each gives evaluate()'s returns for its own parameters and keys."""
    sweep = point_sweep
    keys, first_keys, second_keys = sweep.run_keys(2), sweep.run_keys(5), sweep.run_keys(6)
    alone = sweep.init(keys)
    for _ in range(2):
        alone, _ = sweep.run(alone)
    state = sweep.init(keys)
    riders = sweep.idle_riders(state.agent.policy_params, keys)
    assert np.asarray(sweep.eval_running(riders)).shape == (4, 2)
    assert not np.any(np.asarray(sweep.eval_running(riders)))
    want_first = np.asarray(sweep.evaluate(state.agent.policy_params, first_keys))
    riders = sweep.put_eval(riders, sweep.start_eval(state.agent.policy_params, first_keys), 1)
    state, riders, _ = sweep.run_alongside(state, riders)
    want_second = np.asarray(sweep.evaluate(state.agent.policy_params, second_keys))
    assert not np.array_equal(want_first, want_second)
    riders = sweep.put_eval(riders, sweep.start_eval(state.agent.policy_params, second_keys), 0)
    state, riders, _ = sweep.run_alongside(state, riders)
    assert _leaves_equal(state, alone)
    np.testing.assert_array_equal(np.asarray(riders.t)[0], [10, 20])  # agent steps each slot has taken
    assert np.all(np.asarray(sweep.eval_running(riders)))
    # Episodes last 25 steps and the delay: stepping until the older has ended leaves the younger,
    # 10 steps behind, running.
    riders = sweep.finish_eval(riders, np.array([False, True]))
    running = np.asarray(sweep.eval_running(riders))
    assert not np.any(running[:, 1]) and np.all(running[:, 0])
    np.testing.assert_array_equal(np.asarray(riders.returns)[:, 1], want_first)
    state, riders, _ = sweep.run_alongside(state, riders)  # the younger rides on, then ends alone
    riders = sweep.finish_eval(riders)
    assert not np.any(np.asarray(sweep.eval_running(riders)))
    np.testing.assert_array_equal(np.asarray(riders.returns)[:, 0], want_second)
    np.testing.assert_array_equal(np.asarray(riders.returns)[:, 1], want_first)  # an ended slot records nothing


@pytest.mark.slow
def test_alongside_mjx_hopper_equals_evaluate():
    """MJX hopper: the riders' physics batched with the training envs' gives evaluate's returns
    (to float32 rounding: XLA may fuse the wider batch differently) and leaves training bitwise as is."""
    sweep = _sweep(40, env="hopper", episode_length=25, delay_sweep=("gamma", "constant:2"), eval_episodes=3,
                   algo="d2ac")
    keys, eval_keys = sweep.run_keys(0), sweep.run_keys(7)
    alone, _ = sweep.run(sweep.init(keys))
    state = sweep.init(keys)
    want = np.asarray(sweep.evaluate(state.agent.policy_params, eval_keys))
    state, episodes, _ = sweep.run_alongside(state, sweep.start_eval(state.agent.policy_params, eval_keys))
    assert _leaves_equal(state, alone)
    assert not np.any(np.asarray(sweep.eval_running(episodes)))
    np.testing.assert_allclose(np.asarray(episodes.returns), want, rtol=1e-5, atol=1e-5)
