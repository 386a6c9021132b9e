"""The actor-critic learner and what the trainer stores for it."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.wrappers.training import EpisodeWrapper

from d2ac_jax import delays
from d2ac_jax.agents import make_agent, make_update
from d2ac_jax.config import PAPER_SDR, AgentConfig, TrainConfig
from d2ac_jax.envs import CounterEnv, DelayedEnv, TrainingEnv
from d2ac_jax.trainer import make_train

HIDDEN = (32, 32)
OBS, ACT = 4, 2
ALGOS = ("d2ac", "dsac", "sac", "sac_sdr")
N_UPDATES = 4


# --------------------------------------------------------------------------------------------
# What the trainer writes into the buffer


@functools.cache
def warm_buffer(obs_delay: str, terminate_at: int | None):
    """The buffer after ``make_train(...).init``: 30 warm-up vector steps on a counter env, 2 envs."""
    config = TrainConfig(env="counter", algo="sac", obs_delay=obs_delay, episode_length=5, num_envs=2,
                         buffer_size=2 * 40, batch_size=8, warmup_steps=2 * 30, hidden=HIDDEN)
    env = None
    if terminate_at is not None:
        inner = EpisodeWrapper(CounterEnv(terminate_at=terminate_at), episode_length=5, action_repeat=1)
        env = TrainingEnv(DelayedEnv(inner, obs_delay=obs_delay), config.num_envs)
    trainer = make_train(config, env)
    state = jax.jit(trainer.init)(jax.random.key(0))
    assert int(state.buffer.count) == config.warmup_iterations == 30
    assert int(state.env_steps) == 30 * 2
    return {k: np.asarray(v[:30]) for k, v in state.buffer.data.items()}  # rows in write order


def expected_counter_episode(episode_steps: int, delay: int):
    """Counter env: (next_obs counter, reward) of each agent step of one episode.

    The env's n-th step shows counter n and rewards n; under a constant observation
    delay the agent sees counter max(0, t + 1 - delay) at its step t, and its reward is
    the increase of the cumulative reward of what it sees. The episode ends once the last
    observation (counter ``episode_steps``) arrives.
    """
    seen = [min(max(0, t + 1 - delay), episode_steps) for t in range(episode_steps + delay)]
    cum = [n * (n + 1) / 2 for n in seen]
    rewards = np.diff([0.0] + cum)
    return np.array(seen, np.float32), rewards


def test_buffer_rows_at_truncation():
    delay = 2
    data = warm_buffer(f"constant:{delay}", None)
    length = 5 + delay
    seen, rewards = expected_counter_episode(5, delay)
    for e in range(2):
        n_rows = 30 // length * length
        next_counter = data["next_obs"][:n_rows, e, 0].reshape(-1, length)
        # the stored next_obs of the last step is the episode's last observation (counter 5),
        # not the reset one (counter 0)
        np.testing.assert_array_equal(next_counter, np.broadcast_to(seen, next_counter.shape))
        np.testing.assert_allclose(data["reward"][:n_rows, e].reshape(-1, length),
                                   np.broadcast_to(rewards, next_counter.shape))
        # obs of a row is the previous row's next_obs, except after an episode end: the reset obs
        obs = data["obs"][:, e, 0]
        ends = data["episode_end"][:, e]
        expected_obs = np.where(np.concatenate([[1.0], ends[:-1]]) > 0, 0.0, np.concatenate([[0.0],
                                data["next_obs"][:-1, e, 0]]))
        np.testing.assert_array_equal(obs, expected_obs)
        # time limit: an episode end but not a terminal
        want_end = (np.arange(30) % length == length - 1).astype(np.float32)
        np.testing.assert_array_equal(ends, want_end)
        np.testing.assert_array_equal(data["terminal"][:, e], 0.0)


def test_buffer_rows_at_termination():
    data = warm_buffer("none", 3)  # terminates at inner step 3, before the time limit of 5
    seen, rewards = expected_counter_episode(3, 0)
    length = 3
    for e in range(2):
        np.testing.assert_array_equal(data["next_obs"][:, e, 0].reshape(-1, length),
                                      np.broadcast_to(seen, (10, length)))
        np.testing.assert_allclose(data["reward"][:, e].reshape(-1, length), np.broadcast_to(rewards, (10, length)))
        np.testing.assert_array_equal(data["obs"][:, e, 0].reshape(-1, length),
                                      np.broadcast_to([0, 1, 2], (10, length)))  # reset obs after each end
        want_end = (np.arange(30) % length == length - 1).astype(np.float32)
        np.testing.assert_array_equal(data["episode_end"][:, e], want_end)
        np.testing.assert_array_equal(data["terminal"][:, e], want_end)  # a real termination
    # without delays the env applied (and shows) the very action stored with the row
    np.testing.assert_allclose(data["next_obs"][:, :, 1], data["action"][:, :, 0], rtol=1e-6)


def test_training_episode_metrics_on_the_counter_env():
    """Counter env, episodes of 5 steps seen 2 steps late: every episode lasts 7 agent steps and
    returns 1 + ... + 5 = 15 whatever the actions, including those begun in the warm-up."""
    delay, steps = 2, 5
    config = TrainConfig(env="counter", algo="sac", obs_delay=f"constant:{delay}", episode_length=steps,
                         num_envs=2, buffer_size=2 * 40, batch_size=8, warmup_steps=2 * 30, hidden=HIDDEN,
                         updates_per_step=1)
    trainer = make_train(config)
    state = jax.jit(trainer.init)(jax.random.key(0))
    warm = int(state.env_steps) // config.num_envs
    chunk = 20
    _, metrics = jax.jit(trainer.run, static_argnums=1)(state, chunk)
    length = steps + delay
    ends = sum((t + 1) % length == 0 for t in range(warm, warm + chunk)) * config.num_envs
    assert ends > 0
    assert float(metrics["episodes"]) == ends
    assert float(metrics["episode_return"]) == pytest.approx(steps * (steps + 1) / 2)
    assert float(metrics["episode_length"]) == length


# --------------------------------------------------------------------------------------------
# Critic targets with a known target critic


def agent_config(algo, **kw):
    """The learner with the paper's SDR target (the pmf mixture these tests compute by hand)."""
    return AgentConfig(obs_size=OBS, action_size=ACT, algo=algo, hidden=HIDDEN, **{**PAPER_SDR, **kw})


@functools.cache
def critic_setup(algo: str, window: int):
    config = agent_config(algo)
    agent = make_agent(config)
    state = jax.jit(agent.init)(jax.random.key(1), jnp.full((window,), 1.0 / window))
    # vmapped over independent one-sample batches, so every case reports its own target
    step = jax.jit(jax.vmap(agent.critic_step, in_axes=(None, 0, None)))
    return config, agent, state, step


def known_critic(params, algo, value, std=None):
    """A critic whose return is ``value`` everywhere (the 2nd SAC critic is higher).

    A distributional one returns N(``value``, ``std``); std ~ 0 (1e-6) when not given.
    """
    params = jax.tree.map(jnp.zeros_like, params)
    mlp = params["params"]["critics"]["MLP_0"]
    last = f"Dense_{len(HIDDEN)}"
    bias = mlp[last]["bias"]  # [num_critics, outputs]
    if algo in ("d2ac", "dsac"):
        raw = -100.0 if std is None else np.log(np.expm1(std - 1e-6))  # std = softplus(raw) + 1e-6
        bias = bias.at[:, 0].set(value).at[:, 1].set(raw)
    else:
        bias = bias.at[0, 0].set(value).at[1, 0].set(value + 2.0)  # clipped double-Q takes the min
    mlp[last]["bias"] = bias
    return params


def one_sample_batches(rewards, terminals, ends, rng):
    n, w = rewards.shape
    f = lambda x: jnp.asarray(x, jnp.float32)[:, None]  # noqa: E731  [cases, batch=1, window, ...]
    return {"obs": f(rng.normal(size=(n, w, OBS))), "action": f(rng.uniform(-1, 1, (n, w, ACT))),
            "reward": f(rewards), "terminal": f(terminals), "episode_end": f(ends),
            "next_obs": f(rng.normal(size=(n, w, OBS)))}


def reference_mixture(r, term, end, v, pmf, gamma):
    """``(weights, step targets)`` of one window, by a plain loop (next value ``v`` everywhere)."""
    w, y = [], []
    alive = 1.0
    for k in range(len(r)):
        w.append(pmf[k] * alive)
        y.append(r[k] + gamma ** max(k, 1) * (1 - term[k]) * v)
        alive *= 1 - end[k]
    w = np.array(w)
    w = w / w.sum() if w.sum() > 0 else np.eye(len(r))[0]
    return w, np.array(y)


def reference_target(r, term, end, v, pmf, gamma):
    w, y = reference_mixture(r, term, end, v, pmf, gamma)
    return float(np.dot(w, y))


@pytest.mark.parametrize("algo,window", [("sac", 1), ("d2ac", 4)])
def test_one_step_target_truncation_bootstraps_termination_does_not(algo, window):
    """pmf = [1, 0, ...]: the ordinary one-step target, whatever the rest of the window holds."""
    config, _, state, step = critic_setup(algo, window)
    value, gamma = 5.0, config.gamma
    state = state.replace(target_critic_params=known_critic(state.target_critic_params, algo, value),
                          log_alpha=jnp.float32(-60.0),  # alpha ~ 1e-26: no entropy term
                          pmf=jnp.zeros(window).at[0].set(1.0))
    rng = np.random.default_rng(0)
    rewards = rng.normal(size=(4, window))
    rewards[:, 0] = [1.0, 1.0, 1.0, -2.0]
    terminal = (rng.random((4, window)) < 0.5).astype(np.float64)
    ends = np.maximum(terminal, rng.random((4, window)) < 0.5)
    # step 0: running, truncated, terminated, terminated
    terminal[:, 0] = [0.0, 0.0, 1.0, 1.0]
    ends[:, 0] = [0.0, 1.0, 1.0, 1.0]
    _, metrics = step(state, one_sample_batches(rewards, terminal, ends, rng), jax.random.key(2))
    np.testing.assert_allclose(metrics["target_mean"], [1 + gamma * value, 1 + gamma * value, 1.0, -2.0],
                               rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("algo", ["d2ac", "sac_sdr"])
def test_sdr_target_through_critic_step(algo):
    window = 4  # the same compiled critic step as the one-step d2ac case
    config, _, state, step = critic_setup(algo, window)
    rng = np.random.default_rng(3)
    value, gamma = -3.0, config.gamma
    pmf = np.array([0.0, 0.2, 0.3, 0.5], np.float32)
    state = state.replace(target_critic_params=known_critic(state.target_critic_params, algo, value),
                          log_alpha=jnp.float32(-60.0), pmf=jnp.asarray(pmf))
    n = 48
    rewards = rng.normal(size=(n, window))
    terminal = (rng.random((n, window)) < 0.2).astype(np.float64)
    ends = np.maximum(terminal, rng.random((n, window)) < 0.2)
    # hand cases: truncation vs termination at k = 1, and an end at k = 0 with no mass there
    terminal[:4], ends[:4] = 0, 0
    ends[1, 1] = 1
    ends[2, 1] = terminal[2, 1] = 1
    ends[3, 0] = 1
    _, metrics = step(state, one_sample_batches(rewards, terminal, ends, rng), jax.random.key(4))
    want = [reference_target(rewards[i], terminal[i], ends[i], value, pmf, gamma) for i in range(n)]
    np.testing.assert_allclose(metrics["target_mean"], want, rtol=1e-5, atol=1e-4)
    r = rewards
    hand = [
        sum(p * (r[0, k] + gamma ** max(k, 1) * value) for k, p in enumerate(pmf)),
        (0.2 * (r[1, 1] + gamma * value)) / 0.2,  # truncated at k=1: bootstraps, later steps dropped
        r[2, 1],  # terminated at k=1: no bootstrap
        r[3, 0] + gamma * value,  # nothing valid with mass: step 0
    ]
    np.testing.assert_allclose(np.asarray(metrics["target_mean"])[:4], hand, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("algo", ["d2ac", "sac"])
def test_target_uses_target_critic_and_the_specified_policy(algo):
    """d2ac (DSAC) takes next actions from the target policy, SAC from the live one; both use the target critic."""
    window = 4 if algo == "d2ac" else 1  # reuses the compiled steps above
    config, _, state, step = critic_setup(algo, window)
    rng = np.random.default_rng(5)
    batch = one_sample_batches(rng.normal(size=(3, window)), np.zeros((3, window)), np.zeros((3, window)), rng)
    state = state.replace(log_alpha=jnp.float32(0.0))
    key = jax.random.key(6)

    def target(s):
        return np.asarray(step(s, batch, key)[1]["target_mean"])

    def perturbed(params, seed):
        noise = np.random.default_rng(seed)
        return jax.tree.map(lambda x: jnp.asarray(x + 0.5 * noise.normal(size=x.shape), x.dtype), params)

    base = target(state)
    live_policy = target(state.replace(policy_params=perturbed(state.policy_params, 7)))
    target_policy = target(state.replace(target_policy_params=perturbed(state.target_policy_params, 8)))
    live_critic = target(state.replace(critic_params=perturbed(state.critic_params, 9)))
    target_critic = target(state.replace(target_critic_params=perturbed(state.target_critic_params, 10)))
    np.testing.assert_array_equal(live_critic, base)
    assert np.all(np.abs(target_critic - base) > 1e-6)
    if config.spec.target_policy:
        np.testing.assert_array_equal(live_policy, base)
        assert np.all(np.abs(target_policy - base) > 1e-6)
    else:
        np.testing.assert_array_equal(target_policy, base)
        assert np.all(np.abs(live_policy - base) > 1e-6)


def test_target_reads_next_obs_of_valid_steps_only():
    """The target comes from next_obs (not obs/action) and ignores steps past an episode end."""
    window = 4
    _, _, state, step = critic_setup("d2ac", window)  # pmf 1/4 each
    rng = np.random.default_rng(11)
    ends = np.zeros((3, window))
    ends[:, 1] = 1  # truncation at k = 1: steps 2, 3 are of the next episode
    batch = one_sample_batches(rng.normal(size=(3, window)), np.zeros((3, window)), ends, rng)
    key = jax.random.key(12)

    def target(**changes):
        b = dict(batch)
        for name, (ks, scale) in changes.items():
            x = np.array(b[name])
            x[:, :, ks] += scale * rng.normal(size=x[:, :, ks].shape)
            b[name] = jnp.asarray(x)
        return np.asarray(step(state, b, key)[1]["target_mean"])

    base = target()
    np.testing.assert_array_equal(target(obs=([0, 1, 2, 3], 1.0), action=([0, 1, 2, 3], 0.5)), base)
    np.testing.assert_array_equal(target(next_obs=([2, 3], 1.0)), base)
    assert np.all(np.abs(target(next_obs=([1], 1.0)) - base) > 1e-6)
    assert np.all(np.abs(target(next_obs=([0], 1.0)) - base) > 1e-6)


def clipped_normal_std(c):
    """Standard deviation of clip(N(0, 1), -c, c), by quadrature."""
    x = np.linspace(-c, c, 200_001)
    pdf = np.exp(-x ** 2 / 2) / np.sqrt(2 * np.pi)
    inside = np.sum((x[1:] ** 2 * pdf[1:] + x[:-1] ** 2 * pdf[:-1]) / 2 * np.diff(x))
    tail = 1 - np.sum((pdf[1:] + pdf[:-1]) / 2 * np.diff(x))
    return np.sqrt(inside + c ** 2 * tail)


def test_distributional_target_samples_the_target_critic_return():
    """D2AC's target draws Z' ~ N(mu', s') clipped at target_noise_clip: y = r + gamma Z' (alpha ~ 0)."""
    window = 4
    config, agent, state, _ = critic_setup("d2ac", window)
    mu, s, gamma, clip = 5.0, 2.0, config.gamma, config.target_noise_clip
    state = state.replace(target_critic_params=known_critic(state.target_critic_params, "d2ac", mu, s),
                          log_alpha=jnp.float32(-60.0), pmf=jnp.eye(window)[0])
    n = 4000
    rng = np.random.default_rng(21)
    batch = one_sample_batches(np.zeros((n, window)), np.zeros((n, window)), np.zeros((n, window)), rng)
    step = jax.jit(jax.vmap(agent.critic_step, in_axes=(None, 0, 0)))  # a key per case: independent draws
    y = np.asarray(step(state, batch, jax.random.split(jax.random.key(22), n))[1]["target_mean"], np.float64)
    want_std = gamma * s * clipped_normal_std(clip)
    assert abs(y.mean() - gamma * mu) < 4 * want_std / np.sqrt(n)
    assert y.std() == pytest.approx(want_std, rel=0.05)
    assert np.max(np.abs(y - gamma * mu)) <= gamma * clip * s + 1e-4
    assert np.max(np.abs(y - gamma * mu)) > gamma * 2.5 * s  # the clip is at 3 std, not tighter


@functools.cache
def bounded_loss_setup(td_bound, stabiliser, window):
    agent = make_agent(agent_config("d2ac", td_bound=td_bound, loss_stabiliser=stabiliser))
    state = jax.jit(agent.init)(jax.random.key(1), jnp.full((window,), 1.0 / window))
    return agent, state, jax.jit(jax.vmap(agent.critic_step, in_axes=(None, 0, None)))


def test_distributional_critic_loss_clips_each_step_then_mixes():
    """critic_loss vs the DSAC-v1 bounded loss in NumPy, with a non-default td_bound and stabiliser."""
    window, b, c = 4, 0.5, 0.3
    agent, state, step = bounded_loss_setup(b, c, window)
    gamma = agent_config("d2ac").gamma
    value, mu, s = -3.0, 1.0, 1.5  # the target critic's return; the live critic's N(mu, s)
    pmf = np.array([0.1, 0.2, 0.3, 0.4], np.float32)
    state = state.replace(target_critic_params=known_critic(state.target_critic_params, "d2ac", value),
                          critic_params=known_critic(state.critic_params, "d2ac", mu, s),
                          log_alpha=jnp.float32(-60.0), pmf=jnp.asarray(pmf))
    rng = np.random.default_rng(23)
    n = 32
    rewards = rng.normal(size=(n, window)) * 2
    terminal = (rng.random((n, window)) < 0.2).astype(np.float64)
    ends = np.maximum(terminal, rng.random((n, window)) < 0.2)
    batch = one_sample_batches(rewards, terminal, ends, rng)
    _, metrics = step(state, batch, jax.random.key(24))
    want = []
    for i in range(n):
        w, y = reference_mixture(rewards[i], terminal[i], ends[i], value, pmf, gamma)
        target = w @ y
        bounded = w @ (mu + np.clip(y - mu, -b, b))
        want.append(-(target - mu) / (s ** 2 + c) * mu - ((mu - bounded) ** 2 - s ** 2) / (s ** 3 + c) * s)
    np.testing.assert_allclose(metrics["critic_loss"], want, rtol=1e-4, atol=1e-4)
    # The bound matters on these cases: the default td_bound gives another loss.
    default_bound_step = bounded_loss_setup(1.0, c, window)[2]
    other = np.asarray(default_bound_step(state, batch, jax.random.key(24))[1]["critic_loss"])
    assert np.max(np.abs(other - np.array(want))) > 1e-3


@pytest.mark.parametrize("algo", ["d2ac", "sac_sdr"])
def test_sdr_window_padded_for_a_sweep_changes_nothing(algo):
    """A pmf zero-padded to a sweep's common window: targets and loss as with the short window,
    whatever the padded rows hold."""
    short, long = critic_setup(algo, 2), critic_setup(algo, 4)
    value = -3.0
    rng = np.random.default_rng(25)
    n = 16
    rewards = rng.normal(size=(n, 4))
    terminal = (rng.random((n, 4)) < 0.2).astype(np.float64)
    ends = np.maximum(terminal, rng.random((n, 4)) < 0.3)
    rewards[:, 2:] = 1e3 * rng.normal(size=(n, 2))  # padded rows: garbage
    batch = one_sample_batches(rewards, terminal, ends, rng)
    out = {}
    for name, (config, _, state, step), pmf in (("short", short, [0.3, 0.7]), ("long", long, [0.3, 0.7, 0.0, 0.0])):
        w = len(pmf)
        state = state.replace(target_critic_params=known_critic(short[2].target_critic_params, algo, value),
                              critic_params=short[2].critic_params, log_alpha=jnp.float32(-60.0),
                              pmf=jnp.asarray(pmf, jnp.float32))
        _, metrics = step(state, jax.tree.map(lambda x: x[:, :, :w], batch), jax.random.key(26))
        out[name] = {k: np.asarray(metrics[k]) for k in ("target_mean", "critic_loss")}
    want = [reference_target(rewards[i, :2], terminal[i, :2], ends[i, :2], value, np.array([0.3, 0.7]), short[0].gamma)
            for i in range(n)]
    np.testing.assert_allclose(out["short"]["target_mean"], want, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(out["long"]["target_mean"], out["short"]["target_mean"], rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(out["long"]["critic_loss"], out["short"]["critic_loss"], rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("algo,window", [pytest.param("d2ac", 4, marks=pytest.mark.slow), ("sac", 1), ("bpql", 3)])
def test_bfloat16_target_pass_rounds_the_same_targets(algo, window):
    """target_dtype=bfloat16: same parameters, targets within bf16 rounding of float32's, not equal to them."""
    rng = np.random.default_rng(13)
    n = 8
    batch = one_sample_batches(rng.normal(size=(n, window)), np.zeros((n, window)), np.zeros((n, window)), rng)
    history = {"history_size": window - 1, "actor_history": window - 1} if algo == "bpql" else {}
    if history:
        batch["history"] = jnp.asarray(rng.uniform(-1, 1, (n, 1, window, window - 1, ACT)), jnp.float32)
    targets = {}
    for dtype in ("float32", "bfloat16"):
        agent = make_agent(agent_config(algo, target_dtype=dtype, **history))
        pmf = jnp.eye(window)[-1] if algo == "bpql" else jnp.full((window,), 1.0 / window)  # bpql: d = window - 1
        state = jax.jit(agent.init)(jax.random.key(1), pmf)
        # Larger weights than the init's, so that targets are O(1-10) and rounding shows.
        state = state.replace(target_critic_params=jax.tree.map(lambda x: 3.0 * x, state.target_critic_params))
        step = jax.jit(jax.vmap(agent.critic_step, in_axes=(None, 0, None)))
        new_state, metrics = step(state, batch, jax.random.key(14))
        assert all(x.dtype == jnp.float32 for x in jax.tree.leaves(new_state.critic_params))
        targets[dtype] = state, np.asarray(metrics["target_mean"])
    (state32, f32), (state16, bf16) = targets["float32"], targets["bfloat16"]
    assert jax.tree.structure(state32) == jax.tree.structure(state16)  # the same parameters, float32
    assert bf16.dtype == np.float32 and np.all(np.isfinite(bf16))
    scale = np.max(np.abs(f32))
    assert scale > 0.1
    # bf16 keeps 8 significant bits; through 3-4 layers the error stays at a few of them.
    np.testing.assert_allclose(bf16, f32, atol=0.05 * scale)
    assert np.max(np.abs(bf16 - f32)) > 0  # the knob does change the computation


def test_target_dtype_is_checked():
    with pytest.raises(ValueError, match="target_dtype"):
        agent_config("d2ac", target_dtype="float16")


def test_window_must_match_pmf():
    _, agent, state, _ = critic_setup("d2ac", 4)
    rng = np.random.default_rng(0)
    batch = jax.tree.map(lambda x: x[0], one_sample_batches(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), rng))
    with pytest.raises(ValueError, match="window"):
        jax.eval_shape(agent.critic_step, state, batch, jax.random.key(0))


# --------------------------------------------------------------------------------------------
# update: vmapped over seeds, policy delay, Polyak targets


def window_of(algo):
    return len(delays.get("gamma").pmf) if agent_config(algo).spec.sdr else 1


@functools.cache
def run_updates(algo: str):
    """``N_UPDATES`` updates of 2 seeds under one jit(vmap(update)); returns states before/after each."""
    config = agent_config(algo)
    agent = make_agent(config)
    window = window_of(algo)
    pmf = jnp.asarray(delays.get("gamma").pmf if window > 1 else [1.0], jnp.float32)
    rng = np.random.default_rng(0)
    b = 32
    terminal = rng.random((b, window)) < 0.1
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    batch = {"obs": f(rng.normal(size=(b, window, OBS))), "action": f(rng.uniform(-1, 1, (b, window, ACT))),
             "reward": f(rng.normal(size=(b, window))), "terminal": f(terminal),
             "episode_end": f(terminal | (rng.random((b, window)) < 0.1)),
             "next_obs": f(rng.normal(size=(b, window, OBS)))}
    seeds = jax.random.split(jax.random.key(42), 2)
    states = [jax.jit(jax.vmap(agent.init, in_axes=(0, None)))(seeds, pmf)]
    update = jax.jit(jax.vmap(make_update(config), in_axes=(0, None, 0)))
    metrics = []
    for i in range(N_UPDATES):
        s, m = update(states[-1], batch, jax.random.split(jax.random.key(i), 2))
        states.append(s)
        metrics.append(jax.tree.map(np.asarray, m))
    return config, states, metrics


def leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def changed(a, b):
    return any(not np.array_equal(x, y) for x, y in zip(leaves(a), leaves(b)))


@pytest.mark.parametrize("algo", ALGOS)
def test_update_vmapped_over_seeds(algo):
    config, states, metrics = run_updates(algo)
    final = states[-1]
    np.testing.assert_array_equal(np.asarray(final.step), [N_UPDATES, N_UPDATES])
    assert final.pmf.shape == (2, window_of(algo))
    for m in metrics:
        for name, v in m.items():
            assert v.shape == (2,), name
            assert np.all(np.isfinite(v)), name
        assert np.all(m["critic_loss"] != 0)
    for tree in (final.critic_params, final.policy_params):
        for x in leaves(tree):
            assert not np.array_equal(x[0], x[1]), "seeds ended with the same parameters"
    if config.spec.distributional:
        assert np.all(metrics[0]["q_std"] > 0)
    else:
        np.testing.assert_array_equal(metrics[0]["q_std"], 0.0)


@pytest.mark.parametrize("algo", ALGOS)
def test_policy_delay_and_polyak(algo):
    config, states, metrics = run_updates(algo)
    assert config.policy_delay == 2
    tau = config.tau
    for i in range(1, N_UPDATES + 1):
        before, after, m = states[i - 1], states[i], metrics[i - 1]
        actor_step = i % 2 == 0
        np.testing.assert_array_equal(m["actor_updates"], float(actor_step))
        assert changed(before.critic_params, after.critic_params)  # every step
        assert changed(before.critic_opt, after.critic_opt)
        for name in ("policy_params", "target_policy_params", "target_critic_params", "log_alpha", "policy_opt",
                     "alpha_opt"):
            assert changed(getattr(before, name), getattr(after, name)) == actor_step, (i, name)
        if actor_step:
            assert np.all(m["alpha"] > 0) and np.all(m["policy_loss"] != 0)
            # targets move tau of the way to the live networks (the critic after this step's update)
            for live, old, new in ((after.critic_params, before.target_critic_params, after.target_critic_params),
                                   (after.policy_params, before.target_policy_params, after.target_policy_params)):
                for lv, ov, nv in zip(leaves(live), leaves(old), leaves(new)):
                    np.testing.assert_allclose(nv, tau * lv + (1 - tau) * ov, rtol=1e-5, atol=1e-7)
        else:
            for name in ("policy_loss", "alpha", "entropy", "alpha_loss"):
                np.testing.assert_array_equal(m[name], 0.0)
