"""``obs_norm: true``: running observation statistics, against NumPy and the trainer's own data.

The statistics are checked against NumPy's mean and std of the same observations; the
trainer's against every observation its policy acted on, read back from the replay buffer;
the policy's input by affine invariance (scaling and shifting the observations and their
statistics leaves the actions unchanged, which without normalisation they are not).
"""

import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax import normalization
from d2ac_jax.agents import make_agent
from d2ac_jax.config import AgentConfig, ConfigError, TrainConfig
from d2ac_jax.trainer import make_train


def merged(batches) -> normalization.RunningStats:
    stats = normalization.init(batches[0].shape[-1])
    for b in batches:
        stats = normalization.update(stats, jnp.asarray(b))
    return stats


def test_running_stats_merge_batches_exactly():
    """Batches of 1, 5 and 37 rows (and a [3, 4, D] one) with different means give the mean and
    population std of all of them at once."""
    rng = np.random.default_rng(0)
    batches = [rng.normal(loc, scale, (n, 3)).astype(np.float32)
               for loc, scale, n in ((5.0, 0.1, 1), (-2.0, 3.0, 5), (0.5, 1.0, 37))]
    batches.append(rng.normal(1.0, 2.0, (3, 4, 3)).astype(np.float32))
    stats = merged(batches)
    every = np.concatenate([b.reshape(-1, 3) for b in batches]).astype(np.float64)
    assert float(stats.count) == every.shape[0] == 55
    np.testing.assert_allclose(stats.mean, every.mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(normalization.std(stats), every.std(0), rtol=1e-5)


STEPS, BATCH = 600_000, 32  # 1.92e7 observations: past float32's 2**24 exact integers


def _drifting(t, row, xp):
    """Observations of merge ``t`` (rows ``row``): a drifting height-like dimension (1.25 -> 1.35,
    noise std ~0.014) and a stationary one far from 0 (100, std ~0.29). The noise is a
    multiplicative hash of the index in uint32, so NumPy (``xp=np``) and JAX make the same values."""
    i = t.astype(xp.uint32) * xp.uint32(BATCH) + row.astype(xp.uint32)
    noise = (i * xp.uint32(2654435761) & xp.uint32(0xFFFFFF)).astype(xp.float32) / 2.0**24 - 0.5
    return 1.25 + 0.1 * t.astype(xp.float32) / STEPS + 0.05 * noise, 100.0 + noise


def test_running_stats_stay_exact_over_tens_of_millions_of_small_batches():
    """Merges of 32 observations, 600,000 times (a small layout's long run): the count stays exact
    and the mean and std stay those of float64 NumPy (a float32 mean would freeze: each merge's
    change falls below its rounding), within 1e-3 of the std."""
    def body(stats, t):
        a, b = _drifting(t, jnp.arange(BATCH), jnp)
        return normalization.update(stats, jnp.stack([a, b], axis=-1)), None

    stats, _ = jax.jit(lambda s: jax.lax.scan(body, s, jnp.arange(STEPS)))(normalization.init(2))
    total, sums, squares = 0, np.zeros(2), np.zeros(2)
    for t in np.array_split(np.arange(STEPS), 20):  # in parts, summed in float64
        a, b = _drifting(t[:, None], np.arange(BATCH)[None, :], np)
        x = np.stack([a.ravel(), b.ravel()], axis=-1).astype(np.float64)
        total, sums, squares = total + x.shape[0], sums + x.sum(0), squares + np.square(x).sum(0)
    mean = sums / total
    std = np.sqrt(squares / total - np.square(mean))
    assert int(stats.count) == total == STEPS * BATCH
    np.testing.assert_allclose(stats.mean, mean, atol=1e-3 * std.min())
    np.testing.assert_allclose(normalization.std(stats), std, rtol=1e-3)


def test_normalize_before_any_data_floors_and_clips():
    """No data yet: the identity (up to the clip). A dimension that never moved is centred, not
    divided by ~0; a value far outside the seen ones stops at +/- CLIP."""
    fresh = normalization.init(2)
    x = jnp.asarray([[0.3, -4.0], [20.0, 1.0]])
    np.testing.assert_array_equal(normalization.normalize(fresh, x), np.clip(np.asarray(x), -10, 10))
    stats = merged([np.asarray([[7.0, 0.0], [7.0, 1.0], [7.0, 2.0]], np.float32)])
    out = np.asarray(normalization.normalize(stats, jnp.asarray([[7.0, 1.0], [7.0, 1e4]])))
    np.testing.assert_allclose(out[:, 0], 0.0, atol=1e-6)
    assert out[0, 1] == pytest.approx(0.0, abs=1e-6) and out[1, 1] == normalization.CLIP


def _agent(obs_norm: bool):
    cfg = AgentConfig(algo="d2ac", obs_size=3, action_size=2, hidden=(16, 16), obs_norm=obs_norm)
    agent = make_agent(cfg)
    return agent, agent.init(jax.random.PRNGKey(1), jnp.ones((1,)))


def test_policy_input_is_invariant_to_affine_observations():
    """Observations x and c * x + b, each seen with its own statistics, give the same actions
    under obs_norm, and different ones without it (so the check can fail)."""
    rng = np.random.default_rng(2)
    data = rng.normal(0.0, 1.0, (64, 3)).astype(np.float32)
    obs = data[:5]
    scale, shift = np.asarray([10.0, 0.5, 3.0], np.float32), np.asarray([-4.0, 2.0, 100.0], np.float32)
    moved = lambda x: x * scale + shift  # noqa: E731
    agent, state = _agent(True)
    seen = agent.observe(state, jnp.asarray(data))
    seen_moved = agent.observe(state, jnp.asarray(moved(data)))
    a = agent.act_deterministic(agent.acting_params(seen), jnp.asarray(obs))
    b = agent.act_deterministic(agent.acting_params(seen_moved), jnp.asarray(moved(obs)))
    np.testing.assert_allclose(a, b, atol=2e-5)
    plain, plain_state = _agent(False)
    assert plain.observe(plain_state, jnp.asarray(data)) is plain_state and plain_state.obs_stats is None
    a0 = plain.act_deterministic(plain.acting_params(plain_state), jnp.asarray(obs))
    b0 = plain.act_deterministic(plain.acting_params(plain_state), jnp.asarray(moved(obs)))
    assert float(jnp.max(jnp.abs(a0 - b0))) > 1e-2


@pytest.fixture(scope="module")
def trained():
    cfg = TrainConfig(env="point", algo="d2ac", obs_delay="constant:2", episode_length=10, num_envs=4,
                      hidden=(16, 16), batch_size=16, buffer_size=400, warmup_steps=40, updates_per_step=2,
                      obs_norm=True)
    trainer = make_train(cfg)
    state = jax.jit(trainer.init)(jax.random.key(0))
    return trainer, jax.jit(lambda s: trainer.run(s, 12))(state)


def test_trainer_statistics_are_every_observation_the_policy_acted_on(trained):
    """After the warm-up and 12 iterations the statistics are NumPy's over the observation of
    every vector step after the first (the buffer's ``obs`` of rows 1..T-1) and the current one:
    each step's new observation, resets included, warm-up's too."""
    trainer, (state, _) = trained
    rows = int(state.buffer.count)
    assert rows < state.buffer.capacity  # nothing overwritten: row i is vector step i
    dim = state.env.obs.shape[-1]
    seen = np.concatenate([np.asarray(state.buffer.data["obs"][1:rows]).reshape(-1, dim), np.asarray(state.env.obs)])
    stats = state.agent.obs_stats
    assert float(stats.count) == seen.shape[0] == int(state.env_steps)
    np.testing.assert_allclose(stats.mean, seen.mean(0), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(normalization.std(stats), np.maximum(seen.std(0), normalization.STD_MIN), rtol=1e-4)


def test_obs_norm_is_a_learner_key_and_checked():
    from d2ac_jax.config import LEARNER_KEYS, from_dict

    assert "obs_norm" in LEARNER_KEYS and TrainConfig().obs_norm is False
    with pytest.raises(ConfigError, match="obs_norm: expected bool"):
        from_dict({"obs_norm": "yes"})
    assert dataclasses.replace(TrainConfig(), obs_norm=True).agent(3, 1).obs_norm is True


def test_cli_run_saves_its_statistics(tmp_path):
    """The front door with ``--set obs_norm=true``: it trains, evaluates, and its checkpoint holds
    statistics that counted every env step (warm-up included)."""
    import json

    from d2ac_jax.checkpoint import Checkpointer
    from d2ac_jax.sweep import make_sweep, seed_keys
    from d2ac_jax.train import Schedule, main
    from d2ac_jax import config as config_lib

    out = tmp_path / "run"
    args = ["--env", "point", "--set", "hidden=[16,16]", "--set", "episode_length=20", "--num-envs", "4",
            "--set", "warmup_steps=200", "--eval-every", "400", "--set", "eval_episodes=2", "--set", "batch_size=16",
            "--total-steps", "800", "--seeds", "2", "--set", "obs_norm=true", "--no-tensorboard", "--out", str(out)]
    assert main(args) == 0
    with open(out / "summary.json") as f:
        assert json.load(f)["finished"] is True
    cfg = config_lib.load_yaml(os.path.join(out, "config.yaml"))
    assert cfg.obs_norm is True
    sweep = make_sweep(make_train(cfg), cfg.num_seeds, Schedule.of(cfg).chunk_iterations)
    state, meta = Checkpointer(os.path.join(out, "checkpoints")).restore(
        sweep.abstract_state(seed_keys(cfg.seed, cfg.num_seeds)))
    np.testing.assert_array_equal(state.agent.obs_stats.count, [meta["step"]] * 2)
    assert np.all(np.asarray(normalization.std(jax.tree.map(lambda x: x[0], state.agent.obs_stats))) > 0)
