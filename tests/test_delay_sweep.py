"""Several delay distributions in one program: padded rings and pmfs as data."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.wrappers.training import EpisodeWrapper

from d2ac_jax import delays
from d2ac_jax.config import TrainConfig
from d2ac_jax.envs import CounterEnv, DelayedEnv
from d2ac_jax.sweep import make_sweep
from d2ac_jax.trainer import make_train

SETTINGS = [("constant:2", "none"), ("gamma", "constant:1")]


def rollout(env, key, steps, pmfs=(None, None)):
    state = env.reset(key, *pmfs)

    def body(s, t):
        s = env.step(s, jnp.full((1,), t, jnp.float32))
        return s, (s.obs, s.reward, s.info["obs_age"], s.info["applied_action"])

    return jax.lax.scan(body, state, jnp.arange(1.0, steps + 1))[1]


def test_padded_rings_change_nothing():
    """Bigger rings with zero-padded pmfs draw the same delays and show the same observations."""
    inner = EpisodeWrapper(CounterEnv(terminate_at=25), 40, 1)
    small = DelayedEnv(inner, obs_delay="uniform", action_delay="gamma")
    big = DelayedEnv(inner, obs_delay="uniform", action_delay="gamma", max_obs_delay=20, max_action_delay=9)
    assert big.history_length == 29 and small.history_length == 19
    key = jax.random.PRNGKey(3)
    a = jax.jit(lambda k: rollout(small, k, 60))(key)
    b = jax.jit(lambda k: rollout(big, k, 60))(key)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_padded_history_is_each_runs_own():
    """Rings padded for a sweep: a run's action history is its own M newest actions, zeros before.

    The learner's shift of the history (what the env will report after the
    action is sent) agrees with the env at every step.
    """
    from d2ac_jax.delays import shift_history

    inner = EpisodeWrapper(CounterEnv(), 40, 1)
    small = DelayedEnv(inner, obs_delay="constant:2", action_delay="constant:1")
    big = DelayedEnv(inner, obs_delay="constant:2", action_delay="constant:1", max_obs_delay=6, max_action_delay=3)
    assert small.history_length == 3 and big.history_length == 9

    def histories(env):
        def body(s, t):
            nxt = env.step(s, jnp.full((1,), t, jnp.float32))
            return nxt, (s.info["action_history"], nxt.info["action_history"])

        return jax.lax.scan(body, env.reset(jax.random.PRNGKey(0)), jnp.arange(1.0, 16))[1]

    small_h, _ = (np.asarray(x) for x in histories(small))
    big_h, big_next = (np.asarray(x) for x in histories(big))
    np.testing.assert_array_equal(big_h[:, -3:], small_h)
    np.testing.assert_array_equal(big_h[:, :-3], 0.0)
    # After sending actions 1..t the newest three slots hold t-2, t-1, t (0 before any was sent).
    t = np.arange(0, 15)
    np.testing.assert_array_equal(small_h[:, :, 0], np.maximum(t[:, None] + np.arange(-2, 1)[None], 0))
    shifted = jax.vmap(shift_history, in_axes=(0, 0, None))(
        jnp.asarray(big_h), jnp.arange(1.0, 16)[:, None], 3)
    np.testing.assert_array_equal(np.asarray(shifted), big_next)


def test_pmfs_are_data_under_vmap():
    """One compiled env, two delay settings vmapped: each run sees its own constant delay."""
    env = DelayedEnv(EpisodeWrapper(CounterEnv(), 100, 1), max_obs_delay=6, max_action_delay=3)
    pmfs = [env.padded_pmfs(o, a) for o, a in [("constant:2", "constant:1"), ("constant:6", "constant:3")]]
    obs_pmf, act_pmf = jnp.stack([p[0] for p in pmfs]), jnp.stack([p[1] for p in pmfs])
    out = jax.jit(jax.vmap(lambda k, o, a: rollout(env, k, 30, (o, a)), in_axes=(None, 0, 0)))(
        jax.random.PRNGKey(0), obs_pmf, act_pmf)
    obs, _, age, applied = (np.asarray(x) for x in out)
    t = np.arange(1, 31)
    for run, (d_obs, d_act) in enumerate([(2, 1), (6, 3)]):
        np.testing.assert_array_equal(age[run, 10:], d_obs)
        # The counter's obs carries its step count: the one produced d_obs steps ago.
        np.testing.assert_array_equal(obs[run, :, 0], np.maximum(t - d_obs, 0))
        # Action a_t = t + 1 is applied d_act steps after it was sent (zeros before).
        np.testing.assert_array_equal(applied[run, :, 0], np.where(t - 1 >= d_act, t - d_act, 0))
    with pytest.raises(ValueError, match="do not fit"):
        env.padded_pmfs("constant:7", "none")


@pytest.fixture(scope="module")
def sweep():
    cfg = TrainConfig(env="counter", algo="d2ac", episode_length=12, num_envs=2, hidden=(16, 16), batch_size=8,
                      buffer_size=400, warmup_steps=20, log_every=20, eval_episodes=2, num_seeds=2)
    trainer = make_train(cfg, delays=SETTINGS)
    return make_sweep(trainer, num_seeds=2, chunk_iterations=5)


def test_delay_table(sweep):
    table = sweep.trainer.delay_table
    assert table.names == ("constant:2+none", "gamma+constant:1")
    # Window: max total delay over the settings (gamma max 6 + 1) + 1.
    assert table.target_pmf.shape == (2, 8)
    want = np.zeros((2, 8))
    want[0, 2] = 1.0
    want[1, :8] = np.convolve(delays.get("gamma").pmf, delays.get("constant:1").pmf)
    np.testing.assert_allclose(np.asarray(table.target_pmf), want, atol=1e-6)
    assert table.obs_pmf.shape == (2, 7) and table.action_pmf.shape == (2, 2)


@pytest.mark.slow  # 21 s; the CLI sweep test below logs every setting and seed
def test_sweep_runs_settings_times_seeds(sweep):
    keys = sweep.run_keys(0)
    assert keys.shape == (4, 2) and sweep.num_runs == 4
    np.testing.assert_array_equal(np.asarray(keys[:2]), np.asarray(keys[2:]))  # common seeds
    state = sweep.init(keys)
    np.testing.assert_array_equal(np.asarray(state.agent.pmf), np.asarray(sweep.trainer.delay_table.target_pmf)[
        sweep.delay_index])
    np.testing.assert_array_equal(np.asarray(state.env.env.queues.obs_pmf)[:, 0],
                                  np.asarray(sweep.trainer.delay_table.obs_pmf)[sweep.delay_index])
    # After the 10 warm-up steps (episodes last 12 + 2 steps) the constant:2 runs show
    # observations exactly 2 steps old.
    np.testing.assert_array_equal(np.asarray(state.env.env.info["steps"]), 10)
    np.testing.assert_array_equal(np.asarray(state.env.env.info["obs_age"])[:2], 2)
    state, metrics = sweep.run(state)
    assert np.all(np.isfinite(np.asarray(metrics["critic_loss"])))
    returns = np.asarray(sweep.evaluate(state.agent.policy_params, keys))
    # The counter's reward sums to 1 + ... + 12 over an episode, whatever the delay.
    np.testing.assert_allclose(returns, 78.0)


def test_init_and_compile_is_init_then_run(sweep):
    """The chunk program compiled from abstract shapes, alongside init, runs as ``run`` does."""
    keys = sweep.run_keys(3)
    state, compiled, seconds = sweep.init_and_compile(keys)
    assert set(seconds) == {"init", "compile"} and min(seconds.values()) > 0
    reference = sweep.init(keys)
    same = lambda a, b: all(np.array_equal(x, y, equal_nan=True)  # noqa: E731
                            for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))
    assert same(state, reference)
    assert same(compiled(state), sweep.run(reference))


@pytest.mark.slow  # 15 s
def test_sac_aug_sweep_keeps_each_settings_history():
    """sac_aug over constant:2 (M = 2) and gamma + constant:1 (M = 7) in one program."""
    cfg = TrainConfig(env="counter", algo="sac_aug", episode_length=12, num_envs=2, hidden=(8,), batch_size=4,
                      buffer_size=200, warmup_steps=20)
    trainer = make_train(cfg, delays=SETTINGS)
    np.testing.assert_array_equal(np.asarray(trainer.delay_table.history_used), [2, 7])
    sw = make_sweep(trainer, num_seeds=1, chunk_iterations=3)
    state = sw.run(sw.init(sw.run_keys(0)))[0]
    np.testing.assert_array_equal(np.asarray(state.agent.history_used), [2, 7])
    stored = np.asarray(state.buffer.data["history"])  # [runs, rows, envs, M=7, act]
    assert stored.shape[3] == 7
    np.testing.assert_array_equal(stored[0, :, :, :5], 0.0)
    assert np.any(stored[0, :, :, 5:] != 0.0) and np.any(stored[1, :, :, :5] != 0.0)


@pytest.mark.slow  # 16 s
def test_bpql_sweep_keeps_each_settings_look_ahead_and_history():
    """bpql over constant:1 (d = 1) and uniform (1..13, d = round(7.0) = 7) in one program.

    The windows are padded to 8 and each run's target pmf is one-hot at its
    own d. The env keeps 13 history slots (the largest max delay) but fills
    only the d newest that the run's actor reads: under the uniform delay,
    7 of its 13, fewer than its max delay.
    """
    cfg = TrainConfig(env="counter", algo="bpql", episode_length=12, num_envs=2, hidden=(8,), batch_size=4,
                      buffer_size=200, warmup_steps=20)
    trainer = make_train(cfg, delays=[("constant:1", "none"), ("uniform", "none")])
    np.testing.assert_array_equal(np.asarray(trainer.delay_table.target_pmf), np.eye(8)[[1, 7]])
    np.testing.assert_array_equal(np.asarray(trainer.delay_table.history_used), [1, 7])
    sw = make_sweep(trainer, num_seeds=1, chunk_iterations=3)
    state, metrics = sw.run(sw.init(sw.run_keys(0)))
    np.testing.assert_array_equal(np.asarray(state.agent.history_used), [1, 7])
    assert np.all(np.isfinite(np.asarray(metrics["critic_loss"])))
    stored = np.asarray(state.buffer.data["history"])  # [runs, rows, envs, M = 13, act]
    assert stored.shape[3] == 13
    np.testing.assert_array_equal(stored[0, :, :, :12], 0.0)
    np.testing.assert_array_equal(stored[1, :, :, :6], 0.0)
    assert np.any(stored[0, :, :, 12] != 0.0) and np.any(stored[1, :, :, 6] != 0.0)


@pytest.mark.parametrize("delayed", [True, False])
def test_bpql_sweep_evaluates_on_each_runs_own_history(delayed):
    """Evaluation, delayed or not, shows each run the history slots it trained on.

    gamma (max delay 6, d = 2) and uniform (max 13, d = 7) share a 13-slot
    history. A policy that always sends 0.5 must see exactly the d newest slots
    filled, never older ones (which would be actions it never saw in training).
    """
    cfg = TrainConfig(env="counter", algo="bpql", episode_length=6, num_envs=2, hidden=(8,), batch_size=4,
                      buffer_size=200, warmup_steps=20, eval_episodes=2)
    trainer = make_train(cfg, delays=[("gamma", "none"), ("uniform", "none")])
    np.testing.assert_array_equal(np.asarray(trainer.delay_table.history_used), [2, 7])
    seen = []

    def spy(policy_params, obs, history=None, in_flight=None):
        jax.debug.callback(lambda h: seen.append(np.asarray(h)), history)
        return jnp.full((obs.shape[0], trainer.env.action_size), 0.5)

    spying = trainer.replace(agent=trainer.agent.replace(act_deterministic=spy))
    from d2ac_jax.evaluation import make_evaluate

    evaluate = make_evaluate(spying, delayed=delayed)
    for index, d in enumerate((2, 7)):
        seen.clear()
        jax.block_until_ready(evaluate(None, jax.random.key(0), index))
        histories = np.stack(seen)  # [steps, episodes, 13, act]
        assert histories.shape[2] == 13
        np.testing.assert_array_equal(histories[..., :13 - d, :], 0.0)
        assert set(np.unique(histories[..., 13 - d:, :])) == {0.0, 0.5}


TINY = ["--env", "point", "--set", "hidden=[16,16]", "--set", "episode_length=10", "--num-envs", "2",
        "--set", "warmup_steps=40", "--set", "log_every=80", "--eval-every", "200", "--set", "eval_episodes=2",
        "--set", "batch_size=8", "--set", "buffer_size=400", "--no-tensorboard"]


@pytest.fixture(scope="module")
def cli_sweep(tmp_path_factory):
    from d2ac_jax import train as train_cli

    out = str(tmp_path_factory.mktemp("sweep") / "run")
    rc = train_cli.main(TINY + ["--delays", "constant:1,gamma", "--seeds", "2", "--total-steps", "360",
                                "--out", out])
    assert rc == 0
    return out


def test_cli_delay_sweep_logs_every_setting_and_seed(cli_sweep):
    import json
    import os

    from d2ac_jax.run_log import read_jsonl

    rows = read_jsonl(os.path.join(cli_sweep, "eval.jsonl"))
    last = max(r["env_steps"] for r in rows)
    labels = [(r["delay"], r["seed"]) for r in rows if r["env_steps"] == last]
    assert labels == [("constant:1", 0), ("constant:1", 1), ("gamma", 0), ("gamma", 1)]
    with open(os.path.join(cli_sweep, "summary.json")) as f:
        summary = json.load(f)
    per_delay = summary["eval_return_per_delay"]
    assert set(per_delay) == {"constant:1", "gamma"}
    for delay, stats in per_delay.items():
        vals = [r["return_mean"] for r in rows if r["env_steps"] == last and r["delay"] == delay]
        assert stats["per_seed"] == vals and stats["mean"] == pytest.approx(np.mean(vals))


@pytest.mark.slow  # 19 s; resume is exact in tests/test_cli.py
def test_cli_delay_sweep_resumes_and_plots(cli_sweep, tmp_path):
    from d2ac_jax import plot as plot_cli
    from d2ac_jax import train as train_cli

    assert train_cli.main(["--resume", cli_sweep, "--total-steps", "520"]) == 0
    assert plot_cli.delays_in(cli_sweep) == ["constant:1", "gamma"]
    steps, mean, sem, seeds = plot_cli.curve(cli_sweep, delay="gamma")
    assert seeds == 2 and steps[-1] >= 520
    out = str(tmp_path / "c.png")
    assert plot_cli.main([cli_sweep, "-o", out]) == 0


@pytest.mark.parametrize("args, match", [
    (["--delays", "gamma,gamma"], "delay_sweep: repeated"),
    (["--delays", "gamma,bogus"], "delay_sweep: unknown delay spec"),
])
def test_cli_delay_sweep_bad_input(args, match, tmp_path, capsys):
    from d2ac_jax import train as train_cli

    assert train_cli.main(TINY + args + ["--out", str(tmp_path / "r")]) == 2
    assert match in capsys.readouterr().err


def test_sweep_window_sizes_warmup_and_schedule_alike():
    """The config, the compiled warm-up and the CLI's step counter agree on a sweep's window."""
    from d2ac_jax.train import Schedule

    cfg = TrainConfig(env="counter", algo="d2ac", delay_sweep=("none", "uniform"), episode_length=12, num_envs=2,
                      hidden=(8,), batch_size=4, buffer_size=100, warmup_steps=4)
    assert cfg.window == len(delays.get("uniform").pmf) == 14  # the sweep's largest, not obs_delay's (1)
    state = jax.jit(make_train(cfg).init)(jax.random.PRNGKey(0))
    assert int(state.env_steps) == Schedule.of(cfg).warmup_env_steps == 14 * 2
