"""The state-augmentation baselines: sac_aug (SAC on obs + last M actions) and bpql.

Config (history lengths, windows), network inputs, the ``history`` the buffer
stores, BPQL's time-aligned critic target and policy loss computed by hand with
known (piecewise-linear) networks, learning on the delayed point env, and
undelayed evaluation of an augmented policy.
"""

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax import delays
from d2ac_jax.agents import make_agent
from d2ac_jax.config import ALGORITHMS, AgentConfig, TrainConfig, history_lengths
from d2ac_jax.evaluation import make_evaluate
from d2ac_jax.trainer import make_train

OFFSET = 10.0  # keeps the relu units of the hand-set networks in their linear range


def small_config(**kw) -> TrainConfig:
    base = dict(env="point", hidden=(8, 8), num_envs=2, buffer_size=2000, batch_size=8, warmup_steps=0,
                episode_length=20)
    return TrainConfig(**{**base, **kw})


def joint_stats(obs_delay: str, action_delay: str) -> tuple[int, float]:
    """(max, mean) of the total delay, from the two pmfs by hand."""
    pmf = np.convolve(delays.get(obs_delay).pmf, delays.get(action_delay).pmf)
    return int(np.flatnonzero(pmf > 0)[-1]), float(np.dot(np.arange(len(pmf)), pmf))


# --------------------------------------------------------------------------------------------
# 1. Config: history lengths, windows, what the buffer keeps

DELAY_PAIRS = [("none", "none"), ("constant:3", "none"), ("none", "constant:2"), ("constant:1", "constant:2"),
               ("gamma", "none"), ("gamma", "constant:2"), ("uniform", "gamma"), ("double_gaussian", "none")]


@pytest.mark.parametrize("obs_delay,action_delay", DELAY_PAIRS)
def test_history_lengths_and_windows(obs_delay, action_delay):
    m, mean = joint_stats(obs_delay, action_delay)
    assert abs(mean % 1.0 - 0.5) > 0.01, "pick pairs whose mean is not a rounding tie"
    d = int(np.floor(mean + 0.5))
    total = delays.joint(delays.get(obs_delay), delays.get(action_delay))
    expected = {  # algo: (actor history, critic history, history_size, window)
        "sac_aug": (m, m, m, 1),
        "bpql": (d, 0, m if d > 0 else 0, d + 1),
        # the trainer's default input: the in-flight actions, up to the max total delay's worth
        "d2ac": (m, m, m, m + 1), "sac_sdr": (m, m, m, m + 1),
        "dsac": (0, 0, 0, 1), "sac": (0, 0, 0, 1),
    }
    assert set(expected) == set(ALGORITHMS)
    for algo, (actor, critic, size, window) in expected.items():
        cfg = small_config(algo=algo, obs_delay=obs_delay, action_delay=action_delay)
        assert history_lengths(ALGORITHMS[algo], total, cfg.sdr_input) == (actor, critic), algo
        assert (cfg.history_size, cfg.window) == (size, window), algo
        if ALGORITHMS[algo].sdr:  # the paper's input: the delayed observation alone
            paper = cfg.replace(sdr_input="obs")
            assert history_lengths(ALGORITHMS[algo], total, "obs") == (0, 0), algo
            assert (paper.history_size, paper.window) == (0, m + 1), algo
        agent = cfg.agent(4, 2)
        assert (agent.history_size, agent.actor_history, agent.critic_history) == (size, actor, critic), algo
        if ALGORITHMS[algo].aligned_critic:  # BPQL: one-hot at its look-ahead d, the window's last index
            np.testing.assert_array_equal(cfg.target_pmf, np.eye(window)[d])
        elif not ALGORITHMS[algo].sdr:  # one-step targets: the pmf is one-hot at 0 over the window
            np.testing.assert_array_equal(cfg.target_pmf, np.eye(window)[0])
        assert cfg.warmup_iterations >= window


def test_bpql_rounds_a_small_mean_delay_to_no_history(tmp_path):
    """A mean below 1/2 gives d = 0: no history is stored even though the max delay is 1."""
    path = tmp_path / "delays.txt"
    path.write_text("\n".join(["0"] * 9 + ["1"]))
    cfg = small_config(algo="bpql", obs_delay=f"file:{path}")
    assert cfg.total_delay.max_delay == 1
    assert (cfg.window, cfg.history_size, cfg.agent(4, 2).actor_history) == (1, 0, 0)
    assert small_config(algo="sac_aug", obs_delay=f"file:{path}").history_size == 1


@pytest.mark.parametrize("obs_delay,action_delay", [("constant:3", "none"), ("gamma", "constant:1")])
def test_buffer_fields(obs_delay, action_delay):
    """The augmented algorithms store ``history`` ([rows, envs, M, act]); M matches the env's.
    The SDR ones store the stamps their default (hindsight) target reads, and with the default
    in-flight input the history and each row's in-flight count; with the paper's input neither."""
    m, _ = joint_stats(obs_delay, action_delay)
    for algo in ALGORITHMS:
        cfg = small_config(algo=algo, obs_delay=obs_delay, action_delay=action_delay)
        trainer = make_train(cfg)
        assert trainer.env.env.history_length == m
        data = jax.eval_shape(trainer.init, jax.random.key(0)).buffer.data
        base = {"obs", "action", "reward", "terminal", "episode_end", "next_obs"}
        if algo in ("sac_aug", "bpql"):
            assert set(data) == base | {"history"}, algo
            assert data["history"].shape == (cfg.buffer_rows, cfg.num_envs, m, 2), algo
        elif ALGORITHMS[algo].sdr:
            assert set(data) == base | {"action_lag", "history", "in_flight"}, algo
            assert data["history"].shape == (cfg.buffer_rows, cfg.num_envs, m, 2), algo
            paper = jax.eval_shape(make_train(cfg.replace(sdr_input="obs")).init, jax.random.key(0)).buffer.data
            assert set(paper) == base | {"action_lag"}, algo
        else:
            assert set(data) == base, algo


def test_bpql_without_delay_trains():
    """d = 0: a window of 1, no history; BPQL is SAC with the critic on the observation."""
    cfg = small_config(algo="bpql", warmup_steps=16)
    assert (cfg.window, cfg.history_size) == (1, 0)
    trainer = make_train(cfg)
    state = jax.jit(trainer.init)(jax.random.key(0))
    assert "history" not in state.buffer.data
    state, metrics = jax.jit(lambda s: trainer.run(s, 4))(state)
    assert int(state.agent.step) == 4
    for k in ("critic_loss", "policy_loss", "target_mean"):
        assert np.isfinite(float(metrics[k])), k


# --------------------------------------------------------------------------------------------
# 2. Network inputs


def first_kernel_rows(params, critic=False):
    mlp = params["params"]["critics"]["MLP_0"] if critic else params["params"]["MLP_0"]
    return mlp["Dense_0"]["kernel"].shape[-2]


@pytest.mark.parametrize("algo", ["sac_aug", "bpql", "sac"])
def test_first_layer_sizes(algo):
    cfg = small_config(algo=algo, obs_delay="gamma", action_delay="constant:1")  # M = 7, mean 3.04 -> d = 3
    trainer = make_train(cfg)
    obs, act = trainer.env.observation_size, trainer.env.action_size
    state = jax.eval_shape(trainer.agent.init, jax.random.key(0), jnp.asarray(cfg.target_pmf, jnp.float32))
    policy_in, critic_in = {"sac_aug": (obs + 7 * act, obs + 7 * act + act), "bpql": (obs + 3 * act, obs + act),
                            "sac": (obs, obs + act)}[algo]
    assert first_kernel_rows(state.policy_params) == policy_in
    assert first_kernel_rows(state.critic_params, critic=True) == critic_in


def linear_mlp(mlp, A, b):
    """Sets the params of a relu MLP (dict of Dense_i) so that it computes ``A @ x + b``.

    Exact while ``A @ x > -OFFSET``: hidden unit k carries ``A[k] @ x + OFFSET``.
    """
    A, b = np.asarray(A, np.float32), np.asarray(b, np.float32)
    out = A.shape[0]
    layers = sorted(mlp, key=lambda name: int(name.split("_")[1]))
    new = {}
    for i, name in enumerate(layers):
        kernel = np.zeros(mlp[name]["kernel"].shape, np.float32)
        bias = np.zeros(mlp[name]["bias"].shape, np.float32)
        if i == 0:
            kernel[:, :out] = A.T
            bias[:out] = OFFSET
        elif i < len(layers) - 1:
            kernel[:out, :out] = np.eye(out)
        else:
            kernel[:out, :] = np.eye(out)
            bias[:] = b - OFFSET
        new[name] = {"kernel": jnp.asarray(kernel), "bias": jnp.asarray(bias)}
    return new


def linear_policy(params, A_mean, action_size):
    """Policy with mean ``A_mean @ x`` and log_std clipped at its minimum (std ~ 2e-9)."""
    A = np.concatenate([A_mean, np.zeros_like(A_mean)])
    b = np.concatenate([np.zeros(action_size), np.full(action_size, -100.0)])
    return {"params": {"MLP_0": linear_mlp(params["params"]["MLP_0"], A, b)}}


def linear_critics(params, u, offsets):
    """Critic ensemble: ``Q_i(o, a) = offsets[i] + u @ concat(o, a)``."""
    mlp = params["params"]["critics"]["MLP_0"]
    per = [linear_mlp(jax.tree.map(lambda x: x[i], mlp), u[None], [c]) for i, c in enumerate(offsets)]
    return {"params": {"critics": {"MLP_0": jax.tree.map(lambda *x: jnp.stack(x), *per)}}}


@pytest.mark.parametrize("algo,m,n", [("sac_aug", 3, 3), ("bpql", 4, 2)])
def test_policy_input_is_obs_then_newest_actions(algo, m, n):
    """act_deterministic(obs, history) = tanh(A @ [obs, history[-n:] flattened]) for a linear policy."""
    obs_size, act = 3, 2
    config = AgentConfig(obs_size=obs_size, action_size=act, algo=algo, hidden=(8, 8), activation="relu",
                         history_size=m, actor_history=n, critic_history=n if algo == "sac_aug" else 0)
    agent = make_agent(config)
    state = agent.init(jax.random.key(0), jnp.ones((1,)))
    rng = np.random.default_rng(0)
    A = 0.3 * rng.normal(size=(act, obs_size + n * act))
    params = linear_policy(state.policy_params, A, act)
    obs = rng.normal(size=(5, obs_size)).astype(np.float32)
    history = rng.uniform(-1, 1, size=(5, m, act)).astype(np.float32)
    x = np.concatenate([obs, history[:, m - n:].reshape(5, -1)], axis=1)
    got = np.asarray(agent.act_deterministic(params, jnp.asarray(obs), jnp.asarray(history)))
    np.testing.assert_allclose(got, np.tanh(x @ A.T), atol=1e-5)
    # the older actions outside the newest n do not matter
    older = history.copy()
    older[:, : m - n] = 7.0
    np.testing.assert_array_equal(np.asarray(agent.act_deterministic(params, jnp.asarray(obs), jnp.asarray(older))),
                                  got)
    with pytest.raises(ValueError, match="history"):
        agent.act_deterministic(params, jnp.asarray(obs))


# --------------------------------------------------------------------------------------------
# 3. The history stored with each transition


AUG_DELAYS = dict(obs_delay="constant:2", action_delay="constant:1")  # M = 3, d = 3
AUG_EPISODE = 6


def aug_config(algo: str, warmup_rows: int) -> TrainConfig:
    return small_config(algo=algo, episode_length=AUG_EPISODE, warmup_steps=2 * warmup_rows, hidden=(16, 16),
                        batch_size=16, **AUG_DELAYS)


@functools.cache
def aug_state(algo: str):
    """sac_aug: 24 warm-up rows then 8 iterations of the policy (the smoke run); bpql: 32 warm-up rows."""
    if algo == "sac_aug":
        trainer = make_train(aug_config(algo, 24))
        state = jax.jit(trainer.init)(jax.random.key(0))
        before = state.agent.policy_params
        state, metrics = jax.jit(lambda s: trainer.run(s, 8))(state)
        return trainer, before, state, metrics
    trainer = make_train(aug_config(algo, 32))
    return trainer, None, jax.jit(trainer.init)(jax.random.key(0)), None


@pytest.mark.parametrize("algo", [pytest.param("sac_aug", marks=pytest.mark.slow), "bpql"])
def test_buffer_history_is_the_last_actions_sent(algo):
    """Row t's ``history`` = the last M actions of the episode sent before ``action`` (zeros before its start)."""
    trainer, _, state, _ = aug_state(algo)
    m, act, rows = 3, 2, 32
    assert trainer.config.history_size == m
    assert int(state.buffer.count) == rows
    data = {k: np.asarray(v[:rows]) for k, v in state.buffer.data.items()}
    assert data["history"].shape == (rows, 2, m, act)
    for e in range(2):
        ends = data["episode_end"][:, e]
        # the agent's episode: the inner steps + the 2-step observation delay before the last one arrives
        length = AUG_EPISODE + 2
        np.testing.assert_array_equal(np.flatnonzero(ends), np.arange(length - 1, rows, length))
        sent = []
        for t in range(rows):
            want = np.zeros((m, act), np.float32)
            if sent:
                last = np.array(sent[-m:])
                want[m - len(last):] = last
            np.testing.assert_array_equal(data["history"][t, e], want, err_msg=f"env {e} row {t}")
            sent.append(data["action"][t, e])
            if ends[t]:
                sent = []
    # the actions are not trivially zero (the check above would be vacuous)
    assert np.all(np.abs(data["action"]).sum(-1) > 0)


# --------------------------------------------------------------------------------------------
# 4. BPQL's aligned critic target and policy loss with known networks

D, M_BPQL, OBS, ACT = 2, 4, 3, 2
GAMMA = 0.99


@functools.cache
def bpql_setup():
    config = AgentConfig(obs_size=OBS, action_size=ACT, algo="bpql", hidden=(8, 8), activation="relu",
                         history_size=M_BPQL, actor_history=D, critic_history=0, gamma=GAMMA, init_log_alpha=-60.0)
    agent = make_agent(config)
    state = agent.init(jax.random.key(1), jnp.eye(D + 1)[D])  # BPQL's target pmf: one-hot at its look-ahead d
    rng = np.random.default_rng(7)
    policy_A = 0.3 * rng.normal(size=(ACT, OBS + D * ACT))
    target_u, live_u = 0.5 * rng.normal(size=OBS + ACT), 0.5 * rng.normal(size=OBS + ACT)
    target_c, live_c = (4.0, 6.0), (0.5, -0.7)  # min over the target critics: the first one
    state = state.replace(policy_params=linear_policy(state.policy_params, policy_A, ACT),
                          target_critic_params=linear_critics(state.target_critic_params, target_u, target_c),
                          critic_params=linear_critics(state.critic_params, live_u, live_c))
    nets = dict(policy_A=policy_A, target_u=target_u, target_c=target_c, live_u=live_u, live_c=live_c)
    # vmapped over one-sample batches: every case reports its own metrics
    critic = jax.jit(jax.vmap(agent.critic_step, in_axes=(None, 0, None)))
    actor = jax.jit(jax.vmap(agent.actor_step, in_axes=(None, 0, None)))
    return state, nets, critic, actor


def bpql_cases(rng):
    n, w = 24, D + 1
    terminal = np.zeros((n, w))
    ends = np.zeros((n, w))
    # 0 running; 1 truncated at 0; 2 terminated at 1; 3 terminated at d; 4 truncated at d; 5 ends at 0 and d
    ends[1, 0] = 1
    ends[2, 1] = terminal[2, 1] = 1
    ends[3, D] = terminal[3, D] = 1
    ends[4, D] = 1
    ends[5, 0] = ends[5, D] = 1
    terminal[6:] = rng.random((n - 6, w)) < 0.2
    ends[6:] = np.maximum(terminal[6:], rng.random((n - 6, w)) < 0.2)
    return {"obs": rng.normal(size=(n, w, OBS)), "action": rng.uniform(-1, 1, (n, w, ACT)),
            "history": rng.uniform(-1, 1, (n, w, M_BPQL, ACT)), "reward": rng.normal(size=(n, w)),
            "terminal": terminal, "episode_end": ends, "next_obs": rng.normal(size=(n, w, OBS))}


def as_batches(cases):
    return {k: jnp.asarray(v, jnp.float32)[:, None] for k, v in cases.items()}  # [cases, batch=1, window, ...]


def bpql_reference(c, nets):
    """NumPy: per case (target, valid, critic loss, mean live Q, policy loss)."""
    A, tu, tc, lu, lc = (nets[k] for k in ("policy_A", "target_u", "target_c", "live_u", "live_c"))
    a_t = c["action"][:, 0]
    next_history = np.concatenate([c["history"][:, 0, 1:], a_t[:, None]], axis=1)
    x_next = np.concatenate([c["next_obs"][:, 0], next_history[:, M_BPQL - D:].reshape(len(a_t), -1)], axis=1)
    a_next = np.tanh(x_next @ A.T)
    next_q = tc[0] + np.concatenate([c["next_obs"][:, D], a_next], axis=1) @ tu
    target = c["reward"][:, D] + GAMMA * (1 - c["terminal"][:, D]) * next_q
    valid = np.prod(1 - c["episode_end"][:, :D], axis=1)
    q = np.stack([ci + np.concatenate([c["obs"][:, D], a_t], axis=1) @ lu for ci in lc])  # [critics, cases]
    critic_loss = 0.5 * np.sum((q - target) ** 2, axis=0) * valid
    x_now = np.concatenate([c["obs"][:, 0], c["history"][:, 0, M_BPQL - D:].reshape(len(a_t), -1)], axis=1)
    a_new = np.tanh(x_now @ A.T)
    q_new = min(lc) + np.concatenate([c["obs"][:, D], a_new], axis=1) @ lu
    policy_loss = -q_new * valid  # alpha ~ 1e-26
    return target, valid, critic_loss, q.mean(0), policy_loss


def test_bpql_critic_target_and_loss_by_hand():
    state, nets, critic, _ = bpql_setup()
    cases = bpql_cases(np.random.default_rng(0))
    _, metrics = critic(state, as_batches(cases), jax.random.key(2))
    target, valid, loss, q_mean, _ = bpql_reference(cases, nets)
    np.testing.assert_array_equal(valid[:6], [1, 0, 0, 1, 1, 0])
    assert 0 < valid[6:].sum() < len(valid) - 6  # the random cases have both kinds
    # masked windows report target 0 and add nothing to the loss
    np.testing.assert_allclose(metrics["target_mean"], target * valid, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(metrics["critic_loss"], loss, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(metrics["q_mean"], q_mean, rtol=1e-5, atol=1e-4)
    r = cases["reward"]
    np.testing.assert_allclose(np.asarray(metrics["target_mean"])[3], r[3, D], rtol=1e-6)  # terminal at d
    assert abs(float(metrics["target_mean"][4]) - r[4, D]) > 0.5  # truncation at d bootstraps (Q' >= ~2 here)
    # The check is sensitive to the time alignment: the target with Q' on next_obs[0], or with the
    # policy fed the unshifted history, differs.
    A, tu, tc = nets["policy_A"], nets["target_u"], nets["target_c"]
    a_t = cases["action"][:, 0]
    x_stale = np.concatenate([cases["next_obs"][:, 0], cases["history"][:, 0, M_BPQL - D:].reshape(len(a_t), -1)], 1)
    wrong_policy = r[:, D] + GAMMA * (tc[0] + np.concatenate([cases["next_obs"][:, D], np.tanh(x_stale @ A.T)], 1) @ tu)
    got = np.asarray(metrics["target_mean"])[0]
    assert abs(got - wrong_policy[0]) > 1e-3
    assert abs(got - (r[0, D] + GAMMA * (tc[0] + np.concatenate([cases["next_obs"][0, 0], np.zeros(ACT)]) @ tu))) > 1e-3


def test_bpql_policy_loss_by_hand():
    """Q(o_{t+d}, a~), a~ ~ pi(.|obs_t, history_t), masked like the critic."""
    state, nets, _, actor = bpql_setup()
    cases = bpql_cases(np.random.default_rng(1))
    _, metrics = actor(state, as_batches(cases), jax.random.key(3))
    *_, policy_loss = bpql_reference(cases, nets)
    np.testing.assert_allclose(metrics["policy_loss"], policy_loss, rtol=1e-5, atol=1e-4)
    assert np.all(np.asarray(metrics["policy_loss"])[[1, 2, 5]] == 0)


def test_bpql_window_padded_for_a_sweep_changes_nothing():
    """A run of d = 2 in a program padded to window 5: the pmf's one at index d picks the same slots.

    The extra slots hold random data and episode ends, which must not reach the
    target, the mask or the policy loss.
    """
    state, _, critic, actor = bpql_setup()
    rng = np.random.default_rng(4)
    cases = bpql_cases(rng)
    pad = 2
    padded = {k: np.concatenate([v, rng.normal(size=v[:, :pad].shape)], axis=1) for k, v in cases.items()}
    padded["terminal"][:, -pad:] = padded["episode_end"][:, -pad:] = 1.0
    padded_state = state.replace(pmf=jnp.eye(D + 1 + pad)[D])
    key = jax.random.key(5)
    unpadded = {}
    for name, step in (("critic", critic), ("actor", actor)):
        _, unpadded[name] = step(state, as_batches(cases), key)
        _, got = step(padded_state, as_batches(padded), key)
        for metric, want in unpadded[name].items():
            np.testing.assert_allclose(np.asarray(got[metric]), np.asarray(want), rtol=1e-6, atol=1e-6,
                                       err_msg=metric)
    # and the index is read from the pmf: one-hot at D + 1 looks one step further
    _, further = critic(state.replace(pmf=jnp.eye(D + 1 + pad)[D + 1]), as_batches(padded), key)
    assert np.max(np.abs(np.asarray(further["target_mean"]) - np.asarray(unpadded["critic"]["target_mean"]))) > 1e-3


# --------------------------------------------------------------------------------------------
# 5. Learning, 6. undelayed evaluation

LEARN_DELAY = "constant:3"
EVAL_EPISODES = 64


def learning_config(algo: str) -> TrainConfig:
    return TrainConfig(env="point", algo=algo, obs_delay=LEARN_DELAY, episode_length=50, num_envs=8, hidden=(64, 64),
                       critic_lr=1e-3, policy_lr=1e-3, init_log_alpha=-2.0, buffer_size=100_000, batch_size=256,
                       warmup_steps=1000, updates_per_step=1)


def random_returns(trainer, key) -> np.ndarray:
    """First-episode returns of uniform random actions in the trainer's delayed env (same resets as evaluate)."""
    env = trainer.env.env
    horizon = trainer.config.episode_length + env.obs_delay.max_delay + env.action_delay.max_delay + 1

    @jax.jit
    def rollout(key):
        state = jax.vmap(env.reset)(jax.random.split(key, EVAL_EPISODES))

        def step(carry, k):
            state, ret, alive = carry
            action = jax.random.uniform(k, (EVAL_EPISODES, env.action_size), minval=-1.0, maxval=1.0)
            state = jax.vmap(env.step)(state, action)
            return (state, ret + alive * state.reward, alive * (1.0 - state.done)), None

        init = (state, jnp.zeros(EVAL_EPISODES), jnp.ones(EVAL_EPISODES))
        (_, ret, alive), _ = jax.lax.scan(step, init, jax.random.split(jax.random.fold_in(key, 1), horizon))
        return ret, alive

    ret, alive = rollout(key)
    assert np.all(np.asarray(alive) == 0)
    return np.asarray(ret)


@functools.cache
def trained_bpql():
    trainer = make_train(learning_config("bpql"))
    start = time.perf_counter()
    state = jax.jit(trainer.init)(jax.random.key(0))
    state, metrics = jax.jit(lambda s: trainer.run(s, 2000))(state)
    jax.block_until_ready(state)
    return trainer, state, metrics, time.perf_counter() - start


@pytest.mark.slow  # 41 s of training (shared with the test below); BPQL's update is checked exactly in this file
def test_bpql_learns_point_with_delay():
    trainer, state, metrics, train_s = trained_bpql()
    assert int(state.agent.step) == 2000
    assert all(np.isfinite(float(v)) for k, v in metrics.items() if k not in ("episode_return", "episode_length"))
    key = jax.random.key(123)
    trained = np.asarray(jax.jit(make_evaluate(trainer, episodes=EVAL_EPISODES))(state.agent.policy_params, key))
    random_ret = random_returns(trainer, key).mean()
    print(f"bpql ({LEARN_DELAY}): random {random_ret:.1f}, trained {trained.mean():.1f} "
          f"(train + compile {train_s:.1f} s)")
    assert random_ret < -35  # the task leaves room to learn (about -52)
    assert trained.mean() > random_ret + 0.5 * abs(random_ret), (trained.mean(), random_ret)  # about -10 to -13


@pytest.mark.slow  # shares the 41 s training above
def test_bpql_trained_policy_undelayed_evaluation():
    trainer, state, _, _ = trained_bpql()
    returns = np.asarray(jax.jit(make_evaluate(trainer, episodes=8, delayed=False))(state.agent.policy_params,
                                                                                    jax.random.key(5)))
    assert returns.shape == (8,) and np.all(np.isfinite(returns))


def test_sac_aug_smoke():
    trainer, before, state, metrics = aug_state("sac_aug")
    assert trainer.config.history_size == 3 and "history" in state.buffer.data
    assert int(state.agent.step) == 8
    for k, v in metrics.items():
        if k not in ("episode_return", "episode_length"):
            assert np.isfinite(float(v)), k
    assert float(metrics["critic_loss"]) > 0
    assert any(not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(before),
                                                        jax.tree.leaves(state.agent.policy_params)))


def test_sac_aug_undelayed_evaluation_matches_hand_rollout():
    """Undelayed, the augmented policy gets its own last M actions (all applied at once)."""
    trainer, _, state, _ = aug_state("sac_aug")
    params = state.agent.policy_params
    episodes, length, m = 4, trainer.config.episode_length, trainer.config.history_size
    key = jax.random.key(11)
    got = np.asarray(jax.jit(make_evaluate(trainer, episodes=episodes, delayed=False))(params, key))
    assert got.shape == (episodes,) and np.all(np.isfinite(got))
    delayed = np.asarray(jax.jit(make_evaluate(trainer, episodes=episodes))(params, key))
    assert delayed.shape == (episodes,) and np.all(np.isfinite(delayed))
    start = jax.vmap(trainer.env.env.reset)(jax.random.split(key, episodes)).obs
    pos, goal = np.asarray(start[:, :2], np.float64), np.asarray(start[:, 2:], np.float64)
    history = np.zeros((episodes, m, 2), np.float32)
    want = np.zeros(episodes)
    for _ in range(length):
        obs = jnp.asarray(np.concatenate([pos, goal], axis=1), jnp.float32)
        action = np.asarray(trainer.agent.act_deterministic(params, obs, jnp.asarray(history)))
        pos = np.clip(pos + 0.1 * np.clip(action.astype(np.float64), -1, 1), -1.5, 1.5)
        want -= np.linalg.norm(pos - goal, axis=1)
        history = np.concatenate([history[:, 1:], action[:, None]], axis=1)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
