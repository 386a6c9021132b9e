"""SDR target laws: the arrival law against the delayed env, hindsight's row, dropped windows.

The env side is read through CounterEnv's applied-action channel: the agent
sends ``a_t = t + 1`` (its in-episode step, so 0 means "no action yet"), and
an observation reflects a_t or a newer action iff its channel is >= t + 1.
That is independent of the env's own time stamps, which the learner reads.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax import delays, losses, sdr
from d2ac_jax.agents import make_agent
from d2ac_jax.config import AgentConfig, ConfigError, TrainConfig
from d2ac_jax.envs import make_env
from d2ac_jax.trainer import transition_row

MAX_OBS, MAX_ACT = 13, 6  # rings for every setting below: one compiled program
N, T = 2000, 60


@pytest.fixture(scope="module")
def padded_env():
    env = make_env("counter", obs_delay="uniform", action_delay="gamma", episode_length=10_000, num_envs=N,
                   max_obs_delay=MAX_OBS, max_action_delay=MAX_ACT)

    @jax.jit
    def run(key, obs_pmf, action_pmf):
        s = env.reset(key, obs_pmf, action_pmf)

        def body(s, t):
            s = env.step(s, jnp.full((N, 1), t + 1.0))
            return s, (s.obs[:, 1], s.reward)

        return jax.lax.scan(body, s, jnp.arange(T))[1]

    return env, run


def first_rows(reflected: np.ndarray, window: int) -> np.ndarray:
    """For each start t (with a whole window left) and env: the first k with ``reflected[t + k] >= t + 1``.

    ``reflected`` ``[T, N]``: what the next observation of row j reflects. -1 where none does.
    """
    starts = np.arange(T - window)
    k = np.arange(window)
    hit = reflected[starts[:, None] + k[None, :]] >= (starts + 1)[:, None, None]  # [S, window, N]
    return np.where(hit.any(axis=1), hit.argmax(axis=1), -1)


def sample_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("delays") / "measured.txt"
    path.write_text("\n".join(str(d) for d in [1, 1, 2, 2, 2, 3, 5, 8, 8, 4, 2, 1]) + "\n")
    return f"file:{path}"


@pytest.mark.parametrize("obs_spec,action_spec", [
    ("gamma", "none"), ("uniform", "none"), ("double_gaussian", "none"), ("constant:5", "none"),
    ("file", "none"), ("uniform", "gamma"),
])
def test_arrival_law_matches_the_delayed_env(padded_env, tmp_path_factory, obs_spec, action_spec):
    env, run = padded_env
    if obs_spec == "file":
        obs_spec = sample_file(tmp_path_factory)
    obs_pmf, action_pmf = env.env.padded_pmfs(obs_spec, action_spec)
    applied, reward = (np.asarray(x) for x in run(jax.random.PRNGKey(7), obs_pmf, action_pmf))
    law = delays.arrival(obs_spec, action_spec)
    window = delays.joint(delays.get(obs_spec), delays.get(action_spec)).max_delay + 1
    assert law.max_delay < window
    k = first_rows(applied, window)
    assert np.all(k >= 0)  # within an episode the consequence always arrives inside the window
    empirical = np.bincount(k.reshape(-1), minlength=window) / k.size
    np.testing.assert_allclose(empirical, law.padded(window), atol=0.01)
    if action_spec == "none":
        # The same offsets read off the rewards: inner step n pays n, so a_t's reward (step t + 1)
        # has reached the agent once the shown cumulative reward is (t + 1)(t + 2) / 2.
        shown = np.cumsum(reward, axis=0)
        starts = np.arange(T - window)
        paid = (starts + 1) * (starts + 2) / 2
        hit = shown[starts[:, None] + np.arange(window)] >= paid[:, None, None] - 1e-3
        np.testing.assert_array_equal(hit.argmax(axis=1), k)


def test_arrival_law_by_hand():
    # Constant delays keep their pmf; one-step uniform {1, 2}: P(k > 1) = (1 - 0)(1 - 1/2) = 1/2.
    np.testing.assert_allclose(delays.arrival("constant:5").pmf, delays.constant(5).pmf)
    np.testing.assert_allclose(delays.arrival(delays.from_pmf([0, 0.5, 0.5])).pmf, [0, 0.5, 0.5])
    three = delays.arrival(delays.from_pmf([0, 0.5, 0, 0.5]))  # P(k>1) = .5, P(k>2) = .25
    np.testing.assert_allclose(three.pmf, [0, 0.5, 0.25, 0.25])
    # Means the docs quote, and the obs + action law is the convolution of the two sides.
    assert delays.arrival("uniform").mean == pytest.approx(4.21, abs=0.005)
    assert delays.arrival("double_gaussian").mean == pytest.approx(3.80, abs=0.005)
    both = delays.arrival("uniform", "gamma")
    np.testing.assert_allclose(both.pmf, np.convolve(delays.arrival("gamma").pmf, delays.arrival("uniform").pmf),
                               atol=1e-12)


@pytest.fixture(scope="module")
def episode_rows():
    """Rows of a counter env with short episodes (truncation at 9) under uniform + gamma delays."""
    n, steps = 256, 80
    env = make_env("counter", obs_delay="uniform", action_delay="gamma", episode_length=9, num_envs=n)

    @jax.jit
    def run(key):
        s = env.reset(key)

        def body(s, _):
            action = (s.info["steps"] + 1).astype(jnp.float32)[:, None]  # a_t = in-episode step + 1
            nxt = env.step(s, action)
            row = transition_row(s, action, nxt, action_lag=True)
            return nxt, {**row, "step": s.info["steps"]}

        return jax.lax.scan(body, s, None, length=steps)[1]

    rows = jax.tree.map(np.asarray, run(jax.random.PRNGKey(3)))
    return rows, env.env.total_delay.max_delay + 1


def test_hindsight_picks_exactly_the_true_row(episode_rows):
    rows, window = episode_rows
    steps = rows["reward"].shape[0]
    starts = np.arange(steps - window)
    idx = starts[:, None] + np.arange(window)  # [S, window]
    lag = rows["action_lag"][idx]  # [S, window, N]
    ends = rows["episode_end"][idx]
    mass = jax.vmap(jax.vmap(sdr.hindsight_mass, in_axes=1, out_axes=1), in_axes=0)(jnp.asarray(lag))
    weights, arrived = jax.vmap(jax.vmap(sdr.mixture_weights, in_axes=(1, 1)))(jnp.asarray(ends), mass)
    weights, arrived = np.asarray(weights), np.asarray(arrived)  # [S, N, window], [S, N]

    # Independent truth: the first row of the window, inside the episode, whose next observation
    # shows an applied action >= a_t.
    a_t = rows["action"][starts, :, 0]  # [S, N]
    shows = rows["next_obs"][idx][..., 1] >= a_t[:, None, :] - 0.5
    alive = np.cumprod(np.concatenate([np.ones_like(ends[:, :1]), 1 - ends[:, :-1]], axis=1), axis=1) > 0
    hit = shows & alive
    found = hit.any(axis=1)
    assert 0.05 < 1 - found.mean() < 0.9  # both kinds occur: actions that took effect and ones that never did
    np.testing.assert_array_equal(arrived > 0, found)
    true_k = hit.argmax(axis=1)
    got_k = weights.argmax(axis=-1)
    np.testing.assert_array_equal(got_k[found], true_k[found])
    np.testing.assert_allclose(weights.max(axis=-1)[found], 1.0)  # one-hot
    np.testing.assert_array_equal(got_k[~found], 0)  # fallback on k = 0


def test_hindsight_under_constant_delay_is_the_delay():
    # Constant obs delay d: row t + k's next observation was produced at t + k + 1 - d, reflecting a_{t+k-d}.
    lag = jnp.full((6,), 3, jnp.int32)
    np.testing.assert_array_equal(sdr.hindsight_mass(lag), np.eye(6)[3])
    np.testing.assert_array_equal(sdr.hindsight_mass(jnp.zeros((1,), jnp.int32)), [1.0])  # no delay: k = 0
    np.testing.assert_array_equal(sdr.hindsight_mass(jnp.full((3,), 9, jnp.int32)), [0, 0, 0])


OBS, ACT, W = 3, 2, 4
M = 3  # in-flight slots: the default input (sdr_input: in_flight)


@pytest.fixture(scope="module")
def hindsight_step():
    """The default target and input on a small learner: a critic step vmapped over one-window batches."""
    config = AgentConfig(obs_size=OBS, action_size=ACT, algo="d2ac", hidden=(8,), sdr_law="hindsight",
                         sdr_input="in_flight", history_size=M, actor_history=M, critic_history=M)
    agent = make_agent(config)
    state = agent.init(jax.random.PRNGKey(0), jnp.full((W,), 1.0 / W))
    return config, state, jax.jit(jax.vmap(agent.critic_step, in_axes=(None, 0, None)))


def hindsight_windows(rng, n):
    """``n`` one-window batches ``[n, 1, W, ...]`` with random arrival rows, ends and terminals, and
    each window's row in NumPy: the first k with ``action_lag[k] <= k`` inside the episode, else 0."""
    lag = rng.integers(0, W + 1, (n, W))
    ends = (rng.random((n, W)) < 0.2).astype(np.float64)
    terminal = ends * (rng.random((n, W)) < 0.5)
    f = lambda x, dtype=jnp.float32: jnp.asarray(x, dtype)[:, None]  # noqa: E731
    batch = {"obs": f(rng.normal(size=(n, W, OBS))), "action": f(rng.uniform(-1, 1, (n, W, ACT))),
             "reward": f(rng.normal(size=(n, W))), "terminal": f(terminal), "episode_end": f(ends),
             "next_obs": f(rng.normal(size=(n, W, OBS))), "history": f(rng.uniform(-1, 1, (n, W, M, ACT))),
             "in_flight": f(rng.integers(0, M + 1, (n, W)), jnp.int32), "action_lag": f(lag, jnp.int32)}
    alive = np.cumprod(np.concatenate([np.ones((n, 1)), 1 - ends[:, :-1]], axis=1), axis=1) > 0
    hit = (lag <= np.arange(W)) & alive
    return batch, np.where(hit.any(axis=1), hit.argmax(axis=1), 0), terminal


def test_hindsight_target_is_its_rows_one_step_target(hindsight_step):
    """With a target critic of constant return V (and no entropy term), each window's target is
    r_j + gamma^max(j,1) (1 - terminal_j) V at its hindsight row j (0 where a_t never arrived)."""
    config, state, step = hindsight_step
    value = -3.0
    critic = jax.tree.map(jnp.zeros_like, state.target_critic_params)
    last = critic["params"]["critics"]["MLP_0"]["Dense_1"]
    last["bias"] = last["bias"].at[:, 0].set(value).at[:, 1].set(-100.0)  # std = softplus(-100) + 1e-6
    state = state.replace(target_critic_params=critic, log_alpha=jnp.float32(-60.0))
    rng = np.random.default_rng(7)
    n = 256
    batch, row, terminal = hindsight_windows(rng, n)
    assert len(set(row)) == W  # every row of the window is some window's
    i = np.arange(n)
    reward = np.asarray(batch["reward"])[:, 0]
    want = reward[i, row] + config.gamma ** np.maximum(row, 1) * (1 - terminal[i, row]) * value
    np.testing.assert_allclose(step(state, batch, jax.random.PRNGKey(1))[1]["target_mean"], want,
                               rtol=1e-5, atol=1e-4)


def test_hindsight_target_reads_its_rows_next_inputs_alone(hindsight_step):
    """The target's bootstrap reads the next observation, action, history and in-flight count of
    its own row: changing them on any other row leaves every target as it was, bit for bit."""
    _, state, step = hindsight_step
    rng = np.random.default_rng(8)
    n = 64
    batch, row, terminal = hindsight_windows(rng, n)
    bootstraps = terminal[np.arange(n), row] == 0
    key = jax.random.PRNGKey(2)
    base = np.asarray(step(state, batch, key)[1]["target_mean"])
    own = np.arange(W) == row[:, None]  # [n, W]
    for name in ("next_obs", "action", "history", "action_lag"):
        x = np.asarray(batch[name])
        shape = (n, 1, W) + (1,) * (x.ndim - 3)
        for mask, moved in ((~own, False), (own, True)):
            if name == "action_lag":  # a lag that keeps each row's hit: its in-flight count changes alone
                keep_hit = np.where(x <= np.arange(W), np.maximum(x - 1, 0), x + 1)
                changed = np.where(mask.reshape(shape), keep_hit, x)
            else:
                changed = x + mask.reshape(shape) * rng.normal(size=x.shape).astype(x.dtype)
            got = np.asarray(step(state, {**batch, name: jnp.asarray(changed)}, key)[1]["target_mean"])
            if moved:  # (an action or history slot the in-flight mask zeroes changes nothing)
                differs = np.abs(got - base) > 1e-6
                assert np.all(differs == bootstraps) if name == "next_obs" else differs.any(), name
            else:
                np.testing.assert_array_equal(got, base, err_msg=name)


@pytest.fixture(scope="module")
def critic_steps():
    def build(unapplied):
        config = AgentConfig(obs_size=OBS, action_size=ACT, algo="d2ac", hidden=(8,), sdr_unapplied=unapplied,
                             sdr_law="send")
        agent = make_agent(config)
        state = agent.init(jax.random.PRNGKey(0), jnp.asarray([0.0, 0.0, 0.5, 0.5]))
        return state, jax.jit(agent.critic_step)

    return {u: build(u) for u in ("fallback", "drop")}


def window_batch(rng, b, ends):
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return {"obs": f(rng.normal(size=(b, W, OBS))), "action": f(rng.uniform(-1, 1, (b, W, ACT))),
            "reward": f(rng.normal(size=(b, W))), "terminal": f(ends * (rng.random((b, W)) < 0.5)),
            "episode_end": f(ends), "next_obs": f(rng.normal(size=(b, W, OBS)))}


def test_drop_leaves_unapplied_windows_out_of_the_loss(critic_steps):
    rng = np.random.default_rng(5)
    b = 64
    ends = (rng.random((b, W)) < 0.3).astype(np.float64)
    batch = window_batch(rng, b, ends)
    # The pmf has mass on k = 2, 3 only: a window is unapplied iff its episode ends at k = 0 or 1.
    unapplied = (ends[:, 0] > 0) | (ends[:, 1] > 0)
    assert 0 < unapplied.sum() < b
    # Whatever the unapplied windows hold, dropping them leaves the update as it was; the fallback
    # trains on their k = 0 target, so there it changes.
    garbled = {**batch, "reward": jnp.where(jnp.asarray(unapplied)[:, None], batch["reward"] + 100.0,
                                            batch["reward"])}
    key = jax.random.PRNGKey(1)
    for mode, same in (("drop", True), ("fallback", False)):
        state, step = critic_steps[mode]
        s1, m1 = step(state, batch, key)
        s2, _ = step(state, garbled, key)
        assert float(m1["unapplied"]) == pytest.approx(unapplied.mean())
        leaves = zip(jax.tree.leaves(s1.critic_params), jax.tree.leaves(s2.critic_params))
        assert all(np.array_equal(x, y) for x, y in leaves) == same, mode
    # The masked mean is the mean over the kept windows.
    mean, std = jnp.asarray(rng.normal(size=b)), jnp.asarray(rng.uniform(0.5, 2, b))
    target = jnp.asarray(rng.normal(size=b))
    keep = ~unapplied
    masked = losses.dsac_critic_loss(mean, std, target, target, 0.1, jnp.asarray(keep, jnp.float32))
    alone = losses.dsac_critic_loss(mean[keep], std[keep], target[keep], target[keep], 0.1)
    assert float(masked) == pytest.approx(float(alone), rel=1e-6)


def test_config_laws():
    cfg = TrainConfig(env="counter", obs_delay="uniform", sdr_law="arrival", num_envs=4,
                      buffer_size=1000, batch_size=8, warmup_steps=20)
    np.testing.assert_allclose(cfg.target_pmf, delays.arrival("uniform").padded(cfg.window))
    assert cfg.replace(sdr_law="send").target_pmf.tolist() == delays.get("uniform").pmf.tolist()
    assert cfg.replace(sdr_law="hindsight").window == cfg.window == 14
    for key, bad in (("sdr_law", "arrived"), ("sdr_unapplied", "skip")):
        with pytest.raises(ConfigError, match=key):
            cfg.replace(**{key: bad})
    for algo in ("sac", "dsac", "sac_aug", "bpql"):  # no SDR target to change
        assert cfg.replace(algo=algo, sdr_law="send").algo == algo  # as their config.yaml files record it
        for key, value in (("sdr_law", "arrival"), ("sdr_unapplied", "drop")):
            with pytest.raises(ConfigError, match=f"{algo} has no SDR target"):
                cfg.replace(**{"algo": algo, "sdr_law": "send", key: value})
