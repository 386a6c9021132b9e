"""``sdr_return: nstep``: (k+1)-step returns against a NumPy loop, the mass moved to the episode end,
and the property that makes the law a bias/variance choice only: with the true values every
k-step target is the same number."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from d2ac_jax import sdr
from d2ac_jax.agents import make_agent
from d2ac_jax.config import AgentConfig, ConfigError, TrainConfig


def numpy_nstep(r, term, v, gamma):
    out = []
    for k in range(len(r)):
        ret = sum(gamma ** i * r[i] for i in range(k + 1))
        out.append(ret + gamma ** (k + 1) * (1.0 - term[k]) * v[k])
    return np.array(out)


@pytest.mark.parametrize("window", [1, 2, 6, 14])
def test_nstep_targets_match_a_numpy_loop(window):
    rng = np.random.default_rng(window)
    for gamma in (0.0, 0.9, 0.99):
        r, v = rng.normal(size=window), rng.normal(size=window) * 10
        term = (rng.random(window) < 0.3).astype(np.float64)
        got = sdr.nstep_targets(jnp.asarray(r, jnp.float32), jnp.asarray(term, jnp.float32),
                                jnp.asarray(v, jnp.float32), gamma)
        np.testing.assert_allclose(np.asarray(got), numpy_nstep(r, term, v, gamma), rtol=1e-5, atol=1e-5)


def test_with_true_values_every_nstep_target_is_the_return_and_single_ones_are_not():
    rng = np.random.default_rng(0)
    gamma, n, window = 0.97, 400, 8
    r = rng.uniform(0, 2, n)
    # The value of the observation after row k: the discounted rewards from row k + 1 on.
    after = np.array([sum(gamma ** (j - k - 1) * r[j] for j in range(k + 1, n)) for k in range(window)])
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    zeros = jnp.zeros(window)
    ys = sdr.nstep_targets(f(r[:window]), zeros, f(after), gamma)
    value = sum(gamma ** j * r[j] for j in range(n))
    np.testing.assert_allclose(np.asarray(ys), value, rtol=1e-5)
    single = np.asarray(sdr.step_targets(f(r[:window]), zeros, f(after), gamma))
    assert np.ptp(single) > 1.0  # the official targets differ by k: the law changes the fixed point


def test_truncated_weights_move_the_mass_past_the_end_onto_it():
    mass = jnp.asarray([0.1, 0.2, 0.3, 0.4])
    # No end in the window: the mass as it is.
    w, arrived = sdr.truncated_weights(jnp.zeros(4), mass)
    np.testing.assert_allclose(np.asarray(w), mass, rtol=1e-6)
    assert float(arrived) == 1.0
    # The episode ends at row 1: rows 2, 3's mass joins row 1's.
    w, arrived = sdr.truncated_weights(jnp.asarray([0.0, 1.0, 0.0, 1.0]), mass)
    np.testing.assert_allclose(np.asarray(w), [0.1, 0.9, 0.0, 0.0], rtol=1e-6)
    assert float(arrived) == 1.0
    # All mass past an end at row 0: one-hot there, and the action never took effect.
    w, arrived = sdr.truncated_weights(jnp.asarray([1.0, 0.0, 0.0, 0.0]), jnp.asarray([0.0, 0.0, 0.5, 0.5]))
    np.testing.assert_allclose(np.asarray(w), [1.0, 0.0, 0.0, 0.0])
    assert float(arrived) == 0.0
    # Hindsight found no row (zero mass): one-hot at the end row.
    w, arrived = sdr.truncated_weights(jnp.asarray([0.0, 0.0, 1.0, 0.0]), jnp.zeros(4))
    np.testing.assert_allclose(np.asarray(w), [0.0, 0.0, 1.0, 0.0])
    assert float(arrived) == 0.0


def test_truncated_weights_properties_on_random_windows():
    rng = np.random.default_rng(3)
    for _ in range(50):
        k = rng.integers(1, 10)
        mass = rng.random(k) * (rng.random(k) < 0.7)
        mass = mass / mass.sum() if mass.sum() > 0 else mass
        ends = (rng.random(k) < 0.2).astype(np.float64)
        w = np.asarray(sdr.truncated_weights(jnp.asarray(ends), jnp.asarray(mass))[0])
        e = int(np.argmax(ends)) if ends.any() else k - 1
        assert w.sum() == pytest.approx(1.0, abs=1e-6)
        assert np.all(w[e + 1:] == 0) and np.all(w >= 0)
        if mass.sum() > 0:
            np.testing.assert_allclose(w[:e], mass[:e], atol=1e-6)


OBS, ACT, W = 3, 2, 4


def test_critic_target_under_nstep_with_gamma_zero_is_the_first_reward():
    """gamma = 0 makes every (k+1)-step return r_t: the target is the window's first reward
    whatever the law, the episode ends and the networks (the official targets mix r_{t+k})."""
    rng = np.random.default_rng(7)
    b = 32
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    ends = (rng.random((b, W)) < 0.3).astype(np.float64)
    batch = {"obs": f(rng.normal(size=(b, W, OBS))), "action": f(rng.uniform(-1, 1, (b, W, ACT))),
             "reward": f(rng.normal(size=(b, W))), "terminal": f(ends * (rng.random((b, W)) < 0.5)),
             "episode_end": f(ends), "next_obs": f(rng.normal(size=(b, W, OBS)))}
    targets = {}
    for ret in ("nstep", "single"):
        config = AgentConfig(obs_size=OBS, action_size=ACT, algo="d2ac", hidden=(8,), gamma=0.0, sdr_return=ret,
                             sdr_law="send")
        agent = make_agent(config)
        state = agent.init(jax.random.PRNGKey(0), jnp.asarray([0.1, 0.2, 0.3, 0.4]))
        targets[ret] = float(jax.jit(agent.critic_step)(state, batch, jax.random.PRNGKey(1))[1]["target_mean"])
    assert targets["nstep"] == pytest.approx(float(np.mean(np.asarray(batch["reward"])[:, 0])), rel=1e-5)
    assert abs(targets["single"] - targets["nstep"]) > 1e-3


def numpy_weights(ends, mass, ret):
    """The window's mixture weights, written out: renormalised inside the episode (k = 0 if
    nothing is), or under nstep the mass past the end moved onto it."""
    w = len(mass)
    e = int(np.argmax(ends)) if ends.any() else w - 1
    out = np.zeros(w)
    if ret == "nstep":
        if mass.sum() == 0:
            out[e] = 1.0
        else:
            out[:e] = mass[:e]
            out[e] = mass[e:].sum()
            out /= mass.sum()
        return out
    out[:e + 1] = mass[:e + 1]
    if out.sum() == 0:
        out[0] = 1.0
    return out / out.sum()


@pytest.mark.parametrize("law", ["send", "hindsight"])
@pytest.mark.parametrize("ret", ["nstep", "single"])
def test_each_reward_moves_the_critic_target_by_its_weight(law, ret):
    """The target is linear in the window's rewards, and the next values do not depend on them:
    raising row i's reward by 1 moves the batch-mean target by mean_b gamma^i sum_{k>=i} w_k (nstep)
    or mean_b w_i (single), with the weights computed here by hand."""
    rng = np.random.default_rng(11)
    b, gamma = 64, 0.9
    pmf = np.array([0.1, 0.2, 0.3, 0.4])
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    ends = (rng.random((b, W)) < 0.3).astype(np.float64)
    lag = rng.integers(0, W + 2, (b, W))
    batch = {"obs": f(rng.normal(size=(b, W, OBS))), "action": f(rng.uniform(-1, 1, (b, W, ACT))),
             "reward": f(rng.normal(size=(b, W))), "terminal": f(ends * (rng.random((b, W)) < 0.5)),
             "episode_end": f(ends), "next_obs": f(rng.normal(size=(b, W, OBS)))}
    if law == "hindsight":
        batch["action_lag"] = jnp.asarray(lag, jnp.int32)
    config = AgentConfig(obs_size=OBS, action_size=ACT, algo="d2ac", hidden=(8,), gamma=gamma,
                         sdr_law=law, sdr_return=ret)
    agent = make_agent(config)
    state = agent.init(jax.random.PRNGKey(0), jnp.asarray(pmf, jnp.float32))
    step = jax.jit(agent.critic_step)
    key = jax.random.PRNGKey(2)
    base = float(step(state, batch, key)[1]["target_mean"])

    def mass(j):
        if law == "send":
            return pmf
        hit = lag[j] <= np.arange(W)
        return np.eye(W)[np.argmax(hit)] if hit.any() else np.zeros(W)

    weights = np.stack([numpy_weights(ends[j], mass(j), ret) for j in range(b)])
    for i in range(W):
        bumped = {**batch, "reward": batch["reward"].at[:, i].add(1.0)}
        got = float(step(state, bumped, key)[1]["target_mean"]) - base
        want = np.mean(gamma ** i * weights[:, i:].sum(axis=1)) if ret == "nstep" else np.mean(weights[:, i])
        assert got == pytest.approx(want, abs=1e-4), (i, got, want)


def test_config_sdr_return():
    cfg = TrainConfig(env="counter", obs_delay="uniform", sdr_return="nstep", num_envs=4,
                      buffer_size=1000, batch_size=8, warmup_steps=20)
    assert cfg.sdr_return == "nstep"
    with pytest.raises(ConfigError, match="sdr_return"):
        cfg.replace(sdr_return="sum")
    for algo in ("sac", "bpql"):
        with pytest.raises(ConfigError, match=f"{algo} has no SDR target"):
            cfg.replace(algo=algo)
