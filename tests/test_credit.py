"""The ``credit`` target and the ``in_flight`` input, against what the env did.

Truths come from the inner env, not from the time stamps the learner reads:
CounterEnv pays ``n`` at its n-th inner step and its inner observation shows
the action it applied, and the agent sends ``a_t = t + 1`` (its in-episode
step + 1), so an inner step that shows ``v`` was earned by ``a_{v-1}``.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State
from brax.envs.wrappers.training import EpisodeWrapper

from d2ac_jax import delays, sdr
from d2ac_jax.agents import make_agent
from d2ac_jax.config import PAPER_SDR, AgentConfig, ConfigError, TrainConfig
from d2ac_jax.envs import DelayedEnv, TrainingEnv, make_env
from d2ac_jax.envs.toy import CounterEnv, ToyEnv
from d2ac_jax.trainer import transition_row

GAMMA = 0.9


class ConstantEnv(ToyEnv):
    """Reward 1 at every step, never terminates."""

    _obs_size, _action_size = 1, 1

    def reset(self, rng):
        del rng
        return State(pipeline_state=jnp.zeros(()), obs=jnp.zeros((1,)), reward=jnp.zeros(()), done=jnp.zeros(()))

    def step(self, state, action):
        del action
        return state.replace(reward=jnp.ones(()))


def make_rollout(env: TrainingEnv, steps: int):
    """``run(key, obs_pmf=None, action_pmf=None)``: rows ``[steps, N]`` of ``a_t = t + 1`` (compiled once
    per env: padded pmfs pick the delays), with the inner env's observation after each step beside them."""

    @jax.jit
    def run(key, obs_pmf, action_pmf):
        def body(s, _):
            action = (s.info["steps"] + 1).astype(jnp.float32)[:, None]
            nxt = env.step(s, action)
            row = transition_row(s, action, nxt, action_lag=True, in_flight=True, credit=True)
            return nxt, {**row, "step": s.info["steps"], "inner_obs": nxt.env.inner.obs}

        return jax.lax.scan(body, env.reset(key, obs_pmf, action_pmf), None, length=steps)[1]

    return lambda key=jax.random.PRNGKey(0), obs_pmf=None, action_pmf=None: jax.tree.map(
        np.asarray, run(key, obs_pmf, action_pmf))


def rollout(env: TrainingEnv, steps: int, key=jax.random.PRNGKey(0)) -> dict:
    return make_rollout(env, steps)(key)


def windows(rows: dict, window: int) -> tuple[np.ndarray, dict]:
    """Start rows ``[S]`` and each field as ``[S, window, N]``."""
    starts = np.arange(rows["reward"].shape[0] - window)
    idx = starts[:, None] + np.arange(window)
    return starts, {k: v[idx] for k, v in rows.items()}


@jax.jit
def _credit(r, lag, inner_term, term, end, v, gamma):
    one = lambda r, lag, inner_term, term, end, v: (  # noqa: E731
        sdr.credit_target(r, lag, inner_term, term, end, v, gamma),
        *sdr.credit_terms(r, lag, inner_term, term, end, gamma))
    return jax.vmap(jax.vmap(one, in_axes=(1, 1, 1, 1, 1, 0)))(r, lag, inner_term, term, end, v)


def credit(win: dict, next_value: np.ndarray, gamma: float) -> tuple[np.ndarray, ...]:
    """``(target, own, cut, applied)`` ``[S, N]`` of every window (next_value ``[S, N]``)."""
    out = _credit(*(jnp.asarray(win[k]) for k in ("inner_reward", "applied_lag", "inner_terminal", "terminal",
                                                   "episode_end")), jnp.asarray(next_value, jnp.float32), gamma)
    return tuple(np.asarray(x) for x in out)


@pytest.fixture(scope="module")
def file_law(tmp_path_factory):
    path = tmp_path_factory.mktemp("delays") / "measured.txt"
    path.write_text("\n".join(str(d) for d in [1, 1, 2, 2, 3, 5, 8, 8, 4, 2, 1]) + "\n")
    return f"file:{path}"


@pytest.fixture(scope="module")
def constant_run():
    """A constant-reward env with rings for every observation law below: one compiled rollout."""
    env = TrainingEnv(DelayedEnv(EpisodeWrapper(ConstantEnv(), 10_000, 1), max_obs_delay=13, max_action_delay=0), 16)
    return env, make_rollout(env, 42)


@pytest.mark.parametrize("obs_delay", ["gamma", "uniform", "double_gaussian", "constant:5", "file"])
def test_constant_reward_fixed_point_is_one_over_one_minus_gamma(obs_delay, file_law, constant_run):
    obs_delay = file_law if obs_delay == "file" else obs_delay
    env, run = constant_run
    window = delays.get(obs_delay).max_delay + 1
    rows = run(jax.random.PRNGKey(0), *env.env.padded_pmfs(obs_delay, "none"))
    _, win = windows(rows, window)
    v = 1.0 / (1.0 - GAMMA)
    target, *_ = credit(win, np.full(win["reward"].shape[::2], v), GAMMA)
    np.testing.assert_allclose(target, v, rtol=1e-6)
    # The paper's target at the same values does not stay there under a delay: its rows' rewards
    # are the delayed stream's (0 on a repeated observation, sums on a skipped one).
    pmf = jnp.asarray(delays.get(obs_delay).padded(window), jnp.float32)
    paper = jax.vmap(jax.vmap(lambda r, term, end: sdr.sdr_target(r, term, end, jnp.full_like(r, v), pmf, GAMMA),
                              in_axes=(1, 1, 1)))(*(jnp.asarray(win[k]) for k in ("reward", "terminal", "episode_end")))
    assert np.max(np.abs(np.asarray(paper) - v)) > 0.5


def test_default_target_under_a_constant_delay_counts_one_reward_in_d_steps(constant_run):
    """docs/DESIGN.md ("The input"): under constant d the default target (hindsight, one reward)
    reads a_t's window at row d and bootstraps with gamma^d, so a reward of 1 per step has the
    fixed point 1 / (1 - gamma^d) (at gamma 0.99 and d = 5: 20.4, not the 100 of every reward
    counted once)."""
    env, run = constant_run
    d = 5
    rows = run(jax.random.PRNGKey(0), *env.env.padded_pmfs(f"constant:{d}", "none"))
    starts, win = windows(rows, d + 1)
    steady = starts >= 2 * d  # after the rows that show the reset observation again (reward 0)
    lag = jnp.asarray(win["action_lag"][steady])
    mass = np.asarray(jax.vmap(jax.vmap(sdr.hindsight_mass, in_axes=1))(lag))  # [S, N, d + 1]
    np.testing.assert_array_equal(mass.argmax(-1), d)
    np.testing.assert_array_equal(mass.sum(-1), 1.0)
    v = 1.0 / (1.0 - GAMMA ** d)
    reward = np.moveaxis(win["reward"][steady], 1, -1)  # [S, N, d + 1]
    terminal = np.moveaxis(win["terminal"][steady], 1, -1)
    targets = jax.vmap(jax.vmap(lambda r, t: sdr.step_targets(r, t, jnp.full_like(r, v), GAMMA)))(
        jnp.asarray(reward), jnp.asarray(terminal))
    np.testing.assert_allclose(np.sum(mass * np.asarray(targets), -1), v, rtol=1e-6)
    # ... and 1 / (1 - gamma) is not its fixed point: a target at that value falls below it
    full = 1.0 / (1.0 - GAMMA)
    at_full = jax.vmap(jax.vmap(lambda r, t: sdr.step_targets(r, t, jnp.full_like(r, full), GAMMA)))(
        jnp.asarray(reward), jnp.asarray(terminal))
    assert np.all(np.sum(mass * np.asarray(at_full), -1) < full - 1.0)


@pytest.fixture(scope="module")
def counter_run():
    """CounterEnv with rings for every setting below (no episode ends): one compiled rollout."""
    env = make_env("counter", episode_length=10_000, num_envs=64, max_obs_delay=13, max_action_delay=6)
    return env, make_rollout(env, 60)


@pytest.mark.parametrize("obs_delay,action_delay", [("uniform", "none"), ("uniform", "gamma"), ("constant:5", "constant:2")])
def test_each_reward_enters_the_target_of_the_action_that_earned_it_exactly_once(obs_delay, action_delay,
                                                                                 counter_run):
    env, run = counter_run
    window = delays.joint(delays.get(obs_delay), delays.get(action_delay)).max_delay + 1
    rows = run(jax.random.PRNGKey(0), *env.env.padded_pmfs(obs_delay, action_delay))
    steps = rows["reward"].shape[0]
    # The inner env's record, independently: step j paid n = j + 1 (no episode ends here) with the
    # action whose value the inner observation shows after it.
    inner = rows["inner_obs"]  # [steps, N, 2]: step count, applied value
    np.testing.assert_array_equal(rows["inner_reward"], inner[..., 0])
    starts, win = windows(rows, window)
    _, own, _, applied = credit(win, np.zeros(win["reward"].shape[::2]), 1.0)  # gamma 1: plain sums
    paid_by = inner[..., 1]  # [steps, N]: value of the action that earned step j's reward
    for i, t in enumerate(starts):
        earned = paid_by == t + 1
        np.testing.assert_allclose(own[i], np.sum(np.where(earned, inner[..., 0], 0.0), axis=0))
        np.testing.assert_array_equal(applied[i] > 0, earned.any(axis=0))
    if action_delay == "gamma":
        assert 0 < np.mean(applied) < 1  # a newer action that arrives first supersedes an older one
    else:
        assert np.all(applied > 0)  # a fixed action delay keeps the order: every action acts
    # Exactly once: the rewards the windows credit add up to those of the steps they cover.
    credited = own[: steps - 2 * window].sum(axis=0)
    covered = np.sum(np.where((paid_by >= 1) & (paid_by <= steps - 2 * window), inner[..., 0], 0.0), axis=0)
    np.testing.assert_allclose(credited, covered)


def test_with_true_values_the_target_is_the_return_through_episode_ends():
    """Terminating episodes under a random delay: with the true values of what follows, every
    window's target is its action's true return; the actions sent after the inner env ended are
    worth 0. CounterEnv's rewards do not depend on the actions, so its values are known in closed
    form: Q(t) = sum_{j=t}^{N-1} gamma^{j-t} (j + 1) for t < N, else 0."""
    n = 12
    inner = EpisodeWrapper(CounterEnv(terminate_at=n), 1000, 1)
    env = TrainingEnv(DelayedEnv(inner, obs_delay="uniform"), 32)
    window = env.env.total_delay.max_delay + 1
    rows = rollout(env, 120, jax.random.PRNGKey(4))
    q = np.array([sum(GAMMA ** (j - t) * (j + 1) for j in range(t, n)) for t in range(200)])
    starts, win = windows(rows, window)
    t = win["step"][:, 0]  # [S, N] in-episode step of each window's action
    target, _, cut, applied = credit(win, q[t + 1], GAMMA)
    np.testing.assert_allclose(target, q[t], rtol=1e-5)
    assert np.all((applied > 0) == (t < n))
    # Nothing to bootstrap from after the last action that acted, nor at the terminal observation.
    np.testing.assert_array_equal(cut > 0, (t == n - 1) | (win["terminal"][:, 0] > 0))
    assert np.mean(t >= n) > 0.1  # the delay keeps the agent acting after the end: both kinds occur


def test_in_flight_is_what_the_observation_does_not_reflect():
    env = make_env("counter", obs_delay="uniform", action_delay="gamma", episode_length=9, num_envs=128)
    rows = rollout(env, 60)
    m = env.env.history_length
    # The shown observation's applied-action channel is the newest action it reflects, a_{v-1}:
    # the actions sent after it, a_v .. a_{t-1}, are in flight (t - v of them).
    shown_value = rows["obs"][..., 1]
    want = np.minimum(rows["step"] - shown_value, m)
    np.testing.assert_array_equal(rows["in_flight"], want)
    assert np.all(rows["in_flight"][rows["step"] == 0] == 0)  # every reset, auto-resets included
    assert 0 < np.mean(rows["in_flight"]) < m


def linear_agent(config):
    agent = make_agent(config)
    return agent, agent.init(jax.random.PRNGKey(0), jnp.ones((config.history_size + 1,)) / (config.history_size + 1))


def test_in_flight_input_sees_the_in_flight_actions_only():
    config = AgentConfig(obs_size=2, action_size=2, algo="d2ac", hidden=(16,), history_size=5, actor_history=5,
                         critic_history=5, sdr_input="in_flight")
    agent, state = linear_agent(config)
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(size=(4, 2)), jnp.float32)
    history = jnp.asarray(rng.uniform(-1, 1, (4, 5, 2)), jnp.float32)
    in_flight = jnp.asarray([0, 1, 3, 5], jnp.int32)
    act = jax.jit(agent.act_deterministic)
    base = np.asarray(act(state.policy_params, obs, history, in_flight))
    for slot in range(5):  # oldest first: slot s is in flight iff s >= 5 - in_flight
        moved = np.asarray(act(state.policy_params, obs, history.at[:, slot].add(0.7), in_flight))
        changed = np.any(np.abs(moved - base) > 1e-6, axis=1)
        np.testing.assert_array_equal(changed, slot >= 5 - np.asarray(in_flight))
    with pytest.raises(ValueError, match="in_flight"):
        agent.act_deterministic(state.policy_params, obs, history)


@pytest.fixture(scope="module")
def credit_step():
    config = AgentConfig(obs_size=3, action_size=2, algo="d2ac", hidden=(8,), gamma=GAMMA, sdr_law="hindsight",
                         sdr_return="credit", history_size=3, actor_history=3, critic_history=3,
                         sdr_input="in_flight")
    agent, state = linear_agent(config)
    return state, jax.jit(agent.critic_step)


def test_critic_target_moves_with_the_own_rewards_alone(credit_step):
    state, step = credit_step
    rng = np.random.default_rng(3)
    b, w = 64, 4
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    lag = rng.integers(-1, 4, (b, w))
    batch = {"obs": f(rng.normal(size=(b, w, 3))), "action": f(rng.uniform(-1, 1, (b, w, 2))),
             "reward": f(rng.normal(size=(b, w))), "terminal": f(np.zeros((b, w))),
             "episode_end": f(np.zeros((b, w))), "next_obs": f(rng.normal(size=(b, w, 3))),
             "history": f(rng.uniform(-1, 1, (b, w, 3, 2))), "action_lag": jnp.asarray(rng.integers(0, 4, (b, w))),
             "in_flight": jnp.asarray(rng.integers(0, 4, (b, w))), "inner_reward": f(rng.normal(size=(b, w))),
             "applied_lag": jnp.asarray(lag, jnp.int32), "inner_terminal": f(np.zeros((b, w)))}
    key = jax.random.PRNGKey(1)
    base = float(step(state, batch, key)[1]["target_mean"])
    # The delayed stream's rewards do not enter; row i's own reward does, by gamma^i, where a_t earned it.
    assert float(step(state, {**batch, "reward": batch["reward"] + 5.0}, key)[1]["target_mean"]) == base
    for i in range(w):
        got = float(step(state, {**batch, "inner_reward": batch["inner_reward"].at[:, i].add(1.0)},
                         key)[1]["target_mean"]) - base
        assert got == pytest.approx(np.mean(lag[:, i] == i) * GAMMA ** i, abs=1e-4), i


def test_config_credit_and_in_flight():
    cfg = TrainConfig(env="counter", obs_delay="uniform", sdr_law="hindsight", sdr_return="credit",
                      sdr_input="in_flight", num_envs=4, buffer_size=1000, batch_size=8, warmup_steps=20)
    agent = cfg.agent(3, 1)
    assert (agent.history_size, agent.actor_history, agent.critic_history) == (13, 13, 13)
    assert agent.credits_rewards and agent.in_flight_input and agent.reads_action_lag
    assert cfg.replace(obs_delay="none").agent(3, 1).history_size == 0  # nothing is ever in flight
    assert cfg.replace(sdr_input="obs").agent(3, 1).history_size == 0
    with pytest.raises(ConfigError, match="sdr_input"):
        cfg.replace(sdr_input="history")
    with pytest.raises(ConfigError, match="sac has no SDR target"):
        cfg.replace(algo="sac")
    assert PAPER_SDR["sdr_input"] == "obs" and PAPER_SDR["sdr_return"] == "single"


def test_paper_flag_sets_the_papers_target_and_set_still_wins():
    from d2ac_jax import train

    def resolved(*argv):
        return train.resolve_config(train.build_parser().parse_args(["--env", "counter", "--delay", "uniform", *argv]))

    default = resolved()
    assert default.sdr_law == "hindsight" and default.sdr_return == "single"
    paper = resolved("--paper")
    assert {k: getattr(paper, k) for k in PAPER_SDR} == PAPER_SDR
    assert resolved("--paper", "--set", "sdr_law=arrival").sdr_law == "arrival"
    assert resolved("--algo", "sac", "--paper").algo == "sac"  # inert keys: accepted for every algorithm
